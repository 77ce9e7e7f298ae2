#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds lskit (Release) and runs the whole test suite with ctest. The README's test command.
# Reuses the quick start's build directory (build/): configured once, the second build compiles
# only what the quick start did not (the tests, the benchmarks). ccache is used when installed.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR="${BUILD_DIR:-build}"
JOBS="${JOBS:-$(nproc)}"
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
fi
cmake --build "$BUILD_DIR" -j "$JOBS"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS"

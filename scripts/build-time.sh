#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The fresh build + test time that the README quotes: configure a new build directory, build every
# target and run the whole suite, with ccache disabled (so no earlier build helps).
#   bash scripts/build-time.sh [SOURCE_DIR [BUILD_DIR]]     (JOBS=2 by default)
# Extra configure options in CMAKE_ARGS, e.g. CMAKE_ARGS="-DLSKIT_PCH=OFF -DLSKIT_UNITY_BUILD=OFF"
# to measure the same sources without the precompiled header and the unity batches, and the
# targets to build in TARGETS (default: all), e.g. TARGETS="all bench_particles bench_scene
# bench_sphere" to include the benchmark programs, as the default build did before issue 13.
# Prints the wall-clock and CPU (user + sys, all child processes) seconds of each phase. CPU time
# is the steadier figure on a machine that other builds share; say which it was.
set -euo pipefail
SRC="$(cd "${1:-$(dirname "$0")/..}" && pwd)"
BUILD="${2:-$SRC/build-fresh}"
JOBS="${JOBS:-2}"
export CCACHE_DISABLE=1
rm -rf "$BUILD"
mkdir -p "$BUILD"
LOG="$BUILD/build-time"
phase() {
  local name="$1"; shift
  local start end rc=0
  start=$(date +%s.%N)
  /usr/bin/time -f "%U %S" -o "$LOG.cpu" "$@" >"$LOG.$name.log" 2>&1 || rc=$?
  end=$(date +%s.%N)
  awk -v n="$name" -v s="$start" -v e="$end" -v rc="$rc" '{ printf "%-9s %8.1f s wall %8.1f s CPU%s\n", n, e - s, $1 + $2, rc ? "  (FAILED, exit " rc ")" : "" }' \
    <(tail -n 1 "$LOG.cpu")
  return "$rc"
}
echo "build-time: $SRC -> $BUILD, -j$JOBS, options: ${CMAKE_ARGS:-(defaults)}, targets: ${TARGETS:-all}, load average $(cut -d' ' -f1-3 /proc/loadavg) at the start"
# shellcheck disable=SC2086  # CMAKE_ARGS is a list of words
phase configure cmake -S "$SRC" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release ${CMAKE_ARGS:-}
# shellcheck disable=SC2086  # TARGETS is a list of words
phase build cmake --build "$BUILD" -j "$JOBS" --target ${TARGETS:-all}
phase test ctest --test-dir "$BUILD" -j "$JOBS" --output-on-failure || true
grep -E "tests passed|tests failed" "$LOG.test.log" || true
echo "build-time: load average $(cut -d' ' -f1-3 /proc/loadavg) at the end"

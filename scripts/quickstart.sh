#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Quick start: install the dependencies, build lskit, build the bundled classic CSG example and
# print a summary of the .vdb it wrote (with lskit info and OpenVDB's own vdb_print), with its
# mean-curvature and normal grids, a PLY mesh and a preview picture beside it in out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
if [ ! -f build/CMakeCache.txt ]; then
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
fi
# Only the program (and the library layers it links), not the tests or benchmarks.
cmake --build build -j "$(nproc)" --target lskit_cli
mkdir -p out
./build/bin/lskit build data/scenes/classic_csg.json -o out/classic_csg.vdb --grids mean_curvature,normal \
  --mesh out/classic_csg.ply --preview out/classic_csg.png --preview-color mean_curvature
./build/bin/lskit info out/classic_csg.vdb
vdb_print out/classic_csg.vdb

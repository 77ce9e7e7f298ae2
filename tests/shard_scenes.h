// SPDX-License-Identifier: Apache-2.0
// Test scenes shared by the tests of pieces (shard_test.cc) and of MPI builds (mpi_build_test.cc).
#pragma once

namespace lskit_test {

/// A scene inside one 4096³ root node (x, y, z > 0, far from the slot's faces) spanning a few
/// 128³ nodes of very different costs: sharp CSG with a quadric, built with the small margin.
/// Pieces cut that root node between its 128³ nodes, and the merge (or MPI rank 0) rebuilds its
/// record (masks and tile values) from theirs.
constexpr const char* kOneRootSharpScene = R"({"lskit": 1, "voxel_size": 0.008, "name": "octant", "shape": {"type": "union", "children": [
  {"type": "difference", "children": [
    {"type": "box", "size": [0.7, 0.7, 0.7], "transform": {"translate": [0.45, 0.45, 0.45]}},
    {"type": "sphere", "radius": 0.42, "center": [0.45, 0.45, 0.45]}]},
  {"type": "intersection", "transform": {"translate": [1.5, 0.5, 0.4]}, "children": [
    {"type": "ellipsoid", "radii": [0.5, 0.35, 0.3]},
    {"type": "box", "size": [0.9, 0.9, 0.5]}]},
  {"type": "capsule", "a": [0.3, 0.9, 1.1], "b": [2.1, 0.2, 0.3], "radius": 0.06}]}})";

} // namespace lskit_test

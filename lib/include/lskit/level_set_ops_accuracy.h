// SPDX-License-Identifier: Apache-2.0
// lskit/level_set_ops_accuracy.h — how exact the level-set operations are: each operation
// (offset, shell, open, close) measured against its closed-form answer on a sphere, a box and the
// union of two spheres, through both paths (scene nodes, and the grid operations of
// `lskit filter`). Numbers only: the accuracy report formats them.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace lskit {

struct LevelSetOpAccuracy {
    std::string operation;  ///< e.g. "offset +0.1"
    std::string shape;      ///< e.g. "sphere r=0.5", "box 0.6×0.4×0.3"
    std::string path;       ///< "scene" (a scene node) or "grid" (the grid operation, as lskit filter)
    std::string exact;      ///< the closed form compared with, e.g. "|p| − 0.6", "rounded box"
    double voxelSize = 0;   ///< world units
    std::size_t voxels = 0; ///< active voxels compared
    double maxError = 0;    ///< largest |φ − exact| over them, voxels
    double meanError = 0;   ///< mean |φ − exact|, voxels
    double rmsError = 0;    ///< root mean square of φ − exact, voxels
};

/// Builds every case at `voxelSize` (world units; the shapes are about 1 unit across) and
/// compares every active voxel with the closed form. Takes a few seconds at 0.02.
std::vector<LevelSetOpAccuracy> measureLevelSetOpAccuracy(double voxelSize = 0.02);

} // namespace lskit

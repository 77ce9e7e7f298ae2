// SPDX-License-Identifier: Apache-2.0
// Private: the build of a level-set operation node of the Shape tree (offset, shell, open, close,
// smooth), called by build.cpp's compose(). See lskit/level_set_ops.h.
#pragma once

#include "lskit/rasterize.h"
#include "lskit/shape.h"

#include <openvdb/openvdb.h>

#include <functional>

namespace lskit::detail {

/// Builds node `s` (s.isLevelSetOp()): an offset or shell of an exactly placed primitive is
/// rasterized from its analytic field (and redistanced to it where that field is not the exact
/// distance); every other case builds the child with `buildChild` at a band widened by the
/// operation's reach (+4 voxels for the interpolant), makes it an exact distance (sharp CSG is
/// redistanced to its analytic field) and applies the grid operation. Throws SceneError (empty
/// file name, the node's pointer) when the operation fails on its input, e.g. an erosion that
/// removes the whole shape.
openvdb::FloatGrid::Ptr buildLevelSetOp(const Shape& s, const RasterSettings& settings,
                                        const std::function<openvdb::FloatGrid::Ptr(const RasterSettings&)>& buildChild,
                                        const std::function<void(double)>& progress);

/// The half width (voxels) the child of node `s` is built with.
double levelSetOpChildHalfWidth(const Shape& s, const RasterSettings& settings);

} // namespace lskit::detail

// SPDX-License-Identifier: Apache-2.0
// Private: the build of a warp node of the Shape tree (twist, bend, taper, elongate), called by
// build.cpp's compose(). See lskit/warp.h.
#pragma once

#include "lskit/rasterize.h"
#include "lskit/shape.h"

#include <openvdb/openvdb.h>

#include <functional>

namespace lskit::detail {

/// Builds node `s` (s.isWarp()): the warped field of its child is rasterized over the warp's
/// bounds, culled by the Lipschitz bound of the inverse warp over each node's ball (so the band
/// holds every voxel within halfWidth of the warped surface), then, unless the field is already
/// exact (Warp::needsRedistance()), every band voxel gets its exact distance to the field's zero
/// set: for twist, bend and taper by redistance.h's two passes with the foot points searched in the
/// child's frame through the warp's closed-form Jacobian (warp_build.cpp's WarpFoot: a sharp box
/// child projected in closed form, its edges and corners solved exactly; redistance.h's footPoint
/// where WarpFoot does not converge, at other children's creases; the second pass searches
/// again from neighbours' feet on another sheet, redistance_search.h), for elongate by
/// redistanceToField. A twist of an axis-parallel sharp box is culled by a tighter bound than
/// warp.h's Lipschitz one (WarpFoot::twistBoxBound, still a lower bound on the distance). `progress` (optional) gets the redistancing's fraction done.
/// Known defect: an elongation of a child whose depth at a cut plane is below the band's half width
/// has a flat bound (zero gradient) across the gap there, and those interior voxels keep it.
openvdb::FloatGrid::Ptr buildWarp(const Shape& s, const RasterSettings& settings,
                                  const std::function<void(double)>& progress);

} // namespace lskit::detail

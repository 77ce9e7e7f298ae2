// SPDX-License-Identifier: Apache-2.0
// redistance_search.h (private) — redistanceToField's two passes with a caller's foot-point search.
//
// redistanceToField (lskit/redistance.h) searches each voxel's closest point on the field's zero
// set by iterating on the field itself. A node that knows more about its field (a warp: the
// child's closest point and the warp's Jacobian, warp_build.cpp) searches faster; it keeps the
// same two passes (every band voxel's foot point, then a voxel whose neighbour's foot is nearer
// than its own, or lies on another sheet of the surface, searches again from that foot) by
// passing its search here. Implemented in redistance_search.cpp.
#pragma once

#include "lskit/redistance.h"

#include <glm/glm.hpp>
#include <openvdb/openvdb.h>

#include <functional>

namespace lskit::detail {

/// How a voxel's foot point x (the closest point of the zero set, world units) is searched.
struct FootSearch {
    /// From the voxel's own centre p; false when the search does not converge.
    std::function<bool(const glm::dvec3& p, glm::dvec3& x)> fromCentre;
    /// From `seed`, a neighbour's foot point (on the surface); false when it does not converge.
    std::function<bool(const glm::dvec3& p, const glm::dvec3& seed, glm::dvec3& x)> fromSeed;
    /// True when the grid's values already are lower bounds on the distance's magnitude with its
    /// sign (a rasterized bound, |value| < background at every active voxel, like `field`'s):
    /// the first pass then takes a voxel's value from the grid instead of evaluating `field` at
    /// its centre (`field` is evaluated only where no foot is found, for f/|∇f|).
    bool gridIsBound = false;
};

/// redistanceToField with `search` in place of the field iteration (same contract: `field`
/// 1-Lipschitz, its sign and its first-order estimate f/|∇f| where no foot is found).
void redistanceWithSearch(openvdb::FloatGrid& grid, const Field& field, const FootSearch& search,
                          double halfWidth, const std::function<bool()>& interrupted,
                          const std::function<void(double fraction)>& progress);

} // namespace lskit::detail

// SPDX-License-Identifier: Apache-2.0
// lskit/redistance.h — restoring the signed-distance property of a level set.
//
// Smooth CSG blends and primitives placed by non-uniform scales or shears give fields with the
// right zero set and sign but |∇φ| ≠ 1. Since the field is known analytically (always, for scene
// shapes), redistanceToField() gives each active voxel its exact distance to the field's zero set
// by a closest-point (foot-point) projection: Newton steps onto f = 0 alternated with tangential
// steps toward the voxel, in double precision. The zero set is kept exactly and |∇φ| = 1 up to
// float rounding. (OpenVDB's fast sweeping, tools::sdfToSdf, was measured for this and rejected:
// a first-order Eikonal solver, it moved the zero set by up to 0.43 voxel and left |∇φ| off by up
// to 42 % near the surface.) The result is trimmed to a narrow band of the requested half width.
#pragma once

#include <glm/glm.hpp>
#include <openvdb/openvdb.h>

#include <functional>

namespace lskit {

/// A scalar field in world space (world units), negative inside; its zero set is the surface.
using Field = std::function<double(const glm::dvec3&)>;

/// Replaces every active value of `grid` by the signed distance to the zero set of `field`
/// (sign from the field), then trims to a band of `halfWidth` voxels. `field` must be
/// 1-Lipschitz or less (|∇f| ≤ 1, e.g. a smooth minimum of distances, or a distance bound) so
/// that the grid's active band {|f| < w} contains the true band {distance < w}; it must be
/// callable from many threads at once. Voxels where the projection does not converge (the medial
/// axis of a kinked field) keep the first-order estimate f/|∇f|.
/// `interrupted` (optional) is polled once per leaf; when it returns true the function throws
/// Interrupted and `grid` is left in an unspecified but valid state. `progress` (optional) gets
/// the fraction done in [0, 1], from one thread at a time.
void redistanceToField(openvdb::FloatGrid& grid, const Field& field, double halfWidth,
                       const std::function<bool()>& interrupted = {},
                       const std::function<void(double fraction)>& progress = {});

/// The closest point of the zero set of `field` to `p` by foot-point iteration, starting from p.
/// `scale` is a length of the problem (a voxel size) for step and tolerance choices. Returns
/// false when the iteration did not converge.
bool footPoint(const Field& field, const glm::dvec3& p, double scale, glm::dvec3& closest);

/// Sets every active voxel with |φ| ≥ background inactive with value ±background (sign of φ)
/// and every inactive value to ±background, then prunes: the result is a symmetric narrow band.
void trimToBand(openvdb::FloatGrid& grid, float background);

} // namespace lskit

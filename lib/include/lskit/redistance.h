// lskit/redistance.h — restoring the signed-distance property of a level set.
//
// Smooth CSG blends and primitives placed by non-uniform scales or shears give fields with the
// right zero set and sign but |∇φ| ≠ 1. redistance() solves the Eikonal equation |∇φ| = 1 over
// the grid's active voxels with OpenVDB's fast sweeping (tools::sdfToSdf), keeping the zero
// crossing, and then trims the result to a narrow band of the requested half width.
#pragma once

#include <openvdb/openvdb.h>

namespace lskit {

/// Returns a narrow-band level set of half width `halfWidth` voxels with the zero set of `grid`
/// and |∇φ| ≈ 1. The input's active band must be at least as wide as the wanted band (wider is
/// better: values near the edge of the input band are recomputed from the interface).
openvdb::FloatGrid::Ptr redistance(const openvdb::FloatGrid& grid, double halfWidth);

/// Sets every active voxel with |φ| ≥ background inactive with value ±background (sign of φ)
/// and every inactive value to ±background, then prunes: the result is a symmetric narrow band.
void trimToBand(openvdb::FloatGrid& grid, float background);

} // namespace lskit

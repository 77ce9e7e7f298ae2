// SPDX-License-Identifier: Apache-2.0
// lskit/warp_accuracy.h — how exact the redistanced warps (twist, bend; warp.h) are, and whether
// the curvature `lskit analyze` computes on them has spikes from the warp. Numbers only: the
// accuracy report formats them.
//
// Each case builds a warped shape at voxel size h (band ±3 voxels, as `lskit build`), computes
// the mean curvature H = ½∇·n (1/length, positive where convex; operators.h, Central2, the
// default of `lskit analyze`) and compares, at the voxel centres, φ and H with a reference:
//   * closed form: a twisted cylinder about its axis is the cylinder (H = 1/(2ρ) at distance ρ
//     from the axis, for voxels whose foot is on the side); a box bent about (0, R, 0) has flat
//     z faces (H = 0) and cylindrical inner and outer faces about the centre line
//     (H = ∓1/(2ρ), ρ the distance from it);
//   * finely sampled: a box twisted by 90° over its height (helicoidal faces, no closed form)
//     against the same scene built at h/4 (band ±6 fine voxels), φ and H (Central2 at h/4)
//     read at the same points (the coarse voxel centres are fine voxel centres).
// Distances are compared at every band voxel the reference covers (for the fine reference the
// voxels with |φ| < 1.5h), in voxels. H is compared at the voxels with |φ| < h (the ones `lskit
// analyze` gives a value with the default band), away from the edges and rims where H is not
// defined (the voxels whose foot could be within 4 voxels of an edge: measured in the child's
// frame, or in closed form), in 1/length. A redistancing error of e voxels at one voxel shows in
// H as a spike of about 3e/h (the Laplacian's central weight): max |H − H_ref| is the spike test.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace lskit {

struct WarpAccuracy {
    std::string warp;                 ///< e.g. "twist 150°/unit"
    std::string shape;                ///< the child, e.g. "cylinder r=0.25 h=0.6"
    std::string reference;            ///< e.g. "closed form: the cylinder", "the same scene at h/4"
    double voxelSize = 0;             ///< h, world units
    std::size_t distanceVoxels = 0;   ///< voxels compared for φ
    double distanceMax = 0;           ///< largest |φ − φ_ref|, voxels
    double distanceRms = 0;           ///< RMS of φ − φ_ref, voxels
    std::size_t curvatureVoxels = 0;  ///< voxels compared for H
    double curvatureMax = 0;          ///< largest |H − H_ref|, 1/length
    double curvatureRms = 0;          ///< RMS of H − H_ref, 1/length
    double curvatureScale = 0;        ///< largest |H_ref| over those voxels, 1/length (0 for flat faces only)
};

/// Builds every case at `voxelSize` (world units, 0 < h ≤ 0.05; the shapes are about 1 unit
/// across) and compares as above. About a second at 0.025 on two cores (the fine reference
/// dominates). Throws InputError for a voxel size out of range.
std::vector<WarpAccuracy> measureWarpAccuracy(double voxelSize = 0.025);

} // namespace lskit

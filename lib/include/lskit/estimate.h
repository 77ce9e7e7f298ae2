// SPDX-License-Identifier: Apache-2.0
// lskit/estimate.h — what a build will cost, before it runs.
//
// The estimate walks the compiled shape tree the way the build does (buildLevelSet in build.h):
// each leaf becomes a band of 2·halfWidth voxels around its surface, so its active voxel count is
// about area · 2·halfWidth / voxelSize², where the area is analytic where it is known (sphere,
// box, torus, cylinder, capsule, cone; the ellipsoid by Thomsen's formula on its axis-aligned
// half-extents) and taken from the bounds otherwise (half the surface of the box the surface lies
// in, clipped to the domain; for a plane, the largest cross-section of that box). The area of a
// bounded leaf that is clipped (by the domain, or by the bounds of an intersection or difference
// it belongs to, as the build clips it) is scaled by the fraction of its bounding box that stays.
// Leaves and nodes of the VDB tree and their bytes follow from the area with constants measured
// on lskit's own grids (see docs/errors.md, "Limits").
//
// The peak memory adds the CSG intermediates: a sharp union, intersection or difference holds
// its children's grids while it reduces them; a smooth blend holds its children (rasterized with
// a wider band) and then redistances, which needs a vector tree of foot points (three floats a
// voxel) and a copy of the grid. Overlapping children are counted in full, so unions of
// overlapping shapes are over-estimated: the estimate is meant to be an upper bound of the
// order of magnitude, for refusing absurd jobs before allocating anything, not a prediction to
// the byte. A sphere set (a `spheres` node) is the exception: its leaves are counted once each
// on a bitmap of the leaves its spheres' band-grown boxes reach, and its active voxels are at
// most those leaves' voxels, so a dense cloud of overlapping particles is not counted sphere
// by sphere.
#pragma once

#include "lskit/rasterize.h"
#include "lskit/scene.h"

#include <cstdint>
#include <string>
#include <vector>

namespace lskit {

struct BuildEstimate {
    /// Active voxels of the final grid (band voxels around the surface).
    double activeVoxels = 0;
    /// Leaf nodes (8³ voxels) of the final grid.
    double leaves = 0;
    /// Bytes of the final grid in memory (what openvdb::Grid::memUsage() would report).
    double gridBytes = 0;
    /// Peak resident memory of the whole build in bytes, including intermediates of the CSG
    /// tree and redistancing and a fixed process baseline (libraries, TBB).
    double peakBytes = 0;
};

/// Fixed part of the peak: the process itself with OpenVDB and TBB loaded, in bytes.
inline constexpr double kProcessBaselineBytes = 40.0 * 1024 * 1024;

/// Surface area (world units²) the estimate uses for one placed primitive, inside `clip`
/// (world box; the infinite box for none). Infinite when the primitive is unbounded and `clip`
/// is not finite.
double estimatedArea(const PlacedPrimitive& p, const Bounds& clip);

/// Estimates the build of `shape` with `settings` (voxel size, half width, domain). Never
/// allocates a grid; cost is linear in the number of leaves of the shape tree. Throws
/// InputError for a non-positive voxel size or a half width below 1.
BuildEstimate estimateBuild(const Shape& shape, const RasterSettings& settings);

/// Same for a scene, with the same overrides as buildScene() (≤ 0: keep the scene's value).
BuildEstimate estimateScene(const Scene& scene, double voxelSizeOverride = 0, double halfWidthOverride = 0);

/// A set of spheres from points (a `spheres` node) as the dry run reports it.
struct PointSetSummary {
    std::string source;     ///< the point file's path, or "inline"
    std::size_t count = 0;  ///< spheres
    Bounds bounds;          ///< world bounds of the spheres (after the node's placement)
};

/// The sphere sets of a shape tree, depth first.
std::vector<PointSetSummary> pointSetSummaries(const Shape& shape);

/// Memory the system reports as available (MemAvailable of /proc/meminfo) in bytes, or 0 when
/// it cannot be read.
std::uint64_t availableMemoryBytes();

/// Parses a memory size such as "8G", "500M", "1.5GiB", "123456" (bytes), "2T" (binary
/// multiples: K = 1024). Throws InputError naming the text when it is not a size.
std::uint64_t parseMemorySize(const std::string& text);

} // namespace lskit

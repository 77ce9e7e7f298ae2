// SPDX-License-Identifier: Apache-2.0
// lskit/rasterize.h — shapes → sparse narrow-band OpenVDB level sets.
//
// The rasterizer never samples the whole domain. It descends the VDB tree top-down
// (root children of 4096³ voxels → internal nodes of 128³ → blocks of 32³ → leaves of 8³) and
// skips every node whose centre distance exceeds its half-diagonal plus the band: a signed
// distance is 1-Lipschitz, so no voxel of such a node can be in the band, and the node's sign is
// the sign at its centre. Skipped nodes become inactive tiles of ±background with that sign, so
// inside and outside are right everywhere without a flood fill. Leaves near the surface are filled
// directly (no accessor writes) in parallel with TBB, in double precision, and stored as float.
//
// The grid's transform is a uniform scale by the voxel size with voxel (0,0,0) centred at the
// world origin (OpenVDB's convention), so every grid built with one voxel size shares one
// transform and can be combined with OpenVDB's composites.
#pragma once

#include "lskit/bounds.h"
#include "lskit/shape.h"

#include <openvdb/openvdb.h>

#include <functional>

namespace lskit {

struct RasterSettings {
    /// Edge length of a voxel, world units (> 0).
    double voxelSize = 0.01;
    /// Half width of the narrow band, voxel units (≥ 1): voxels with |φ| < halfWidth·voxelSize
    /// are active, the background is halfWidth·voxelSize.
    double halfWidth = 3;
    /// World-space box outside of which no voxel is activated. Required (finite) for unbounded
    /// shapes; the infinite box means "no clipping".
    Bounds domain = Bounds::infinite();
    /// Polled between blocks of work; when it returns true the rasterizer throws Interrupted.
    /// buildLevelSet() also polls it in CSG and redistancing. Optional (empty: never interrupted).
    std::function<bool()> interrupted;
    /// Optional progress report: called with the fraction of the work done, in [0, 1], and the
    /// name of the current step ("rasterize", "CSG", "redistance"). rasterize() reports its own
    /// fraction; buildLevelSet() reports the fraction of the whole build. Calls may come from
    /// several threads, but never two at once (they are serialised), and can be frequent
    /// (thousands per build): throttle any display in the callback. It must not throw.
    using ProgressFn = std::function<void(double fraction, const char* step)>;
    ProgressFn progress;
    /// Optional: each internal node of 128³ voxels of the result, with its leaves, as the
    /// rasterizer finishes it (from its worker threads, several at once, each node once, before
    /// the node joins the tree and in no particular order), for a consumer of the leaves as they
    /// are made (leaf_stream.h: their bytes for the file, so that their values need not stay in
    /// memory). The node's leaves may be replaced or emptied. Only the rasterizers call it
    /// (rasterize() and the one pass of a union), on their own result: a build hands it to them
    /// only where that result is the finished level set (buildsInOnePass()).
    using Int1Node = openvdb::FloatTree::RootNodeType::ChildNodeType::ChildNodeType;
    using NodeFn = std::function<void(Int1Node& node)>;
    NodeFn nodeDone;
};

/// Rasterizes one placed primitive as a narrow-band level set (FloatGrid, class level set,
/// background halfWidth·voxelSize). Values at active voxels are the exact signed distance for
/// exact placements (see PlacedPrimitive::exact()); otherwise the conservative bound, and the
/// caller must redistance (see redistance.h). Throws InputError for an unbounded shape with no
/// finite domain. The result may be empty when the surface misses the domain.
openvdb::FloatGrid::Ptr rasterize(const PlacedPrimitive& shape, const RasterSettings& settings);

/// The background (outside value) of a band of `halfWidth` voxels: halfWidth·voxelSize rounded
/// to the nearest float not below it, so that background / voxelSize ≥ halfWidth holds exactly
/// (OpenVDB's checkLevelSet tests that).
float bandBackground(double voxelSize, double halfWidth);

/// The grid transform for a voxel size: uniform scale, voxel centres at integer multiples.
openvdb::math::Transform::Ptr voxelTransform(double voxelSize);

} // namespace lskit

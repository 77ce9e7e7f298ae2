// SPDX-License-Identifier: Apache-2.0
// lskit/shard.h — pieces of a build: disjoint sets of whole VDB root children.
//
// A level set's tree (OpenVDB's FloatTree: root → 4096³ → 128³ → 8³ voxel nodes) is cut at its
// root: every root slot (a 4096³-voxel block of index space, origin a multiple of 4096) belongs to
// exactly one piece. The slots are taken in the root table's order (x, then y, then z of their
// origins) and cut into N consecutive runs of about the same estimated cost (estimate.h), so
// that the pieces, written one after the other, give the same topology and the same leaf buffers
// in the same order as the whole tree (vdb_merge.h concatenates them). Every process that plans
// the same scene with the same N gets the same plan: no communication is needed to agree on it.
//
// Limits: a piece is whole root children, so N pieces are balanced only when the surface spans
// several slots (an r = 1 sphere at voxel 1/1024 spans 8; a scene inside one 4096³ block gives
// one non-empty piece and N − 1 empty ones, which are valid and merge fine).
#pragma once

#include "lskit/build.h"
#include "lskit/scene.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <string>
#include <vector>

namespace lskit {

/// Piece `index` of `count` (0 ≤ index < count).
struct ShardSpec {
    int index = 0;
    int count = 1;
    std::string str() const { return std::to_string(index) + "/" + std::to_string(count); }
};

/// Parses "I/N" (0 ≤ I < N ≤ 65536); throws InputError naming the text and what is wrong.
ShardSpec parseShardSpec(const std::string& text);

/// Edge of a root slot in voxels (FloatTree's root children: 4096).
constexpr int kShardSlotVoxels = 4096;

/// The plan of a sharded build: the candidate root slots (every slot the level set can touch:
/// the shape's bounds ∩ the domain, grown by the band and a margin), in root-table order, each
/// with its estimated cost (bytes of grid) and its piece.
struct ShardPlan {
    std::vector<openvdb::Coord> slots; ///< origins, index space, sorted as OpenVDB's root table
    std::vector<double> cost;          ///< estimated grid bytes of each slot
    std::vector<int> owner;            ///< the piece of each slot (non-decreasing)
    int count = 1;
    /// The slots of piece `index`.
    std::vector<openvdb::Coord> slotsOf(int index) const;
    /// The estimated cost of piece `index` (sum of its slots').
    double costOf(int index) const;
};

/// The number of candidate root slots of `scene` (what planShards() would estimate), without
/// estimating them: cheap, for deciding whether a plan is worth making.
std::size_t shardSlotCount(const Scene& scene, double voxelSize = 0, double halfWidth = 0);

/// Plans `count` pieces of `scene` at voxel size `voxelSize` and band `halfWidth` (voxels; ≤ 0:
/// the scene's). Deterministic. Throws SceneError when the shape is unbounded and has no domain.
ShardPlan planShards(const Scene& scene, int count, double voxelSize = 0, double halfWidth = 0);

/// The box piece `index` of `plan` is built in: its slots grown by kShardMarginVoxels, within
/// the scene's domain (world units; empty for a piece without slots). For estimates of a piece.
Bounds shardBuildDomain(const Scene& scene, const ShardPlan& plan, int index, double voxelSize = 0);

/// Builds piece `spec` of `scene`: the level set of buildScene() restricted to the root slots of
/// the piece, voxel for voxel the same values, tiles and topology there as the whole build
/// (the build runs with the domain clipped to the piece's slots grown by kShardMarginVoxels, and
/// whatever it made outside the piece's slots is dropped). Metadata as buildScene() plus
/// `lskit_shard` = "I/N". The grid may be empty (a piece with no surface). `settingsKey` is
/// stored as `lskit_shard_key`: what the caller wants every piece of one build to share (the
/// merge refuses pieces whose keys differ); shardKey() makes one.
openvdb::FloatGrid::Ptr buildShard(const Scene& scene, const ShardSpec& spec, const std::string& settingsKey,
                                   BuildStats* stats = nullptr, double voxelSizeOverride = 0,
                                   double halfWidthOverride = 0, std::function<bool()> interrupted = {},
                                   RasterSettings::ProgressFn progress = {});

/// Voxels beyond a piece's slots that its build still computes (so that nothing a node of the
/// piece holds depends on where the build's domain was cut).
constexpr int kShardMarginVoxels = 128;

/// A key for `lskit_shard_key`: 32 hex digits digesting the scene text, the voxel size, the band,
/// the lskit version and `options` (the caller's words for its write options).
std::string shardKey(const Scene& scene, double voxelSize, double halfWidth, const std::string& options);

} // namespace lskit

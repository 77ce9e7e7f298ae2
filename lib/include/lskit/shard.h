// SPDX-License-Identifier: Apache-2.0
// lskit/shard.h — pieces of a build: runs of whole 128³ VDB nodes, in the order OpenVDB writes them.
//
// A level set's tree (OpenVDB's FloatTree: root → 4096³ → 128³ → 8³ voxel nodes) is written root
// slot by root slot (a slot is a 4096³-voxel block of index space, origin a multiple of 4096, in
// the root table's order: x, then y, then z of the origins), and within a slot's 4096³ node its
// 128³ children by offset (x-major: offset = 1024·x + 32·y + z of the child's position in the
// node). The units of a plan are those 128³ nodes of every slot the scene can touch, in that
// order; a piece is a run of consecutive units, the N runs of about the same estimated cost
// (estimate.h, clipped to each node). Written one after the other, the pieces give the whole
// tree's topology and leaf buffers in the same order, except that a slot shared by several
// pieces has one 4096³ node record made from theirs (vdb_merge.h rebuilds it). Every process
// that plans the same scene with the same N gets the same plan: no communication is needed.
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
/// Edge of a unit of a plan in voxels (FloatTree's 128³ internal nodes).
constexpr int kShardNodeVoxels = 128;
/// Units in one slot: (4096 / 128)³.
constexpr int kShardNodesPerSlot = 32768;

/// The origin (index space) of node `offset` (0 ≤ offset < kShardNodesPerSlot) of the slot at
/// `slot`: offset = 1024·x + 32·y + z (OpenVDB's InternalNode offsets).
openvdb::Coord shardNodeOrigin(const openvdb::Coord& slot, int offset);

/// The plan of a sharded build: the candidate root slots (every slot the level set can touch:
/// the shape's bounds ∩ the domain, grown by the band and a margin), in root-table order, each
/// with its estimated cost (bytes of grid), and the pieces as runs of units (unit u is node
/// u mod 32768 of slot u / 32768).
struct ShardPlan {
    std::vector<openvdb::Coord> slots; ///< origins, index space, sorted as OpenVDB's root table
    std::vector<double> cost;          ///< estimated grid bytes of each slot
    /// The share of each of a slot's 32768 nodes in its cost (summing to 1); empty: equal shares.
    std::vector<std::vector<float>> nodeShare;
    /// Piece i holds the units [begin[i], begin[i + 1]) (count + 1 entries, non-decreasing).
    std::vector<std::int64_t> begin;
    int count = 1;
    /// The slots piece `index` holds units of (some or all of their nodes).
    std::vector<openvdb::Coord> slotsOf(int index) const;
    /// The nodes of slot `slot` (an index into slots) piece `index` holds: [first, end) offsets;
    /// false when it holds none.
    bool nodesOf(int index, std::size_t slot, int& first, int& end) const;
    /// The estimated cost of piece `index` (its nodes' shares of their slots' costs).
    double costOf(int index) const;
    /// The same units and costs cut into `n` pieces.
    ShardPlan withCount(int n) const;
};

/// The number of candidate root slots of `scene` (what planShards() would estimate), without
/// estimating them: cheap, for deciding whether a plan is worth making.
std::size_t shardSlotCount(const Scene& scene, double voxelSize = 0, double halfWidth = 0);

/// Plans `count` pieces of `scene` at voxel size `voxelSize` and band `halfWidth` (voxels; ≤ 0:
/// the scene's). Deterministic. Throws SceneError when the shape is unbounded and has no domain.
ShardPlan planShards(const Scene& scene, int count, double voxelSize = 0, double halfWidth = 0);

/// Builds piece `spec` of `scene`: the level set of buildScene() restricted to the 128³ nodes of
/// the piece, voxel for voxel the same values, tiles and topology there as the whole build
/// (the piece is built in boxes, each around a group of its slots' nodes grown by
/// shardMarginVoxels(), not one box around them all, and whatever a build made outside the
/// piece's nodes is dropped: a slot the piece shares keeps a 4096³ node with the piece's nodes and inactive background tiles at the
/// others'). Metadata as buildScene() plus `lskit_shard` = "I/N" and `lskit_shard_nodes` (the
/// piece's units: "X Y Z OFFSET X Y Z END", the first node's slot origin and offset and the
/// last slot's origin and end offset, or "" for none; vdb_merge.h reads it). The grid may be empty (a piece with no surface). `settingsKey` is
/// stored as `lskit_shard_key`: what the caller wants every piece of one build to share (the
/// merge refuses pieces whose keys differ); shardKey() makes one.
openvdb::FloatGrid::Ptr buildShard(const Scene& scene, const ShardSpec& spec, const std::string& settingsKey,
                                   BuildStats* stats = nullptr, double voxelSizeOverride = 0,
                                   double halfWidthOverride = 0, std::function<bool()> interrupted = {},
                                   RasterSettings::ProgressFn progress = {});

/// buildShard() with `plan` = planShards(scene, spec.count, voxelSize, halfWidth) made by the
/// caller (who needed it already: the MPI build's memory check, the out-of-core build); throws
/// InputError when the plan is not for spec.count pieces. `nodeDone` (RasterSettings::nodeDone,
/// only for a scene that buildsInOnePass(), else std::invalid_argument) gets the 128³ nodes of
/// every box's build, those the piece keeps (the same objects: a LeafStream knows them by their
/// address) and those of its margins it drops.
openvdb::FloatGrid::Ptr buildShard(const Scene& scene, const ShardPlan& plan, const ShardSpec& spec,
                                   const std::string& settingsKey, BuildStats* stats = nullptr,
                                   double voxelSizeOverride = 0, double halfWidthOverride = 0,
                                   std::function<bool()> interrupted = {}, RasterSettings::ProgressFn progress = {},
                                   RasterSettings::NodeFn nodeDone = {});

/// Voxels beyond a piece's nodes that its build still computes (so that nothing a node of the
/// piece holds depends on where the build's domain was cut): what smooth blends' widened bands,
/// level-set operations, warps and redistancing reach.
constexpr int kShardMarginVoxels = 128;
/// The margin for a shape of sharp CSG over exact primitives (no mesh, no blend, operation,
/// warp or redistancing): every value and tile sign of a node is computed from the distances at
/// its own voxels, so only the band's reach past the node's faces matters.
constexpr int kShardSharpMarginVoxels = 16;
/// The margin `shape`'s pieces are built with: kShardSharpMarginVoxels or kShardMarginVoxels.
int shardMarginVoxels(const Shape& shape);

/// A key for `lskit_shard_key`: 32 hex digits digesting the scene text, the voxel size, the band,
/// the lskit version and `options` (the caller's words for its write options).
std::string shardKey(const Scene& scene, double voxelSize, double halfWidth, const std::string& options);

} // namespace lskit

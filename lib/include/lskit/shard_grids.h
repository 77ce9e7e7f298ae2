// SPDX-License-Identifier: Apache-2.0
// lskit/shard_grids.h — the derived grids (operators.h) of a piece of a sharded build (shard.h).
//
// `lskit build --grids` writes, after the level set, derived grids computed by finite
// differences (derived_grids.h): a voxel's value reads its neighbours up to 3 voxels away. A
// piece's nodes are the whole grid's only if their neighbours beyond the piece's cut are too: the
// piece's derived grids are therefore computed on builds of the piece's boxes with their margin
// (shardMarginVoxels(), at least 16 voxels: a halo wider than every stencil), at the band the
// stencils need when the level set's is narrower, and only then cut to the piece's nodes. Merged
// (vdb_merge.h), the pieces give the one-process file's bytes.
#pragma once

#include "lskit/operators.h"
#include "lskit/scene.h"
#include "lskit/shard.h"

#include <openvdb/openvdb.h>

#include <functional>
#include <vector>

namespace lskit {

/// The derived grids `ops` of piece `spec` of `plan` (its level set `piece`, as buildShard()
/// made it with the same plan, voxel size and band): in the piece's nodes voxel for voxel, tile
/// for tile, the grids deriveSceneGrids() adds to the whole build, in the same order and with
/// the same names and metadata, plus the piece's lskit_shard, lskit_shard_key and
/// lskit_shard_nodes (every grid of a piece carries them). Empty grids for a piece without
/// surface. Scalar operators only: throws InputError for gradient and normal (vector grids,
/// whose 4096³ node records the merge does not rebuild where pieces share a root node).
/// Costs a second build of the piece (at the stencils' band when wider).
openvdb::GridPtrVec deriveShardGrids(const Scene& scene, const ShardPlan& plan, const ShardSpec& spec,
                                     const openvdb::FloatGrid& piece, const std::vector<Operator>& ops,
                                     const OperatorSettings& settings, double voxelSizeOverride = 0,
                                     double halfWidthOverride = 0, std::function<bool()> interrupted = {});

} // namespace lskit

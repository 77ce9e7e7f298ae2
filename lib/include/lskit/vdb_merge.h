// SPDX-License-Identifier: Apache-2.0
// lskit/vdb_merge.h — one .vdb file from the pieces of a sharded build (shard.h), streamed.
//
// A .vdb grid is its metadata, its transform, its topology (the root's table, then each root
// child's masks and tile values, in root-table order) and its leaf buffers (in the same order).
// The pieces of a build hold disjoint runs of the root table, so the whole grid's topology is a
// root record made from the pieces' (background, tile and child counts, tiles) followed by the
// pieces' child records as they are, and its leaf buffers are the pieces' buffers one after the
// other. The merge copies those byte ranges (found through the pieces' grid offsets: they are
// written in OpenVDB's seekable layout), writes the glue (header, descriptors, the metadata with
// the whole grid's statistics) and gets the same bytes as the one-process write of the whole
// grid, content UUID included. It holds a buffer of 1 MiB, not a grid: its memory does not
// grow with the pieces.
#pragma once

#include "lskit/vdb_bytes.h"
#include "lskit/vdb_io.h"

#include <cstdint>
#include <functional>
#include <istream>
#include <memory>
#include <string>
#include <vector>

namespace lskit {

struct MergeStats {
    std::size_t pieces = 0;
    std::size_t grids = 0;
    std::uint64_t activeVoxels = 0; ///< of the first grid (the level set)
    std::uint64_t bytes = 0;        ///< of the output file
};

/// The fog volume of a piece (makeFogVolume), with what the merge needs to check it: OpenVDB's
/// sdfToFogVolume scales the fog by the grid's minimum value (the least tile value of its 128³
/// nodes when one is ≤ 0, else the least voxel value), which for a thin shape (a shell, no
/// interior tiles) is a property of the whole grid, not of a piece. The piece's two minima are
/// kept as metadata (lskit_shard_fog_min_tile, lskit_shard_fog_min_voxel), and the merge refuses
/// pieces whose fog was scaled by another minimum than the whole grid's.
openvdb::FloatGrid::Ptr makePieceFogVolume(const openvdb::FloatGrid& piece, const std::string& name = "density");

/// Merges the pieces `pieces` (any order) of one sharded build into `output`, atomically.
/// Every piece must carry, in each grid's metadata, `lskit_shard` = "I/N" and the same
/// `lskit_shard_key` (shard.h), the same grids (names, types, half floats, codec), transforms and
/// other metadata; together they must be pieces 0 … N−1, each once. Each piece's header UUID must
/// be the content UUID of its bytes (a damaged piece fails that check). Throws BadFileError naming
/// the piece and what is wrong (missing or duplicate pieces, another build's piece, a damaged or
/// truncated one, a file that is not a piece, fog volumes scaled by another minimum), IoError for the output, Interrupted when
/// hooks.interrupted says so; nothing is written then (an existing output keeps its bytes).
MergeStats mergeVdbPieces(const std::vector<std::string>& pieces, const std::string& output, const WriteHooks& hooks = {});

/// Where the merge reads one piece's bytes (a .vdb file as lskit build --shard writes it) from
/// when they are not a file: memory, or another process (the MPI build sends each rank's piece
/// to rank 0 through such a stream, so that no file system is shared).
struct PieceStream {
    std::string name; ///< how errors name the piece ("rank 2 of 3's piece", a path)
    /// A new stream over the piece's bytes, positioned at byte 0. It must seek (seekg, tellg,
    /// also to the end) and read; the merge opens it twice: once to find the piece's parts, once
    /// to read it front to back. A stream that cannot read its bytes sets failbit or throws.
    std::function<std::unique_ptr<std::istream>()> open;
    /// When set, the stream holds the piece's head (SplitPiece::head: no leaf buffers in its
    /// float grids) and this writes grid `grid`'s leaf buffers (the bytes the whole piece holds
    /// there) to `os` where the merge needs them; it writes nothing for a grid whose buffers are
    /// in the head. It may throw (the merge stops, nothing is written).
    std::function<void(std::size_t grid, std::ostream& os)> leaves;
};

/// A piece written in two parts, for a merge that gets the leaves after the topologies (the MPI
/// build: the ranks' heads are small and travel first, so that rank 0 can write the file's
/// head and topology, then its own leaves straight into the file, while the other ranks still
/// compress theirs). `head` is the piece as writeVdb(grids, options with seekable) writes it,
/// except that each float grid's leaf buffers are left out (its block ends where it starts), with
/// the content UUID of those bytes; `leaves[g]` writes grid g's leaf buffers — the bytes the head
/// leaves out — to any stream (empty for a grid whose buffers are in the head). The writers refer
/// to `grids`' trees, which must outlive them.
struct SplitPiece {
    VdbBytes head;
    std::vector<std::function<void(std::ostream& os)>> leaves;
};

/// Splits `grids` (a piece's, as lskit build --shard writes them) as SplitPiece says; throws
/// IoError("<memory>") when OpenVDB fails, std::bad_alloc when memory runs out. With
/// `consumeTrees` each float grid's leaf writer frees the grid's tree as it goes (its 128³ nodes
/// taken out a few thousand leaves at a time, written, freed: the same bytes), so that the
/// buffers the bytes go to reuse that memory instead of fresh pages; the trees are then left
/// without those nodes (for a caller that holds the grids only to write them: an MPI rank).
SplitPiece writeSplitPiece(const openvdb::GridCPtrVec& grids, const VdbWriteOptions& options, bool consumeTrees = false);

/// mergeVdbPieces() over streams: the same checks (except validateVdbLayout's, which needs a
/// file: a truncated or damaged stream fails the content-UUID check), the same bytes, the same
/// errors, naming the pieces by PieceStream::name. Memory: a 1 MiB buffer, and whatever the
/// streams hold.
MergeStats mergeVdbPieceStreams(const std::vector<PieceStream>& pieces, const std::string& output, const WriteHooks& hooks = {});

} // namespace lskit

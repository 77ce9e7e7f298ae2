// SPDX-License-Identifier: Apache-2.0
// lskit/vdb_io.h — reading .vdb files and writing them atomically.
//
// Writes go through writeAtomically() (atomic_file.h): a temporary file beside the target,
// flushed to disk and renamed over it, so a reader never sees a partial file and an existing
// target is left untouched on failure. (This header still includes atomic_file.h and
// openvdb_init.h for the code that found writeAtomically() and initializeOpenVdb() here.)
#pragma once

#include "lskit/atomic_file.h"
#include "lskit/openvdb_init.h"

#include <openvdb/openvdb.h>

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

namespace lskit {

struct VdbContents {
    openvdb::GridPtrVec grids;
    openvdb::MetaMap::Ptr metadata; ///< file-level metadata
};

/// Reads every grid of a .vdb file. Throws IoError when the file cannot be opened, BadFileError
/// when it is not a VDB file or is truncated or corrupt.
VdbContents readVdb(const std::string& path);

/// The grid named `name` in `contents` (the first grid when `name` is empty). Throws
/// BadFileError listing the grids present when there is no such grid.
openvdb::GridBase::Ptr findGrid(const VdbContents& contents, const std::string& name, const std::string& path);

/// `grid` as a FloatGrid level set, for verbs that need one. Throws BadFileError naming the
/// file, the grid, and what it is instead (another value type, a fog volume or another class).
openvdb::FloatGrid::Ptr requireLevelSet(const openvdb::GridBase::Ptr& grid, const std::string& path);

/// Optional hooks of a write: `interrupted` is polled about every megabyte written (true: the
/// write stops, the temporary file is removed and Interrupted is thrown); `progress` gets an
/// estimate of the fraction written, in [0, 1] (the compressed size is not known in advance).
/// `tempFile` is told the temporary file's path before anything is written to it, for a caller
/// that must be able to remove it itself (the CLI does when a signal's grace period runs out).
struct WriteHooks {
    std::function<bool()> interrupted;
    std::function<void(double fraction)> progress;
    std::function<void(const std::string& tempPath)> tempFile;
};

/// How voxel data are stored in the file. Every OpenVDB reader (Houdini, Blender, vdb_print,
/// pyopenvdb) reads all four.
enum class VdbCodec {
    Blosc,  ///< OpenVDB's default: only active values (inactive ±background as a bit mask), LZ4 via blosc
    Zip,    ///< only active values, zlib (smaller for smooth data, many times slower to write)
    Active, ///< only active values, uncompressed: the fastest to write; for full-precision level
            ///< sets (whose low mantissa bits are noise) within ~7 % of blosc's size
    None,   ///< every value of every leaf, uncompressed
};

/// Parses "blosc", "zip", "active" or "none"; throws InputError naming the accepted words.
VdbCodec parseVdbCodec(const std::string& word);
/// The word parseVdbCodec() accepts for `codec`.
const char* vdbCodecName(VdbCodec codec);

struct VdbWriteOptions {
    VdbCodec codec = VdbCodec::Blosc;
    /// Store the float grids' values as 16-bit half floats (Grid::setSaveFloatAsHalf, applied to
    /// shallow copies: the caller's grids are not modified). Relative rounding error ≤ 2⁻¹¹ of
    /// each value (normal halves; level-set values are a few voxels, far from half's limits).
    bool half = false;
    /// OpenVDB's seekable layout (io::File's): each grid descriptor holds the byte offsets of its
    /// grid, its leaf buffers and its end. Pieces of a build (shard.h) are written so, for the
    /// merge (vdb_merge.h) to find their parts without decoding them; writeVdbStream() needs a
    /// seekable stream for it. The header UUID is the content UUID all the same.
    bool seekable = false;
    /// The leaf buffers of a level set written as it was built (leaf_stream.h): for the grid
    /// they are bound to, whose leaves hold only their masks, the bytes come from there. Not
    /// owned: it must outlive the write.
    const class LeafStream* leaves = nullptr;
};

/// Writes `grids` (and file metadata) to `path` atomically, in OpenVDB's standard file format,
/// reproducibly: the header's UUID is the content UUID (content_uuid.h) of the file's other
/// bytes instead of OpenVDB's random one, so the same grids and options give the same bytes:
/// the bytes io::Stream writes, except that the optional "file_delayed_load" grid metadata (a
/// reader-side shortcut that costs the writer a second compression of every leaf) is left out.
/// Every grid gets the statistics metadata that readers show without loading voxels
/// (file_bbox_min, file_bbox_max in index space, file_mem_bytes, file_voxel_count,
/// file_compression), computed by OpenVDB's Grid::addStatsMetadata as io::Stream does. The leaves of float grids
/// are compressed in parallel (TBB) and written in order; any other grid type goes through
/// OpenVDB's serial writer. Throws IoError (nothing written, an existing file untouched) when the
/// directory is missing or unwritable, the path is a directory, or the disk is full.
/// Interrupted when hooks.interrupted says so.
void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids,
              const openvdb::MetaMap& fileMetadata = openvdb::MetaMap(), const VdbWriteOptions& options = {},
              const WriteHooks& hooks = {});

/// The same bytes written to `os` (no atomic rename, no fsync): for tests and in-memory use.
/// Throws IoError("<stream>", ...) when OpenVDB fails.
void writeVdbStream(std::ostream& os, const openvdb::GridCPtrVec& grids,
                    const openvdb::MetaMap& fileMetadata = openvdb::MetaMap(), const VdbWriteOptions& options = {});

/// A fog volume made from a level set, for renderers that want a density (Blender, Houdini's
/// volume shaders): a deep copy of `sdf` turned by openvdb::tools::sdfToFogVolume into density
/// 0 outside and on the surface (inactive), −φ/background in the inner half of the band (a linear
/// ramp from 0 at the surface towards 1, active) and 1 in the interior (active tiles); background
/// 0; named `name`, class fog volume, same transform and metadata.
/// The level set is not changed.
openvdb::FloatGrid::Ptr makeFogVolume(const openvdb::FloatGrid& sdf, const std::string& name = "density");

} // namespace lskit

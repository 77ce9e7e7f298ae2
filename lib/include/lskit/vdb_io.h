// lskit/vdb_io.h — reading .vdb files and writing them atomically.
//
// Writes go to a temporary file beside the target (same directory, so the final rename is
// atomic), are flushed to disk, and then renamed over the target. On any failure the temporary
// file is removed and an existing target is left untouched: a reader never sees a partial file.
#pragma once

#include <openvdb/openvdb.h>

#include <functional>
#include <string>
#include <vector>

namespace lskit {

/// Calls openvdb::initialize() once (thread-safe; every lskit entry point that touches files
/// calls it).
void initializeOpenVdb();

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

/// Writes `grids` (and file metadata) to `path` atomically. Throws IoError (nothing written,
/// an existing file untouched) when the directory is missing or unwritable, the path is a
/// directory, or the disk is full; Interrupted when hooks.interrupted says so.
void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids,
              const openvdb::MetaMap& fileMetadata = openvdb::MetaMap(), const WriteHooks& hooks = {});

/// Runs `writer(tempPath)` and renames the temporary file to `path` when it returns normally;
/// removes the temporary file when it throws (and rethrows). Shared by every lskit output.
void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& writer);

} // namespace lskit

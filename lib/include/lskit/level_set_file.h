// SPDX-License-Identifier: Apache-2.0
// lskit/level_set_file.h — the .vdb file of a built level set: the level set, its derived grids,
// an optional fog volume, stored with a chosen codec and precision.
//
// One call for every front end that writes a build's result (`lskit build -o`, the Python
// module's Grid.write), so that the same options give the same bytes whichever wrote them.
#pragma once

#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <string>

namespace lskit {

struct LevelSetFileOptions {
    /// Codec and half-float storage of every grid (vdb_io.h).
    VdbWriteOptions vdb;
    /// Also write a fog volume named "density" made from the level set (makeFogVolume), last.
    bool fog = false;
};

/// The grids of the file, in file order: `grids` (the level set first, then any derived grids,
/// as deriveSceneGrids leaves them) and, with options.fog, makeFogVolume(level set, "density").
/// Throws InputError when grids is empty or grids[0] is not a FloatGrid.
openvdb::GridCPtrVec levelSetFileGrids(const openvdb::GridPtrVec& grids, const LevelSetFileOptions& options);

/// Writes levelSetFileGrids(grids, options) to `path` with writeVdb (atomic; no file metadata).
/// Throws as writeVdb does (IoError, Interrupted) and as levelSetFileGrids.
void writeLevelSetFile(const std::string& path, const openvdb::GridPtrVec& grids, const LevelSetFileOptions& options,
                       const WriteHooks& hooks = {});

} // namespace lskit

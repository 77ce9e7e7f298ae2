// SPDX-License-Identifier: Apache-2.0
// The .vdb file of a built level set (see lskit/level_set_file.h).
#include "lskit/level_set_file.h"

#include "lskit/error.h"

namespace lskit {

openvdb::GridCPtrVec levelSetFileGrids(const openvdb::GridPtrVec& grids, const LevelSetFileOptions& options)
{
    if (grids.empty()) throw InputError("a level-set file needs a level set: no grids given");
    const auto sdf = openvdb::gridConstPtrCast<openvdb::FloatGrid>(grids.front());
    if (!sdf) throw InputError("a level-set file starts with a float level set, got a " + grids.front()->valueType() + " grid");
    openvdb::GridCPtrVec out(grids.begin(), grids.end());
    if (options.fog) out.push_back(makeFogVolume(*sdf, "density"));
    return out;
}

void writeLevelSetFile(const std::string& path, const openvdb::GridPtrVec& grids, const LevelSetFileOptions& options,
                       const WriteHooks& hooks)
{
    const openvdb::GridCPtrVec out = levelSetFileGrids(grids, options);
    writeVdb(path, out, openvdb::MetaMap(), options.vdb, hooks);
}

} // namespace lskit

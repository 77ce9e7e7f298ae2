// SPDX-License-Identifier: Apache-2.0
// Grid selection shared by the verbs that read a .vdb file (mesh, glyphs, render, analyze): see cli.h.
#include "cli.h"

#include "lskit/error.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

namespace lskit::cli {

openvdb::FloatGrid::Ptr levelSetGrid(const VdbContents& c, const std::string& name, const std::string& path)
{
    openvdb::GridBase::Ptr g;
    if (name.empty()) {
        for (const auto& x : c.grids)
            if (x->isType<openvdb::FloatGrid>() && x->getGridClass() == openvdb::GRID_LEVEL_SET) {
                g = x;
                break;
            }
        if (!g) g = findGrid(c, "", path);
    } else
        g = findGrid(c, name, path);
    auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
    if (!f) throw BadFileError(path, "grid \"" + g->getName() + "\" is a " + g->valueType() + " grid; a float grid is needed");
    return f;
}

openvdb::FloatGrid::Ptr floatGrid(const VdbContents& c, const std::string& name, const std::string& path)
{
    auto g = findGrid(c, name, path);
    auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
    if (!f) throw BadFileError(path, "grid \"" + name + "\" is a " + g->valueType() + " grid; a float grid is needed");
    return f;
}

} // namespace lskit::cli

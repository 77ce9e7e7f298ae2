// SPDX-License-Identifier: Apache-2.0
// Picking the level set of a file and merging derived grids into its grids (see lskit/analyze.h).
#include "lskit/analyze.h"

#include "lskit/error.h"

#include <algorithm>
#include <set>

namespace lskit {

namespace {

std::string describeGrids(const openvdb::GridPtrVec& grids)
{
    if (grids.empty()) return "the file has no grids";
    std::string s = "grids present:";
    for (const auto& g : grids)
        s += " \"" + g->getName() + "\" (" + g->valueType() + ", "
             + openvdb::GridBase::gridClassToString(g->getGridClass()) + ")";
    return s;
}

} // namespace

openvdb::FloatGrid::Ptr findLevelSet(const openvdb::GridPtrVec& grids, const std::string& name,
                                     const std::string& path)
{
    if (name.empty()) {
        for (const auto& g : grids)
            if (g && g->getGridClass() == openvdb::GRID_LEVEL_SET)
                if (auto fg = openvdb::gridPtrCast<openvdb::FloatGrid>(g)) return fg;
        throw BadFileError(path, "no float level-set grid to analyze; " + describeGrids(grids));
    }
    for (const auto& g : grids) {
        if (!g || g->getName() != name) continue;
        auto fg = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (!fg || g->getGridClass() != openvdb::GRID_LEVEL_SET)
            throw BadFileError(path, "grid \"" + name + "\" is not a float level set (it is " + g->valueType() + ", class "
                                         + openvdb::GridBase::gridClassToString(g->getGridClass()) + "); "
                                         + describeGrids(grids));
        return fg;
    }
    throw BadFileError(path, "no grid named \"" + name + "\"; " + describeGrids(grids));
}

std::vector<std::string> addDerivedGrids(openvdb::GridPtrVec& grids, const openvdb::GridPtrVec& derived,
                                         const std::string& surfaceName)
{
    std::set<std::string> seen;
    for (const auto& d : derived) {
        if (d->getName() == surfaceName)
            throw InputError("the level set is named \"" + surfaceName
                             + "\", like a derived grid; writing it would replace the surface (rename the level set)");
        if (!seen.insert(d->getName()).second)
            throw InputError("two derived grids are both named \"" + d->getName() + "\"");
    }
    std::vector<std::string> replaced;
    for (const auto& d : derived) {
        bool done = false;
        for (auto it = grids.begin(); it != grids.end();) {
            if ((*it)->getName() != d->getName()) {
                ++it;
                continue;
            }
            if (!done) {
                *it = d;
                done = true;
                replaced.push_back(d->getName());
                ++it;
            } else {
                it = grids.erase(it);
            }
        }
        if (!done) grids.push_back(d);
    }
    return replaced;
}

} // namespace lskit

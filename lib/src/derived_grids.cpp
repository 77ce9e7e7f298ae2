// SPDX-License-Identifier: Apache-2.0
// Derived grids of a built scene on a band wide enough for their stencils (see lskit/derived_grids.h).
// Moved here from the CLI's build verb (issue 12's deriveGrids) so the Python module shares it.
#include "lskit/derived_grids.h"

#include "lskit/analyze.h"
#include "lskit/build.h"

#include <openvdb/tools/Prune.h>

namespace lskit {

namespace {

/// Restricts a derived grid computed on a wider band to the active voxels of `mask`: values off
/// them set to zero (inactive) and pruned.
template <typename GridT>
void restrictTo(GridT& g, const openvdb::FloatGrid& mask)
{
    g.tree().topologyIntersection(mask.tree());
    for (auto leaf = g.tree().beginLeaf(); leaf; ++leaf)
        for (auto it = leaf->beginValueOff(); it; ++it) leaf->setValueOnly(it.pos(), typename GridT::ValueType(0.0f));
    openvdb::tools::pruneInactive(g.tree());
}

} // namespace

int deriveSceneGrids(openvdb::GridPtrVec& grids, const openvdb::FloatGrid::Ptr& grid, const Scene& scene,
                     const std::vector<Operator>& ops, const OperatorSettings& settings, double voxelSize,
                     std::function<bool()> interrupted, const RasterSettings::ProgressFn& progress)
{
    const double band = grid->background() / grid->voxelSize()[0];
    const int need = fullCoverageHalfWidth(settings.scheme, ops);
    openvdb::FloatGrid::Ptr source = grid;
    // The band is stored as a float background: 3 voxels may read 2.9999999 or 3.0000001.
    const bool widen = band + 1e-3 < need;
    if (widen) {
        source = buildScene(scene, nullptr, voxelSize, double(need), std::move(interrupted), progress);
        source->setName(grid->getName());
    }
    openvdb::GridPtrVec derived = computeOperators(*source, ops, settings);
    if (source != grid) {
        for (auto& g : derived) {
            if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g)) restrictTo(*f, *grid);
            else if (auto v = openvdb::gridPtrCast<openvdb::Vec3fGrid>(g)) restrictTo(*v, *grid);
        }
    }
    addDerivedGrids(grids, derived, grid->getName());
    return widen ? need : 0;
}

} // namespace lskit

#include "lskit/redistance.h"

#include "lskit/error.h"
#include "lskit/rasterize.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

namespace lskit {

void trimToBand(openvdb::FloatGrid& grid, float bg)
{
    using TreeT = openvdb::FloatTree;
    openvdb::tree::LeafManager<TreeT> leaves(grid.tree());
    leaves.foreach([bg](TreeT::LeafNodeType& leaf, size_t) {
        float* data = leaf.buffer().data();
        for (openvdb::Index n = 0; n < TreeT::LeafNodeType::SIZE; ++n) {
            const float v = data[n];
            if (leaf.isValueOn(n) && std::abs(v) < bg) continue;
            data[n] = std::signbit(v) ? -bg : bg;
            leaf.setValueOff(n);
        }
    });
    openvdb::tools::changeLevelSetBackground(grid.tree(), bg);
    openvdb::tools::pruneLevelSet(grid.tree());
}

openvdb::FloatGrid::Ptr redistance(const openvdb::FloatGrid& grid, double halfWidth)
{
    const double vs = grid.voxelSize()[0];
    const float bg = bandBackground(vs, halfWidth);
    if (grid.activeVoxelCount() == 0) {
        auto out = grid.deepCopy();
        trimToBand(*out, bg);
        return out;
    }
    openvdb::FloatGrid::Ptr out = openvdb::tools::sdfToSdf(grid, 0.f, 1);
    if (!out) throw Error("redistancing failed (fast sweeping returned no grid)");
    out->setTransform(grid.transform().copy());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    out->setName(grid.getName());
    trimToBand(*out, bg);
    return out;
}

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
#include "lskit/csg.h"

#include "lskit/error.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <atomic>

namespace lskit {

void csgCombine(openvdb::FloatGrid& a, openvdb::FloatGrid& b, CsgOp op, double k, bool prune,
                const std::function<bool()>& interrupted)
{
    if (a.transform() != b.transform())
        throw InputError("CSG of grids with different transforms (voxel sizes or offsets)");
    if (a.background() != b.background())
        throw InputError("CSG of grids with different narrow-band widths (backgrounds)");

    if (k <= 0) {
        switch (op) {
        case CsgOp::Union: openvdb::tools::csgUnion(a, b, prune); break;
        case CsgOp::Intersection: openvdb::tools::csgIntersection(a, b, prune); break;
        case CsgOp::Difference: openvdb::tools::csgDifference(a, b, prune); break;
        }
        return;
    }

    // Smooth: evaluate on the union of both active sets. Voxels of `a` activated by the topology
    // union hold a's clamped (±background) value, which is what the blend needs there.
    using TreeT = openvdb::FloatTree;
    const float bg = a.background();
    a.tree().topologyUnion(b.tree());
    const TreeT& bt = b.constTree();
    openvdb::tree::LeafManager<TreeT> leaves(a.tree());
    std::atomic<bool> stop{false};
    leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t) {
        if (stop.load(std::memory_order_relaxed)) return;
        if (interrupted && interrupted()) {
            stop = true;
            return;
        }
        const TreeT::LeafNodeType* bl = bt.probeConstLeaf(leaf.origin());
        const float bTile = bl ? 0.f : bt.getValue(leaf.origin());
        float* data = leaf.buffer().data();
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const openvdb::Index n = it.pos();
            const double va = data[n];
            const double vb = bl ? bl->getValue(n) : bTile;
            const float v = float(combine(op, va, vb, k));
            data[n] = v;
            if (!(std::abs(v) < bg)) {
                data[n] = std::signbit(v) ? -bg : bg;
                leaf.setValueOff(n);
            }
        }
    });
    if (stop) throw Interrupted();
    // Tiles: where both are tiles the blend of two ±bg constants keeps the sharp sign.
    if (prune) openvdb::tools::pruneLevelSet(a.tree());
    b.clear();
}

} // namespace lskit

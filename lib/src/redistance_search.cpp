// SPDX-License-Identifier: Apache-2.0
#include "redistance_search.h"

#include "lskit/error.h"
#include "lskit/rasterize.h"

#include <openvdb/tree/LeafManager.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>

namespace lskit {

namespace {

glm::dvec3 gradient(const Field& f, const glm::dvec3& x, double h)
{
    return glm::dvec3(f(x + glm::dvec3(h, 0, 0)) - f(x - glm::dvec3(h, 0, 0)),
                      f(x + glm::dvec3(0, h, 0)) - f(x - glm::dvec3(0, h, 0)),
                      f(x + glm::dvec3(0, 0, h)) - f(x - glm::dvec3(0, 0, h))) / (2 * h);
}

} // namespace

void detail::redistanceWithSearch(openvdb::FloatGrid& grid, const Field& field, const FootSearch& search,
                                  double halfWidth, const std::function<bool()>& interrupted,
                                  const std::function<void(double)>& progress)
{
    using TreeT = openvdb::FloatTree;
    using VecTreeT = openvdb::Vec3fTree;
    const double vs = grid.voxelSize()[0];
    const openvdb::math::Transform& xform = grid.transform();
    const float bg = bandBackground(vs, halfWidth);
    const double bandWidth = double(bg);
    auto worldOf = [&](const openvdb::Coord& c) {
        const openvdb::Vec3d w = xform.indexToWorld(c);
        return glm::dvec3(w.x(), w.y(), w.z());
    };

    // Pass 1: the foot point of every voxel that may be in the band, stored as the offset
    // x − p (float keeps it to ~1e-7 of its length). A voxel whose foot point is not found keeps
    // the first-order estimate f/|∇f| and stores no foot point (marked inactive).
    VecTreeT feet(grid.tree(), openvdb::Vec3f(0.f), openvdb::TopologyCopy());
    // Interruption and progress, per leaf: pass 1 (the foot points) is nearly all the work.
    std::atomic<bool> stop{false};
    std::size_t done = 0; // guarded by progressMutex
    std::mutex progressMutex;
    auto poll = [&]() {
        if (stop.load(std::memory_order_relaxed)) return true;
        if (interrupted && interrupted()) {
            stop = true;
            return true;
        }
        return false;
    };
    {
        openvdb::tree::LeafManager<TreeT> leaves(grid.tree());
        const std::size_t leafCount = leaves.leafCount();
        const std::size_t step = std::max<std::size_t>(1, leafCount / 1000);
        if (progress) progress(0.0);
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t) {
            if (poll()) return;
            if (progress) {
                std::lock_guard<std::mutex> lock(progressMutex);
                if (++done % step == 0) progress(0.95 * double(done) / double(leafCount));
            }
            float* data = leaf.buffer().data();
            VecTreeT::LeafNodeType* fl = feet.probeLeaf(leaf.origin());
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const glm::dvec3 p = worldOf(it.getCoord());
                const double f = field(p);
                fl->setValueOff(it.pos());
                // The field is 1-Lipschitz: |f| ≥ band means the distance is too.
                if (std::abs(f) >= bandWidth) {
                    data[it.pos()] = std::signbit(f) ? -bg : bg;
                    continue;
                }
                glm::dvec3 x;
                if (search.fromCentre(p, x)) {
                    data[it.pos()] = float(std::copysign(glm::length(p - x), f));
                    const glm::dvec3 off = x - p;
                    fl->setValueOn(it.pos(), openvdb::Vec3f(float(off.x), float(off.y), float(off.z)));
                } else {
                    const glm::dvec3 g = gradient(field, p, 1e-4 * vs);
                    const double gl = glm::length(g);
                    data[it.pos()] = float(gl > 1e-12 ? f / gl : f);
                }
            }
        });
    }
    // Pass 2: the iteration can find a closest point that is only locally nearest (near creases
    // and the medial axis there are several candidate feet), or none. A neighbour's foot point is
    // also on the surface, so the distance is at most |p − x_q| for each of the 26 neighbours q;
    // when one is nearer than the voxel's own foot (or the voxel has none), the iteration is run
    // again from it, which finds the foot on that neighbour's sheet or crease.
    if (stop) throw Interrupted();
    openvdb::FloatTree result(grid.tree());
    {
        openvdb::tree::LeafManager<TreeT> leaves(result);
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t) {
            if (poll()) return;
            openvdb::tree::ValueAccessor<const VecTreeT> facc(feet);
            // `result` is a copy of the pass-1 grid: each voxel reads its own pass-1 value before
            // overwriting it, and the neighbours' feet come from `feet`, not from these values.
            float* data = leaf.buffer().data();
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const float v = data[it.pos()];
                if (!(std::abs(v) < bg)) continue;
                const openvdb::Coord c = it.getCoord();
                openvdb::Vec3f own;
                const bool hasOwn = facc.probeValue(c, own);
                double best = hasOwn ? std::abs(double(v)) : std::numeric_limits<double>::infinity();
                glm::dvec3 bestOff(0.0);
                for (int dx = -1; dx <= 1; ++dx)
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dz = -1; dz <= 1; ++dz) {
                            if (!(dx | dy | dz)) continue;
                            const openvdb::Coord q = c.offsetBy(dx, dy, dz);
                            openvdb::Vec3f off;
                            if (!facc.probeValue(q, off)) continue;
                            const glm::dvec3 r(dx * vs + off.x(), dy * vs + off.y(), dz * vs + off.z());
                            const double d = glm::length(r);
                            if (d < best) {
                                best = d;
                                bestOff = r;
                            }
                        }
                if (!std::isfinite(best)) continue; // no foot near: keep the first-order estimate
                // Re-run from the nearer neighbour's foot when it beats the own one by more
                // than float noise (1e-4 voxel), or when the voxel has none.
                if (!hasOwn || best < std::abs(double(v)) - 1e-4 * vs) {
                    const glm::dvec3 p = worldOf(c);
                    glm::dvec3 x;
                    if (search.fromSeed(p, p + bestOff, x)) best = std::min(best, glm::length(p - x));
                    // Without a converged foot of its own or from the neighbour's, the voxel keeps
                    // its first-order estimate f/|∇f| (exact where the field is a distance, e.g.
                    // off a box's corner, where three sheets meet); a neighbour's foot alone is
                    // only an upper bound.
                    else if (!hasOwn) continue;
                }
                data[it.pos()] = float(std::copysign(best, double(v)));
            }
        });
    }
    if (stop) throw Interrupted();
    grid.tree().clear();
    grid.tree().merge(result);
    trimToBand(grid, bg);
    if (progress) progress(1.0);
}

} // namespace lskit

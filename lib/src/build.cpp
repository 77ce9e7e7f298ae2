#include "lskit/build.h"

#include "lskit/csg.h"
#include "lskit/error.h"
#include "lskit/redistance.h"

#include <openvdb/tools/Prune.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <vector>
#include <cmath>

namespace lskit {

namespace {

std::size_t csgOperationCount(const Shape& s)
{
    if (s.isLeaf()) return 0;
    std::size_t n = s.children.size() - 1;
    for (const Shape& c : s.children) n += csgOperationCount(c);
    return n;
}

openvdb::FloatGrid::Ptr compose(const Shape& s, const RasterSettings& settings);

/// Sharp union (or intersection) of children [begin, end): the children are built and combined
/// in parallel by a deterministic reduction (the split does not depend on the thread count), with
/// pruning left to the caller. min and max are exact, so the result does not depend on the order.
openvdb::FloatGrid::Ptr reduceSharp(const Shape& s, std::size_t begin, std::size_t end, CsgOp op,
                                    const RasterSettings& settings)
{
    using Ptr = openvdb::FloatGrid::Ptr;
    // Combine spatial neighbours first (children in Morton order of their bounds' centres), so the
    // partial results of the reduction stay compact: for 10,000 random spheres this keeps the
    // peak memory near that of the final grid instead of several grids spanning the whole scene.
    std::vector<std::size_t> order(end - begin);
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = begin + i;
    if (order.size() > 2) {
        const Bounds all = s.bounds();
        std::vector<std::uint64_t> key(s.children.size(), 0);
        for (std::size_t i : order) {
            const Bounds b = s.children[i].bounds();
            if (!b.isFinite() || !all.isFinite()) continue;
            const glm::dvec3 c = (0.5 * (b.min + b.max) - all.min) / glm::max(all.extent(), glm::dvec3(1e-300));
            std::uint64_t k = 0;
            const std::uint64_t q[3] = {std::uint64_t(std::clamp(c.x, 0.0, 1.0) * 1048575.0),
                                        std::uint64_t(std::clamp(c.y, 0.0, 1.0) * 1048575.0),
                                        std::uint64_t(std::clamp(c.z, 0.0, 1.0) * 1048575.0)};
            for (int bit = 19; bit >= 0; --bit)
                for (int a = 0; a < 3; ++a) k = (k << 1) | ((q[a] >> bit) & 1);
            key[i] = k;
        }
        std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return key[a] < key[b]; });
    }
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, order.size(), 4), Ptr(),
        [&](const tbb::blocked_range<std::size_t>& r, Ptr acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                Ptr g = compose(s.children[order[i]], settings);
                if (!acc) acc = g;
                else csgCombine(*acc, *g, op, 0, /*prune=*/false);
            }
            return acc;
        },
        [&](Ptr a, Ptr b) {
            if (!a) return b;
            if (b) csgCombine(*a, *b, op, 0, /*prune=*/false);
            return a;
        });
}

openvdb::FloatGrid::Ptr compose(const Shape& s, const RasterSettings& settings)
{
    if (settings.interrupted && settings.interrupted()) throw Interrupted();
    if (s.isLeaf()) {
        const PlacedPrimitive& p = s.leaf();
        if (p.exact()) return rasterize(p, settings);
        // A bound, not a distance: its band {|φ₀| < w} contains the true band. Redistance it.
        openvdb::FloatGrid::Ptr g = rasterize(p, settings);
        redistanceToField(*g, [&p](const glm::dvec3& x) { return p.distance(x); }, settings.halfWidth);
        return g;
    }
    RasterSettings childSettings = settings;
    if (s.blend > 0) {
        // Widen the children's band (in whole voxels, plus one for safety) for the blend.
        childSettings.halfWidth =
            settings.halfWidth + std::ceil(smoothBlendMargin(s.blend) / settings.voxelSize) + 1;
    }
    // Children only matter where this node's solid can be in the band: clip them to its bounds
    // (grown by their band). This is what lets an unbounded child (a half-space, a cylinder)
    // take part in an intersection or difference with a bounded shape without a domain: outside
    // the node's bounds the result is outside the band whatever the clipped child holds there.
    const Bounds roi = s.bounds().expanded((childSettings.halfWidth + 2) * settings.voxelSize);
    childSettings.domain = settings.domain.intersected(roi);
    if (s.blend <= 0) {
        // Sharp: a ∪ b ∪ c … and a ∩ b ∩ c … by parallel reduction; a − b − c … = a − (b ∪ c ∪ …).
        openvdb::FloatGrid::Ptr acc;
        if (s.op() == CsgOp::Difference) {
            acc = compose(s.children.front(), childSettings);
            openvdb::FloatGrid::Ptr rest = reduceSharp(s, 1, s.children.size(), CsgOp::Union, childSettings);
            csgCombine(*acc, *rest, CsgOp::Difference, 0, false);
        } else {
            acc = reduceSharp(s, 0, s.children.size(), s.op(), childSettings);
        }
        openvdb::tools::pruneLevelSet(acc->tree());
        return acc;
    }
    openvdb::FloatGrid::Ptr acc = compose(s.children.front(), childSettings);
    for (std::size_t i = 1; i < s.children.size(); ++i) {
        openvdb::FloatGrid::Ptr g = compose(s.children[i], childSettings);
        csgCombine(*acc, *g, s.op(), s.blend);
    }
    {
        redistanceToField(*acc, [&s](const glm::dvec3& x) { return s.evaluate(x); }, settings.halfWidth);
    }
    return acc;
}

} // namespace

const char* versionString() { return "lskit " LSKIT_VERSION; }

openvdb::FloatGrid::Ptr buildLevelSet(const Shape& shape, const RasterSettings& settings, BuildStats* stats)
{
    const auto t0 = std::chrono::steady_clock::now();
    BuildStats local;
    openvdb::FloatGrid::Ptr g = compose(shape, settings);
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    local.leafShapes = shape.leafCount();
    local.csgOperations = csgOperationCount(shape);
    local.redistanced = shape.needsRedistance();
    local.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (stats) *stats = local;
    return g;
}

openvdb::FloatGrid::Ptr buildScene(const Scene& scene, BuildStats* stats, double vsOverride, double hwOverride,
                                   std::function<bool()> interrupted)
{
    RasterSettings s;
    s.voxelSize = vsOverride > 0 ? vsOverride : scene.voxelSize;
    s.halfWidth = hwOverride > 0 ? hwOverride : scene.halfWidth;
    if (scene.domain) s.domain = *scene.domain;
    s.interrupted = std::move(interrupted);
    BuildStats local;
    openvdb::FloatGrid::Ptr g = buildLevelSet(scene.shape, s, &local);
    if (g->activeVoxelCount() == 0)
        throw SceneError(scene.fileName, "/shape",
                         scene.domain ? "the surface does not cross the domain: the level set would be empty"
                                      : "the level set is empty (the shape has no surface)");
    g->setName(scene.name);
    g->setCreator(versionString());
    g->insertMeta("lskit_scene", openvdb::StringMetadata(scene.text));
    g->insertMeta("lskit_redistanced", openvdb::BoolMetadata(local.redistanced));
    if (stats) *stats = local;
    return g;
}

} // namespace lskit

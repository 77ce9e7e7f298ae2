#include "lskit/build.h"

#include "lskit/csg.h"
#include "lskit/error.h"
#include "lskit/redistance.h"

#include <chrono>
#include <cmath>

namespace lskit {

namespace {

openvdb::FloatGrid::Ptr compose(const Shape& s, const RasterSettings& settings, BuildStats& stats)
{
    if (settings.interrupted && settings.interrupted()) throw Interrupted();
    if (s.isLeaf()) {
        ++stats.leafShapes;
        const PlacedPrimitive& p = s.leaf();
        if (p.exact()) return rasterize(p, settings);
        // A bound, not a distance: its band {|φ₀| < w} contains the true band. Redistance it.
        stats.redistanced = true;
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
    openvdb::FloatGrid::Ptr acc = compose(s.children.front(), childSettings, stats);
    for (std::size_t i = 1; i < s.children.size(); ++i) {
        openvdb::FloatGrid::Ptr g = compose(s.children[i], childSettings, stats);
        csgCombine(*acc, *g, s.op(), s.blend);
        ++stats.csgOperations;
    }
    if (s.blend > 0) {
        stats.redistanced = true;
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
    openvdb::FloatGrid::Ptr g = compose(shape, settings, local);
    g->setGridClass(openvdb::GRID_LEVEL_SET);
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

// SPDX-License-Identifier: Apache-2.0
#include "lskit/build.h"

#include "lskit/csg.h"
#include "build_piece.h"
#include "level_set_ops_build.h"
#include "warp_build.h"
#include "lskit/error.h"
#include "lskit/redistance.h"
#include "lskit/union_raster.h"

#include <openvdb/tools/Prune.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <vector>
#include <cmath>

namespace lskit {

namespace {

/// The progress of a whole build, in work units: one per leaf rasterized, one per redistancing,
/// a quarter per grid composite. Steps report fractions of their unit; the sum goes to the
/// caller's callback as a fraction of the total. Thread-safe.
class Tracker {
public:
    Tracker(const RasterSettings::ProgressFn& out, double total) : mOut(out), mTotal(std::max(total, 1.0)) {}

    /// A callback for `weight` units of work of step `step`, taking their own fraction done.
    std::function<void(double)> unit(const char* step, double weight = 1.0)
    {
        if (!mOut) return {};
        auto last = std::make_shared<double>(0.0);
        return [this, last, step, weight](double f) {
            std::lock_guard<std::mutex> lock(mMutex);
            f = std::clamp(f, 0.0, 1.0);
            if (f > *last) {
                mDone += (f - *last) * weight;
                *last = f;
            }
            mOut(std::min(1.0, mDone / mTotal), step);
        };
    }
    /// Reports `units` of step `step` as done at once.
    void add(double units, const char* step)
    {
        if (!mOut) return;
        std::lock_guard<std::mutex> lock(mMutex);
        mDone += units;
        mOut(std::min(1.0, mDone / mTotal), step);
    }

private:
    RasterSettings::ProgressFn mOut;
    double mTotal;
    double mDone = 0;
    std::mutex mMutex;
};

constexpr double kCsgUnits = 0.25;

double workUnits(const Shape& s)
{
    if (s.isLeaf()) return s.leaf().exact() ? 1 : 2;
    if (s.isLevelSetOp()) return 1 + workUnits(s.children.front());
    if (s.isWarp()) return 2;
    double n = kCsgUnits * double(s.children.size() - 1) + (s.blend > 0 ? 1 : 0);
    for (const Shape& c : s.children) n += workUnits(c);
    return n;
}

void poll(const RasterSettings& s)
{
    if (s.interrupted && s.interrupted()) throw Interrupted();
}

/// Primitives rasterized: leaves, a `spheres` node counting each of its spheres (it is one leaf).
std::size_t primitiveCount(const Shape& s)
{
    if (s.isLeaf()) {
        if (const auto* set = std::get_if<SphereSet>(&s.leaf().primitive)) return set->size();
        return 1;
    }
    std::size_t n = 0;
    for (const Shape& c : s.children) n += primitiveCount(c);
    return n;
}

std::size_t csgOperationCount(const Shape& s)
{
    if (s.isLeaf()) return 0;
    if (s.isLevelSetOp() || s.isWarp()) return csgOperationCount(s.children.front());
    std::size_t n = s.children.size() - 1;
    for (const Shape& c : s.children) n += csgOperationCount(c);
    return n;
}

/// `whole` (in every function below) is the domain the node would have in the unsharded build:
/// settings.domain, or, in a piece of a sharded build (shard.h), the domain before the piece's
/// clip (settings.domain = whole ∩ the piece's box). Choices between two ways of building the
/// same values (the one-pass union or the composite of grids) are made with `whole`, so that a
/// piece builds its root nodes the way the whole build does.
openvdb::FloatGrid::Ptr compose(const Shape& s, const RasterSettings& settings, const Bounds& whole, Tracker& tracker);

/// Sharp union (or intersection) of the children `indices`: the children are built and combined
/// in parallel by a deterministic reduction (the split does not depend on the thread count), with
/// pruning left to the caller. min and max are exact, so the result does not depend on the order.
openvdb::FloatGrid::Ptr reduceSharp(const Shape& s, const std::vector<std::size_t>& indices, CsgOp op,
                                    const RasterSettings& settings, const Bounds& whole, Tracker& tracker)
{
    using Ptr = openvdb::FloatGrid::Ptr;
    // Combine spatial neighbours first (children in Morton order of their bounds' centres), so the
    // partial results of the reduction stay compact: for 10,000 random spheres this keeps the
    // peak memory near that of the final grid instead of several grids spanning the whole scene.
    std::vector<std::size_t> order = indices;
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
                Ptr g = compose(s.children[order[i]], settings, whole, tracker);
                if (!acc) acc = g;
                else {
                    poll(settings);
                    csgCombine(*acc, *g, op, 0, /*prune=*/false);
                    tracker.add(kCsgUnits, "CSG");
                }
            }
            return acc;
        },
        [&](Ptr a, Ptr b) {
            if (!a) return b;
            if (b) {
                poll(settings);
                csgCombine(*a, *b, op, 0, /*prune=*/false);
                tracker.add(kCsgUnits, "CSG");
            }
            return a;
        });
}

std::vector<std::size_t> indexRange(std::size_t begin, std::size_t end)
{
    std::vector<std::size_t> v;
    for (std::size_t i = begin; i < end; ++i) v.push_back(i);
    return v;
}

/// Sharp union of the children `indices`: the leaves rasterizeUnion() takes (exact, not meshes)
/// in one pass over one tree, the other children composed as grids as reduceSharp() does, and the
/// two combined: the same result as reduceSharp() of them all. When a leaf is clipped by the
/// domain of the whole build (`whole`), the whole union is composed as before.
///
/// In a piece, `settings.domain` is `whole` cut by the piece's box (its root slots grown by
/// kShardMarginVoxels), and leaves that cross that cut still go through the one pass: within the
/// piece's root slots rasterizeUnion() gives the bits of the whole build's one pass, because
/// everything it computes for a node of a slot depends on the domain only through the domain's
/// overlap with that node, which the cut does not change (the items binned to the slot, their
/// culling, the 128³ nodes' overlap test and the leaves' active masks against the clipped box).
openvdb::FloatGrid::Ptr sharpUnion(const Shape& s, const std::vector<std::size_t>& indices,
                                   const RasterSettings& settings, const Bounds& whole, Tracker& tracker)
{
    std::vector<const PlacedPrimitive*> fast;
    std::vector<std::size_t> rest;
    RasterSettings plain = settings; // (composed children are not the result)
    plain.nodeDone = nullptr;
    RasterSettings wholeSettings;
    wholeSettings.voxelSize = settings.voxelSize;
    wholeSettings.halfWidth = settings.halfWidth;
    wholeSettings.domain = whole;
    for (std::size_t i : indices) {
        const Shape& c = s.children[i];
        // A leaf clipped by the whole build's domain holds, outside it, tile signs that depend on
        // how its own tree was cut; the composite of such grids is kept exactly as it was.
        if (c.isLeaf() && !unclippedByDomain(c.leaf(), wholeSettings))
            return reduceSharp(s, indices, CsgOp::Union, plain, whole, tracker);
        if (c.isLeaf() && unionRasterizable(c.leaf())) fast.push_back(&c.leaf());
        else rest.push_back(i);
    }
    if (fast.size() < 2) return reduceSharp(s, indices, CsgOp::Union, plain, whole, tracker);
    if (!rest.empty() && settings.nodeDone)
        throw std::logic_error("sharpUnion: nodeDone with children outside the one pass (buildsInOnePass)");
    RasterSettings fs = settings;
    // The work of the leaves and of the composites the one pass replaces (see workUnits()).
    if (auto unit = tracker.unit("rasterize", double(fast.size()) + kCsgUnits * double(fast.size() - 1)))
        fs.progress = [unit](double f, const char*) { unit(f); };
    else
        fs.progress = nullptr;
    openvdb::FloatGrid::Ptr acc = detail::rasterizeUnionOfPiece(fast, fs, whole);
    if (rest.empty()) return acc;
    openvdb::FloatGrid::Ptr others = reduceSharp(s, rest, CsgOp::Union, plain, whole, tracker);
    poll(settings);
    csgCombine(*acc, *others, CsgOp::Union, 0, /*prune=*/false);
    tracker.add(kCsgUnits, "CSG");
    return acc;
}

openvdb::FloatGrid::Ptr compose(const Shape& s, const RasterSettings& settings, const Bounds& whole, Tracker& tracker)
{
    poll(settings);
    if (s.isLeaf()) {
        const PlacedPrimitive& p = s.leaf();
        RasterSettings leafSettings = settings;
        if (auto unit = tracker.unit("rasterize"))
            leafSettings.progress = [unit](double f, const char*) { unit(f); };
        else
            leafSettings.progress = nullptr;
        // A point cloud in a piece is scattered as in the whole build (rasterizeUnionOfPiece()).
        if (!p.exact() || std::holds_alternative<MeshSolid>(p.primitive)) leafSettings.nodeDone = nullptr; // (not final: see buildsInOnePass)
        openvdb::FloatGrid::Ptr g = std::holds_alternative<SphereSet>(p.primitive)
                                        ? detail::rasterizeUnionOfPiece({&p}, leafSettings, whole)
                                        : rasterize(p, leafSettings);
        if (p.exact()) return g;
        // A bound, not a distance: its band {|φ₀| < w} contains the true band. Redistance it.
        redistanceToField(*g, [&p](const glm::dvec3& x) { return p.distance(x); }, settings.halfWidth,
                          settings.interrupted, tracker.unit("redistance"));
        return g;
    }
    if (settings.nodeDone && (s.isLevelSetOp() || s.isWarp())) {
        RasterSettings plain = settings; // (their rasterizations are not the result)
        plain.nodeDone = nullptr;
        return compose(s, plain, whole, tracker);
    }
    if (s.isLevelSetOp()) {
        // Offset, shell, open, close, smooth (level_set_ops.h): the child with a wider band.
        return detail::buildLevelSetOp(
            s, settings,
            [&](const RasterSettings& cs) {
                // (The operation widens the band, not the domain; should it ever cut the domain,
                // the child is built as an unsharded build with that domain would be.)
                const bool same = cs.domain.min == settings.domain.min && cs.domain.max == settings.domain.max;
                return compose(s.children.front(), cs, same ? whole : cs.domain, tracker);
            },
            tracker.unit(s.levelSetOp().kind == LevelSetOp::Kind::Smooth ? "smooth" : "offset"));
    }
    if (s.isWarp()) {
        // Twist, bend, taper, elongate (warp.h): the warped field, rasterized and redistanced.
        RasterSettings ws = settings;
        if (auto unit = tracker.unit("rasterize")) ws.progress = [unit](double f, const char*) { unit(f); };
        else ws.progress = nullptr;
        return detail::buildWarp(s, ws, tracker.unit("redistance"));
    }
    RasterSettings childSettings = settings;
    // Only a sharp union's one pass (sharpUnion()) makes the result's nodes themselves.
    if (s.blend > 0 || s.op() != CsgOp::Union) childSettings.nodeDone = nullptr;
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
    const Bounds childWhole = whole.intersected(roi);
    if (s.blend <= 0) {
        // Sharp: a ∪ b ∪ c … and a ∩ b ∩ c … by parallel reduction; a − b − c … = a − (b ∪ c ∪ …).
        openvdb::FloatGrid::Ptr acc;
        if (s.op() == CsgOp::Difference) {
            acc = compose(s.children.front(), childSettings, childWhole, tracker);
            openvdb::FloatGrid::Ptr rest =
                sharpUnion(s, indexRange(1, s.children.size()), childSettings, childWhole, tracker);
            poll(settings);
            csgCombine(*acc, *rest, CsgOp::Difference, 0, false);
            tracker.add(kCsgUnits, "CSG");
        } else {
            const std::vector<std::size_t> all = indexRange(0, s.children.size());
            acc = s.op() == CsgOp::Union ? sharpUnion(s, all, childSettings, childWhole, tracker)
                                         : reduceSharp(s, all, s.op(), childSettings, childWhole, tracker);
        }
        poll(settings);
        openvdb::tools::pruneLevelSet(acc->tree());
        return acc;
    }
    openvdb::FloatGrid::Ptr acc = compose(s.children.front(), childSettings, childWhole, tracker);
    for (std::size_t i = 1; i < s.children.size(); ++i) {
        openvdb::FloatGrid::Ptr g = compose(s.children[i], childSettings, childWhole, tracker);
        csgCombine(*acc, *g, s.op(), s.blend, true, settings.interrupted);
        tracker.add(kCsgUnits, "CSG");
    }
    redistanceToField(*acc, [&s](const glm::dvec3& x) { return s.evaluate(x); }, settings.halfWidth,
                      settings.interrupted, tracker.unit("redistance"));
    return acc;
}

} // namespace

const char* versionString() { return "lskit " LSKIT_VERSION; }

openvdb::FloatGrid::Ptr buildLevelSet(const Shape& shape, const RasterSettings& settings, BuildStats* stats)
{
    return detail::buildLevelSetPiece(shape, settings, settings.domain, stats);
}

openvdb::FloatGrid::Ptr detail::buildLevelSetPiece(const Shape& shape, const RasterSettings& settings,
                                                   const Bounds& wholeDomain, BuildStats* stats)
{
    const auto t0 = std::chrono::steady_clock::now();
    BuildStats local;
    Tracker tracker(settings.progress, workUnits(shape));
    openvdb::FloatGrid::Ptr g = compose(shape, settings, wholeDomain, tracker);
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    local.leafShapes = primitiveCount(shape);
    local.csgOperations = csgOperationCount(shape);
    local.redistanced = shape.needsRedistance();
    local.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (stats) *stats = local;
    return g;
}

bool buildsInOnePass(const Scene& scene)
{
    const Shape& s = scene.shape;
    if (s.isLeaf()) return s.leaf().exact() && !std::holds_alternative<MeshSolid>(s.leaf().primitive);
    // compose()'s sharp union with every child taken by sharpUnion()'s one pass (and no rest).
    if (s.isLevelSetOp() || s.isWarp() || s.blend > 0 || s.op() != CsgOp::Union || s.children.size() < 2) return false;
    RasterSettings whole;
    whole.voxelSize = scene.voxelSize;
    whole.halfWidth = scene.halfWidth;
    if (scene.domain) whole.domain = *scene.domain;
    for (const Shape& c : s.children)
        if (!c.isLeaf() || !unionRasterizable(c.leaf()) || !unclippedByDomain(c.leaf(), whole)) return false;
    return true;
}

openvdb::FloatGrid::Ptr buildScene(const Scene& scene, BuildStats* stats, double vsOverride, double hwOverride,
                                   std::function<bool()> interrupted, RasterSettings::ProgressFn progress,
                                   RasterSettings::NodeFn nodeDone)
{
    RasterSettings s;
    s.voxelSize = vsOverride > 0 ? vsOverride : scene.voxelSize;
    s.halfWidth = hwOverride > 0 ? hwOverride : scene.halfWidth;
    if (scene.domain) s.domain = *scene.domain;
    s.interrupted = std::move(interrupted);
    s.progress = std::move(progress);
    if (nodeDone) {
        if (!buildsInOnePass(scene)) throw std::invalid_argument("buildScene: nodeDone for a scene not built in one pass");
        s.nodeDone = std::move(nodeDone);
    }
    BuildStats local;
    openvdb::FloatGrid::Ptr g;
    try {
        g = buildLevelSet(scene.shape, s, &local);
    } catch (const SceneError& e) {
        // Level-set operations report their node's pointer without the file name.
        if (!e.file().empty() || e.line() != 0) throw;
        throw SceneError(scene.fileName, e.pointer(), e.detail());
    }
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

// bench_scene — in-process build time of a scene file, and where the time of a big CSG goes.
//
// Loads SCENE.json once, builds it with lskit::buildScene (one warm-up, then `repeats` timed
// builds) and prints the median build time, the active voxel count and voxels per second.
//
// With --split, and when the root of the scene is a sharp CSG node over leaves (as a union of
// many spheres is), it also replays the pipeline of lib/src/build.cpp by hand to split the time
// into rasterizing the leaves and combining them, and times two other ways of combining the same
// rasterized grids (nothing in the library changes; this only measures what they would give):
//   pruned      what buildLevelSet does: a ← a ∪ bᵢ with openvdb::tools::csgUnion(a, b), which
//               prunes all of `a` after every composite (csgUnion's default prune = true);
//   prune-once  the same sequence with prune = false, and one pruneLevelSet at the end;
//   pairwise    a balanced binary reduction (grid i ∪ grid i+step), prune = false, one prune at the end.
// Each variant is checked against `pruned` (same active voxel count and values).
//
// Usage: bench_scene SCENE.json [repeats=5] [--json] [--split] [--voxel-size V]
// repeats = 0 skips the buildScene timing (with --split: only the split is measured, once).
#include "lskit/build.h"
#include "lskit/csg.h"
#include "lskit/rasterize.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Prune.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

using GridVec = std::vector<openvdb::FloatGrid::Ptr>;

/// The leaves of a CSG root rasterized as buildLevelSet's compose() does for them (children
/// clipped to the node's bounds grown by the band + 2 voxels).
GridVec rasterizeLeaves(const lskit::Shape& root, const lskit::RasterSettings& s)
{
    lskit::RasterSettings cs = s;
    cs.domain = s.domain.intersected(root.bounds().expanded((s.halfWidth + 2) * s.voxelSize));
    GridVec grids;
    grids.reserve(root.children.size());
    for (const lskit::Shape& c : root.children) grids.push_back(lskit::rasterize(c.leaf(), cs));
    return grids;
}

void composite(openvdb::FloatGrid& a, openvdb::FloatGrid& b, lskit::CsgOp op, bool prune)
{
    switch (op) {
    case lskit::CsgOp::Union: openvdb::tools::csgUnion(a, b, prune); break;
    case lskit::CsgOp::Intersection: openvdb::tools::csgIntersection(a, b, prune); break;
    case lskit::CsgOp::Difference: openvdb::tools::csgDifference(a, b, prune); break;
    }
}

openvdb::FloatGrid::Ptr sequential(GridVec g, lskit::CsgOp op, bool prune)
{
    for (std::size_t i = 1; i < g.size(); ++i) {
        composite(*g[0], *g[i], op, prune);
        g[i].reset();
    }
    if (!prune) openvdb::tools::pruneLevelSet(g[0]->tree());
    return g[0];
}

openvdb::FloatGrid::Ptr pairwise(GridVec g)
{
    for (std::size_t step = 1; step < g.size(); step *= 2)
        for (std::size_t i = 0; i + step < g.size(); i += 2 * step) {
            openvdb::tools::csgUnion(*g[i], *g[i + step], false);
            g[i + step].reset();
        }
    openvdb::tools::pruneLevelSet(g[0]->tree());
    return g[0];
}

/// Largest |a − b| over the active voxels of `a` (in voxels), and whether the active sets match.
std::pair<double, bool> compare(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b, double vs)
{
    double d = 0;
    auto acc = b.getConstAccessor();
    for (auto it = a.cbeginValueOn(); it; ++it) {
        if (!acc.isValueOn(it.getCoord())) return {d / vs, false};
        d = std::max(d, double(std::abs(*it - acc.getValue(it.getCoord()))));
    }
    return {d / vs, a.activeVoxelCount() == b.activeVoxelCount()};
}

} // namespace

int main(int argc, char** argv)
{
    std::string path;
    int repeats = 5;
    bool json = false, split = false;
    double vsOverride = 0;
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--json")) json = true;
        else if (!std::strcmp(argv[i], "--split")) split = true;
        else if (!std::strcmp(argv[i], "--voxel-size") && i + 1 < argc) vsOverride = std::atof(argv[++i]);
        else if (path.empty()) path = argv[i];
        else repeats = std::max(0, std::atoi(argv[i]));
    }
    if (path.empty()) {
        std::fprintf(stderr, "usage: bench_scene SCENE.json [repeats=5] [--json] [--split] [--voxel-size V]\n");
        return 2;
    }
    lskit::initializeOpenVdb();
    const lskit::Scene scene = lskit::loadScene(path);

    lskit::BuildStats stats;
    openvdb::FloatGrid::Ptr g;
    double build = -1, voxels = 0;
    if (repeats > 0) {
        g = lskit::buildScene(scene, &stats, vsOverride); // warm-up
        std::vector<double> t;
        for (int r = 0; r < repeats; ++r) {
            g.reset();
            const auto t0 = Clock::now();
            g = lskit::buildScene(scene, &stats, vsOverride);
            t.push_back(since(t0));
        }
        build = median(t);
        voxels = double(g->activeVoxelCount());
    }
    const double vs = vsOverride > 0 ? vsOverride : scene.voxelSize;

    // --split: rasterize vs combine, and the other combination orders.
    bool didSplit = false;
    double tRaster = 0, tPruned = 0, tOnce = 0, tPair = -1, dOnce = 0, dPair = 0;
    bool sameOnce = true, samePair = true;
    const lskit::Shape& root = scene.shape;
    const bool flat = !root.isLeaf() && root.blend == 0 && !root.needsRedistance()
                      && std::all_of(root.children.begin(), root.children.end(),
                                     [](const lskit::Shape& c) { return c.isLeaf(); });
    if (split && flat) {
        didSplit = true;
        lskit::RasterSettings s;
        s.voxelSize = vsOverride > 0 ? vsOverride : scene.voxelSize;
        s.halfWidth = scene.halfWidth;
        if (scene.domain) s.domain = *scene.domain;
        std::vector<double> ra, pr, on, pa;
        openvdb::FloatGrid::Ptr ref, once, pair;
        for (int r = 0; r < std::max(1, repeats / 2); ++r) { // these are slow: half the repeats (at least one)
            auto t0 = Clock::now();
            GridVec leaves = rasterizeLeaves(root, s);
            ra.push_back(since(t0));
            GridVec copy1, copy2;
            for (auto& l : leaves) copy1.push_back(l->deepCopy());
            if (root.op() == lskit::CsgOp::Union)
                for (auto& l : leaves) copy2.push_back(l->deepCopy());
            t0 = Clock::now();
            ref = sequential(std::move(leaves), root.op(), true);
            pr.push_back(since(t0));
            t0 = Clock::now();
            once = sequential(std::move(copy1), root.op(), false);
            on.push_back(since(t0));
            if (!copy2.empty()) {
                t0 = Clock::now();
                pair = pairwise(std::move(copy2));
                pa.push_back(since(t0));
            }
        }
        if (repeats == 0) voxels = double(ref->activeVoxelCount());
        tRaster = median(ra);
        tPruned = median(pr);
        tOnce = median(on);
        std::tie(dOnce, sameOnce) = compare(*ref, *once, vs);
        if (pair) {
            tPair = median(pa);
            std::tie(dPair, samePair) = compare(*ref, *pair, vs);
        }
    }

    if (repeats == 0 && !didSplit) {
        std::fprintf(stderr, "bench_scene: nothing to do (repeats = 0 and no --split)\n");
        return 2;
    }
    if (json) {
        std::printf("{\"scene\": \"%s\", \"repeats\": %d, \"voxel_size\": %.9g, \"active_voxels\": %.0f",
                    path.c_str(), repeats, vs, voxels);
        if (build >= 0)
            std::printf(", \"build_s\": %.4f, \"voxels_per_s\": %.4g, \"leaf_shapes\": %zu, \"csg_operations\": %zu, "
                        "\"redistanced\": %s",
                        build, voxels / build, stats.leafShapes, stats.csgOperations, stats.redistanced ? "true" : "false");
        if (didSplit)
            std::printf(", \"split\": {\"rasterize_s\": %.4f, \"csg_pruned_each_s\": %.4f, \"csg_prune_once_s\": %.4f, "
                        "\"csg_pairwise_s\": %.4f, \"prune_once_same\": %s, \"prune_once_max_diff_voxels\": %.3g, "
                        "\"pairwise_same\": %s, \"pairwise_max_diff_voxels\": %.3g}",
                        tRaster, tPruned, tOnce, tPair, sameOnce ? "true" : "false", dOnce,
                        samePair ? "true" : "false", dPair);
        std::printf("}\n");
        return 0;
    }
    if (build >= 0)
        std::printf("%s: voxel size %g, median of %d builds: %.4f s, %.0f active voxels, %.3g voxels/s; "
                    "%zu shape(s), %zu CSG operation(s)%s\n",
                    path.c_str(), vs, repeats, build, voxels, voxels / build, stats.leafShapes, stats.csgOperations,
                    stats.redistanced ? ", redistanced" : "");
    else
        std::printf("%s: voxel size %g, %.0f active voxels\n", path.c_str(), vs, voxels);
    if (didSplit) {
        std::printf("  rasterize the %zu leaves                 %8.3f s\n", root.children.size(), tRaster);
        std::printf("  combine, csgUnion pruning every step    %8.3f s   (what lskit does)\n", tPruned);
        std::printf("  combine, prune once at the end          %8.3f s   (same result: %s, max diff %.2g voxel)\n",
                    tOnce, sameOnce ? "yes" : "NO", dOnce);
        if (tPair >= 0)
            std::printf("  combine, pairwise tree, prune once      %8.3f s   (same result: %s, max diff %.2g voxel)\n",
                        tPair, samePair ? "yes" : "NO", dPair);
    } else if (split) {
        std::printf("  (--split needs a sharp CSG root over primitive leaves)\n");
    }
    return 0;
}

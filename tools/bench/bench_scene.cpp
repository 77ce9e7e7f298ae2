// SPDX-License-Identifier: Apache-2.0
// bench_scene — in-process build time of a scene file, and where the time of a big CSG goes.
//
// Loads SCENE.json once, builds it with lskit::buildScene (one warm-up, then `repeats` timed
// builds) and prints the median build time, the active voxel count and voxels per second.
//
// With --split, and when the root of the scene is a sharp CSG node over primitive leaves (as a
// union of many spheres is), it also combines the same children in three ways with the public API,
// single-threaded except inside lskit::rasterize and the OpenVDB composites, streaming (rasterize a
// child, combine it, next child) and timing the rasterizing and the combining apart:
//   naive       acc ← acc op gᵢ with openvdb::tools::csgUnion/…(acc, g) and its default
//               prune = true, which prunes all of acc after every composite;
//   prune-once  the same left fold with prune = false, and one pruneLevelSet at the end;
//   pairwise    (union only) a balanced binary reduction, built like a binary counter so that only
//               O(log n) grids are alive at a time; prune = false, one pruneLevelSet at the end.
// Each variant's grid is checked against the naive one (same active voxels, same values). Compare
// them with the buildScene time (repeats ≥ 1), which is what lskit itself does.
//
// Usage: bench_scene SCENE.json [repeats=5] [--json] [--split] [--voxel-size V]
// repeats = 0 skips the buildScene timing (with --split: only the split is measured, once).
#include "lskit/build.h"
#include "lskit/csg.h"
#include "lskit/mesh_io.h"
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
#include <string>
#include <utility>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;
using GridPtr = openvdb::FloatGrid::Ptr;

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void composite(openvdb::FloatGrid& a, openvdb::FloatGrid& b, lskit::CsgOp op, bool prune)
{
    switch (op) {
    case lskit::CsgOp::Union: openvdb::tools::csgUnion(a, b, prune); break;
    case lskit::CsgOp::Intersection: openvdb::tools::csgIntersection(a, b, prune); break;
    case lskit::CsgOp::Difference: openvdb::tools::csgDifference(a, b, prune); break;
    }
}

struct Timed {
    GridPtr grid;
    double rasterize = 0, total = 0;
};

/// Rasterizes the children one at a time, as build.cpp's compose() does (each clipped to the
/// node's bounds grown by the band + 2 voxels), and hands each grid to `take`.
template<class Take>
double streamLeaves(const lskit::Shape& root, const lskit::RasterSettings& s, Take&& take)
{
    lskit::RasterSettings cs = s;
    cs.domain = s.domain.intersected(root.bounds().expanded((s.halfWidth + 2) * s.voxelSize));
    double tr = 0;
    for (const lskit::Shape& c : root.children) {
        const auto t0 = Clock::now();
        GridPtr g = lskit::rasterize(c.leaf(), cs);
        tr += since(t0);
        take(std::move(g));
    }
    return tr;
}

Timed leftFold(const lskit::Shape& root, const lskit::RasterSettings& s, bool prune)
{
    Timed r;
    const auto t0 = Clock::now();
    r.rasterize = streamLeaves(root, s, [&](GridPtr g) {
        if (!r.grid) r.grid = std::move(g);
        else composite(*r.grid, *g, root.op(), prune);
    });
    if (!prune) openvdb::tools::pruneLevelSet(r.grid->tree());
    r.total = since(t0);
    return r;
}

/// Union as a balanced tree: a stack of (grid, leaf count); equal counts on top are merged.
Timed pairwise(const lskit::Shape& root, const lskit::RasterSettings& s)
{
    Timed r;
    const auto t0 = Clock::now();
    std::vector<std::pair<GridPtr, std::size_t>> stack;
    r.rasterize = streamLeaves(root, s, [&](GridPtr g) {
        stack.emplace_back(std::move(g), 1);
        while (stack.size() >= 2 && stack[stack.size() - 2].second == stack.back().second) {
            auto top = std::move(stack.back());
            stack.pop_back();
            openvdb::tools::csgUnion(*stack.back().first, *top.first, false);
            stack.back().second += top.second;
        }
    });
    while (stack.size() >= 2) {
        auto top = std::move(stack.back());
        stack.pop_back();
        openvdb::tools::csgUnion(*stack.back().first, *top.first, false);
    }
    r.grid = stack.front().first;
    openvdb::tools::pruneLevelSet(r.grid->tree());
    r.total = since(t0);
    return r;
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
    const lskit::Scene scene = lskit::loadScene(path, [](const std::string& p) { return lskit::readMesh(p); });

    lskit::BuildStats stats;
    GridPtr g;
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
    g.reset();
    const double vs = vsOverride > 0 ? vsOverride : scene.voxelSize;

    // --split: rasterize vs combine, and the other combination orders. One run of each.
    const lskit::Shape& root = scene.shape;
    const bool flat = root.isCsg() && root.blend == 0 && !root.needsRedistance()
                      && std::all_of(root.children.begin(), root.children.end(),
                                     [](const lskit::Shape& c) { return c.isLeaf(); });
    const bool didSplit = split && flat;
    Timed naive, once, pair;
    std::pair<double, bool> dOnce{0, true}, dPair{0, true};
    if (didSplit) {
        lskit::RasterSettings s;
        s.voxelSize = vs;
        s.halfWidth = scene.halfWidth;
        if (scene.domain) s.domain = *scene.domain;
        naive = leftFold(root, s, true);
        if (repeats == 0) voxels = double(naive.grid->activeVoxelCount());
        once = leftFold(root, s, false);
        dOnce = compare(*naive.grid, *once.grid, vs);
        once.grid.reset();
        if (root.op() == lskit::CsgOp::Union) {
            pair = pairwise(root, s);
            dPair = compare(*naive.grid, *pair.grid, vs);
            pair.grid.reset();
        }
    }

    if (repeats == 0 && !didSplit) {
        std::fprintf(stderr, "bench_scene: nothing to do (repeats = 0 and no --split)\n");
        return 2;
    }
    const bool hasPair = didSplit && root.op() == lskit::CsgOp::Union;
    if (json) {
        std::printf("{\"scene\": \"%s\", \"repeats\": %d, \"voxel_size\": %.9g, \"active_voxels\": %.0f",
                    path.c_str(), repeats, vs, voxels);
        if (build >= 0)
            std::printf(", \"build_s\": %.4f, \"voxels_per_s\": %.4g, \"leaf_shapes\": %zu, \"csg_operations\": %zu, "
                        "\"redistanced\": %s",
                        build, voxels / build, stats.leafShapes, stats.csgOperations, stats.redistanced ? "true" : "false");
        if (didSplit) {
            std::printf(", \"split\": {\"children\": %zu, \"naive_total_s\": %.4f, \"rasterize_s\": %.4f, "
                        "\"combine_s\": %.4f, \"prune_once_total_s\": %.4f, \"prune_once_combine_s\": %.4f, "
                        "\"prune_once_same\": %s, \"prune_once_max_diff_voxels\": %.3g",
                        root.children.size(), naive.total, naive.rasterize, naive.total - naive.rasterize,
                        once.total, once.total - once.rasterize, dOnce.second ? "true" : "false", dOnce.first);
            if (hasPair)
                std::printf(", \"pairwise_total_s\": %.4f, \"pairwise_combine_s\": %.4f, \"pairwise_same\": %s, "
                            "\"pairwise_max_diff_voxels\": %.3g",
                            pair.total, pair.total - pair.rasterize, dPair.second ? "true" : "false", dPair.first);
            std::printf("}");
        }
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
        std::printf("  naive left fold, prune after each           %8.3f s = rasterize %.3f s + combine %.3f s\n",
                    naive.total, naive.rasterize, naive.total - naive.rasterize);
        std::printf("  prune once at the end                       %8.3f s = rasterize %.3f s + combine %.3f s"
                    "   (same grid: %s, max diff %.2g voxel)\n",
                    once.total, once.rasterize, once.total - once.rasterize, dOnce.second ? "yes" : "NO", dOnce.first);
        if (hasPair)
            std::printf("  pairwise tree, prune once                   %8.3f s = rasterize %.3f s + combine %.3f s"
                        "   (same grid: %s, max diff %.2g voxel)\n",
                        pair.total, pair.rasterize, pair.total - pair.rasterize, dPair.second ? "yes" : "NO",
                        dPair.first);
    } else if (split) {
        std::printf("  (--split needs a sharp CSG root over primitive leaves)\n");
    }
    return 0;
}

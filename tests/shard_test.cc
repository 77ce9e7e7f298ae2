// SPDX-License-Identifier: Apache-2.0
// Tests of pieces of a build (lskit/shard.h) and their streaming merge (lskit/vdb_merge.h): the
// union of the pieces is the one-process build voxel for voxel, and `lskit merge` of the pieces
// is byte for byte (cmp) the file `lskit build` writes; bad sets of pieces are refused.
#include "shard_scenes.h"
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/mesh_io.h"
#include "lskit/scene.h"
#include "lskit/shard.h"
#include "lskit/vdb_io.h"
#include "lskit/vdb_merge.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace {

using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;

std::string scenePath(const std::string& name) { return lskit_test::sourcePath("data/scenes/" + name).string(); }

lskit::Scene loadTestScene(const std::string& name)
{
    lskit::initializeOpenVdb();
    return lskit::loadScene(scenePath(name), [](const std::string& p) { return lskit::readMesh(p); });
}

TEST(ShardSpec, ParsesIOfNAndRefusesTheRest)
{
    const lskit::ShardSpec s = lskit::parseShardSpec("2/5");
    EXPECT_EQ(s.index, 2);
    EXPECT_EQ(s.count, 5);
    EXPECT_EQ(s.str(), "2/5");
    for (const char* bad : {"5/5", "1", "/3", "1/", "-1/3", "a/3", "1/0", "1/3x", "1/99999999"})
        EXPECT_THROW(lskit::parseShardSpec(bad), lskit::InputError) << bad;
}

TEST(ShardPlan, SlotsAreSortedDisjointConsecutiveAndBalanced)
{
    // The r = 1 sphere at voxel 1/1024 touches the 8 root slots around the origin equally.
    lskit::Scene scene = lskit::parseScene(
        R"({"lskit": 1, "voxel_size": 0.0009765625, "half_width": 3, "shape": {"type": "sphere", "radius": 1}})", "s.json");
    for (int n : {1, 2, 3, 4, 8}) {
        const lskit::ShardPlan plan = lskit::planShards(scene, n);
        ASSERT_EQ(plan.begin.size(), std::size_t(n) + 1);
        EXPECT_EQ(plan.begin.front(), 0);
        EXPECT_EQ(plan.begin.back(), std::int64_t(plan.slots.size()) * lskit::kShardNodesPerSlot) << "every unit in a piece";
        for (int i = 0; i < n; ++i) EXPECT_LE(plan.begin[std::size_t(i)], plan.begin[std::size_t(i) + 1]) << "consecutive runs";
        for (std::size_t i = 1; i < plan.slots.size(); ++i) EXPECT_TRUE(plan.slots[i - 1] < plan.slots[i]) << "root-table order";
        double total = 0;
        std::size_t withCost = 0;
        for (std::size_t i = 0; i < plan.slots.size(); ++i) {
            total += plan.cost[i];
            if (plan.cost[i] > 0) ++withCost;
            for (int a = 0; a < 3; ++a) EXPECT_EQ(plan.slots[i][a] % lskit::kShardSlotVoxels, 0);
        }
        EXPECT_EQ(withCost, 8u);
        // Cut between 128³ nodes (about 6,000 near the surface), every N is even, N = 3 included
        // (whole root slots gave it 3, 3, 2 eighths): each cut is within one node's cost of the
        // even split, or moved to a slot's, a layer's or a row's boundary by at most a tenth of a
        // piece's share (so a piece is within two tenths of it).
        double sum = 0;
        for (int p = 0; p < n; ++p) {
            EXPECT_NEAR(plan.costOf(p), total / n, 0.2 * total / n + 1e-3 * total) << "N " << n << " piece " << p;
            sum += plan.costOf(p);
        }
        for (int k = 1; k < n; ++k) EXPECT_EQ(plan.begin[std::size_t(k)] % 32, 0) << "N " << n << ": cut " << k << " is not on a row";
        EXPECT_NEAR(sum, total, 1e-6 * total);
        // Each slot's nodes belong to consecutive pieces, all of them to some piece.
        for (std::size_t i = 0; i < plan.slots.size(); ++i) {
            int covered = 0, a = 0, b = 0;
            for (int p = 0; p < n; ++p)
                if (plan.nodesOf(p, i, a, b)) {
                    EXPECT_EQ(a, covered);
                    covered = b;
                }
            EXPECT_EQ(covered, lskit::kShardNodesPerSlot);
        }
    }
}

TEST(ShardPlan, NodeOriginsFollowOpenVdbOffsets)
{
    using Int2 = openvdb::FloatTree::RootNodeType::ChildNodeType;
    const openvdb::Coord slot(-4096, 0, 8192);
    Int2 node(slot, 0.f);
    for (int n : {0, 1, 31, 32, 1023, 1024, 20000, 32767})
        EXPECT_EQ(lskit::shardNodeOrigin(slot, n), node.offsetToGlobalCoord(openvdb::Index(n))) << n;
}

/// Every active voxel of the pieces is the whole build's, with the same value, and there are
/// as many: the union is the whole grid.
void expectUnionIsTheWholeBuild(const lskit::Scene& scene, const std::string& name, int n)
{
    const openvdb::FloatGrid::Ptr whole = lskit::buildScene(scene);
    auto acc = whole->getConstAccessor();
    openvdb::Index64 voxels = 0;
    for (int i = 0; i < n; ++i) {
        const openvdb::FloatGrid::Ptr piece = lskit::buildShard(scene, {i, n}, "key");
        EXPECT_EQ(piece->getName(), whole->getName());
        EXPECT_EQ(piece->transform(), whole->transform());
        EXPECT_EQ(piece->background(), whole->background());
        const auto shard = piece->getMetadata<openvdb::StringMetadata>("lskit_shard");
        ASSERT_TRUE(shard);
        EXPECT_EQ(shard->value(), std::to_string(i) + "/" + std::to_string(n));
        std::size_t differ = 0;
        for (auto it = piece->cbeginValueOn(); it; ++it) {
            const float w = acc.getValue(it.getCoord());
            const float v = *it;
            if (!acc.isValueOn(it.getCoord()) || std::memcmp(&w, &v, sizeof v) != 0) ++differ;
        }
        EXPECT_EQ(differ, 0u) << name << " piece " << i << "/" << n;
        voxels += piece->activeVoxelCount();
    }
    EXPECT_EQ(voxels, whole->activeVoxelCount()) << name << ": the pieces' voxels are not the whole grid's";
}

void expectUnionIsTheWholeBuild(const std::string& name, int n)
{
    expectUnionIsTheWholeBuild(loadTestScene(name), name, n);
}

TEST(ShardBuild, UnionOfThePiecesIsTheWholeBuildVoxelForVoxel)
{
    expectUnionIsTheWholeBuild("classic_csg.json", 3);
    expectUnionIsTheWholeBuild("smooth_blend.json", 2);
    expectUnionIsTheWholeBuild("quadric_gallery.json", 4);
}

struct Built {
    lskit_test::TempDir dir;
    std::string whole;
    std::vector<std::string> pieces;
};

/// `lskit build` of `scene` (a file of data/scenes, or a path) in one process and as `n` pieces,
/// with `options`.
void buildBoth(Built& b, const std::string& sceneName, int n, const std::vector<std::string>& options)
{
    const std::string scene = sceneName.find('/') != std::string::npos ? sceneName : scenePath(sceneName);
    b.whole = (b.dir.path() / "whole.vdb").string();
    std::vector<std::string> args{"build", scene, "-o", b.whole, "-q"};
    args.insert(args.end(), options.begin(), options.end());
    const auto r = runCli(args);
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    b.pieces.clear();
    for (int i = 0; i < n; ++i) {
        const std::string p = (b.dir.path() / ("piece" + std::to_string(i) + ".vdb")).string();
        std::vector<std::string> a{"build", scene, "-o", p, "-q", "--shard", std::to_string(i) + "/" + std::to_string(n)};
        a.insert(a.end(), options.begin(), options.end());
        const auto rp = runCli(a);
        ASSERT_EQ(rp.exitCode, 0) << describe(rp);
        b.pieces.push_back(p);
    }
}

lskit_test::RunResult merge(const std::vector<std::string>& pieces, const std::string& out)
{
    std::vector<std::string> args{"merge"};
    args.insert(args.end(), pieces.begin(), pieces.end());
    args.insert(args.end(), {"-o", out, "-q"});
    return runCli(args);
}

/// buildBoth() of the scene `text`, written to scene.json in `b`'s folder.
void buildBothFromText(Built& b, const std::string& text, int n, const std::vector<std::string>& options)
{
    const std::string scene = (b.dir.path() / "scene.json").string();
    lskit_test::writeFile(scene, text);
    buildBoth(b, scene, n, options);
}

/// `lskit merge` of `b`'s pieces writes the one-process file byte for byte.
void expectMergeIsTheOneProcessFile(const Built& b, const std::string& what)
{
    const std::string merged = (b.dir.path() / "merged.vdb").string();
    const auto r = merge(b.pieces, merged);
    ASSERT_EQ(r.exitCode, 0) << what << ": " << describe(r);
    const std::string want = lskit_test::readFile(b.whole), got = lskit_test::readFile(merged);
    EXPECT_EQ(got.size(), want.size()) << what;
    EXPECT_TRUE(got == want) << what << ": the merged file differs from the one-process build";
}

/// Unions whose leaves reach further than the pieces' 128-voxel margin across the root slots'
/// faces (x, y, z = 0 at voxel 0.01: bars 2.4 long), so that each piece's domain cuts them. The
/// pieces build such unions in one pass as the whole build does (build_piece.h), and where the
/// whole build's own domain cuts a leaf both compose the union from grids: the pieces stay the
/// whole build voxel for voxel, and their merge its file byte for byte.
constexpr const char* kCrossingBars = R"({"lskit": 1, "voxel_size": 0.01, "name": "bars", "shape": {"type": "union", "children": [
  {"type": "box", "size": [2.4, 0.08, 0.08], "transform": {"translate": [0.1, 0.05, -0.03]}},
  {"type": "box", "size": [0.08, 2.4, 0.08], "transform": {"rotate": [0, 0, 20], "translate": [-0.05, 0.2, 0.06]}},
  {"type": "capsule", "a": [0.02, 0.03, -1.3], "b": [-0.04, 0.01, 1.1], "radius": 0.05},
  {"type": "sphere", "radius": 0.3, "center": [0.7, -0.6, 0.4]},
  {"type": "difference", "children": [
    {"type": "box", "size": [1.9, 0.5, 0.5], "transform": {"translate": [0, -0.4, -0.5]}},
    {"type": "capsule", "a": [-1.2, -0.4, -0.5], "b": [1.2, -0.4, -0.5], "radius": 0.15},
    {"type": "box", "size": [0.1, 2.0, 0.1], "transform": {"translate": [0.3, -0.4, -0.5]}}]}]}})";

TEST(ShardBuild, LeavesCrossingThePieceCutKeepTheWholeBuildsValues)
{
    lskit::initializeOpenVdb();
    const lskit::Scene open = lskit::parseScene(kCrossingBars, "bars.json");
    for (int n : {2, 3, 8}) expectUnionIsTheWholeBuild(open, "bars", n);
    // The same with a domain that cuts some bars in the whole build too (x < 0.9, z > −1.0).
    std::string text = kCrossingBars;
    text.insert(text.find("\"name\""), R"("domain": {"min": [-2, -2, -1.0], "max": [0.9, 2, 2]}, )");
    for (int n : {2, 8}) expectUnionIsTheWholeBuild(lskit::parseScene(text, "bars_domain.json"), "bars with a domain", n);
    // Tiles included: the merge of the pieces is the one-process file (the inactive tiles' signs
    // are what a piece built another way than the whole build would get wrong).
    for (const std::string& t : {std::string(kCrossingBars), text}) {
        Built b;
        buildBothFromText(b, t, 3, {});
        expectMergeIsTheOneProcessFile(b, "bars");
    }
}

/// A cloud of small spheres at a voxel size whose band is a float (1/128: the particle path of
/// union_raster.h), across the origin's eight root slots and inside one of them: as a `spheres`
/// node and as a union of `sphere` nodes. The pieces' domains cut the cloud, and the pieces still
/// take the whole build's particle path (build_piece.h): the pieces are the whole build voxel
/// for voxel, and their merge its file byte for byte.
std::string particleCloud(bool asUnion, double shift)
{
    std::uint32_t state = 12345u;
    auto next = [&state] {
        state = state * 1664525u + 1013904223u;
        return double(state >> 8) / double(1u << 24);
    };
    std::ostringstream centres, radii, spheres;
    for (auto* o : {&centres, &radii, &spheres}) o->precision(9);
    for (int i = 0; i < 400; ++i) {
        const double x = shift + 0.6 * (next() - 0.5), y = shift + 0.6 * (next() - 0.5), z = shift + 0.6 * (next() - 0.5);
        const double r = (1.5 + 1.5 * next()) / 128; // 1.5 to 3 voxels
        const char* sep = i ? ", " : "";
        centres << sep << "[" << x << ", " << y << ", " << z << "]";
        radii << sep << r;
        spheres << sep << R"({"type": "sphere", "radius": )" << r << R"(, "center": [)" << x << ", " << y << ", " << z << "]}";
    }
    const std::string head = R"({"lskit": 1, "voxel_size": 0.0078125, "half_width": 3, "name": "cloud", "shape": )";
    if (asUnion) return head + R"({"type": "union", "children": [)" + spheres.str() + "]}}";
    return head + R"({"type": "spheres", "centers": [)" + centres.str() + R"(], "radii": [)" + radii.str() + "]}}";
}

TEST(ShardMerge, PiecesOfAParticleCloudAreTheWholeBuildsParticlePath)
{
    lskit::initializeOpenVdb();
    for (const bool asUnion : {false, true})
        for (const double shift : {0.0, 0.6}) { // across the origin's 8 root slots; inside one
            const std::string text = particleCloud(asUnion, shift);
            const std::string what = std::string(asUnion ? "union of spheres" : "spheres node") + (shift > 0 ? ", one root node" : "");
            expectUnionIsTheWholeBuild(lskit::parseScene(text, "cloud.json"), what, 3);
            Built b;
            buildBothFromText(b, text, 3, {});
            expectMergeIsTheOneProcessFile(b, what);
        }
}

/// Scenes inside one 4096³ root node (x, y, z > 0, far from the slot's faces) spanning several
/// 128³ nodes: the pieces cut that root node between its 128³ nodes, and the merge rebuilds its
/// record (masks and tile values) from theirs. Sharp CSG with a quadric (built with the small
/// margin), and a smooth blend (redistanced: the wide one).
constexpr const char* kOneRootSharp = lskit_test::kOneRootSharpScene;
constexpr const char* kOneRootSmooth = R"({"lskit": 1, "voxel_size": 0.016, "name": "octant_smooth", "shape": {"type": "union", "blend": 0.1, "children": [
  {"type": "sphere", "radius": 0.5, "center": [0.7, 0.7, 0.7]},
  {"type": "box", "size": [2.6, 0.3, 0.3], "transform": {"translate": [1.6, 0.7, 0.9]}}]}})";

TEST(ShardMerge, PiecesInsideOneRootNodeMergeToTheOneProcessFile)
{
    lskit::initializeOpenVdb();
    struct Case {
        const char* text;
        std::vector<int> counts;
        std::vector<std::string> options;
    };
    const std::vector<Case> cases = {
        {kOneRootSharp, {2, 8}, {}},
        {kOneRootSharp, {3}, {"--half", "--fog"}},
        {kOneRootSharp, {2}, {"--codec", "none"}},
        {kOneRootSmooth, {3}, {"--codec", "active"}},
    };
    for (const Case& c : cases) {
        const lskit::Scene scene = lskit::parseScene(c.text, "one_root.json");
        const lskit::ShardPlan plan = lskit::planShards(scene, 2);
        std::size_t slotsWithCost = 0;
        for (double cost : plan.cost) slotsWithCost += cost > 0 ? 1 : 0;
        ASSERT_EQ(slotsWithCost, 1u) << "the test needs a scene inside one root node";
        for (int n : c.counts) {
            Built b;
            buildBothFromText(b, c.text, n, c.options);
            // The pieces are valid .vdb files, and more than one of them holds part of the one root
            // node (the scene has a few 128³ nodes of very different costs: some pieces are empty).
            int holding = 0;
            for (const std::string& p : b.pieces) {
                const lskit::VdbContents vc = lskit::readVdb(p);
                ASSERT_FALSE(vc.grids.empty());
                holding += vc.grids[0]->activeVoxelCount() > 0 ? 1 : 0;
            }
            EXPECT_GE(holding, 2) << scene.name << " N " << n;
            expectMergeIsTheOneProcessFile(b, scene.name + " N " + std::to_string(n));
        }
    }
    // The pieces' voxels are the whole build's (in process, no files).
    expectUnionIsTheWholeBuild(lskit::parseScene(kOneRootSharp, "one_root.json"), "one root node", 3);
}

TEST(ShardMerge, RefusesPiecesOfOneRootNodeThatDoNotFit)
{
    // Pieces cut inside one root node: a missing one, one of another split, a damaged one.
    Built b;
    buildBothFromText(b, kOneRootSharp, 3, {});
    const std::string out = (b.dir.path() / "out.vdb").string();
    auto r = merge({b.pieces[0], b.pieces[2]}, out);
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "piece(s) 1/3 missing")) << describe(r);
    Built two;
    buildBothFromText(two, kOneRootSharp, 2, {});
    r = merge({b.pieces[0], b.pieces[1], two.pieces[1]}, out);
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "pieces of different splits")) << describe(r);
    std::string bytes = lskit_test::readFile(b.pieces[1]);
    bytes[bytes.size() - 100] = char(bytes[bytes.size() - 100] ^ 0x10);
    const std::string damaged = (b.dir.path() / "damaged.vdb").string();
    lskit_test::writeFile(damaged, bytes);
    r = merge({b.pieces[0], damaged, b.pieces[2]}, out);
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "damaged")) << describe(r);
    EXPECT_FALSE(std::ifstream(out).good()) << "nothing written";
}

/// Spheres in the positive octant whose band reaches a few voxels past the planes x, y, z = 0:
/// the 7 root slots at negative coordinates hold thin slivers, the slot at the origin the rest
/// (several 128³ nodes). Piece 0 of 2 holds the 7 slivers and part of the origin's slot, in
/// root-table order: one box around them all would span the whole scene, so the piece is built
/// box by box (shard.cpp's buildGroups(), the harness's task 11b).
constexpr const char* kCornerScene = R"({"lskit": 1, "voxel_size": 0.005, "name": "corner", "shape": {"type": "union", "children": [
  {"type": "sphere", "radius": 0.3, "center": [0.31, 0.31, 0.31]},
  {"type": "sphere", "radius": 0.2, "center": [1.0, 0.21, 0.5]},
  {"type": "box", "size": [0.4, 0.4, 0.4], "transform": {"translate": [0.5, 1.0, 0.21]}}]}})";

TEST(ShardMerge, PiecesOfSlotsAroundASharedOneMergeToTheOneProcessFile)
{
    lskit::initializeOpenVdb();
    const lskit::Scene scene = lskit::parseScene(kCornerScene, "corner.json");
    const lskit::ShardPlan plan = lskit::planShards(scene, 2);
    ASSERT_EQ(plan.slots.size(), 8u) << "the test needs the band to reach the 7 slots at negative coordinates";
    std::size_t withCost = 0;
    for (double cost : plan.cost) withCost += cost > 0 ? 1 : 0;
    ASSERT_EQ(withCost, 8u);
    int first = 0, end = 0;
    for (std::size_t i = 0; i + 1 < plan.slots.size(); ++i)
        ASSERT_TRUE(plan.nodesOf(0, i, first, end) && first == 0 && end == lskit::kShardNodesPerSlot) << "slot " << i;
    ASSERT_TRUE(plan.nodesOf(0, 7, first, end) && first == 0 && end < lskit::kShardNodesPerSlot)
        << "piece 0 must share the origin's slot";
    expectUnionIsTheWholeBuild(scene, "corner", 2);
    for (int n : {2, 3}) {
        Built b;
        // (Derived grids too: computed on the piece's boxes with their halo, then cut.)
        buildBothFromText(b, kCornerScene, n,
                          n == 3 ? std::vector<std::string>{"--half", "--grids", "mean_curvature", "--order", "4"}
                                 : std::vector<std::string>{});
        expectMergeIsTheOneProcessFile(b, "corner N " + std::to_string(n));
    }
}

TEST(ShardMerge, MergeIsByteIdenticalToTheOneProcessBuild)
{
    struct Case {
        const char* scene;
        int n;
        std::vector<std::string> options;
    };
    const std::vector<Case> cases = {
        {"classic_csg.json", 3, {}},
        {"classic_csg.json", 2, {"--half", "--fog"}},
        {"smooth_blend.json", 3, {"--codec", "none"}},
        {"quadric_gallery.json", 4, {"--codec", "zip"}},
        {"spheres_union.json", 2, {"--codec", "active", "--fog"}},
        {"mesh_csg.json", 3, {}},
        {"transforms.json", 8, {"--half"}},
        // Derived grids (shard_grids.h): on the level set's band (Central2), and on the wider
        // band of the 4th-order stencils, then restricted to the level set's voxels.
        {"classic_csg.json", 3, {"--grids", "mean_curvature,laplacian"}},
        {"smooth_blend.json", 2, {"--grids", "k1,gaussian_curvature", "--order", "4", "--voxel-size", "0.08", "--half"}},
    };
    for (const Case& c : cases) {
        Built b;
        buildBoth(b, c.scene, c.n, c.options);
        const std::string merged = (b.dir.path() / "merged.vdb").string();
        std::vector<std::string> reversed(b.pieces.rbegin(), b.pieces.rend()); // any order
        const auto r = merge(reversed, merged);
        ASSERT_EQ(r.exitCode, 0) << describe(r);
        const std::string want = lskit_test::readFile(b.whole), got = lskit_test::readFile(merged);
        EXPECT_EQ(got.size(), want.size()) << c.scene;
        EXPECT_TRUE(got == want) << c.scene << " N " << c.n << ": the merged file differs from the one-process build";
    }
}

TEST(ShardMerge, PiecesAreValidVdbFilesWithTheirShardMetadata)
{
    Built b;
    buildBoth(b, "classic_csg.json", 2, {"--fog"});
    for (std::size_t i = 0; i < b.pieces.size(); ++i) {
        const lskit::VdbContents c = lskit::readVdb(b.pieces[i]);
        ASSERT_EQ(c.grids.size(), 2u);
        const auto shard = c.grids[0]->getMetadata<openvdb::StringMetadata>("lskit_shard");
        ASSERT_TRUE(shard);
        EXPECT_EQ(shard->value(), std::to_string(i) + "/2");
        EXPECT_TRUE(c.grids[0]->getMetadata<openvdb::StringMetadata>("lskit_shard_key"));
        EXPECT_EQ(c.grids[0]->getGridClass(), openvdb::GRID_LEVEL_SET);
    }
    const std::string vdbPrint = "/usr/bin/vdb_print";
    if (std::ifstream(vdbPrint).good()) {
        const auto r = lskit_test::run(vdbPrint, {"-l", b.pieces[0]});
        EXPECT_EQ(r.exitCode, 0) << describe(r);
        EXPECT_TRUE(contains(r.out, "lskit_shard: 0/2")) << describe(r);
    }
}

TEST(ShardMerge, RefusesMissingDuplicateForeignDamagedPiecesAndWritesNothing)
{
    Built b;
    buildBoth(b, "classic_csg.json", 3, {});
    const std::string out = (b.dir.path() / "out.vdb").string();
    lskit_test::writeFile(out, "keep me");
    const auto refused = [&](const std::vector<std::string>& pieces, const std::string& expect) {
        const auto r = merge(pieces, out);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_TRUE(contains(r.err, expect)) << "expected \"" << expect << "\"\n" << describe(r);
        EXPECT_EQ(lskit_test::readFile(out), "keep me") << "the output was touched";
    };
    refused({b.pieces[0], b.pieces[2]}, "piece(s) 1/3 missing");
    refused({b.pieces[0], b.pieces[1], b.pieces[1]}, "a duplicate");
    // Another N.
    Built two;
    buildBoth(two, "classic_csg.json", 2, {});
    refused({b.pieces[0], b.pieces[1], two.pieces[1]}, "pieces of different splits");
    // Another build: other options, another scene.
    Built half;
    buildBoth(half, "classic_csg.json", 3, {"--half"});
    refused({b.pieces[0], half.pieces[1], b.pieces[2]}, "another build");
    Built other;
    buildBoth(other, "smooth_blend.json", 3, {});
    refused({b.pieces[0], b.pieces[1], other.pieces[2]}, "another build");
    // Not a piece: a one-process build.
    refused({b.pieces[0], b.whole, b.pieces[2]}, "not a piece");
    // Damaged: one byte changed in the leaf data (the length fields still hold).
    std::string bytes = lskit_test::readFile(b.pieces[1]);
    const std::string damaged = (b.dir.path() / "damaged.vdb").string();
    bytes[bytes.size() - 100] = char(bytes[bytes.size() - 100] ^ 0x10);
    lskit_test::writeFile(damaged, bytes);
    refused({b.pieces[0], damaged, b.pieces[2]}, "damaged");
    // Truncated.
    const std::string cut = (b.dir.path() / "cut.vdb").string();
    lskit_test::writeFile(cut, lskit_test::readFile(b.pieces[1]).substr(0, bytes.size() / 2));
    refused({b.pieces[0], cut, b.pieces[2]}, "cut.vdb");
    // And the good set merges over it.
    const auto ok = merge(b.pieces, out);
    EXPECT_EQ(ok.exitCode, 0) << describe(ok);
    EXPECT_TRUE(lskit_test::readFile(out) == lskit_test::readFile(b.whole));
}

TEST(ShardMerge, StreamsMergeAsFilesDoAndAreCheckedTheSame)
{
    // mergeVdbPieceStreams (what the MPI build runs on rank 0) over pieces held in memory: the
    // one-process bytes; a damaged stream or a truncated one is refused by the name it was given.
    Built b;
    buildBoth(b, "smooth_blend.json", 3, {"--fog"});
    std::vector<std::string> held;
    for (const std::string& p : b.pieces) held.push_back(lskit_test::readFile(p));
    const auto streamsOf = [](const std::vector<std::string>& bytes) {
        std::vector<lskit::PieceStream> streams;
        for (std::size_t i = 0; i < bytes.size(); ++i)
            streams.push_back({"held piece " + std::to_string(i), [&bytes, i] {
                                   return std::unique_ptr<std::istream>(
                                       std::make_unique<std::istringstream>(bytes[i], std::ios::in | std::ios::binary));
                               },
                               {}});
        return streams;
    };
    const std::string out = (b.dir.path() / "streamed.vdb").string();
    const lskit::MergeStats s = lskit::mergeVdbPieceStreams(streamsOf(held), out);
    EXPECT_EQ(s.pieces, 3u);
    EXPECT_EQ(s.grids, 2u);
    EXPECT_TRUE(lskit_test::readFile(out) == lskit_test::readFile(b.whole)) << "the streamed merge differs";
    std::vector<std::string> damaged = held;
    damaged[2][damaged[2].size() - 100] = char(damaged[2][damaged[2].size() - 100] ^ 0x10);
    const std::string out2 = (b.dir.path() / "no.vdb").string();
    try {
        lskit::mergeVdbPieceStreams(streamsOf(damaged), out2);
        ADD_FAILURE() << "a damaged stream was merged";
    } catch (const lskit::BadFileError& e) {
        EXPECT_TRUE(contains(e.what(), "held piece 2")) << e.what();
        EXPECT_TRUE(contains(e.what(), "damaged")) << e.what();
    }
    std::vector<std::string> cut = held;
    cut[1].resize(cut[1].size() / 2);
    EXPECT_THROW(lskit::mergeVdbPieceStreams(streamsOf(cut), out2), lskit::BadFileError);
    EXPECT_FALSE(std::ifstream(out2).good()) << "nothing written";
}

TEST(ShardMerge, SplitPiecesMergeAsWholePiecesDo)
{
    // writeSplitPiece (what each MPI rank writes: the head first, the leaves when the merge gets
    // to them): the pieces' heads merged with their leaves written where the merge needs them
    // give the one-process bytes, whether the leaf writers keep the trees or free them as they
    // go; a leaf writer that throws stops the merge and nothing is written.
    Built b;
    buildBoth(b, "classic_csg.json", 3, {"--fog"});
    for (const bool consume : {false, true}) {
        std::vector<lskit::SplitPiece> split;
        std::vector<std::string> heads;
        for (const std::string& p : b.pieces) {
            const lskit::VdbContents c = lskit::readVdb(p);
            const openvdb::GridCPtrVec grids(c.grids.begin(), c.grids.end());
            lskit::VdbWriteOptions wo;
            wo.seekable = true;
            // (The grids read back write the piece's own bytes: the split below starts from the same grids.)
            const lskit::VdbBytes whole = lskit::writeVdbBytes(grids, openvdb::MetaMap(), wo);
            ASSERT_TRUE(std::string(whole.data(), whole.size()) == lskit_test::readFile(p)) << p;
            split.push_back(lskit::writeSplitPiece(grids, wo, consume));
            ASSERT_EQ(split.back().leaves.size(), 2u);
            EXPECT_LT(split.back().head.size(), whole.size() / 2) << "the head holds no leaf buffers";
            heads.emplace_back(split.back().head.data(), split.back().head.size());
        }
        const auto streamsOf = [&](int failing) {
            std::vector<lskit::PieceStream> streams;
            for (std::size_t i = 0; i < heads.size(); ++i)
                streams.push_back({"split piece " + std::to_string(i),
                                   [&heads, i] {
                                       return std::unique_ptr<std::istream>(
                                           std::make_unique<std::istringstream>(heads[i], std::ios::in | std::ios::binary));
                                   },
                                   [&split, i, failing](std::size_t g, std::ostream& os) {
                                       if (int(i) == failing) throw lskit::IoError("<test>", "leaves lost");
                                       if (split[i].leaves.at(g)) split[i].leaves[g](os);
                                   }});
            return streams;
        };
        const std::string out = (b.dir.path() / (consume ? "split_consumed.vdb" : "split.vdb")).string();
        if (consume) {
            // (Freed trees cannot be written twice: the failing merge first, on pieces whose writers never run.)
            EXPECT_THROW(lskit::mergeVdbPieceStreams(streamsOf(0), out), lskit::IoError);
            EXPECT_FALSE(std::ifstream(out).good()) << "nothing written";
        }
        const lskit::MergeStats s = lskit::mergeVdbPieceStreams(streamsOf(-1), out);
        EXPECT_EQ(s.grids, 2u);
        EXPECT_TRUE(lskit_test::readFile(out) == lskit_test::readFile(b.whole)) << "the split pieces' merge differs (consume " << consume << ")";
    }
}

std::string writeSceneFile(const lskit_test::TempDir& dir, const std::string& text)
{
    const std::string path = (dir.path() / "s.json").string();
    lskit_test::writeFile(path, text);
    return path;
}

TEST(OutOfCore, OverTheLimitBuildsPieceByPieceTheSameBytes)
{
    // r = 1 at 1/200: 8 root nodes around the origin; the whole build's estimate is over the
    // limit and an eighth fits it. The file is the in-memory build's, byte for byte, and no piece
    // file is left beside it.
    lskit_test::TempDir dir;
    const std::string scene = writeSceneFile(dir, R"({"lskit": 1, "voxel_size": 0.005, "shape": {"type": "sphere", "radius": 1}})");
    const std::string limit = "48M";
    const auto dry = runCli({"build", scene, "--dry-run", "--max-memory", limit});
    ASSERT_TRUE(contains(dry.out, "over the limit: the build would go out of core, in ")) << "the test needs a build over the limit\n" << describe(dry);
    const auto whole = dir.path() / "whole.vdb", ooc = dir.path() / "ooc.vdb";
    const auto a = runCli({"build", scene, "-o", whole.string(), "-q"});
    ASSERT_EQ(a.exitCode, 0) << describe(a);
    const auto b = runCli({"build", scene, "-o", ooc.string(), "--max-memory", limit});
    ASSERT_EQ(b.exitCode, 0) << describe(b);
    EXPECT_TRUE(contains(b.out, "out of core, in ")) << describe(b);
    EXPECT_TRUE(lskit_test::readFile(whole) == lskit_test::readFile(ooc)) << "the out-of-core file differs";
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"ooc.vdb", "s.json", "whole.vdb"}));
    // Refused when one root node cannot fit (a limit below the process baseline), nothing written.
    const auto r = runCli({"build", scene, "-o", (dir.path() / "no.vdb").string(), "--max-memory", "10M"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "its largest piece")) << describe(r);
    const auto dryNo = runCli({"build", scene, "--dry-run", "--max-memory", "10M"});
    EXPECT_EQ(dryNo.exitCode, 0) << describe(dryNo);
    EXPECT_TRUE(contains(dryNo.out, "the build would be refused: ") && contains(dryNo.out, "its largest piece")) << describe(dryNo);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"ooc.vdb", "s.json", "whole.vdb"}));
}

TEST(ShardBuild, RefusesBadShardOptions)
{
    lskit_test::TempDir dir;
    const std::string out = (dir.path() / "p.vdb").string();
    auto r = runCli({"build", scenePath("classic_csg.json"), "-o", out, "--shard", "3/3"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "I must be less than N")) << describe(r);
    r = runCli({"build", scenePath("classic_csg.json"), "-o", out, "--shard", "0/2", "--grids", "normal"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "--grids normal: vector grids are not available for pieces")) << describe(r);
    r = runCli({"build", scenePath("classic_csg.json"), "-o", out, "--shard", "0/2", "--mesh", (dir.path() / "m.ply").string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "--mesh, --preview and --nanovdb are not available for pieces")) << describe(r);
    EXPECT_FALSE(std::ifstream(out).good());
}

} // namespace

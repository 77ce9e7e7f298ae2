// SPDX-License-Identifier: Apache-2.0
// Tests of `mpirun -np K lskit build` (issue 18; tools/lskit/mpi_world.h): K = 1, 2 and 3 ranks on
// this machine (oversubscribed, loopback only) write byte for byte (cmp) the file of the
// one-process build, for sharp and smooth CSG, quadrics and a mesh node; a rank that fails makes
// every rank exit non-zero with the failure's message, and nothing is written. Skipped when lskit
// is built without MPI (LSKIT_MPI off).
#include "shard_scenes.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

namespace {

using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;

std::string scenePath(const std::string& name) { return lskit_test::sourcePath("data/scenes/" + name).string(); }

#ifdef LSKIT_MPIEXEC
constexpr bool kHaveMpi = true;
const char* const kMpiexec = LSKIT_MPIEXEC;
#else
constexpr bool kHaveMpi = false;
const char* const kMpiexec = "";
#endif

/// `mpirun -np ranks lskit args...`, loopback only, as root too.
lskit_test::RunResult runMpi(int ranks, const std::vector<std::string>& args)
{
    std::vector<std::string> a{"--oversubscribe", "--allow-run-as-root", "--mca", "btl", "self,tcp",
                               "--mca", "btl_tcp_if_include", "lo", "-np", std::to_string(ranks), LSKIT_CLI};
    a.insert(a.end(), args.begin(), args.end());
    return lskit_test::run(kMpiexec, a);
}

/// The scenes and options the rank counts are checked on: sharp and smooth CSG, a quadric, a
/// mesh node; the write options (half, fog, codecs) and derived grids travel through the pieces too. The smooth
/// blend and the mesh at coarser voxels than their scenes' (4× and 2×): a second or two each.
struct Case {
    const char* scene;
    std::vector<std::string> options;
};
const std::vector<Case> kCases = {
    {"classic_csg.json", {"--grids", "mean_curvature,laplacian"}},
    {"smooth_blend.json", {"--codec", "none", "--voxel-size", "0.08"}},
    {"quadric_gallery.json", {"--half", "--fog"}},
    {"mesh_csg.json", {"--voxel-size", "0.03"}},
};

void expectRanksWriteTheOneProcessFile(int ranks)
{
    if (!kHaveMpi) GTEST_SKIP() << "lskit is built without MPI (LSKIT_MPI off)";
    for (const Case& c : kCases) {
        lskit_test::TempDir dir;
        const std::string whole = (dir.path() / "whole.vdb").string(), mpi = (dir.path() / "mpi.vdb").string();
        std::vector<std::string> args{"build", scenePath(c.scene), "-q", "--threads", "1"};
        args.insert(args.end(), c.options.begin(), c.options.end());
        std::vector<std::string> a = args;
        a.insert(a.end(), {"-o", whole});
        const auto one = runCli(a);
        ASSERT_EQ(one.exitCode, 0) << describe(one);
        a = args;
        a.insert(a.end(), {"-o", mpi});
        const auto r = runMpi(ranks, a);
        ASSERT_EQ(r.exitCode, 0) << describe(r);
        const std::string want = lskit_test::readFile(whole), got = lskit_test::readFile(mpi);
        EXPECT_EQ(got.size(), want.size()) << c.scene;
        EXPECT_TRUE(got == want) << c.scene << " with " << ranks << " ranks: the file differs from the one-process build";
        EXPECT_EQ(dir.list(), (std::vector<std::string>{"mpi.vdb", "whole.vdb"})) << "no piece or temporary file left";
    }
}

TEST(MpiBuild, OneRankWritesTheOneProcessFile) { expectRanksWriteTheOneProcessFile(1); }
TEST(MpiBuild, TwoRanksWriteTheOneProcessFile) { expectRanksWriteTheOneProcessFile(2); }
TEST(MpiBuild, ThreeRanksWriteTheOneProcessFile) { expectRanksWriteTheOneProcessFile(3); }

/// The ranks' pieces cut the one root node of shard_scenes.h's scene, and rank 0 rebuilds its record from theirs.
constexpr const char* kOneRoot = lskit_test::kOneRootSharpScene;

TEST(MpiBuild, RanksCuttingOneRootNodeWriteTheOneProcessFile)
{
    if (!kHaveMpi) GTEST_SKIP() << "lskit is built without MPI (LSKIT_MPI off)";
    lskit_test::TempDir dir;
    const std::string scene = (dir.path() / "one_root.json").string();
    lskit_test::writeFile(scene, kOneRoot);
    const std::vector<std::pair<int, std::vector<std::string>>> runs = {{2, {}}, {3, {"--half", "--fog"}}};
    for (const auto& [ranks, options] : runs) {
        const std::string whole = (dir.path() / "whole.vdb").string(), mpi = (dir.path() / "mpi.vdb").string();
        std::vector<std::string> a{"build", scene, "-q", "--threads", "1", "-o", whole};
        a.insert(a.end(), options.begin(), options.end());
        const auto one = runCli(a);
        ASSERT_EQ(one.exitCode, 0) << describe(one);
        a[a.size() - 1 - options.size()] = mpi;
        const auto r = runMpi(ranks, a);
        ASSERT_EQ(r.exitCode, 0) << describe(r);
        EXPECT_TRUE(lskit_test::readFile(whole) == lskit_test::readFile(mpi)) << ranks << " ranks: the file differs from the one-process build";
    }
}

TEST(MpiBuild, TheSummaryCountsTheRanks)
{
    if (!kHaveMpi) GTEST_SKIP() << "lskit is built without MPI (LSKIT_MPI off)";
    lskit_test::TempDir dir;
    const auto r = runMpi(2, {"build", scenePath("classic_csg.json"), "-o", (dir.path() / "o.vdb").string(), "--threads", "1"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "from 2 MPI ranks")) << describe(r);
    EXPECT_TRUE(contains(r.out, "gather and write")) << describe(r);
}

TEST(MpiBuild, AFailingRankStopsEveryRankAndNothingIsWritten)
{
    if (!kHaveMpi) GTEST_SKIP() << "lskit is built without MPI (LSKIT_MPI off)";
    lskit_test::TempDir dir;
    const std::string out = (dir.path() / "out.vdb").string();
    lskit_test::writeFile(out, "old bytes");
    // A bad scene: every rank fails the same way; the message once, naming the ranks; exit 2.
    auto r = runMpi(2, {"build", scenePath("bad/negative_radius.json"), "-o", out, "--threads", "1"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "lskit: error: ranks 0 and 1 of 2: ")) << describe(r);
    EXPECT_TRUE(contains(r.err, "negative_radius.json")) << describe(r);
    EXPECT_TRUE(contains(r.err, "nothing written")) << describe(r);
    EXPECT_EQ(lskit_test::readFile(out), "old bytes");
    // Rank 0 alone fails (its output's directory is missing): every rank exits non-zero.
    const std::string missing = (dir.path() / "no-such-dir" / "out.vdb").string();
    r = runMpi(3, {"build", scenePath("classic_csg.json"), "-o", missing, "--threads", "1"});
    EXPECT_NE(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.err, "lskit: error: rank 0 of 3: ")) << describe(r);
    EXPECT_TRUE(contains(r.err, "no-such-dir")) << describe(r);
    // Rank 1 alone fails (over its memory limit): two spheres, each inside one 128³ node, the
    // small one (1/6 of the surface) first in the nodes' order: piece 0/2 holds it, piece 1/2 the
    // big one. The limit is between the two pieces' estimated peaks (about 40.7 and 43.4 MiB: the
    // 40 MiB process baseline plus 1.1 × the piece's share of the whole build's 3.7 MiB over it).
    const std::string scene = (dir.path() / "s.json").string();
    lskit_test::writeFile(scene, R"({"lskit": 1, "voxel_size": 0.002, "shape": {"type": "union", "children": [
      {"type": "sphere", "radius": 0.05, "center": [0.128, 0.128, 0.128]}, {"type": "sphere", "radius": 0.11, "center": [0.64, 0.128, 0.128]}]}})");
    r = runMpi(2, {"build", scene, "-o", out, "--threads", "1", "--max-memory", "42M"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "lskit: error: rank 1 of 2: ")) << describe(r);
    EXPECT_FALSE(contains(r.err, "rank 0 of 2")) << describe(r);
    EXPECT_TRUE(contains(r.err, "piece 1/2")) << describe(r);
    EXPECT_EQ(lskit_test::readFile(out), "old bytes");
    // Options that need the whole grid in one process are refused under mpirun.
    r = runMpi(2, {"build", scenePath("classic_csg.json"), "-o", out, "--mesh", (dir.path() / "m.ply").string(), "--threads", "1"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "not available under mpirun")) << describe(r);
    EXPECT_EQ(lskit_test::readFile(out), "old bytes");
    // Derived grids: the scalar ones are built per piece (kCases); vector grids are refused.
    r = runMpi(2, {"build", scenePath("classic_csg.json"), "-o", out, "--grids", "normal", "--threads", "1"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "vector grids are not available for pieces or MPI builds")) << describe(r);
    EXPECT_EQ(lskit_test::readFile(out), "old bytes");
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"out.vdb", "s.json"})) << "no temporary file left";
}

} // namespace

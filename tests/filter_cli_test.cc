// SPDX-License-Identifier: Apache-2.0
// Tests of `lskit filter`: every option against its closed-form answer, the order of operations,
// other grids kept, metadata, usage errors (exit 2, nothing written).
#include "test_util.h"

#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Diagnostics.h>

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

namespace {

using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;

/// Builds the sphere of radius r at voxel vs with a mean-curvature grid beside it.
std::string buildSphere(const TempDir& dir, double r, double vs)
{
    const auto scene = dir / "s.json";
    lskit_test::writeFile(scene, R"({"lskit": 1, "voxel_size": )" + std::to_string(vs) +
                                     R"(, "name": "ball", "shape": {"type": "sphere", "radius": )" + std::to_string(r) + "}}");
    const std::string out = (dir / "s.vdb").string();
    const auto b = runCli({"build", scene.string(), "-o", out, "--grids", "mean_curvature", "--quiet"});
    if (b.exitCode != 0) throw std::runtime_error(describe(b));
    return out;
}

openvdb::FloatGrid::Ptr grid(const std::string& path, const std::string& name)
{
    const lskit::VdbContents c = lskit::readVdb(path);
    return openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::findGrid(c, name, path));
}

/// Largest |value − exact| over the active voxels, in voxels.
double maxError(const openvdb::FloatGrid& g, const std::function<double(double)>& exactOfRadius)
{
    const double vs = g.voxelSize()[0];
    double worst = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const openvdb::Vec3d w = g.transform().indexToWorld(it.getCoord());
        worst = std::max(worst, std::abs(*it - exactOfRadius(w.length())) / vs);
    }
    return worst;
}

// The issue's target: r = 0.5 at voxel 0.01, --offset 0.1, within 0.01 voxel of the r = 0.6 sphere
// over the whole new band.
TEST(FilterCli, OffsetOfTheIssueSphereIsWithinAHundredthOfAVoxel)
{
    TempDir dir;
    const std::string in = buildSphere(dir, 0.5, 0.01), out = (dir / "o.vdb").string();
    const auto r = runCli({"filter", in, "-o", out, "--offset", "0.1"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "offset 0.1")) << r.out;
    const auto g = grid(out, "ball");
    EXPECT_GT(g->activeVoxelCount(), 250000u);
    const double err = maxError(*g, [](double rr) { return rr - 0.6; });
    EXPECT_LT(err, 0.01) << "voxels";
    RecordProperty("max_error_voxels", std::to_string(err));
    EXPECT_EQ(openvdb::tools::checkLevelSet(*g, 8), "");
    // The other grid is kept, and the metadata say what was applied.
    const lskit::VdbContents c = lskit::readVdb(out);
    EXPECT_EQ(c.grids.size(), 2u);
    EXPECT_NO_THROW(lskit::findGrid(c, "mean_curvature", out));
    EXPECT_EQ(g->metaValue<std::string>("lskit_filter"), "offset 0.1");
}

// Each option on a coarser sphere, and operations applied in the order given.
TEST(FilterCli, EveryOptionAndTheirOrder)
{
    TempDir dir;
    const std::string in = buildSphere(dir, 0.5, 0.02), out = (dir / "o.vdb").string();
    struct Case {
        std::vector<std::string> ops;
        std::function<double(double)> exact;
        double tol; // voxels
        std::string meta;
    };
    const std::vector<Case> cases = {
        {{"--offset", "-0.1"}, [](double r) { return r - 0.4; }, 0.01, "offset -0.1"},
        {{"--shell", "0.1"}, [](double r) { return std::abs(r - 0.5) - 0.05; }, 0.01, "shell 0.1"},
        {{"--open", "0.06"}, [](double r) { return r - 0.5; }, 0.01, "open 0.06"},
        {{"--close", "0.06"}, [](double r) { return r - 0.5; }, 0.01, "close 0.06"},
        // shell then offset: the wall 0.45..0.55 grown by 0.02 is 0.43..0.57
        {{"--shell", "0.1", "--offset", "0.02"}, [](double r) { return std::abs(r - 0.5) - 0.07; }, 0.01,
         "shell 0.1; offset 0.02"},
        // offset then shell: the wall around r = 0.6
        {{"--offset", "0.1", "--shell", "0.04"}, [](double r) { return std::abs(r - 0.6) - 0.02; }, 0.01,
         "offset 0.1; shell 0.04"},
        // smoothing moves a sphere of 25 voxels by a fraction of a voxel
        {{"--smooth", "mean:2"}, [](double r) { return r - 0.5; }, 0.5, "smooth mean:2:1"},
        {{"--smooth", "gaussian:2:1"}, [](double r) { return r - 0.5; }, 0.5, "smooth gaussian:2:1"},
        {{"--smooth", "median"}, [](double r) { return r - 0.5; }, 0.5, "smooth median:1:1"},
    };
    for (const Case& c : cases) {
        std::vector<std::string> args = {"filter", in, "-o", out, "--quiet"};
        args.insert(args.end(), c.ops.begin(), c.ops.end());
        const auto r = runCli(args);
        ASSERT_EQ(r.exitCode, 0) << describe(r);
        const auto g = grid(out, "ball");
        EXPECT_LT(maxError(*g, c.exact), c.tol) << c.meta;
        EXPECT_EQ(g->metaValue<std::string>("lskit_filter"), c.meta);
        EXPECT_EQ(openvdb::tools::checkLevelSet(*g, 8), "") << c.meta;
    }
}

TEST(FilterCli, HelpListsTheOperations)
{
    const auto r = runCli({"filter", "--help"});
    EXPECT_EQ(r.exitCode, 0);
    for (const char* o : {"--offset", "--shell", "--open", "--close", "--smooth", "--grid", "--half-width"})
        EXPECT_TRUE(contains(r.out, o)) << o << "\n" << r.out;
}

// Bad input: exit 2, a message naming the problem, and no output file.
TEST(FilterCli, BadInputIsExitTwoAndWritesNothing)
{
    TempDir dir;
    const std::string in = buildSphere(dir, 0.2, 0.02), out = (dir / "o.vdb").string();
    const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
        {{"--smooth", "gausian"}, "did you mean \"gaussian\""},
        {{"--smooth", "mean:0"}, "ITERATIONS must be an integer"},
        {{"--smooth", "mean:2:x"}, "WIDTH"},
        {{"--shell", "-0.1"}, "--shell"},
        {{"--open", "-1"}, "--open"},
        {{"--offset", "nan"}, "finite"},
        {{"--offset", "abc"}, "expected a number"},
        {{"--offset", "-0.3"}, "removes the whole shape"},
        {{}, "no operation given"},
        {{"--grid", "nope", "--offset", "0.1"}, "no grid named \"nope\""},
        {{"--grid", "mean_curvature", "--offset", "0.1"}, "not a level set"},
    };
    for (const auto& [ops, text] : cases) {
        std::vector<std::string> args = {"filter", in, "-o", out};
        args.insert(args.end(), ops.begin(), ops.end());
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_TRUE(contains(r.err, text)) << text << "\n" << r.err;
        EXPECT_FALSE(std::filesystem::exists(out)) << text;
    }
}

} // namespace

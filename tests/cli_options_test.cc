// SPDX-License-Identifier: Apache-2.0
// The CLI's one parsing layer (issue 13, item 4; tools/lskit/options.h) and the usage errors of
// issue 12 (items 6 and 7): every list or vector option parsed once, with one whitespace rule,
// every malformed list an error naming the option and the bad item (exit 2, before any work);
// output extensions checked; unknown options with a did-you-mean.
#include "test_util.h"

#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <filesystem>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;
using lskit_test::writeFile;

const char* kSphere = R"({"lskit": 1, "voxel_size": 0.05, "name": "ball", "shape": {"type": "sphere", "radius": 0.5}})";

/// A scene and its built .vdb in a temporary directory.
class CliOptions : public ::testing::Test {
protected:
    void SetUp() override
    {
        scene = (dir / "s.json").string();
        vdb = (dir / "s.vdb").string();
        writeFile(scene, kSphere);
        const auto r = runCli({"build", scene, "-o", vdb, "-q"});
        ASSERT_EQ(r.exitCode, 0) << describe(r);
    }
    /// Runs the CLI expecting a usage error (exit 2) whose message has every part of `parts`.
    void expectUsageError(const std::vector<std::string>& args, const std::vector<std::string>& parts)
    {
        const auto before = dir.list();
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_EQ(r.err.rfind("lskit: error: ", 0), 0u) << describe(r);
        for (const auto& p : parts) EXPECT_TRUE(contains(r.err, p)) << "expected \"" << p << "\"\n" << describe(r);
        EXPECT_EQ(dir.list(), before) << "a failed command wrote something: " << describe(r);
    }
    TempDir dir;
    std::string scene, vdb;
};

} // namespace

TEST_F(CliOptions, CameraWithABlankInsideAnItemIsAnErrorNamingTheOptionAndTheItem)
{
    const std::string png = (dir / "r.png").string();
    // Issue 13: this used to read the eye's x as 12.
    expectUsageError({"render", vdb, "-o", png, "--camera", "1 2,0,-5,0,0,0"}, {"--camera", "\"1 2\"", "blank"});
    expectUsageError({"render", vdb, "-o", png, "--camera", "1,2,3"}, {"--camera", "3 item(s)", "6 or 7"});
    expectUsageError({"render", vdb, "-o", png, "--camera", "1,2,3,4,5,6,7,8"}, {"--camera", "8 item(s)"});
    expectUsageError({"render", vdb, "-o", png, "--camera", "a,2,3,0,0,0"}, {"--camera", "item 1 \"a\"", "not a finite number"});
    expectUsageError({"render", vdb, "-o", png, "--camera", "1,2,3,0,0,nan"}, {"--camera", "item 6 \"nan\""});
    expectUsageError({"render", vdb, "-o", png, "--camera", "1,2,3,,0,0"}, {"--camera", "item 4", "empty"});
    expectUsageError({"render", vdb, "-o", png, "--camera", "1,2,3,1,2,3"}, {"--camera", "eye and target coincide"});
    expectUsageError({"render", vdb, "-o", png, "--camera", "1,2,3,0,0,0,180"}, {"--camera", "field of view"});
}

TEST_F(CliOptions, BlanksAroundItemsAreIgnoredEverywhere)
{
    const std::string png = (dir / "r.png").string();
    auto r = runCli({"render", vdb, "-o", png, "--camera", " 0, -5 ,0,0,0,0 ,40", "--size", " 64 x 48 ", "--range",
                     "-1, 3", "--color", "mean_curvature", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(fs::exists(png));
    const std::string out = (dir / "d.vdb").string();
    r = runCli({"analyze", vdb, "-o", out, "--grids", "mean_curvature, gradient,mean_curvature", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const auto c = lskit::readVdb(out);
    ASSERT_EQ(c.grids.size(), 3u); // duplicates kept once, in the order given
    EXPECT_EQ(c.grids[1]->getName(), "mean_curvature");
    EXPECT_EQ(c.grids[2]->getName(), "gradient");
}

TEST_F(CliOptions, SizesRangesGridsColormapsViewsAndStepsAreCheckedWhileParsing)
{
    const std::string png = (dir / "r.png").string(), out = (dir / "d.vdb").string();
    for (const char* bad : {"800", "800x", "x600", "0x600", "800x0", "-8x6", "8.5x6", "axb", "800x600x2", "20000x10"})
        expectUsageError({"render", vdb, "-o", png, "--size", bad}, {"--size", "WIDTHxHEIGHT"});
    expectUsageError({"build", scene, "-o", out, "--preview", png, "--preview-size", "64x"}, {"--preview-size"});
    for (const char* bad : {"1", "2,1", "a,b", "1,nan", "1,2,3", "1, 2x", "1,,2"})
        expectUsageError({"render", vdb, "-o", png, "--color", "mean_curvature", "--range", bad}, {"--range"});
    expectUsageError({"mesh", vdb, "-o", (dir / "m.ply").string(), "--range", "1 2,3"}, {"--range", "\"1 2\""});
    expectUsageError({"analyze", vdb, "-o", out, "--grids", "normal,,k1"}, {"--grids", "item 2", "empty"});
    expectUsageError({"analyze", vdb, "-o", out, "--grids", "normal,"}, {"--grids", "item 2", "empty"});
    expectUsageError({"analyze", vdb, "-o", out, "--grids", "mean_curvature,curvature"},
                     {"--grids", "\"curvature\"", "gaussian_curvature"});
    expectUsageError({"build", scene, "-o", out, "--grids", "mean curvature"}, {"--grids", "\"mean curvature\"", "blank"});
    expectUsageError({"render", vdb, "-o", png, "--colormap", "jet"}, {"--colormap", "\"jet\"", "viridis"});
    expectUsageError({"render", vdb, "-o", png, "--view", "diagonal"}, {"--view", "\"diagonal\"", "front"});
    expectUsageError({"build", scene, "-o", out, "--preview", png, "--preview-view", "sid"},
                     {"--preview-view", "did you mean \"side\""});
    expectUsageError({"accuracy", "--eps", "1e-3,abc"}, {"--eps", "item 2 \"abc\""});
    expectUsageError({"accuracy", "--surfaces", "sphere,,torus"}, {"--surfaces", "item 2", "empty"});
    expectUsageError({"accuracy", "--surfaces", "cube"}, {"--surfaces", "\"cube\"", "hyperboloid"});
    expectUsageError({"accuracy", "--operators", "central3"}, {"--operators", "\"central3\"", "did you mean \"central2\""});
    expectUsageError({"mesh", vdb, "-o", (dir / "m.ply").string(), "--attributes", "mean_curvature,,k1"},
                     {"--attributes", "item 2"});
}

TEST_F(CliOptions, OutputExtensionsMustMatchWhatTheVerbWrites)
{
    expectUsageError({"build", scene, "-o", (dir / "out.ply").string()}, {"--output", "out.ply", ".vdb"});
    expectUsageError({"build", scene, "-o", (dir / "out.txt").string()}, {"--output", ".vdb"});
    expectUsageError({"render", vdb, "-o", (dir / "r.jpg").string()}, {"--output", "r.jpg", ".png"});
    expectUsageError({"build", scene, "-o", (dir / "o.vdb").string(), "--preview", (dir / "p.jpg").string()},
                     {"--preview", "p.jpg", ".png"});
    expectUsageError({"build", scene, "-o", (dir / "o.vdb").string(), "--mesh", (dir / "m.vdb").string()},
                     {"m.vdb", ".ply, .obj or .stl"}); // the mesh writer's own words
    expectUsageError({"analyze", vdb, "-o", (dir / "a.png").string()}, {"--output", ".vdb"});
    expectUsageError({"accuracy", "--plot", (dir / "p.jpg").string(), "--levels", "1"}, {"--plot", ".png"});
    // Upper case is the same extension.
    const auto r = runCli({"build", scene, "-o", (dir / "UP.VDB").string(), "-q"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
}

TEST_F(CliOptions, UnknownOptionGetsTheUsualPrefixAndADidYouMean)
{
    expectUsageError({"build", scene, "-o", (dir / "o.vdb").string(), "--voxelsize", "0.02"},
                     {"unknown option \"--voxelsize\"", "did you mean \"--voxel-size\"", "lskit build --help"});
    expectUsageError({"render", vdb, "-o", (dir / "r.png").string(), "--camra=1,2,3,0,0,0"},
                     {"unknown option \"--camra\"", "did you mean \"--camera\""});
    expectUsageError({"info", vdb, "--frobnicate"}, {"unknown option \"--frobnicate\""});
    // A stray positional argument is still reported (CLI11's words, with the prefix).
    expectUsageError({"info", vdb, "extra"}, {"extra"});
    // Other usage errors have the prefix too.
    expectUsageError({"build", scene, "-o", (dir / "o.vdb").string(), "--order", "3"}, {"--order"});
}

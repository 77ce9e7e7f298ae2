// SPDX-License-Identifier: Apache-2.0
// Tests of the lskit command line (tools/lskit): runs the built executable and checks exit codes,
// output and the files it writes.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <openvdb/openvdb.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>
#include <regex>
#include <string>
#include <vector>

#ifndef LSKIT_CLI
#error "LSKIT_CLI must be defined (tests/CMakeLists.txt does)"
#endif

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;

std::string scenePath(const std::string& name) { return lskit_test::sourcePath("data/scenes/" + name).string(); }

/// A small, fast scene with the default grid name.
const char* kSmallScene = R"({
  "lskit": 1,
  "voxel_size": 0.1,
  "shape": {"type": "sphere", "radius": 0.5}
})";

std::string writeSmallScene(const TempDir& dir)
{
    const auto p = dir / "small.json";
    lskit_test::writeFile(p, kSmallScene);
    return p.string();
}

openvdb::FloatGrid::Ptr readGrid(const std::string& path, const std::string& name)
{
    const lskit::VdbContents c = lskit::readVdb(path);
    return openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::findGrid(c, name, path));
}

// ------------------------------------------------------------------------------------------------
// Usage.

TEST(Cli, VersionPrintsLskitAndExitsZero)
{
    const auto r = runCli({"--version"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_EQ(r.out.rfind("lskit ", 0), 0u) << describe(r);
    EXPECT_TRUE(contains(r.out, lskit::versionString())) << describe(r);
}

// --version names the allocator the executable runs on. Built with jemalloc (LSKIT_JEMALLOC), it is
// jemalloc's own report of its options: transparent huge pages must be on (tools/lskit/allocator.cpp's
// malloc_conf reached jemalloc), and MALLOC_CONF in the environment overrides them as jemalloc(3) says.
// Every arena was given its large first mapping (useHugePageExtents()), unless LSKIT_NO_HUGE_EXTENTS=1
// asks for jemalloc's own growth.
TEST(Cli, VersionNamesTheAllocatorAndItsHugePages)
{
    const auto r = runCli({"--version"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    if (contains(r.out, "allocator: jemalloc ")) {
        EXPECT_TRUE(contains(r.out, "(thp: always; arenas: each started on one 32 MiB mapping)")) << describe(r);
        ::setenv("MALLOC_CONF", "thp:never", 1);
        const auto over = runCli({"--version"});
        ::unsetenv("MALLOC_CONF");
        EXPECT_TRUE(contains(over.out, "(thp: never;")) << describe(over);
        ::setenv("LSKIT_NO_HUGE_EXTENTS", "1", 1);
        const auto own = runCli({"--version"});
        ::unsetenv("LSKIT_NO_HUGE_EXTENTS");
        EXPECT_TRUE(contains(own.out, "arenas: jemalloc's own growth)")) << describe(own);
    } else {
        EXPECT_TRUE(contains(r.out, "allocator: the system's malloc")) << describe(r);
    }
}

TEST(Cli, HelpExitsZeroAndListsVerbs)
{
    const auto r = runCli({"--help"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "build")) << describe(r);
    EXPECT_TRUE(contains(r.out, "info")) << describe(r);
    EXPECT_TRUE(contains(r.out, "--version")) << describe(r);
}

TEST(Cli, BuildHelpListsItsOptions)
{
    const auto r = runCli({"build", "--help"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    for (const char* opt : {"--output", "--voxel-size", "--half-width", "--threads", "--quiet"})
        EXPECT_TRUE(contains(r.out, opt)) << opt << "\n" << describe(r);
}

TEST(Cli, InfoHelpListsItsOptions)
{
    const auto r = runCli({"info", "--help"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "--json")) << describe(r);
}

TEST(Cli, NoVerbIsUsageError)
{
    const auto r = runCli({});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_FALSE(r.err.empty()) << describe(r);
}

TEST(Cli, UnknownVerbIsUsageError)
{
    const auto r = runCli({"frobnicate"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "unknown verb \"frobnicate\"")) << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
    // Not hidden behind --help either.
    const auto h = runCli({"frobnicate", "--help"});
    EXPECT_EQ(h.exitCode, 2) << describe(h);
    EXPECT_TRUE(contains(h.err, "unknown verb")) << describe(h);
}

TEST(Cli, UnknownOptionIsUsageError)
{
    TempDir dir;
    const auto r = runCli({"build", writeSmallScene(dir), "-o", (dir / "o.vdb").string(), "--frobnicate"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "--frobnicate")) << describe(r);
    EXPECT_FALSE(fs::exists(dir / "o.vdb"));
    const auto top = runCli({"--frobnicate"});
    EXPECT_EQ(top.exitCode, 2) << describe(top);
}

TEST(Cli, BuildWithoutOutputIsUsageError)
{
    TempDir dir;
    const auto r = runCli({"build", writeSmallScene(dir)});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
}

TEST(Cli, BadOverrideValuesAreUsageErrors)
{
    TempDir dir;
    const std::string scene = writeSmallScene(dir);
    const std::string out = (dir / "o.vdb").string();
    for (const std::vector<std::string>& extra :
         {std::vector<std::string>{"--voxel-size", "-1"}, {"--voxel-size", "0"}, {"--voxel-size", "abc"},
          {"--half-width", "0.5"}, {"--threads", "0"}}) {
        std::vector<std::string> args = {"build", scene, "-o", out};
        args.insert(args.end(), extra.begin(), extra.end());
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_FALSE(r.err.empty()) << describe(r);
        EXPECT_FALSE(fs::exists(out)) << describe(r);
    }
}

// ------------------------------------------------------------------------------------------------
// build.

TEST(Cli, BuildWritesTheLevelSet)
{
    TempDir dir;
    const std::string out = (dir / "out.vdb").string();
    const auto r = runCli({"build", scenePath("spheres_union.json"), "-o", out});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "active voxels")) << describe(r);
    EXPECT_TRUE(contains(r.out, out)) << describe(r);
    EXPECT_TRUE(r.err.empty()) << describe(r);
    ASSERT_TRUE(fs::is_regular_file(out));
    EXPECT_EQ(dir.list(), std::vector<std::string>{"out.vdb"}) << "temporary files left behind";

    const auto grid = readGrid(out, "spheres_union"); // the scene's "name"
    ASSERT_TRUE(grid);
    EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_NEAR(grid->voxelSize()[0], 0.02, 1e-12);
    EXPECT_NEAR(grid->background(), 0.06f, 1e-6);
    EXPECT_GT(grid->activeVoxelCount(), 0u);
    // The summary reports the grid's active voxel count.
    std::smatch m;
    ASSERT_TRUE(std::regex_search(r.out, m, std::regex("([0-9]+) active voxels"))) << describe(r);
    EXPECT_EQ(std::stoull(m[1]), grid->activeVoxelCount()) << describe(r);
    auto scene = grid->getMetadata<openvdb::StringMetadata>("lskit_scene");
    ASSERT_TRUE(scene);
    EXPECT_EQ(scene->value(), lskit_test::readFile(scenePath("spheres_union.json")));
}

TEST(Cli, BuildDefaultGridNameIsSurface)
{
    TempDir dir;
    const std::string out = (dir / "out.vdb").string();
    const auto r = runCli({"build", writeSmallScene(dir), "-o", out});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const lskit::VdbContents c = lskit::readVdb(out);
    ASSERT_EQ(c.grids.size(), 1u);
    EXPECT_EQ(c.grids[0]->getName(), "surface");
    EXPECT_EQ(c.grids[0]->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_TRUE(contains(r.out, "\"surface\"")) << describe(r);
}

TEST(Cli, BuildOverridesVoxelSizeAndHalfWidth)
{
    TempDir dir;
    const std::string out = (dir / "out.vdb").string();
    const auto r = runCli(
        {"build", scenePath("spheres_union.json"), "-o", out, "--voxel-size", "0.04", "--half-width", "2"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const auto grid = readGrid(out, "spheres_union");
    ASSERT_TRUE(grid);
    EXPECT_NEAR(grid->voxelSize()[0], 0.04, 1e-12);
    EXPECT_NEAR(grid->voxelSize()[2], 0.04, 1e-12);
    EXPECT_NEAR(grid->background(), 2 * 0.04, 1e-6);
    // Every active value is inside the band.
    for (auto it = grid->cbeginValueOn(); it; ++it) {
        ASSERT_LE(std::abs(*it), grid->background() + 1e-6f) << it.getCoord();
    }
}

TEST(Cli, BuildQuietPrintsNothing)
{
    TempDir dir;
    const std::string out = (dir / "out.vdb").string();
    const auto r = runCli({"build", writeSmallScene(dir), "-o", out, "--quiet"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_EQ(r.out, "") << describe(r);
    EXPECT_EQ(r.err, "") << describe(r);
    EXPECT_TRUE(fs::is_regular_file(out));
    const auto q = runCli({"build", writeSmallScene(dir), "-q", "-o", (dir / "out2.vdb").string(), "--threads", "1"});
    EXPECT_EQ(q.exitCode, 0) << describe(q);
    EXPECT_EQ(q.out, "") << describe(q);
}

TEST(Cli, BuildReplacesAnExistingOutput)
{
    TempDir dir;
    const auto out = dir / "out.vdb";
    lskit_test::writeFile(out, "old");
    const auto r = runCli({"build", writeSmallScene(dir), "-o", out.string(), "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_EQ(lskit::readVdb(out.string()).grids.size(), 1u);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"out.vdb", "small.json"}));
}

TEST(Cli, BadScenesExitTwoAndWriteNothing)
{
    // What stderr must name for each bad scene (besides the file name).
    const std::map<std::string, std::string> where = {
        {"mixed_transform.json", "/shape/transform"},
        {"negative_radius.json", "/shape/children/1/radius"},
        {"one_child.json", "/shape/children"},
        {"syntax_error.json", ":3:"},
        {"unbounded_no_domain.json", "/shape/children/1"},
        {"unknown_key.json", "/shape/radios"},
        {"unknown_type.json", "/shape/children/1/type"},
        {"wrong_version.json", "/lskit"},
    };
    TempDir dir;
    std::size_t count = 0;
    for (const auto& entry : fs::directory_iterator(lskit_test::sourcePath("data/scenes/bad"))) {
        if (!entry.is_regular_file()) continue;
        ++count;
        const std::string scene = entry.path().string();
        const std::string name = entry.path().filename().string();
        SCOPED_TRACE(name);
        const std::string out = (dir / (name + ".vdb")).string();
        const auto r = runCli({"build", scene, "-o", out});
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_TRUE(contains(r.err, "lskit: error: ")) << describe(r);
        EXPECT_TRUE(contains(r.err, scene)) << describe(r);
        if (auto it = where.find(name); it != where.end()) {
            if (it->second[0] == ':') {
                EXPECT_TRUE(contains(r.err, scene + it->second)) << describe(r);
            } else {
                // "SCENE:LINE:COLUMN: /pointer" (issue 12: pointer errors have their position too).
                const std::size_t at = r.err.find(scene + ":");
                ASSERT_NE(at, std::string::npos) << describe(r);
                std::size_t i = at + scene.size() + 1;
                auto digits = [&] {
                    const std::size_t b = i;
                    while (i < r.err.size() && std::isdigit(static_cast<unsigned char>(r.err[i]))) ++i;
                    return i > b;
                };
                EXPECT_TRUE(digits()) << describe(r);
                EXPECT_EQ(r.err[i++], ':') << describe(r);
                EXPECT_TRUE(digits()) << describe(r);
                EXPECT_EQ(r.err.compare(i, 2 + it->second.size(), ": " + it->second), 0) << describe(r);
            }
        }
        EXPECT_TRUE(r.out.empty()) << describe(r);
        EXPECT_FALSE(fs::exists(out)) << describe(r);
    }
    EXPECT_GE(count, where.size());
    EXPECT_TRUE(dir.list().empty()) << "files left behind";
}

TEST(Cli, FailedBuildLeavesExistingOutputByteIdentical)
{
    TempDir dir;
    const auto out = dir / "out.vdb";
    // A real, earlier output.
    ASSERT_EQ(runCli({"build", writeSmallScene(dir), "-o", out.string(), "-q"}).exitCode, 0);
    const std::string before = lskit_test::readFile(out);
    for (const char* bad : {"negative_radius.json", "syntax_error.json", "unbounded_no_domain.json"}) {
        SCOPED_TRACE(bad);
        const auto r = runCli({"build", lskit_test::sourcePath(std::string("data/scenes/bad/") + bad).string(), "-o",
                               out.string()});
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_EQ(lskit_test::readFile(out), before);
    }
    // A build that fails after the scene was read (empty level set: the surface misses the domain).
    const auto missing = dir / "misses.json";
    lskit_test::writeFile(missing, R"({"lskit": 1, "voxel_size": 0.1,
        "domain": {"min": [5, 5, 5], "max": [6, 6, 6]},
        "shape": {"type": "sphere", "radius": 0.5}})");
    const auto r = runCli({"build", missing.string(), "-o", out.string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "empty")) << describe(r);
    EXPECT_EQ(lskit_test::readFile(out), before);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"misses.json", "out.vdb", "small.json"}));
}

TEST(Cli, BuildMissingSceneFileExitsTwo)
{
    // A missing input is bad input (InputFileError): exit 2, like a wrong scene.
    TempDir dir;
    const std::string scene = (dir / "nope.json").string();
    const auto r = runCli({"build", scene, "-o", (dir / "o.vdb").string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "No such file or directory")) << describe(r);
    EXPECT_TRUE(contains(r.err, scene)) << describe(r);
    EXPECT_TRUE(dir.list().empty());
}

TEST(Cli, BuildIntoMissingDirectoryIsIoError)
{
    TempDir dir;
    const std::string out = (dir / "nodir" / "o.vdb").string();
    const auto r = runCli({"build", writeSmallScene(dir), "-o", out});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_TRUE(contains(r.err, out)) << describe(r);
    EXPECT_TRUE(contains(r.err, "does not exist")) << describe(r);
    EXPECT_EQ(dir.list(), std::vector<std::string>{"small.json"});
}

// ------------------------------------------------------------------------------------------------
// info.

class CliInfo : public ::testing::Test {
protected:
    void SetUp() override
    {
        out = (dir / "out.vdb").string();
        const auto r = runCli({"build", scenePath("spheres_union.json"), "-o", out, "-q"});
        ASSERT_EQ(r.exitCode, 0) << describe(r);
        grid = readGrid(out, "spheres_union");
        ASSERT_TRUE(grid);
    }
    TempDir dir;
    std::string out;
    openvdb::FloatGrid::Ptr grid;
};

TEST_F(CliInfo, TextListsTheGrid)
{
    const auto r = runCli({"info", out});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, out + ": 1 grid(s)")) << describe(r);
    EXPECT_TRUE(contains(r.out, "\"spheres_union\"")) << describe(r);
    EXPECT_TRUE(contains(r.out, "level set")) << describe(r);
    EXPECT_TRUE(contains(r.out, "voxel size 0.02")) << describe(r);
    EXPECT_TRUE(contains(r.out, std::to_string(grid->activeVoxelCount()) + " active voxels")) << describe(r);
    EXPECT_TRUE(contains(r.out, "lskit_redistanced = false")) << describe(r);
    EXPECT_TRUE(contains(r.out, "bytes of scene JSON")) << describe(r);
    EXPECT_TRUE(r.err.empty()) << describe(r);
}

TEST_F(CliInfo, JsonOutputParses)
{
    const auto r = runCli({"info", out, "--json"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    nlohmann::json j;
    ASSERT_NO_THROW(j = nlohmann::json::parse(r.out)) << describe(r);
    EXPECT_EQ(j.at("file"), out);
    ASSERT_EQ(j.at("grids").size(), 1u);
    const auto& g = j["grids"][0];
    EXPECT_EQ(g.at("name"), "spheres_union");
    EXPECT_EQ(g.at("class"), "level set");
    EXPECT_EQ(g.at("type"), "float");
    EXPECT_GT(g.at("active_voxels").get<long long>(), 0);
    EXPECT_EQ(g.at("active_voxels").get<unsigned long long>(), grid->activeVoxelCount());
    EXPECT_NEAR(g.at("voxel_size")[0].get<double>(), 0.02, 1e-12);
    EXPECT_NEAR(g.at("background").get<double>(), 0.06, 1e-6);
    ASSERT_EQ(g.at("value_range").size(), 2u);
    EXPECT_LT(g["value_range"][0].get<double>(), 0.0);
    EXPECT_GT(g["value_range"][1].get<double>(), 0.0);
    EXPECT_EQ(g.at("lskit_scene"), lskit_test::readFile(scenePath("spheres_union.json")));
    EXPECT_EQ(g.at("metadata").at("lskit_redistanced"), false);
    EXPECT_FALSE(g.at("metadata").contains("lskit_scene"));
    // The world bbox of two unit spheres at x = ∓0.5, within a band of 3 voxels.
    ASSERT_TRUE(g.contains("world_bbox"));
    EXPECT_NEAR(g["world_bbox"][0][0].get<double>(), -1.5, 0.1);
    EXPECT_NEAR(g["world_bbox"][1][0].get<double>(), 1.5, 0.1);
}

TEST(Cli, InfoMissingFileExitsTwo)
{
    // A missing input is an InputFileError: exit 2 (before issue 6 it was 1).
    TempDir dir;
    const std::string path = (dir / "missing.vdb").string();
    const auto r = runCli({"info", path});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, path)) << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
}

TEST(Cli, InfoOnADirectoryExitsTwo)
{
    TempDir dir;
    const auto r = runCli({"info", dir.path().string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "is a directory")) << describe(r);
}

TEST(Cli, InfoNotAVdbExitsTwo)
{
    TempDir dir;
    const auto path = dir / "text.vdb";
    lskit_test::writeFile(path, "definitely not a volume\n");
    const auto r = runCli({"info", path.string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, path.string() + ": not a VDB")) << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
}

TEST(Cli, InfoTruncatedVdbExitsTwo)
{
    TempDir dir;
    const auto full = dir / "full.vdb";
    ASSERT_EQ(runCli({"build", writeSmallScene(dir), "-o", full.string(), "-q"}).exitCode, 0);
    const std::string bytes = lskit_test::readFile(full);
    const auto cut = dir / "cut.vdb";
    lskit_test::writeFile(cut, bytes.substr(0, bytes.size() / 2));
    const auto r = runCli({"info", cut.string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, cut.string())) << describe(r);
}

TEST(Cli, InfoWithoutFileIsUsageError)
{
    const auto r = runCli({"info"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_FALSE(r.err.empty()) << describe(r);
}

} // namespace

namespace {

// Ctrl-C / SIGTERM during a long build: distinct exit code, the existing output untouched, no
// temporary file left behind.
TEST(CliInterrupt, SignalStopsBuildAndKeepsExistingOutput)
{
    lskit_test::TempDir dir;
    const std::string scene = (dir / "big.json").string(), out = (dir / "out.vdb").string();
    {
        std::ofstream(scene) << R"({"lskit": 1, "voxel_size": 0.0009765625, "shape": {"type": "sphere", "radius": 1}})";
        std::ofstream(out) << "previous content";
    }
    for (const auto& [sig, code] : {std::pair<int, int>{SIGINT, 130}, {SIGTERM, 143}}) {
        EXPECT_EQ(lskit_test::interrupt({"build", scene, "-o", out}, sig, 150).code, code) << "signal " << sig;
        EXPECT_EQ(lskit_test::readFile(out), "previous content");
        std::size_t files = 0;
        for (const auto& e : std::filesystem::directory_iterator(dir.path())) (void)e, ++files;
        EXPECT_EQ(files, 2u) << "temporary files left behind";
    }
}

} // namespace

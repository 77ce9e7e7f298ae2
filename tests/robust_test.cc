// SPDX-License-Identifier: Apache-2.0
// Robustness of the command line and the library (issue 6): limits (--dry-run, --max-memory),
// interruption in every long step, the progress bar, bad inputs and outputs, determinism across
// thread counts, and the regression inputs found by fuzzing (tests/data/fuzz/). The table of
// cases is docs/errors.md.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <chrono>
#include <csignal>
#include <cstring>
#include <functional>
#include <mutex>
#include <optional>
#include <set>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <sys/resource.h>
#include <time.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#ifndef LSKIT_CLI
#error "LSKIT_CLI must be defined (tests/CMakeLists.txt does)"
#endif

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;

std::string writeScene(const TempDir& dir, const std::string& name, const std::string& text)
{
    const auto p = dir / name;
    lskit_test::writeFile(p, text);
    return p.string();
}

std::string sphereScene(double voxelSize, const std::string& transform = "")
{
    return R"({"lskit": 1, "voxel_size": )" + std::to_string(voxelSize)
           + R"(, "shape": {"type": "sphere", "radius": 1)" + (transform.empty() ? "" : ", " + transform) + "}}";
}

// ------------------------------------------------------------------------------------------------
// Limits: --dry-run and --max-memory.

TEST(Limits, DryRunPrintsTheEstimateAndWritesNothing)
{
    TempDir dir;
    const std::string scene = writeScene(dir, "s.json", sphereScene(0.01));
    const auto r = runCli({"build", scene, "--dry-run"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "active voxels")) << describe(r);
    EXPECT_TRUE(contains(r.out, "leaves")) << describe(r);
    EXPECT_TRUE(contains(r.out, "peak memory")) << describe(r);
    EXPECT_TRUE(contains(r.out, "nothing written")) << describe(r);
    EXPECT_TRUE(r.err.empty()) << describe(r);
    // A sphere of radius 1 at 1/100 has 4π·6·100² ≈ 754,000 active voxels.
    EXPECT_TRUE(contains(r.out, "about 7.54e+05 active voxels")) << describe(r);
    // With -o, the output is not touched either.
    const auto out = dir / "o.vdb";
    lskit_test::writeFile(out, "previous");
    const auto r2 = runCli({"build", scene, "-o", out.string(), "--dry-run"});
    EXPECT_EQ(r2.exitCode, 0) << describe(r2);
    EXPECT_EQ(lskit_test::readFile(out), "previous");
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"o.vdb", "s.json"}));
}

TEST(Limits, DryRunSaysWhenTheBuildWouldBeRefused)
{
    TempDir dir;
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(0.01)), "--dry-run", "--max-memory", "1M"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "would be refused")) << describe(r);
    EXPECT_TRUE(contains(r.out, "--max-memory 1M")) << describe(r);
}

TEST(Limits, MaxMemoryRefusesBeforeAllocatingWithExitTwo)
{
    TempDir dir;
    const std::string scene = writeScene(dir, "s.json", sphereScene(0.01));
    const auto out = dir / "o.vdb";
    const auto r = runCli({"build", scene, "-o", out.string(), "--max-memory", "10M"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, scene + ": the build would need about")) << describe(r);
    EXPECT_TRUE(contains(r.err, "peak memory")) << describe(r);
    EXPECT_TRUE(contains(r.err, "more than the limit of 10.0 MiB (--max-memory 10M)")) << describe(r);
    EXPECT_FALSE(fs::exists(out));
    // The same build fits a larger limit.
    const auto ok = runCli({"build", scene, "-o", out.string(), "--max-memory", "2G", "-q"});
    EXPECT_EQ(ok.exitCode, 0) << describe(ok);
}

TEST(Limits, DefaultLimitRefusesAnAbsurdSceneQuickly)
{
    // 1e-5 voxels over a unit sphere: 7.5e11 active voxels, terabytes. Refused from the estimate by
    // the default limit (a share of MemAvailable) before anything is allocated: fast.
    TempDir dir;
    const std::string scene = writeScene(dir, "s.json", sphereScene(1e-5));
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = runCli({"build", scene, "-o", (dir / "o.vdb").string()});
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "default: 80% of the")) << describe(r);
    EXPECT_TRUE(contains(r.err, "TiB")) << describe(r);
    EXPECT_LT(seconds, 10.0);
    EXPECT_EQ(dir.list(), std::vector<std::string>{"s.json"});
    // Numbers that overflow the estimate are refused too, with words instead of "inf".
    const auto huge = runCli({"build", writeScene(dir, "h.json", R"({"lskit": 1, "voxel_size": 1e-300,
        "shape": {"type": "sphere", "radius": 1e300}})"), "-o", (dir / "o.vdb").string()});
    EXPECT_EQ(huge.exitCode, 2) << describe(huge);
    EXPECT_TRUE(contains(huge.err, "overflows")) << describe(huge);
}

TEST(Limits, BadMaxMemoryIsAnInputError)
{
    TempDir dir;
    const std::string scene = writeScene(dir, "s.json", sphereScene(0.1));
    for (const char* bad : {"lots", "-5G", "0", "12Q"}) {
        const auto r = runCli({"build", scene, "-o", (dir / "o.vdb").string(), "--max-memory", bad});
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_TRUE(contains(r.err, "invalid memory size")) << describe(r);
    }
    EXPECT_FALSE(fs::exists(dir / "o.vdb"));
}

TEST(Limits, OutputIsRequiredExceptForDryRun)
{
    TempDir dir;
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(0.1))});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output is required")) << describe(r);
}

// ------------------------------------------------------------------------------------------------
// Interruption in every long step.

using lskit_test::Interrupted;
using lskit_test::interrupt;

bool hasTempFile(const fs::path& dir)
{
    for (const auto& e : fs::directory_iterator(dir))
        if (contains(e.path().filename().string(), ".tmp-")) return true;
    return false;
}

void expectStoppedCleanly(const Interrupted& r, int expectedCode, const TempDir& dir, const fs::path& out)
{
    EXPECT_EQ(r.code, expectedCode);
    EXPECT_LT(r.afterSignal, 2.0) << "seconds from the signal to the exit";
    EXPECT_EQ(lskit_test::readFile(out), "previous content");
    EXPECT_FALSE(hasTempFile(dir.path())) << "temporary file left behind";
}

TEST(Interrupt, DuringRedistancing)
{
    // A sphere under a non-uniform scale: rasterizing takes a few percent of the time, the
    // foot-point redistancing the rest (seconds), so a signal after 1 s lands in it.
    TempDir dir;
    const std::string scene =
        writeScene(dir, "s.json", sphereScene(0.003, R"("transform": {"scale": [1, 0.7, 0.4]})"));
    const auto out = dir / "o.vdb";
    lskit_test::writeFile(out, "previous content");
    expectStoppedCleanly(interrupt({"build", scene, "-o", out.string()}, SIGINT, 1000), 130, dir, out);
}

TEST(Interrupt, DuringSmoothCsg)
{
    // A smooth union: the children, the blend and its redistancing.
    TempDir dir;
    // (A small blend: the children are rasterized with a band widened by 5k/4, which for
    // k = 0.3 at this voxel size would be gigabytes and could be refused by the default limit.)
    const std::string scene = writeScene(dir, "s.json", R"({"lskit": 1, "voxel_size": 0.004, "shape":
        {"type": "union", "blend": 0.05, "children": [{"type": "sphere", "radius": 1, "center": [-0.5, 0, 0]},
                                                     {"type": "sphere", "radius": 1, "center": [0.5, 0, 0]}]}})");
    const auto out = dir / "o.vdb";
    lskit_test::writeFile(out, "previous content");
    expectStoppedCleanly(interrupt({"build", scene, "-o", out.string(), "--max-memory", "16G"}, SIGTERM, 800), 143,
                         dir, out);
}

TEST(Interrupt, DuringManyChildSharpCsg)
{
    // 400 spheres: rasterizing and composing alternate in the parallel reduction.
    std::string children;
    for (int i = 0; i < 400; ++i) {
        const double x = (i % 20) * 0.1 - 1, y = (i / 20) * 0.1 - 1;
        children += std::string(i ? "," : "") + R"({"type": "sphere", "radius": 0.08, "center": [)"
                    + std::to_string(x) + "," + std::to_string(y) + ",0]}";
    }
    TempDir dir;
    const std::string scene = writeScene(
        dir, "s.json", R"({"lskit": 1, "voxel_size": 0.0008, "shape": {"type": "union", "children": [)" + children + "]}}");
    const auto out = dir / "o.vdb";
    lskit_test::writeFile(out, "previous content");
    expectStoppedCleanly(interrupt({"build", scene, "-o", out.string()}, SIGINT, 700), 130, dir, out);
}

TEST(Interrupt, DuringTheWrite)
{
    // A sphere at 1/1024 (79 M active voxels) builds in a few seconds and takes several more to
    // write: wait for the temporary file to appear, then signal.
    TempDir dir;
    const std::string scene = writeScene(dir, "s.json", sphereScene(1.0 / 1024));
    const auto out = dir / "o.vdb";
    lskit_test::writeFile(out, "previous content");
    const auto r = interrupt({"build", scene, "-o", out.string()}, SIGINT, 200, [&] { return hasTempFile(dir.path()); });
    expectStoppedCleanly(r, 130, dir, out);
}

// ------------------------------------------------------------------------------------------------
// Progress bar.

/// Runs lskit under a pseudo-terminal (python3's pty module, Debian's /usr/bin/python3) and
/// returns everything it printed (stdout and stderr share the terminal).
lskit_test::RunResult runUnderPty(const TempDir& dir, const std::vector<std::string>& args)
{
    const std::string script = writeScene(dir, "pty_run.py", R"(import os, pty, sys
pid, fd = pty.fork()
if pid == 0:
    os.execv(sys.argv[1], sys.argv[1:])
out = b""
while True:
    try:
        data = os.read(fd, 65536)
    except OSError:
        break
    if not data:
        break
    out += data
_, status = os.waitpid(pid, 0)
sys.stdout.buffer.write(out)
sys.exit(os.WEXITSTATUS(status) if os.WIFEXITED(status) else 99)
)");
    std::vector<std::string> all{script, LSKIT_CLI};
    all.insert(all.end(), args.begin(), args.end());
    return lskit_test::run("/usr/bin/python3", all);
}

TEST(Progress, NothingExtraWhenStderrIsNotATerminal)
{
    TempDir dir;
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(1.0 / 256)), "-o", (dir / "o.vdb").string()});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(r.err.empty()) << describe(r);
    EXPECT_FALSE(contains(r.out, "\r")) << describe(r);
}

TEST(Progress, BarOnATerminalIsDrawnAndCleared)
{
    if (!fs::exists("/usr/bin/python3")) GTEST_SKIP() << "no /usr/bin/python3 for the pseudo-terminal";
    TempDir dir;
    const std::string scene = writeScene(dir, "s.json", sphereScene(1.0 / 400));
    const auto r = runUnderPty(dir, {"build", scene, "-o", (dir / "o.vdb").string()});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "rasterize")) << describe(r);
    EXPECT_TRUE(contains(r.out, "%")) << describe(r);
    EXPECT_TRUE(contains(r.out, "[#")) << describe(r);
    // Cleared before the summary: the last bar line is erased ("\r" + erase to end of line).
    const auto summary = r.out.find("lskit build: wrote");
    ASSERT_NE(summary, std::string::npos) << describe(r);
    const auto lastClear = r.out.rfind("\r\x1b[K", summary);
    ASSERT_NE(lastClear, std::string::npos) << describe(r);
    const std::string between = r.out.substr(lastClear, summary - lastClear);
    EXPECT_EQ(between, "\r\x1b[K") << "the bar must be cleared right before the summary";
    // At most 10 draws a second: count the bars against the run time.
    std::size_t draws = 0;
    for (std::size_t p = r.out.find("% "); p != std::string::npos; p = r.out.find("% ", p + 1)) ++draws;
    EXPECT_GE(draws, 1u);
    // The summary's total: "time: build 0.16 s, write 0.064 s; 0.89 s in all" (issue 12, item 10).
    const auto builtIn = r.out.find(" s in all");
    ASSERT_NE(builtIn, std::string::npos);
    const auto comma = r.out.rfind("; ", builtIn);
    const double seconds = std::stod(r.out.substr(comma + 2, builtIn - comma - 2));
    EXPECT_LE(double(draws), 10 * seconds + 2) << describe(r);
}

TEST(Progress, MeshAndRenderShowTheirStepOnATerminal)
{
    if (!fs::exists("/usr/bin/python3")) GTEST_SKIP() << "no /usr/bin/python3 for the pseudo-terminal";
    TempDir dir;
    const std::string vdb = (dir / "o.vdb").string();
    ASSERT_EQ(runCli({"build", writeScene(dir, "s.json", sphereScene(1.0 / 256)), "-o", vdb, "-q"}).exitCode, 0);
    const auto m = runUnderPty(dir, {"mesh", vdb, "-o", (dir / "o.ply").string()});
    ASSERT_EQ(m.exitCode, 0) << describe(m);
    EXPECT_TRUE(contains(m.out, "mesh")) << describe(m);
    EXPECT_TRUE(contains(m.out, "[")) << describe(m);
    EXPECT_TRUE(contains(m.out, "\r\x1b[K")) << "the bar is cleared\n" << describe(m);
    const auto r = runUnderPty(dir, {"render", vdb, "-o", (dir / "o.png").string(), "--size", "640x480", "--samples", "3"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "render")) << describe(r);
    EXPECT_TRUE(contains(r.out, "%")) << describe(r);
    EXPECT_TRUE(contains(r.out, "\r\x1b[K")) << "the bar is cleared\n" << describe(r);
    // Without a terminal: nothing extra.
    const auto plain = runCli({"render", vdb, "-o", (dir / "p.png").string(), "--size", "64x48"});
    ASSERT_EQ(plain.exitCode, 0) << describe(plain);
    EXPECT_TRUE(plain.err.empty()) << describe(plain);
    EXPECT_FALSE(contains(plain.out, "\r")) << describe(plain);
}

TEST(Progress, QuietOnATerminalDrawsNothing)
{
    if (!fs::exists("/usr/bin/python3")) GTEST_SKIP() << "no /usr/bin/python3 for the pseudo-terminal";
    TempDir dir;
    const auto r = runUnderPty(dir, {"build", writeScene(dir, "s.json", sphereScene(1.0 / 256)), "-o",
                                     (dir / "o.vdb").string(), "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
}

TEST(Progress, LibraryReportsIncreasingFractionsUpToOne)
{
    const lskit::Scene scene = lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.02, "shape":
        {"type": "union", "blend": 0.2, "children": [{"type": "sphere", "radius": 1, "center": [-0.5, 0, 0]},
          {"type": "box", "size": [1, 1, 1], "transform": {"scale": [1, 2, 1]}}]}})");
    std::vector<std::pair<double, std::string>> calls;
    std::mutex m;
    lskit::buildScene(scene, nullptr, 0, 0, {}, [&](double f, const char* step) {
        std::lock_guard<std::mutex> lock(m);
        calls.emplace_back(f, step);
    });
    ASSERT_FALSE(calls.empty());
    std::set<std::string> steps;
    for (std::size_t i = 0; i < calls.size(); ++i) {
        EXPECT_GE(calls[i].first, 0.0);
        EXPECT_LE(calls[i].first, 1.0);
        if (i) {
            EXPECT_GE(calls[i].first, calls[i - 1].first) << "at call " << i;
        }
        steps.insert(calls[i].second);
    }
    EXPECT_NEAR(calls.back().first, 1.0, 1e-9);
    EXPECT_EQ(steps, (std::set<std::string>{"CSG", "rasterize", "redistance"}));
}

// ------------------------------------------------------------------------------------------------
// Bad inputs and outputs not covered elsewhere (docs/errors.md lists where each case is tested).

std::optional<lskit::SceneError> sceneError(const std::string& text)
{
    try {
        lskit::parseScene(text, "scene.json");
    } catch (const lskit::SceneError& e) {
        return e;
    }
    ADD_FAILURE() << "accepted:\n" << text;
    return std::nullopt;
}

TEST(BadInput, QuadricWithNoRealPoints)
{
    const auto e = sceneError(R"({"lskit": 1, "voxel_size": 0.1, "domain": {"min": [-1,-1,-1], "max": [1,1,1]},
        "shape": {"type": "quadric", "Q": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}})");
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer(), "/shape/Q") << e->what();
    EXPECT_TRUE(contains(e->what(), "no real points") || contains(e->what(), "f > 0 everywhere")) << e->what();
}

TEST(BadInput, QuadricOverflowingUnderItsTransform)
{
    // Finite in the file, not finite once the transform is folded in: rejected, naming the node.
    const auto e = sceneError(R"({"lskit": 1, "voxel_size": 0.1, "shape": {"type": "quadric",
        "Q": [[1e300,0,0,0],[0,1e300,0,0],[0,0,1e300,0],[0,0,0,-1e300]], "transform": {"scale": 1e-200}}})");
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer().rfind("/shape", 0), 0u) << e->what();
}

TEST(BadInput, DuplicateKeyInANestedNode)
{
    const auto e = sceneError(R"({"lskit": 1, "voxel_size": 0.1, "shape": {"type": "union", "children": [
        {"type": "sphere", "radius": 1}, {"type": "sphere", "radius": 1, "center": [0,0,0], "center": [1,0,0]}]}})");
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer(), "/shape/children/1") << e->what();
    EXPECT_TRUE(contains(e->what(), "duplicate key \"center\"")) << e->what();
}

TEST(BadInput, SingularScaleAndMatrix)
{
    for (const std::string t : {R"({"matrix": [[1,0,0,0],[0,1,0,0],[0,0,0,0],[0,0,0,1]]})",
                                R"({"matrix": [[1,2,3,0],[2,4,6,0],[0,0,1,0],[0,0,0,1]]})"}) {
        const auto e = sceneError(R"({"lskit": 1, "voxel_size": 0.1, "shape": {"type": "sphere", "radius": 1,
            "transform": )" + t + "}}");
        ASSERT_TRUE(e);
        EXPECT_EQ(e->pointer(), "/shape/transform/matrix") << e->what();
        EXPECT_TRUE(contains(e->what(), "singular")) << e->what();
    }
}

TEST(BadInput, NonLevelSetGridForALevelSetVerb)
{
    auto fog = openvdb::FloatGrid::create(0.f);
    fog->setName("density");
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    try {
        lskit::requireLevelSet(fog, "in.vdb");
        ADD_FAILURE() << "a fog volume was accepted";
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(std::string(e.what()), "in.vdb: grid \"density\" is of class \"fog volume\", not a level set");
    }
    auto vec = openvdb::Vec3fGrid::create();
    vec->setName("v");
    try {
        lskit::requireLevelSet(vec, "in.vdb");
        ADD_FAILURE() << "a vector grid was accepted";
    } catch (const lskit::BadFileError& e) {
        EXPECT_TRUE(contains(e.what(), "grid \"v\" holds vec3s values")) << e.what();
    }
    auto ls = openvdb::FloatGrid::create(0.3f);
    ls->setGridClass(openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(lskit::requireLevelSet(ls, "in.vdb"), ls);
}

TEST(BadInput, CorruptedVdbIsABadFileNotACrash)
{
    TempDir dir;
    const auto good = dir / "good.vdb";
    ASSERT_EQ(runCli({"build", writeScene(dir, "s.json", sphereScene(0.1)), "-o", good.string(), "-q"}).exitCode, 0);
    const std::string bytes = lskit_test::readFile(good);
    // Overwrite stretches of the file (header, grid descriptor, topology, values) with 0xff.
    for (const double at : {0.0, 0.02, 0.1, 0.3, 0.6, 0.9}) {
        std::string bad = bytes;
        const std::size_t p = std::size_t(at * double(bytes.size()));
        for (std::size_t i = p; i < std::min(bad.size(), p + 16); ++i) bad[i] = char(0xff);
        const auto path = dir / "bad.vdb";
        lskit_test::writeFile(path, bad);
        const auto r = runCli({"info", path.string()});
        SCOPED_TRACE(at);
        EXPECT_TRUE(r.exitCode == 0 || r.exitCode == 2) << describe(r);
        if (r.exitCode == 2) {
            EXPECT_TRUE(contains(r.err, path.string())) << describe(r);
        }
    }
}

TEST(BadOutput, UnwritableDirectory)
{
    // /sys refuses new files even to root, unlike a chmod'ed directory.
    TempDir dir;
    if (::access("/sys", F_OK) != 0) GTEST_SKIP() << "no /sys";
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(0.1)), "-o", "/sys/lskit-out.vdb"});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_TRUE(contains(r.err, "/sys/lskit-out.vdb: cannot create a file in '/sys'")) << describe(r);
}

TEST(BadOutput, PathIsADirectory)
{
    TempDir dir;
    fs::create_directory(dir / "d.vdb");
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(0.1)), "-o", (dir / "d.vdb").string()});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_TRUE(contains(r.err, "d.vdb: is a directory")) << describe(r);
    EXPECT_TRUE(fs::is_directory(dir / "d.vdb"));
}

TEST(BadOutput, FifoOrDeviceIsNotReplaced)
{
    // Renaming over a FIFO (or a device such as /dev/null) would replace the node itself.
    TempDir dir;
    const auto fifo = dir / "pipe.vdb";
    ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(0.1)), "-o", fifo.string()});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_TRUE(contains(r.err, "not a regular file")) << describe(r);
    EXPECT_TRUE(fs::is_fifo(fifo));
    EXPECT_FALSE(hasTempFile(dir.path()));
}

TEST(BadOutput, SymlinkIsFollowedAndKept)
{
    TempDir dir;
    const auto target = dir / "real.vdb", link = dir / "link.vdb";
    lskit_test::writeFile(target, "old");
    fs::create_symlink(target, link);
    const auto r = runCli({"build", writeScene(dir, "s.json", sphereScene(0.1)), "-o", link.string(), "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(fs::is_symlink(link));
    EXPECT_NE(lskit_test::readFile(target), "old");
    EXPECT_NO_THROW(lskit::readVdb(link.string()));
}

// ------------------------------------------------------------------------------------------------
// Determinism across thread counts, through the CLI.

void expectIdenticalGrids(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b)
{
    ASSERT_EQ(a.activeVoxelCount(), b.activeVoxelCount());
    ASSERT_EQ(a.tree().leafCount(), b.tree().leafCount());
    EXPECT_EQ(a.background(), b.background());
    EXPECT_TRUE(a.tree().hasSameTopology(b.tree()));
    auto acc = b.getConstAccessor();
    std::size_t differ = 0;
    for (auto it = a.tree().cbeginLeaf(); it; ++it) {
        const auto* lb = b.tree().probeConstLeaf(it->origin());
        ASSERT_TRUE(lb);
        EXPECT_EQ(it->getValueMask(), lb->getValueMask());
        for (openvdb::Index n = 0; n < it->SIZE; ++n) {
            const float va = it->getValue(n), vb = lb->getValue(n);
            if (std::memcmp(&va, &vb, sizeof va) != 0) ++differ;
        }
    }
    EXPECT_EQ(differ, 0u) << "voxel values differ bitwise";
    // Tiles too (inside/outside).
    for (auto it = a.tree().cbeginValueAll(); it; ++it)
        if (it.isTileValue() && acc.getValue(it.getCoord()) != *it) ++differ;
    EXPECT_EQ(differ, 0u) << "tile values differ";
}

TEST(Determinism, ThreadsOneAndTwoGiveIdenticalGridsAndFiles)
{
    for (const char* name : {"smooth_blend.json", "transforms.json", "classic_csg.json", "quadric_gallery.json"}) {
        SCOPED_TRACE(name);
        TempDir dir;
        const std::string scene = lskit_test::sourcePath(std::string("data/scenes/") + name).string();
        const auto one = dir / "one.vdb", two = dir / "two.vdb", again = dir / "again.vdb";
        ASSERT_EQ(runCli({"build", scene, "-o", one.string(), "--threads", "1", "-q"}).exitCode, 0);
        ASSERT_EQ(runCli({"build", scene, "-o", two.string(), "--threads", "2", "-q"}).exitCode, 0);
        ASSERT_EQ(runCli({"build", scene, "-o", again.string(), "--threads", "2", "-q"}).exitCode, 0);
        const auto a = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::readVdb(one.string()).grids.at(0));
        const auto b = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::readVdb(two.string()).grids.at(0));
        const auto c = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::readVdb(again.string()).grids.at(0));
        ASSERT_TRUE(a && b && c);
        expectIdenticalGrids(*a, *b);
        expectIdenticalGrids(*b, *c);
        // The files are byte-identical, the header's UUID included (it is derived from the
        // other bytes, content_uuid.h): three runs, two thread counts.
        const std::string fa = lskit_test::readFile(one), fb = lskit_test::readFile(two),
                          fc = lskit_test::readFile(again);
        ASSERT_EQ(fa.size(), fb.size());
        std::size_t differ = 0;
        for (std::size_t i = 0; i < fa.size(); ++i)
            if (fa[i] != fb[i] || fb[i] != fc[i]) ++differ;
        EXPECT_EQ(differ, 0u) << "the files of two builds differ in " << differ << " bytes";
    }
}

// ------------------------------------------------------------------------------------------------
// Regression inputs found by fuzzing (fuzz/, docs/fuzzing.md), stored in tests/data/fuzz/.

TEST(FuzzRegression, SingularTrsScaleIsASceneErrorWithItsPointer)
{
    // Found by reading the fuzzer harness's contract: a tiny uniform "scale" made Affine::fromTRS
    // throw InvalidShape straight out of parseScene, without the file name or JSON pointer.
    const std::string path = lskit_test::sourcePath("tests/data/fuzz/scene-singular-trs-scale.json").string();
    try {
        lskit::loadScene(path);
        ADD_FAILURE() << "accepted";
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(e.pointer(), "/shape/transform") << e.what();
        EXPECT_TRUE(contains(e.what(), "singular")) << e.what();
    }
}

/// Runs `argv` (argv[0] a path) directly, stderr to a file, and measures that child alone: its
/// exit code, wall time and peak resident memory (wait4's rusage, so other children of the test
/// process do not count).
/// A finished child process: its exit code, its CPU time (user + system, all its threads) and
/// peak RSS from wait4, and its standard error. The fuzz regressions below bound the CPU time,
/// not the wall time: what they guard against is work (loops of 30–40 s over a failed stream),
/// and CPU time does not grow when other builds share the machine.
struct Measured {
    int exitCode = -1;
    double cpuSeconds = 0;
    long maxRssKiB = 0;
    std::string err;
};

Measured runMeasured(const std::vector<std::string>& argv)
{
    lskit_test::TempDir scratch;
    const std::string errPath = (scratch / "stderr.txt").string();
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const pid_t pid = ::fork();
    if (pid == 0) {
        const int fd = ::open(errPath.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
        const int null = ::open("/dev/null", O_RDWR);
        if (fd < 0 || null < 0) ::_exit(127);
        ::dup2(null, 0);
        ::dup2(null, 1);
        ::dup2(fd, 2);
        ::execv(args[0], args.data());
        ::_exit(127);
    }
    Measured m;
    if (pid < 0) return m;
    int status = 0;
    struct rusage ru {};
    if (::wait4(pid, &status, 0, &ru) != pid) return m;
    m.cpuSeconds = double(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) + 1e-6 * double(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
    m.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    m.maxRssKiB = ru.ru_maxrss;
    m.err = lskit_test::readFile(errPath);
    return m;
}

/// CPU time (user + system, all threads) of this process so far.
double processCpuSeconds()
{
    timespec t {};
    ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

/// Peak RSS of `lskit --version`: what the process costs before it reads anything (the libraries,
/// and under a sanitizer its shadow memory), measured once.
long baselineRssKiB()
{
    static const long base = runMeasured({LSKIT_CLI, "--version"}).maxRssKiB;
    return base;
}

TEST(FuzzRegression, VdbWithAHugeMetadataLengthIsRejectedBeforeOpenVdbReadsIt)
{
    // Found by vdb_fuzzer: the type-name length of a grid metadata item (at byte 537) was
    // corrupted to 1,701,603,686. OpenVDB's reader allocated and copied gigabytes before failing
    // (31.7 s and 5.0 GB peak RSS for `lskit info`). lskit's structural check (vdb_validate.h)
    // now rejects the length against the file size before OpenVDB sees the file.
    const std::string path = lskit_test::sourcePath("tests/data/fuzz/vdb-metadata-huge-length.vdb").string();
    const double cpu0 = processCpuSeconds();
    try {
        lskit::readVdb(path);
        ADD_FAILURE() << "accepted";
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), path);
        EXPECT_TRUE(contains(e.what(), path + ": truncated or corrupt VDB file: at byte 537: the type name of item"))
            << e.what();
        EXPECT_TRUE(contains(e.what(), "is 1701603686 bytes long, but only 10322 bytes remain in the file")) << e.what();
    }
    EXPECT_LT(processCpuSeconds() - cpu0, 1.0) << "CPU seconds";

    // The command line: exit 2 with that message, well under a CPU second, and with no more memory
    // than the process needs anyway: at most 150 MiB above `lskit --version` (about 35 MiB in a
    // release build, several times that under AddressSanitizer); the old path peaked at 5.0 GB.
    const Measured m = runMeasured({LSKIT_CLI, "info", path});
    EXPECT_EQ(m.exitCode, 2) << m.err;
    EXPECT_TRUE(contains(m.err, path + ": truncated or corrupt VDB file: at byte 537")) << m.err;
    EXPECT_LT(m.cpuSeconds, 1.0) << "CPU seconds; " << m.err;
    EXPECT_GT(m.maxRssKiB, 0);
    EXPECT_LT(m.maxRssKiB, baselineRssKiB() + 150 * 1024) << "peak RSS in KiB";
}

TEST(FuzzRegression, VdbRootNodeCountsBeyondTheFileAreRejectedAtOnce)
{
    // Found by vdb_fuzzer (a timeout): the root node of a truncated file claimed 577,073,249 tiles
    // and 175,841,338 children. OpenVDB looped over them reading from the failed stream: 40 s for
    // `lskit info` before it failed. Now the counts are checked against the bytes left.
    const std::string path = lskit_test::sourcePath("tests/data/fuzz/vdb-root-huge-tile-count.vdb").string();
    const Measured m = runMeasured({LSKIT_CLI, "info", path});
    EXPECT_EQ(m.exitCode, 2) << m.err;
    EXPECT_TRUE(contains(m.err, path + ": truncated or corrupt VDB file: at byte 1075: the root node of grid "
                                       "\"spheres_union\" claims 577073249 tiles and 175841338 child nodes"))
        << m.err;
    EXPECT_LT(m.cpuSeconds, 1.0) << "CPU seconds; " << m.err;
}

TEST(FuzzRegression, VdbLeafBufferWithAHugeCompressedSizeIsABadFile)
{
    // Found by vdb_fuzzer (ASan: allocation-size-too-big in OpenVDB's io::bloscFromStream): a
    // node's compressed block size read as 1.4e14 bytes. The file is also truncated, which the
    // root node check now reports first; a complete file with such a block is read by OpenVDB
    // (operator new fails with bad_alloc, reported as a corrupt file). See docs/fuzzing.md.
    const std::string path = lskit_test::sourcePath("tests/data/fuzz/vdb-leaf-blosc-huge-size.vdb").string();
    const Measured m = runMeasured({LSKIT_CLI, "info", path});
    EXPECT_EQ(m.exitCode, 2) << m.err;
    EXPECT_TRUE(contains(m.err, path + ": truncated or corrupt VDB file: at byte ")) << m.err;
    EXPECT_LT(m.cpuSeconds, 1.0) << "CPU seconds; " << m.err;
    EXPECT_LT(m.maxRssKiB, baselineRssKiB() + 150 * 1024) << "peak RSS in KiB";
}

} // namespace

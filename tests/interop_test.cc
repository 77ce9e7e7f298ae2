// SPDX-License-Identifier: Apache-2.0
// Interoperability tests: what `lskit build` writes is read back with clients nobody here wrote —
// OpenVDB's own command line tools (vdb_print, vdb_tool) and its Python bindings (pyopenvdb, run
// through tests/interop_check.py with the system Python) — and what they report is compared with
// what lskit itself reads back (lskit::readVdb).
//
// Each scene is built once per test program run, on first use. A missing external tool makes
// the tests that need it skip, with a message naming it; on the reference machine (Debian 12 with
// libopenvdb-tools and python3-openvdb) nothing is skipped.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <regex>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#ifndef LSKIT_CLI
#error "LSKIT_CLI must be defined (tests/CMakeLists.txt does)"
#endif

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::RunResult;
using lskit_test::TempDir;

/// The system Python, which has python3-openvdb (a pyenv `python3` on PATH may not).
const char* kSystemPython = "/usr/bin/python3";

struct SceneCase {
    const char* file;     ///< under data/scenes/
    const char* grid;     ///< the scene's "name", i.e. the grid name
    double halfExtent[3]; ///< the analytic surface's world bbox is [-h, h] on each axis
};

const SceneCase kScenes[] = {
    // Rounded 1.5-cube ∩ unit sphere, minus three r=0.45 cylinders: extent ±0.75 (the box faces).
    {"classic_csg.json", "classic_csg", {0.75, 0.75, 0.75}},
    // Unit spheres at x = ±0.5: x in [-1.5, 1.5], y and z in [-1, 1].
    {"spheres_union.json", "spheres_union", {1.5, 1.0, 1.0}},
};

/// gtest prints the parameter of a failing test with this.
void PrintTo(const SceneCase& s, std::ostream* os) { *os << s.file; }

std::string scenePath(const SceneCase& s) { return lskit_test::sourcePath(std::string("data/scenes/") + s.file).string(); }

/// Full path of `name` found on PATH (then /usr/bin), or "" when there is none.
std::string findProgram(const std::string& name)
{
    std::vector<std::string> dirs;
    if (const char* path = std::getenv("PATH")) {
        std::stringstream ss(path);
        for (std::string d; std::getline(ss, d, ':');)
            if (!d.empty()) dirs.push_back(d);
    }
    dirs.push_back("/usr/bin");
    for (const auto& d : dirs) {
        const fs::path p = fs::path(d) / name;
        if (::access(p.c_str(), X_OK) == 0 && !fs::is_directory(p)) return p.string();
    }
    return "";
}

/// A float printed so that it reads back as the same float.
std::string exactFloat(float v)
{
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.9g", double(v));
    return buf;
}

std::string exactDouble(double v)
{
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

std::vector<std::string> lines(const std::string& text)
{
    std::vector<std::string> out;
    std::stringstream ss(text);
    for (std::string l; std::getline(ss, l);) out.push_back(l);
    return out;
}

/// The integer after `label` in `text`, thousands separators (",") removed; -1 when absent.
long long integerAfter(const std::string& text, const std::string& labelRegex)
{
    std::smatch m;
    if (!std::regex_search(text, m, std::regex(labelRegex + R"(\s*([0-9][0-9,]*))"))) return -1;
    std::string digits = m[1].str();
    digits.erase(std::remove(digits.begin(), digits.end(), ','), digits.end());
    return std::stoll(digits);
}

/// The floating point number after `label` in `text`; NaN when absent.
double numberAfter(const std::string& text, const std::string& labelRegex)
{
    std::smatch m;
    if (!std::regex_search(text, m, std::regex(labelRegex + R"(\s*([-+0-9.eE]+))")))
        return std::numeric_limits<double>::quiet_NaN();
    return std::stod(m[1].str());
}

/// One scene built by the CLI, and what lskit reads back from the file.
struct Built {
    RunResult build;
    std::string vdbPath, sceneText;
    openvdb::FloatGrid::Ptr grid; ///< null when the build or the read failed
    std::string readError;
};

class InteropScene : public ::testing::TestWithParam<SceneCase> {
protected:
    static void SetUpTestSuite()
    {
        lskit::initializeOpenVdb();
        sDir = std::make_unique<TempDir>();
    }
    static void TearDownTestSuite()
    {
        sBuilt.clear();
        sDir.reset();
    }

    /// The built scene of this test's parameter, built with the CLI on first use (so a process that
    /// runs one test, as ctest does, builds one scene); fails the test and returns null when the
    /// build or lskit's own read-back failed.
    const Built* built()
    {
        const SceneCase& s = GetParam();
        auto found = sBuilt.find(s.grid);
        if (found == sBuilt.end()) {
            Built b;
            b.vdbPath = (*sDir / (std::string(s.grid) + ".vdb")).string();
            b.sceneText = lskit_test::readFile(scenePath(s));
            b.build = lskit_test::runCli({"build", scenePath(s), "-o", b.vdbPath, "--quiet"});
            if (b.build.exitCode == 0) {
                try {
                    const lskit::VdbContents c = lskit::readVdb(b.vdbPath);
                    b.grid = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::findGrid(c, s.grid, b.vdbPath));
                    if (!b.grid) b.readError = "grid is not a FloatGrid";
                    else if (c.grids.size() != 1) b.readError = "expected 1 grid, found " + std::to_string(c.grids.size());
                } catch (const std::exception& e) {
                    b.readError = e.what();
                    b.grid.reset();
                }
            }
            found = sBuilt.emplace(s.grid, std::move(b)).first;
        }
        const Built& b = found->second;
        EXPECT_EQ(b.build.exitCode, 0) << describe(b.build);
        EXPECT_TRUE(b.readError.empty()) << "lskit::readVdb(" << b.vdbPath << "): " << b.readError;
        return b.grid ? &b : nullptr;
    }

    static fs::path scratch(const std::string& name) { return *sDir / name; }

    static std::unique_ptr<TempDir> sDir;
    static std::map<std::string, Built> sBuilt;
};

std::unique_ptr<TempDir> InteropScene::sDir;
std::map<std::string, Built> InteropScene::sBuilt;

// ------------------------------------------------------------------------------------------------
// What lskit itself reads back (the reference the external readers are compared with).

TEST_P(InteropScene, LskitReadsBackOneNamedFloatLevelSet)
{
    const Built* b = built();
    ASSERT_NE(b, nullptr);
    EXPECT_EQ(b->grid->getName(), GetParam().grid);
    EXPECT_EQ(b->grid->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_GT(b->grid->activeVoxelCount(), 0u);
    EXPECT_EQ(std::string(lskit::versionString()).rfind("lskit ", 0), 0u) << lskit::versionString();
    const auto creator = b->grid->getMetadata<openvdb::StringMetadata>("creator");
    ASSERT_TRUE(creator);
    EXPECT_EQ(creator->value(), lskit::versionString());
}

// ------------------------------------------------------------------------------------------------
// vdb_print (OpenVDB's libopenvdb-tools).

TEST_P(InteropScene, VdbPrintLongReportsLevelSetFloatGridAndVoxelCount)
{
    const std::string vdbPrint = findProgram("vdb_print");
    if (vdbPrint.empty()) GTEST_SKIP() << "vdb_print not found on PATH (Debian: apt-get install libopenvdb-tools)";
    const Built* b = built();
    ASSERT_NE(b, nullptr);
    const RunResult r = lskit_test::run(vdbPrint, {"-l", b->vdbPath});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const std::string& out = r.out;
    EXPECT_TRUE(contains(out, std::string("Name: ") + GetParam().grid + "\n")) << describe(r);
    EXPECT_TRUE(contains(out, "class: level set\n")) << describe(r);
    EXPECT_TRUE(contains(out, "Type: Tree_float_")) << describe(r); // the tree's value type
    // vdb_print prints counts with thousands separators ("335,764").
    EXPECT_EQ(integerAfter(out, "Number of active voxels:"), static_cast<long long>(b->grid->activeVoxelCount()))
        << describe(r);
    EXPECT_EQ(integerAfter(out, "file_voxel_count:"), static_cast<long long>(b->grid->activeVoxelCount()))
        << describe(r);
    EXPECT_NEAR(numberAfter(out, "Background value:"), b->grid->background(), 1e-6) << describe(r);
    EXPECT_NEAR(numberAfter(out, "voxel size:"), b->grid->voxelSize()[0], 1e-9) << describe(r);
    EXPECT_TRUE(contains(out, std::string("creator: ") + lskit::versionString() + "\n")) << describe(r);
    // The statistics the long listing computes: every active value is within the band.
    const double lo = numberAfter(out, "Min value:"), hi = numberAfter(out, "Max value:");
    EXPECT_GE(lo, -b->grid->background() - 1e-6) << describe(r);
    EXPECT_LE(hi, b->grid->background() + 1e-6) << describe(r);
    EXPECT_LT(lo, 0) << describe(r);
    EXPECT_GT(hi, 0) << describe(r);
}

TEST_P(InteropScene, VdbPrintMetadataShowsTypeCreatorAndScene)
{
    const std::string vdbPrint = findProgram("vdb_print");
    if (vdbPrint.empty()) GTEST_SKIP() << "vdb_print not found on PATH (Debian: apt-get install libopenvdb-tools)";
    const Built* b = built();
    ASSERT_NE(b, nullptr);
    const RunResult r = lskit_test::run(vdbPrint, {"-m", b->vdbPath});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    // The summary line: "<name>  <value type> (bbox min)->(bbox max) ...".
    bool summary = false;
    const std::regex summaryRe("^" + std::string(GetParam().grid) + R"(\s+float\s+\()");
    for (const auto& l : lines(r.out))
        if (std::regex_search(l, summaryRe)) summary = true;
    EXPECT_TRUE(summary) << "no \"" << GetParam().grid << "  float (...\" line\n" << describe(r);
    EXPECT_TRUE(contains(r.out, "class: level set\n")) << describe(r);
    EXPECT_TRUE(contains(r.out, std::string("creator: ") + lskit::versionString() + "\n")) << describe(r);
    EXPECT_TRUE(contains(r.out, std::string("name: ") + GetParam().grid + "\n")) << describe(r);
    // lskit_scene is printed verbatim (it is multi-line JSON).
    EXPECT_TRUE(contains(r.out, "lskit_scene: " + b->sceneText)) << describe(r);
    EXPECT_TRUE(contains(r.out, "lskit_redistanced: ")) << describe(r);
    EXPECT_EQ(integerAfter(r.out, "file_voxel_count:"), static_cast<long long>(b->grid->activeVoxelCount()))
        << describe(r);
}

// ------------------------------------------------------------------------------------------------
// pyopenvdb (python3-openvdb) through tests/interop_check.py.

/// Coordinates to sample and the values lskit reads there: spread-out active voxels, the active
/// extremes and the voxel nearest the surface, and inactive voxels inside, outside and far away.
std::vector<std::string> sampleArgs(const openvdb::FloatGrid& grid)
{
    struct Sample {
        openvdb::Coord ijk;
        bool on;
    };
    std::vector<Sample> samples;
    const openvdb::Index64 n = grid.activeVoxelCount();
    const openvdb::Index64 every = std::max<openvdb::Index64>(1, n / 7);
    openvdb::Index64 i = 0;
    openvdb::Coord minAt, maxAt, zeroAt;
    float lo = std::numeric_limits<float>::max(), hi = -lo, nearest = lo;
    for (auto it = grid.cbeginValueOn(); it; ++it, ++i) {
        const float v = *it;
        if (i % every == 0) samples.push_back({it.getCoord(), true});
        if (v < lo) { lo = v; minAt = it.getCoord(); }
        if (v > hi) { hi = v; maxAt = it.getCoord(); }
        if (std::abs(v) < nearest) { nearest = std::abs(v); zeroAt = it.getCoord(); }
    }
    samples.push_back({minAt, true});
    samples.push_back({maxAt, true});
    samples.push_back({zeroAt, true});
    // Inactive voxels of the active bounding box: the first found inside and outside.
    const auto acc = grid.getConstAccessor();
    const openvdb::CoordBBox bb = grid.evalActiveVoxelBoundingBox();
    bool inside = false, outside = false;
    for (int x = bb.min().x(); x <= bb.max().x() && !(inside && outside); x += 5)
        for (int y = bb.min().y(); y <= bb.max().y() && !(inside && outside); y += 5)
            for (int z = bb.min().z(); z <= bb.max().z() && !(inside && outside); z += 5) {
                const openvdb::Coord c(x, y, z);
                if (acc.isValueOn(c)) continue;
                const bool neg = acc.getValue(c) < 0;
                if (neg && !inside) { samples.push_back({c, false}); inside = true; }
                if (!neg && !outside) { samples.push_back({c, false}); outside = true; }
            }
    EXPECT_TRUE(inside && outside) << "no inactive voxel found inside/outside in " << bb;
    samples.push_back({openvdb::Coord(0, 0, 0), acc.isValueOn(openvdb::Coord(0, 0, 0))});
    samples.push_back({openvdb::Coord(100000, -100000, 100000), false});

    std::vector<std::string> args;
    for (const Sample& s : samples) {
        EXPECT_EQ(acc.isValueOn(s.ijk), s.on);
        // "--sample=..." (one argument): a value starting with "-" would be taken for an option.
        args.push_back("--sample=" + std::to_string(s.ijk.x()) + "," + std::to_string(s.ijk.y()) + "," + std::to_string(s.ijk.z())
                       + "=" + exactFloat(acc.getValue(s.ijk)) + (s.on ? ":on" : ":off"));
    }
    return args;
}

/// Skips the calling test unless the system Python can import pyopenvdb.
#define REQUIRE_PYOPENVDB()                                                                                        \
    do {                                                                                                           \
        if (::access(kSystemPython, X_OK) != 0)                                                                    \
            GTEST_SKIP() << kSystemPython << " not found (pyopenvdb is checked with the system Python)";           \
        const RunResult probe = lskit_test::run(kSystemPython, {"-c", "import pyopenvdb"});                        \
        if (probe.exitCode != 0)                                                                                   \
            GTEST_SKIP() << kSystemPython << " cannot import pyopenvdb (Debian: apt-get install python3-openvdb)\n" \
                         << describe(probe);                                                                       \
    } while (0)

TEST_P(InteropScene, PyopenvdbReadsLevelSetMetadataAndVoxelValues)
{
    REQUIRE_PYOPENVDB();
    const Built* b = built();
    ASSERT_NE(b, nullptr);
    const openvdb::FloatGrid& g = *b->grid;
    const openvdb::Vec3d w = g.indexToWorld(openvdb::Coord(1, 2, 3));
    std::vector<std::string> args = {
        lskit_test::sourcePath("tests/interop_check.py").string(),
        b->vdbPath,
        GetParam().grid,
        "--voxel-size", exactDouble(g.voxelSize()[0]),
        "--background=" + exactFloat(g.background()),
        "--active-voxels", std::to_string(g.activeVoxelCount()),
        "--scene", scenePath(GetParam()),
        "--creator", lskit::versionString(),
        "--map-type", g.transform().mapType(),
        "--index-to-world=1,2,3=" + exactDouble(w.x()) + "," + exactDouble(w.y()) + "," + exactDouble(w.z()),
    };
    const std::vector<std::string> samples = sampleArgs(g);
    args.insert(args.end(), samples.begin(), samples.end());
    const RunResult r = lskit_test::run(kSystemPython, args);
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(r.out);
    } catch (const std::exception& e) {
        FAIL() << "interop_check.py did not print JSON: " << e.what() << "\n" << describe(r);
    }
    EXPECT_EQ(j.value("ok", false), true) << j.dump(2);
    EXPECT_TRUE(j["failures"].empty()) << j["failures"].dump(2);
    EXPECT_EQ(j.value("scene_text_matches", false), true) << j.dump(2);
    EXPECT_EQ(j["samples"].size(), samples.size()) << j.dump(2);
    EXPECT_EQ(j["grid"].value("gridClass", ""), "level set") << j.dump(2);
    EXPECT_EQ(j["metadata_types"].value("creator", ""), "str") << j.dump(2);
    EXPECT_EQ(j["metadata_types"].value("lskit_scene", ""), "str") << j.dump(2);
    EXPECT_EQ(j["metadata_types"].value("lskit_redistanced", ""), "bool") << j.dump(2);

    // The check can fail: one float ulp off in one voxel, and a wrong grid name, are caught.
    const auto acc = g.getConstAccessor();
    const float v = acc.getValue(openvdb::Coord(0, 0, 0));
    const RunResult bad = lskit_test::run(
        kSystemPython, {lskit_test::sourcePath("tests/interop_check.py").string(), b->vdbPath, GetParam().grid,
                        "--sample=0,0,0=" + exactFloat(std::nextafter(v, 1e30f))});
    EXPECT_EQ(bad.exitCode, 1) << describe(bad);
    EXPECT_TRUE(contains(bad.out, "voxel (0, 0, 0)")) << describe(bad);
    const RunResult wrongName = lskit_test::run(
        kSystemPython, {lskit_test::sourcePath("tests/interop_check.py").string(), b->vdbPath, "no_such_grid"});
    EXPECT_EQ(wrongName.exitCode, 1) << describe(wrongName);
    EXPECT_TRUE(contains(wrongName.out, "no grid named")) << describe(wrongName);
}

// ------------------------------------------------------------------------------------------------
// vdb_tool (OpenVDB's libopenvdb-tools).

TEST_P(InteropScene, VdbToolReadsAndPrintsGrid)
{
    const std::string vdbTool = findProgram("vdb_tool");
    if (vdbTool.empty()) GTEST_SKIP() << "vdb_tool not found on PATH (Debian: apt-get install libopenvdb-tools)";
    const Built* b = built();
    ASSERT_NE(b, nullptr);
    const RunResult r = lskit_test::run(vdbTool, {"-read", b->vdbPath, "-print"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const std::string all = r.out + r.err; // vdb_tool prints its report on stderr
    // VDB grid: age = 0, name = "classic_csg", type = "float", bbox = ..., voxels = 335764, dx = 0.015, ...
    EXPECT_TRUE(contains(all, std::string("name = \"") + GetParam().grid + "\", type = \"float\"")) << describe(r);
    EXPECT_EQ(integerAfter(all, "voxels ="), static_cast<long long>(b->grid->activeVoxelCount())) << describe(r);
    EXPECT_NEAR(numberAfter(all, "dx ="), b->grid->voxelSize()[0], 1e-9) << describe(r);
}

struct Ply {
    std::string error;
    std::vector<openvdb::Vec3f> vertices;
    std::size_t faces = 0;
};

/// Reads the vertices of a binary little-endian PLY whose vertex properties are all floats and
/// start with x, y, z (what vdb_tool writes).
Ply readPly(const fs::path& path)
{
    Ply ply;
    const std::string data = lskit_test::readFile(path);
    const std::string endHeader = "end_header\n";
    const std::size_t headerEnd = data.find(endHeader);
    if (data.rfind("ply\n", 0) != 0 || headerEnd == std::string::npos) {
        ply.error = "not a PLY file (no ply/end_header)";
        return ply;
    }
    std::size_t vertexCount = 0;
    std::vector<std::string> vertexProps;
    std::string element;
    bool binaryLE = false;
    for (const auto& l : lines(data.substr(0, headerEnd))) {
        std::istringstream ls(l);
        std::string word;
        ls >> word;
        if (word == "format") {
            std::string f;
            ls >> f;
            binaryLE = f == "binary_little_endian";
        } else if (word == "element") {
            std::size_t count = 0;
            ls >> element >> count;
            if (element == "vertex") vertexCount = count;
            if (element == "face") ply.faces = count;
        } else if (word == "property" && element == "vertex") {
            std::string type, name;
            ls >> type >> name;
            if (type != "float" && type != "float32") {
                ply.error = "vertex property " + name + " is a " + type;
                return ply;
            }
            vertexProps.push_back(name);
        }
    }
    if (!binaryLE) ply.error = "not binary_little_endian";
    else if (vertexProps.size() < 3 || vertexProps[0] != "x" || vertexProps[1] != "y" || vertexProps[2] != "z")
        ply.error = "vertex properties do not start with x y z";
    if (!ply.error.empty()) return ply;
    const std::size_t stride = vertexProps.size() * sizeof(float);
    const std::size_t begin = headerEnd + endHeader.size();
    if (data.size() < begin + vertexCount * stride) {
        ply.error = "truncated vertex data";
        return ply;
    }
    ply.vertices.resize(vertexCount);
    for (std::size_t i = 0; i < vertexCount; ++i) {
        float xyz[3];
        std::memcpy(xyz, data.data() + begin + i * stride, sizeof xyz); // x86: little endian
        ply.vertices[i] = openvdb::Vec3f(xyz[0], xyz[1], xyz[2]);
    }
    return ply;
}

TEST_P(InteropScene, VdbToolMeshesItAsLevelSetOntoTheSurface)
{
    const std::string vdbTool = findProgram("vdb_tool");
    if (vdbTool.empty()) GTEST_SKIP() << "vdb_tool not found on PATH (Debian: apt-get install libopenvdb-tools)";
    const Built* b = built();
    ASSERT_NE(b, nullptr);
    const fs::path ply = scratch(std::string(GetParam().grid) + ".ply");
    const RunResult r = lskit_test::run(vdbTool, {"-read", b->vdbPath, "-ls2mesh", "-write", ply.string()});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    ASSERT_TRUE(fs::is_regular_file(ply)) << describe(r);
    ASSERT_GT(fs::file_size(ply), 0u) << describe(r);
    const Ply mesh = readPly(ply);
    ASSERT_TRUE(mesh.error.empty()) << ply << ": " << mesh.error;
    ASSERT_GT(mesh.vertices.size(), 1000u);
    EXPECT_GT(mesh.faces, 1000u);

    // The vertices are on lskit's zero crossing (trilinear value within half a voxel), and the
    // mesh spans the analytic shape: vdb_tool read the signs, the transform and the band as meant.
    const double dx = b->grid->voxelSize()[0];
    openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> sampler(*b->grid);
    double worst = 0;
    openvdb::BBoxd box;
    for (const auto& p : mesh.vertices) {
        worst = std::max(worst, std::abs(double(sampler.wsSample(openvdb::Vec3d(p)))));
        box.expand(openvdb::Vec3d(p));
    }
    RecordProperty("max_vertex_offset_voxels", std::to_string(worst / dx));
    RecordProperty("mesh_vertices", std::to_string(mesh.vertices.size()));
    EXPECT_LT(worst, 0.5 * dx) << "a mesh vertex is " << worst / dx << " voxels off lskit's surface";
    for (int a = 0; a < 3; ++a) {
        const double h = GetParam().halfExtent[a];
        EXPECT_NEAR(box.min()[a], -h, dx) << "axis " << a << ", mesh bbox " << box;
        EXPECT_NEAR(box.max()[a], h, dx) << "axis " << a << ", mesh bbox " << box;
    }
}

INSTANTIATE_TEST_SUITE_P(Interop, InteropScene, ::testing::ValuesIn(kScenes),
                         [](const ::testing::TestParamInfo<SceneCase>& info) { return std::string(info.param.grid); });

// ------------------------------------------------------------------------------------------------
// Control: vdb_tool's -ls2mesh really checks the grid class, so the meshing test above proves that
// it takes lskit's output for a level set. The same grid relabelled as a fog volume is refused.

TEST(Interop, VdbToolRefusesToMeshTheSameGridWhenNotLabelledLevelSet)
{
    const std::string vdbTool = findProgram("vdb_tool");
    if (vdbTool.empty()) GTEST_SKIP() << "vdb_tool not found on PATH (Debian: apt-get install libopenvdb-tools)";
    lskit::initializeOpenVdb();
    TempDir dir;
    const std::string in = (dir / "small.json").string(), lsPath = (dir / "ls.vdb").string(),
                      fogPath = (dir / "fog.vdb").string();
    lskit_test::writeFile(in, R"({"lskit": 1, "voxel_size": 0.1, "name": "ball",
      "shape": {"type": "sphere", "radius": 0.5}})");
    const RunResult build = lskit_test::runCli({"build", in, "-o", lsPath, "--quiet"});
    ASSERT_EQ(build.exitCode, 0) << describe(build);
    const lskit::VdbContents c = lskit::readVdb(lsPath);
    openvdb::GridBase::Ptr fog = lskit::findGrid(c, "ball", lsPath)->deepCopyGrid();
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    lskit::writeVdb(fogPath, {fog});

    const RunResult ok = lskit_test::run(vdbTool, {"-read", lsPath, "-ls2mesh", "-write", (dir / "ls.ply").string()});
    EXPECT_EQ(ok.exitCode, 0) << describe(ok);
    const RunResult refused =
        lskit_test::run(vdbTool, {"-read", fogPath, "-ls2mesh", "-write", (dir / "fog.ply").string()});
    EXPECT_NE(refused.exitCode, 0) << describe(refused);
    EXPECT_TRUE(contains(refused.out + refused.err, "no level set grid")) << describe(refused);
    EXPECT_FALSE(fs::exists(dir / "fog.ply"));
}

} // namespace

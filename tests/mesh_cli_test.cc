// SPDX-License-Identifier: Apache-2.0
// Tests of `lskit mesh` and `lskit glyphs`: run the built executable on small files.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/GridOperators.h>

#include <cmath>
#include <filesystem>
#include <string>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;

/// A sphere of radius 0.5 (voxel 0.02) with a mean_curvature grid and a gradient grid beside it.
std::string writeSphereVdb(const TempDir& dir, bool derived)
{
    openvdb::initialize();
    const auto phi = lskit::buildScene(lskit::parseScene(
        R"({"lskit": 1, "voxel_size": 0.02, "shape": {"type": "sphere", "radius": 0.5}})", "s.json"));
    openvdb::GridCPtrVec grids{phi};
    if (derived) {
        auto H = openvdb::tools::meanCurvature(*phi);
        H->setName("mean_curvature");
        auto G = openvdb::tools::gradient(*phi);
        G->setName("gradient");
        grids.push_back(H);
        grids.push_back(G);
    }
    const auto p = dir / "sphere.vdb";
    lskit::writeVdb(p.string(), grids);
    return p.string();
}

} // namespace

TEST(CliMesh, HelpListsTheOptions)
{
    const auto r = runCli({"mesh", "--help"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    for (const char* opt : {"--output", "--grid", "--isovalue", "--adaptivity", "--triangles", "--ascii", "--attributes",
                            "--color", "--colormap", "--range", "--quiet"})
        EXPECT_TRUE(contains(r.out, opt)) << opt << "\n" << describe(r);
    const auto top = runCli({"--help"});
    EXPECT_TRUE(contains(top.out, "mesh")) << describe(top);
    EXPECT_TRUE(contains(top.out, "glyphs")) << describe(top);
}

TEST(CliMesh, WritesAClosedOutwardPlyAndSummarises)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir, false);
    const auto out = dir / "s.ply";
    const auto r = runCli({"mesh", vdb, "-o", out.string()});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "closed manifold: yes")) << describe(r);
    EXPECT_TRUE(contains(r.out, "vertices")) << describe(r);
    EXPECT_TRUE(contains(r.out, "volume 0.52")) << describe(r); // 4/3 π 0.5³ = 0.5236
    const lskit::Mesh m = lskit::readMesh(out.string());
    EXPECT_EQ(m.normals.size(), m.points.size());
    EXPECT_TRUE(lskit::checkClosedManifold(m).ok());
    EXPECT_NEAR(lskit::enclosedVolume(m), 4.0 / 3.0 * M_PI * 0.125, 0.005 * 0.5236);
    // Quiet: nothing printed; every format.
    for (const char* name : {"q.ply", "q.obj", "q.stl", "Q.PLY"}) {
        const auto q = runCli({"mesh", vdb, "-o", (dir / name).string(), "-q"});
        EXPECT_EQ(q.exitCode, 0) << describe(q);
        EXPECT_TRUE(q.out.empty()) << describe(q);
        EXPECT_TRUE(fs::exists(dir / name));
    }
    EXPECT_EQ(fs::file_size(dir / "q.stl"), 84 + 50 * m.triangleCount());
}

TEST(CliMesh, TrianglesAsciiAdaptivityAndIsovalue)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir, false);
    const auto out = dir / "t.ply";
    auto r = runCli({"mesh", vdb, "-o", out.string(), "--triangles", "--ascii", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(lskit_test::readFile(out).substr(0, 40), "format ascii 1.0"));
    const lskit::Mesh t = lskit::readMesh(out.string());
    EXPECT_TRUE(t.quads.empty());
    EXPECT_GT(t.triangles.size(), 0u);
    r = runCli({"mesh", vdb, "-o", out.string(), "--adaptivity", "0.7", "--isovalue", "0.02", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const lskit::Mesh a = lskit::readMesh(out.string());
    EXPECT_LT(a.faceCount(), t.triangles.size() / 4);
    double meanR = 0;
    for (const auto& p : a.points) meanR += glm::length(glm::dvec3(p));
    EXPECT_NEAR(meanR / double(a.points.size()), 0.52, 0.01);
    r = runCli({"mesh", vdb, "-o", out.string(), "--adaptivity", "2"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
}

TEST(CliMesh, AttributesAndColoursFromGridsOfTheFile)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir, true);
    const auto out = dir / "c.ply";
    auto r = runCli({"mesh", vdb, "-o", out.string(), "--attributes", "mean_curvature", "--color", "mean_curvature",
                     "--colormap", "viridis"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "viridis")) << describe(r);
    const lskit::Mesh m = lskit::readMesh(out.string());
    const lskit::MeshAttribute* H = m.attribute("mean_curvature");
    ASSERT_NE(H, nullptr);
    double mean = 0;
    for (float v : H->values) mean += v;
    EXPECT_NEAR(mean / double(H->values.size()), 2.0, 0.05); // 1/R
    EXPECT_EQ(m.colors.size(), m.points.size());
    // An explicit range: a constant curvature 2 on [0, 4] is the middle of the map.
    r = runCli({"mesh", vdb, "-o", out.string(), "--color", "mean_curvature", "--range", "0,4", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const lskit::Mesh c = lskit::readMesh(out.string());
    EXPECT_TRUE(c.attributes.empty());
    ASSERT_EQ(c.colors.size(), c.points.size());
    const lskit::Rgb8 mid = lskit::mapValue(lskit::Colormap::Hsv, 2.0, 0, 4);
    std::size_t same = 0;
    for (const auto& col : c.colors) same += std::abs(int(col[0]) - int(mid[0])) + std::abs(int(col[1]) - int(mid[1])) < 40;
    EXPECT_GT(same, c.colors.size() * 9 / 10);
}

TEST(CliMesh, ClearErrors)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir, true);
    auto r = runCli({"mesh", vdb, "-o", (dir / "x.ply").string(), "--attributes", "gaussian_curvature"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "no grid named \"gaussian_curvature\"")) << describe(r);
    EXPECT_TRUE(contains(r.err, "\"mean_curvature\"")) << describe(r); // lists what is there
    EXPECT_FALSE(fs::exists(dir / "x.ply"));
    r = runCli({"mesh", vdb, "-o", (dir / "x.ply").string(), "--grid", "gradient"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "float grid")) << describe(r);
    r = runCli({"mesh", vdb, "-o", (dir / "x.off").string()});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, ".ply, .obj or .stl")) << describe(r);
    r = runCli({"mesh", vdb, "-o", (dir / "x.stl").string(), "--attributes", "mean_curvature"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "PLY files only")) << describe(r);
    r = runCli({"mesh", vdb, "-o", (dir / "x.stl").string(), "--color", "mean_curvature"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    r = runCli({"mesh", vdb, "-o", (dir / "x.ply").string(), "--color", "mean_curvature", "--colormap", "jet"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "jet")) << describe(r);
    r = runCli({"mesh", vdb, "-o", (dir / "x.ply").string(), "--color", "mean_curvature", "--range", "3,1"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    r = runCli({"mesh", (dir / "missing.vdb").string(), "-o", (dir / "x.ply").string()});
    EXPECT_NE(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.err, "missing.vdb")) << describe(r);
    r = runCli({"mesh", vdb, "-o", (dir / "no/dir/x.ply").string()});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_TRUE(contains(r.err, "does not exist")) << describe(r);
    EXPECT_FALSE(fs::exists(dir / "x.ply"));
}

TEST(CliGlyphs, ArrowsFromAGridOrComputed)
{
    TempDir dir;
    const std::string plain = writeSphereVdb(dir, false);
    const auto out = dir / "g.obj";
    auto r = runCli({"glyphs", plain, "-o", out.string(), "--grid", "normal", "--spacing", "6"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "computed from level set")) << describe(r);
    const lskit::Mesh a = lskit::readMesh(out.string());
    ASSERT_GT(a.points.size(), 19u * 50);
    EXPECT_EQ(a.points.size() % 19, 0u);
    EXPECT_TRUE(lskit::checkClosedManifold(a).ok());
    EXPECT_GT(lskit::enclosedVolume(a), 0);
    EXPECT_EQ(a.colors.size(), a.points.size());
    // Apex of each arrow: radial, 0.8 · 6 voxels beyond the surface.
    for (std::size_t k = 0; k < a.points.size(); k += 19) {
        const glm::dvec3 apex(a.points[k + 18]);
        ASSERT_NEAR(glm::length(apex), 0.5 + 0.8 * 6 * 0.02, 2e-3);
    }
    // From the gradient grid in the file: no "computed" note; --length in world units.
    TempDir dir2;
    const std::string withGrids = writeSphereVdb(dir2, true);
    const auto ply = dir2 / "g.ply";
    r = runCli({"glyphs", withGrids, "-o", ply.string(), "--grid", "gradient", "--length", "0.05"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_FALSE(contains(r.out, "computed")) << describe(r);
    const lskit::Mesh b = lskit::readMesh(ply.string());
    for (std::size_t k = 0; k < b.points.size(); k += 19)
        ASSERT_NEAR(glm::length(glm::dvec3(b.points[k + 18])), 0.55, 3e-3);
    r = runCli({"glyphs", withGrids, "-o", ply.string(), "--grid", "velocity", "-q"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "no grid named \"velocity\"")) << describe(r);
    r = runCli({"glyphs", withGrids, "-o", ply.string(), "--grid", "mean_curvature", "-q"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "vec3s")) << describe(r);
    r = runCli({"glyphs", withGrids, "-o", ply.string(), "--spacing", "0.5"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
}

// Issue 12: the summary of an STL file counts what the file holds (triangles only: every quad is
// split), not the quads of the mesh in memory.
TEST(CliMesh, StlSummaryCountsTheTrianglesOfTheFile)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir, false);
    const auto stl = dir / "s.stl";
    const auto r = runCli({"mesh", vdb, "-o", stl.string()});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const lskit::Mesh m = lskit::readMesh(stl.string());
    ASSERT_GT(m.triangles.size(), 1000u);
    EXPECT_TRUE(m.quads.empty());
    const std::string expected = std::to_string(m.triangles.size()) + " faces (0 quads, "
                                 + std::to_string(m.triangles.size()) + " triangles)";
    EXPECT_TRUE(contains(r.out, expected)) << "expected \"" << expected << "\" in: " << r.out;
    EXPECT_EQ(fs::file_size(stl), 84 + 50 * m.triangles.size());
}

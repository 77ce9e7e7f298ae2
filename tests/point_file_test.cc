// SPDX-License-Identifier: Apache-2.0
// Point files (point_file.h) and the `spheres` scene node: formats, located errors, and the
// spheres' level set bit-identical to the same spheres as separate `sphere` nodes in a union.
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/point_file.h"
#include "lskit/scene.h"

#include "grid_compare.h"
#include "test_random.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <cstring>
#include <sstream>

using lskit_test::contains;
using lskit_test::TempDir;
using lskit_test::writeFile;

namespace {

std::string binaryPly(const std::vector<glm::dvec4>& pts, bool withRadius, const std::string& radiusName = "pscale",
                      bool bigEndian = false, bool doubles = false)
{
    std::ostringstream o;
    o << "ply\nformat " << (bigEndian ? "binary_big_endian" : "binary_little_endian") << " 1.0\n"
      << "comment made by the lskit tests\nelement vertex " << pts.size() << "\n";
    const char* t = doubles ? "double" : "float";
    o << "property " << t << " x\nproperty " << t << " y\nproperty uchar flag\nproperty " << t << " z\n";
    if (withRadius) o << "property " << t << " " << radiusName << "\n";
    o << "element face 0\nproperty list uchar int vertex_indices\nend_header\n";
    std::string s = o.str();
    auto put = [&](double v) {
        unsigned char b[8];
        std::size_t n;
        if (doubles) {
            std::memcpy(b, &v, 8);
            n = 8;
        } else {
            const float f = float(v);
            std::memcpy(b, &f, 4);
            n = 4;
        }
        if (bigEndian) std::reverse(b, b + n);
        s.append(reinterpret_cast<const char*>(b), n);
    };
    for (const auto& p : pts) {
        put(p.x);
        put(p.y);
        s.push_back('\x07');
        put(p.z);
        if (withRadius) put(p.w);
    }
    return s;
}

lskit::PointFileError readError(const std::string& path)
{
    try {
        lskit::readPointFile(path);
    } catch (const lskit::PointFileError& e) {
        return e;
    }
    ADD_FAILURE() << "no PointFileError for " << path;
    return lskit::PointFileError(path, 0, 0, false, "none");
}

} // namespace

TEST(PointFile, ReadsBinaryAndAsciiPly)
{
    TempDir dir;
    const std::vector<glm::dvec4> pts = {{0.5, -1.25, 2, 0.125}, {3, 4, -5.5, 0.25}, {1e-3, 0, 7, 1.5}};
    for (bool big : {false, true})
        for (bool dbl : {false, true}) {
            writeFile(dir / "p.ply", binaryPly(pts, true, big ? "radius" : "pscale", big, dbl));
            const lskit::PointSet s = lskit::readPointFile((dir / "p.ply").string());
            ASSERT_EQ(s.positions.size(), 3u);
            ASSERT_EQ(s.radii.size(), 3u);
            for (int i = 0; i < 3; ++i) {
                for (int a = 0; a < 3; ++a) EXPECT_EQ(s.positions[i][a], dbl ? pts[i][a] : double(float(pts[i][a])));
                EXPECT_EQ(s.radii[i], pts[i].w);
            }
        }
    writeFile(dir / "a.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                             "property float z\nend_header\n1 2 3\n-4 5.5 6e-1\n");
    const lskit::PointSet a = lskit::readPointFile((dir / "a.ply").string());
    ASSERT_EQ(a.positions.size(), 2u);
    EXPECT_TRUE(a.radii.empty());
    EXPECT_EQ(a.positions[1], glm::dvec3(-4, 5.5, 0.6));
}

TEST(PointFile, ReadsXyzAndCsv)
{
    TempDir dir;
    writeFile(dir / "p.xyz", "# points\n0 0 0\n\n1.5 -2 3e-2\n");
    const lskit::PointSet x = lskit::readPointFile((dir / "p.xyz").string());
    ASSERT_EQ(x.positions.size(), 2u);
    EXPECT_EQ(x.positions[1], glm::dvec3(1.5, -2, 0.03));
    writeFile(dir / "p.csv", "x,y,z,radius\r\n1,2,3,0.5\r\n4, 5, 6, 0.25\r\n");
    const lskit::PointSet c = lskit::readPointFile((dir / "p.csv").string());
    ASSERT_EQ(c.radii.size(), 2u);
    EXPECT_EQ(c.radii[1], 0.25);
    EXPECT_EQ(c.positions[1], glm::dvec3(4, 5, 6));
}

TEST(PointFile, LocatedErrors)
{
    TempDir dir;
    const auto path = [&](const char* n) { return (dir / n).string(); };
    writeFile(dir / "bad.xyz", "0 0 0\n1 2\n");
    EXPECT_EQ(readError(path("bad.xyz")).line(), 2u);
    writeFile(dir / "nan.xyz", "0 0 0\n1 nan 2\n");
    auto e = readError(path("nan.xyz"));
    EXPECT_EQ(e.line(), 2u);
    EXPECT_TRUE(contains(e.what(), "not a finite number")) << e.what();
    writeFile(dir / "r.csv", "0,0,0,1\n1,1,1,0\n");
    e = readError(path("r.csv"));
    EXPECT_EQ(e.line(), 2u);
    EXPECT_TRUE(contains(e.what(), "radius must be a finite number > 0")) << e.what();
    writeFile(dir / "text.xyz", "0 0 0\n1 a 2\n");
    EXPECT_EQ(readError(path("text.xyz")).line(), 2u);
    writeFile(dir / "empty.xyz", "# nothing\n\n");
    EXPECT_TRUE(contains(readError(path("empty.xyz")).what(), "no points"));
    writeFile(dir / "noz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n");
    e = readError(path("noz.ply"));
    EXPECT_TRUE(contains(e.what(), "no 'z' property")) << e.what();
    // Binary: a NaN in the second vertex names that vertex's byte offset; a truncated body too.
    const std::vector<glm::dvec4> pts = {{0, 0, 0, 1}, {1, std::nan(""), 0, 1}};
    const std::string ply = binaryPly(pts, true);
    writeFile(dir / "nan.ply", ply);
    e = readError(path("nan.ply"));
    ASSERT_TRUE(e.isBinary());
    const std::size_t header = ply.find("end_header\n") + 11;
    EXPECT_EQ(e.byteOffset(), header + 17u) << e.what(); // 4 floats and a byte per vertex
    writeFile(dir / "short.ply", ply.substr(0, ply.size() - 3));
    e = readError(path("short.ply"));
    EXPECT_TRUE(e.isBinary());
    EXPECT_TRUE(contains(e.what(), "the file ends inside vertex 1")) << e.what();
    EXPECT_THROW(lskit::readPointFile(path("missing.xyz")), lskit::InputFileError);
    writeFile(dir / "p.obj", "v 0 0 0\n");
    EXPECT_THROW(lskit::readPointFile(path("p.obj")), lskit::BadFileError);
}

namespace {

void expectSameGrid(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b)
{
    EXPECT_EQ(lskit_test::compareExactly(a, b), "");
}

} // namespace

TEST(SpheresNode, BitIdenticalToSphereNodesInAUnion)
{
    lskit_test::Rng r(99);
    std::string centers, radii, separate;
    std::vector<glm::dvec4> pts;
    for (int i = 0; i < 150; ++i) {
        const glm::dvec3 c = r.box(0.5);
        const double rad = r.uni(0.02, 0.12);
        pts.push_back({double(float(c.x)), double(float(c.y)), double(float(c.z)), double(float(rad))});
        const glm::dvec4& p = pts.back();
        centers += std::string(i ? "," : "") + "[" + lskit_test::num17(p.x) + "," + lskit_test::num17(p.y) + "," + lskit_test::num17(p.z) + "]";
        radii += std::string(i ? "," : "") + lskit_test::num17(p.w);
        separate += std::string(i ? "," : "") + R"({"type": "sphere", "radius": )" + lskit_test::num17(p.w) + R"(, "center": [)" +
                    lskit_test::num17(p.x) + "," + lskit_test::num17(p.y) + "," + lskit_test::num17(p.z) + "]}";
    }
    for (const std::string& transform : {std::string(), std::string(R"(, "transform": {"translate": [0.1, 0, -0.2], "rotate": [10, 20, 30], "scale": 1.5})")}) {
        const auto ref = lskit::buildScene(lskit::parseScene(
            lskit_test::sceneText(R"({"type": "union")" + transform + R"(, "children": [)" + separate + "]}", 0.01)));
        const auto inl = lskit::buildScene(lskit::parseScene(
            lskit_test::sceneText(R"({"type": "spheres")" + transform + R"(, "centers": [)" + centers + "], \"radii\": [" + radii + "]}", 0.01)));
        expectSameGrid(*inl, *ref);
        TempDir dir;
        writeFile(dir / "pts.ply", binaryPly(pts, true, "radius"));
        const auto file = lskit::buildScene(lskit::parseScene(
            lskit_test::sceneText(R"({"type": "spheres")" + transform + R"(, "file": "pts.ply", "radius": 5})", 0.01),
            (dir / "scene.json").string()));
        expectSameGrid(*file, *ref);
    }
}

// The build summary counts the spheres of a spheres node (one leaf) as primitives.
TEST(SpheresNode, BuildStatsCountEverySphere)
{
    lskit::BuildStats stats;
    lskit::buildScene(lskit::parseScene(lskit_test::sceneText(R"({"type": "union", "children": [
        {"type": "spheres", "centers": [[0, 0, 0], [0.2, 0, 0], [0, 0.3, 0]], "radius": 0.1},
        {"type": "sphere", "radius": 0.1, "center": [0, 0, 0.3]}]})", 0.01)),
                      &stats);
    EXPECT_EQ(stats.leafShapes, 4u);
    EXPECT_EQ(stats.csgOperations, 1u);
}

TEST(SpheresNode, SceneErrorsNameThePlace)
{
    TempDir dir;
    writeFile(dir / "bad.xyz", "0 0 0\n1 2 3 4 5\n");
    const std::string scenePath = (dir / "scene.json").string();
    auto error = [&](const std::string& shape) -> std::string {
        try {
            lskit::parseScene(lskit_test::sceneText(shape, 0.01), scenePath);
        } catch (const lskit::SceneError& e) {
            return e.what();
        }
        return "(no error)";
    };
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "file": "bad.xyz", "radius": 1})"),
                         "/shape/file: cannot use the point file: " + (dir / "bad.xyz").string() + ":2: expected 3"));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "centers": [[0,0,0],[1,1,1]], "radii": [1, -2]})"),
                         "/shape/radii/1: must be > 0, got -2"));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "centers": [[0,0,0],[1,1]], "radius": 1})"),
                         "/shape/centers/1: must be an array of 3 numbers"));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "centers": [], "radius": 1})"), "/shape/centers: must be a non-empty"));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "centers": [[0,0,0]]})"), "missing required key \"radius\""));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "radius": 1})"), "missing required key \"file\""));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "centers": [[0,0,0]], "radius": 0})"), "/shape/radius: must be > 0"));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "centers": [[0,0,0]], "radii": [1, 2]})"), "/shape/radii: must be an array of 1"));
    writeFile(dir / "nor.xyz", "0 0 0\n");
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "file": "nor.xyz"})"), "has no per-point radii"));
    EXPECT_TRUE(contains(error(R"({"type": "spheres", "file": "nor.xyz", "radius": 1, "radios": 2})"), "unknown key \"radios\""));
}

TEST(SpheresNode, CliBadPointFileExitsTwoAndWritesNothing)
{
    TempDir dir;
    writeFile(dir / "pts.csv", "0,0,0,0.1\n0.1,0.2,inf,0.1\n");
    writeFile(dir / "scene.json", lskit_test::sceneText(R"({"type": "spheres", "file": "pts.csv"})", 0.02));
    const auto r = lskit_test::runCli({"build", (dir / "scene.json").string(), "-o", (dir / "out.vdb").string()});
    EXPECT_EQ(r.exitCode, 2) << lskit_test::describe(r);
    EXPECT_TRUE(contains(r.err, "pts.csv:2: point 1: z = inf is not a finite number")) << lskit_test::describe(r);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"pts.csv", "scene.json"}));
    // --dry-run counts the spheres of the point file.
    writeFile(dir / "pts.csv", "0,0,0,0.1\n0.1,0.2,0.3,0.1\n");
    const auto d = lskit_test::runCli({"build", (dir / "scene.json").string(), "--dry-run"});
    EXPECT_EQ(d.exitCode, 0) << lskit_test::describe(d);
    EXPECT_TRUE(contains(d.out, "2 spheres")) << lskit_test::describe(d);
}

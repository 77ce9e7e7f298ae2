// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/mesh_io.h: PLY/OBJ/STL writers (round trips, exact sizes, an independent PLY
// parser, atomic writes) and readers (formats, variants and every error path with its location).
#include "test_util.h"

#include "lskit/error.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/openvdb.h>

#include <cmath>
#include <csignal>
#include <cstring>
#include <map>
#include <string>

#include <sys/resource.h>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::readFile;
using lskit_test::TempDir;
using lskit_test::writeFile;

/// A small closed mesh with both face kinds, normals, two attributes and colours: a cube whose
/// top face is split into 4 triangles around a raised centre vertex.
lskit::Mesh testMesh()
{
    lskit::Mesh m;
    for (int i = 0; i < 8; ++i) m.points.emplace_back(float(i & 1) - 0.3f, float((i >> 1) & 1) * 1.25f, float((i >> 2) & 1) + 1e-3f);
    m.points.emplace_back(0.2f, 0.625f, 1.3f); // 8: apex over the top face (z = 1)
    m.quads = {{0, 2, 3, 1}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    m.triangles = {{4, 5, 8}, {5, 7, 8}, {7, 6, 8}, {6, 4, 8}};
    for (const auto& p : m.points) m.normals.push_back(lskit::toGlm(lskit::toVdb(p - glm::vec3(0.2f, 0.625f, 0.5f)).unitSafe()));
    lskit::MeshAttribute a{"mean_curvature", {}}, b{"k2", {}};
    for (std::size_t i = 0; i < m.points.size(); ++i) {
        a.values.push_back(float(i) * 0.1f - 0.35f);
        b.values.push_back(1.0f / float(i + 3));
        m.colors.push_back({std::uint8_t(10 * i), std::uint8_t(255 - i), std::uint8_t(i * i)});
    }
    m.attributes = {a, b};
    return m;
}

/// Faces as sorted lists of positions (for comparing meshes whose vertices were renumbered).
std::vector<std::vector<std::array<float, 3>>> triangleSoup(const lskit::Mesh& in)
{
    lskit::Mesh m = in;
    lskit::triangulate(m);
    std::vector<std::vector<std::array<float, 3>>> out;
    for (const auto& t : m.triangles) {
        std::vector<std::array<float, 3>> f;
        // Rotate so the smallest position comes first (keeps the orientation).
        for (int k = 0; k < 3; ++k) f.push_back({m.points[t[k]][0], m.points[t[k]][1], m.points[t[k]][2]});
        std::rotate(f.begin(), std::min_element(f.begin(), f.end()), f.end());
        out.push_back(f);
    }
    std::sort(out.begin(), out.end());
    return out;
}

void expectSameMesh(const lskit::Mesh& a, const lskit::Mesh& b, bool normals)
{
    ASSERT_EQ(a.points.size(), b.points.size());
    ASSERT_EQ(a.triangles.size(), b.triangles.size());
    ASSERT_EQ(a.quads.size(), b.quads.size());
    for (std::size_t i = 0; i < a.points.size(); ++i) ASSERT_EQ(a.points[i], b.points[i]) << i;
    EXPECT_EQ(a.triangles, b.triangles);
    EXPECT_EQ(a.quads, b.quads);
    if (normals) {
        ASSERT_EQ(b.normals.size(), a.normals.size());
        for (std::size_t i = 0; i < a.points.size(); ++i) ASSERT_EQ(a.normals[i], b.normals[i]) << i;
    }
}

template<class F>
std::string errorOf(F&& f)
{
    try {
        f();
    } catch (const lskit::Error& e) {
        return e.what();
    }
    return "(no error)";
}

lskit::Mesh readText(const TempDir& dir, const std::string& name, const std::string& content)
{
    const auto p = dir / name;
    writeFile(p, content);
    return lskit::readMesh(p.string());
}

/// The message of the BadFileError (or MeshFileError) readMesh throws for `content`.
std::string readError(const TempDir& dir, const std::string& name, const std::string& content)
{
    const auto p = dir / name;
    writeFile(p, content);
    try {
        lskit::readMesh(p.string());
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), p.string());
        return std::string(e.what()).substr(p.string().size());
    } catch (const std::exception& e) {
        return std::string("wrong exception type: ") + e.what();
    }
    return "(no error)";
}

template<class T>
void append(std::string& s, T v)
{
    s.append(reinterpret_cast<const char*>(&v), sizeof v);
}

} // namespace

// -------------------------------------------------------------------------------------------------
// Formats and writers.

TEST(MeshIo, FormatFromExtension)
{
    EXPECT_EQ(lskit::meshFormatFromPath("a/b.ply"), lskit::MeshFormat::Ply);
    EXPECT_EQ(lskit::meshFormatFromPath("B.PLY"), lskit::MeshFormat::Ply);
    EXPECT_EQ(lskit::meshFormatFromPath("x.Obj"), lskit::MeshFormat::Obj);
    EXPECT_EQ(lskit::meshFormatFromPath("x.stl"), lskit::MeshFormat::Stl);
    const std::string e = errorOf([] { lskit::meshFormatFromPath("mesh.off"); });
    EXPECT_TRUE(contains(e, "mesh.off")) << e;
    EXPECT_TRUE(contains(e, "'.off'")) << e;
    EXPECT_TRUE(contains(e, ".ply, .obj or .stl")) << e;
    EXPECT_TRUE(contains(errorOf([] { lskit::meshFormatFromPath("dir.ply/mesh"); }), "no extension"));
    EXPECT_THROW(lskit::meshFormatFromPath("mesh"), lskit::InputError);
}

TEST(MeshIo, PlyBinaryRoundTripAndExactSize)
{
    TempDir dir;
    const lskit::Mesh m = testMesh();
    const auto p = dir / "m.ply";
    lskit::writeMesh(p.string(), m);
    const std::string bytes = readFile(p);
    const std::string header = bytes.substr(0, bytes.find("end_header\n") + 11);
    EXPECT_EQ(header, "ply\nformat binary_little_endian 1.0\ncomment created by lskit\nelement vertex 9\n"
                      "property float x\nproperty float y\nproperty float z\n"
                      "property float nx\nproperty float ny\nproperty float nz\n"
                      "property float mean_curvature\nproperty float k2\n"
                      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                      "element face 9\nproperty list uchar int vertex_indices\nend_header\n");
    EXPECT_EQ(bytes.size(), header.size() + 9 * (12 + 12 + 8 + 3) + 4 * 13 + 5 * 17);
    const lskit::Mesh r = lskit::readMesh(p.string());
    expectSameMesh(m, r, true);
    ASSERT_EQ(r.attributes.size(), 2u);
    EXPECT_EQ(r.attributes[0].name, "mean_curvature");
    EXPECT_EQ(r.attributes[0].values, m.attributes[0].values);
    EXPECT_EQ(r.attributes[1].values, m.attributes[1].values);
    EXPECT_EQ(r.colors, m.colors);
}

TEST(MeshIo, PlyAsciiRoundTripIsExact)
{
    TempDir dir;
    const lskit::Mesh m = testMesh();
    const auto p = dir / "m.ply";
    lskit::MeshWriteOptions o;
    o.ascii = true;
    lskit::writeMesh(p.string(), m, o);
    const std::string text = readFile(p);
    EXPECT_TRUE(contains(text, "format ascii 1.0\n")) << text;
    EXPECT_TRUE(contains(text, "\n3 4 5 8\n")) << text;
    EXPECT_TRUE(contains(text, "\n4 0 2 3 1\n")) << text;
    const lskit::Mesh r = lskit::readMesh(p.string());
    expectSameMesh(m, r, true); // shortest round-trip formatting: bit-exact floats
    EXPECT_EQ(r.attributes[1].values, m.attributes[1].values);
    EXPECT_EQ(r.colors, m.colors);
}

TEST(MeshIo, PlyWithoutNormalsOrExtras)
{
    TempDir dir;
    lskit::Mesh m = testMesh();
    m.attributes.clear();
    m.colors.clear();
    lskit::MeshWriteOptions o;
    o.normals = false;
    const auto p = dir / "m.ply";
    lskit::writeMesh(p.string(), m, o);
    const std::string bytes = readFile(p);
    EXPECT_FALSE(contains(bytes, "property float nx"));
    const std::size_t header = bytes.find("end_header\n") + 11;
    EXPECT_EQ(bytes.size(), header + 9 * 12 + 4 * 13 + 5 * 17);
    const lskit::Mesh r = lskit::readMesh(p.string());
    EXPECT_TRUE(r.normals.empty());
    EXPECT_TRUE(r.attributes.empty());
    EXPECT_TRUE(r.colors.empty());
}

TEST(MeshIo, PlyReadByAnIndependentParser)
{
    // A tiny struct-based PLY reader in Python, knowing nothing of lskit.
    const char* script = R"PY(
import json, struct, sys
data = open(sys.argv[1], 'rb').read()
end = data.index(b'end_header\n') + len(b'end_header\n')
lines = data[:end].decode('ascii').split('\n')
assert lines[0] == 'ply' and lines[1] == 'format binary_little_endian 1.0'
elems, cur = [], None
for l in lines[2:]:
    w = l.split()
    if not w or w[0] == 'comment': continue
    if w[0] == 'element': cur = [w[1], int(w[2]), []]; elems.append(cur)
    elif w[0] == 'property': cur[2].append(w[1:])
codes = {'float': 'f', 'uchar': 'B', 'int': 'i'}
pos, out = end, {}
for name, count, props in elems:
    if name == 'vertex':
        fmt = '<' + ''.join(codes[p[0]] for p in props)
        size = struct.calcsize(fmt)
        rows = [struct.unpack_from(fmt, data, pos + i * size) for i in range(count)]
        pos += count * size
        out['vertex_props'] = [p[-1] for p in props]
        out['vertices'] = [list(r) for r in rows]
    elif name == 'face':
        assert props == [['list', 'uchar', 'int', 'vertex_indices']]
        faces = []
        for i in range(count):
            n = data[pos]; pos += 1
            faces.append(list(struct.unpack_from('<%di' % n, data, pos))); pos += 4 * n
        out['faces'] = faces
out['trailing'] = len(data) - pos
print(json.dumps(out))
)PY";
    TempDir dir;
    const lskit::Mesh m = testMesh();
    const auto ply = dir / "m.ply", py = dir / "read_ply.py";
    lskit::writeMesh(ply.string(), m);
    writeFile(py, script);
    const auto r = lskit_test::run("/usr/bin/python3", {py.string(), ply.string()});
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["trailing"], 0);
    EXPECT_EQ(j["vertex_props"], nlohmann::json({"x", "y", "z", "nx", "ny", "nz", "mean_curvature", "k2", "red", "green", "blue"}));
    ASSERT_EQ(j["vertices"].size(), m.points.size());
    for (std::size_t i = 0; i < m.points.size(); ++i) {
        const auto& v = j["vertices"][i];
        for (int k = 0; k < 3; ++k) {
            EXPECT_EQ(v[k].get<double>(), double(m.points[i][k]));
            EXPECT_EQ(v[3 + k].get<double>(), double(m.normals[i][k]));
            EXPECT_EQ(v[8 + k].get<int>(), int(m.colors[i][k]));
        }
        EXPECT_EQ(v[6].get<double>(), double(m.attributes[0].values[i]));
    }
    ASSERT_EQ(j["faces"].size(), 9u);
    EXPECT_EQ(j["faces"][0], nlohmann::json({4, 5, 8}));
    EXPECT_EQ(j["faces"][4], nlohmann::json({0, 2, 3, 1}));
}

TEST(MeshIo, ObjRoundTrip)
{
    TempDir dir;
    const lskit::Mesh m = testMesh();
    const auto p = dir / "m.obj";
    lskit::writeMesh(p.string(), m);
    const std::string text = readFile(p);
    EXPECT_TRUE(contains(text, "\nvn ")) << text;
    EXPECT_TRUE(contains(text, "\nf 5//5 6//6 9//9\n")) << text;
    EXPECT_TRUE(contains(text, "\nf 1//1 3//3 4//4 2//2\n")) << text;
    const lskit::Mesh r = lskit::readMesh(p.string());
    expectSameMesh(m, r, true);
    EXPECT_EQ(r.colors, m.colors); // v x y z r g b
    EXPECT_TRUE(r.attributes.empty());
    // Without normals: plain indices.
    lskit::MeshWriteOptions o;
    o.normals = false;
    lskit::writeMesh(p.string(), m, o);
    EXPECT_TRUE(contains(readFile(p), "\nf 5 6 9\n"));
    EXPECT_TRUE(lskit::readMesh(p.string()).normals.empty());
}

TEST(MeshIo, StlBinarySizeFacetNormalsAndWelding)
{
    TempDir dir;
    const lskit::Mesh m = testMesh();
    const auto p = dir / "m.stl";
    lskit::writeMesh(p.string(), m);
    const std::string bytes = readFile(p);
    const std::size_t tris = m.triangleCount();
    ASSERT_EQ(bytes.size(), 84 + 50 * tris);
    EXPECT_NE(bytes.compare(0, 5, "solid"), 0); // a binary STL must not look like an ASCII one
    std::uint32_t n;
    std::memcpy(&n, bytes.data() + 80, 4);
    EXPECT_EQ(n, tris);
    // Facet normals are unit and outward (this mesh is star-shaped around its centre).
    for (std::size_t t = 0; t < tris; ++t) {
        float f[12];
        std::memcpy(f, bytes.data() + 84 + 50 * t, 48);
        const openvdb::Vec3d nrm(f[0], f[1], f[2]);
        const openvdb::Vec3d c = (openvdb::Vec3d(f[3], f[4], f[5]) + openvdb::Vec3d(f[6], f[7], f[8])
                                  + openvdb::Vec3d(f[9], f[10], f[11])) / 3.0;
        EXPECT_NEAR(nrm.length(), 1.0, 1e-6);
        EXPECT_GT(nrm.dot(c - openvdb::Vec3d(0.2, 0.625, 0.5)), 0);
    }
    const lskit::Mesh r = lskit::readMesh(p.string());
    EXPECT_EQ(r.points.size(), m.points.size()); // welded back to the shared vertices
    EXPECT_EQ(r.triangles.size(), tris);
    EXPECT_TRUE(lskit::checkClosedManifold(r).ok());
    EXPECT_EQ(triangleSoup(r), triangleSoup(m));
    EXPECT_NEAR(lskit::enclosedVolume(r), lskit::enclosedVolume(m), 1e-6);
}

TEST(MeshIo, StlAsciiRoundTrip)
{
    TempDir dir;
    const lskit::Mesh m = testMesh();
    const auto p = dir / "m.STL";
    lskit::MeshWriteOptions o;
    o.ascii = true;
    lskit::writeMesh(p.string(), m, o);
    const std::string text = readFile(p);
    EXPECT_EQ(text.rfind("solid created_by_lskit\nfacet normal ", 0), 0u) << text.substr(0, 80);
    EXPECT_TRUE(contains(text, "endsolid created_by_lskit\n"));
    const lskit::Mesh r = lskit::readMesh(p.string());
    EXPECT_EQ(r.points.size(), m.points.size());
    EXPECT_EQ(triangleSoup(r), triangleSoup(m));
}

TEST(MeshIo, WritesAreAtomic)
{
    TempDir dir;
    const auto p = dir / "keep.ply";
    writeFile(p, "old content");
    // An inconsistent mesh is rejected before anything is written.
    lskit::Mesh bad = testMesh();
    bad.colors.pop_back();
    EXPECT_THROW(lskit::writeMesh(p.string(), bad), lskit::InputError);
    lskit::Mesh badName = testMesh();
    badName.attributes[0].name = "two words";
    EXPECT_THROW(lskit::writeMesh(p.string(), badName), lskit::InputError);
    // A write that fails midway (file size limit: the same path as a full disk) leaves the old file.
    lskit::Mesh big = testMesh();
    big.attributes.clear();
    for (int i = 0; i < 200000; ++i) big.triangles.emplace_back(i % 9, (i + 1) % 9, (i + 2) % 9);
    struct rlimit old {};
    ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
    auto* prev = std::signal(SIGXFSZ, SIG_IGN);
    struct rlimit lim = old;
    lim.rlim_cur = 100000;
    ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &lim), 0);
    std::string e;
    try {
        lskit::writeMesh(p.string(), big);
    } catch (const lskit::IoError& x) {
        e = x.what();
    }
    ::setrlimit(RLIMIT_FSIZE, &old);
    std::signal(SIGXFSZ, prev);
    EXPECT_TRUE(contains(e, "cannot write")) << e;
    EXPECT_TRUE(contains(e, p.string())) << e;
    EXPECT_EQ(readFile(p), "old content");
    EXPECT_EQ(dir.list(), std::vector<std::string>{"keep.ply"}); // no temporary left behind
    // Missing directory.
    EXPECT_THROW(lskit::writeMesh((dir / "no/such/dir.obj").string(), testMesh()), lskit::IoError);
    EXPECT_THROW(lskit::writeMesh((dir / "m.off").string(), testMesh()), lskit::InputError);
}

TEST(MeshIo, RoundTripOfALevelSetMesh)
{
    openvdb::initialize();
    TempDir dir;
    // A small sphere built directly with OpenVDB (independent of lskit's builder).
    const auto grid = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(0.5f, openvdb::Vec3f(0.01f, 0, 0), 0.02f);
    const lskit::Mesh m = lskit::meshLevelSet(*grid);
    ASSERT_GT(m.points.size(), 1000u);
    for (const char* name : {"s.ply", "s.obj"}) {
        const auto p = dir / name;
        lskit::writeMesh(p.string(), m);
        expectSameMesh(m, lskit::readMesh(p.string()), true);
    }
    const auto stl = dir / "s.stl";
    lskit::writeMesh(stl.string(), m);
    EXPECT_EQ(fs::file_size(stl), 84 + 50 * m.triangleCount());
    const lskit::Mesh r = lskit::readMesh(stl.string());
    EXPECT_EQ(r.points.size(), m.points.size());
    EXPECT_TRUE(lskit::checkClosedManifold(r).ok());
    EXPECT_NEAR(lskit::enclosedVolume(r), lskit::enclosedVolume(m), 1e-12 + 1e-9 * lskit::enclosedVolume(m));
}

// -------------------------------------------------------------------------------------------------
// Readers: variants.

TEST(MeshRead, ObjNegativeIndicesPolygonsAndNormals)
{
    TempDir dir;
    const lskit::Mesh m = readText(dir, "a.obj",
                                   "# comment\r\nmtllib x.mtl\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0 # tip\n"
                                   "vt 0 0\nvn 0 0 1\ng grp\ns off\nusemtl m\n"
                                   "f -5 -4 -3\n"      // triangle, relative
                                   "f 1/1 2/1 3/1 4/1\n"  // quad, v/t
                                   "f 1//1 2//1 3//1 5//1 4//1\n" // pentagon → 3 triangles, v//n
                                   "l 1 2\n");
    EXPECT_EQ(m.points.size(), 5u);
    ASSERT_EQ(m.triangles.size(), 4u);
    EXPECT_EQ(m.triangles[0], glm::uvec3(0, 1, 2));
    EXPECT_EQ(m.triangles[1], glm::uvec3(0, 1, 2));
    EXPECT_EQ(m.triangles[2], glm::uvec3(0, 2, 4));
    EXPECT_EQ(m.triangles[3], glm::uvec3(0, 4, 3));
    ASSERT_EQ(m.quads.size(), 1u);
    EXPECT_EQ(m.quads[0], glm::uvec4(0, 1, 2, 3));
    ASSERT_EQ(m.normals.size(), 5u);
    EXPECT_EQ(m.normals[4], glm::vec3(0, 0, 1));
    EXPECT_TRUE(m.colors.empty());
    // v/t/n with some vertices lacking a normal: no normals.
    const lskit::Mesh n = readText(dir, "b.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 1 0 0\nf 1/1/1 2/1/1 3/1/1\n");
    EXPECT_TRUE(n.normals.empty());
}

TEST(MeshRead, PlyBigEndianAsciiVariantsAndOtherElements)
{
    TempDir dir;
    // Big-endian with double positions, an int index list under the name vertex_index, an extra
    // element and property that are skipped.
    std::string b = "ply\nformat binary_big_endian 1.0\ncomment test\nobj_info x\nelement vertex 3\n"
                    "property double x\nproperty double y\nproperty double z\nproperty short confidence\n"
                    "element face 1\nproperty uchar flags\nproperty list uchar uint vertex_index\n"
                    "element edge 1\nproperty list ushort int vertex_pair\nend_header\n";
    auto be = [&](auto v) {
        char c[sizeof v];
        std::memcpy(c, &v, sizeof v);
        std::reverse(c, c + sizeof v);
        b.append(c, sizeof v);
    };
    const double pts[3][3] = {{0.5, -1, 2}, {1, 0, 0}, {0, 1e-300, 3}};
    for (int i = 0; i < 3; ++i) {
        for (double v : pts[i]) be(v);
        be(std::int16_t(-7 + i));
    }
    be(std::uint8_t(9));
    be(std::uint8_t(3));
    for (std::uint32_t i : {2u, 1u, 0u}) be(i);
    be(std::uint16_t(2));
    be(std::int32_t(0));
    be(std::int32_t(1));
    const auto p = dir / "be.ply";
    writeFile(p, b);
    const lskit::Mesh m = lskit::readMesh(p.string());
    ASSERT_EQ(m.points.size(), 3u);
    EXPECT_EQ(m.points[0], glm::vec3(0.5f, -1, 2));
    ASSERT_EQ(m.triangles.size(), 1u);
    EXPECT_EQ(m.triangles[0], glm::uvec3(2, 1, 0));
    ASSERT_EQ(m.attributes.size(), 1u);
    EXPECT_EQ(m.attributes[0].name, "confidence");
    EXPECT_EQ(m.attributes[0].values, (std::vector<float>{-7, -6, -5}));

    // ASCII with CRLF, float colours, blank lines, a hexagon.
    const lskit::Mesh a = readText(dir, "a.ply",
                                   "ply\r\nformat ascii 1.0\r\nelement vertex 6\r\nproperty float x\r\nproperty float y\r\n"
                                   "property float z\r\nproperty float red\r\nproperty float green\r\nproperty float blue\r\n"
                                   "element face 1\r\nproperty list uchar int vertex_indices\r\nend_header\r\n"
                                   "0 0 0 1 0 0.5\r\n1 0 0 1 0 0.5\r\n\r\n2 1 0 1 0 0.5\r\n1 2 0 1 0 0.5\r\n0 2 0 1 0 0.5\r\n-1 1 0 1 0 0.5\r\n"
                                   "6 0 1 2 3 4 5\r\n");
    EXPECT_EQ(a.points.size(), 6u);
    EXPECT_EQ(a.triangles.size(), 4u);
    ASSERT_EQ(a.colors.size(), 6u);
    EXPECT_EQ(a.colors[0], (lskit::Rgb8{255, 0, 128}));
}

TEST(MeshRead, StlBinaryThatBeginsWithSolidAndAsciiVariants)
{
    TempDir dir;
    // A binary STL whose header starts with "solid" (common in the wild): detected by its size.
    std::string b = "solid but binary";
    b.resize(80, ' ');
    append(b, std::uint32_t(2));
    const float tris[2][12] = {{0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 0, 1, 1, 0, 0, 1, 1, 0, -0.0f, 1, 0}};
    for (const auto& t : tris) {
        for (float f : t) append(b, f);
        append(b, std::uint16_t(0));
    }
    const auto p = dir / "b.stl";
    writeFile(p, b);
    const lskit::Mesh m = lskit::readMesh(p.string());
    EXPECT_EQ(m.triangles.size(), 2u);
    EXPECT_EQ(m.points.size(), 4u); // (0,1,0) and (−0,1,0) weld
    // ASCII with a named solid, odd spacing and keywords across lines.
    const lskit::Mesh a = readText(dir, "a.stl",
                                   "  solid my part\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n"
                                   "   vertex\t0 1 0\n endloop\n endfacet\nfacet normal 0 0 1 outer loop vertex 1 0 0 vertex 1 1 0\n"
                                   "vertex 0 1 0 endloop endfacet\nendsolid my part\n");
    EXPECT_EQ(a.points.size(), 4u);
    EXPECT_EQ(a.triangles.size(), 2u);
    EXPECT_EQ(a.triangles[1], glm::uvec3(1, 3, 2));
}

// -------------------------------------------------------------------------------------------------
// Readers: errors name the file, the line or byte offset, and what was expected.

TEST(MeshReadErrors, FileProblemsAreIoErrors)
{
    TempDir dir;
    EXPECT_THROW(lskit::readMesh((dir / "missing.obj").string()), lskit::IoError);
    // the input-file error error.h promises (exit 2 in the CLI), naming the file
    try {
        lskit::readMesh((dir / "missing.stl").string());
        ADD_FAILURE() << "no exception for a missing file";
    } catch (const lskit::InputFileError& x) {
        EXPECT_EQ(x.path(), (dir / "missing.stl").string());
        EXPECT_TRUE(contains(x.what(), "missing.stl")) << x.what();
        EXPECT_TRUE(contains(x.what(), "No such file")) << x.what();
    }
    fs::create_directory(dir / "d.ply");
    EXPECT_THROW(lskit::readMesh((dir / "d.ply").string()), lskit::InputFileError);
    const std::string e = errorOf([&] { lskit::readMesh((dir / "d.ply").string()); });
    EXPECT_TRUE(contains(e, "is a directory")) << e;
    EXPECT_THROW(lskit::readMesh((dir / "x.off").string()), lskit::InputError);
}

TEST(MeshReadErrors, Obj)
{
    TempDir dir;
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 0\n"), ":2: expected 'v x y z' (optionally w, or r g b), got 2 values");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 zero 0\n"),
              ":2: expected a finite number for vertex value 2, got 'zero'");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 nan 0\n"), ":2: expected a finite number for vertex value 2, got 'nan'");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"),
              ":4: vertex index 4 of face corner 3 is out of range (3 vertices defined so far)");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n"),
              ":4: vertex index -4 of face corner 1 is out of range (3 vertices defined so far)");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 0 1 2\n"),
              ":5: expected a vertex index (non-zero integer, v, v/t, v//n or v/t/n) for face corner 1, got '0'");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n"), ":3: a face needs at least 3 vertices, got 2");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//2 2 3\n"),
              ":4: normal index 2 is out of range (0 normals defined so far)");
    EXPECT_EQ(readError(dir, "a.obj", "v 0 0 0\nvn 1 0\n"), ":2: expected 'vn x y z', got 2 values");
    EXPECT_EQ(readError(dir, "a.obj", "# nothing\ng empty\n"), ": no vertices ('v' lines) found: not an OBJ mesh?");
    // The location is also available as data.
    writeFile(dir / "b.obj", "v 0 0 0\n\n\nf 1 2 3\n");
    try {
        lskit::readMesh((dir / "b.obj").string());
        ADD_FAILURE();
    } catch (const lskit::MeshFileError& e) {
        EXPECT_EQ(e.line(), 4u);
        EXPECT_FALSE(e.isBinary());
    }
}

TEST(MeshReadErrors, PlyHeader)
{
    TempDir dir;
    const std::string ok = "format ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n";
    EXPECT_EQ(readError(dir, "a.ply", "PLY\n"), ":1: not a PLY file: expected 'ply' on the first line, got 'PLY'");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat binary 1.0\n"),
              ":2: unknown format 'binary' (expected ascii, binary_little_endian or binary_big_endian)");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat ascii 2.0\n"), ":2: unsupported PLY version '2.0' (expected 1.0)");
    EXPECT_EQ(readError(dir, "a.ply", "ply\n" + ok + "property float32x w\n"), ":7: unknown property type 'float32x'");
    EXPECT_EQ(readError(dir, "a.ply", "ply\n" + ok + "propertyy float w\n"),
              ":7: unknown header keyword 'propertyy' (expected format, element, property, comment, obj_info or end_header)");
    EXPECT_EQ(readError(dir, "a.ply", "ply\n" + ok), ":6: unexpected end of file in the header: no 'end_header'");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat ascii 1.0\nelement vertex -1\n"),
              ":3: expected 'element NAME COUNT' with COUNT a non-negative integer");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat ascii 1.0\nproperty float x\n"), ":3: 'property' before any 'element'");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat ascii 1.0\nelement face 0\nend_header\n"),
              ":4: the header declares no 'vertex' element");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float z\nend_header\n0 0\n"),
              ":3: element 'vertex' has no scalar property 'y'");
    EXPECT_EQ(readError(dir, "a.ply", "ply\n" + ok + "element face 1\nproperty list uchar int verts\nend_header\n0 0 0\n3 0 0 0\n"),
              ":7: element 'face' has no list property 'vertex_indices' (or 'vertex_index')");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nelement vertex 0\nend_header\n"), ":3: the header has no 'format' line");
    EXPECT_EQ(readError(dir, "a.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\n"
                                      "property float y\nproperty float z\nend_header\n"),
              ": byte 124: unexpected end of file in vertex 0: expected 'x' (float, 4 bytes), 0 byte(s) left");
}

TEST(MeshReadErrors, PlyAsciiBody)
{
    TempDir dir;
    const std::string h = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                          "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 x 0\n"), ":11: vertex 1: expected a number for 'y' (float), got 'x'");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 0\n"), ":11: vertex 1: expected a value for 'z' (float), the line ends");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 0 0 7\n"), ":11: vertex 1: 1 value(s) more than the header declares");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 0 0\n0 1 0\n"), ":13: unexpected end of file: expected face 0");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
              ":13: face 0: vertex index 3 is out of range (the file has 3 vertices)");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 0 0\n0 1 0\n2 0 1\n"),
              ":13: face 0: a face needs at least 3 vertex indices, got 2");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n"),
              ":13: face 0: expected an integer for 'vertex_indices' (int), got '1.5'");
    EXPECT_EQ(readError(dir, "a.ply", h + "0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n"), ":11: vertex 1: non-finite coordinate 'y'");
}

TEST(MeshReadErrors, PlyBinaryBodyGivesByteOffsets)
{
    TempDir dir;
    const std::string h = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                          "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    std::string b = h;
    for (int i = 0; i < 9; ++i) append(b, float(i));
    std::string truncated = b.substr(0, h.size() + 12 + 6); // vertex 1 cut inside 'y'
    EXPECT_EQ(readError(dir, "a.ply", truncated),
              ": byte " + std::to_string(h.size() + 16)
                  + ": unexpected end of file in vertex 1: expected 'y' (float, 4 bytes), 2 byte(s) left");
    std::string badIndex = b;
    badIndex += char(3);
    append(badIndex, std::int32_t(0));
    append(badIndex, std::int32_t(-1));
    append(badIndex, std::int32_t(2));
    EXPECT_EQ(readError(dir, "a.ply", badIndex),
              ": byte " + std::to_string(h.size() + 36) + ": face 0: vertex index -1 is out of range (the file has 3 vertices)");
    std::string shortFace = b;
    shortFace += char(3);
    append(shortFace, std::int32_t(0));
    EXPECT_EQ(readError(dir, "a.ply", shortFace),
              ": byte " + std::to_string(h.size() + 41)
                  + ": unexpected end of file in face 0: expected 'vertex_indices' (int, 4 bytes), 0 byte(s) left");
    writeFile(dir / "c.ply", shortFace);
    try {
        lskit::readMesh((dir / "c.ply").string());
        ADD_FAILURE();
    } catch (const lskit::MeshFileError& e) {
        EXPECT_TRUE(e.isBinary());
        EXPECT_EQ(e.byteOffset(), h.size() + 41);
    }
}

TEST(MeshReadErrors, Stl)
{
    TempDir dir;
    EXPECT_EQ(readError(dir, "a.stl", "tiny"),
              ": byte 4: unexpected end of file: a binary STL needs an 84-byte header (and the file does not begin with "
              "'solid' as an ASCII STL does); the file has 4 bytes");
    std::string b(80, ' ');
    append(b, std::uint32_t(3));
    b += std::string(50 * 2 + 20, '\0');
    EXPECT_EQ(readError(dir, "a.stl", b),
              ": byte 184: the header (byte 80) says 3 triangles, which need 234 bytes, but the file has 204 bytes (truncated?)");
    std::string nan(80, ' ');
    append(nan, std::uint32_t(1));
    for (int i = 0; i < 12; ++i) append(nan, i == 7 ? std::nanf("") : 0.0f);
    append(nan, std::uint16_t(0));
    EXPECT_EQ(readError(dir, "a.stl", nan), ": byte 108: triangle 0: vertex 1 has a non-finite coordinate");
    const std::string f = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n";
    EXPECT_EQ(readError(dir, "a.stl", f + "vertex 0 1\nendloop\n"),
              ":7: expected a vertex coordinate (a finite number), got 'endloop'");
    EXPECT_EQ(readError(dir, "a.stl", f + "endloop\n"), ":6: expected 'vertex' in facet 0, got 'endloop'");
    EXPECT_EQ(readError(dir, "a.stl", f + "vertex 0 1 0\nendloop\nendfacet\n"),
              ":9: unexpected end of file: expected 'facet' or 'endsolid'");
    EXPECT_EQ(readError(dir, "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
                                      "vertex 1 1 1\n"),
              ":7: expected 'endloop' in facet 0 (after 3 vertices), got 'vertex'");
    EXPECT_EQ(readError(dir, "a.stl", "solid x\nfacets\n"), ":2: expected 'facet' or 'endsolid', got 'facets'");
}

// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/mesh.h and lskit/glyphs.h: level-set meshes (closed, manifold, outward, on the
// analytic surface, right volume, gradient normals), attributes, colours, the checks themselves,
// and vector glyphs.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/glyphs.h"
#include "lskit/mesh.h"
#include "lskit/quadric.h"
#include "lskit/scene.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/GridOperators.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace {

openvdb::FloatGrid::Ptr buildFrom(const std::string& sceneJson)
{
    openvdb::initialize();
    return lskit::buildScene(lskit::parseScene(sceneJson, "test.json"));
}

// A unit sphere centred off the voxel lattice, voxel size R/64.
const openvdb::Vec3d kCentre(0.01234, -0.0321, 0.0457);
constexpr double kR = 1.0, kH = kR / 64;

const openvdb::FloatGrid::Ptr& sphereGrid()
{
    static const openvdb::FloatGrid::Ptr g = [] {
        char buf[256];
        std::snprintf(buf, sizeof buf,
                      R"({"lskit": 1, "voxel_size": %.17g, "shape": {"type": "sphere", "radius": %.17g, "center": [%.17g, %.17g, %.17g]}})",
                      kH, kR, kCentre[0], kCentre[1], kCentre[2]);
        return buildFrom(buf);
    }();
    return g;
}

// Ellipsoid with radii (1, 0.7, 0.5), rotated and moved, voxel size (smallest radius)/64.
constexpr double kEa = 1.0, kEb = 0.7, kEc = 0.5, kEh = kEc / 64;
const char* kEllipsoidScene = R"({"lskit": 1, "voxel_size": 0.0078125, "shape": {"type": "ellipsoid",
  "radii": [1.0, 0.7, 0.5], "transform": {"rotate": [20, 35, -10], "translate": [0.03, -0.02, 0.011]}}})";

lskit::Quadric ellipsoidQuadric()
{
    // The same placement as the scene's transform, through the scene parser's own compiled shape.
    const lskit::Scene scene = lskit::parseScene(kEllipsoidScene, "test.json");
    return std::get<lskit::Quadric>(scene.shape.leaf().primitive);
}

const openvdb::FloatGrid::Ptr& ellipsoidGrid()
{
    static const openvdb::FloatGrid::Ptr g = buildFrom(kEllipsoidScene);
    return g;
}

/// A mesh vertex or normal (lskit's GLM floats) as an OpenVDB double vector, for the checks below.
openvdb::Vec3d V(const glm::vec3& p) { return lskit::toVdb(glm::dvec3(p)); }
openvdb::Vec3d V(const glm::dvec3& p) { return lskit::toVdb(p); }

double angleDeg(const openvdb::Vec3d& a, const openvdb::Vec3d& b)
{
    const double c = std::clamp(a.unitSafe().dot(b.unitSafe()), -1.0, 1.0);
    return std::acos(c) * 180.0 / M_PI;
}

/// A unit cube [0,1]³ as 6 outward quads.
lskit::Mesh unitCube()
{
    lskit::Mesh m;
    for (int i = 0; i < 8; ++i) m.points.emplace_back(float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1));
    // Vertex i = x + 2y + 4z. Counter-clockwise seen from outside.
    m.quads = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    return m;
}

} // namespace

// -------------------------------------------------------------------------------------------------
// The checks themselves.

TEST(MeshChecks, UnitCubeVolumeAndOrientation)
{
    lskit::Mesh m = unitCube();
    EXPECT_NEAR(lskit::enclosedVolume(m), 1.0, 1e-12);
    const lskit::ManifoldReport r = lskit::checkClosedManifold(m);
    EXPECT_TRUE(r.ok());
    EXPECT_EQ(r.edges, 12u);
    for (auto& q : m.quads) q = glm::uvec4(q[0], q[3], q[2], q[1]);
    EXPECT_NEAR(lskit::enclosedVolume(m), -1.0, 1e-12);
    EXPECT_TRUE(lskit::checkClosedManifold(m).ok()); // consistently (inward) oriented is still consistent
    lskit::triangulate(m);
    EXPECT_EQ(m.triangles.size(), 12u);
    EXPECT_NEAR(lskit::enclosedVolume(m), -1.0, 1e-12);
}

TEST(MeshChecks, DetectsHolesFlipsDuplicatesAndDegenerateFaces)
{
    {
        lskit::Mesh m = unitCube();
        m.quads.pop_back();
        const auto r = lskit::checkClosedManifold(m);
        EXPECT_FALSE(r.ok());
        EXPECT_EQ(r.boundaryEdges, 4u);
        EXPECT_EQ(r.misorientedEdges, 0u);
    }
    {
        lskit::Mesh m = unitCube();
        auto& q = m.quads[0];
        q = glm::uvec4(q[0], q[3], q[2], q[1]);
        const auto r = lskit::checkClosedManifold(m);
        EXPECT_EQ(r.misorientedEdges, 4u);
        EXPECT_EQ(r.boundaryEdges, 0u);
    }
    {
        lskit::Mesh m = unitCube();
        m.quads.push_back(m.quads[0]);
        const auto r = lskit::checkClosedManifold(m);
        EXPECT_EQ(r.nonManifoldEdges, 4u);
    }
    {
        lskit::Mesh m = unitCube();
        m.triangles.emplace_back(0, 0, 1);
        const auto r = lskit::checkClosedManifold(m);
        EXPECT_EQ(r.degenerateFaces, 1u);
        EXPECT_FALSE(r.ok());
    }
}

TEST(MeshChecks, ValidateRejectsBadIndicesAndLengths)
{
    lskit::Mesh m = unitCube();
    EXPECT_NO_THROW(m.validate());
    m.quads.emplace_back(0, 1, 2, 8);
    EXPECT_THROW(m.validate(), lskit::InputError);
    m = unitCube();
    m.normals.resize(3);
    EXPECT_THROW(m.validate(), lskit::InputError);
    m = unitCube();
    m.attributes.push_back({"a", std::vector<float>(7)});
    EXPECT_THROW(m.validate(), lskit::InputError);
}

TEST(MeshChecks, SplitQuadUsesTheShorterDiagonalAndHandlesDegenerateQuads)
{
    std::vector<glm::vec3> P = {{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {0, 1, 0}, {1, 0.2f, 0}};
    glm::uvec3 t[2];
    ASSERT_EQ(lskit::splitQuad(P, glm::uvec4(0, 1, 2, 3), t), 2); // diagonals equal: ac
    EXPECT_EQ(t[0], glm::uvec3(0, 1, 2));
    EXPECT_EQ(t[1], glm::uvec3(0, 2, 3));
    // A kite whose bd diagonal is shorter.
    ASSERT_EQ(lskit::splitQuad(P, glm::uvec4(0, 4, 2, 3), t), 2);
    EXPECT_EQ(t[0], glm::uvec3(0, 4, 3));
    EXPECT_EQ(t[1], glm::uvec3(4, 2, 3));
    ASSERT_EQ(lskit::splitQuad(P, glm::uvec4(0, 1, 1, 2), t), 1);
    EXPECT_EQ(t[0], glm::uvec3(0, 1, 2));
    EXPECT_EQ(lskit::splitQuad(P, glm::uvec4(0, 1, 0, 2), t), 0);
    EXPECT_EQ(lskit::splitQuad(P, glm::uvec4(0, 0, 1, 1), t), 0);
}

// -------------------------------------------------------------------------------------------------
// Sphere.

TEST(MeshSphere, ClosedManifoldAndOutward)
{
    const lskit::Mesh m = lskit::meshLevelSet(*sphereGrid());
    ASSERT_GT(m.points.size(), 10000u);
    EXPECT_TRUE(m.triangles.empty()); // uniform meshing gives quads only
    const auto r = lskit::checkClosedManifold(m);
    EXPECT_TRUE(r.ok()) << r.boundaryEdges << " boundary, " << r.nonManifoldEdges << " non-manifold, "
                        << r.misorientedEdges << " misoriented, " << r.degenerateFaces << " degenerate";
    EXPECT_GT(lskit::enclosedVolume(m), 0);
    // Every face's right-hand normal points away from the centre (outward, not just consistent).
    std::size_t inward = 0;
    for (const auto& q : m.quads) {
        const openvdb::Vec3d a = V(m.points[q[0]]), b = V(m.points[q[1]]), c = V(m.points[q[2]]), d = V(m.points[q[3]]);
        const openvdb::Vec3d n = (c - a).cross(d - b);
        inward += n.dot(0.25 * (a + b + c + d) - kCentre) <= 0;
    }
    EXPECT_EQ(inward, 0u);
}

TEST(MeshSphere, VerticesOnTheSurface)
{
    const lskit::Mesh m = lskit::meshLevelSet(*sphereGrid());
    double maxErr = 0, sum2 = 0;
    for (const auto& p : m.points) {
        const double e = std::abs((V(p) - kCentre).length() - kR) / kH;
        maxErr = std::max(maxErr, e);
        sum2 += e * e;
    }
    const double rms = std::sqrt(sum2 / double(m.points.size()));
    RecordProperty("max_error_voxels", std::to_string(maxErr));
    RecordProperty("rms_error_voxels", std::to_string(rms));
    std::printf("sphere R/64: vertex distance to the sphere max %.4g voxel, rms %.4g voxel\n", maxErr, rms);
    // Measured 0.0057 / 0.0038 voxel; the bounds are stated in docs/meshes.md.
    EXPECT_LT(maxErr, 0.01);
    EXPECT_LT(rms, 0.005);
}

TEST(MeshSphere, VolumeWithinHalfAPercent)
{
    const lskit::Mesh m = lskit::meshLevelSet(*sphereGrid());
    const double exact = 4.0 / 3.0 * M_PI * kR * kR * kR;
    const double rel = lskit::enclosedVolume(m) / exact - 1;
    std::printf("sphere R/64: volume relative error %.4g\n", rel);
    EXPECT_LT(std::abs(rel), 0.005);
}

TEST(MeshSphere, NormalsAreTheAnalyticNormals)
{
    const lskit::Mesh m = lskit::meshLevelSet(*sphereGrid());
    ASSERT_EQ(m.normals.size(), m.points.size());
    double maxAngle = 0, maxLenErr = 0;
    for (std::size_t i = 0; i < m.points.size(); ++i) {
        maxAngle = std::max(maxAngle, angleDeg(V(m.normals[i]), V(m.points[i]) - kCentre));
        maxLenErr = std::max(maxLenErr, std::abs(double(glm::length(m.normals[i])) - 1));
    }
    std::printf("sphere R/64: max angle to the analytic normal %.4g degrees\n", maxAngle);
    EXPECT_LT(maxAngle, 0.01); // measured 0.0029 degrees
    EXPECT_LT(maxLenErr, 1e-6);
}

TEST(MeshSphere, TrianglesKeepTheSurface)
{
    lskit::MeshSettings s;
    s.triangles = true;
    const lskit::Mesh q = lskit::meshLevelSet(*sphereGrid());
    const lskit::Mesh t = lskit::meshLevelSet(*sphereGrid(), s);
    EXPECT_TRUE(t.quads.empty());
    EXPECT_EQ(t.triangles.size(), 2 * q.quads.size());
    EXPECT_EQ(t.points.size(), q.points.size());
    EXPECT_TRUE(lskit::checkClosedManifold(t).ok());
    EXPECT_NEAR(lskit::enclosedVolume(t), lskit::enclosedVolume(q), 1e-12 * lskit::enclosedVolume(q));
}

TEST(MeshSphere, AdaptiveMeshIsClosedWithFewerFaces)
{
    lskit::MeshSettings s;
    s.adaptivity = 0.5;
    const lskit::Mesh a = lskit::meshLevelSet(*sphereGrid(), s);
    const lskit::Mesh u = lskit::meshLevelSet(*sphereGrid());
    EXPECT_LT(a.faceCount(), u.faceCount() / 4);
    const auto r = lskit::checkClosedManifold(a);
    EXPECT_TRUE(r.ok()) << r.boundaryEdges << " boundary, " << r.nonManifoldEdges << " non-manifold, "
                        << r.misorientedEdges << " misoriented, " << r.degenerateFaces << " degenerate";
    const double exact = 4.0 / 3.0 * M_PI;
    const double rel = lskit::enclosedVolume(a) / exact - 1;
    std::printf("sphere R/64, adaptivity 0.5: %zu faces, volume relative error %.4g\n", a.faceCount(), rel);
    EXPECT_LT(std::abs(rel), 0.02);
}

TEST(MeshSphere, IsovalueMeshesTheOffsetSurface)
{
    lskit::MeshSettings s;
    s.isovalue = 0.5 * kH * 3; // inside the band of 3 voxels
    const lskit::Mesh m = lskit::meshLevelSet(*sphereGrid(), s);
    double maxErr = 0;
    for (const auto& p : m.points)
        maxErr = std::max(maxErr, std::abs((V(p) - kCentre).length() - (kR + s.isovalue)) / kH);
    EXPECT_LT(maxErr, 0.02);
    EXPECT_GT(lskit::enclosedVolume(m), 0);
}

TEST(MeshSphere, BadSettingsAndEmptyGrids)
{
    lskit::MeshSettings s;
    s.adaptivity = 1.5;
    EXPECT_THROW(lskit::meshLevelSet(*sphereGrid(), s), lskit::InputError);
    s.adaptivity = 0;
    s.isovalue = std::nan("");
    EXPECT_THROW(lskit::meshLevelSet(*sphereGrid(), s), lskit::InputError);
    const auto empty = openvdb::FloatGrid::create(0.1f);
    const lskit::Mesh m = lskit::meshLevelSet(*empty);
    EXPECT_TRUE(m.points.empty());
    EXPECT_EQ(m.faceCount(), 0u);
    s.isovalue = 0;
    s.interrupted = [] { return true; };
    EXPECT_THROW(lskit::meshLevelSet(*sphereGrid(), s), lskit::Interrupted);
}

// -------------------------------------------------------------------------------------------------
// Ellipsoid (exact distance from Quadric::signedDistance).

TEST(MeshEllipsoid, ClosedOnTheSurfaceRightVolumeAndNormals)
{
    const lskit::Quadric q = ellipsoidQuadric();
    const lskit::Mesh m = lskit::meshLevelSet(*ellipsoidGrid());
    const auto r = lskit::checkClosedManifold(m);
    EXPECT_TRUE(r.ok()) << r.boundaryEdges << " boundary, " << r.nonManifoldEdges << " non-manifold, "
                        << r.misorientedEdges << " misoriented";
    double maxErr = 0, sum2 = 0, maxAngle = 0;
    for (std::size_t i = 0; i < m.points.size(); ++i) {
        const glm::dvec3 p(m.points[i][0], m.points[i][1], m.points[i][2]);
        const double e = std::abs(q.signedDistance(p)) / kEh;
        maxErr = std::max(maxErr, e);
        sum2 += e * e;
        const glm::dvec3 n = q.normal(p);
        maxAngle = std::max(maxAngle, angleDeg(V(m.normals[i]), openvdb::Vec3d(n.x, n.y, n.z)));
    }
    const double rms = std::sqrt(sum2 / double(m.points.size()));
    const double exact = 4.0 / 3.0 * M_PI * kEa * kEb * kEc;
    const double rel = lskit::enclosedVolume(m) / exact - 1;
    std::printf("ellipsoid c/64: vertex distance max %.4g voxel, rms %.4g voxel; volume error %.4g; normal angle max %.4g deg\n",
                maxErr, rms, rel, maxAngle);
    // Measured 0.0091 / 0.0029 voxel, volume −0.015 %, 0.0087 degrees (docs/meshes.md).
    EXPECT_LT(maxErr, 0.015);
    EXPECT_LT(rms, 0.005);
    EXPECT_LT(std::abs(rel), 0.005);
    EXPECT_LT(maxAngle, 0.02);
}

// -------------------------------------------------------------------------------------------------
// CSG scene from data/scenes.

TEST(MeshCsg, ClassicCsgIsClosedManifoldAndOutward)
{
    openvdb::initialize();
    const lskit::Scene scene = lskit::loadScene(lskit_test::sourcePath("data/scenes/classic_csg.json").string());
    const auto grid = lskit::buildScene(scene);
    const lskit::Mesh m = lskit::meshLevelSet(*grid);
    const auto r = lskit::checkClosedManifold(m);
    EXPECT_TRUE(r.ok()) << r.boundaryEdges << " boundary, " << r.nonManifoldEdges << " non-manifold, "
                        << r.misorientedEdges << " misoriented, " << r.degenerateFaces << " degenerate";
    const double v = lskit::enclosedVolume(m);
    EXPECT_GT(v, 0);
    // Bounded by the pieces: less than the sphere ∩ cube, more than that minus three full cylinders.
    EXPECT_LT(v, 1.5 * 1.5 * 1.5);
    EXPECT_GT(v, 4.0 / 3.0 * M_PI * 0.6 * 0.6 * 0.6);
}

// -------------------------------------------------------------------------------------------------
// Attributes and colours.

TEST(MeshAttributes, SamplingIsTrilinearAndExactForLinearFields)
{
    const lskit::Mesh base = lskit::meshLevelSet(*sphereGrid());
    // A grid whose value is 2x − y + 0.5 (world) densely around the sphere.
    auto lin = openvdb::FloatGrid::create(0.0f);
    lin->setTransform(sphereGrid()->transform().copy());
    {
        auto acc = lin->getAccessor();
        for (auto it = sphereGrid()->cbeginValueOn(); it; ++it) {
            const openvdb::Coord c = it.getCoord();
            const openvdb::Vec3d w = lin->indexToWorld(c);
            acc.setValue(c, float(2 * w[0] - w[1] + 0.5));
        }
    }
    lskit::Mesh m = base;
    const auto& a = lskit::sampleAttribute(m, *lin, "lin");
    ASSERT_EQ(a.values.size(), m.points.size());
    double maxErr = 0;
    for (std::size_t i = 0; i < m.points.size(); ++i)
        maxErr = std::max(maxErr, std::abs(a.values[i] - (2.0 * m.points[i][0] - m.points[i][1] + 0.5)));
    EXPECT_LT(maxErr, 2e-5);
    // The level set itself is ~0 at its own vertices.
    const auto& phi = lskit::sampleAttribute(m, *sphereGrid(), "phi");
    for (float v : phi.values) ASSERT_LT(std::abs(v), 0.02 * kH);
    // Same name replaces.
    lskit::sampleAttribute(m, *lin, "phi");
    EXPECT_EQ(m.attributes.size(), 2u);
    EXPECT_EQ(m.attribute("phi")->values, m.attribute("lin")->values);
    EXPECT_EQ(m.attribute("nope"), nullptr);
}

TEST(MeshAttributes, MeanCurvatureOfTheSphereAndColours)
{
    lskit::Mesh m = lskit::meshLevelSet(*sphereGrid());
    const auto H = openvdb::tools::meanCurvature(*sphereGrid());
    const auto& a = lskit::sampleAttribute(m, *H, "mean_curvature");
    double maxErr = 0;
    for (float v : a.values) maxErr = std::max(maxErr, std::abs(v - 1.0 / kR));
    EXPECT_LT(maxErr, 0.05);
    const auto range = lskit::robustRange(std::vector<double>(a.values.begin(), a.values.end()));
    lskit::colorize(m, a.values, lskit::Colormap::Viridis, range);
    ASSERT_EQ(m.colors.size(), m.points.size());
    for (std::size_t i = 0; i < m.points.size(); i += 997)
        EXPECT_EQ(m.colors[i], lskit::mapValue(lskit::Colormap::Viridis, a.values[i], range[0], range[1]));
    EXPECT_THROW(lskit::colorize(m, std::vector<float>(3), lskit::Colormap::Hsv, range), lskit::InputError);
}

TEST(MeshNormals, LevelSetNormalAndGradient)
{
    const openvdb::Vec3d p = kCentre + openvdb::Vec3d(0.3, -0.5, 0.81).unitSafe() * kR;
    const glm::vec3 n = lskit::levelSetNormal(*sphereGrid(), lskit::toGlm(p));
    EXPECT_LT(angleDeg(V(n), p - kCentre), 0.05);
    const glm::vec3 g = lskit::levelSetGradient(*sphereGrid(), lskit::toGlm(p));
    EXPECT_NEAR(glm::length(g), 1.0, 1e-3); // a distance field
}

// -------------------------------------------------------------------------------------------------
// Glyphs.

TEST(Glyphs, OneArrowIsAClosedOutwardSolidOfTheRightLength)
{
    lskit::GlyphSettings s;
    s.length = 0.5;
    const std::vector<lskit::GlyphSample> one = {{glm::dvec3(1, 2, 3), glm::dvec3(0, 0, 2)},
                                                 {glm::dvec3(0, 0, 0), glm::dvec3(1, 1, 1)},
                                                 {glm::dvec3(5, 5, 5), glm::dvec3(0, 0, 0)}}; // zero: skipped
    const lskit::Mesh m = lskit::arrowMesh(one, s);
    ASSERT_EQ(m.points.size(), 2u * 19);
    EXPECT_EQ(m.faceCount(), 2u * 22);
    EXPECT_TRUE(lskit::checkClosedManifold(m).ok());
    EXPECT_GT(lskit::enclosedVolume(m), 0);
    EXPECT_EQ(m.colors.size(), m.points.size());
    // Apex at position + length·v (|v| = 2 → 1 long).
    EXPECT_LT((V(m.points[18]) - openvdb::Vec3d(1, 2, 4)).length(), 1e-6);
    const double l2 = 0.5 * std::sqrt(3.0);
    EXPECT_LT((V(m.points[37]) - openvdb::Vec3d(1, 1, 1).unitSafe() * l2).length(), 1e-6);
    s.length = 0;
    EXPECT_THROW(lskit::arrowMesh(one, s), lskit::InputError);
}

TEST(Glyphs, SphereArrowsStartOnTheSurfaceAndPointOutward)
{
    lskit::GlyphSettings s;
    s.spacing = 8;
    const auto samples = lskit::surfaceSamples(*sphereGrid(), s.spacing);
    // About one per 8×8 patch of surface voxels.
    const double expected = 4 * M_PI * (kR / kH) * (kR / kH) / 64;
    EXPECT_GT(double(samples.size()), 0.7 * expected);
    EXPECT_LT(double(samples.size()), 2.5 * expected);
    for (const auto& g : samples) ASSERT_LT(std::abs((V(g.position) - kCentre).length() - kR), 1e-2 * kH);
    // Deterministic.
    const auto again = lskit::surfaceSamples(*sphereGrid(), s.spacing);
    ASSERT_EQ(again.size(), samples.size());
    for (std::size_t i = 0; i < samples.size(); ++i) ASSERT_EQ(again[i].position, samples[i].position);

    // From φ's own gradient, and from an OpenVDB gradient grid: the same directions, radial.
    const lskit::Mesh a = lskit::makeGlyphs(*sphereGrid(), nullptr, s);
    const auto grad = openvdb::tools::gradient(*sphereGrid());
    const lskit::Mesh b = lskit::makeGlyphs(*sphereGrid(), grad.get(), s);
    ASSERT_EQ(a.points.size(), samples.size() * 19);
    ASSERT_EQ(b.points.size(), a.points.size());
    EXPECT_TRUE(lskit::checkClosedManifold(a).ok());
    double maxAngle = 0, maxDiff = 0;
    for (std::size_t k = 0; k < samples.size(); ++k) {
        const openvdb::Vec3d apex = V(a.points[19 * k + 18]);
        const openvdb::Vec3d dir = apex - V(samples[k].position);
        maxAngle = std::max(maxAngle, angleDeg(dir, V(samples[k].position) - kCentre));
        EXPECT_NEAR(dir.length(), 0.8 * 8 * kH, 1e-3 * 8 * kH);
        maxDiff = std::max(maxDiff, (V(b.points[19 * k + 18]) - apex).length());
    }
    EXPECT_LT(maxAngle, 0.1);
    EXPECT_LT(maxDiff, 1e-3 * kH);
    EXPECT_THROW(lskit::surfaceSamples(*sphereGrid(), 0.5), lskit::InputError);
}

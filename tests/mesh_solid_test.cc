// SPDX-License-Identifier: Apache-2.0
// Meshes as scene shapes: {"type": "mesh", "file": ...} through meshToLevelSet — round trip of an
// lskit mesh of the sphere, exact transforms, CSG and smooth blends with meshes, and the errors.
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/quadric.h"
#include "lskit/scene.h"

#include "test_util.h"

#include <gtest/gtest.h>
#include <openvdb/tools/LevelSetUtil.h>

#include <cmath>
#include <iostream>

namespace {

using lskit_test::TempDir;
using lskit_test::writeFile;

constexpr double kH = 1.0 / 48; // voxel size of the round-trip tests (radius 1: R/48)

/// An lskit mesh of the unit sphere written to dir/sphere.<ext>; returns the file name.
std::string writeSphereMesh(const TempDir& dir, const std::string& ext, double h = kH)
{
    const lskit::Scene s = lskit::parseScene(
        R"({"lskit": 1, "voxel_size": )" + std::to_string(h) +
        R"(, "shape": {"type": "sphere", "radius": 1}})");
    const openvdb::FloatGrid::Ptr g = lskit::buildScene(s);
    lskit::Mesh m = lskit::meshLevelSet(*g);
    lskit::writeMesh((dir / ("sphere." + ext)).string(), m);
    return "sphere." + ext;
}

/// Largest |φ − d| over the active voxels within `within` voxels of the surface, in voxels,
/// against an analytic signed distance d.
template<class Distance>
double maxErrorNearSurface(const openvdb::FloatGrid& g, Distance d, double within)
{
    const double h = g.voxelSize()[0];
    double worst = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        if (std::abs(*it) > within * h) continue;
        const openvdb::Vec3d w = g.transform().indexToWorld(it.getCoord());
        worst = std::max(worst, std::abs(double(*it) - d(glm::dvec3(w.x(), w.y(), w.z()))) / h);
    }
    return worst;
}

lskit::Scene meshScene(const TempDir& dir, const std::string& shapeJson, double h = kH)
{
    const std::string path = (dir / "scene.json").string();
    writeFile(path, R"({"lskit": 1, "voxel_size": )" + std::to_string(h) + R"(, "shape": )" + shapeJson + "}");
    return lskit::loadScene(path, [](const std::string& p) { return lskit::readMesh(p); });
}

} // namespace

TEST(MeshSolid, SphereRoundTripIsWithinThreeHundredthsOfAVoxel)
{
    // The faceted sphere deviates from the true one by the chord sag of its faces (≈ h²/8R, a
    // hundredth of a voxel here) plus the vertex placement error of the mesher. Measured 0.013
    // voxel (OBJ, PLY) and 0.012 (STL); the bound is 0.03.
    TempDir dir;
    for (const std::string ext : {"obj", "ply", "stl"}) {
        const std::string file = writeSphereMesh(dir, ext);
        const lskit::Scene s = meshScene(dir, R"({"type": "mesh", "file": ")" + file + R"("})");
        const openvdb::FloatGrid::Ptr g = lskit::buildScene(s);
        EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET);
        EXPECT_GT(g->activeVoxelCount(), 100000u);
        const double err = maxErrorNearSurface(*g, [](const glm::dvec3& p) { return glm::length(p) - 1; }, 1.0);
        EXPECT_LT(err, 0.03) << ext;
        std::cout << "  " << ext << " round trip: max |phi - d| = " << err << " voxel\n";
        // Inside is negative, far outside positive.
        const openvdb::FloatGrid::ConstAccessor acc = g->getConstAccessor();
        EXPECT_LT(acc.getValue(openvdb::Coord(0, 0, 0)), 0.f);
        EXPECT_GT(acc.getValue(openvdb::Coord(100, 0, 0)), 0.f);
    }
}

TEST(MeshSolid, NonUniformScaleIsExact)
{
    // Scaling the mesh's vertices is exact, so the result is the level set of the scaled
    // faceted sphere: an ellipsoid with radii (1.5, 1, 0.75), up to the facets' sag.
    TempDir dir;
    const std::string file = writeSphereMesh(dir, "ply");
    const lskit::Scene s = meshScene(
        dir, R"({"type": "mesh", "file": ")" + file + R"(", "transform": {"scale": [1.5, 1, 0.75]}})");
    EXPECT_FALSE(s.shape.needsRedistance());
    const openvdb::FloatGrid::Ptr g = lskit::buildScene(s);
    const lskit::Quadric q = lskit::Quadric::ellipsoid(1.5, 1, 0.75);
    EXPECT_LT(maxErrorNearSurface(*g, [&](const glm::dvec3& p) { return q.signedDistance(p); }, 1.0), 0.15);
}

TEST(MeshSolid, MirroredMeshKeepsItsInside)
{
    TempDir dir;
    const std::string file = writeSphereMesh(dir, "obj");
    const lskit::Scene s = meshScene(
        dir, R"({"type": "mesh", "file": ")" + file +
                 R"(", "transform": {"matrix": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}})");
    const openvdb::FloatGrid::Ptr g = lskit::buildScene(s);
    EXPECT_LT(g->getConstAccessor().getValue(openvdb::Coord(0, 0, 0)), 0.f);
    EXPECT_LT(maxErrorNearSurface(*g, [](const glm::dvec3& p) { return glm::length(p) - 1; }, 1.0), 0.1);
}

TEST(MeshSolid, TakesPartInCsg)
{
    // mesh sphere − analytic sphere of radius 0.5 at the centre: a shell; a voxel at radius 0.75
    // is inside the solid (negative), the centre is outside (positive).
    TempDir dir;
    const std::string file = writeSphereMesh(dir, "obj");
    const lskit::Scene s = meshScene(dir, R"({"type": "difference", "children": [
        {"type": "mesh", "file": ")" + file + R"("}, {"type": "sphere", "radius": 0.5}]})");
    const openvdb::FloatGrid::Ptr g = lskit::buildScene(s);
    const openvdb::FloatGrid::ConstAccessor acc = g->getConstAccessor();
    EXPECT_GT(acc.getValue(openvdb::Coord(0, 0, 0)), 0.f);
    EXPECT_LT(acc.getValue(openvdb::Coord(int(0.75 / kH), 0, 0)), 0.f);
    const double err = maxErrorNearSurface(
        *g, [](const glm::dvec3& p) { return std::max(glm::length(p) - 1, 0.5 - glm::length(p)); }, 1.0);
    EXPECT_LT(err, 0.1);
}

TEST(MeshSolid, SmoothBlendUsesTheSampledDistance)
{
    // A smooth union of the mesh sphere with a far analytic sphere: away from the blend region
    // the result is the mesh sphere's distance.
    TempDir dir;
    const double h = 1.0 / 24; // redistancing a smooth blend is the slow path: keep it small
    const std::string file = writeSphereMesh(dir, "ply", h);
    const lskit::Scene s = meshScene(dir, R"({"type": "union", "blend": 0.1, "children": [
        {"type": "mesh", "file": ")" + file + R"("}, {"type": "sphere", "radius": 0.3, "center": [2, 0, 0]}]})", h);
    const openvdb::FloatGrid::Ptr g = lskit::buildScene(s);
    double worst = 0;
    for (auto it = g->cbeginValueOn(); it; ++it) {
        const openvdb::Vec3d w = g->transform().indexToWorld(it.getCoord());
        if (w.x() > 0.5 || std::abs(*it) > h) continue;
        worst = std::max(worst, std::abs(double(*it) - (w.length() - 1)) / h);
    }
    EXPECT_LT(worst, 0.1);
}

TEST(MeshSolid, Errors)
{
    TempDir dir;
    auto expectError = [&](const std::string& shape, const std::string& pointer, const std::string& words) {
        try {
            meshScene(dir, shape);
            ADD_FAILURE() << "no error for " << shape;
        } catch (const lskit::SceneError& e) {
            EXPECT_EQ(e.pointer(), pointer) << e.what();
            EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
        }
    };
    expectError(R"({"type": "mesh"})", "/shape", "missing required key \"file\"");
    expectError(R"({"type": "mesh", "file": 3})", "/shape/file", "non-empty string");
    expectError(R"({"type": "mesh", "file": "none.obj"})", "/shape/file", "none.obj");
    writeFile(dir / "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    expectError(R"({"type": "mesh", "file": "bad.obj"})", "/shape/file", "bad.obj:4");
    // One triangle: open.
    writeFile(dir / "open.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    expectError(R"({"type": "mesh", "file": "open.obj"})", "/shape", "is not closed: 3 boundary edge(s)");
    expectError(R"({"type": "mesh", "file": "open.obj", "unsigned": 1})", "/shape/unsigned", "true or false");
    expectError(R"({"type": "mesh", "file": "open.obj", "colour": 1})", "/shape/colour", "unknown key");
    // ...but accepted as an unsigned shell.
    EXPECT_NO_THROW(meshScene(dir, R"({"type": "mesh", "file": "open.obj", "unsigned": true})"));
}

// lskit::core reads no mesh files: the reader is injected. Without one a mesh node is a SceneError
// at its "file"; with one, it is called with the path resolved against the scene's directory, and
// scenes without mesh nodes never need it.
TEST(MeshSolid, MeshReaderIsInjected)
{
    const std::string text = R"({"lskit": 1, "voxel_size": 0.05, "shape": {"type": "union", "children": [
        {"type": "sphere", "radius": 0.5, "center": [3, 0, 0]}, {"type": "mesh", "file": "part.obj"}]}})";
    try {
        lskit::parseScene(text, "dir/scene.json");
        ADD_FAILURE() << "a mesh node without a mesh reader was accepted";
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(e.pointer(), "/shape/children/1/file") << e.what();
        EXPECT_NE(std::string(e.what()).find("no mesh reader"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("dir/part.obj"), std::string::npos) << e.what();
    }
    // A reader of our own: a closed tetrahedron, whatever the path.
    std::vector<std::string> asked;
    const lskit::MeshReader tetrahedron = [&](const std::string& path) {
        asked.push_back(path);
        lskit::Mesh m;
        m.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
        m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
        return m;
    };
    const lskit::Scene s = lskit::parseScene(text, "dir/scene.json", tetrahedron);
    EXPECT_EQ(asked, std::vector<std::string>{"dir/part.obj"});
    EXPECT_EQ(s.shape.children.size(), 2u);
    // A reader error keeps its message and gains the node's pointer.
    const lskit::MeshReader failing = [](const std::string& path) -> lskit::Mesh {
        throw lskit::InputFileError(path, "cannot open it");
    };
    try {
        lskit::parseScene(text, "dir/scene.json", failing);
        ADD_FAILURE() << "a failing mesh reader was not reported";
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(e.pointer(), "/shape/children/1/file") << e.what();
        EXPECT_NE(std::string(e.what()).find("cannot open it"), std::string::npos) << e.what();
    }
    // No mesh node: no reader needed.
    EXPECT_NO_THROW(lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.05, "shape": {"type": "sphere", "radius": 1}})"));
}

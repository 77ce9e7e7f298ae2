// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/level_set_ops.h and the scene nodes offset, shell, open, close, smooth: every
// operation against its closed-form answer, with the tolerance stated at each check, and the
// error paths.
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/estimate.h"
#include "lskit/level_set_ops.h"
#include "lskit/level_set_ops_accuracy.h"
#include "lskit/rasterize.h"
#include "lskit/scene.h"

#include <openvdb/tools/Diagnostics.h>
#include <openvdb/tools/Filter.h>

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <functional>
#include <string>

namespace {

using Fn = std::function<double(const glm::dvec3&)>;

glm::dvec3 world(const openvdb::FloatGrid& g, const openvdb::Coord& c)
{
    const openvdb::Vec3d w = g.transform().indexToWorld(c);
    return {w.x(), w.y(), w.z()};
}

struct Compare {
    double maxErr = 0;          ///< largest |grid − exact| over the active voxels, voxels
    std::size_t checked = 0;    ///< voxels compared
    std::size_t wrongSet = 0;   ///< voxels active where |exact| > bg + 1e-3 voxel, or inactive where |exact| < bg − 1e-3 voxel (in the box)
};

/// Compares the active values of `g` with `exact` (world units), where `where` holds (all voxels
/// when empty), and checks the active set in the box `box` (index space).
Compare compare(const openvdb::FloatGrid& g, const Fn& exact, const openvdb::CoordBBox& box,
                const std::function<bool(const glm::dvec3&)>& where = {})
{
    Compare r;
    const double vs = g.voxelSize()[0], bg = g.background();
    auto acc = g.getConstAccessor();
    for (auto it = box.begin(); it; ++it) {
        const glm::dvec3 p = world(g, *it);
        const double e = exact(p);
        const bool on = acc.isValueOn(*it);
        if (on && std::abs(e) > bg + 1e-3 * vs) ++r.wrongSet;
        if (!on && std::abs(e) < bg - 1e-3 * vs) ++r.wrongSet;
        if (!on) {
            if ((acc.getValue(*it) < 0) != (e < 0) && std::abs(e) > vs) ++r.wrongSet; // sign of the background
            continue;
        }
        if (where && !where(p)) continue;
        r.maxErr = std::max(r.maxErr, std::abs(acc.getValue(*it) - e) / vs);
        ++r.checked;
    }
    return r;
}

openvdb::CoordBBox cube(int n) { return openvdb::CoordBBox(openvdb::Coord(-n), openvdb::Coord(n)); }

openvdb::FloatGrid::Ptr sphereGrid(double r, double vs, double hw = 3)
{
    lskit::RasterSettings s;
    s.voxelSize = vs;
    s.halfWidth = hw;
    return lskit::rasterize(lskit::PlacedPrimitive{lskit::Sphere(r), lskit::Affine()}, s);
}

lskit::Scene scene(const std::string& shape, double vs = 0.02)
{
    return lskit::parseScene(R"({"lskit": 1, "voxel_size": )" + std::to_string(vs) + R"(, "shape": )" + shape + "}",
                             "ops.json");
}

// ---- grid operations (lskit filter's library calls) ----------------------------------------

// The issue's target: the r = 0.5 sphere offset by 0.1 is within 0.01 voxel of the exact r = 0.6
// sphere over the whole new band, which lies entirely outside the input's band. Run at voxel
// 0.02 here (the same 5 voxels of offset per ... the CLI test and the benchmark use 0.01).
TEST(LevelSetOps, OffsetOfGridSphereExtendsTheBandExactly)
{
    const auto g = sphereGrid(0.5, 0.02);
    const auto out = lskit::offsetLevelSet(*g, 0.1);
    const Compare c = compare(*out, [](const glm::dvec3& p) { return glm::length(p) - 0.6; }, cube(40));
    EXPECT_GT(c.checked, 10000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
    EXPECT_EQ(openvdb::tools::checkLevelSet(*out, 8), "");
    EXPECT_FLOAT_EQ(out->background(), lskit::bandBackground(0.02, 3));
}

TEST(LevelSetOps, ErosionOfGridSphereIsTheSmallerSphere)
{
    const auto g = sphereGrid(0.5, 0.02);
    const auto out = lskit::offsetLevelSet(*g, -0.15);
    const Compare c = compare(*out, [](const glm::dvec3& p) { return glm::length(p) - 0.35; }, cube(30));
    EXPECT_GT(c.checked, 5000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
}

// The issue's sphere (r = 0.5 at voxel 0.01) eroded by 10 voxels: the band is extended 14 voxels
// inward, where the fronts carried from different parts of the surface meet. Carried in neighbour
// steps (a 26-neighbour front is a cube, √3 voxels a layer along the diagonals), the voxels near
// the axes were reached first from the diagonals and kept a far foot: holes in the extended band
// and 0.146 voxel of error. Within 0.01 voxel over the whole new band, no voxel missing.
TEST(LevelSetOps, DeepErosionOfGridSphereIsExactNearTheAxes)
{
    const auto g = sphereGrid(0.5, 0.01);
    const auto out = lskit::offsetLevelSet(*g, -0.1);
    const Compare c = compare(*out, [](const glm::dvec3& p) { return glm::length(p) - 0.4; }, cube(45));
    EXPECT_GT(c.checked, 100000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
}

// The signed distance of the union of the balls of radius R at x = ∓h (h < R): outside the
// nearer ball's; inside the distance to the exposed part of either sphere, which near the
// crease circle (radius √(R² − h²) in the plane x = 0) is the distance to that circle.
double unionOfBalls(const glm::dvec3& p, double h, double R)
{
    const glm::dvec3 c[2] = {{-h, 0, 0}, {h, 0, 0}};
    const double outside = std::min(glm::length(p - c[0]), glm::length(p - c[1])) - R;
    if (outside >= 0) return outside;
    const double circle = std::hypot(p.x, std::hypot(p.y, p.z) - std::sqrt(R * R - h * h));
    double best = 1e9;
    for (int i = 0; i < 2; ++i) {
        const glm::dvec3 foot = c[i] + R * glm::normalize(p - c[i]);
        best = std::min(best, glm::length(foot - c[1 - i]) >= R ? std::abs(R - glm::length(p - c[i])) : circle);
    }
    return -best;
}

// A grid offset where the fronts from two parts of the surface meet: the dilation by 5 voxels of
// the union of two overlapping balls is the union of the bigger balls, whose surface has a
// concave crease circle. The input's crease, rounded by the grid's interpolant, focuses the rays
// of the scattered feet within the offset: the offset takes the layered, projecting path. The
// band is whole and within 0.01 voxel of the sharp union's distance everywhere but within two
// voxels of the crease plane, where it is the distance to the interpolant's rounded crease (0.063
// voxel off the sharp one, by either path): within 0.1 voxel there.
TEST(LevelSetOps, DilationOfGridUnionIsExactAwayFromTheRoundedCrease)
{
    const auto g = lskit::buildScene(scene(R"({"type": "union", "children": [
        {"type": "sphere", "radius": 0.25, "center": [-0.15, 0, 0]}, {"type": "sphere", "radius": 0.25, "center": [0.15, 0, 0]}]})"));
    const auto out = lskit::offsetLevelSet(*g, 0.1);
    const auto exact = [](const glm::dvec3& p) { return unionOfBalls(p, 0.15, 0.35); };
    const openvdb::CoordBBox box(openvdb::Coord(-28, -21, -21), openvdb::Coord(28, 21, 21));
    const Compare c = compare(*out, exact, box, [](const glm::dvec3& p) { return std::abs(p.x) > 0.05; });
    EXPECT_GT(c.checked, 10000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
    const Compare cc = compare(*out, exact, box, [](const glm::dvec3& p) { return std::abs(p.x) < 0.05; });
    EXPECT_GT(cc.checked, 1000u);
    EXPECT_LT(cc.maxErr, 0.1) << "voxels near the crease";
}

// Two spheres (r 0.3) 3 voxels apart dilated by 3 voxels: the union of the balls of radius 0.36,
// whose crease circle (radius √(0.36² − 0.33²) = 7.19 voxels in the plane x = 0) is the nearest
// surface of the voxels near the midpoint. There the interpolant's gradient vanishes (the plane
// of symmetry) and its projection fails; the dilation kept the lower bound D − d there (−1.5
// voxels at the midpoint, exact −7.19: 4.7–5.7 voxels off within a voxel of the plane, 191
// voxels wrongly in or out of the band) and the closing by 3 voxels left the gap open. Within
// 0.01 voxel of the exact distance beyond 3.5 voxels of the crease plane; within 0.15 voxel
// nearer (0.135 measured at 1–3 voxels off the plane, on the plane 3e-4: the interpolant rounds
// the ridge of the distance at x = 0, whose sides meet at a sharper angle than in the test above,
// so the projected voxels near the crease are nearer to its rounded level; 0.123 at 3 voxels
// before the fix too). The closing has the midpoint 4.19 voxels inside.
TEST(LevelSetOps, DilationBetweenTwoSpheresIsExactOnTheirPlaneOfSymmetry)
{
    const auto g = lskit::buildScene(scene(R"({"type": "union", "children": [
        {"type": "sphere", "radius": 0.3, "center": [-0.33, 0, 0]}, {"type": "sphere", "radius": 0.3, "center": [0.33, 0, 0]}]})"));
    const auto out = lskit::offsetLevelSet(*g, 0.06);
    const auto exact = [](const glm::dvec3& p) { return unionOfBalls(p, 0.33, 0.36); };
    const openvdb::CoordBBox box(openvdb::Coord(-38, -21, -21), openvdb::Coord(38, 21, 21));
    const Compare c = compare(*out, exact, box, [](const glm::dvec3& p) { return std::abs(p.x) > 0.07; });
    EXPECT_GT(c.checked, 10000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
    const Compare cc = compare(*out, exact, box, [](const glm::dvec3& p) { return std::abs(p.x) < 0.07; });
    EXPECT_GT(cc.checked, 1000u);
    EXPECT_LT(cc.maxErr, 0.15) << "voxels near the plane of symmetry";
    EXPECT_FLOAT_EQ(out->tree().getValue(openvdb::Coord(0)), -out->background()) << "the midpoint, 7.19 voxels inside";
    // The closing: on the plane x = 0 within 4.19 voxels of the axis, 3 voxels less deep than in
    // the dilation (the erosion's exact side); the midpoint 4.19 voxels inside, beyond the band.
    const auto closed = lskit::closeLevelSet(*g, 0.06);
    const double circle = std::sqrt(0.36 * 0.36 - 0.33 * 0.33);
    auto acc = closed->getConstAccessor();
    EXPECT_LT(acc.getValue(openvdb::Coord(0)), 0.f) << "the gap is not filled";
    for (int j = 2; j <= 4; ++j)
        EXPECT_NEAR(acc.getValue(openvdb::Coord(0, j, 0)) / 0.02, (j * 0.02 - circle + 0.06) / 0.02, 0.1) << "(0, " << j << ", 0), voxels";
}

// A dilation far across a gap: two spheres (r 0.7, 35 voxels) 6 voxels apart dilated by 10
// voxels, so that the rays of the feet facing the gap run 4 voxels into the other sphere. There
// the scattered model gives up (a voxel inside the other sphere has no seed of its own side:
// scatterDistances() sets model.failed, checked by hand) and the layered extension with its
// projections answers. The result is the union of the balls of radius 0.9, with a crease circle of
// radius 20 voxels in x = 0: within 0.01 voxel of it away from the crease plane. (The ball test
// that lets the scattered model take D − d, ballClear(), is what
// DilationBetweenTwoSpheresIsExactOnTheirPlaneOfSymmetry and
// OpeningAndClosingSeeTheOtherPartsOfTheSurface fail without: both fail with it forced true;
// this one does not reach it.)
TEST(LevelSetOps, DilationFarAcrossAGapSeesTheOtherPart)
{
    const auto g = lskit::buildScene(scene(R"({"type": "union", "children": [
        {"type": "sphere", "radius": 0.7, "center": [-0.76, 0, 0]}, {"type": "sphere", "radius": 0.7, "center": [0.76, 0, 0]}]})"));
    const auto out = lskit::offsetLevelSet(*g, 0.2);
    const auto exact = [](const glm::dvec3& p) { return unionOfBalls(p, 0.76, 0.9); };
    // The right sphere's half (the problem is symmetric) beyond 4 voxels of the crease plane.
    const Compare c = compare(*out, exact, openvdb::CoordBBox(openvdb::Coord(4, -49, -49), openvdb::Coord(87, 49, 49)));
    EXPECT_GT(c.checked, 50000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
    const openvdb::CoordBBox box(openvdb::Coord(-87, -49, -49), openvdb::Coord(87, 49, 49));
    const Compare cc = compare(*out, exact, box, [](const glm::dvec3& p) { return std::abs(p.x) < 0.07; });
    EXPECT_GT(cc.checked, 1000u);
    EXPECT_LT(cc.maxErr, 0.15) << "voxels near the crease plane";
}

// The same defect in the operations that erode: a 20-voxel shell (10 voxels inward) and an
// opening by 10 voxels at voxel 0.02 had holes in their bands (120 and 72 voxels missing).
TEST(LevelSetOps, ThickShellAndDeepOpeningOfGridSphereHaveNoHoles)
{
    const auto g = sphereGrid(0.5, 0.02);
    const auto shell = lskit::shellLevelSet(*g, 0.4);
    const Compare cs =
        compare(*shell, [](const glm::dvec3& p) { return std::abs(glm::length(p) - 0.5) - 0.2; }, cube(40));
    EXPECT_GT(cs.checked, 50000u);
    EXPECT_EQ(cs.wrongSet, 0u) << "shell";
    EXPECT_LT(cs.maxErr, 0.01) << "shell, voxels";
    const auto open = lskit::openLevelSet(*g, 0.2);
    const Compare co = compare(*open, [](const glm::dvec3& p) { return glm::length(p) - 0.5; }, cube(30));
    EXPECT_GT(co.checked, 20000u);
    EXPECT_EQ(co.wrongSet, 0u) << "open";
    EXPECT_LT(co.maxErr, 0.01) << "open, voxels";
}

TEST(LevelSetOps, ErosionThatRemovesEverythingIsAnError)
{
    const auto g = sphereGrid(0.2, 0.02);
    try {
        lskit::offsetLevelSet(*g, -0.25);
        FAIL() << "no error";
    } catch (const lskit::EmptyResult& e) {
        EXPECT_NE(std::string(e.what()).find("removes the whole shape"), std::string::npos) << e.what();
    }
}

TEST(LevelSetOps, ShellOfGridSphereIsTheSphericalWall)
{
    const auto g = sphereGrid(0.5, 0.02);
    const auto out = lskit::shellLevelSet(*g, 0.1);
    const Compare c =
        compare(*out, [](const glm::dvec3& p) { return std::abs(glm::length(p) - 0.5) - 0.05; }, cube(35));
    EXPECT_GT(c.checked, 10000u);
    EXPECT_EQ(c.wrongSet, 0u);
    // The wall's two faces are 5 voxels apart: voxels in the middle of the wall (exact value
    // −2.5 voxels) are in the band, where the exact distance has a kink; they are compared too.
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
}

TEST(LevelSetOps, OpeningAndClosingLeaveASphereUnchanged)
{
    const auto g = sphereGrid(0.5, 0.02);
    for (bool open : {true, false}) {
        const auto out = open ? lskit::openLevelSet(*g, 0.06) : lskit::closeLevelSet(*g, 0.06);
        const Compare c = compare(*out, [](const glm::dvec3& p) { return glm::length(p) - 0.5; }, cube(30));
        EXPECT_EQ(c.wrongSet, 0u) << open;
        EXPECT_LT(c.maxErr, 0.01) << (open ? "open" : "close") << ", voxels";
    }
}

// An exact grid along whose surface the ball rolls freely is its own opening or closing, and the
// check that decides it must see the other parts of the surface, not only the curvature: a
// hollow sphere's wall (concentric spheres: no creases, curvature × reach below 0.5) of 8 voxels
// opened by 3 is the wall itself, within 0.01 voxel of its exact distance; one of 5 voxels opened by 3
// is removed (nothing is thicker than 6 voxels). Two spheres 10 voxels apart closed by 3 voxels
// are left as they are; 3 voxels apart the ball does not pass between them and the closing is
// not the input (it fills the gap: DilationBetweenTwoSpheresIsExactOnTheirPlaneOfSymmetry).
TEST(LevelSetOps, OpeningAndClosingSeeTheOtherPartsOfTheSurface)
{
    auto wall = [](double inner) {
        return lskit::buildScene(scene(R"({"type": "difference", "children": [{"type": "sphere", "radius": 0.5},
            {"type": "sphere", "radius": )" + std::to_string(inner) + "}]}"));
    };
    {
        const auto g = wall(0.34);
        const auto open = lskit::openLevelSet(*g, 0.06);
        const Compare c = compare(*open, [](const glm::dvec3& p) { return std::max(glm::length(p) - 0.5, 0.34 - glm::length(p)); },
                                  cube(30));
        EXPECT_GT(c.checked, 50000u);
        EXPECT_EQ(c.wrongSet, 0u);
        EXPECT_LT(c.maxErr, 0.01) << "open of the 8-voxel wall, voxels";
    }
    EXPECT_THROW(lskit::openLevelSet(*wall(0.4), 0.06), lskit::EmptyResult) << "the 5-voxel wall";
    auto pair = [](double gap) {
        const std::string x = std::to_string(0.3 + 0.5 * gap);
        return lskit::buildScene(scene(R"({"type": "union", "children": [{"type": "sphere", "radius": 0.3, "center": [-)" + x +
                                       R"(, 0, 0]}, {"type": "sphere", "radius": 0.3, "center": [)" + x + R"(, 0, 0]}]})"));
    };
    {
        const auto g = pair(0.06);
        const auto closed = lskit::closeLevelSet(*g, 0.06);
        std::size_t changed = 0;
        auto acc = g->getConstAccessor();
        for (auto it = closed->cbeginValueOn(); it; ++it)
            if (!acc.isValueOn(it.getCoord()) || std::abs(*it - acc.getValue(it.getCoord())) > 1e-3 * 0.02) ++changed;
        EXPECT_GT(changed, 0u) << "the spheres 3 voxels apart were taken as their own closing";
    }
    {
        const auto g = pair(0.2);
        const auto closed = lskit::closeLevelSet(*g, 0.06);
        const Compare c = compare(*closed, [](const glm::dvec3& p) {
            return std::min(glm::length(p - glm::dvec3(-0.4, 0, 0)), glm::length(p - glm::dvec3(0.4, 0, 0))) - 0.3;
        }, openvdb::CoordBBox(openvdb::Coord(-40, -20, -20), openvdb::Coord(40, 20, 20)));
        EXPECT_GT(c.checked, 20000u);
        EXPECT_EQ(c.wrongSet, 0u);
        EXPECT_LT(c.maxErr, 0.01) << "close of the spheres 10 voxels apart, voxels";
    }
}

// Opening removes what is thinner than 2r: a thin plate (a box 0.06 thick) opened by 0.05 is gone.
TEST(LevelSetOps, OpeningRemovesThinParts)
{
    lskit::RasterSettings s;
    s.voxelSize = 0.02;
    const auto g = lskit::rasterize(lskit::PlacedPrimitive{lskit::Box({0.6, 0.6, 0.06}), lskit::Affine()}, s);
    EXPECT_THROW(lskit::openLevelSet(*g, 0.05), lskit::EmptyResult);
}

// Every filter leaves a valid level set: |∇φ| = 1 within 2 % (central differences) wherever the
// stencil is inside the band, and the surface near the sphere's.
TEST(LevelSetOps, SmoothingIsRenormalized)
{
    const auto g = sphereGrid(0.5, 0.02);
    for (lskit::SmoothFilter f : {lskit::SmoothFilter::Mean, lskit::SmoothFilter::Gaussian, lskit::SmoothFilter::Median,
                                  lskit::SmoothFilter::MeanCurvature, lskit::SmoothFilter::Laplacian}) {
        const auto out = lskit::smoothLevelSet(*g, f, 2, 1);
        const double vs = 0.02, bg = out->background();
        auto acc = out->getConstAccessor();
        double worst = 0, surf = 0;
        std::size_t n = 0;
        for (auto it = out->cbeginValueOn(); it; ++it) {
            const openvdb::Coord c = it.getCoord();
            if (std::abs(*it) > bg - 1.5 * vs) continue;
            const double gx = acc.getValue(c.offsetBy(1, 0, 0)) - acc.getValue(c.offsetBy(-1, 0, 0));
            const double gy = acc.getValue(c.offsetBy(0, 1, 0)) - acc.getValue(c.offsetBy(0, -1, 0));
            const double gz = acc.getValue(c.offsetBy(0, 0, 1)) - acc.getValue(c.offsetBy(0, 0, -1));
            const double gl = std::sqrt(gx * gx + gy * gy + gz * gz) / (2 * vs);
            worst = std::max(worst, std::abs(gl - 1));
            surf = std::max(surf, std::abs(*it - (glm::length(world(*out, c)) - 0.5)) / vs);
            ++n;
        }
        EXPECT_GT(n, 10000u) << lskit::smoothFilterName(f);
        EXPECT_LT(worst, 0.02) << lskit::smoothFilterName(f);
        EXPECT_LT(surf, 0.5) << lskit::smoothFilterName(f) << ": the sphere moved by more than half a voxel";
    }
}

// The median filter is OpenVDB's (tools::Filter::median, what LevelSetFilter::median runs before
// its renormalization) on the same band: the same value, bit for bit, at every voxel farther than
// three voxels from where OpenVDB's median has |∇φ| off 1 by more than the 1 % at which lskit
// projects voxels (and their neighbours, in rounds) onto the filtered surface; on spheres of 25 and 15
// voxels, where the median moves the values (on a plane it leaves a distance as it is).
TEST(LevelSetOps, MedianIsOpenVdbsMedian)
{
    for (const auto& g : {sphereGrid(0.5, 0.02), sphereGrid(0.3, 0.02)}) {
        const auto out = lskit::smoothLevelSet(*g, lskit::SmoothFilter::Median, 1, 1);
        openvdb::FloatGrid::Ptr ref = g->deepCopy();
        openvdb::tools::Filter<openvdb::FloatGrid>(*ref).median(1);
        const double vs = 0.02, bg = out->background();
        auto in = g->getConstAccessor();
        auto r = ref->getConstAccessor();
        auto offOne = [&](const openvdb::Coord& c) {
            if (!(std::abs(r.getValue(c)) < bg - vs)) return false; // where lskit checks the median
            const double gx = r.getValue(c.offsetBy(1, 0, 0)) - r.getValue(c.offsetBy(-1, 0, 0));
            const double gy = r.getValue(c.offsetBy(0, 1, 0)) - r.getValue(c.offsetBy(0, -1, 0));
            const double gz = r.getValue(c.offsetBy(0, 0, 1)) - r.getValue(c.offsetBy(0, 0, -1));
            return std::abs(std::sqrt(gx * gx + gy * gy + gz * gz) / (2 * vs) - 1) > 0.01;
        };
        const int R = 3; // a second round of projection reaches one voxel beyond the first's two
        std::size_t n = 0, compared = 0, differ = 0, moved = 0;
        for (auto it = out->cbeginValueOn(); it; ++it) {
            if (std::abs(*it) > bg - vs) continue;
            ++n;
            const openvdb::Coord c = it.getCoord();
            bool nearOff = false;
            for (int a = -R; a <= R && !nearOff; ++a)
                for (int b = -R; b <= R && !nearOff; ++b)
                    for (int d = -R; d <= R && !nearOff; ++d) nearOff = offOne(c.offsetBy(a, b, d));
            if (nearOff) continue;
            ++compared;
            differ += *it != r.getValue(c);
            moved += r.getValue(c) != in.getValue(c);
        }
        EXPECT_GT(compared, n / 10) << compared << " of " << n;
        EXPECT_GT(moved, 500u) << "the median moved too few values to tell"; // 744 on the smaller sphere
        EXPECT_EQ(differ, 0u) << "of " << compared << " voxels compared with OpenVDB's median";
    }
}

TEST(LevelSetOps, BadArgumentsAreInputErrors)
{
    const auto g = sphereGrid(0.3, 0.05);
    EXPECT_THROW(lskit::offsetLevelSet(*g, std::nan("")), lskit::InputError);
    EXPECT_THROW(lskit::shellLevelSet(*g, -0.1), lskit::InputError);
    EXPECT_THROW(lskit::shellLevelSet(*g, 0), lskit::InputError);
    EXPECT_THROW(lskit::openLevelSet(*g, -0.1), lskit::InputError);
    EXPECT_THROW(lskit::closeLevelSet(*g, INFINITY), lskit::InputError);
    EXPECT_THROW(lskit::smoothLevelSet(*g, lskit::SmoothFilter::Mean, 0), lskit::InputError);
    try {
        lskit::parseSmoothFilter("gausian");
        FAIL();
    } catch (const lskit::InputError& e) {
        EXPECT_NE(std::string(e.what()).find("did you mean \"gaussian\""), std::string::npos) << e.what();
    }
    EXPECT_EQ(lskit::parseSmoothFilter("mean_curvature"), lskit::SmoothFilter::MeanCurvature);
}

// ---- scene nodes ---------------------------------------------------------------------------

double roundedBox(const glm::dvec3& p, const glm::dvec3& half, double r)
{
    const glm::dvec3 q = glm::abs(p) - half;
    return glm::length(glm::max(q, 0.0)) + std::min(std::max({q.x, q.y, q.z}), 0.0) - r;
}

// The offset of a box is the rounded box, exactly (within 1e-3 voxel, as the primitives), inside
// and outside; the erosion of a box is the smaller sharp box.
TEST(LevelSetOpNodes, OffsetOfBoxIsTheRoundedBox)
{
    const lskit::Scene s =
        scene(R"({"type": "offset", "distance": 0.1, "child": {"type": "box", "size": [0.6, 0.4, 0.3]}})");
    const auto g = lskit::buildScene(s);
    const Compare c = compare(*g, [](const glm::dvec3& p) { return roundedBox(p, {0.3, 0.2, 0.15}, 0.1); }, cube(25));
    EXPECT_GT(c.checked, 5000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 1e-3) << "voxels";

    const lskit::Scene e =
        scene(R"({"type": "offset", "distance": -0.05, "child": {"type": "box", "size": [0.6, 0.4, 0.3]}})");
    const auto ge = lskit::buildScene(e);
    const Compare ce = compare(*ge, [](const glm::dvec3& p) { return roundedBox(p, {0.25, 0.15, 0.1}, 0); }, cube(25));
    EXPECT_EQ(ce.wrongSet, 0u);
    EXPECT_LT(ce.maxErr, 1e-3) << "voxels (sharp edges of the eroded box)";
}

// The same offset, given as sharp CSG (the box intersected with a big sphere), goes the
// grid way (redistanced child, projection onto the interpolant): the rounded box again.
TEST(LevelSetOpNodes, OffsetOfSharpCsgIsExact)
{
    const lskit::Scene s = scene(R"({"type": "offset", "distance": 0.1, "child": {"type": "intersection", "children": [
        {"type": "box", "size": [0.6, 0.4, 0.3]}, {"type": "sphere", "radius": 5}]}})");
    const auto g = lskit::buildScene(s);
    const Compare c = compare(*g, [](const glm::dvec3& p) { return roundedBox(p, {0.3, 0.2, 0.15}, 0.1); }, cube(25));
    EXPECT_GT(c.checked, 5000u);
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 0.01) << "voxels";
}

// The erosion by r of the union U of two unit spheres at x = ∓h: inside, the distance is D_U + r
// (D_U from the closed form below); on the symmetry plane x = 0 near the inner crease circle
// (radius ρ = √(1 − h²)) the eroded solid's surface is the torus of radius r around that circle,
// so there the distance is r − dist(p, circle) — where min/max − (−r) would be wrong.
// Inside, the foot of a voxel behind the junction is on the crease circle itself (redistance.h's
// crease solve): the test fails when that solve or its neighbour re-seeding is missing.
TEST(LevelSetOpNodes, ErosionOfUnionOfSpheresIsExactAtTheCrease)
{
    const double h = 0.5, R = 1, r = 0.15, rho = std::sqrt(R * R - h * h), vs = 0.025;
    const lskit::Scene s = scene(R"({"type": "offset", "distance": -0.15, "child": {"type": "union", "children": [
        {"type": "sphere", "radius": 1, "center": [-0.5, 0, 0]}, {"type": "sphere", "radius": 1, "center": [0.5, 0, 0]}]}})",
                                 vs);
    const auto g = lskit::buildScene(s);
    auto circle = [&](const glm::dvec3& p) { return std::hypot(p.x, std::hypot(p.y, p.z) - rho); };
    auto dU = [&](const glm::dvec3& p) { // exact signed distance of the union, inside
        double best = 1e9;
        for (double cx : {-h, h}) {
            const glm::dvec3 c(cx, 0, 0);
            const glm::dvec3 foot = c + R * glm::normalize(p - c);
            const bool exposed = glm::length(foot - glm::dvec3(-cx, 0, 0)) >= R;
            best = std::min(best, exposed ? R - glm::length(p - c) : circle(p));
        }
        return -best;
    };
    auto acc = g->getConstAccessor();
    double inside = 0, crease = 0;
    std::size_t nIn = 0, nCrease = 0;
    for (auto it = g->cbeginValueOn(); it; ++it) {
        const glm::dvec3 p = world(*g, it.getCoord());
        const double v = *it;
        if (v < 0) {
            inside = std::max(inside, std::abs(v - (dU(p) + r)) / vs);
            ++nIn;
        } else if (it.getCoord().x() == 0 && std::hypot(p.y, p.z) < rho) {
            crease = std::max(crease, std::abs(v - (r - circle(p))) / vs);
            ++nCrease;
        }
    }
    (void)acc;
    EXPECT_GT(nIn, 10000u);
    EXPECT_GT(nCrease, 100u);
    EXPECT_LT(inside, 1e-3) << "voxels";
    EXPECT_LT(crease, 0.01) << "voxels at the crease (grid interpolant)";
}

TEST(LevelSetOpNodes, ShellOpenCloseSmoothOfASphere)
{
    {
        const auto g = lskit::buildScene(scene(R"({"type": "shell", "thickness": 0.1, "child": {"type": "sphere", "radius": 0.5}})"));
        const Compare c = compare(*g, [](const glm::dvec3& p) { return std::abs(glm::length(p) - 0.5) - 0.05; }, cube(35));
        EXPECT_EQ(c.wrongSet, 0u);
        EXPECT_LT(c.maxErr, 1e-3) << "shell, voxels";
    }
    for (const char* t : {"open", "close"}) {
        const auto g = lskit::buildScene(
            scene(std::string(R"({"type": ")") + t + R"(", "radius": 0.06, "child": {"type": "sphere", "radius": 0.5}})"));
        const Compare c = compare(*g, [](const glm::dvec3& p) { return glm::length(p) - 0.5; }, cube(30));
        EXPECT_EQ(c.wrongSet, 0u) << t;
        EXPECT_LT(c.maxErr, 0.01) << t << ", voxels";
    }
    {
        const auto g = lskit::buildScene(scene(
            R"({"type": "smooth", "filter": "gaussian", "iterations": 2, "child": {"type": "sphere", "radius": 0.5}})"));
        EXPECT_EQ(openvdb::tools::checkLevelSet(*g, 8), "");
        const Compare c = compare(*g, [](const glm::dvec3& p) { return glm::length(p) - 0.5; }, cube(30));
        EXPECT_LT(c.maxErr, 0.5) << "smooth: the sphere moved by more than half a voxel";
    }
}

// A transform scales the lengths of the node: offset 0.05 under scale 2 is an offset of 0.1.
TEST(LevelSetOpNodes, LengthsScaleWithTheTransform)
{
    const auto g = lskit::buildScene(scene(R"({"type": "offset", "distance": 0.05, "transform": {"scale": 2},
        "child": {"type": "sphere", "radius": 0.25}})"));
    const Compare c = compare(*g, [](const glm::dvec3& p) { return glm::length(p) - 0.6; }, cube(40));
    EXPECT_EQ(c.wrongSet, 0u);
    EXPECT_LT(c.maxErr, 1e-3);
}

void expectSceneError(const std::string& shape, const std::string& pointer, const std::string& text, bool build = false)
{
    try {
        const lskit::Scene s = scene(shape);
        if (build) lskit::buildScene(s);
        FAIL() << "no error for " << shape;
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(e.pointer(), pointer) << e.what();
        EXPECT_EQ(e.file(), "ops.json") << e.what();
        EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
}

TEST(LevelSetOpNodes, BadNodesAreLocatedErrors)
{
    expectSceneError(R"({"type": "offset", "distance": 0.1})", "/shape", "missing required key \"child\"");
    expectSceneError(R"({"type": "offset", "distance": "x", "child": {"type": "sphere", "radius": 1}})",
                     "/shape/distance", "must be a number");
    expectSceneError(R"({"type": "shell", "thickness": -0.1, "child": {"type": "sphere", "radius": 1}})",
                     "/shape/thickness", "must be > 0");
    expectSceneError(R"({"type": "open", "radius": -1, "child": {"type": "sphere", "radius": 1}})", "/shape/radius",
                     "must be >= 0");
    expectSceneError(R"({"type": "close", "radius": 0.1, "child": {"type": "sphere", "radius": -1}})",
                     "/shape/child/radius", "must be > 0");
    expectSceneError(R"({"type": "smooth", "filter": "gausian", "child": {"type": "sphere", "radius": 1}})",
                     "/shape/filter", "did you mean \"gaussian\"");
    expectSceneError(R"({"type": "smooth", "filter": "mean", "iterations": 0, "child": {"type": "sphere", "radius": 1}})",
                     "/shape/iterations", "must be an integer from 1");
    expectSceneError(R"({"type": "offset", "distanse": 0.1, "child": {"type": "sphere", "radius": 1}})",
                     "/shape/distanse", "did you mean \"distance\"");
    expectSceneError(R"({"type": "ofset", "distance": 0.1})", "/shape/type", "did you mean \"offset\"");
    expectSceneError(R"({"type": "offset", "distance": -0.3, "child": {"type": "sphere", "radius": 0.2}})", "/shape",
                     "removes the whole shape", true);
    expectSceneError(R"({"type": "offset", "distance": -0.3, "child": {"type": "union", "children": [
        {"type": "sphere", "radius": 0.2}, {"type": "sphere", "radius": 0.2, "center": [0.1, 0, 0]}]}})",
                     "/shape", "removes the whole shape", true);
}

// --dry-run covers the new nodes: the estimate of an offset sphere is within 30 % of the build.
TEST(LevelSetOpNodes, EstimateCoversTheNewNodes)
{
    for (const char* shape : {R"({"type": "offset", "distance": 0.2, "child": {"type": "sphere", "radius": 0.4}})",
                              R"({"type": "shell", "thickness": 0.1, "child": {"type": "sphere", "radius": 0.5}})"}) {
        const lskit::Scene s = scene(shape);
        const lskit::BuildEstimate e = lskit::estimateScene(s);
        const auto g = lskit::buildScene(s);
        EXPECT_NEAR(e.activeVoxels / double(g->activeVoxelCount()), 1.0, 0.3) << shape;
    }
}

// The accuracy-report measurement: every case compares voxels and is within 0.01 voxel of its
// closed form; the scene offsets of a primitive (rasterized from the analytic field) within 1e-3.
TEST(LevelSetOpAccuracy, EveryOperationIsNearItsExactAnswer)
{
    const auto rows = lskit::measureLevelSetOpAccuracy(0.025);
    ASSERT_GE(rows.size(), 14u);
    for (const auto& r : rows) {
        EXPECT_GT(r.voxels, 100u) << r.operation << " " << r.shape << " " << r.path;
        EXPECT_LE(r.meanError, r.maxError);
        EXPECT_LT(r.maxError, 0.01) << r.operation << " " << r.shape << " " << r.path;
        const bool analytic = r.path == "scene" && r.operation.rfind("offset", 0) == 0 &&
                              (r.shape == "sphere r=0.5" || r.shape.rfind("box 0.6", 0) == 0);
        if (analytic) {
            EXPECT_LT(r.maxError, 1e-3) << r.operation << " " << r.shape;
        }
        std::cout << r.path << "  " << r.operation << "  " << r.shape << ": max " << r.maxError << " voxel, mean "
                  << r.meanError << " (" << r.voxels << " voxels)\n";
    }
}

} // namespace

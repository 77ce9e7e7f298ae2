// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/csg.h, lskit/redistance.h and the build pipeline (lskit/build.h): sharp CSG
// against the lab's min/max field, smooth blends and non-uniform transforms against their zero
// sets and the Eikonal property.
#include "lskit/build.h"
#include "lskit/csg.h"
#include "lskit/error.h"
#include "lskit/mesh_io.h"
#include "lskit/quadric.h"
#include "lskit/redistance.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cstring>
#include <filesystem>
#include <openvdb/tools/Diagnostics.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>

namespace lskit {
/// Readable test parameters (ctest names of the value-parameterised tests, failure messages).
inline void PrintTo(CsgOp op, std::ostream* os)
{
    *os << (op == CsgOp::Union ? "union" : op == CsgOp::Intersection ? "intersection" : "difference");
}
} // namespace lskit

namespace {

using lskit::Affine;
using lskit::CsgOp;
using lskit::Shape;

Shape leaf(const lskit::Primitive& p, const Affine& a = Affine())
{
    Shape s;
    s.node = lskit::PlacedPrimitive{p, a};
    return s;
}

Shape csg(CsgOp op, std::vector<Shape> kids, double blend = 0)
{
    Shape s;
    s.node = op;
    s.children = std::move(kids);
    s.blend = blend;
    return s;
}

glm::dvec3 world(const openvdb::FloatGrid& g, const openvdb::Coord& ijk)
{
    const openvdb::Vec3d w = g.indexToWorld(ijk);
    return {w.x(), w.y(), w.z()};
}

/// Two overlapping spheres of the lab (radius 0.5 at x = ∓0.25, slightly off-grid).
Shape twoSpheres(CsgOp op, double blend = 0)
{
    return csg(op, {leaf(lskit::Sphere(0.5, {-0.25, 0.013, 0.0})), leaf(lskit::Sphere(0.5, {0.25, 0.0, 0.017}))}, blend);
}

class SharpCsg : public ::testing::TestWithParam<CsgOp> {};

// Sharp CSG equals the min/max of the exact distances at every active voxel more than one voxel
// away from the intersection curve (where both distances are below one voxel), and the active
// set is the band of that field.
TEST_P(SharpCsg, MatchesMinMaxOfAnalyticDistances)
{
    const CsgOp op = GetParam();
    lskit::RasterSettings s;
    s.voxelSize = 0.02;
    const Shape shape = twoSpheres(op);
    const auto grid = lskit::buildLevelSet(shape, s);
    ASSERT_GT(grid->activeVoxelCount(), 1000u);
    const float bg = grid->background();
    const double vs = s.voxelSize;
    std::size_t checked = 0;
    for (auto it = grid->cbeginValueOn(); it; ++it) {
        const glm::dvec3 p = world(*grid, it.getCoord());
        const double a = shape.children[0].evaluate(p), b = shape.children[1].evaluate(p);
        if (std::abs(a) < vs && std::abs(b) < vs) continue;
        const double ref = shape.evaluate(p);
        // Composites only pick one of two float-rounded exact values: no new rounding.
        EXPECT_NEAR(*it, ref, 1e-7) << it.getCoord();
        ++checked;
    }
    EXPECT_GT(checked, grid->activeVoxelCount() / 2);
    // Every voxel whose field value is clearly in the band is active.
    const openvdb::CoordBBox box(openvdb::Coord(-45, -35, -35), openvdb::Coord(45, 35, 35));
    auto acc = grid->getConstAccessor();
    std::size_t missing = 0, extra = 0;
    for (auto c = box.begin(); c; ++c) {
        const double ref = shape.evaluate(world(*grid, *c));
        if (std::abs(ref) < 0.99 * bg && !acc.isValueOn(*c)) ++missing;
        if (std::abs(ref) > 1.01 * bg && acc.isValueOn(*c)) ++extra;
        if (std::abs(ref) > 1.01 * bg) {
            EXPECT_EQ(std::signbit(acc.getValue(*c)), std::signbit(ref)) << *c;
        }
    }
    EXPECT_EQ(missing, 0u);
    EXPECT_EQ(extra, 0u);
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "");
}

INSTANTIATE_TEST_SUITE_P(Ops, SharpCsg, ::testing::Values(CsgOp::Union, CsgOp::Intersection, CsgOp::Difference),
                         [](const auto& info) {
                             return info.param == CsgOp::Union ? "Union"
                                    : info.param == CsgOp::Intersection ? "Intersection" : "Difference";
                         });

/// Largest deviation of |∇φ| from 1 by central differences, at active voxels whose 6 neighbours are
/// active and within `maxAbs` of the surface.
double eikonalError(const openvdb::FloatGrid& g, double maxAbs, std::size_t* count = nullptr)
{
    auto acc = g.getConstAccessor();
    const double vs = g.voxelSize()[0];
    double worst = 0;
    std::size_t n = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        if (std::abs(*it) > maxAbs) continue;
        const openvdb::Coord c = it.getCoord();
        bool ok = true;
        double grad[3];
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord p = c, m = c;
            p[a] += 1;
            m[a] -= 1;
            ok = ok && acc.isValueOn(p) && acc.isValueOn(m);
            grad[a] = (acc.getValue(p) - acc.getValue(m)) / (2 * vs);
        }
        if (!ok) continue;
        worst = std::max(worst, std::abs(std::sqrt(grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]) - 1));
        ++n;
    }
    if (count) *count = n;
    return worst;
}

/// Largest distance (in voxels) from the grid's zero crossings (linear interpolation along each
/// x/y/z voxel edge with a sign change) to the zero set of the analytic field `f`, estimated to
/// first order as |f(x)|/|∇f(x)| (f is a near-distance, so this is accurate to O(|f|²)).
double zeroSetError(const openvdb::FloatGrid& g, const std::function<double(const glm::dvec3&)>& f)
{
    auto acc = g.getConstAccessor();
    const double vs = g.voxelSize()[0], h = 1e-5;
    double worst = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const openvdb::Coord c = it.getCoord();
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord q = c;
            q[a] += 1;
            const float v0 = *it, v1 = acc.getValue(q);
            if (!acc.isValueOn(q) || (v0 < 0) == (v1 < 0)) continue;
            const glm::dvec3 x = world(g, c) + (double(v0) / (double(v0) - double(v1))) * (world(g, q) - world(g, c));
            const glm::dvec3 grad((f(x + glm::dvec3(h, 0, 0)) - f(x - glm::dvec3(h, 0, 0))) / (2 * h),
                                  (f(x + glm::dvec3(0, h, 0)) - f(x - glm::dvec3(0, h, 0))) / (2 * h),
                                  (f(x + glm::dvec3(0, 0, h)) - f(x - glm::dvec3(0, 0, h))) / (2 * h));
            worst = std::max(worst, std::abs(f(x)) / glm::length(grad) / vs);
        }
    }
    return worst;
}

// Smooth union/intersection/difference: the zero set follows the smooth-min formula within a
// tenth of a voxel and |∇φ| = 1 within 2 % in the band (after redistancing).
TEST(SmoothCsg, ZeroSetAndEikonal)
{
    for (CsgOp op : {CsgOp::Union, CsgOp::Intersection, CsgOp::Difference}) {
        lskit::RasterSettings s;
        s.voxelSize = 0.01;
        // The lab's equal spheres for union and intersection; for the difference a bite of a smaller
        // sphere, because the difference of the equal spheres is a crescent whose knife-edge rim
        // stays sharper than a voxel even blended, where no grid can resolve |∇φ| = 1.
        const Shape shape = op == CsgOp::Difference
                                ? csg(op, {leaf(lskit::Sphere(0.5, {0.0, 0.013, 0.0})),
                                           leaf(lskit::Sphere(0.3, {0.45, 0.0, 0.017}))}, 0.15)
                                : twoSpheres(op, 0.15);
        lskit::BuildStats stats;
        const auto grid = lskit::buildLevelSet(shape, s, &stats);
        EXPECT_TRUE(stats.redistanced);
        ASSERT_GT(grid->activeVoxelCount(), 1000u);
        const double zs = zeroSetError(*grid, [&](const glm::dvec3& p) { return shape.evaluate(p); });
        EXPECT_LT(zs, 0.1) << "op " << int(op);
        std::size_t n = 0;
        const double eik = eikonalError(*grid, 2 * s.voxelSize, &n);
        EXPECT_GT(n, 1000u);
        EXPECT_LT(eik, 0.02) << "op " << int(op);
        EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "") << "op " << int(op);
    }
}

// A sphere under a non-uniform scale is an ellipsoid: after redistancing, the values match the
// exact ellipsoid distance (lskit::Quadric) to a fraction of a voxel, and |∇φ| ≈ 1.
TEST(Redistance, NonUniformScaleMatchesExactEllipsoid)
{
    lskit::RasterSettings s;
    s.voxelSize = 0.01;
    const Shape shape = leaf(lskit::Sphere(1.0), Affine::fromTRS({0, 0, 0}, {0, 0, 0}, {0.5, 0.35, 0.2}));
    lskit::BuildStats stats;
    const auto grid = lskit::buildLevelSet(shape, s, &stats);
    EXPECT_TRUE(stats.redistanced);
    const lskit::Quadric exact = lskit::Quadric::ellipsoid(0.5, 0.35, 0.2);
    double worst = 0;
    for (auto it = grid->cbeginValueOn(); it; ++it)
        worst = std::max(worst, std::abs(*it - exact.signedDistance(world(*grid, it.getCoord()))));
    EXPECT_LT(worst / s.voxelSize, 0.25);
    EXPECT_LT(eikonalError(*grid, 2 * s.voxelSize), 0.02);
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "");
}

TEST(Csg, RejectsMismatchedGrids)
{
    lskit::RasterSettings a, b;
    a.voxelSize = 0.02;
    b.voxelSize = 0.03;
    auto ga = lskit::rasterize({lskit::Sphere(0.5), Affine()}, a);
    auto gb = lskit::rasterize({lskit::Sphere(0.5), Affine()}, b);
    EXPECT_THROW(lskit::csgCombine(*ga, *gb, CsgOp::Union), lskit::InputError);
    b.voxelSize = 0.02;
    b.halfWidth = 4;
    gb = lskit::rasterize({lskit::Sphere(0.5), Affine()}, b);
    EXPECT_THROW(lskit::csgCombine(*ga, *gb, CsgOp::Union), lskit::InputError);
}

// An unbounded child of an intersection needs no domain: it is clipped to the other's bounds.
TEST(Build, IntersectionWithHalfSpaceNeedsNoDomain)
{
    lskit::RasterSettings s;
    s.voxelSize = 0.02;
    const Shape shape = csg(CsgOp::Intersection, {leaf(lskit::Sphere(0.5)), leaf(lskit::HalfSpace({0, 0, 1}, 0))});
    const auto grid = lskit::buildLevelSet(shape, s);
    EXPECT_GT(grid->activeVoxelCount(), 0u);
    EXPECT_LE(grid->evalActiveVoxelBoundingBox().max().z(), 3);
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "");
}

// The whole pipeline from a scene: name and provenance metadata.
TEST(Build, SceneMetadata)
{
    const std::string text = R"({"lskit": 1, "voxel_size": 0.05, "name": "ball",
        "shape": {"type": "sphere", "radius": 0.5}})";
    const lskit::Scene scene = lskit::parseScene(text, "ball.json");
    const auto grid = lskit::buildScene(scene);
    EXPECT_EQ(grid->getName(), "ball");
    EXPECT_EQ(grid->getCreator(), std::string(lskit::versionString()));
    EXPECT_EQ(grid->metaValue<std::string>("lskit_scene"), text);
    EXPECT_FALSE(grid->metaValue<bool>("lskit_redistanced"));
}

TEST(Build, EmptyResultIsAnError)
{
    const lskit::Scene scene = lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.05,
        "domain": {"min": [5, 5, 5], "max": [6, 6, 6]}, "shape": {"type": "sphere", "radius": 0.5}})", "far.json");
    try {
        lskit::buildScene(scene);
        FAIL() << "expected SceneError";
    } catch (const lskit::SceneError& e) {
        EXPECT_NE(std::string(e.what()).find("does not cross the domain"), std::string::npos) << e.what();
    }
}

} // namespace

namespace {

openvdb::FloatGrid::Ptr buildWithThreads(const std::string& file, std::size_t threads)
{
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    return lskit::buildScene(lskit::loadScene(std::string(LSKIT_SOURCE_DIR) + "/data/scenes/" + file));
}

// The output does not depend on the thread count: same topology, bit-identical values.
TEST(Build, DeterministicAcrossThreadCounts)
{
    for (const char* file : {"classic_csg.json", "smooth_blend.json", "transforms.json", "quadric_csg.json"}) {
        const auto a = buildWithThreads(file, 1);
        const auto b = buildWithThreads(file, 2);
        const auto c = buildWithThreads(file, 2);
        ASSERT_EQ(a->activeVoxelCount(), b->activeVoxelCount()) << file;
        EXPECT_TRUE(a->tree().hasSameTopology(b->tree())) << file;
        EXPECT_TRUE(b->tree().hasSameTopology(c->tree())) << file;
        auto bacc = b->getConstAccessor();
        auto cacc = c->getConstAccessor();
        std::size_t differ = 0;
        for (auto it = a->cbeginValueOn(); it; ++it) {
            const float vb = bacc.getValue(it.getCoord()), vc = cacc.getValue(it.getCoord());
            if (std::memcmp(&*it, &vb, sizeof(float)) != 0 || std::memcmp(&vb, &vc, sizeof(float)) != 0) ++differ;
        }
        EXPECT_EQ(differ, 0u) << file;
    }
}

} // namespace

namespace {

// Every bundled example scene builds into a valid, non-empty level set.
TEST(Build, EveryExampleSceneIsAValidLevelSet)
{
    std::size_t n = 0;
    for (const auto& entry : std::filesystem::directory_iterator(std::string(LSKIT_SOURCE_DIR) + "/data/scenes")) {
        if (entry.path().extension() != ".json") continue;
        const lskit::Scene scene = lskit::loadScene(entry.path().string(), [](const std::string& p) { return lskit::readMesh(p); });
        const auto grid = lskit::buildScene(scene);
        EXPECT_GT(grid->activeVoxelCount(), 1000u) << entry.path();
        EXPECT_EQ(grid->getName(), scene.name);
        EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "") << entry.path();
        ++n;
    }
    EXPECT_GE(n, 10u);
}

} // namespace

namespace {

// A union of many small primitives (the parallel reduction path, and nodes skipped by bounds):
// every voxel of the box around them is active exactly where the min of the exact distances is
// in the band, with that value.
TEST(SharpCsgMany, UnionOfManySpheresMatchesMinOfDistances)
{
    std::vector<Shape> kids;
    std::uint32_t seed = 12345;
    auto rnd = [&seed] { seed = seed * 1664525u + 1013904223u; return double(seed >> 8) / double(1u << 24); };
    for (int i = 0; i < 60; ++i)
        kids.push_back(leaf(lskit::Sphere(0.03 + 0.05 * rnd(), {rnd(), rnd(), rnd()})));
    const Shape shape = csg(CsgOp::Union, kids);
    lskit::RasterSettings s;
    s.voxelSize = 0.01;
    const auto grid = lskit::buildLevelSet(shape, s);
    const float bg = grid->background();
    auto acc = grid->getConstAccessor();
    std::size_t wrong = 0, active = 0;
    for (auto c = openvdb::CoordBBox(openvdb::Coord(-12), openvdb::Coord(112)).begin(); c; ++c) {
        const double ref = shape.evaluate(world(*grid, *c));
        const bool in = std::abs(ref) < 0.999 * bg, out = std::abs(ref) > 1.001 * bg;
        const bool on = acc.isValueOn(*c);
        if ((in && !on) || (out && on)) ++wrong;
        if (on) {
            ++active;
            if (std::abs(acc.getValue(*c) - ref) > 1e-7) ++wrong;
        } else if (out && std::signbit(acc.getValue(*c)) != std::signbit(ref)) {
            ++wrong;
        }
    }
    EXPECT_EQ(wrong, 0u);
    EXPECT_EQ(active, grid->activeVoxelCount());
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "");
}

} // namespace

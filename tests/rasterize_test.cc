// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/rasterize.h: values, active set, signs and validity of rasterized primitives.
#include "lskit/rasterize.h"

#include "lskit/error.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/tools/Diagnostics.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>
#include <string>
#include <vector>

namespace {

using lskit::Affine;
using lskit::PlacedPrimitive;
using lskit::RasterSettings;

struct Case {
    std::string name;
    PlacedPrimitive shape;
};
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

std::vector<Case> cases()
{
    using namespace lskit;
    const Affine moved = Affine::fromTRS({0.13, -0.27, 0.31}, {30, -45, 60}, glm::dvec3(1.0));
    const Affine scaled = Affine::fromTRS({-0.1, 0.05, 0.2}, {10, 20, 30}, glm::dvec3(0.7));
    std::vector<Case> out;
    auto add = [&](const std::string& n, const Primitive& p) {
        out.push_back({n + "/identity", {p, Affine()}});
        out.push_back({n + "/moved", {p, moved}});
        out.push_back({n + "/scaled", {p, scaled}});
    };
    add("sphere", Sphere(0.5, {0.011, -0.023, 0.037}));
    add("sphere_small", Sphere(0.13));
    add("box", Box({0.8, 0.5, 0.3}, {0.02, 0.0, -0.03}));
    add("rounded_box", Box({0.8, 0.6, 0.5}, {0.0, 0.0, 0.0}, 0.1));
    add("torus", Torus(0.4, 0.12));
    add("cylinder", Cylinder(0.3, 0.7));
    add("capsule", Capsule({-0.3, 0.1, 0.0}, {0.3, -0.1, 0.2}, 0.15));
    add("cone", Cone(0.35, 0.6));
    return out;
}

/// World position of voxel ijk, as the grid's transform computes it.
glm::dvec3 world(const openvdb::FloatGrid& g, const openvdb::Coord& ijk)
{
    const openvdb::Vec3d w = g.indexToWorld(ijk);
    return {w.x(), w.y(), w.z()};
}

class RasterizePrimitive : public ::testing::TestWithParam<Case> {};

// Every voxel of a box around the shape: active exactly where |φ| < background, active values
// equal to the exact distance, inactive values ±background with the sign of the distance.
TEST_P(RasterizePrimitive, ValuesActiveSetAndSigns)
{
    const Case& c = GetParam();
    RasterSettings s;
    s.voxelSize = 0.02;
    s.halfWidth = 3;
    const auto grid = lskit::rasterize(c.shape, s);
    ASSERT_GT(grid->activeVoxelCount(), 0u);
    const float bg = grid->background();
    EXPECT_GE(double(bg), 3 * 0.02);
    EXPECT_FLOAT_EQ(bg, float(3 * 0.02));
    EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);

    const lskit::Bounds b = c.shape.bounds().expanded(4 * s.voxelSize);
    const openvdb::Coord lo(int(std::floor(b.min.x / s.voxelSize)), int(std::floor(b.min.y / s.voxelSize)),
                            int(std::floor(b.min.z / s.voxelSize)));
    const openvdb::Coord hi(int(std::ceil(b.max.x / s.voxelSize)), int(std::ceil(b.max.y / s.voxelSize)),
                            int(std::ceil(b.max.z / s.voxelSize)));
    auto acc = grid->getConstAccessor();
    std::size_t expectedActive = 0, mismatches = 0;
    double maxErr = 0;
    for (int x = lo.x(); x <= hi.x(); ++x)
        for (int y = lo.y(); y <= hi.y(); ++y)
            for (int z = lo.z(); z <= hi.z(); ++z) {
                const openvdb::Coord ijk(x, y, z);
                const double d = c.shape.distance(world(*grid, ijk));
                const float v = acc.getValue(ijk);
                const bool active = acc.isValueOn(ijk);
                // The reference evaluates the distance through another code path (a 4×4 inverse
                // instead of the rasterizer's 3×3 + shift), which can differ by a few double ulps;
                // rounded to float that is at most one float ulp of the band's largest value.
                const float tol = std::nextafter(bg, 1.f) - bg;
                const bool shouldBeActive = std::abs(float(d)) < bg;
                const bool borderline = std::abs(std::abs(d) - double(bg)) <= 2 * tol;
                if (shouldBeActive) ++expectedActive;
                if (active != shouldBeActive && !borderline) ++mismatches;
                if (active) {
                    maxErr = std::max(maxErr, std::abs(double(v) - d));
                } else if (std::abs(d) > 2 * tol) {
                    EXPECT_EQ(std::abs(v), bg) << c.name << " inactive value at " << ijk;
                    EXPECT_EQ(std::signbit(v), std::signbit(d)) << c.name << " sign at " << ijk;
                }
            }
    EXPECT_EQ(mismatches, 0u) << c.name;
    // Stored as float: |error| ≤ half a float ulp of the largest band value, plus the reference's
    // double rounding noise.
    EXPECT_LE(maxErr, double(std::nextafter(bg, 1.f) - bg)) << c.name;
    const double ratio = double(grid->activeVoxelCount()) / double(expectedActive);
    EXPECT_NEAR(ratio, 1.0, 1e-3) << c.name;
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "") << c.name;
}

INSTANTIATE_TEST_SUITE_P(Primitives, RasterizePrimitive, ::testing::ValuesIn(cases()),
                         [](const auto& info) {
                             std::string n = info.param.name;
                             for (char& ch : n)
                                 if (ch == '/') ch = '_';
                             return n;
                         });

// The interior is made of inactive tiles of −background, so a point deep inside reads negative
// and far outside reads the (positive) background, without any flood fill.
TEST(Rasterize, DeepInsideIsNegativeTile)
{
    lskit::initializeOpenVdb();
    RasterSettings s;
    s.voxelSize = 0.005;
    const auto grid = lskit::rasterize({lskit::Sphere(1.0), Affine()}, s);
    auto acc = grid->getConstAccessor();
    EXPECT_EQ(acc.getValue(openvdb::Coord(0, 0, 0)), -grid->background());
    EXPECT_FALSE(acc.isValueOn(openvdb::Coord(0, 0, 0)));
    EXPECT_EQ(acc.getValue(openvdb::Coord(0, 0, 1000)), grid->background());
    EXPECT_EQ(acc.getValue(openvdb::Coord(0, 0, 150)), -grid->background());
    // Interior tiles, not dense leaves: far fewer leaves than a dense interior would need.
    EXPECT_LT(grid->tree().leafCount(), 40000u);
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid), "");
}

// Same active voxel count as OpenVDB's createLevelSetSphere (±0.1 %) and values within 1e-3 voxel.
TEST(Rasterize, MatchesOpenVdbSphere)
{
    lskit::initializeOpenVdb();
    const double vs = 1.0 / 128, r = 1.0;
    RasterSettings s;
    s.voxelSize = vs;
    const auto ours = lskit::rasterize({lskit::Sphere(r), Affine()}, s);
    const auto ref = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(float(r), openvdb::Vec3f(0), float(vs), 3.f);
    const double n0 = double(ours->activeVoxelCount()), n1 = double(ref->activeVoxelCount());
    EXPECT_NEAR(n0 / n1, 1.0, 1e-3);
    auto acc = ref->getConstAccessor();
    double maxDiff = 0;
    for (auto it = ours->cbeginValueOn(); it; ++it)
        if (acc.isValueOn(it.getCoord())) maxDiff = std::max(maxDiff, double(std::abs(*it - acc.getValue(it.getCoord()))));
    EXPECT_LT(maxDiff / vs, 1e-3);
}

// Unbounded shapes are clipped to the domain: active voxels only inside it.
TEST(Rasterize, HalfSpaceClippedToDomain)
{
    RasterSettings s;
    s.voxelSize = 0.05;
    s.domain = {glm::dvec3(-1.0), glm::dvec3(1.0)};
    const auto grid = lskit::rasterize({lskit::HalfSpace({0, 0, 1}, -0.1), Affine()}, s);
    // Plane z = 0.1; band |z − 0.1| < 0.15 → voxel layers z ∈ {0, 0.05, 0.1, 0.15, 0.2}: 5 layers
    // of 41 × 41 voxels (x, y from −1 to 1 in steps of 0.05).
    EXPECT_EQ(grid->activeVoxelCount(), 5u * 41u * 41u);
    const openvdb::CoordBBox bb = grid->evalActiveVoxelBoundingBox();
    EXPECT_EQ(bb.min(), openvdb::Coord(-20, -20, 0));
    EXPECT_EQ(bb.max(), openvdb::Coord(20, 20, 4));
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid, 8), "");
}

TEST(Rasterize, UnboundedWithoutDomainThrows)
{
    RasterSettings s;
    s.voxelSize = 0.05;
    try {
        lskit::rasterize({lskit::HalfSpace({0, 0, 1}, 0), Affine()}, s);
        FAIL() << "expected InputError";
    } catch (const lskit::InputError& e) {
        EXPECT_NE(std::string(e.what()).find("domain"), std::string::npos) << e.what();
    }
}

TEST(Rasterize, SurfaceMissingTheDomainGivesEmptyGrid)
{
    RasterSettings s;
    s.voxelSize = 0.05;
    s.domain = {glm::dvec3(2.0), glm::dvec3(3.0)};
    const auto grid = lskit::rasterize({lskit::Sphere(0.5), Affine()}, s);
    EXPECT_EQ(grid->activeVoxelCount(), 0u);
}

TEST(Rasterize, RejectsBadSettings)
{
    RasterSettings s;
    s.voxelSize = 0;
    EXPECT_THROW(lskit::rasterize({lskit::Sphere(1), Affine()}, s), lskit::InputError);
    s.voxelSize = 0.1;
    s.halfWidth = 0.5;
    EXPECT_THROW(lskit::rasterize({lskit::Sphere(1), Affine()}, s), lskit::InputError);
}

TEST(Rasterize, InterruptThrows)
{
    RasterSettings s;
    s.voxelSize = 0.01;
    s.interrupted = [] { return true; };
    EXPECT_THROW(lskit::rasterize({lskit::Sphere(1), Affine()}, s), lskit::Interrupted);
}

// Quadrics are rasterized with their exact distance.
TEST(Rasterize, EllipsoidExactDistance)
{
    RasterSettings s;
    s.voxelSize = 0.02;
    const lskit::Quadric q = lskit::Quadric::ellipsoid(1.0, 0.7, 0.4);
    const auto grid = lskit::rasterize({q, Affine()}, s);
    double maxErr = 0;
    for (auto it = grid->cbeginValueOn(); it; ++it)
        maxErr = std::max(maxErr, std::abs(double(*it) - q.signedDistance(world(*grid, it.getCoord()))));
    EXPECT_LE(maxErr, 1e-8);
    EXPECT_EQ(openvdb::tools::checkLevelSet(*grid), "");
}

} // namespace

namespace {

struct QuadricCase {
    std::string name;
    lskit::Quadric q;
};
void PrintTo(const QuadricCase& c, std::ostream* os) { *os << c.name; }

std::vector<QuadricCase> quadricCases()
{
    using lskit::Quadric;
    const glm::dmat4 M = Affine::fromTRS({0.07, -0.11, 0.05}, {25, -40, 70}, {1.0, 0.8, 1.3}).matrix();
    std::vector<QuadricCase> out;
    auto add = [&](const std::string& n, const Quadric& q) {
        out.push_back({n, q});
        out.push_back({n + "_transformed", q.transformed(M)});
    };
    add("ellipsoid", Quadric::ellipsoid(0.9, 0.6, 0.35));
    add("elliptic_cylinder", Quadric::ellipticCylinder(0.5, 0.3));
    add("elliptic_cone", Quadric::ellipticCone(0.6, 0.4, 0.8));
    add("elliptic_paraboloid", Quadric::ellipticParaboloid(0.5, 0.7));
    add("hyperbolic_paraboloid", Quadric::hyperbolicParaboloid(0.6, 0.8));
    add("hyperboloid_1", Quadric::hyperboloid(0.4, 0.5, 0.6, 1));
    add("hyperboloid_2", Quadric::hyperboloid(0.4, 0.5, 0.6, 2));
    add("plane", Quadric::plane({0.3, -0.4, 0.85}, 0.1));
    return out;
}

class RasterizeQuadric : public ::testing::TestWithParam<QuadricCase> {};

} // namespace

// Every voxel of the domain (and a margin around it): active exactly where the float of the
// exact distance is inside the band, with that float as its value (the rasterizer's batched
// kernels compute the same double as Quadric::signedDistance()), and ±background with the
// distance's sign elsewhere in the domain. ctest runs this on every SIMD variant.
TEST_P(RasterizeQuadric, ExactValuesAndActiveSet)
{
    const lskit::Quadric& q = GetParam().q;
    RasterSettings s;
    s.voxelSize = 1.0 / 32;
    s.halfWidth = 3;
    s.domain = lskit::Bounds{glm::dvec3(-1.1, -0.9, -1.0), glm::dvec3(1.0, 1.05, 0.95)};
    const auto grid = lskit::rasterize({q, Affine()}, s);
    ASSERT_GT(grid->activeVoxelCount(), 0u);
    const float bg = grid->background();
    const double vs = s.voxelSize;
    openvdb::Coord lo, hi;
    for (int a = 0; a < 3; ++a) {
        lo[a] = int(std::ceil(s.domain.min[a] / vs - 1e-9));
        hi[a] = int(std::floor(s.domain.max[a] / vs + 1e-9));
    }
    auto acc = grid->getConstAccessor();
    std::size_t expectedActive = 0, wrongActive = 0, wrongValue = 0, wrongSign = 0;
    for (int x = lo.x() - 2; x <= hi.x() + 2; ++x)
        for (int y = lo.y() - 2; y <= hi.y() + 2; ++y)
            for (int z = lo.z() - 2; z <= hi.z() + 2; ++z) {
                const openvdb::Coord ijk(x, y, z);
                const bool inDomain = x >= lo.x() && x <= hi.x() && y >= lo.y() && y <= hi.y() && z >= lo.z() &&
                                      z <= hi.z();
                const double d = q.signedDistance(glm::dvec3(double(x) * vs, double(y) * vs, double(z) * vs));
                const float v = acc.getValue(ijk);
                const bool shouldBeActive = inDomain && std::abs(float(d)) < bg;
                expectedActive += shouldBeActive;
                if (acc.isValueOn(ijk) != shouldBeActive && ++wrongActive <= 5)
                    ADD_FAILURE() << ijk << " active " << acc.isValueOn(ijk) << " d " << d;
                if (shouldBeActive && v != float(d) && ++wrongValue <= 5)
                    ADD_FAILURE() << ijk << " value " << v << " exact " << float(d);
                if (inDomain && !shouldBeActive && (std::abs(v) != bg || std::signbit(v) != std::signbit(d)) &&
                    ++wrongSign <= 5)
                    ADD_FAILURE() << ijk << " inactive value " << v << " d " << d;
            }
    EXPECT_EQ(wrongActive + wrongValue + wrongSign, 0u);
    EXPECT_EQ(grid->activeVoxelCount(), expectedActive);
}

INSTANTIATE_TEST_SUITE_P(Presets, RasterizeQuadric, ::testing::ValuesIn(quadricCases()),
                         [](const auto& info) { return info.param.name; });

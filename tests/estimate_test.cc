// SPDX-License-Identifier: Apache-2.0
// Tests of the build estimate (lskit/estimate.h): analytic areas, the estimate against real
// builds, memory sizes and /proc/meminfo.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/estimate.h"
#include "lskit/scene.h"
#include "lskit/sphere_set.h"
#include "lskit/union_raster.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

namespace {

constexpr double kPi = 3.14159265358979323846;

lskit::PlacedPrimitive placed(const lskit::Primitive& p, const lskit::Affine& a = lskit::Affine())
{
    return lskit::PlacedPrimitive{p, a};
}

TEST(Estimate, AnalyticAreas)
{
    const lskit::Bounds all = lskit::Bounds::infinite();
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Sphere(2.0)), all), 16 * kPi, 1e-9);
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Box(glm::dvec3(1, 2, 3))), all), 22.0, 1e-9);
    // A box rounded to a sphere is the sphere.
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Box(glm::dvec3(2, 2, 2), glm::dvec3(0.0), 1.0)), all), 4 * kPi,
                1e-9);
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Torus(1.0, 0.25)), all), kPi * kPi, 1e-9);
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Cylinder(1.0, 2.0)), all), 6 * kPi, 1e-9);
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Capsule(glm::dvec3(0.0), glm::dvec3(0, 0, 3), 1.0)), all),
                4 * kPi + 6 * kPi, 1e-9);
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Cone(3.0, 4.0)), all), kPi * 3 * (3 + 5), 1e-9);
    // Ellipsoid by Thomsen's formula: a sphere exactly, within 1.1 % otherwise (the reference,
    // 6.0256, is the area of the (1, 0.7, 0.4) ellipsoid by numerical quadrature).
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Quadric::ellipsoid(1, 1, 1)), all), 4 * kPi, 1e-9);
    const double ell = lskit::estimatedArea(placed(lskit::Quadric::ellipsoid(1, 0.7, 0.4)), all);
    EXPECT_NEAR(ell / 6.0256, 1.0, 0.011);
    // Similarity scale s multiplies areas by s².
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Sphere(1.0), lskit::Affine::fromTRS(glm::dvec3(1, 2, 3),
                                                                                        glm::dvec3(10, 20, 30),
                                                                                        glm::dvec3(3.0))),
                                     all),
                36 * kPi, 1e-9);
    // A sphere under a non-uniform scale is an ellipsoid: the direction average is exact for it.
    const double scaled = lskit::estimatedArea(
        placed(lskit::Sphere(1.0), lskit::Affine::fromTRS(glm::dvec3(0.0), glm::dvec3(0.0), glm::dvec3(1, 0.7, 0.4))),
        all);
    EXPECT_NEAR(scaled / 6.0256, 1.0, 0.01);
}

TEST(Estimate, ClippingAndUnbounded)
{
    // Half a sphere is kept: half its area.
    const lskit::Bounds upper{glm::dvec3(-10, -10, 0), glm::dvec3(10, 10, 10)};
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Sphere(1.0)), upper), 2 * kPi, 1e-9);
    EXPECT_EQ(lskit::estimatedArea(placed(lskit::Sphere(1.0)), lskit::Bounds{glm::dvec3(5.0), glm::dvec3(6.0)}), 0.0);
    // A plane in a box: its largest cross-section (exact for an axis-aligned normal).
    const lskit::Bounds cube{glm::dvec3(-1.0), glm::dvec3(1.0)};
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::HalfSpace(glm::dvec3(0, 0, 1), 0)), cube), 4.0, 1e-9);
    const double diag = lskit::estimatedArea(placed(lskit::HalfSpace(glm::dvec3(1, 1, 1), 0)), cube);
    EXPECT_GE(diag, 5.196); // the true cross-section, a regular hexagon of side √2: (3√3/2)·2
    EXPECT_LE(diag, 4.0 * std::sqrt(3.0) + 1e-9);
    EXPECT_TRUE(std::isinf(lskit::estimatedArea(placed(lskit::HalfSpace(glm::dvec3(0, 0, 1), 0)),
                                                lskit::Bounds::infinite())));
    EXPECT_NEAR(lskit::estimatedArea(placed(lskit::Quadric::plane(glm::dvec3(0, 1, 0), 0.5)), cube), 4.0, 1e-9);
}

/// A scene's estimate against its build: active voxels within `voxTol` (relative), leaves within
/// 10 %, grid bytes within 10 %.
void compareWithBuild(const std::string& shapeJson, double voxelSize, double voxTol, const std::string& extra = "")
{
    SCOPED_TRACE(shapeJson);
    const lskit::Scene scene = lskit::parseScene("{\"lskit\": 1, \"voxel_size\": " + std::to_string(voxelSize) + ", "
                                                 + extra + "\"shape\": " + shapeJson + "}");
    const lskit::BuildEstimate e = lskit::estimateScene(scene);
    const auto grid = lskit::buildScene(scene);
    const double voxels = double(grid->activeVoxelCount()), leaves = double(grid->tree().leafCount());
    EXPECT_NEAR(e.activeVoxels / voxels, 1.0, voxTol) << e.activeVoxels << " vs " << voxels;
    EXPECT_NEAR(e.leaves / leaves, 1.0, 0.10) << e.leaves << " vs " << leaves;
    EXPECT_NEAR(e.gridBytes / double(grid->memUsage()), 1.0, 0.10) << e.gridBytes << " vs " << grid->memUsage();
    EXPECT_GT(e.peakBytes, e.gridBytes);
}

TEST(Estimate, MatchesBuildsOfCurvedPrimitives)
{
    compareWithBuild(R"({"type": "sphere", "radius": 1})", 1.0 / 128, 0.01);
    compareWithBuild(R"({"type": "torus", "major_radius": 1, "minor_radius": 0.3, "transform": {"rotate": [30, 20, 0]}})",
                     1.0 / 128, 0.02);
    compareWithBuild(R"({"type": "ellipsoid", "radii": [1, 0.7, 0.4]})", 1.0 / 128, 0.02);
    compareWithBuild(R"({"type": "capsule", "a": [0, 0, 0], "b": [0.3, 0.4, 1], "radius": 0.3})", 1.0 / 128, 0.02);
    compareWithBuild(R"({"type": "sphere", "radius": 1, "transform": {"scale": [1, 0.7, 0.4]}})", 1.0 / 64, 0.03);
}

TEST(Estimate, DenseSphereSetIsAnUpperBoundNotASumOverSpheres)
{
    // 4,000 particles of radius 1.5–3 voxels in a ball of 25 voxels: their bands overlap into
    // one solid block, which the sum over spheres would count about 5 times over.
    const double vs = 1.0 / 128, hw = 3;
    std::mt19937 rng(20261218);
    std::uniform_real_distribution<double> u(-1, 1), ur(1.5, 3.0);
    std::vector<lskit::Sphere> spheres;
    double sumVoxels = 0;
    while (spheres.size() < 4000) {
        const glm::dvec3 c(u(rng), u(rng), u(rng));
        if (glm::dot(c, c) > 1) continue;
        const double r = ur(rng) * vs;
        spheres.emplace_back(r, 25 * vs * c);
        sumVoxels += 4 * kPi * r * r * 2 * hw / (vs * vs);
    }
    const lskit::PlacedPrimitive set{lskit::SphereSet(std::move(spheres)), lskit::Affine()};
    lskit::RasterSettings rs;
    rs.voxelSize = vs;
    rs.halfWidth = hw;
    const auto grid = lskit::rasterizeUnion({&set}, rs);
    lskit::Shape shape;
    shape.node = set;
    const lskit::BuildEstimate e = lskit::estimateBuild(shape, rs);
    const double active = double(grid->activeVoxelCount()), leaves = double(grid->tree().leafCount());
    ASSERT_GT(sumVoxels, 3 * active); // the case is dense
    EXPECT_GE(e.activeVoxels, active);
    EXPECT_LE(e.activeVoxels, 2.0 * active);
    EXPECT_GE(e.leaves, leaves);
    EXPECT_LE(e.leaves, 2.0 * leaves);
    EXPECT_GE(e.gridBytes, 0.9 * double(grid->memUsage()));
    EXPECT_LE(e.gridBytes, 2.0 * double(grid->memUsage()));
}

TEST(Estimate, OverEstimatesGridAlignedFlatFaces)
{
    // A face on a grid plane has 2·halfWidth − 1 voxels across its band, not 2·halfWidth: the
    // estimate is high there by up to 1/(2·halfWidth) (a sixth for the default band), never low.
    const lskit::Scene scene = lskit::parseScene(
        R"({"lskit": 1, "voxel_size": 0.0078125, "shape": {"type": "box", "size": [1, 1, 1]}})");
    const lskit::BuildEstimate e = lskit::estimateScene(scene);
    const double voxels = double(lskit::buildScene(scene)->activeVoxelCount());
    EXPECT_GE(e.activeVoxels, voxels);
    EXPECT_LE(e.activeVoxels, voxels * (1 + 1.0 / 5 + 0.02));
}

TEST(Estimate, CsgCountsEveryChildAndSmoothBlendsMore)
{
    const std::string two = R"([{"type": "sphere", "radius": 1, "center": [-0.5, 0, 0]},
                                {"type": "sphere", "radius": 1, "center": [0.5, 0, 0]}])";
    const auto sharp = lskit::estimateScene(
        lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.01, "shape": {"type": "union", "children": )" + two + "}}"));
    const auto one = lskit::estimateScene(
        lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.01, "shape": {"type": "sphere", "radius": 1}})"));
    EXPECT_NEAR(sharp.activeVoxels, 2 * one.activeVoxels, 1e-6 * one.activeVoxels);
    const auto smooth = lskit::estimateScene(lskit::parseScene(
        R"({"lskit": 1, "voxel_size": 0.01, "shape": {"type": "union", "blend": 0.2, "children": )" + two + "}}"));
    EXPECT_GT(smooth.peakBytes, 2 * sharp.peakBytes - lskit::kProcessBaselineBytes);
    // Overrides apply: half the voxel size, four times the voxels.
    const auto fine = lskit::estimateScene(
        lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.01, "shape": {"type": "sphere", "radius": 1}})"), 0.005);
    EXPECT_NEAR(fine.activeVoxels / one.activeVoxels, 4.0, 1e-9);
}

TEST(Estimate, AbsurdScenesGiveAbsurdEstimatesWithoutAllocating)
{
    const auto e = lskit::estimateScene(
        lskit::parseScene(R"({"lskit": 1, "voxel_size": 1e-9, "shape": {"type": "sphere", "radius": 1e6}})"));
    EXPECT_GT(e.peakBytes, 1e30);
    EXPECT_TRUE(std::isfinite(e.peakBytes));
    lskit::RasterSettings zeroVoxel;
    zeroVoxel.voxelSize = 0.0;
    zeroVoxel.halfWidth = 3;
    EXPECT_THROW(lskit::estimateBuild(lskit::parseScene(R"({"lskit": 1, "voxel_size": 1, "shape": {"type": "sphere", "radius": 1}})").shape,
                                      zeroVoxel),
                 lskit::InputError);
}

TEST(Estimate, ParseMemorySize)
{
    EXPECT_EQ(lskit::parseMemorySize("123"), 123u);
    EXPECT_EQ(lskit::parseMemorySize("1K"), 1024u);
    EXPECT_EQ(lskit::parseMemorySize("500M"), 500ull << 20);
    EXPECT_EQ(lskit::parseMemorySize("8G"), 8ull << 30);
    EXPECT_EQ(lskit::parseMemorySize("8g"), 8ull << 30);
    EXPECT_EQ(lskit::parseMemorySize("1.5GiB"), 3ull << 29);
    EXPECT_EQ(lskit::parseMemorySize("2T"), 2ull << 40);
    for (const char* bad : {"", "G", "-1G", "1X", "1.2.3M", "0", "abc", "1e3", "99999999999999999999T"}) {
        SCOPED_TRACE(bad);
        try {
            lskit::parseMemorySize(bad);
            ADD_FAILURE() << "accepted";
        } catch (const lskit::InputError& e) {
            EXPECT_TRUE(lskit_test::contains(e.what(), "invalid memory size")) << e.what();
        }
    }
}

TEST(Estimate, AvailableMemoryIsReadFromProcMeminfo)
{
    const std::uint64_t avail = lskit::availableMemoryBytes();
    EXPECT_GT(avail, 16ull << 20);
    EXPECT_LT(avail, 1ull << 50);
}

} // namespace

// SPDX-License-Identifier: Apache-2.0
// lskit::sampleActive (sample.h) and the samplers built on it (issue 12, item 3): a hole of a
// derived grid is never read as its background 0, in render colours and mesh attributes.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/mesh.h"
#include "lskit/operators.h"
#include "lskit/primitives.h"
#include "lskit/rasterize.h"
#include "lskit/sample.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include <cmath>

namespace {

using openvdb::Coord;
using openvdb::Vec3d;

} // namespace

TEST(SampleActive, EqualsBoxSamplerWhereEveryCornerIsActiveAndSkipsHoles)
{
    openvdb::FloatGrid grid(0.0f);
    auto acc = grid.getAccessor();
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j)
            for (int k = 0; k < 2; ++k) acc.setValueOn(Coord(i, j, k), 10.0f + float(i + 2 * j + 4 * k));
    const Vec3d p(0.3, 0.6, 0.2);
    const auto all = lskit::sampleActive(grid.getConstAccessor(), p);
    ASSERT_TRUE(all);
    EXPECT_EQ(*all, openvdb::tools::BoxSampler::sample(grid.getConstAccessor(), p)); // exactly
    // A hole at one corner: the others' weights are renormalised, the value does not drop to 0.
    acc.setValueOff(Coord(1, 1, 0), 0.0f);
    const auto holed = lskit::sampleActive(grid.getConstAccessor(), p);
    ASSERT_TRUE(holed);
    double sum = 0, weight = 0;
    for (int c = 0; c < 8; ++c) {
        const int i = c & 1, j = (c >> 1) & 1, k = (c >> 2) & 1;
        if (i == 1 && j == 1 && k == 0) continue;
        const double w = (i ? 0.3 : 0.7) * (j ? 0.6 : 0.4) * (k ? 0.2 : 0.8);
        sum += w * (10 + i + 2 * j + 4 * k);
        weight += w;
    }
    EXPECT_NEAR(*holed, sum / weight, 1e-5);
    EXPECT_GE(*holed, 10.0f);
    // BoxSampler reads the hole as its value 0: the sum without renormalisation, pulled down.
    const float box = openvdb::tools::BoxSampler::sample(grid.getConstAccessor(), p);
    EXPECT_NEAR(box, sum, 1e-4);
    EXPECT_LT(box, *holed - 1.0f);
    // No active corner: no value.
    EXPECT_FALSE(lskit::sampleActive(grid.getConstAccessor(), Vec3d(5.5, 5.5, 5.5)));
    // Vector grids too.
    openvdb::Vec3fGrid vg(openvdb::Vec3f(0.0f));
    vg.tree().setValueOn(Coord(0, 0, 0), openvdb::Vec3f(1, 2, 3));
    const auto v = lskit::sampleActive(vg.getConstAccessor(), Vec3d(0.5, 0.5, 0.5));
    ASSERT_TRUE(v);
    EXPECT_NEAR((*v - openvdb::Vec3f(1, 2, 3)).length(), 0.0, 1e-6);
}

TEST(SampleActive, MeshAttributesOfAGridWithHolesAreNeverZero)
{
    // Order 4 on a band of 3: the curvature grid has holes next to the surface (operators.h).
    lskit::RasterSettings rs;
    rs.voxelSize = 0.02;
    rs.halfWidth = 3;
    const auto phi = lskit::rasterize({lskit::Sphere(0.4), lskit::Affine()}, rs);
    lskit::OperatorSettings os;
    os.scheme = lskit::Scheme::Central4;
    const auto H = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::computeOperator(*phi, lskit::Operator::MeanCurvature, os));
    ASSERT_TRUE(H);
    const lskit::Mesh mesh = lskit::meshLevelSet(*phi);
    const std::vector<float> values = lskit::sampleAtVertices(mesh, *H);
    ASSERT_EQ(values.size(), mesh.points.size());
    std::size_t finite = 0;
    for (float v : values) {
        if (std::isnan(v)) continue; // no active corner: no value, shown grey
        ++finite;
        // A sphere of radius 0.4: H = 2.5; 4th order at 20 voxels per radius is within 1 %.
        ASSERT_NEAR(v, 2.5, 0.025);
    }
    EXPECT_GT(finite, values.size() / 2);
}

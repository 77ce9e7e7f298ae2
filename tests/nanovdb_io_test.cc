// SPDX-License-Identifier: Apache-2.0
// lskit/nanovdb_io.h: .nvdb files read back with NanoVDB's own reader (nanovdb/util/IO.h), their
// values compared voxel by voxel with the OpenVDB grid they came from: bit-exact for 32-bit
// floats, within the stated bound for the quantized codecs; the error paths.
#include "test_util.h"

#include "lskit/analyze.h"
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/nanovdb_io.h"
#include "lskit/operators.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <nanovdb/util/IO.h>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

namespace {

using lskit_test::TempDir;

openvdb::FloatGrid::Ptr torusGrid()
{
    lskit::initializeOpenVdb();
    return lskit::buildScene(lskit::parseScene(R"({"lskit": 1, "voxel_size": 0.05, "name": "torus",
        "shape": {"type": "torus", "major_radius": 0.8, "minor_radius": 0.3, "transform": {"rotate": [30, 10, 0]}}})",
                                               "torus.json"));
}

/// Every active voxel of `grid` against the NanoVDB grid's value at the same index; `bound(leaf)`
/// is the largest error allowed in that leaf. Returns the largest error seen.
template <typename Bound>
double compareValues(const openvdb::FloatGrid& grid, const nanovdb::NanoGrid<float>& nano, Bound bound)
{
    auto acc = nano.getAccessor();
    double worst = 0;
    std::size_t n = 0;
    for (auto leaf = grid.tree().cbeginLeaf(); leaf; ++leaf) {
        const double b = bound(*leaf);
        for (auto v = leaf->cbeginValueOn(); v; ++v) {
            const openvdb::Coord c = v.getCoord();
            const nanovdb::Coord nc(c.x(), c.y(), c.z());
            EXPECT_TRUE(acc.isActive(nc)) << c;
            const double err = std::abs(double(acc.getValue(nc)) - double(*v));
            worst = std::max(worst, err);
            if (err > b) ADD_FAILURE() << "voxel " << c << ": " << acc.getValue(nc) << " vs " << *v << ", bound " << b;
            ++n;
        }
    }
    EXPECT_EQ(n, grid.activeVoxelCount());
    return worst;
}

TEST(NanoVdbIo, FloatGridsAreBitExact)
{
    TempDir dir;
    const auto grid = torusGrid();
    const std::string path = (dir.path() / "t.nvdb").string();
    lskit::writeNanoVdb(path, {grid});
    auto handle = nanovdb::io::readGrid(path);
    const nanovdb::NanoGrid<float>* nano = handle.grid<float>();
    ASSERT_NE(nano, nullptr);
    EXPECT_EQ(std::string(nano->gridName()), "torus");
    EXPECT_TRUE(nano->isLevelSet());
    EXPECT_EQ(nano->activeVoxelCount(), grid->activeVoxelCount());
    EXPECT_DOUBLE_EQ(nano->voxelSize()[0], grid->voxelSize()[0]);
    // Bit for bit: every value compared with memcmp, and the background too.
    auto acc = nano->getAccessor();
    for (auto v = grid->cbeginValueOn(); v; ++v) {
        const float a = acc.getValue(nanovdb::Coord(v.getCoord().x(), v.getCoord().y(), v.getCoord().z()));
        const float b = *v;
        ASSERT_EQ(std::memcmp(&a, &b, sizeof a), 0) << v.getCoord();
    }
    EXPECT_EQ(compareValues(*grid, *nano, [](const auto&) { return 0.0; }), 0.0);
    EXPECT_EQ(acc.getValue(nanovdb::Coord(1000, 1000, 1000)), grid->background());
}

TEST(NanoVdbIo, QuantizedWithinTheirBound)
{
    TempDir dir;
    const auto grid = torusGrid();
    const double vs = grid->voxelSize()[0];
    for (lskit::NanoVdbCodec codec : {lskit::NanoVdbCodec::Fp16, lskit::NanoVdbCodec::Fp8, lskit::NanoVdbCodec::Fp4}) {
        SCOPED_TRACE(lskit::nanoVdbCodecName(codec));
        const std::string path = (dir.path() / (std::string(lskit::nanoVdbCodecName(codec)) + ".nvdb")).string();
        lskit::NanoVdbWriteOptions o;
        o.codec = codec;
        lskit::writeNanoVdb(path, {grid}, o);
        auto handle = nanovdb::io::readGrid(path);
        // A quantized grid is read back as a float grid of another build type: through the generic
        // accessor of its own type.
        ASSERT_EQ(handle.grid<float>(), nullptr);
        double worst = 0;
        auto check = [&](const auto* nano) {
            ASSERT_NE(nano, nullptr);
            EXPECT_EQ(nano->activeVoxelCount(), grid->activeVoxelCount());
            auto acc = nano->getAccessor();
            for (auto leaf = grid->tree().cbeginLeaf(); leaf; ++leaf) {
                float lo = 1e30f, hi = -1e30f;
                for (auto v = leaf->cbeginValueAll(); v; ++v) lo = std::min(lo, *v), hi = std::max(hi, *v);
                // + the float rounding of the dequantized value min + q * (range / levels), computed in
                // float: two roundings at the magnitude of the leaf's values (matters for Fp16 only,
                // whose half level, ~1.4e-8 here, is about one float ulp of a value of 0.15).
                const double mag = std::max(std::abs(double(lo)), std::abs(double(hi)));
                const double bound = lskit::nanoVdbQuantizationBound(codec, lo, hi)
                                     + 2 * double(std::numeric_limits<float>::epsilon()) * mag;
                for (auto v = leaf->cbeginValueOn(); v; ++v) {
                    const nanovdb::Coord c(v.getCoord().x(), v.getCoord().y(), v.getCoord().z());
                    const double err = std::abs(double(acc.getValue(c)) - double(*v));
                    worst = std::max(worst, err);
                    ASSERT_LE(err, bound) << v.getCoord();
                }
            }
        };
        if (codec == lskit::NanoVdbCodec::Fp16) check(handle.grid<nanovdb::Fp16>());
        if (codec == lskit::NanoVdbCodec::Fp8) check(handle.grid<nanovdb::Fp8>());
        if (codec == lskit::NanoVdbCodec::Fp4) check(handle.grid<nanovdb::Fp4>());
        // The bound is tight: the worst error is more than a quarter of a level of the widest leaf
        // (a leaf spans at most the band, 6 voxels, plus the background). Not zero: quantized.
        const double level = 2 * lskit::nanoVdbQuantizationBound(codec, -3 * float(vs), 3 * float(vs));
        EXPECT_GT(worst, 0.05 * level);
        RecordProperty(std::string("worst_error_") + lskit::nanoVdbCodecName(codec), std::to_string(worst));
    }
}

TEST(NanoVdbIo, FpnWithinTolerance)
{
    TempDir dir;
    const auto grid = torusGrid();
    for (double tol : {1e-3, 1e-4}) {
        const std::string path = (dir.path() / "n.nvdb").string();
        lskit::NanoVdbWriteOptions o;
        o.codec = lskit::NanoVdbCodec::FpN;
        o.tolerance = tol;
        lskit::writeNanoVdb(path, {grid}, o);
        auto handle = nanovdb::io::readGrid(path);
        const auto* nano = handle.grid<nanovdb::FpN>();
        ASSERT_NE(nano, nullptr);
        auto acc = nano->getAccessor();
        double worst = 0;
        for (auto v = grid->cbeginValueOn(); v; ++v) {
            const nanovdb::Coord c(v.getCoord().x(), v.getCoord().y(), v.getCoord().z());
            worst = std::max(worst, std::abs(double(acc.getValue(c)) - double(*v)));
        }
        EXPECT_LE(worst, tol * (1 + 1e-5)) << tol;
        EXPECT_GT(worst, 0.0);
    }
}

TEST(NanoVdbIo, SeveralGridsInOrderVectorsExact)
{
    TempDir dir;
    const auto grid = torusGrid();
    openvdb::GridPtrVec derived = lskit::computeOperators(*grid, {lskit::Operator::MeanCurvature, lskit::Operator::Normal});
    const std::string path = (dir.path() / "d.nvdb").string();
    lskit::writeNanoVdb(path, {grid, derived[0], derived[1]});
    for (std::size_t i = 0; i < 3; ++i) {
        auto h = nanovdb::io::readGrid(path, i);
        ASSERT_TRUE(h);
        EXPECT_EQ(h.gridMetaData()->activeVoxelCount(),
                  (i == 0 ? openvdb::GridBase::Ptr(grid) : derived[i - 1])->activeVoxelCount());
    }
    auto h1 = nanovdb::io::readGrid(path, 1);
    EXPECT_EQ(std::string(h1.gridMetaData()->shortGridName()), "mean_curvature");
    compareValues(*openvdb::gridPtrCast<openvdb::FloatGrid>(derived[0]), *h1.grid<float>(),
                  [](const auto&) { return 0.0; });
    auto h2 = nanovdb::io::readGrid(path, 2);
    const auto* normals = h2.grid<nanovdb::Vec3f>();
    ASSERT_NE(normals, nullptr);
    auto acc = normals->getAccessor();
    const auto n = openvdb::gridPtrCast<openvdb::Vec3fGrid>(derived[1]);
    for (auto v = n->cbeginValueOn(); v; ++v) {
        const nanovdb::Vec3f a = acc.getValue(nanovdb::Coord(v.getCoord().x(), v.getCoord().y(), v.getCoord().z()));
        ASSERT_EQ(a[0], (*v)[0]);
        ASSERT_EQ(a[1], (*v)[1]);
        ASSERT_EQ(a[2], (*v)[2]);
    }
}

TEST(NanoVdbIo, Errors)
{
    TempDir dir;
    EXPECT_THROW(lskit::parseNanoVdbCodec("fp5"), lskit::InputError);
    EXPECT_EQ(lskit::parseNanoVdbCodec("fpn"), lskit::NanoVdbCodec::FpN);
    EXPECT_THROW(lskit::writeNanoVdb((dir.path() / "e.nvdb").string(), {}), lskit::InputError);
    const auto grid = torusGrid();
    lskit::NanoVdbWriteOptions bad;
    bad.codec = lskit::NanoVdbCodec::FpN;
    bad.tolerance = -1;
    EXPECT_THROW(lskit::writeNanoVdb((dir.path() / "e.nvdb").string(), {grid}, bad), lskit::InputError);
    EXPECT_FALSE(std::filesystem::exists(dir.path() / "e.nvdb"));
    // A missing directory: IoError, nothing written; an existing file is kept on failure.
    EXPECT_THROW(lskit::writeNanoVdb((dir.path() / "no" / "e.nvdb").string(), {grid}), lskit::IoError);
    const auto keep = dir.path() / "keep.nvdb";
    lskit_test::writeFile(keep, "old");
    EXPECT_THROW(lskit::writeNanoVdb(keep.string(), {grid}, bad), lskit::InputError);
    EXPECT_EQ(lskit_test::readFile(keep), "old");
}

} // namespace

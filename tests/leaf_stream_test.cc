// SPDX-License-Identifier: Apache-2.0
// Tests of leaf buffers written as the rasterizer makes them (lskit/leaf_stream.h): the file is
// byte for byte the one written from the values, for every codec and precision and for both
// rasterizers (one primitive; the one pass of a union, which prunes), the leaves keep their masks
// only, and what cannot stream is refused.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/leaf_stream.h"
#include "lskit/scene.h"
#include "lskit/shard.h"
#include "lskit/vdb_bytes.h"
#include "lskit/vdb_io.h"
#include "lskit/vdb_merge.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <cstring>
#include <sstream>
#include <stdexcept>
#include <string>

namespace {

std::string sceneText(const std::string& shape, double voxel = 0.02)
{
    return R"({"lskit": 1, "voxel_size": )" + std::to_string(voxel) + R"(, "half_width": 3, "name": "s", "shape": )" + shape + "}";
}

// One primitive (the sparse rasterizer); a union of overlapping parts (the union's one pass,
// pruned: its inside tiles and the leaves it drops); a point set (the same pass).
const char* kSphere = R"({"type": "sphere", "radius": 0.5, "center": [0.013, -0.02, 0.007]})";
const char* kUnion = R"({"type": "union", "children": [
    {"type": "sphere", "radius": 0.4, "center": [-0.25, 0, 0]},
    {"type": "sphere", "radius": 0.4, "center": [0.25, 0.05, 0]},
    {"type": "box", "size": [0.3, 0.9, 0.3], "center": [0, 0, 0.31]},
    {"type": "torus", "major_radius": 0.5, "minor_radius": 0.08, "transform": {"translate": [0, 0, -0.2]}}]})";
const char* kPoints = R"({"type": "spheres", "radius": 0.07, "centers": [[0, 0, 0], [0.1, 0, 0], [0.5, 0.2, 0], [-0.3, -0.3, 0.3]]})";

struct Built {
    openvdb::FloatGrid::Ptr grid;
    std::unique_ptr<lskit::LeafStream> stream;
};

Built streamedBuild(const lskit::Scene& scene, const lskit::VdbWriteOptions& wo)
{
    Built b;
    b.stream = std::make_unique<lskit::LeafStream>(wo, lskit::bandBackground(scene.voxelSize, scene.halfWidth));
    b.grid = lskit::buildScene(scene, nullptr, 0, 0, {}, {}, b.stream->sink());
    b.stream->bind(*b.grid);
    return b;
}

TEST(LeafStream, TheFileIsTheOneWrittenFromTheValues)
{
    lskit::initializeOpenVdb();
    for (const char* shape : {kSphere, kUnion, kPoints}) {
        const lskit::Scene scene = lskit::parseScene(sceneText(shape), "s.json");
        ASSERT_TRUE(lskit::buildsInOnePass(scene)) << shape;
        const openvdb::FloatGrid::Ptr plain = lskit::buildScene(scene);
        for (lskit::VdbCodec codec : {lskit::VdbCodec::Blosc, lskit::VdbCodec::Zip, lskit::VdbCodec::Active, lskit::VdbCodec::None})
            for (bool half : {false, true}) {
                SCOPED_TRACE(std::string(lskit::vdbCodecName(codec)) + (half ? " half" : "") + ": " + shape);
                lskit::VdbWriteOptions wo;
                wo.codec = codec;
                wo.half = half;
                const Built s = streamedBuild(scene, wo);
                EXPECT_GT(s.stream->takenLeaves(), 0u);
                const lskit::VdbBytes expected = lskit::writeVdbBytes({plain}, {}, wo);
                lskit::VdbWriteOptions streamed = wo;
                streamed.leaves = s.stream.get();
                const lskit::VdbBytes got = lskit::writeVdbBytes({s.grid}, {}, streamed);
                ASSERT_EQ(got.size(), expected.size());
                EXPECT_EQ(std::memcmp(got.data(), expected.data(), got.size()), 0);
                // The seekable layout too (a piece's), and the same topology in memory.
                streamed.seekable = wo.seekable = true;
                const lskit::VdbBytes expectedSeekable = lskit::writeVdbBytes({plain}, {}, wo);
                const lskit::VdbBytes gotSeekable = lskit::writeVdbBytes({s.grid}, {}, streamed);
                ASSERT_EQ(gotSeekable.size(), expectedSeekable.size());
                EXPECT_EQ(std::memcmp(gotSeekable.data(), expectedSeekable.data(), gotSeekable.size()), 0);
                EXPECT_TRUE(s.grid->tree().hasSameTopology(plain->tree()));
            }
    }
}

TEST(LeafStream, PiecesAreThePiecesWrittenFromTheValues)
{
    // A piece is built in boxes around its nodes and keeps some of their nodes (shard.h): the
    // stream keeps the bytes of those it keeps. Around the origin the union spans 8 root nodes,
    // and 3 pieces cut inside them. Each piece's file (seekable) and its split form (an MPI
    // rank's head and leaves) are the bytes written from the values.
    lskit::initializeOpenVdb();
    const lskit::Scene scene = lskit::parseScene(sceneText(kUnion, 0.01), "s.json");
    const int n = 3;
    const lskit::ShardPlan plan = lskit::planShards(scene, n);
    lskit::VdbWriteOptions wo;
    wo.seekable = true;
    for (int i = 0; i < n; ++i) {
        SCOPED_TRACE("piece " + std::to_string(i));
        const openvdb::FloatGrid::Ptr plain = lskit::buildShard(scene, plan, {i, n}, "key");
        lskit::LeafStream stream(wo, lskit::bandBackground(scene.voxelSize, scene.halfWidth));
        const openvdb::FloatGrid::Ptr g = lskit::buildShard(scene, plan, {i, n}, "key", nullptr, 0, 0, {}, {}, stream.sink());
        stream.bind(*g);
        EXPECT_GT(stream.takenLeaves(), 0u);
        lskit::VdbWriteOptions streamed = wo;
        streamed.leaves = &stream;
        const lskit::VdbBytes expected = lskit::writeVdbBytes({plain}, {}, wo);
        const lskit::VdbBytes got = lskit::writeVdbBytes({g}, {}, streamed);
        ASSERT_EQ(got.size(), expected.size());
        EXPECT_EQ(std::memcmp(got.data(), expected.data(), got.size()), 0);
        const lskit::SplitPiece a = lskit::writeSplitPiece({plain}, wo), b = lskit::writeSplitPiece({g}, streamed);
        ASSERT_EQ(b.head.size(), a.head.size());
        EXPECT_EQ(std::memcmp(b.head.data(), a.head.data(), a.head.size()), 0);
        std::ostringstream la, lb;
        a.leaves.at(0)(la);
        b.leaves.at(0)(lb);
        EXPECT_TRUE(la.str() == lb.str()) << la.str().size() << " vs " << lb.str().size() << " bytes of leaves";
    }
}

TEST(LeafStream, TheLeavesKeepTheirMasksOnly)
{
    lskit::initializeOpenVdb();
    const lskit::Scene scene = lskit::parseScene(sceneText(kUnion), "s.json");
    const openvdb::FloatGrid::Ptr plain = lskit::buildScene(scene);
    const Built s = streamedBuild(scene, {});
    std::uint64_t active = 0, withoutValues = 0;
    for (auto it = s.grid->tree().cbeginLeaf(); it; ++it) {
        if (!it->isInactive()) ++active;
        if (it->buffer().empty()) {
            ++withoutValues;
            EXPECT_FALSE(it->isInactive()) << "a leaf without active voxels keeps its values (pruning reads them)";
        }
    }
    EXPECT_EQ(withoutValues, active);
    EXPECT_EQ(s.stream->takenLeaves(), active);
    EXPECT_EQ(s.grid->activeVoxelCount(), plain->activeVoxelCount());
    // 2 KiB of values less a leaf, and the bytes held instead about a third of them (blosc).
    EXPECT_EQ(plain->memUsage() - s.grid->memUsage(), active * 512 * sizeof(float));
    EXPECT_LT(double(s.stream->bytes()), 0.6 * double(active * 512 * sizeof(float)));
}

TEST(LeafStream, ALeafWithoutActiveVoxelsKeepsItsValues)
{
    // The rasterizers make no such leaf, but a level set's pruning turns one into a tile of the
    // sign of its first value, which it must still have; it is then written from its values,
    // between the taken leaves' bytes.
    lskit::initializeOpenVdb();
    const float bg = 0.06f;
    openvdb::FloatGrid::Ptr g = openvdb::FloatGrid::create(bg);
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    g->setTransform(openvdb::math::Transform::createLinearTransform(0.02));
    auto& tree = g->tree();
    for (int i = 0; i < 8; ++i) tree.setValue(openvdb::Coord(i, 1, 2), 0.01f * float(i) - 0.03f); // an active leaf
    tree.touchLeaf(openvdb::Coord(8, 0, 0))->fill(-bg, false);                                     // an inside one
    for (int i = 0; i < 4; ++i) tree.setValue(openvdb::Coord(16 + i, 0, 0), 0.005f * float(i));    // an active one after it
    const openvdb::FloatGrid::Ptr plain = g->deepCopy();
    lskit::LeafStream stream({}, bg);
    stream.take(*tree.probeNode<lskit::RasterSettings::Int1Node>(openvdb::Coord(0)));
    stream.bind(*g);
    EXPECT_EQ(stream.takenLeaves(), 2u);
    EXPECT_FALSE(tree.probeConstLeaf(openvdb::Coord(8, 0, 0))->buffer().empty());
    EXPECT_TRUE(tree.probeConstLeaf(openvdb::Coord(0, 0, 0))->buffer().empty());
    EXPECT_EQ(tree.probeConstLeaf(openvdb::Coord(8, 0, 0))->getFirstValue(), -bg);
    lskit::VdbWriteOptions wo;
    const lskit::VdbBytes expected = lskit::writeVdbBytes({plain}, {}, wo);
    wo.leaves = &stream;
    const lskit::VdbBytes got = lskit::writeVdbBytes({g}, {}, wo);
    ASSERT_EQ(got.size(), expected.size());
    EXPECT_EQ(std::memcmp(got.data(), expected.data(), got.size()), 0);
}

TEST(LeafStream, BuildsInOnePassSaysWhichScenesCanStream)
{
    const auto onePass = [](const std::string& shape, const std::string& extra = "") {
        std::string text = sceneText(shape);
        if (!extra.empty()) text.insert(text.size() - 1, ", " + extra);
        return lskit::buildsInOnePass(lskit::parseScene(text, "s.json"));
    };
    EXPECT_TRUE(onePass(kSphere));
    EXPECT_TRUE(onePass(kUnion));
    EXPECT_TRUE(onePass(kPoints));
    EXPECT_TRUE(onePass(R"({"type": "ellipsoid", "radii": [0.5, 0.3, 0.2]})"));
    // Composites, blends, operations and warps change the rasterizer's nodes after it.
    EXPECT_FALSE(onePass(R"({"type": "difference", "children": [{"type": "sphere", "radius": 0.5}, {"type": "sphere", "radius": 0.2}]})"));
    EXPECT_FALSE(onePass(R"({"type": "union", "blend": 0.1, "children": [{"type": "sphere", "radius": 0.5}, {"type": "sphere", "radius": 0.2, "center": [0.5, 0, 0]}]})"));
    EXPECT_FALSE(onePass(R"({"type": "offset", "distance": 0.1, "child": {"type": "sphere", "radius": 0.5}})"));
    EXPECT_FALSE(onePass(R"({"type": "union", "children": [{"type": "sphere", "radius": 0.5},
        {"type": "intersection", "children": [{"type": "sphere", "radius": 0.3, "center": [0.6, 0, 0]}, {"type": "box", "size": [0.4, 0.4, 0.4], "center": [0.6, 0, 0]}]}]})"));
    // A union whose child the domain clips is composed as grids.
    EXPECT_FALSE(onePass(kUnion, R"("domain": {"min": [-1, -1, -1], "max": [0, 1, 1]})"));
}

TEST(LeafStream, ItPaysWhereLeavesAreMostlyInactive)
{
    // A narrow band around a surface fills about 40 % of its leaves; small particles whose bands
    // cover their neighbourhood fill nearly all of them, and streaming them would keep about as
    // many bytes as values.
    const auto pays = [](const std::string& shape) { return lskit::leafStreamPays(lskit::parseScene(sceneText(shape, 0.01), "s.json")); };
    EXPECT_TRUE(pays(kSphere));
    EXPECT_TRUE(pays(kUnion));
    std::string centers;
    for (int i = 0; i < 8; ++i) // (5 voxels apart: every voxel of the cloud is within 3 of a sphere)
        for (int j = 0; j < 8; ++j)
            for (int k = 0; k < 8; ++k)
                centers += std::string(centers.empty() ? "" : ", ") + "[" + std::to_string(0.05 * i) + ", " + std::to_string(0.05 * j) + ", " +
                           std::to_string(0.05 * k) + "]";
    const std::string dense = R"({"type": "spheres", "radius": 0.02, "centers": [)" + centers + "]}";
    EXPECT_FALSE(pays(dense));
    const lskit::Scene scene = lskit::parseScene(sceneText(dense, 0.01), "s.json");
    EXPECT_TRUE(lskit::buildsInOnePass(scene)) << "it could stream; it does not pay";
    const openvdb::FloatGrid::Ptr g = lskit::buildScene(scene);
    EXPECT_GT(double(g->activeVoxelCount()), 0.5 * 512 * double(g->tree().leafCount()))
        << g->activeVoxelCount() << " active voxels in " << g->tree().leafCount() << " leaves: the estimate's verdict should hold";
    // Not a one-pass scene: never.
    EXPECT_FALSE(pays(R"({"type": "difference", "children": [{"type": "sphere", "radius": 0.5}, {"type": "sphere", "radius": 0.2}]})"));
}

TEST(LeafStream, WhatCannotStreamIsRefused)
{
    lskit::initializeOpenVdb();
    // A scene that is not built in one pass.
    const lskit::Scene difference = lskit::parseScene(
        sceneText(R"({"type": "difference", "children": [{"type": "sphere", "radius": 0.5}, {"type": "sphere", "radius": 0.2}]})"), "s.json");
    lskit::LeafStream stream({}, lskit::bandBackground(difference.voxelSize, difference.halfWidth));
    EXPECT_THROW(lskit::buildScene(difference, nullptr, 0, 0, {}, {}, stream.sink()), std::invalid_argument);
    // Leaves streamed for one codec or precision, written with another.
    const lskit::Scene sphere = lskit::parseScene(sceneText(kSphere), "s.json");
    const Built s = streamedBuild(sphere, {});
    for (const auto& [codec, half] : {std::pair{lskit::VdbCodec::None, false}, std::pair{lskit::VdbCodec::Blosc, true}}) {
        lskit::VdbWriteOptions other;
        other.codec = codec;
        other.half = half;
        other.leaves = s.stream.get();
        EXPECT_THROW(lskit::writeVdbBytes({s.grid}, {}, other), std::logic_error);
    }
}

} // namespace

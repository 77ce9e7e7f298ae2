// SPDX-License-Identifier: Apache-2.0
// Tests of the structural check readVdb runs before OpenVDB reads a file (lskit/vdb_validate.h):
// valid files of both layouts pass; each length, count and offset field, corrupted, is rejected
// with a BadFileError naming the file and the byte offset of that field.
#include "test_util.h"

#include "lskit/error.h"
#include "lskit/vdb_io.h"
#include "lskit/vdb_validate.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cstdint>
#include <cstring>
#include <sstream>
#include <string>

namespace {

using lskit_test::contains;
using lskit_test::TempDir;

openvdb::FloatGrid::Ptr sphere(const std::string& name, float voxelSize = 0.25f)
{
    lskit::initializeOpenVdb();
    auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.0f, openvdb::Vec3f(0), voxelSize, 3.0f);
    g->setName(name);
    g->insertMeta("lskit_probe", openvdb::StringMetadata("abc"));
    g->insertMeta("lskit_count", openvdb::Int32Metadata(7));
    return g;
}

openvdb::MetaMap fileMetadata()
{
    openvdb::MetaMap m;
    m.insertMeta("note", openvdb::StringMetadata("hello"));
    m.insertMeta("flag", openvdb::BoolMetadata(true));
    m.insertMeta("scale", openvdb::DoubleMetadata(0.5));
    m.insertMeta("count", openvdb::Int64Metadata(3));
    m.insertMeta("corner", openvdb::Vec3IMetadata(openvdb::Vec3i(1, 2, 3)));
    m.insertMeta("xform", openvdb::Mat4DMetadata(openvdb::Mat4d::identity()));
    return m;
}

/// The bytes lskit writes (io::Stream: no grid offsets), one grid and file metadata.
std::string streamBytes(const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta = openvdb::MetaMap())
{
    std::ostringstream os(std::ios::binary);
    openvdb::io::Stream(os).write(grids, meta);
    return os.str();
}

/// The bytes io::File writes (with grid offsets).
std::string seekableBytes(const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta = openvdb::MetaMap())
{
    TempDir dir;
    const auto path = dir / "f.vdb";
    openvdb::io::File(path.string()).write(grids, meta);
    return lskit_test::readFile(path);
}

/// Offset of the length field of the first length-prefixed string `s` at or after `from`.
std::size_t stringField(const std::string& bytes, const std::string& s, std::size_t from = 0)
{
    std::string prefixed(4, '\0');
    const auto n = std::uint32_t(s.size());
    std::memcpy(&prefixed[0], &n, 4);
    prefixed += s;
    const std::size_t at = bytes.find(prefixed, from);
    if (at == std::string::npos) throw std::runtime_error("test: no string \"" + s + "\" in the file");
    return at;
}

template <typename T>
void put(std::string& bytes, std::size_t at, T v)
{
    std::memcpy(&bytes[at], &v, sizeof(T));
}

template <typename T>
T get(const std::string& bytes, std::size_t at)
{
    T v;
    std::memcpy(&v, &bytes[at], sizeof(T));
    return v;
}

/// Writes `bytes`, runs the check and returns its message; fails the test when it passes or
/// throws anything but a BadFileError for that file.
std::string rejection(const std::string& bytes)
{
    TempDir dir;
    const auto path = dir / "bad.vdb";
    lskit_test::writeFile(path, bytes);
    try {
        lskit::validateVdbLayout(path.string());
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), path.string());
        std::string what = e.what();
        EXPECT_EQ(what.rfind(path.string() + ": ", 0), 0u) << what;
        return what.substr(path.string().size() + 2);
    }
    ADD_FAILURE() << "the check accepted the file";
    return {};
}

std::string atByte(std::size_t offset) { return "truncated or corrupt VDB file: at byte " + std::to_string(offset) + ": "; }

TEST(VdbValidate, ValidFilesOfBothLayoutsPassAndRead)
{
    const auto a = sphere("a"), b = sphere("b");
    auto instance = openvdb::FloatGrid::create(a->treePtr()); // shares a's tree: written as an instance
    instance->setName("a_instance");
    TempDir dir;
    for (const bool seekable : {false, true}) {
        SCOPED_TRACE(seekable ? "io::File layout" : "io::Stream layout");
        const std::string bytes = seekable ? seekableBytes({a, b, instance}, fileMetadata())
                                           : streamBytes({a, b, instance}, fileMetadata());
        ASSERT_EQ(bytes[20], seekable ? 1 : 0) << "the grid-offsets flag";
        const auto path = dir / "ok.vdb";
        lskit_test::writeFile(path, bytes);
        EXPECT_NO_THROW(lskit::validateVdbLayout(path.string()));
        const lskit::VdbContents c = lskit::readVdb(path.string());
        EXPECT_EQ(c.grids.size(), 3u);
        ASSERT_TRUE(c.metadata);
        EXPECT_EQ(c.metadata->metaValue<std::string>("note"), "hello");
    }
}

TEST(VdbValidate, EveryCutInsideTheCheckedPartIsRejected)
{
    // The check covers the header, the metadata, the descriptor, the grid's transform and the
    // root node's counts: a file cut anywhere in that part must be rejected by the check itself.
    const std::string bytes = streamBytes({sphere("a")}, fileMetadata());
    const std::size_t mapName = stringField(bytes, "UniformScaleMap", stringField(bytes, "lskit_probe"));
    // map name, map (5 Vec3d), buffer count, background (float), tile and child counts
    const std::size_t checkedEnd = mapName + 4 + 15 + 120 + 4 + 4 + 8;
    ASSERT_EQ(get<std::uint32_t>(bytes, checkedEnd - 8), 0u) << "tiles";
    ASSERT_GT(get<std::uint32_t>(bytes, checkedEnd - 4), 0u) << "children";
    for (std::size_t cut = 0; cut < checkedEnd; ++cut) {
        SCOPED_TRACE("cut at " + std::to_string(cut));
        const std::string message = rejection(bytes.substr(0, cut));
        EXPECT_TRUE(contains(message, "not a VDB file") || contains(message, "truncated or corrupt VDB file: at byte "))
            << message;
    }
    // Cut after the counts, the children do not fit.
    EXPECT_TRUE(contains(rejection(bytes.substr(0, checkedEnd)), atByte(checkedEnd - 8) + "the root node of grid \"a\" claims 0 tiles and "));
    TempDir dir;
    lskit_test::writeFile(dir / "whole.vdb", bytes);
    EXPECT_NO_THROW(lskit::validateVdbLayout((dir / "whole.vdb").string()));
}

TEST(VdbValidate, RootNodeCountsMustFitInTheFile)
{
    // OpenVDB loops over the root's tile and child counts without checking the stream (a fuzzed
    // count of 5.8e8 tiles took 40 s); each tile needs 12 + 4 + 1 bytes, each child at least its
    // origin and two 32^3-bit masks.
    std::string bytes = streamBytes({sphere("a")});
    const std::size_t counts = stringField(bytes, "UniformScaleMap") + 4 + 15 + 120 + 4 + 4;
    const auto children = get<std::uint32_t>(bytes, counts + 4);
    put<std::uint32_t>(bytes, counts, 1000000u);
    const std::string m = rejection(bytes);
    EXPECT_TRUE(contains(m, atByte(counts) + "the root node of grid \"a\" claims 1000000 tiles and " + std::to_string(children)
                                + " child nodes, which need at least " + std::to_string(1000000 * 17 + children * (12 + 8192))
                                + " bytes"))
        << m;
}

TEST(VdbValidate, HugeStringLengthsAreRejectedAtTheirOffset)
{
    std::string bytes = streamBytes({sphere("a")}, fileMetadata());
    {
        std::string bad = bytes;
        const std::size_t at = stringField(bad, "note"); // a file metadata name
        put<std::uint32_t>(bad, at, 0xfffffff0u);
        const std::string m = rejection(bad);
        EXPECT_TRUE(contains(m, atByte(at) + "the name of item 4 of the file metadata is 4294967280 bytes long")) << m;
    }
    {
        std::string bad = bytes;
        const std::size_t at = stringField(bad, "Tree_float_5_4_3"); // the grid's type name
        put<std::uint32_t>(bad, at, std::uint32_t(bad.size()));
        const std::string m = rejection(bad);
        EXPECT_TRUE(contains(m, atByte(at) + "the type name of grid \"a\" is " + std::to_string(bad.size()) + " bytes long"))
            << m;
    }
    {
        std::string bad = bytes;
        const std::size_t at = stringField(bad, "lskit_probe") + 4 + 11 + 4 + 6; // after name and "string"
        ASSERT_EQ(get<std::uint32_t>(bad, at), 3u);
        put<std::uint32_t>(bad, at, 0x7fffffffu);
        const std::string m = rejection(bad);
        EXPECT_TRUE(contains(m, atByte(at) + "item \"lskit_probe\" of the metadata of grid \"a\" (type \"string\") "
                                             "declares a value of 2147483647 bytes"))
            << m;
    }
}

TEST(VdbValidate, TypedValueSizeMustMatchItsType)
{
    std::string bad = streamBytes({sphere("a")});
    const std::size_t at = stringField(bad, "lskit_count") + 4 + 11 + 4 + 5; // after name and "int32"
    ASSERT_EQ(get<std::uint32_t>(bad, at), 4u);
    put<std::uint32_t>(bad, at, 5u);
    const std::string m = rejection(bad);
    EXPECT_TRUE(contains(m, atByte(at)) && contains(m, "declares a value of 5 bytes; a int32 value has 4")) << m;
}

TEST(VdbValidate, ImpossibleCountsAreRejected)
{
    const std::string bytes = streamBytes({sphere("a")});
    const std::size_t metaCount = 8 + 4 + 8 + 1 + 36; // after magic, version, library version, flag, UUID
    ASSERT_EQ(get<std::uint32_t>(bytes, metaCount), 0u);
    {
        std::string bad = bytes;
        put<std::uint32_t>(bad, metaCount, 0x40000000u);
        const std::string m = rejection(bad);
        EXPECT_TRUE(contains(m, atByte(metaCount) + "the file metadata claims 1073741824 items")) << m;
    }
    const std::size_t gridCount = metaCount + 4;
    ASSERT_EQ(get<std::int32_t>(bytes, gridCount), 1);
    {
        std::string bad = bytes;
        put<std::int32_t>(bad, gridCount, 0x7fffffff);
        const std::string m = rejection(bad);
        EXPECT_TRUE(contains(m, atByte(gridCount) + "the file claims 2147483647 grids")) << m;
        put<std::int32_t>(bad, gridCount, -3);
        EXPECT_TRUE(contains(rejection(bad), atByte(gridCount) + "a negative grid count (-3)"));
    }
}

TEST(VdbValidate, HeaderFields)
{
    const std::string bytes = streamBytes({sphere("a")});
    {
        std::string bad = bytes;
        put<std::uint32_t>(bad, 8, openvdb::OPENVDB_FILE_VERSION + 1);
        EXPECT_TRUE(contains(rejection(bad), atByte(8) + "file format version 225 is newer than"));
        put<std::uint32_t>(bad, 8, 220);
        EXPECT_TRUE(contains(rejection(bad), atByte(8) + "file format version 220 is older than 221"));
        put<std::uint32_t>(bad, 8, 1);
        EXPECT_TRUE(contains(rejection(bad), atByte(8) + "file format version 1 is older than 221"));
    }
    {
        std::string bad = bytes;
        bad[21 + 13] = ' '; // the second hyphen of the UUID
        EXPECT_TRUE(contains(rejection(bad), atByte(34) + "the file's UUID is not 36 hexadecimal digits"));
    }
    {
        std::string bad = bytes;
        bad[0] = 'X';
        EXPECT_EQ(rejection(bad), "not a VDB file");
    }
}

TEST(VdbValidate, GridOffsetsMustLieInTheFileAndInOrder)
{
    const std::string bytes = seekableBytes({sphere("a"), sphere("b")});
    const std::size_t offsets = stringField(bytes, "Tree_float_5_4_3") + 4 + 16 + 4; // after the type, parent ""
    const auto gridPos = get<std::int64_t>(bytes, offsets), blockPos = get<std::int64_t>(bytes, offsets + 8),
               endPos = get<std::int64_t>(bytes, offsets + 16);
    ASSERT_EQ(std::size_t(gridPos), offsets + 24);
    ASSERT_LT(gridPos, blockPos);
    ASSERT_LT(blockPos, endPos);
    {
        std::string bad = bytes;
        put<std::int64_t>(bad, offsets, std::int64_t(bytes.size()) + 100);
        EXPECT_TRUE(contains(rejection(bad), atByte(offsets) + "grid \"a\" starts at byte "));
        put<std::int64_t>(bad, offsets, 3);
        EXPECT_TRUE(contains(rejection(bad), atByte(offsets) + "grid \"a\" starts at byte 3,"));
    }
    {
        std::string bad = bytes;
        put<std::int64_t>(bad, offsets + 16, std::int64_t(1) << 40);
        EXPECT_TRUE(contains(rejection(bad), atByte(offsets + 16) + "grid \"a\" ends at byte 1099511627776"));
    }
    {
        std::string bad = bytes;
        put<std::int64_t>(bad, offsets + 8, endPos + 1);
        EXPECT_TRUE(contains(rejection(bad), atByte(offsets + 8) + "grid \"a\" has its data at byte "));
    }
    {
        // A metadata length that fits in the file but not in the grid's part before its data.
        std::string bad = bytes;
        const std::size_t at = stringField(bad, "lskit_probe") + 4 + 11 + 4 + 6;
        put<std::uint32_t>(bad, at, std::uint32_t(blockPos - std::int64_t(at)));
        const std::string m = rejection(bad);
        EXPECT_TRUE(contains(m, atByte(at)) && contains(m, "remain in grid \"a\" (bytes ")) << m;
    }
    {
        // The second grid is checked too (found through the first one's end offset).
        std::string bad = bytes;
        const std::size_t second = stringField(bad, "lskit_probe", std::size_t(endPos));
        put<std::uint32_t>(bad, second, 0xffffff00u);
        EXPECT_TRUE(contains(rejection(bad), atByte(second) + "the name of item "));
    }
}

TEST(VdbValidate, DelayedLoadMetadataCountsAreBounded)
{
    // OpenVDB writes per-grid "file_delayed_load" metadata (a leaf count, a mask, leaf sizes) and
    // allocates from its count and its blosc headers before reading them.
    const auto grid = sphere("a", 0.04f); // enough leaves for a blosc-compressed mask
    ASSERT_GT(grid->tree().leafCount(), 128u);
    const std::string bytes = streamBytes({grid});
    const std::size_t type = stringField(bytes, "__delayedload");
    const std::size_t size = type + 4 + 13, count = size + 4, maskBytes = count + 4;
    ASSERT_GT(get<std::uint32_t>(bytes, size), 12u);
    {
        std::string bad = bytes;
        put<std::uint32_t>(bad, count, 0xfffffff0u);
        EXPECT_TRUE(contains(rejection(bad), atByte(count) + "item \"file_delayed_load\" of the metadata of grid \"a\" "
                                                             "(type \"__delayedload\"): a leaf count of 4294967280"));
    }
    {
        std::string bad = bytes;
        put<std::uint32_t>(bad, maskBytes, 5u);
        EXPECT_TRUE(contains(rejection(bad), "the compressed mask block is 5 bytes, shorter than a blosc header"));
    }
    {
        std::string bad = bytes;
        ASSERT_GT(get<std::uint32_t>(bytes, maskBytes), 16u) << "expected a blosc-compressed mask";
        put<std::uint32_t>(bad, maskBytes + 4 + 4, 1u << 30); // the block's uncompressed size
        EXPECT_TRUE(contains(rejection(bad), atByte(maskBytes + 4) + "item \"file_delayed_load\""));
    }
}

} // namespace

// SPDX-License-Identifier: Apache-2.0
// Tests of the content UUID (lskit/content_uuid.h) and of reproducible .vdb files (vdb_io.h).
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/content_uuid.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>

#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace {

std::string digestHex(const lskit::ContentDigest& d)
{
    std::uint8_t b[16];
    d.digest(b);
    std::string s;
    const char* hex = "0123456789abcdef";
    for (std::uint8_t v : b) s += std::string{hex[v >> 4], hex[v & 15]};
    return s;
}

std::vector<char> randomBytes(std::size_t n, unsigned seed)
{
    std::mt19937 rng(seed);
    std::vector<char> v(n);
    for (char& c : v) c = char(rng() & 0xff);
    return v;
}

TEST(ContentDigest, DoesNotDependOnHowTheBytesAreSplit)
{
    const std::vector<char> bytes = randomBytes(10007, 1);
    lskit::ContentDigest whole;
    whole.update(bytes.data(), bytes.size());
    std::mt19937 rng(2);
    for (int trial = 0; trial < 20; ++trial) {
        lskit::ContentDigest parts;
        for (std::size_t i = 0; i < bytes.size();) {
            const std::size_t n = std::min<std::size_t>(bytes.size() - i, rng() % 70);
            parts.update(bytes.data() + i, n);
            i += n;
        }
        EXPECT_EQ(digestHex(parts), digestHex(whole)) << "trial " << trial;
    }
}

TEST(ContentDigest, ChangesWithEveryBitLengthAndOrder)
{
    const std::vector<char> bytes = randomBytes(1000, 3);
    lskit::ContentDigest ref;
    ref.update(bytes.data(), bytes.size());
    const std::string r = digestHex(ref);
    // Each single-bit flip at a few positions (in a full stripe and in the tail) changes it.
    for (std::size_t pos : {std::size_t(0), std::size_t(31), std::size_t(32), std::size_t(500), std::size_t(999)})
        for (int bit = 0; bit < 8; ++bit) {
            std::vector<char> b = bytes;
            b[pos] = char(b[pos] ^ (1 << bit));
            lskit::ContentDigest d;
            d.update(b.data(), b.size());
            EXPECT_NE(digestHex(d), r) << "byte " << pos << " bit " << bit;
        }
    lskit::ContentDigest shorter, zeros1, zeros2;
    shorter.update(bytes.data(), bytes.size() - 1);
    EXPECT_NE(digestHex(shorter), r);
    const std::vector<char> z(64, 0);
    zeros1.update(z.data(), 63);
    zeros2.update(z.data(), 64);
    EXPECT_NE(digestHex(zeros1), digestHex(zeros2)); // trailing zeros count
}

TEST(ContentUuid, IsAVersionFiveRfc4122Uuid)
{
    std::uint8_t d[16] = {1, 2, 3};
    const std::string u = lskit::contentUuid(d);
    EXPECT_TRUE(std::regex_match(u, std::regex("[0-9a-f]{8}-[0-9a-f]{4}-5[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}"))) << u;
    EXPECT_EQ(lskit::contentUuid(d), u);
    d[15] = 1;
    EXPECT_NE(lskit::contentUuid(d), u);
}

openvdb::FloatGrid::Ptr sphereGrid(double r)
{
    lskit::initializeOpenVdb();
    const std::string text = R"({"lskit": 1, "voxel_size": 0.05, "half_width": 3, "name": "surface",
        "shape": {"type": "sphere", "radius": )" + std::to_string(r) + "}}";
    return lskit::buildScene(lskit::parseScene(text, "sphere.json"));
}

std::string written(const openvdb::GridCPtrVec& grids, const lskit::VdbWriteOptions& o = {})
{
    std::ostringstream os(std::ios::binary);
    lskit::writeVdbStream(os, grids, openvdb::MetaMap(), o);
    return os.str();
}

/// The 36-character UUID after the 21 fixed header bytes.
std::string headerUuid(const std::string& file) { return file.substr(21, 36); }

TEST(ReproducibleVdb, TwoWritesGiveTheSameBytesAndTheUuidFollowsTheContent)
{
    const auto g = sphereGrid(0.5);
    const std::string a = written({g}), b = written({g});
    ASSERT_GT(a.size(), 100u);
    EXPECT_TRUE(a == b) << "two writes of the same grid differ";
    // The UUID is the content UUID of every byte but itself.
    lskit::ContentDigest d;
    d.update(a.data(), 21);
    d.update(a.data() + 57, a.size() - 57);
    std::uint8_t digest[16];
    d.digest(digest);
    EXPECT_EQ(headerUuid(a), lskit::contentUuid(digest));
    // Another grid, another codec, half floats: other UUIDs.
    const auto g2 = sphereGrid(0.55);
    lskit::VdbWriteOptions zip, half;
    zip.codec = lskit::VdbCodec::None;
    half.half = true;
    const std::string other = written({g2}), none = written({g}, zip), halfBytes = written({g}, half);
    EXPECT_NE(headerUuid(other), headerUuid(a));
    EXPECT_NE(headerUuid(none), headerUuid(a));
    EXPECT_NE(headerUuid(halfBytes), headerUuid(a));
    // A shared tree goes through OpenVDB's writer (ours otherwise): still reproducible.
    openvdb::GridBase::Ptr twin = g->copyGrid();
    twin->setName("twin");
    const std::string s1 = written({g, twin}), s2 = written({g, twin});
    EXPECT_TRUE(s1 == s2);
}

TEST(ReproducibleVdb, OpenVdbReadsTheFileAndItsUuid)
{
    const auto g = sphereGrid(0.5);
    const std::string a = written({g});
    std::istringstream is(a, std::ios::binary);
    openvdb::io::Stream s(is);
    openvdb::GridPtrVecPtr grids = s.getGrids();
    ASSERT_TRUE(grids && grids->size() == 1);
    EXPECT_EQ((*grids)[0]->activeVoxelCount(), g->activeVoxelCount());
    // A file on disk too, through io::File (which parses the UUID with boost's reader).
    lskit_test::TempDir dir;
    const std::string path = (dir.path() / "s.vdb").string();
    lskit::writeVdb(path, {g});
    EXPECT_EQ(lskit_test::readFile(path), a);
    openvdb::io::File f(path);
    f.open(false);
    EXPECT_EQ(f.getUniqueTag(), headerUuid(a));
    f.close();
}

TEST(ReproducibleVdb, TwoCliBuildsAreByteIdentical)
{
    lskit_test::TempDir dir;
    const std::string scene = lskit_test::sourcePath("data/scenes/classic_csg.json").string();
    const auto one = dir.path() / "one.vdb", two = dir.path() / "two.vdb";
    for (const auto& p : {one, two}) {
        const auto r = lskit_test::runCli({"build", scene, "-o", p.string(), "-q", "--fog", "--grids", "normal"});
        ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    }
    EXPECT_TRUE(lskit_test::readFile(one) == lskit_test::readFile(two));
}

} // namespace

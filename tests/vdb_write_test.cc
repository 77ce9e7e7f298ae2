// SPDX-License-Identifier: Apache-2.0
// Tests of the .vdb writer's options and conventions (lskit/vdb_io.h): the parallel writer gives
// OpenVDB's own bytes for every codec and for half floats, every grid carries OpenVDB's statistics
// metadata, fog volumes, and the files read back with OpenVDB (also with delayed loading) and with
// pyopenvdb.
#include "test_util.h"

#include "lskit/error.h"
#include "lskit/rasterize.h"
#include "lskit/vdb_bytes.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>
#include <openvdb/math/Half.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

namespace {

using lskit::VdbCodec;
using lskit_test::TempDir;

openvdb::FloatGrid::Ptr sphereGrid(double voxelSize, const std::string& name = "surface")
{
    lskit::initializeOpenVdb();
    lskit::RasterSettings s;
    s.voxelSize = voxelSize;
    s.halfWidth = 3;
    auto g = lskit::rasterize({lskit::Sphere(0.5), lskit::Affine()}, s);
    g->setName(name);
    g->setCreator("lskit test");
    return g;
}

const VdbCodec kCodecs[] = {VdbCodec::Blosc, VdbCodec::Zip, VdbCodec::Active, VdbCodec::None};

std::uint32_t flagsOf(VdbCodec c)
{
    using namespace openvdb::io;
    switch (c) {
    case VdbCodec::Blosc: return COMPRESS_BLOSC | COMPRESS_ACTIVE_MASK;
    case VdbCodec::Zip: return COMPRESS_ZIP | COMPRESS_ACTIVE_MASK;
    case VdbCodec::Active: return COMPRESS_ACTIVE_MASK;
    case VdbCodec::None: return COMPRESS_NONE;
    }
    return 0;
}

} // namespace

TEST(VdbWrite, CodecNamesRoundTripAndBadNameIsInputError)
{
    for (VdbCodec c : kCodecs) EXPECT_EQ(lskit::parseVdbCodec(lskit::vdbCodecName(c)), c);
    EXPECT_THROW(lskit::parseVdbCodec("lz4"), lskit::InputError);
}

TEST(VdbWrite, TopologyAndVoxelBytesAreOpenVdbsOwnForEveryCodecAndHalf)
{
    // Everything from the transform on (transform, topology, every leaf buffer) must be the bytes
    // OpenVDB's serial io::Stream writes; before it, the header (apart from the random UUID) and the
    // metadata differ only by the optional file_delayed_load entry that lskit leaves out.
    auto a = sphereGrid(1.0 / 64, "surface");
    auto b = sphereGrid(1.0 / 40, "second");
    for (VdbCodec c : kCodecs)
        for (bool half : {false, true}) {
            std::ostringstream ref(std::ios::binary), ours(std::ios::binary);
            {
                openvdb::GridBase::Ptr ca = a->copyGrid(), cb = b->copyGrid();
                ca->setSaveFloatAsHalf(half);
                cb->setSaveFloatAsHalf(half);
                openvdb::io::Stream s(ref);
                s.setCompression(flagsOf(c));
                s.write({ca, cb});
            }
            lskit::VdbWriteOptions o;
            o.codec = c;
            o.half = half;
            lskit::writeVdbStream(ours, {a, b}, openvdb::MetaMap(), o);
            const std::string R = ref.str(), O = ours.str();
            const std::string what = std::string(lskit::vdbCodecName(c)) + (half ? " half" : "");
            ASSERT_GT(O.size(), 1000u) << what;
            EXPECT_EQ(R.substr(0, 21), O.substr(0, 21)) << what << ": header";
            // Grid by grid: from the transform's map type name to the next grid (or the end).
            const std::string key = "UniformScaleMap";
            std::size_t r0 = R.find(key), o0 = O.find(key);
            ASSERT_NE(r0, std::string::npos);
            ASSERT_NE(o0, std::string::npos);
            const std::size_t r1 = R.find(key, r0 + 1), o1 = O.find(key, o0 + 1);
            ASSERT_NE(r1, std::string::npos) << what;
            ASSERT_NE(o1, std::string::npos) << what;
            // Grid 1's tail runs up to grid 2's descriptor, which starts with its name "second".
            const std::size_t rEnd = R.find("second", r0), oEnd = O.find("second", o0);
            EXPECT_TRUE(R.compare(r0, rEnd - r0, O, o0, oEnd - o0) == 0) << what << ": first grid's data";
            EXPECT_TRUE(R.compare(r1, std::string::npos, O, o1, std::string::npos) == 0) << what << ": second grid";
        }
}

TEST(VdbWrite, BytesInMemoryAreTheFilesBytesInBothLayouts)
{
    // writeVdbBytes() (the MPI ranks' pieces) and writeVdb() (a file) give the same bytes, the
    // content UUID included, in the standard and the seekable layout; writeVdbStream() too.
    auto g = sphereGrid(1.0 / 50);
    auto fog = lskit::makeFogVolume(*g);
    TempDir dir;
    for (VdbCodec c : {VdbCodec::Blosc, VdbCodec::None})
        for (bool seekable : {false, true}) {
            const std::string what = std::string(lskit::vdbCodecName(c)) + (seekable ? " seekable" : "");
            lskit::VdbWriteOptions o;
            o.codec = c;
            o.seekable = seekable;
            const std::string path = (dir / "f.vdb").string();
            lskit::writeVdb(path, {g, fog}, openvdb::MetaMap(), o);
            const std::string file = lskit_test::readFile(path);
            const lskit::VdbBytes mem = lskit::writeVdbBytes({g, fog}, openvdb::MetaMap(), o);
            ASSERT_EQ(mem.size(), file.size()) << what;
            EXPECT_TRUE(std::string(mem.data(), mem.size()) == file) << what;
            std::ostringstream os(std::ios::binary);
            lskit::writeVdbStream(os, {g, fog}, openvdb::MetaMap(), o);
            EXPECT_TRUE(os.str() == file) << what << ": writeVdbStream";
        }
}

TEST(VdbWrite, MappedBufferGrowsKeepsItsBytesAndPatchesInPlace)
{
    // Past its reservation the mapping grows (mremap) without losing what was written; a seek
    // back overwrites in place and the size stays the highest position reached.
    lskit::MappedWriteBuf buf(1 << 20);
    std::ostream os(&buf);
    std::string block(1000, '\0');
    for (int i = 0; i < 5000; ++i) { // 5 MB in blocks of 1000 bytes, byte k of block i = (i + k) mod 251
        for (int k = 0; k < 1000; ++k) block[std::size_t(k)] = char((i + k) % 251);
        os.write(block.data(), std::streamsize(block.size()));
    }
    os.put('!');
    ASSERT_TRUE(os.good());
    EXPECT_EQ(std::size_t(os.tellp()), 5000001u);
    os.seekp(123456);
    os.write("patch", 5);
    EXPECT_EQ(std::size_t(os.tellp()), 123461u);
    os.seekp(0, std::ios::end);
    EXPECT_EQ(std::size_t(os.tellp()), 5000001u);
    EXPECT_EQ(buf.size(), 5000001u);
    std::size_t wrong = 0;
    for (std::size_t p = 0; p < 5000000; ++p) {
        const char want = p >= 123456 && p < 123461 ? "patch"[p - 123456] : char((p / 1000 + p % 1000) % 251);
        wrong += buf.data()[p] != want;
    }
    EXPECT_EQ(wrong, 0u);
    EXPECT_EQ(buf.data()[5000000], '!');
    os.seekp(5000002); // beyond what was written: refused
    EXPECT_TRUE(os.fail());
    const lskit::VdbBytes taken = lskit::VdbBytes::take(buf);
    EXPECT_EQ(taken.size(), 5000001u);
    EXPECT_EQ(buf.size(), 0u);
}

TEST(VdbWrite, EveryCodecReadsBackWithStatisticsMetadata)
{
    auto g = sphereGrid(1.0 / 50);
    auto fog = lskit::makeFogVolume(*g);
    TempDir dir;
    for (VdbCodec c : kCodecs)
        for (bool half : {false, true}) {
            const std::string what = std::string(lskit::vdbCodecName(c)) + (half ? " half" : "");
            const std::string path = (dir / ("t_" + std::string(lskit::vdbCodecName(c)) + (half ? "_half" : "") + ".vdb")).string();
            lskit::VdbWriteOptions o;
            o.codec = c;
            o.half = half;
            lskit::writeVdb(path, {g, fog}, openvdb::MetaMap(), o);
            EXPECT_FALSE(g->saveFloatAsHalf()) << "the caller's grid was modified";
            for (bool delayed : {false, true}) {
                openvdb::io::File f(path);
                f.setCopyMaxBytes(0);
                f.open(delayed);
                openvdb::GridPtrVecPtr grids = f.getGrids();
                openvdb::GridPtrVecPtr metaOnly = f.readAllGridMetadata();
                f.close();
                ASSERT_EQ(grids->size(), 2u) << what;
                const std::pair<openvdb::FloatGrid::Ptr, openvdb::FloatGrid::Ptr> pairs[] = {
                    {g, openvdb::gridPtrCast<openvdb::FloatGrid>((*grids)[0])},
                    {fog, openvdb::gridPtrCast<openvdb::FloatGrid>((*grids)[1])}};
                int k = 0;
                for (const auto& [want, got] : pairs) {
                    ASSERT_TRUE(got) << what << ": not a float grid";
                    EXPECT_EQ(got->getName(), want->getName());
                    EXPECT_EQ(got->getGridClass(), want->getGridClass());
                    EXPECT_EQ(got->saveFloatAsHalf(), half);
                    EXPECT_TRUE(got->tree().hasSameTopology(want->tree())) << what;
                    EXPECT_EQ(got->activeVoxelCount(), want->activeVoxelCount());
                    // Values as written: exact, or within half's rounding (2⁻¹¹ relative, normal range).
                    double worst = 0;
                    auto acc = got->getConstAccessor();
                    for (auto it = want->cbeginValueAll(); it; ++it) {
                        if (!it.isVoxelValue()) continue;
                        const float w = *it, v = acc.getValue(it.getCoord());
                        const double err = std::abs(double(v) - double(w));
                        const double bound = half ? std::ldexp(std::abs(double(w)), -11) + 6.0e-8 : 0.0;
                        worst = std::max(worst, err - bound);
                    }
                    EXPECT_LE(worst, 0.0) << what << " grid " << k;
                    // OpenVDB's statistics metadata, also in a metadata-only read.
                    const openvdb::GridBase::Ptr m = (*metaOnly)[k];
                    const openvdb::CoordBBox bb = want->evalActiveVoxelBoundingBox();
                    auto bmin = m->getMetadata<openvdb::Vec3IMetadata>("file_bbox_min");
                    auto bmax = m->getMetadata<openvdb::Vec3IMetadata>("file_bbox_max");
                    auto count = m->getMetadata<openvdb::Int64Metadata>("file_voxel_count");
                    auto mem = m->getMetadata<openvdb::Int64Metadata>("file_mem_bytes");
                    auto comp = m->getMetadata<openvdb::StringMetadata>("file_compression");
                    ASSERT_TRUE(bmin && bmax && count && mem && comp) << what;
                    EXPECT_EQ(openvdb::Coord(bmin->value()), bb.min());
                    EXPECT_EQ(openvdb::Coord(bmax->value()), bb.max());
                    EXPECT_EQ(count->value(), openvdb::Int64(want->activeVoxelCount()));
                    EXPECT_GT(mem->value(), 0);
                    EXPECT_EQ(comp->value(), openvdb::io::compressionToString(
                                                 flagsOf(c) & (want->getGridClass() == openvdb::GRID_UNKNOWN
                                                                   ? ~0u
                                                                   : ~std::uint32_t(openvdb::io::COMPRESS_ZIP))));
                    ++k;
                }
            }
        }
}

TEST(VdbWrite, FogVolumeIsADensityRampOfTheLevelSet)
{
    auto g = sphereGrid(1.0 / 40);
    auto fog = lskit::makeFogVolume(*g, "density");
    EXPECT_EQ(fog->getName(), "density");
    EXPECT_EQ(fog->getGridClass(), openvdb::GRID_FOG_VOLUME);
    EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET) << "the level set was changed";
    EXPECT_EQ(fog->background(), 0.0f);
    EXPECT_EQ(fog->voxelSize(), g->voxelSize());
    const float w = g->background(); // the ramp's depth: the inner half of the band
    auto ls = g->getConstAccessor();
    auto fa = fog->getConstAccessor();
    int inside = 0;
    for (auto it = g->cbeginValueOn(); it; ++it) {
        const float phi = *it, d = fa.getValue(it.getCoord());
        if (phi > 0) {
            EXPECT_EQ(d, 0.0f);
            EXPECT_FALSE(fa.isValueOn(it.getCoord()));
        } else if (phi < 0) {
            EXPECT_NEAR(d, -phi / w, 1e-6);
            EXPECT_TRUE(fa.isValueOn(it.getCoord()));
            ++inside;
        }
    }
    EXPECT_GT(inside, 100);
    // Deep inside (a tile of the level set at −background) the density is 1, outside 0.
    EXPECT_EQ(fa.getValue(openvdb::Coord(0, 0, 0)), 1.0f);
    EXPECT_TRUE(fa.isValueOn(openvdb::Coord(0, 0, 0)));
    EXPECT_LT(ls.getValue(openvdb::Coord(0, 0, 0)), 0.0f);
    EXPECT_EQ(fa.getValue(openvdb::Coord(40, 40, 40)), 0.0f);
    EXPECT_FALSE(fa.isValueOn(openvdb::Coord(40, 40, 40)));
    for (auto it = fog->cbeginValueOn(); it; ++it) {
        EXPECT_GE(*it, 0.0f);
        EXPECT_LE(*it, 1.0f);
    }
}

TEST(VdbWrite, PyopenvdbReadsLevelSetFogAndHalfValues)
{
    if (std::system("/usr/bin/python3 -c 'import pyopenvdb' >/dev/null 2>&1") != 0)
        GTEST_SKIP() << "pyopenvdb is not installed";
    auto g = sphereGrid(1.0 / 32);
    auto fog = lskit::makeFogVolume(*g);
    TempDir dir;
    const std::string path = (dir / "both.vdb").string();
    lskit::VdbWriteOptions o;
    o.half = true;
    lskit::writeVdb(path, {g, fog}, openvdb::MetaMap(), o);
    // Expected values (as written, i.e. rounded to half) at a few voxels, checked from Python.
    std::ostringstream expect;
    expect.precision(9);
    auto ga = g->getConstAccessor();
    auto fa = fog->getConstAccessor();
    for (const openvdb::Coord& c : {openvdb::Coord(16, 0, 0), openvdb::Coord(15, 1, 0), openvdb::Coord(0, 0, 17),
                                    openvdb::Coord(0, 0, 0)}) {
        expect << c.x() << "," << c.y() << "," << c.z() << "," << float(openvdb::math::half(ga.getValue(c))) << ","
               << float(openvdb::math::half(fa.getValue(c))) << ";";
    }
    const std::string script = (dir / "check.py").string();
    {
        std::ofstream py(script);
        py << "import sys, pyopenvdb as vdb\n"
              "grids, meta = vdb.readAll(sys.argv[1])\n"
              "names = [g.name for g in grids]\n"
              "assert names == ['surface', 'density'], names\n"
              "ls, fog = grids\n"
              "assert ls.gridClass == vdb.GridClass.LEVEL_SET, ls.gridClass\n"
              "assert fog.gridClass == vdb.GridClass.FOG_VOLUME, fog.gridClass\n"
              "assert ls.valueTypeName == 'float' and fog.valueTypeName == 'float'\n"
              "assert ls.saveFloatAsHalf and fog.saveFloatAsHalf\n"
              "for name in ('file_bbox_min', 'file_bbox_max', 'file_mem_bytes', 'file_voxel_count'):\n"
              "    assert name in ls.metadata and name in fog.metadata, name\n"
              "a, b = ls.getConstAccessor(), fog.getConstAccessor()\n"
              "for item in sys.argv[2].strip(';').split(';'):\n"
              "    i, j, k, v, d = item.split(',')\n"
              "    c = (int(i), int(j), int(k))\n"
              "    assert abs(a.getValue(c) - float(v)) <= 1e-7 * max(1.0, abs(float(v))), (c, a.getValue(c), v)\n"
              "    assert abs(b.getValue(c) - float(d)) <= 1e-7, (c, b.getValue(c), d)\n"
              "print('ok')\n";
    }
    const std::string cmd = "/usr/bin/python3 " + script + " " + path + " '" + expect.str() + "' 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    ASSERT_TRUE(p);
    std::string out;
    char buf[512];
    while (fgets(buf, sizeof buf, p)) out += buf;
    const int rc = pclose(p);
    EXPECT_EQ(rc, 0) << out;
    EXPECT_NE(out.find("ok"), std::string::npos) << out;
}

#ifdef LSKIT_CLI
TEST(VdbWrite, CliBuildCodecHalfAndFog)
{
    TempDir dir;
    const std::string scene = (dir / "s.json").string();
    {
        std::ofstream f(scene);
        f << R"({"lskit": 1, "voxel_size": 0.05, "half_width": 3, "name": "ball",
                "shape": {"type": "sphere", "radius": 0.5}})";
    }
    const std::string plain = (dir / "plain.vdb").string(), opts = (dir / "opts.vdb").string();
    auto r = lskit_test::runCli({"build", scene, "-o", plain, "-q"});
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    r = lskit_test::runCli({"build", scene, "-o", opts, "-q", "--codec", "active", "--half", "--fog"});
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    const lskit::VdbContents a = lskit::readVdb(plain), b = lskit::readVdb(opts);
    ASSERT_EQ(a.grids.size(), 1u);
    ASSERT_EQ(b.grids.size(), 2u);
    EXPECT_EQ(b.grids[0]->getName(), "ball");
    EXPECT_EQ(b.grids[1]->getName(), "density");
    EXPECT_EQ(b.grids[1]->getGridClass(), openvdb::GRID_FOG_VOLUME);
    EXPECT_TRUE(b.grids[0]->saveFloatAsHalf());
    EXPECT_FALSE(a.grids[0]->saveFloatAsHalf());
    EXPECT_EQ(b.grids[0]->metaValue<std::string>("file_compression"), "active values");
    EXPECT_EQ(a.grids[0]->metaValue<std::string>("file_compression"), "blosc + active values");
    EXPECT_EQ(b.grids[0]->activeVoxelCount(), a.grids[0]->activeVoxelCount());
    r = lskit_test::runCli({"build", scene, "-o", opts, "--codec", "lz4"});
    EXPECT_EQ(r.exitCode, 2) << lskit_test::describe(r);
}
#endif

// The write progress follows the bytes actually written for every codec and for half floats: it
// rises monotonically to 1, is not stuck at its 0.99 cap for more than a fifth of the reports
// (the estimate is not far too small) and has reached at least 0.6 by the last report before the
// end (not far too large). A sphere of radius 0.5 at 1/512 gives 14–60 MB files: a report per MiB.
TEST(VdbWrite, ProgressTracksTheBytesForEveryCodecAndHalf)
{
    const auto grid = sphereGrid(1.0 / 512);
    TempDir dir;
    for (VdbCodec codec : kCodecs) {
        for (bool half : {false, true}) {
            std::vector<double> p;
            lskit::WriteHooks hooks;
            hooks.progress = [&](double f) { p.push_back(f); };
            lskit::VdbWriteOptions wo;
            wo.codec = codec;
            wo.half = half;
            const std::string path = (dir / "p.vdb").string();
            lskit::writeVdb(path, {grid}, openvdb::MetaMap(), wo, hooks);
            const std::string what = std::string(lskit::vdbCodecName(codec)) + (half ? " half" : "");
            ASSERT_GE(p.size(), 6u) << what;
            EXPECT_EQ(p.front(), 0.0) << what;
            EXPECT_EQ(p.back(), 1.0) << what;
            for (std::size_t i = 1; i < p.size(); ++i) EXPECT_LE(p[i - 1], p[i]) << what << " report " << i;
            const std::size_t capped = std::count(p.begin(), p.end(), 0.99);
            EXPECT_LE(double(capped), 0.2 * double(p.size())) << what << ": " << capped << " of " << p.size();
            EXPECT_GE(p[p.size() - 2], 0.6) << what;
        }
    }
}

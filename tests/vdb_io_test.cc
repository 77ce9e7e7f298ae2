// SPDX-License-Identifier: Apache-2.0
// Tests of .vdb reading and atomic writing (lskit/vdb_io.h).
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include "../lib/src/vdb_archive.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::TempDir;

const char* kSphereScene = R"({
  "lskit": 1,
  "voxel_size": 0.1,
  "half_width": 3,
  "name": "surface",
  "shape": {"type": "sphere", "radius": 0.5, "center": [0.1, 0, 0]}
})";

openvdb::FloatGrid::Ptr buildFrom(const std::string& text)
{
    lskit::initializeOpenVdb();
    return lskit::buildScene(lskit::parseScene(text, "sphere.json"));
}

std::string joined(const std::vector<std::string>& v)
{
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
    return s;
}

TEST(VdbIo, RoundTripKeepsEverything)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    ASSERT_GT(grid->activeVoxelCount(), 0u);
    TempDir dir;
    const std::string path = (dir / "sphere.vdb").string();
    openvdb::MetaMap fileMeta;
    fileMeta.insertMeta("note", openvdb::StringMetadata("hello"));
    lskit::writeVdb(path, {grid}, fileMeta);
    EXPECT_EQ(dir.list(), std::vector<std::string>{"sphere.vdb"}) << "temporary files left behind";

    const lskit::VdbContents c = lskit::readVdb(path);
    ASSERT_EQ(c.grids.size(), 1u);
    ASSERT_TRUE(c.metadata);
    auto note = c.metadata->getMetadata<openvdb::StringMetadata>("note");
    ASSERT_TRUE(note);
    EXPECT_EQ(note->value(), "hello");

    const openvdb::GridBase::Ptr base = lskit::findGrid(c, "surface", path);
    ASSERT_TRUE(base);
    EXPECT_EQ(lskit::findGrid(c, "", path), base);
    const auto back = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
    ASSERT_TRUE(back) << "type " << base->valueType();
    EXPECT_EQ(back->getName(), "surface");
    EXPECT_EQ(back->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(back->transform(), grid->transform());
    EXPECT_NEAR(back->voxelSize()[0], 0.1, 1e-12);
    EXPECT_EQ(back->background(), grid->background());
    EXPECT_NEAR(back->background(), 0.3f, 1e-6);
    EXPECT_EQ(back->activeVoxelCount(), grid->activeVoxelCount());
    EXPECT_EQ(back->tree().leafCount(), grid->tree().leafCount());

    auto acc = back->getConstAccessor();
    std::size_t compared = 0, mismatches = 0;
    for (auto it = grid->cbeginValueOn(); it; ++it) {
        if (!it.isVoxelValue()) continue;
        ++compared;
        const openvdb::Coord ijk = it.getCoord();
        if (!acc.isValueOn(ijk) || acc.getValue(ijk) != *it) {
            if (++mismatches < 5)
                ADD_FAILURE() << "voxel " << ijk << ": wrote " << *it << ", read " << acc.getValue(ijk)
                              << (acc.isValueOn(ijk) ? "" : " (inactive)");
        }
    }
    EXPECT_EQ(mismatches, 0u);
    EXPECT_EQ(compared, grid->activeVoxelCount());
    // Inside and outside survive too (inactive tiles of ∓background).
    EXPECT_LT(acc.getValue(back->transform().worldToIndexCellCentered(openvdb::Vec3d(0.1, 0, 0))), 0.0f);
    EXPECT_GT(acc.getValue(back->transform().worldToIndexCellCentered(openvdb::Vec3d(3, 3, 3))), 0.0f);

    EXPECT_EQ(back->getCreator(), lskit::versionString());
    EXPECT_EQ(std::string(lskit::versionString()).rfind("lskit ", 0), 0u);
    auto scene = back->getMetadata<openvdb::StringMetadata>("lskit_scene");
    ASSERT_TRUE(scene);
    EXPECT_EQ(scene->value(), kSphereScene);
    auto redist = back->getMetadata<openvdb::BoolMetadata>("lskit_redistanced");
    ASSERT_TRUE(redist);
    EXPECT_FALSE(redist->value());
}

TEST(VdbIo, RedistancedFlagIsStored)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(R"({
      "lskit": 1, "voxel_size": 0.1,
      "shape": {"type": "union", "blend": 0.2, "children": [
        {"type": "sphere", "radius": 0.5, "center": [-0.3, 0, 0]},
        {"type": "sphere", "radius": 0.5, "center": [0.3, 0, 0]}]}
    })");
    TempDir dir;
    const std::string path = (dir / "blend.vdb").string();
    lskit::writeVdb(path, {grid});
    const lskit::VdbContents c = lskit::readVdb(path);
    const auto g = lskit::findGrid(c, "surface", path);
    auto redist = g->getMetadata<openvdb::BoolMetadata>("lskit_redistanced");
    ASSERT_TRUE(redist);
    EXPECT_TRUE(redist->value());
}

TEST(VdbIo, SeveralGridsAndFindGrid)
{
    const openvdb::FloatGrid::Ptr a = buildFrom(kSphereScene);
    const openvdb::FloatGrid::Ptr b = a->deepCopy();
    a->setName("alpha");
    b->setName("beta");
    TempDir dir;
    const std::string path = (dir / "two.vdb").string();
    lskit::writeVdb(path, {a, b});
    const lskit::VdbContents c = lskit::readVdb(path);
    ASSERT_EQ(c.grids.size(), 2u);
    EXPECT_EQ(lskit::findGrid(c, "beta", path)->getName(), "beta");
    EXPECT_EQ(lskit::findGrid(c, "alpha", path)->getName(), "alpha");
    EXPECT_EQ(lskit::findGrid(c, "", path)->getName(), "alpha");
    try {
        lskit::findGrid(c, "gamma", path);
        FAIL() << "findGrid found a grid that is not there";
    } catch (const lskit::BadFileError& e) {
        const std::string what = e.what();
        EXPECT_EQ(e.path(), path);
        EXPECT_EQ(what.rfind(path + ": ", 0), 0u) << what;
        EXPECT_TRUE(contains(what, "no grid named \"gamma\"")) << what;
        EXPECT_TRUE(contains(what, "\"alpha\", \"beta\"")) << what;
    }
}

TEST(VdbIo, FindGridInAnEmptyFile)
{
    lskit::VdbContents empty;
    try {
        lskit::findGrid(empty, "surface", "empty.vdb");
        FAIL() << "findGrid found a grid in an empty file";
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), "empty.vdb");
        EXPECT_TRUE(contains(e.what(), "no grids")) << e.what();
    }
}

TEST(VdbIo, ReadMissingFileIsIoError)
{
    TempDir dir;
    const std::string path = (dir / "missing.vdb").string();
    try {
        lskit::readVdb(path);
        FAIL() << "read a missing file";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), path);
        EXPECT_TRUE(contains(e.what(), path)) << e.what();
        EXPECT_TRUE(contains(e.what(), "No such file")) << e.what();
    }
}

TEST(VdbIo, ReadTextFileIsNotAVdb)
{
    TempDir dir;
    const auto path = dir / "notes.vdb";
    lskit_test::writeFile(path, "this is a text file, not a volume\nsecond line\n");
    try {
        lskit::readVdb(path.string());
        FAIL() << "read a text file as a VDB";
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), path.string());
        EXPECT_TRUE(contains(e.what(), "not a VDB")) << e.what();
    }
}

TEST(VdbIo, ReadEmptyFileIsBadFile)
{
    TempDir dir;
    const auto path = dir / "empty.vdb";
    lskit_test::writeFile(path, "");
    try {
        lskit::readVdb(path.string());
        FAIL() << "read an empty file as a VDB";
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), path.string());
        EXPECT_TRUE(contains(e.what(), path.string())) << e.what();
    }
}

TEST(VdbIo, ReadTruncatedFileIsBadFile)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    TempDir dir;
    const auto full = dir / "full.vdb";
    lskit::writeVdb(full.string(), {grid});
    const std::string bytes = lskit_test::readFile(full);
    ASSERT_GT(bytes.size(), 1000u);
    for (const double fraction : {0.5, 0.9, 0.1}) {
        SCOPED_TRACE("first " + std::to_string(fraction) + " of the bytes");
        const auto cut = dir / "cut.vdb";
        lskit_test::writeFile(cut, bytes.substr(0, std::size_t(double(bytes.size()) * fraction)));
        try {
            lskit::readVdb(cut.string());
            ADD_FAILURE() << "read a truncated file without error";
        } catch (const lskit::BadFileError& e) {
            EXPECT_EQ(e.path(), cut.string());
            EXPECT_TRUE(contains(e.what(), cut.string())) << e.what();
            EXPECT_TRUE(contains(e.what(), "truncated or corrupt") || contains(e.what(), "not a VDB")) << e.what();
        }
    }
}

// Files over 256 MiB are decoded through io::File rather than from memory: the same grids and the
// same errors, checked here on small files by lowering the size limit to 0.
TEST(VdbIo, FileAndMemoryReadsGiveTheSameGridsAndErrors)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    TempDir dir;
    const auto full = dir / "full.vdb";
    lskit::writeVdb(full.string(), {grid});
    const lskit::VdbContents fromMemory = lskit::readVdb(full.string());
    const lskit::VdbContents fromFile = lskit::detail::readVdb(full.string(), 0);
    ASSERT_EQ(fromFile.grids.size(), 1u);
    ASSERT_EQ(fromMemory.grids.size(), 1u);
    const auto a = openvdb::gridPtrCast<openvdb::FloatGrid>(fromMemory.grids[0]);
    const auto b = openvdb::gridPtrCast<openvdb::FloatGrid>(fromFile.grids[0]);
    ASSERT_TRUE(a && b);
    EXPECT_EQ(b->getName(), "surface");
    EXPECT_EQ(b->activeVoxelCount(), grid->activeVoxelCount());
    EXPECT_EQ(b->tree().leafCount(), a->tree().leafCount());
    std::size_t compared = 0;
    for (auto it = grid->cbeginValueOn(); it; ++it, ++compared) {
        ASSERT_EQ(b->tree().getValue(it.getCoord()), *it) << it.getCoord();
        ASSERT_EQ(a->tree().getValue(it.getCoord()), *it) << it.getCoord();
    }
    EXPECT_EQ(compared, std::size_t(grid->activeVoxelCount()));
    EXPECT_EQ(fromFile.metadata->metaCount(), fromMemory.metadata->metaCount());

    const std::string bytes = lskit_test::readFile(full);
    const auto cut = dir / "cut.vdb";
    lskit_test::writeFile(cut, bytes.substr(0, bytes.size() / 2));
    for (const std::uint64_t limit : {std::uint64_t(0), std::uint64_t(1) << 28}) {
        SCOPED_TRACE("in memory up to " + std::to_string(limit) + " bytes");
        try {
            lskit::detail::readVdb(cut.string(), limit);
            ADD_FAILURE() << "read a truncated file without error";
        } catch (const lskit::BadFileError& e) {
            EXPECT_EQ(e.path(), cut.string());
            EXPECT_TRUE(contains(e.what(), "truncated or corrupt") || contains(e.what(), "not a VDB")) << e.what();
        }
    }
}

TEST(VdbIo, ReadDirectoryIsIoError)
{
    TempDir dir;
    try {
        lskit::readVdb(dir.path().string());
        FAIL() << "read a directory";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), dir.path().string());
        EXPECT_TRUE(contains(e.what(), "is a directory")) << e.what();
    }
}

TEST(VdbIo, WriteIntoMissingDirectoryIsIoError)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    TempDir dir;
    const std::string path = (dir / "no-such-dir" / "out.vdb").string();
    try {
        lskit::writeVdb(path, {grid});
        FAIL() << "wrote into a missing directory";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), path);
        EXPECT_TRUE(contains(e.what(), path)) << e.what();
        EXPECT_TRUE(contains(e.what(), "does not exist")) << e.what();
    }
    EXPECT_TRUE(dir.list().empty()) << "created: " << joined(dir.list());
}

TEST(VdbIo, WriteToADirectoryPathIsIoError)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    TempDir dir;
    const auto target = dir / "target";
    fs::create_directory(target);
    try {
        lskit::writeVdb(target.string(), {grid});
        FAIL() << "wrote over a directory";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), target.string());
        EXPECT_TRUE(contains(e.what(), "is a directory")) << e.what();
    }
    EXPECT_TRUE(fs::is_directory(target));
    EXPECT_TRUE(lskit_test::listDir(target).empty());
    EXPECT_EQ(dir.list(), std::vector<std::string>{"target"});
}

TEST(VdbIo, WriteReplacesAnExistingFile)
{
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    TempDir dir;
    const auto path = dir / "out.vdb";
    lskit_test::writeFile(path, "old content");
    lskit::writeVdb(path.string(), {grid});
    EXPECT_EQ(dir.list(), std::vector<std::string>{"out.vdb"});
    EXPECT_EQ(lskit::readVdb(path.string()).grids.size(), 1u);
}

TEST(VdbIo, WriteAtomicallyWithRelativePath)
{
    TempDir dir;
    const fs::path cwd = fs::current_path();
    fs::current_path(dir.path());
    try {
        lskit::writeAtomically("rel.txt", [](const std::string& tmp) { lskit_test::writeFile(tmp, "relative"); });
    } catch (...) {
        fs::current_path(cwd);
        throw;
    }
    fs::current_path(cwd);
    EXPECT_EQ(lskit_test::readFile(dir / "rel.txt"), "relative");
    EXPECT_EQ(dir.list(), std::vector<std::string>{"rel.txt"});
}

TEST(VdbIo, WriteAtomicallySuccessRenamesAndUsesUmaskPermissions)
{
    TempDir dir;
    const auto path = dir / "file.txt";
    std::string tempSeen;
    lskit::writeAtomically(path.string(), [&](const std::string& tmp) {
        tempSeen = tmp;
        EXPECT_EQ(fs::path(tmp).parent_path(), dir.path()) << "the temporary file must be beside the target";
        EXPECT_NE(tmp, path.string());
        lskit_test::writeFile(tmp, "payload");
    });
    EXPECT_EQ(lskit_test::readFile(path), "payload");
    EXPECT_FALSE(fs::exists(tempSeen));
    EXPECT_EQ(dir.list(), std::vector<std::string>{"file.txt"});
    const mode_t mask = ::umask(0);
    ::umask(mask);
    struct stat st {};
    ASSERT_EQ(::stat(path.c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 0777, 0666 & ~mask);
}

TEST(VdbIo, FailedWriteLeavesTargetUntouchedAndNoTempFiles)
{
    TempDir dir;
    const auto path = dir / "out.vdb";
    std::string original = "ORIGINAL\n";
    for (int i = 0; i < 1000; ++i) original += char('a' + i % 26);
    lskit_test::writeFile(path, original);
    std::string tempSeen;
    try {
        lskit::writeAtomically(path.string(), [&](const std::string& tmp) {
            tempSeen = tmp;
            lskit_test::writeFile(tmp, "PARTIAL");
            throw std::runtime_error("simulated failure while writing");
        });
        FAIL() << "the writer's exception was swallowed";
    } catch (const std::runtime_error& e) {
        EXPECT_EQ(std::string(e.what()), "simulated failure while writing");
    }
    EXPECT_FALSE(tempSeen.empty());
    EXPECT_FALSE(fs::exists(tempSeen)) << tempSeen;
    EXPECT_EQ(lskit_test::readFile(path), original);
    EXPECT_EQ(dir.list(), std::vector<std::string>{"out.vdb"});

    // The same with an lskit error type, and when no target existed.
    const auto fresh = dir / "fresh.vdb";
    EXPECT_THROW(lskit::writeAtomically(fresh.string(),
                                        [](const std::string& tmp) {
                                            lskit_test::writeFile(tmp, "x");
                                            throw lskit::IoError(tmp, "simulated");
                                        }),
                 lskit::IoError);
    EXPECT_FALSE(fs::exists(fresh));
    EXPECT_EQ(dir.list(), std::vector<std::string>{"out.vdb"});
}

TEST(VdbIo, WriterThatRemovesItsTempFileIsReported)
{
    // If the temporary file vanished, the rename fails: an IoError, and the target is untouched.
    TempDir dir;
    const auto path = dir / "out.txt";
    lskit_test::writeFile(path, "keep me");
    EXPECT_THROW(lskit::writeAtomically(path.string(), [](const std::string& tmp) { fs::remove(tmp); }),
                 lskit::IoError);
    EXPECT_EQ(lskit_test::readFile(path), "keep me");
    EXPECT_EQ(dir.list(), std::vector<std::string>{"out.txt"});
}

TEST(VdbIo, ReadOnlyDirectoryIsIoError)
{
    if (::geteuid() == 0) GTEST_SKIP() << "running as root: directory permissions are not enforced";
    const openvdb::FloatGrid::Ptr grid = buildFrom(kSphereScene);
    TempDir dir;
    const auto ro = dir / "ro";
    fs::create_directory(ro);
    lskit_test::writeFile(ro / "out.vdb", "existing");
    fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read
                            | fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    try {
        lskit::writeVdb((ro / "out.vdb").string(), {grid});
        ADD_FAILURE() << "wrote into a read-only directory";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), (ro / "out.vdb").string());
        EXPECT_TRUE(contains(e.what(), "cannot create a file")) << e.what();
    }
    fs::permissions(ro, fs::perms::owner_all, fs::perm_options::add);
    EXPECT_EQ(lskit_test::readFile(ro / "out.vdb"), "existing");
    EXPECT_EQ(lskit_test::listDir(ro), std::vector<std::string>{"out.vdb"});
}

/// Mounts a tmpfs of `size` on `dir` for the lifetime of the object, if the system allows it.
class TmpfsMount {
public:
    TmpfsMount(const fs::path& dir, const std::string& size) : mDir(dir)
    {
        const std::string cmd = "mount -t tmpfs -o size=" + size + " tmpfs " + lskit_test::shellQuote(dir.string())
                                + " >/dev/null 2>&1";
        mMounted = std::system(cmd.c_str()) == 0;
    }
    ~TmpfsMount()
    {
        if (!mMounted) return;
        const std::string q = lskit_test::shellQuote(mDir.string());
        if (std::system(("umount " + q + " >/dev/null 2>&1").c_str()) != 0)
            (void)std::system(("umount -l " + q + " >/dev/null 2>&1").c_str());
    }
    bool mounted() const { return mMounted; }

private:
    fs::path mDir;
    bool mMounted = false;
};

TEST(VdbIo, DiskFullIsIoErrorAndLeavesTargetUntouched)
{
    // A sphere of radius 1 at voxel 0.02 has ~200 000 active voxels (~1 MB): it cannot fit in 64 KiB.
    const openvdb::FloatGrid::Ptr grid = buildFrom(R"({"lskit": 1, "voxel_size": 0.02,
        "shape": {"type": "sphere", "radius": 1}})");
    TempDir dir;
    const auto mnt = dir / "small";
    fs::create_directory(mnt);
    TmpfsMount tmpfs(mnt, "64k");
    if (!tmpfs.mounted()) GTEST_SKIP() << "cannot mount a tmpfs here (not permitted)";
    const auto path = mnt / "out.vdb";
    lskit_test::writeFile(path, "previous output");
    try {
        lskit::writeVdb(path.string(), {grid});
        ADD_FAILURE() << "writing ~1 MB into a 64 KiB file system succeeded; the file now has "
                      << fs::file_size(path) << " bytes";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), path.string());
        EXPECT_TRUE(contains(e.what(), path.string())) << e.what();
    } catch (const std::exception& e) {
        ADD_FAILURE() << "expected an IoError, got: " << e.what();
    }
    const std::string after = lskit_test::readFile(path);
    EXPECT_TRUE(after == "previous output")
        << "the existing file was replaced by " << after.size() << " bytes (a truncated VDB?)";
    EXPECT_EQ(lskit_test::listDir(mnt), std::vector<std::string>{"out.vdb"});
}

} // namespace

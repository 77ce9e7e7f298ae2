// SPDX-License-Identifier: Apache-2.0
// lskit::OutputSet (output_set.h) and the verbs that write several files (issue 12, items 1 and
// 14): every output path checked before any work, all outputs committed together or none, and a
// full disk (a file-size limit) reported with exit 1, no temporary file and the old output kept.
#include "test_util.h"

#include "lskit/error.h"
#include "lskit/output_set.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <filesystem>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::readFile;
using lskit_test::runCli;
using lskit_test::TempDir;
using lskit_test::writeFile;

void writeText(const std::string& path, const std::string& text) { writeFile(path, text); }

const char* kSphere = R"({"lskit": 1, "voxel_size": 0.025, "name": "ball", "shape": {"type": "sphere", "radius": 0.5}})";

} // namespace

TEST(OutputSet, CommitPutsEveryFileInPlace)
{
    TempDir dir;
    const std::string a = (dir / "a.txt").string(), b = (dir / "b.txt").string();
    writeFile(a, "old a");
    lskit::OutputSet set;
    set.add(a);
    set.add(b);
    set.write(a, [](const std::string& p) { writeText(p, "new a"); });
    set.write(b, [](const std::string& p) { writeText(p, "new b"); });
    // Nothing is in place before the commit.
    EXPECT_EQ(readFile(a), "old a");
    EXPECT_FALSE(fs::exists(b));
    set.commit();
    EXPECT_EQ(readFile(a), "new a");
    EXPECT_EQ(readFile(b), "new b");
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"a.txt", "b.txt"})); // no staging or backup file left
}

TEST(OutputSet, AnExistingOutputKeepsItsBytesWhenALaterOutputFails)
{
    TempDir dir;
    const std::string a = (dir / "keep.vdb").string(), b = (dir / "m.ply").string();
    writeFile(a, "previous output");
    {
        lskit::OutputSet set;
        set.add(a);
        set.add(b);
        set.write(a, [](const std::string& p) { writeText(p, "replacement"); });
        EXPECT_THROW(set.write(b, [&](const std::string&) { throw lskit::IoError(b, "cannot write (disk full?)"); }),
                     lskit::IoError);
        // The set goes out of scope without a commit, as when the exception leaves the verb.
    }
    EXPECT_EQ(readFile(a), "previous output");
    EXPECT_EQ(dir.list(), std::vector<std::string>{"keep.vdb"});
}

TEST(OutputSet, BadPathsFailWhenAddedBeforeAnyWrite)
{
    TempDir dir;
    lskit::OutputSet set;
    set.add((dir / "ok.vdb").string());
    try {
        set.add((dir / "nodir" / "m.ply").string());
        FAIL() << "a path in a missing directory was accepted";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), (dir / "nodir" / "m.ply").string());
        EXPECT_TRUE(contains(e.what(), "does not exist")) << e.what();
    }
    EXPECT_THROW(set.add(dir.path().string()), lskit::IoError); // a directory
    try {
        set.add((dir / "ok.vdb").string());
        FAIL() << "the same path twice was accepted";
    } catch (const lskit::InputError& e) {
        EXPECT_TRUE(contains(e.what(), "same file")) << e.what();
    }
}

TEST(OutputSet, WriterErrorsNameTheRequestedPathNotTheStagingFile)
{
    TempDir dir;
    const std::string a = (dir / "a.vdb").string();
    lskit::OutputSet set;
    set.add(a);
    std::string staging;
    try {
        set.write(a, [&](const std::string& p) {
            staging = p;
            throw lskit::IoError(p, "cannot write (disk full?): No space left on device");
        });
        FAIL() << "no throw";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), a);
        EXPECT_EQ(std::string(e.what()), a + ": cannot write (disk full?): No space left on device");
    }
    EXPECT_NE(staging, a);
    EXPECT_EQ(fs::path(staging).parent_path(), dir.path()); // beside the target: the rename is atomic
}

TEST(OutputSet, StagingFilesAreReportedAndRemoved)
{
    TempDir dir;
    std::vector<std::string> created, removed;
    {
        lskit::OutputSet set;
        set.onStaging = [&](const std::string& p, bool exists) { (exists ? created : removed).push_back(p); };
        set.add((dir / "a.png").string());
        ASSERT_EQ(created.size(), 1u);
        EXPECT_TRUE(fs::exists(created[0]));
    }
    EXPECT_EQ(removed, created);
    EXPECT_TRUE(dir.list().empty());
}

// ------------------------------------------------------------------------------------------------
// The verbs.

TEST(BuildOutputSet, FailedMeshOrPreviewPathKeepsTheExistingVdbAndFailsBeforeTheBuild)
{
    TempDir dir;
    writeFile(dir / "ok.json", kSphere);
    const std::string keep = (dir / "keep.vdb").string();
    writeFile(keep, "previous output");
    for (const std::vector<std::string>& extra :
         {std::vector<std::string>{"--mesh", (dir / "nodir" / "m.ply").string()},
          std::vector<std::string>{"--preview", (dir / "nodir" / "p.png").string()}}) {
        std::vector<std::string> args{"build", (dir / "ok.json").string(), "-o", keep};
        args.insert(args.end(), extra.begin(), extra.end());
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 1) << describe(r);
        EXPECT_TRUE(contains(r.err, "lskit: error: ")) << describe(r);
        EXPECT_TRUE(contains(r.err, "nodir")) << describe(r);
        EXPECT_TRUE(contains(r.err, "does not exist")) << describe(r);
        EXPECT_FALSE(contains(r.out, "wrote")) << describe(r);
        EXPECT_EQ(readFile(keep), "previous output") << "the existing output was replaced: " << describe(r);
        EXPECT_EQ(dir.list(), (std::vector<std::string>{"keep.vdb", "ok.json"})) << describe(r);
    }
}

TEST(BuildOutputSet, AllOutputsAreWrittenTogether)
{
    TempDir dir;
    writeFile(dir / "ok.json", kSphere);
    const auto r = runCli({"build", (dir / "ok.json").string(), "-o", (dir / "o.vdb").string(), "--mesh",
                           (dir / "o.stl").string(), "--preview", (dir / "o.png").string(), "--preview-size", "64x48"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"o.png", "o.stl", "o.vdb", "ok.json"}));
    // Each step's time, rounded (issue 12, item 10): no raw doubles such as 0.0748344.
    EXPECT_TRUE(contains(r.out, "time: build ")) << r.out;
    EXPECT_TRUE(contains(r.out, ", write ")) << r.out;
    EXPECT_TRUE(contains(r.out, ", mesh ")) << r.out;
    EXPECT_TRUE(contains(r.out, ", preview ")) << r.out;
    EXPECT_TRUE(contains(r.out, " in all")) << r.out;
    const std::size_t t = r.out.find("time: ");
    ASSERT_NE(t, std::string::npos);
    const std::string line = r.out.substr(t, r.out.find('\n', t) - t);
    int digits = 0, most = 0;
    bool afterPoint = false;
    for (char ch : line) {
        if (ch == '.') {
            afterPoint = true;
            digits = 0;
        } else if (std::isdigit(static_cast<unsigned char>(ch))) {
            if (afterPoint) most = std::max(most, ++digits);
        } else {
            afterPoint = false;
        }
    }
    EXPECT_LE(most, 3) << "unrounded time in: " << line;
}

// A full disk, as a file-size limit (RLIMIT_FSIZE with SIGXFSZ ignored, set by the shell for the
// lskit process only): exit 1, a clear message, no temporary file, the old output kept.
TEST(BuildOutputSet, FullDiskExitsOneKeepsTheOldOutputAndLeavesNoTemporaryFile)
{
    TempDir dir;
    // ~200 000 active voxels, about 1 MB: cannot fit the 64 KiB limit.
    writeFile(dir / "big.json", R"({"lskit": 1, "voxel_size": 0.02, "shape": {"type": "sphere", "radius": 1}})");
    const std::string out = (dir / "out.vdb").string();
    writeFile(out, "previous output");
    const std::string cmd = "ulimit -f 128 && trap '' XFSZ && exec " + lskit_test::shellQuote(LSKIT_CLI) + " build "
                            + lskit_test::shellQuote((dir / "big.json").string()) + " -o " + lskit_test::shellQuote(out);
    const auto r = lskit_test::run("/bin/sh", {"-c", cmd});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_TRUE(contains(r.err, "lskit: error: " + out + ": cannot write")) << describe(r);
    EXPECT_TRUE(contains(r.err, "File too large") || contains(r.err, "No space left")) << describe(r);
    EXPECT_EQ(readFile(out), "previous output");
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"big.json", "out.vdb"})) << describe(r);
    // The same for the mesh and the preview of a build (several outputs: none of them written).
    const auto r2 = lskit_test::run(
        "/bin/sh", {"-c", "ulimit -f 128 && trap '' XFSZ && exec " + lskit_test::shellQuote(LSKIT_CLI) + " build "
                              + lskit_test::shellQuote((dir / "big.json").string()) + " -o "
                              + lskit_test::shellQuote((dir / "new.vdb").string()) + " --mesh "
                              + lskit_test::shellQuote((dir / "new.ply").string())});
    EXPECT_EQ(r2.exitCode, 1) << describe(r2);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"big.json", "out.vdb"})) << describe(r2);
}

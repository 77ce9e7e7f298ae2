// SPDX-License-Identifier: Apache-2.0
// Tests for lskit/atomic_file.h: the content arrives whole or not at all, no temporary file is
// left behind, an existing file survives a failed write, and what cannot be replaced is refused.
#include "lskit/atomic_file.h"

#include "lskit/error.h"

#include "test_util.h"

#include <gtest/gtest.h>

#include <sys/stat.h>

#include <string>
#include <vector>

using lskit_test::TempDir;
namespace fs = std::filesystem;

TEST(AtomicFile, WritesTheContentWithNewFilePermissions)
{
    TempDir dir;
    const std::string path = (dir / "out.txt").string();
    lskit::writeFileAtomically(path, std::string("line 1\nline 2\n\0binary", 21));
    EXPECT_EQ(lskit_test::readFile(path), std::string("line 1\nline 2\n\0binary", 21));
    lskit::writeFileAtomically(path, "replaced");
    EXPECT_EQ(lskit_test::readFile(path), "replaced");
    EXPECT_EQ(dir.list(), std::vector<std::string>{"out.txt"}); // no temporary left
    struct stat st {};
    ASSERT_EQ(::stat(path.c_str(), &st), 0);
    const mode_t mask = ::umask(0);
    ::umask(mask);
    EXPECT_EQ(st.st_mode & 0777, 0666 & ~mask); // not mkstemp's 0600
}

TEST(AtomicFile, FailedWriterKeepsTheOldFileAndLeavesNoTemporary)
{
    TempDir dir;
    const std::string path = (dir / "keep.txt").string();
    lskit::writeFileAtomically(path, "old");
    std::string seenTemp;
    EXPECT_THROW(lskit::writeAtomically(path,
                                        [&](const std::string& tmp) {
                                            seenTemp = tmp;
                                            lskit_test::writeFile(tmp, "half-written");
                                            throw lskit::IoError(path, "disk full (simulated)");
                                        }),
                 lskit::IoError);
    EXPECT_EQ(lskit_test::readFile(path), "old");
    // the temporary was beside the target, and is gone
    EXPECT_EQ(fs::path(seenTemp).parent_path(), dir.path());
    EXPECT_EQ(dir.list(), std::vector<std::string>{"keep.txt"});
}

TEST(AtomicFile, RefusesWhatItCannotReplace)
{
    TempDir dir;
    fs::create_directory(dir / "sub");
    auto message = [](const std::string& p) {
        try {
            lskit::writeFileAtomically(p, "x");
        } catch (const lskit::IoError& e) {
            EXPECT_EQ(e.path(), p);
            return std::string(e.what());
        }
        ADD_FAILURE() << "no IoError for " << p;
        return std::string();
    };
    EXPECT_TRUE(lskit_test::contains(message((dir / "sub").string()), "is a directory"));
    EXPECT_TRUE(lskit_test::contains(message((dir / "no/such/out.txt").string()), "does not exist"));
    EXPECT_TRUE(lskit_test::contains(message("/dev/null"), "not a regular file"));
    EXPECT_EQ(dir.list(), std::vector<std::string>{"sub"});
}

TEST(AtomicFile, FollowsASymbolicLink)
{
    TempDir dir;
    lskit::writeFileAtomically((dir / "target.txt").string(), "before");
    fs::create_symlink("target.txt", dir / "link.txt");
    lskit::writeFileAtomically((dir / "link.txt").string(), "after");
    EXPECT_TRUE(fs::is_symlink(dir / "link.txt"));
    EXPECT_EQ(lskit_test::readFile(dir / "target.txt"), "after");
}

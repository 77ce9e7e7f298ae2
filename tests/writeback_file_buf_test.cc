// SPDX-License-Identifier: Apache-2.0
// Tests for lib/src/writeback_file_buf.h (the file buffer every .vdb write goes through): the
// file holds exactly the bytes written — small and large writes, past several writeback steps,
// with a seek back to patch the start and on again at the end — and a failed write is reported.
#include "../lib/src/writeback_file_buf.h"

#include "test_util.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <ostream>
#include <random>
#include <string>

using lskit::detail::WritebackFileBuf;
using lskit_test::TempDir;

TEST(WritebackFileBuf, FileHoldsTheBytesWrittenThroughSeeksAndWritebackSteps)
{
    TempDir dir;
    const std::string path = (dir / "out.bin").string();
    std::mt19937 rng(7);
    std::string expected;
    {
        WritebackFileBuf buf;
        ASSERT_TRUE(buf.open(path));
        std::ostream os(&buf);
        os.exceptions(std::ios::badbit);
        // Writes of every size class: single characters, pieces that fit the 1 MiB buffer, and
        // blocks larger than it (written past the buffer), for 2.5 writeback steps in all.
        const std::uint64_t total = WritebackFileBuf::kWritebackStep * 5 / 2;
        while (expected.size() < total) {
            const std::size_t kind = rng() % 3;
            const std::size_t n = kind == 0 ? 1 : kind == 1 ? 1 + rng() % 70000 : (std::size_t(1) << 20) + rng() % 900000;
            std::string block(n, '\0');
            for (char& c : block) c = char(rng());
            if (n == 1) os.put(block[0]);
            else os.write(block.data(), std::streamsize(n));
            expected += block;
            EXPECT_EQ(std::uint64_t(os.tellp()), expected.size());
        }
        // Patch bytes at the start (as the content UUID is) and go on at the end.
        const std::streampos end = os.tellp();
        os.seekp(3);
        os.write("PATCH", 5);
        expected.replace(3, 5, "PATCH");
        os.seekp(end);
        os.write("tail", 4);
        expected += "tail";
        os.flush();
        EXPECT_TRUE(buf.close());
        EXPECT_EQ(buf.error(), 0);
    }
    const std::string got = lskit_test::readFile(path);
    ASSERT_EQ(got.size(), expected.size());
    EXPECT_TRUE(got == expected) << "the file's bytes differ from those written";
}

TEST(WritebackFileBuf, FailedWriteIsReportedWithItsErrno)
{
    // /dev/full accepts the open and fails every write with ENOSPC (a full disk).
    WritebackFileBuf buf;
    ASSERT_TRUE(buf.open("/dev/full"));
    std::ostream os(&buf);
    os.exceptions(std::ios::badbit);
    const std::string block(std::size_t(3) << 20, 'x');
    EXPECT_THROW(os.write(block.data(), std::streamsize(block.size())), std::ios_base::failure);
    EXPECT_EQ(buf.error(), ENOSPC);
    EXPECT_FALSE(buf.close());

    // A buffered write that fails only at the flush of close() is reported there.
    WritebackFileBuf small;
    ASSERT_TRUE(small.open("/dev/full"));
    std::ostream so(&small);
    so.write("abc", 3);
    EXPECT_FALSE(small.close());
    EXPECT_EQ(small.error(), ENOSPC);
}

TEST(WritebackFileBuf, OpenFailsWhereNoFileCanBeCreated)
{
    TempDir dir;
    WritebackFileBuf buf;
    EXPECT_FALSE(buf.open((dir / "no such dir" / "out.bin").string()));
    EXPECT_EQ(errno, ENOENT);
    EXPECT_FALSE(buf.isOpen());
}

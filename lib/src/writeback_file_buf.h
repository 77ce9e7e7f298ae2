// SPDX-License-Identifier: Apache-2.0
// writeback_file_buf.h (private to lskit::io) — a file stream buffer that hands the written bytes
// to the disk while the writer is still producing the rest.
//
// Every lskit output is made durable with an fsync before it is renamed into place
// (atomic_file.h). Through a plain std::filebuf that fsync starts the disk's work only when the
// whole file is in the page cache, and then waits for all of it: 0.07–0.18 s for the 85 MiB of
// the r = 1 sphere at voxel 1/512, a quarter of its whole `lskit build`. This buffer asks the
// kernel to start writing back each 8 MiB as soon as it is complete (Linux sync_file_range with
// SYNC_FILE_RANGE_WRITE: it queues the pages for I/O and returns at once), so the disk works while
// the writer compresses the next leaves. Writing back is not all of an fsync's cost, though: on a
// virtual disk the flush that makes the data durable costs about 0.7 ms a MiB of what was written
// since the last one (the host persisting it), 60 ms for 85 MiB even when every page was written
// back before. So a thread of the buffer's own also makes the completed steps durable
// (fdatasync) while the writer goes on, one call after another, and the final fsync is left with
// the last steps only. The bytes written and the durability guarantee are unchanged: the fsync is
// still made; the start of writeback is advice whose failure (another system, another filesystem)
// is ignored, and a failed early fdatasync is the stream's error (close() returns it), since the
// kernel reports a writeback error once.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <streambuf>
#include <string>
#include <thread>
#include <vector>

namespace lskit::detail {

/// A write-only, seekable stream buffer over a file it opens (created or truncated). Writes go
/// through a 1 MiB buffer; writes at least that large go straight to the file. Seeking (for a
/// header patched after the body, as the content UUID is) flushes the buffer first. A failed
/// write(2) makes the stream's operations fail (overflow returns eof, so an ostream with badbit
/// exceptions throws); error() then gives its errno.
class WritebackFileBuf : public std::streambuf {
public:
    WritebackFileBuf();
    ~WritebackFileBuf() override;
    WritebackFileBuf(const WritebackFileBuf&) = delete;
    WritebackFileBuf& operator=(const WritebackFileBuf&) = delete;

    /// Opens `path` for writing (O_CREAT | O_TRUNC, mode 0666 before the umask). False with
    /// errno set when it cannot.
    bool open(const std::string& path);
    /// Flushes and closes (after the early fdatasync in flight, if any, has returned); false
    /// (errno in error()) when a write, an early fdatasync or the close failed, now or before.
    bool close();
    bool isOpen() const { return mFd >= 0; }
    /// The errno of the first failed write or close, 0 when none failed.
    int error() const { return mError; }

    /// Bytes between two starts of writeback (whole steps only, as they are completed); the early
    /// fdatasyncs start from the first completed step.
    static constexpr std::uint64_t kWritebackStep = std::uint64_t(8) << 20;

protected:
    int_type overflow(int_type c) override;
    std::streamsize xsputn(const char* s, std::streamsize n) override;
    int sync() override;
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override;
    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override;

private:
    bool flushBuffer();
    bool writeAt(const char* s, std::size_t n);
    void startWriteback();
    void flushLoop();
    void stopFlusher();

    int mFd = -1;
    int mError = 0;
    std::vector<char> mBuffer;
    std::uint64_t mPos = 0;      ///< File offset of the buffer's first byte.
    std::uint64_t mHigh = 0;     ///< Highest offset written to the file.
    std::uint64_t mQueued = 0;   ///< Bytes [0, mQueued) have been handed to writeback.

    // The early fdatasyncs: the flusher thread syncs whenever mQueued has grown past what its
    // last call covered, until mStop. mSyncError: the errno of a failed one (read by close()).
    std::thread mFlusher;
    std::mutex mMutex;
    std::condition_variable mWake;
    std::uint64_t mWanted = 0;   ///< Guarded by mMutex: mQueued as the writer last published it.
    bool mStop = false;          ///< Guarded by mMutex.
    int mSyncError = 0;          ///< Guarded by mMutex.
};

} // namespace lskit::detail

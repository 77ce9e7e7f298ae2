// SPDX-License-Identifier: Apache-2.0
#include "writeback_file_buf.h"

#include <algorithm>
#include <cerrno>
#include <system_error>
#include <fcntl.h>
#include <unistd.h>

namespace lskit::detail {

namespace {
constexpr std::size_t kBufferBytes = std::size_t(1) << 20;
}

WritebackFileBuf::WritebackFileBuf() : mBuffer(kBufferBytes)
{
    setp(mBuffer.data(), mBuffer.data() + mBuffer.size());
}

WritebackFileBuf::~WritebackFileBuf()
{
    if (mFd >= 0) close();
}

bool WritebackFileBuf::open(const std::string& path)
{
    if (mFd >= 0) return false;
    mFd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    if (mFd < 0) return false;
    mError = 0;
    mPos = mHigh = mQueued = 0;
    mWanted = 0;
    mStop = false;
    mSyncError = 0;
    setp(mBuffer.data(), mBuffer.data() + mBuffer.size());
    return true;
}

bool WritebackFileBuf::close()
{
    if (mFd < 0) return false;
    flushBuffer();
    stopFlusher();
    if (::close(mFd) != 0 && mError == 0) mError = errno;
    mFd = -1;
    return mError == 0;
}

bool WritebackFileBuf::writeAt(const char* s, std::size_t n)
{
    if (mFd < 0 || mError) return false;
    while (n > 0) {
        const ssize_t k = ::pwrite(mFd, s, n, off_t(mPos));
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) {
            mError = k < 0 ? errno : EIO;
            return false;
        }
        s += k;
        n -= std::size_t(k);
        mPos += std::uint64_t(k);
    }
    if (mPos > mHigh) mHigh = mPos;
    startWriteback();
    return true;
}

void WritebackFileBuf::startWriteback()
{
    // Whole steps only: the partly written last one would be queued again with its next bytes.
    const std::uint64_t upTo = mHigh / kWritebackStep * kWritebackStep;
    if (upTo <= mQueued) return;
#ifdef SYNC_FILE_RANGE_WRITE
    // Advice only: nothing is waited for and a failure is ignored (fsync still makes it durable).
    (void)::sync_file_range(mFd, off_t(mQueued), off_t(upTo - mQueued), SYNC_FILE_RANGE_WRITE);
#endif
    mQueued = upTo;
    {
        std::lock_guard<std::mutex> lock(mMutex);
        mWanted = mQueued;
    }
    if (!mFlusher.joinable()) {
        try {
            mFlusher = std::thread([this] { flushLoop(); });
        } catch (const std::system_error&) {
            return; // no thread: the final fsync does all of it
        }
    }
    mWake.notify_one();
}

void WritebackFileBuf::flushLoop()
{
    std::uint64_t done = 0;
    std::unique_lock<std::mutex> lock(mMutex);
    for (;;) {
        mWake.wait(lock, [&] { return mStop || mWanted > done; });
        if (mStop || mSyncError) return;
        const std::uint64_t target = mWanted;
        lock.unlock();
        const int rc = ::fdatasync(mFd);
        const int err = rc == 0 ? 0 : errno;
        lock.lock();
        // EINVAL / EROFS: a file that cannot be synced this way (the final fsync decides).
        if (err && err != EINVAL && err != EROFS && err != EINTR) mSyncError = err;
        done = target;
    }
}

void WritebackFileBuf::stopFlusher()
{
    if (!mFlusher.joinable()) return;
    {
        std::lock_guard<std::mutex> lock(mMutex);
        mStop = true;
    }
    mWake.notify_one();
    mFlusher.join();
    if (mSyncError && mError == 0) mError = mSyncError;
}

bool WritebackFileBuf::flushBuffer()
{
    const std::size_t n = std::size_t(pptr() - pbase());
    setp(mBuffer.data(), mBuffer.data() + mBuffer.size());
    return n == 0 || writeAt(mBuffer.data(), n);
}

WritebackFileBuf::int_type WritebackFileBuf::overflow(int_type c)
{
    if (!flushBuffer()) return traits_type::eof();
    if (traits_type::eq_int_type(c, traits_type::eof())) return traits_type::not_eof(c);
    *pptr() = traits_type::to_char_type(c);
    pbump(1);
    return c;
}

std::streamsize WritebackFileBuf::xsputn(const char* s, std::streamsize n)
{
    if (n <= 0) return 0;
    const std::size_t k = std::size_t(n);
    if (k <= std::size_t(epptr() - pptr())) {
        traits_type::copy(pptr(), s, k);
        pbump(int(k));
        return n;
    }
    if (!flushBuffer()) return 0;
    if (k >= mBuffer.size()) return writeAt(s, k) ? n : 0;
    traits_type::copy(pptr(), s, k);
    pbump(int(k));
    return n;
}

int WritebackFileBuf::sync()
{
    return flushBuffer() ? 0 : -1;
}

WritebackFileBuf::pos_type WritebackFileBuf::seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which)
{
    if (!(which & std::ios_base::out) || mFd < 0) return pos_type(off_type(-1));
    const std::uint64_t here = mPos + std::uint64_t(pptr() - pbase());
    if (dir == std::ios_base::cur && off == 0) return pos_type(off_type(here)); // tellp(): no flush
    const off_type base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? off_type(here) : off_type(std::max(mHigh, here));
    return seekpos(pos_type(base + off), which);
}

WritebackFileBuf::pos_type WritebackFileBuf::seekpos(pos_type pos, std::ios_base::openmode which)
{
    if (!(which & std::ios_base::out) || mFd < 0 || off_type(pos) < 0) return pos_type(off_type(-1));
    if (!flushBuffer()) return pos_type(off_type(-1));
    mPos = std::uint64_t(off_type(pos));
    return pos;
}

} // namespace lskit::detail

// SPDX-License-Identifier: Apache-2.0
#include "lskit/vdb_bytes.h"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <new>
#include <utility>

namespace lskit {

namespace {

std::size_t pageRounded(std::size_t n)
{
    const std::size_t page = std::size_t(::sysconf(_SC_PAGESIZE));
    return (n + page - 1) / page * page;
}

} // namespace

MappedWriteBuf::MappedWriteBuf(std::size_t reserveBytes) { reserve(std::max<std::size_t>(reserveBytes, 1 << 20)); }

MappedWriteBuf::~MappedWriteBuf()
{
    if (mBase) ::munmap(mBase, mMapped);
}

void MappedWriteBuf::reserve(std::size_t bytes)
{
    if (bytes <= mMapped) return;
    // Grow by at least half again, so that a stream of small writes maps O(log n) times.
    const std::size_t want = pageRounded(std::max(bytes, mMapped + mMapped / 2));
    void* p = mBase ? ::mremap(mBase, mMapped, want, MREMAP_MAYMOVE)
                    : ::mmap(nullptr, want, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p == MAP_FAILED) throw std::bad_alloc();
    mBase = static_cast<char*>(p);
    mMapped = want;
#ifdef MADV_HUGEPAGE
    // Transparent huge pages where the kernel offers them on request (the "madvise" setting):
    // fresh memory costs a page fault per 4 KiB page otherwise (about 7 µs each here: 0.3 s for
    // the 170 MiB piece of an MPI rank of the 1/1024 sphere), one per 2 MiB with them. The bytes
    // are written front to back, so no huge page is mostly unused. Advice only: ignored elsewhere.
    ::madvise(mBase, mMapped, MADV_HUGEPAGE);
#endif
}

std::streamsize MappedWriteBuf::xsputn(const char* s, std::streamsize n)
{
    if (n <= 0) return 0;
    reserve(mPos + std::size_t(n));
    std::memcpy(mBase + mPos, s, std::size_t(n));
    mPos += std::size_t(n);
    mHigh = std::max(mHigh, mPos);
    return n;
}

MappedWriteBuf::int_type MappedWriteBuf::overflow(int_type c)
{
    if (traits_type::eq_int_type(c, traits_type::eof())) return traits_type::not_eof(c);
    const char ch = traits_type::to_char_type(c);
    xsputn(&ch, 1);
    return c;
}

MappedWriteBuf::pos_type MappedWriteBuf::seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which)
{
    const off_type base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? off_type(mPos) : off_type(mHigh);
    return seekpos(pos_type(base + off), which);
}

MappedWriteBuf::pos_type MappedWriteBuf::seekpos(pos_type pos, std::ios_base::openmode which)
{
    if (!(which & std::ios_base::out) || off_type(pos) < 0 || std::size_t(off_type(pos)) > mHigh)
        return pos_type(off_type(-1));
    mPos = std::size_t(off_type(pos));
    return pos;
}

void MappedWriteBuf::release(char*& data, std::size_t& size, std::size_t& mapped)
{
    data = mBase;
    size = mHigh;
    mapped = mMapped;
    mBase = nullptr;
    mMapped = mPos = mHigh = 0;
}

VdbBytes::~VdbBytes() { clear(); }

VdbBytes::VdbBytes(VdbBytes&& o) noexcept
    : mData(std::exchange(o.mData, nullptr)), mSize(std::exchange(o.mSize, 0)), mMapped(std::exchange(o.mMapped, 0))
{
}

VdbBytes& VdbBytes::operator=(VdbBytes&& o) noexcept
{
    if (this != &o) {
        clear();
        mData = std::exchange(o.mData, nullptr);
        mSize = std::exchange(o.mSize, 0);
        mMapped = std::exchange(o.mMapped, 0);
    }
    return *this;
}

void VdbBytes::clear()
{
    if (mData) ::munmap(mData, mMapped);
    mData = nullptr;
    mSize = mMapped = 0;
}

VdbBytes VdbBytes::take(MappedWriteBuf& buf)
{
    VdbBytes b;
    buf.release(b.mData, b.mSize, b.mMapped);
    return b;
}

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/vdb_bytes.h — a .vdb file written to memory, in one block, without copies.
//
// In memory, lskit writes .vdb files whole (writeVdbBytes: the bytes writeVdb would put in a
// file) and the heads of the MPI build's pieces (their metadata and topology, which each rank
// sends to rank 0 before its leaves: vdb_merge.h SplitPiece, docs/scale-out.md). Through a
// std::stringstream that costs several copies of the bytes (the stream's buffer grows by
// reallocation, str() copies it, a second stream copies it again). VdbBytes holds the file in one anonymous memory mapping that grows with mremap (the
// kernel moves page tables, not bytes), written once by the archive writer, its content UUID
// set in place: the bytes are then read or sent from where they were written.
#pragma once

#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <cstddef>
#include <streambuf>

namespace lskit {

/// A stream buffer over one growing anonymous mapping (write-only; seeks move the write position
/// within what has been written, for the seekable layout's offsets patched after the fact).
/// Memory: the bytes written, rounded up to pages, plus the unused part of the last growth
/// (address space only until written). Throws std::bad_alloc when the mapping cannot grow.
class MappedWriteBuf : public std::streambuf {
public:
    /// `reserveBytes`: the expected size (a guess: the mapping grows past it when needed).
    explicit MappedWriteBuf(std::size_t reserveBytes = 0);
    ~MappedWriteBuf() override;
    MappedWriteBuf(const MappedWriteBuf&) = delete;
    MappedWriteBuf& operator=(const MappedWriteBuf&) = delete;

    char* data() { return mBase; }
    const char* data() const { return mBase; }
    /// Bytes written (the highest position reached).
    std::size_t size() const { return mHigh; }

    /// Hands the mapping over (data, size, mapped bytes for munmap); the buffer is empty after.
    void release(char*& data, std::size_t& size, std::size_t& mapped);

protected:
    std::streamsize xsputn(const char* s, std::streamsize n) override;
    int_type overflow(int_type c) override;
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override;
    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override;

private:
    void reserve(std::size_t bytes);
    char* mBase = nullptr;
    std::size_t mMapped = 0, mPos = 0, mHigh = 0;
};

/// The bytes of one .vdb file in memory (move-only; freed with it).
class VdbBytes {
public:
    VdbBytes() = default;
    ~VdbBytes();
    VdbBytes(VdbBytes&& o) noexcept;
    VdbBytes& operator=(VdbBytes&& o) noexcept;
    VdbBytes(const VdbBytes&) = delete;
    VdbBytes& operator=(const VdbBytes&) = delete;

    const char* data() const { return mData; }
    std::size_t size() const { return mSize; }
    /// Frees the bytes now.
    void clear();

    /// Takes the bytes written to `buf`.
    static VdbBytes take(MappedWriteBuf& buf);

private:
    char* mData = nullptr;
    std::size_t mSize = 0, mMapped = 0;
};

/// writeVdbStream()'s bytes (the same, content UUID included), written into memory in one
/// place: for a file that travels (an MPI rank's piece) rather than one on disk. Throws IoError
/// ("<memory>") when OpenVDB fails, std::bad_alloc when memory runs out.
VdbBytes writeVdbBytes(const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& fileMetadata = openvdb::MetaMap(),
                       const VdbWriteOptions& options = {});

} // namespace lskit

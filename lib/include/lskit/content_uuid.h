// SPDX-License-Identifier: Apache-2.0
// lskit/content_uuid.h — the UUID of a file derived from its own bytes, so that a file is
// reproducible.
//
// Every .vdb file carries a 36-character UUID in its header, which OpenVDB draws at random: two
// writes of the same grids differ in those 36 bytes. lskit writes instead a name-based UUID
// (RFC 4122 version 5: SHA-1 of a fixed lskit namespace UUID and a name) whose name is a 128-bit
// digest of every other byte of the file (the header before the UUID, which holds the format and
// OpenVDB versions, and everything after it). The same grids, metadata and options therefore give
// the same file on every run, on every machine and whatever the thread count, and any change of
// a voxel, a metadata value or the codec gives another UUID: build caches and content-addressed
// stores can trust it. The digest is not cryptographic (a fast 64-bit-lane mix, several GB/s):
// it is not meant to resist a forger.
#pragma once

#include <cstddef>
#include <cstdint>
#include <streambuf>
#include <string>

namespace lskit {

/// A streaming 128-bit digest of a byte sequence: the same bytes give the same digest however
/// they are split into update() calls. Not thread-safe (one writer).
class ContentDigest {
public:
    ContentDigest();
    void update(const void* data, std::size_t n);
    /// The digest of everything given so far (does not change the state: update() may go on).
    void digest(std::uint8_t out[16]) const;
    std::uint64_t size() const { return mLength; }

private:
    void stripe(const unsigned char* p);
    std::uint64_t mLane[4];
    unsigned char mPending[32];
    std::size_t mPendingBytes = 0;
    std::uint64_t mLength = 0;
};

/// The version-5 UUID (lower-case, 8-4-4-4-12 hex digits: the form OpenVDB writes) whose name is
/// `digest`, in lskit's namespace.
std::string contentUuid(const std::uint8_t digest[16]);

/// A stream buffer that forwards everything to `target` and feeds it to a ContentDigest on the
/// way (for writers that must hash the bytes they stream).
class DigestingStreamBuf : public std::streambuf {
public:
    explicit DigestingStreamBuf(std::streambuf* target) : mTarget(target) {}
    ContentDigest& digest() { return mDigest; }
    /// Bytes forwarded so far.
    std::uint64_t written() const { return mDigest.size(); }

protected:
    std::streamsize xsputn(const char* s, std::streamsize n) override;
    int_type overflow(int_type c) override;
    int sync() override { return mTarget->pubsync(); }

private:
    std::streambuf* mTarget;
    ContentDigest mDigest;
};

} // namespace lskit

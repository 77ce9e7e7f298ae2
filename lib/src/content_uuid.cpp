// SPDX-License-Identifier: Apache-2.0
#include "lskit/content_uuid.h"

#include <boost/uuid/name_generator_sha1.hpp>
#include <boost/uuid/string_generator.hpp>
#include <boost/uuid/uuid_io.hpp>

#include <cstring>

namespace lskit {

namespace {

// 64-bit odd multipliers with well-mixed bits (the primes of the xxHash family).
constexpr std::uint64_t kP1 = 0x9E3779B185EBCA87ull, kP2 = 0xC2B2AE3D27D4EB4Full, kP3 = 0x165667B19E3779F9ull,
                        kP4 = 0x85EBCA77C2B2AE63ull, kP5 = 0x27D4EB2F165667C5ull;

inline std::uint64_t rotl(std::uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }

inline std::uint64_t load64(const unsigned char* p)
{
    std::uint64_t v;
    std::memcpy(&v, p, 8); // (little-endian machines: the digest is defined on the bytes as stored)
    return v;
}

inline std::uint64_t round(std::uint64_t acc, std::uint64_t in) { return rotl(acc + in * kP2, 31) * kP1; }

inline std::uint64_t avalanche(std::uint64_t h)
{
    h ^= h >> 33;
    h *= kP2;
    h ^= h >> 29;
    h *= kP3;
    h ^= h >> 32;
    return h;
}

} // namespace

ContentDigest::ContentDigest() : mLane{kP1 + kP2, kP2, 0, 0 - kP1} {}

void ContentDigest::stripe(const unsigned char* p)
{
    for (int i = 0; i < 4; ++i) mLane[i] = round(mLane[i], load64(p + 8 * i));
}

void ContentDigest::update(const void* data, std::size_t n)
{
    const auto* p = static_cast<const unsigned char*>(data);
    mLength += n;
    if (mPendingBytes > 0) {
        const std::size_t take = std::min(n, sizeof mPending - mPendingBytes);
        std::memcpy(mPending + mPendingBytes, p, take);
        mPendingBytes += take;
        p += take;
        n -= take;
        if (mPendingBytes < sizeof mPending) return;
        stripe(mPending);
        mPendingBytes = 0;
    }
    for (; n >= 32; p += 32, n -= 32) stripe(p);
    std::memcpy(mPending, p, n);
    mPendingBytes = n;
}

void ContentDigest::digest(std::uint8_t out[16]) const
{
    // Two finalisations of the four lanes, the length and the pending tail, mixed differently.
    std::uint64_t a = rotl(mLane[0], 1) + rotl(mLane[1], 7) + rotl(mLane[2], 12) + rotl(mLane[3], 18);
    std::uint64_t b = rotl(mLane[0], 18) ^ rotl(mLane[1], 12) ^ rotl(mLane[2], 7) ^ rotl(mLane[3], 1);
    a ^= mLength * kP5;
    b += mLength * kP4;
    for (std::size_t i = 0; i < mPendingBytes; ++i) {
        a = rotl(a ^ (mPending[i] * kP5), 11) * kP1;
        b = rotl(b + (mPending[i] * kP3), 17) * kP4;
    }
    for (int i = 0; i < 4; ++i) {
        a = round(a, mLane[i]) ^ kP4;
        b = round(b, mLane[3 - i] ^ kP3);
    }
    a = avalanche(a ^ rotl(b, 29));
    b = avalanche(b + a);
    std::memcpy(out, &a, 8);
    std::memcpy(out + 8, &b, 8);
}

std::string contentUuid(const std::uint8_t digest[16])
{
    // lskit's namespace: the version-5 UUID of the URL "lskit:vdb-content" in RFC 4122's URL namespace.
    static const boost::uuids::uuid ns =
        boost::uuids::name_generator_sha1(boost::uuids::ns::url())("lskit:vdb-content");
    const boost::uuids::uuid u = boost::uuids::name_generator_sha1(ns)(digest, 16);
    return boost::uuids::to_string(u);
}

std::streamsize DigestingStreamBuf::xsputn(const char* s, std::streamsize n)
{
    const std::streamsize w = mTarget->sputn(s, n);
    if (w > 0) mDigest.update(s, std::size_t(w));
    return w;
}

DigestingStreamBuf::int_type DigestingStreamBuf::overflow(int_type c)
{
    if (traits_type::eq_int_type(c, traits_type::eof())) return traits_type::not_eof(c);
    const char ch = traits_type::to_char_type(c);
    return xsputn(&ch, 1) == 1 ? c : traits_type::eof();
}

} // namespace lskit

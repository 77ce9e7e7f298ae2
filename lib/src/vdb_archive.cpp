// SPDX-License-Identifier: Apache-2.0
#include "vdb_archive.h"

#include "lskit/content_uuid.h"
#include "lskit/error.h"

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <ostream>
#include <sstream>
#include <vector>

namespace lskit::detail {

std::string ArchiveGlue::header(bool seekable) const
{
    std::ostringstream hs(std::ios::binary);
    writeHeader(hs, seekable);
    std::string h = std::move(hs).str();
    const std::string uuid = getUniqueTag();
    if (h.size() < kUuidChars || uuid.size() != kUuidChars || h.compare(h.size() - kUuidChars, kUuidChars, uuid) != 0)
        throw openvdb::IoError("unexpected VDB header layout (no UUID at its end)");
    return h;
}

void writeWithContentUuid(std::ostream& os, const std::string& header, const std::function<void(std::ostream&)>& body)
{
    const std::streampos start = os.tellp();
    if (start == std::streampos(-1)) throw openvdb::IoError("the stream cannot seek back to write the file's UUID");
    os.write(header.data(), std::streamsize(header.size()));
    DigestingStreamBuf digesting(os.rdbuf());
    digesting.digest().update(header.data(), header.size() - kUuidChars);
    {
        std::ostream out(&digesting);
        out.copyfmt(os); // OpenVDB's stream state (compression, metadata) and the exception mask
        body(out);
        out.flush();
        if (out.fail()) os.setstate(std::ios::badbit);
    }
    std::uint8_t d[16];
    digesting.digest().digest(d);
    const std::string uuid = contentUuid(d);
    const std::streampos end = os.tellp();
    os.seekp(start + std::streamoff(header.size() - kUuidChars));
    os.write(uuid.data(), std::streamsize(uuid.size()));
    os.seekp(end);
}

void setContentUuid(const std::string& path, std::size_t headerBytes)
{
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    if (!f) throw IoError(path, std::string("cannot reopen to write its UUID: ") + std::strerror(errno));
    ContentDigest d;
    std::vector<char> buf(1 << 20);
    f.read(buf.data(), std::streamsize(headerBytes));
    if (std::size_t(f.gcount()) != headerBytes) throw IoError(path, "shorter than a VDB header");
    d.update(buf.data(), headerBytes - kUuidChars);
    while (f) {
        f.read(buf.data(), std::streamsize(buf.size()));
        if (f.gcount() > 0) d.update(buf.data(), std::size_t(f.gcount()));
    }
    f.clear();
    std::uint8_t b[16];
    d.digest(b);
    const std::string uuid = contentUuid(b);
    f.seekp(std::streamoff(headerBytes - kUuidChars));
    f.write(uuid.data(), std::streamsize(uuid.size()));
    f.flush();
    if (!f) throw IoError(path, std::string("cannot write its UUID: ") + std::strerror(errno));
}

} // namespace lskit::detail

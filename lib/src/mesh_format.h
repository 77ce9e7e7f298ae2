// SPDX-License-Identifier: Apache-2.0
// Private to the mesh file formats (mesh_io.cpp, mesh_ply.cpp, mesh_obj.cpp, mesh_stl.cpp): the
// interface every format implements, and the helpers the writers and text readers share.
//
// A format is a reader and a writer behind one MeshFormatIo record; mesh_io.cpp selects the
// record by file extension (meshFormatFromPath) and does what is common: validation, atomic
// writing through a Sink, reading the whole file into memory.
#pragma once

#include "lskit/error.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "writeback_file_buf.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fcntl.h>
#include <memory>
#include <string>
#include <string_view>
#include <unistd.h>
#include <vector>

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the binary mesh writers assume a little-endian host");

namespace lskit::mesh_detail {

/// An output file with error checks (ENOSPC, EIO, ...): the writes go through the .vdb writer's
/// file buffer (writeback_file_buf.h), which hands each complete 8 MiB to the disk as it goes, so
/// that the final fsync waits for less.
class Sink {
public:
    Sink(const std::string& tmp, const std::string& target) : mTarget(target)
    {
        if (!mFile.open(tmp))
            throw IoError(target, std::string("cannot open a temporary file for writing: ") + std::strerror(errno));
    }
    void write(const char* p, std::size_t n)
    {
        if (n > 0 && mFile.sputn(p, std::streamsize(n)) != std::streamsize(n)) fail();
    }
    void write(const std::string& s) { write(s.data(), s.size()); }
    /// Writes what is buffered and closes: throws IoError when that fails.
    void close()
    {
        if (!mFile.close()) fail();
    }

private:
    [[noreturn]] void fail() const
    {
        const int err = mFile.error();
        throw IoError(mTarget, std::string("cannot write") + (err == ENOSPC || err == EDQUOT ? " (disk full)" : "") + ": "
                                   + std::strerror(err));
    }
    std::string mTarget;
    detail::WritebackFileBuf mFile;
};

/// Formats items [0, count) in parallel blocks and writes them in order. `format(i, p)` writes
/// item i at p (at most maxBytes bytes) and returns the end.
template<class F>
inline void emit(Sink& out, std::size_t count, std::size_t maxBytes, const F& format)
{
    constexpr std::size_t kBlock = 1 << 15, kBatch = 16;
    struct Buf {
        std::unique_ptr<char[]> data;
        std::size_t capacity = 0, size = 0;
    };
    std::vector<Buf> bufs(kBatch);
    const std::size_t blocks = (count + kBlock - 1) / kBlock;
    for (std::size_t b0 = 0; b0 < blocks; b0 += kBatch) {
        const std::size_t nb = std::min(kBatch, blocks - b0);
        tbb::parallel_for(std::size_t(0), nb, [&](std::size_t j) {
            Buf& buf = bufs[j];
            const std::size_t lo = (b0 + j) * kBlock, hi = std::min(count, lo + kBlock);
            const std::size_t need = (hi - lo) * maxBytes;
            if (buf.capacity < need) {
                buf.data.reset(new char[need]);
                buf.capacity = need;
            }
            char* p = buf.data.get();
            for (std::size_t i = lo; i < hi; ++i) p = format(i, p);
            buf.size = std::size_t(p - buf.data.get());
        });
        for (std::size_t j = 0; j < nb; ++j) out.write(bufs[j].data.get(), bufs[j].size);
    }
}

template<class T>
inline char* put(char* p, const T& v)
{
    std::memcpy(p, &v, sizeof(T));
    return p + sizeof(T);
}

inline char* putNum(char* p, float v)
{
    return std::to_chars(p, p + 32, v).ptr;
}
inline char* putNum(char* p, unsigned v) { return std::to_chars(p, p + 16, v).ptr; }
inline char* putNum(char* p, std::size_t v) { return std::to_chars(p, p + 24, v).ptr; }
inline char* putStr(char* p, const char* s)
{
    const std::size_t n = std::strlen(s);
    std::memcpy(p, s, n);
    return p + n;
}

constexpr std::size_t kFloatChars = 16; // "-1.17549435e-38" is 15; to_chars shortest never exceeds 16

inline std::string oneLine(std::string s)
{
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

// ---- text reading -------------------------------------------------------------------------------

/// Splits text into lines (LF or CRLF), numbering them from 1.
class LineReader {
public:
    explicit LineReader(std::string_view text, std::size_t firstLine = 1) : mRest(text), mNext(firstLine) {}
    bool next(std::string_view& line)
    {
        if (mRest.empty()) return false;
        const std::size_t nl = mRest.find('\n');
        line = mRest.substr(0, nl);
        mRest = nl == std::string_view::npos ? std::string_view() : mRest.substr(nl + 1);
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        mLine = mNext++;
        return true;
    }
    std::size_t line() const { return mLine; }
    std::string_view rest() const { return mRest; }

private:
    std::string_view mRest;
    std::size_t mNext, mLine = 0;
};

inline bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

/// Whitespace-separated words of a line.
inline void words(std::string_view line, std::vector<std::string_view>& out)
{
    out.clear();
    std::size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && isBlank(line[i])) ++i;
        const std::size_t s = i;
        while (i < line.size() && !isBlank(line[i])) ++i;
        if (i > s) out.push_back(line.substr(s, i - s));
    }
}

inline std::string quoted(std::string_view w)
{
    std::string s(w.substr(0, 40));
    if (w.size() > 40) s += "...";
    return "'" + s + "'";
}

inline bool parseDouble(std::string_view w, double& v)
{
    if (!w.empty() && w[0] == '+') w.remove_prefix(1);
    const auto r = std::from_chars(w.data(), w.data() + w.size(), v);
    return r.ec == std::errc() && r.ptr == w.data() + w.size();
}

inline bool parseInt(std::string_view w, long long& v)
{
    if (!w.empty() && w[0] == '+') w.remove_prefix(1);
    const auto r = std::from_chars(w.data(), w.data() + w.size(), v);
    return r.ec == std::errc() && r.ptr == w.data() + w.size();
}

/// Adds a polygon: a triangle, a quad, or a fan of triangles.
inline void addPolygon(Mesh& m, const std::vector<unsigned>& v)
{
    if (v.size() == 3) m.triangles.emplace_back(v[0], v[1], v[2]);
    else if (v.size() == 4) m.quads.emplace_back(v[0], v[1], v[2], v[3]);
    else
        for (std::size_t k = 1; k + 1 < v.size(); ++k) m.triangles.emplace_back(v[0], v[k], v[k + 1]);
}

// ---- the interface ------------------------------------------------------------------------------

/// One mesh file format.
struct MeshFormatIo {
    MeshFormat format;
    const char* name;      ///< "PLY"
    const char* extension; ///< ".ply" (lower case)
    /// Writes `mesh` (validated, < 2³¹ vertices) to `out` (the temporary file); throws IoError,
    /// InputError for what the format cannot hold.
    void (*write)(Sink& out, const Mesh& mesh, const MeshWriteOptions& options);
    /// Parses the file's bytes; `path` names the file in MeshFileError messages.
    Mesh (*read)(const std::string& path, const std::string& data);
};

const MeshFormatIo& plyFormat(); ///< mesh_ply.cpp
const MeshFormatIo& objFormat(); ///< mesh_obj.cpp
const MeshFormatIo& stlFormat(); ///< mesh_stl.cpp

} // namespace lskit::mesh_detail

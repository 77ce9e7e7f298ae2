#include "lskit/mesh_io.h"

#include "lskit/error.h"
#include "lskit/vdb_io.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fcntl.h>
#include <memory>
#include <string_view>
#include <sys/stat.h>
#include <unistd.h>
#include <unordered_map>

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the binary mesh writers assume a little-endian host");

namespace lskit {

MeshFileError::MeshFileError(const std::string& path, std::size_t line, std::size_t offset, bool binary,
                             const std::string& detail)
    : BadFileError(path, detail), mDetail(detail), mLine(binary ? 0 : line), mOffset(offset), mBinary(binary)
{
    if (binary) mMessage = path + ": byte " + std::to_string(offset) + ": " + detail;
    else if (line > 0) mMessage = path + ":" + std::to_string(line) + ": " + detail;
    else mMessage = path + ": " + detail;
}

namespace {

std::string lower(std::string s)
{
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

} // namespace

MeshFormat meshFormatFromPath(const std::string& path)
{
    const auto slash = path.find_last_of('/');
    const auto dot = path.find_last_of('.');
    const std::string ext = dot == std::string::npos || (slash != std::string::npos && dot < slash) ? std::string()
                                                                                                     : lower(path.substr(dot));
    if (ext == ".ply") return MeshFormat::Ply;
    if (ext == ".obj") return MeshFormat::Obj;
    if (ext == ".stl") return MeshFormat::Stl;
    throw InputError(path + ": unknown mesh format " + (ext.empty() ? std::string("(no extension)") : "'" + ext + "'")
                     + "; use .ply, .obj or .stl");
}

const char* meshFormatName(MeshFormat f)
{
    switch (f) {
    case MeshFormat::Ply: return "PLY";
    case MeshFormat::Obj: return "OBJ";
    case MeshFormat::Stl: return "STL";
    }
    return "?";
}

// =================================================================================================
// Writing

namespace {

/// An output file descriptor with error checks (ENOSPC, EIO, ...) on every write.
class Sink {
public:
    Sink(const std::string& tmp, const std::string& target) : mTarget(target)
    {
        mFd = ::open(tmp.c_str(), O_WRONLY | O_TRUNC | O_CLOEXEC);
        if (mFd < 0) throw IoError(target, std::string("cannot open a temporary file for writing: ") + std::strerror(errno));
    }
    ~Sink()
    {
        if (mFd >= 0) ::close(mFd);
    }
    void write(const char* p, std::size_t n)
    {
        while (n > 0) {
            const ssize_t w = ::write(mFd, p, n);
            if (w < 0) {
                if (errno == EINTR) continue;
                const int err = errno;
                throw IoError(mTarget, std::string("cannot write") + (err == ENOSPC || err == EDQUOT ? " (disk full)" : "")
                                           + ": " + std::strerror(err));
            }
            p += w;
            n -= std::size_t(w);
        }
    }
    void write(const std::string& s) { write(s.data(), s.size()); }
    void close()
    {
        const int fd = mFd;
        mFd = -1;
        if (::close(fd) != 0) throw IoError(mTarget, std::string("cannot write: ") + std::strerror(errno));
    }

private:
    std::string mTarget;
    int mFd = -1;
};

/// Formats items [0, count) in parallel blocks and writes them in order. `format(i, p)` writes
/// item i at p (at most maxBytes bytes) and returns the end.
template<class F>
void emit(Sink& out, std::size_t count, std::size_t maxBytes, const F& format)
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

std::string oneLine(std::string s)
{
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

void writePly(Sink& out, const Mesh& m, const MeshWriteOptions& o)
{
    const bool normals = o.normals && !m.normals.empty(), colors = !m.colors.empty();
    for (const auto& a : m.attributes) {
        if (a.name.empty() || std::any_of(a.name.begin(), a.name.end(), [](char c) {
                return std::isspace(static_cast<unsigned char>(c)) || !std::isprint(static_cast<unsigned char>(c));
            }))
            throw InputError("PLY: attribute name \"" + a.name + "\" must be one word of printable characters");
        for (const char* r : {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"})
            if (a.name == r) throw InputError("PLY: attribute name \"" + a.name + "\" is reserved");
    }
    std::string h = "ply\nformat ";
    h += o.ascii ? "ascii 1.0\n" : "binary_little_endian 1.0\n";
    if (!o.comment.empty()) h += "comment " + oneLine(o.comment) + "\n";
    h += "element vertex " + std::to_string(m.points.size()) + "\n";
    h += "property float x\nproperty float y\nproperty float z\n";
    if (normals) h += "property float nx\nproperty float ny\nproperty float nz\n";
    for (const auto& a : m.attributes) h += "property float " + a.name + "\n";
    if (colors) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    h += "element face " + std::to_string(m.faceCount()) + "\n";
    h += "property list uchar int vertex_indices\nend_header\n";
    out.write(h);

    const std::size_t nattr = m.attributes.size();
    const std::size_t nt = m.triangles.size(), nq = m.quads.size();
    if (!o.ascii) {
        const std::size_t vbytes = 12 + (normals ? 12 : 0) + 4 * nattr + (colors ? 3 : 0);
        emit(out, m.points.size(), vbytes, [&](std::size_t i, char* p) {
            p = put(p, m.points[i]);
            if (normals) p = put(p, m.normals[i]);
            for (const auto& a : m.attributes) p = put(p, a.values[i]);
            if (colors) p = put(p, m.colors[i]);
            return p;
        });
        emit(out, nt, 13, [&](std::size_t i, char* p) {
            *p++ = 3;
            return put(p, m.triangles[i]);
        });
        emit(out, nq, 17, [&](std::size_t i, char* p) {
            *p++ = 4;
            return put(p, m.quads[i]);
        });
        return;
    }
    const std::size_t vbytes = (6 + nattr) * (kFloatChars + 1) + 12 + 1;
    emit(out, m.points.size(), vbytes, [&](std::size_t i, char* p) {
        for (int k = 0; k < 3; ++k) {
            if (k) *p++ = ' ';
            p = putNum(p, m.points[i][k]);
        }
        if (normals)
            for (int k = 0; k < 3; ++k) {
                *p++ = ' ';
                p = putNum(p, m.normals[i][k]);
            }
        for (const auto& a : m.attributes) {
            *p++ = ' ';
            p = putNum(p, a.values[i]);
        }
        if (colors)
            for (int k = 0; k < 3; ++k) {
                *p++ = ' ';
                p = putNum(p, unsigned(m.colors[i][k]));
            }
        *p++ = '\n';
        return p;
    });
    emit(out, nt, 2 + 3 * 11 + 1, [&](std::size_t i, char* p) {
        *p++ = '3';
        for (int k = 0; k < 3; ++k) {
            *p++ = ' ';
            p = putNum(p, unsigned(m.triangles[i][k]));
        }
        *p++ = '\n';
        return p;
    });
    emit(out, nq, 2 + 4 * 11 + 1, [&](std::size_t i, char* p) {
        *p++ = '4';
        for (int k = 0; k < 4; ++k) {
            *p++ = ' ';
            p = putNum(p, unsigned(m.quads[i][k]));
        }
        *p++ = '\n';
        return p;
    });
}

void writeObj(Sink& out, const Mesh& m, const MeshWriteOptions& o)
{
    const bool normals = o.normals && !m.normals.empty(), colors = !m.colors.empty();
    std::string h;
    if (!o.comment.empty()) h += "# " + oneLine(o.comment) + "\n";
    h += "# " + std::to_string(m.points.size()) + " vertices, " + std::to_string(m.faceCount()) + " faces\n";
    out.write(h);
    emit(out, m.points.size(), 2 + 6 * (kFloatChars + 1) + 1, [&](std::size_t i, char* p) {
        *p++ = 'v';
        for (int k = 0; k < 3; ++k) {
            *p++ = ' ';
            p = putNum(p, m.points[i][k]);
        }
        if (colors)
            for (int k = 0; k < 3; ++k) {
                *p++ = ' ';
                p = putNum(p, float(m.colors[i][k]) / 255.0f);
            }
        *p++ = '\n';
        return p;
    });
    if (normals)
        emit(out, m.normals.size(), 3 + 3 * (kFloatChars + 1) + 1, [&](std::size_t i, char* p) {
            *p++ = 'v';
            *p++ = 'n';
            for (int k = 0; k < 3; ++k) {
                *p++ = ' ';
                p = putNum(p, m.normals[i][k]);
            }
            *p++ = '\n';
            return p;
        });
    auto face = [normals](const auto& f, int n, char* p) {
        *p++ = 'f';
        for (int k = 0; k < n; ++k) {
            *p++ = ' ';
            const unsigned v = unsigned(f[k]) + 1;
            p = putNum(p, v);
            if (normals) {
                *p++ = '/';
                *p++ = '/';
                p = putNum(p, v);
            }
        }
        *p++ = '\n';
        return p;
    };
    emit(out, m.triangles.size(), 2 + 3 * 24 + 1, [&](std::size_t i, char* p) { return face(m.triangles[i], 3, p); });
    emit(out, m.quads.size(), 2 + 4 * 24 + 1, [&](std::size_t i, char* p) { return face(m.quads[i], 4, p); });
}

openvdb::Vec3f facetNormal(const Mesh& m, const openvdb::Vec3I& t)
{
    const openvdb::Vec3d a(m.points[t[0]]), b(m.points[t[1]]), c(m.points[t[2]]);
    openvdb::Vec3d n = (b - a).cross(c - a);
    const double len = n.length();
    if (!(len > 0)) return openvdb::Vec3f(0.0f);
    n /= len;
    return openvdb::Vec3f(float(n[0]), float(n[1]), float(n[2]));
}

void writeStl(Sink& out, const Mesh& m, const MeshWriteOptions& o)
{
    // Triangles of each quad (0..2) and their total.
    const std::size_t nt = m.triangles.size(), nq = m.quads.size();
    const std::size_t fromQuads = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, nq, 1 << 14), std::size_t(0),
        [&](const tbb::blocked_range<std::size_t>& r, std::size_t acc) {
            openvdb::Vec3I t[2];
            for (std::size_t i = r.begin(); i != r.end(); ++i) acc += std::size_t(splitQuad(m.points, m.quads[i], t));
            return acc;
        },
        std::plus<std::size_t>());
    const std::size_t total = nt + fromQuads;
    if (total > 0xffffffffu) throw InputError("STL: " + std::to_string(total) + " triangles do not fit a binary STL");

    if (!o.ascii) {
        char header[80];
        std::memset(header, ' ', sizeof header);
        const std::string text = "binary STL, " + oneLine(o.comment); // must not begin with "solid"
        std::memcpy(header, text.data(), std::min(text.size(), sizeof header));
        out.write(header, sizeof header);
        const std::uint32_t n = std::uint32_t(total);
        out.write(reinterpret_cast<const char*>(&n), 4);
        auto record = [&](const openvdb::Vec3I& t, char* p) {
            p = put(p, facetNormal(m, t));
            for (int k = 0; k < 3; ++k) p = put(p, m.points[t[k]]);
            return put(p, std::uint16_t(0));
        };
        emit(out, nt, 50, [&](std::size_t i, char* p) { return record(m.triangles[i], p); });
        emit(out, nq, 100, [&](std::size_t i, char* p) {
            openvdb::Vec3I t[2];
            const int n = splitQuad(m.points, m.quads[i], t);
            for (int k = 0; k < n; ++k) p = record(t[k], p);
            return p;
        });
        return;
    }
    std::string name = oneLine(o.comment);
    std::replace(name.begin(), name.end(), ' ', '_');
    out.write("solid " + name + "\n");
    constexpr std::size_t kRecord = 16 + 3 * (kFloatChars + 1) + 1 + 13 + 3 * (10 + 3 * (kFloatChars + 1) + 1) + 10 + 10;
    auto record = [&](const openvdb::Vec3I& t, char* p) {
        const openvdb::Vec3f n = facetNormal(m, t);
        p = putStr(p, "facet normal");
        for (int k = 0; k < 3; ++k) {
            *p++ = ' ';
            p = putNum(p, n[k]);
        }
        p = putStr(p, "\n outer loop\n");
        for (int v = 0; v < 3; ++v) {
            p = putStr(p, "  vertex");
            for (int k = 0; k < 3; ++k) {
                *p++ = ' ';
                p = putNum(p, m.points[t[v]][k]);
            }
            *p++ = '\n';
        }
        return putStr(p, " endloop\nendfacet\n");
    };
    emit(out, nt, kRecord, [&](std::size_t i, char* p) { return record(m.triangles[i], p); });
    emit(out, nq, 2 * kRecord, [&](std::size_t i, char* p) {
        openvdb::Vec3I t[2];
        const int n = splitQuad(m.points, m.quads[i], t);
        for (int k = 0; k < n; ++k) p = record(t[k], p);
        return p;
    });
    out.write("endsolid " + name + "\n");
}

} // namespace

void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, const MeshWriteOptions& o)
{
    mesh.validate();
    if (mesh.points.size() > 0x7fffffffu)
        throw InputError(path + ": " + std::to_string(mesh.points.size()) + " vertices exceed the 2^31 a mesh file can index");
    writeAtomically(path, [&](const std::string& tmp) {
        Sink out(tmp, path);
        switch (format) {
        case MeshFormat::Ply: writePly(out, mesh, o); break;
        case MeshFormat::Obj: writeObj(out, mesh, o); break;
        case MeshFormat::Stl: writeStl(out, mesh, o); break;
        }
        out.close();
    });
}

void writeMesh(const std::string& path, const Mesh& mesh, const MeshWriteOptions& o)
{
    writeMesh(path, meshFormatFromPath(path), mesh, o);
}

// =================================================================================================
// Reading

namespace {

std::string slurp(const std::string& path)
{
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) throw IoError(path, std::string("cannot open: ") + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw IoError(path, "is a directory, not a mesh file");
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw IoError(path, std::string("cannot open: ") + std::strerror(errno));
    std::string data;
    data.resize(std::size_t(st.st_size));
    std::size_t got = 0;
    for (;;) {
        if (got == data.size()) data.resize(std::max<std::size_t>(4096, 2 * data.size()));
        const ssize_t r = ::read(fd, &data[got], data.size() - got);
        if (r < 0) {
            if (errno == EINTR) continue;
            const int err = errno;
            ::close(fd);
            throw IoError(path, std::string("cannot read: ") + std::strerror(err));
        }
        if (r == 0) break;
        got += std::size_t(r);
    }
    ::close(fd);
    data.resize(got);
    return data;
}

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
void words(std::string_view line, std::vector<std::string_view>& out)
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

std::string quoted(std::string_view w)
{
    std::string s(w.substr(0, 40));
    if (w.size() > 40) s += "...";
    return "'" + s + "'";
}

bool parseDouble(std::string_view w, double& v)
{
    if (!w.empty() && w[0] == '+') w.remove_prefix(1);
    const auto r = std::from_chars(w.data(), w.data() + w.size(), v);
    return r.ec == std::errc() && r.ptr == w.data() + w.size();
}

bool parseInt(std::string_view w, long long& v)
{
    if (!w.empty() && w[0] == '+') w.remove_prefix(1);
    const auto r = std::from_chars(w.data(), w.data() + w.size(), v);
    return r.ec == std::errc() && r.ptr == w.data() + w.size();
}

/// Adds a polygon: a triangle, a quad, or a fan of triangles.
void addPolygon(Mesh& m, const std::vector<unsigned>& v)
{
    if (v.size() == 3) m.triangles.emplace_back(v[0], v[1], v[2]);
    else if (v.size() == 4) m.quads.emplace_back(v[0], v[1], v[2], v[3]);
    else
        for (std::size_t k = 1; k + 1 < v.size(); ++k) m.triangles.emplace_back(v[0], v[k], v[k + 1]);
}

// ---- OBJ ----------------------------------------------------------------------------------------

Mesh readObj(const std::string& path, const std::string& text)
{
    auto fail = [&](std::size_t line, const std::string& what) { return MeshFileError(path, line, 0, false, what); };
    Mesh m;
    std::vector<openvdb::Vec3f> vn;
    std::vector<std::array<float, 3>> vcol;
    std::vector<int> normalOf; // per vertex: index into vn, -1 none, -2 conflicting
    bool allColored = true;
    LineReader lines(text);
    std::string_view line;
    std::vector<std::string_view> w;
    std::vector<unsigned> poly;
    while (lines.next(line)) {
        const std::size_t hash = line.find('#');
        if (hash != std::string_view::npos) line = line.substr(0, hash);
        words(line, w);
        if (w.empty()) continue;
        const std::size_t ln = lines.line();
        if (w[0] == "v") {
            const std::size_t n = w.size() - 1;
            if (n != 3 && n != 4 && n != 6)
                throw fail(ln, "expected 'v x y z' (optionally w, or r g b), got " + std::to_string(n) + " values");
            double c[6];
            for (std::size_t k = 0; k < n; ++k)
                if (!parseDouble(w[k + 1], c[k]) || !std::isfinite(c[k]))
                    throw fail(ln, "expected a finite number for vertex value " + std::to_string(k + 1) + ", got " + quoted(w[k + 1]));
            m.points.emplace_back(float(c[0]), float(c[1]), float(c[2]));
            if (n == 6) vcol.push_back({float(c[3]), float(c[4]), float(c[5])});
            else {
                allColored = false;
                vcol.push_back({0, 0, 0});
            }
            normalOf.push_back(-1);
        } else if (w[0] == "vn") {
            if (w.size() != 4) throw fail(ln, "expected 'vn x y z', got " + std::to_string(w.size() - 1) + " values");
            double c[3];
            for (int k = 0; k < 3; ++k)
                if (!parseDouble(w[k + 1], c[k]) || !std::isfinite(c[k]))
                    throw fail(ln, "expected a finite number for normal value " + std::to_string(k + 1) + ", got " + quoted(w[k + 1]));
            vn.emplace_back(float(c[0]), float(c[1]), float(c[2]));
        } else if (w[0] == "f") {
            if (w.size() < 4) throw fail(ln, "a face needs at least 3 vertices, got " + std::to_string(w.size() - 1));
            poly.clear();
            for (std::size_t k = 1; k < w.size(); ++k) {
                const std::string_view ref = w[k];
                const std::size_t s1 = ref.find('/');
                long long vi = 0, ni = 0;
                if (!parseInt(ref.substr(0, s1), vi) || vi == 0)
                    throw fail(ln, "expected a vertex index (non-zero integer, v, v/t, v//n or v/t/n) for face corner "
                                       + std::to_string(k) + ", got " + quoted(ref));
                const long long nv = (long long)m.points.size();
                const long long v = vi > 0 ? vi - 1 : nv + vi;
                if (v < 0 || v >= nv)
                    throw fail(ln, "vertex index " + std::to_string(vi) + " of face corner " + std::to_string(k)
                                       + " is out of range (" + std::to_string(nv) + " vertices defined so far)");
                if (s1 != std::string_view::npos) {
                    const std::size_t s2 = ref.find('/', s1 + 1);
                    if (s2 != std::string_view::npos && s2 + 1 < ref.size()) {
                        const long long nn = (long long)vn.size();
                        if (!parseInt(ref.substr(s2 + 1), ni) || ni == 0)
                            throw fail(ln, "expected a normal index after '//' in " + quoted(ref));
                        const long long n = ni > 0 ? ni - 1 : nn + ni;
                        if (n < 0 || n >= nn)
                            throw fail(ln, "normal index " + std::to_string(ni) + " is out of range ("
                                               + std::to_string(nn) + " normals defined so far)");
                        int& slot = normalOf[std::size_t(v)];
                        if (slot == -1) slot = int(n);
                        else if (slot >= 0 && !(vn[std::size_t(slot)] == vn[std::size_t(n)])) slot = -2;
                    }
                }
                poly.push_back(unsigned(v));
            }
            addPolygon(m, poly);
        }
        // Other statements (vt, vp, l, p, o, g, s, usemtl, mtllib, ...) carry nothing we read.
    }
    if (m.points.empty()) throw MeshFileError(path, 0, 0, false, "no vertices ('v' lines) found: not an OBJ mesh?");
    if (!vn.empty() && std::all_of(normalOf.begin(), normalOf.end(), [](int s) { return s >= 0; })) {
        m.normals.resize(m.points.size());
        for (std::size_t i = 0; i < m.points.size(); ++i) m.normals[i] = vn[std::size_t(normalOf[i])];
    }
    if (allColored) {
        m.colors.resize(m.points.size());
        for (std::size_t i = 0; i < m.points.size(); ++i)
            for (int k = 0; k < 3; ++k)
                m.colors[i][k] = std::uint8_t(std::lround(std::clamp(vcol[i][k], 0.0f, 1.0f) * 255.0f));
    }
    return m;
}

// ---- PLY ----------------------------------------------------------------------------------------

enum class PType { I8, U8, I16, U16, I32, U32, F32, F64 };

bool parsePType(std::string_view w, PType& t)
{
    static const std::pair<const char*, PType> names[] = {
        {"char", PType::I8},   {"int8", PType::I8},     {"uchar", PType::U8},    {"uint8", PType::U8},
        {"short", PType::I16}, {"int16", PType::I16},   {"ushort", PType::U16},  {"uint16", PType::U16},
        {"int", PType::I32},   {"int32", PType::I32},   {"uint", PType::U32},    {"uint32", PType::U32},
        {"float", PType::F32}, {"float32", PType::F32}, {"double", PType::F64},  {"float64", PType::F64}};
    for (const auto& [n, v] : names)
        if (w == n) {
            t = v;
            return true;
        }
    return false;
}

std::size_t ptypeSize(PType t)
{
    switch (t) {
    case PType::I8: case PType::U8: return 1;
    case PType::I16: case PType::U16: return 2;
    case PType::I32: case PType::U32: case PType::F32: return 4;
    case PType::F64: return 8;
    }
    return 0;
}

const char* ptypeName(PType t)
{
    switch (t) {
    case PType::I8: return "char";
    case PType::U8: return "uchar";
    case PType::I16: return "short";
    case PType::U16: return "ushort";
    case PType::I32: return "int";
    case PType::U32: return "uint";
    case PType::F32: return "float";
    case PType::F64: return "double";
    }
    return "?";
}

bool isFloat(PType t) { return t == PType::F32 || t == PType::F64; }

struct PlyProperty {
    std::string name;
    bool list = false;
    PType countType = PType::U8, type = PType::F32;
};

struct PlyElement {
    std::string name;
    std::size_t count = 0;
    std::size_t line = 0;
    std::vector<PlyProperty> props;
};

enum class PlyEncoding { Ascii, BinaryLE, BinaryBE };

/// Reads values of an element body: ASCII (one element per line) or binary.
class PlyBody {
public:
    PlyBody(const std::string& path, std::string_view data, std::size_t base, std::size_t firstLine, PlyEncoding enc)
        : mPath(path), mData(data), mBase(base), mEnc(enc), mLines(data, firstLine)
    {
    }

    /// Starts element `what` (e.g. "vertex 12"): for ASCII, reads its line.
    void begin(const std::string& what)
    {
        mWhat = what;
        mStart = mPos;
        if (mEnc != PlyEncoding::Ascii) return;
        std::string_view line;
        do {
            if (!mLines.next(line))
                throw MeshFileError(mPath, mLines.line() + 1, 0, false, "unexpected end of file: expected " + what);
            words(line, mWords);
        } while (mWords.empty());
        mWord = 0;
    }
    /// Ends the element: ASCII lines must have no values left over.
    void end()
    {
        if (mEnc == PlyEncoding::Ascii && mWord != mWords.size())
            throw MeshFileError(mPath, mLines.line(), 0, false,
                                mWhat + ": " + std::to_string(mWords.size() - mWord) + " value(s) more than the header declares");
    }

    double value(PType t, const std::string& prop)
    {
        if (mEnc == PlyEncoding::Ascii) {
            if (mWord >= mWords.size())
                throw MeshFileError(mPath, mLines.line(), 0, false,
                                    mWhat + ": expected a value for '" + prop + "' (" + ptypeName(t) + "), the line ends");
            const std::string_view w = mWords[mWord++];
            double v;
            if (isFloat(t)) {
                if (!parseDouble(w, v))
                    throw MeshFileError(mPath, mLines.line(), 0, false,
                                        mWhat + ": expected a number for '" + prop + "' (" + ptypeName(t) + "), got " + quoted(w));
            } else {
                long long i;
                if (!parseInt(w, i))
                    throw MeshFileError(mPath, mLines.line(), 0, false,
                                        mWhat + ": expected an integer for '" + prop + "' (" + ptypeName(t) + "), got " + quoted(w));
                v = double(i);
            }
            return v;
        }
        const std::size_t n = ptypeSize(t);
        if (mPos + n > mData.size())
            throw MeshFileError(mPath, 0, mBase + mPos, true,
                                "unexpected end of file in " + mWhat + ": expected '" + prop + "' (" + ptypeName(t) + ", "
                                    + std::to_string(n) + " bytes), " + std::to_string(mData.size() - mPos) + " byte(s) left");
        unsigned char b[8];
        std::memcpy(b, mData.data() + mPos, n);
        mPos += n;
        if (mEnc == PlyEncoding::BinaryBE) std::reverse(b, b + n);
        switch (t) {
        case PType::I8: { std::int8_t x; std::memcpy(&x, b, 1); return x; }
        case PType::U8: return b[0];
        case PType::I16: { std::int16_t x; std::memcpy(&x, b, 2); return x; }
        case PType::U16: { std::uint16_t x; std::memcpy(&x, b, 2); return x; }
        case PType::I32: { std::int32_t x; std::memcpy(&x, b, 4); return x; }
        case PType::U32: { std::uint32_t x; std::memcpy(&x, b, 4); return x; }
        case PType::F32: { float x; std::memcpy(&x, b, 4); return x; }
        case PType::F64: { double x; std::memcpy(&x, b, 8); return x; }
        }
        return 0;
    }

    /// Raises a BadFileError at the element being read.
    [[noreturn]] void fail(const std::string& detail) const
    {
        if (mEnc == PlyEncoding::Ascii) throw MeshFileError(mPath, mLines.line(), 0, false, mWhat + ": " + detail);
        throw MeshFileError(mPath, 0, mBase + mStart, true, mWhat + ": " + detail);
    }

private:
    const std::string& mPath;
    std::string_view mData;
    std::size_t mBase, mPos = 0, mStart = 0;
    PlyEncoding mEnc;
    LineReader mLines;
    std::vector<std::string_view> mWords;
    std::size_t mWord = 0;
    std::string mWhat;
};

Mesh readPly(const std::string& path, const std::string& text)
{
    auto fail = [&](std::size_t line, const std::string& what) { return MeshFileError(path, line, 0, false, what); };
    LineReader lines(text);
    std::string_view line;
    std::vector<std::string_view> w;
    if (!lines.next(line) || line != "ply")
        throw fail(1, "not a PLY file: expected 'ply' on the first line, got " + quoted(line));
    PlyEncoding enc = PlyEncoding::Ascii;
    bool haveFormat = false, ended = false;
    std::vector<PlyElement> elems;
    while (!ended && lines.next(line)) {
        const std::size_t ln = lines.line();
        words(line, w);
        if (w.empty()) continue;
        if (w[0] == "comment" || w[0] == "obj_info") continue;
        if (w[0] == "format") {
            if (w.size() != 3) throw fail(ln, "expected 'format ascii|binary_little_endian|binary_big_endian 1.0'");
            if (w[1] == "ascii") enc = PlyEncoding::Ascii;
            else if (w[1] == "binary_little_endian") enc = PlyEncoding::BinaryLE;
            else if (w[1] == "binary_big_endian") enc = PlyEncoding::BinaryBE;
            else throw fail(ln, "unknown format " + quoted(w[1]) + " (expected ascii, binary_little_endian or binary_big_endian)");
            if (w[2] != "1.0") throw fail(ln, "unsupported PLY version " + quoted(w[2]) + " (expected 1.0)");
            haveFormat = true;
        } else if (w[0] == "element") {
            long long n;
            if (w.size() != 3 || !parseInt(w[2], n) || n < 0)
                throw fail(ln, "expected 'element NAME COUNT' with COUNT a non-negative integer");
            elems.push_back({std::string(w[1]), std::size_t(n), ln, {}});
        } else if (w[0] == "property") {
            if (elems.empty()) throw fail(ln, "'property' before any 'element'");
            PlyProperty p;
            if (w.size() == 5 && w[1] == "list") {
                p.list = true;
                if (!parsePType(w[2], p.countType) || isFloat(p.countType))
                    throw fail(ln, "expected an integer type for the list count, got " + quoted(w[2]));
                if (!parsePType(w[3], p.type)) throw fail(ln, "unknown property type " + quoted(w[3]));
                p.name = std::string(w[4]);
            } else if (w.size() == 3 && w[1] != "list") {
                if (!parsePType(w[1], p.type)) throw fail(ln, "unknown property type " + quoted(w[1]));
                p.name = std::string(w[2]);
            } else
                throw fail(ln, "expected 'property TYPE NAME' or 'property list COUNTTYPE TYPE NAME'");
            elems.back().props.push_back(p);
        } else if (w[0] == "end_header") {
            if (w.size() != 1) throw fail(ln, "unexpected text after 'end_header'");
            ended = true;
        } else
            throw fail(ln, "unknown header keyword " + quoted(w[0])
                               + " (expected format, element, property, comment, obj_info or end_header)");
    }
    if (!ended) throw fail(lines.line(), "unexpected end of file in the header: no 'end_header'");
    if (!haveFormat) throw fail(lines.line(), "the header has no 'format' line");
    const std::size_t headerEnd = text.size() - lines.rest().size();

    const PlyElement* vertexEl = nullptr;
    for (const auto& e : elems)
        if (e.name == "vertex") vertexEl = &e;
    if (!vertexEl) throw fail(lines.line(), "the header declares no 'vertex' element");
    auto find = [](const PlyElement& e, const char* name) {
        for (std::size_t i = 0; i < e.props.size(); ++i)
            if (e.props[i].name == name) return int(i);
        return -1;
    };
    int xyz[3], nrm[3], rgb[3];
    const char* xyzN[] = {"x", "y", "z"};
    const char* nrmN[] = {"nx", "ny", "nz"};
    const char* rgbN[] = {"red", "green", "blue"};
    for (int k = 0; k < 3; ++k) {
        xyz[k] = find(*vertexEl, xyzN[k]);
        nrm[k] = find(*vertexEl, nrmN[k]);
        rgb[k] = find(*vertexEl, rgbN[k]);
        if (xyz[k] < 0 || vertexEl->props[std::size_t(xyz[k])].list)
            throw fail(vertexEl->line, std::string("element 'vertex' has no scalar property '") + xyzN[k] + "'");
    }
    const bool haveN = nrm[0] >= 0 && nrm[1] >= 0 && nrm[2] >= 0;
    const bool haveC = rgb[0] >= 0 && rgb[1] >= 0 && rgb[2] >= 0;
    // Role of each vertex property: 0..2 position, 3..5 normal, 6..8 colour, 10+k attribute k, -1 skip.
    std::vector<int> role(vertexEl->props.size(), -1);
    Mesh m;
    for (int k = 0; k < 3; ++k) {
        role[std::size_t(xyz[k])] = k;
        if (haveN) role[std::size_t(nrm[k])] = 3 + k;
        if (haveC) role[std::size_t(rgb[k])] = 6 + k;
    }
    for (std::size_t i = 0; i < role.size(); ++i) {
        const PlyProperty& p = vertexEl->props[i];
        if (role[i] >= 0 || p.list) continue;
        if (p.name == "alpha" || p.name == "nx" || p.name == "ny" || p.name == "nz" || p.name == "red"
            || p.name == "green" || p.name == "blue")
            continue;
        role[i] = 10 + int(m.attributes.size());
        m.attributes.push_back({p.name, {}});
    }

    PlyBody body(path, std::string_view(text).substr(headerEnd), headerEnd, lines.line() + 1, enc);
    const std::size_t dataBytes = text.size() - headerEnd;
    bool sawFace = false;
    std::vector<unsigned> poly;
    for (const PlyElement& e : elems) {
        // Allocate no more than the data can hold (a corrupt count must not exhaust memory); a
        // truncated file then fails below where its data ends.
        std::size_t minBytes = 0;
        for (const auto& p : e.props) minBytes += p.list ? ptypeSize(p.countType) : ptypeSize(p.type);
        if (enc == PlyEncoding::Ascii) minBytes = 2 * e.props.size();
        const std::size_t cap = minBytes == 0 ? e.count : std::min(e.count, dataBytes / minBytes + 1);
        const bool isVertex = &e == vertexEl;
        const bool isFace = e.name == "face" && !sawFace;
        int listProp = -1;
        if (isFace) {
            sawFace = true;
            listProp = find(e, "vertex_indices");
            if (listProp < 0) listProp = find(e, "vertex_index");
            if (listProp < 0 || !e.props[std::size_t(listProp)].list)
                throw fail(e.line, "element 'face' has no list property 'vertex_indices' (or 'vertex_index')");
            if (isFloat(e.props[std::size_t(listProp)].type))
                throw fail(e.line, "the face list 'vertex_indices' must have an integer type");
        }
        auto allocate = [&](std::size_t n) {
            m.points.resize(n);
            if (haveN) m.normals.resize(n);
            if (haveC) m.colors.resize(n);
            for (auto& a : m.attributes) a.values.resize(n);
        };
        if (isVertex) allocate(cap);
        for (std::size_t i = 0; i < e.count; ++i) {
            if (isVertex && i == m.points.size()) allocate(std::min(e.count, 2 * i + 1));
            body.begin(e.name + " " + std::to_string(i));
            for (std::size_t pi = 0; pi < e.props.size(); ++pi) {
                const PlyProperty& p = e.props[pi];
                if (p.list) {
                    const double cnt = body.value(p.countType, p.name + " (list count)");
                    if (cnt < 0) body.fail("negative list count " + std::to_string((long long)cnt) + " for '" + p.name + "'");
                    const std::size_t n = std::size_t(cnt);
                    if (int(pi) == listProp) {
                        if (n < 3) body.fail("a face needs at least 3 vertex indices, got " + std::to_string(n));
                        poly.clear();
                        for (std::size_t k = 0; k < n; ++k) {
                            const double v = body.value(p.type, p.name);
                            if (!(v >= 0 && v < double(m.points.size())))
                                body.fail("vertex index " + std::to_string((long long)v) + " is out of range (the file has "
                                          + std::to_string(m.points.size()) + " vertices)");
                            poly.push_back(unsigned(v));
                        }
                        addPolygon(m, poly);
                    } else
                        for (std::size_t k = 0; k < n; ++k) body.value(p.type, p.name);
                    continue;
                }
                const double v = body.value(p.type, p.name);
                if (!isVertex) continue;
                const int r = role[pi];
                if (r < 0) continue;
                if (r < 3) {
                    if (!std::isfinite(v)) body.fail("non-finite coordinate '" + p.name + "'");
                    m.points[i][r] = float(v);
                } else if (r < 6) m.normals[i][r - 3] = float(v);
                else if (r < 9) {
                    const double c = isFloat(p.type) ? v * 255.0 : v;
                    m.colors[i][r - 6] = std::uint8_t(std::clamp(std::lround(c), 0L, 255L));
                } else m.attributes[std::size_t(r - 10)].values[i] = float(v);
            }
            body.end();
        }
    }
    return m;
}

// ---- STL ----------------------------------------------------------------------------------------

struct Welder {
    struct Key {
        std::uint32_t b[3];
        bool operator==(const Key& o) const { return b[0] == o.b[0] && b[1] == o.b[1] && b[2] == o.b[2]; }
    };
    struct Hash {
        std::size_t operator()(const Key& k) const
        {
            std::uint64_t h = 1469598103934665603ull;
            for (std::uint32_t x : k.b) h = (h ^ x) * 1099511628211ull;
            return std::size_t(h ^ (h >> 29));
        }
    };
    std::unordered_map<Key, unsigned, Hash> map;
    Mesh* mesh;
    explicit Welder(Mesh& m, std::size_t expected) : mesh(&m) { map.reserve(expected); }
    unsigned add(const openvdb::Vec3f& p)
    {
        Key k;
        for (int i = 0; i < 3; ++i) {
            const float v = p[i] == 0.0f ? 0.0f : p[i]; // −0 welds with +0
            std::memcpy(&k.b[i], &v, 4);
        }
        const auto [it, inserted] = map.try_emplace(k, unsigned(mesh->points.size()));
        if (inserted) mesh->points.push_back(p);
        return it->second;
    }
};

Mesh readStlBinary(const std::string& path, const std::string& data)
{
    if (data.size() < 84)
        throw MeshFileError(path, 0, data.size(), true,
                            "unexpected end of file: a binary STL needs an 84-byte header (and the file does not begin "
                            "with 'solid' as an ASCII STL does); the file has " + std::to_string(data.size()) + " bytes");
    std::uint32_t n;
    std::memcpy(&n, data.data() + 80, 4);
    const std::uint64_t need = 84 + 50ull * n;
    if (need != data.size()) {
        const std::uint64_t whole = (data.size() - 84) / 50;
        throw MeshFileError(path, 0, need > data.size() ? 84 + 50 * whole : need, true,
                            "the header (byte 80) says " + std::to_string(n) + " triangles, which need "
                                + std::to_string(need) + " bytes, but the file has " + std::to_string(data.size())
                                + " bytes" + (need > data.size() ? " (truncated?)" : " (trailing data?)"));
    }
    Mesh m;
    m.points.reserve(n / 2 + 3);
    m.triangles.reserve(n);
    Welder weld(m, n / 2 + 3);
    for (std::uint32_t t = 0; t < n; ++t) {
        const char* rec = data.data() + 84 + 50ull * t;
        unsigned idx[3];
        for (int v = 0; v < 3; ++v) {
            openvdb::Vec3f p;
            std::memcpy(&p, rec + 12 + 12 * v, 12);
            if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
                throw MeshFileError(path, 0, std::size_t(84 + 50ull * t + 12 + 12 * v), true,
                                    "triangle " + std::to_string(t) + ": vertex " + std::to_string(v) + " has a non-finite coordinate");
            idx[v] = weld.add(p);
        }
        m.triangles.emplace_back(idx[0], idx[1], idx[2]);
    }
    return m;
}

/// Whitespace-separated tokens over a whole text, with line numbers.
class Tokens {
public:
    explicit Tokens(std::string_view t) : mText(t) {}
    bool next(std::string_view& tok)
    {
        while (mPos < mText.size() && (isBlank(mText[mPos]) || mText[mPos] == '\n')) {
            if (mText[mPos] == '\n') ++mLine;
            ++mPos;
        }
        if (mPos >= mText.size()) return false;
        const std::size_t s = mPos;
        while (mPos < mText.size() && !isBlank(mText[mPos]) && mText[mPos] != '\n') ++mPos;
        tok = mText.substr(s, mPos - s);
        return true;
    }
    void skipLine()
    {
        while (mPos < mText.size() && mText[mPos] != '\n') ++mPos;
    }
    std::size_t line() const { return mLine; }

private:
    std::string_view mText;
    std::size_t mPos = 0, mLine = 1;
};

Mesh readStlAscii(const std::string& path, const std::string& data)
{
    Tokens tk(data);
    std::string_view tok;
    auto fail = [&](const std::string& what) { return MeshFileError(path, tk.line(), 0, false, what); };
    auto expect = [&](const char* word, const char* context) {
        if (!tk.next(tok)) throw fail(std::string("unexpected end of file: expected '") + word + "' " + context);
        if (tok != word) throw fail(std::string("expected '") + word + "' " + context + ", got " + quoted(tok));
    };
    auto number = [&](const char* what) {
        if (!tk.next(tok)) throw fail(std::string("unexpected end of file: expected ") + what);
        double v;
        if (!parseDouble(tok, v) || !std::isfinite(v)) throw fail(std::string("expected ") + what + " (a finite number), got " + quoted(tok));
        return float(v);
    };
    expect("solid", "at the start of an ASCII STL");
    tk.skipLine(); // the solid's name
    Mesh m;
    Welder weld(m, 1024);
    std::size_t facet = 0;
    for (;;) {
        if (!tk.next(tok)) throw fail("unexpected end of file: expected 'facet' or 'endsolid'");
        if (tok == "endsolid") break;
        if (tok != "facet") throw fail("expected 'facet' or 'endsolid', got " + quoted(tok));
        const std::string ctx = "in facet " + std::to_string(facet);
        expect("normal", ctx.c_str());
        for (int k = 0; k < 3; ++k) number("a facet normal component");
        expect("outer", ctx.c_str());
        expect("loop", ctx.c_str());
        unsigned idx[3];
        for (int v = 0; v < 3; ++v) {
            expect("vertex", ctx.c_str());
            openvdb::Vec3f p;
            for (int k = 0; k < 3; ++k) p[k] = number("a vertex coordinate");
            idx[v] = weld.add(p);
        }
        expect("endloop", (ctx + " (after 3 vertices)").c_str());
        expect("endfacet", ctx.c_str());
        m.triangles.emplace_back(idx[0], idx[1], idx[2]);
        ++facet;
    }
    return m;
}

Mesh readStl(const std::string& path, const std::string& data)
{
    if (data.size() >= 84) {
        std::uint32_t n;
        std::memcpy(&n, data.data() + 80, 4);
        if (84 + 50ull * n == data.size()) return readStlBinary(path, data);
    }
    std::size_t i = 0;
    while (i < data.size() && std::isspace(static_cast<unsigned char>(data[i]))) ++i;
    if (data.compare(i, 5, "solid") == 0 && (i + 5 == data.size() || std::isspace(static_cast<unsigned char>(data[i + 5]))))
        return readStlAscii(path, data);
    return readStlBinary(path, data);
}

} // namespace

Mesh readMesh(const std::string& path, MeshFormat format)
{
    const std::string data = slurp(path);
    switch (format) {
    case MeshFormat::Ply: return readPly(path, data);
    case MeshFormat::Obj: return readObj(path, data);
    case MeshFormat::Stl: return readStl(path, data);
    }
    return {};
}

Mesh readMesh(const std::string& path) { return readMesh(path, meshFormatFromPath(path)); }

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// STL (see lskit/mesh_io.h): binary or ASCII writer and reader; the reader welds vertices.
#include "mesh_format.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <cctype>
#include <cmath>
#include <cstdint>
#include <unordered_map>

namespace lskit::mesh_detail {

namespace {

openvdb::Vec3f facetNormal(const Mesh& m, const glm::uvec3& t)
{
    const openvdb::Vec3d a = toVdb(glm::dvec3(m.points[t[0]])), b = toVdb(glm::dvec3(m.points[t[1]])),
                         c = toVdb(glm::dvec3(m.points[t[2]]));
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
            glm::uvec3 t[2];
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
        auto record = [&](const glm::uvec3& t, char* p) {
            p = put(p, facetNormal(m, t));
            for (int k = 0; k < 3; ++k) p = put(p, m.points[t[k]]);
            return put(p, std::uint16_t(0));
        };
        emit(out, nt, 50, [&](std::size_t i, char* p) { return record(m.triangles[i], p); });
        emit(out, nq, 100, [&](std::size_t i, char* p) {
            glm::uvec3 t[2];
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
    auto record = [&](const glm::uvec3& t, char* p) {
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
        glm::uvec3 t[2];
        const int n = splitQuad(m.points, m.quads[i], t);
        for (int k = 0; k < n; ++k) p = record(t[k], p);
        return p;
    });
    out.write("endsolid " + name + "\n");
}

// ---- reading -----------------------------------------------------------------------------------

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
    unsigned add(const glm::vec3& p)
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
            glm::vec3 p;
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
            glm::vec3 p;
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

const MeshFormatIo& stlFormat()
{
    static const MeshFormatIo io{MeshFormat::Stl, "STL", ".stl", &writeStl, &readStl};
    return io;
}

} // namespace lskit::mesh_detail

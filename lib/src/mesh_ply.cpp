// SPDX-License-Identifier: Apache-2.0
// PLY (see lskit/mesh_io.h): binary little-endian or ASCII writer; ASCII, binary little- and
// big-endian reader.
#include "mesh_format.h"

#include <tbb/blocked_range.h>

#include <cmath>
#include <cstdint>

namespace lskit::mesh_detail {

namespace {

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

// ---- reading -----------------------------------------------------------------------------------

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

} // namespace

const MeshFormatIo& plyFormat()
{
    static const MeshFormatIo io{MeshFormat::Ply, "PLY", ".ply", &writePly, &readPly};
    return io;
}

} // namespace lskit::mesh_detail

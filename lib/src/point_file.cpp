// SPDX-License-Identifier: Apache-2.0
#include "lskit/point_file.h"

#include <sys/stat.h>

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string_view>

namespace lskit {

PointFileError::PointFileError(const std::string& path, std::size_t line, std::size_t offset, bool binary,
                               const std::string& detail)
    : BadFileError(path, detail), mLine(binary ? 0 : line), mOffset(binary ? offset : 0), mBinary(binary)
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

std::string show(double v)
{
    std::ostringstream o;
    o.precision(9);
    o << v;
    return o.str();
}

/// Splits text into lines, counting them (1-based), with the trailing '\r' removed.
class Lines {
public:
    explicit Lines(std::string_view text) : mText(text) {}
    bool next(std::string_view& line)
    {
        if (mPos >= mText.size()) return false;
        std::size_t end = mText.find('\n', mPos);
        if (end == std::string_view::npos) end = mText.size();
        line = mText.substr(mPos, end - mPos);
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        mPos = end + 1;
        ++mLine;
        return true;
    }
    std::size_t line() const { return mLine; }
    std::size_t pos() const { return mPos; }

private:
    std::string_view mText;
    std::size_t mPos = 0, mLine = 0;
};

/// Splits a line into fields at white space (and commas when `commas`).
std::vector<std::string_view> fields(std::string_view line, bool commas)
{
    std::vector<std::string_view> out;
    std::size_t i = 0;
    auto sep = [&](char c) { return c == ' ' || c == '\t' || (commas && c == ','); };
    while (i < line.size()) {
        while (i < line.size() && sep(line[i])) ++i;
        if (i >= line.size()) break;
        std::size_t j = i;
        while (j < line.size() && !sep(line[j])) ++j;
        out.push_back(line.substr(i, j - i));
        i = j;
    }
    return out;
}

bool parseNumber(std::string_view f, double& v)
{
    if (!f.empty() && f.front() == '+') f.remove_prefix(1);
    const auto r = std::from_chars(f.data(), f.data() + f.size(), v);
    return r.ec == std::errc() && r.ptr == f.data() + f.size();
}

/// Checks one point; `where` is a function (detail) → the located error to throw.
template<class Fail>
void checkPoint(const glm::dvec3& p, const double* radius, std::size_t index, Fail&& fail)
{
    static const char* axis[3] = {"x", "y", "z"};
    for (int a = 0; a < 3; ++a)
        if (!std::isfinite(p[a]))
            fail("point " + std::to_string(index) + ": " + axis[a] + " = " + show(p[a]) + " is not a finite number");
    if (radius && !(std::isfinite(*radius) && *radius > 0))
        fail("point " + std::to_string(index) + ": the radius must be a finite number > 0, got " + show(*radius));
}

PointSet readText(const std::string& path, std::string_view text, bool csv)
{
    PointSet out;
    Lines lines(text);
    std::string_view line;
    int columns = 0;
    bool first = true;
    while (lines.next(line)) {
        const auto fs = fields(line, true);
        if (fs.empty() || fs.front().front() == '#') continue;
        const std::size_t ln = lines.line();
        auto fail = [&](const std::string& d) { throw PointFileError(path, ln, 0, false, d); };
        double v[4] = {0, 0, 0, 0};
        bool numeric = fs.size() == 3 || fs.size() == 4;
        for (std::size_t i = 0; numeric && i < fs.size(); ++i) numeric = parseNumber(fs[i], v[i]);
        if (!numeric && first && csv && (fs.size() == 3 || fs.size() == 4)) {
            first = false; // a header line of column names
            continue;
        }
        first = false;
        if (fs.size() != 3 && fs.size() != 4)
            fail("expected 3 numbers (x y z) or 4 (x y z radius), got " + std::to_string(fs.size()) + " field(s)");
        for (std::size_t i = 0; i < fs.size(); ++i)
            if (!parseNumber(fs[i], v[i]))
                fail("field " + std::to_string(i + 1) + " is not a number: \"" + std::string(fs[i]) + "\"");
        if (columns == 0) columns = int(fs.size());
        else if (int(fs.size()) != columns)
            fail("expected " + std::to_string(columns) + " fields as on the first point's line, got " +
                 std::to_string(fs.size()));
        const glm::dvec3 p(v[0], v[1], v[2]);
        checkPoint(p, columns == 4 ? &v[3] : nullptr, out.positions.size(), fail);
        out.positions.push_back(p);
        if (columns == 4) out.radii.push_back(v[3]);
    }
    return out;
}

enum class PlyType { I8, U8, I16, U16, I32, U32, F32, F64 };

bool plyType(const std::string& name, PlyType& t)
{
    static const std::pair<const char*, PlyType> kTypes[] = {
        {"char", PlyType::I8},    {"int8", PlyType::I8},     {"uchar", PlyType::U8},   {"uint8", PlyType::U8},
        {"short", PlyType::I16},  {"int16", PlyType::I16},   {"ushort", PlyType::U16}, {"uint16", PlyType::U16},
        {"int", PlyType::I32},    {"int32", PlyType::I32},   {"uint", PlyType::U32},   {"uint32", PlyType::U32},
        {"float", PlyType::F32},  {"float32", PlyType::F32}, {"double", PlyType::F64}, {"float64", PlyType::F64}};
    for (const auto& [n, ty] : kTypes)
        if (name == n) {
            t = ty;
            return true;
        }
    return false;
}

std::size_t plySize(PlyType t)
{
    switch (t) {
    case PlyType::I8: case PlyType::U8: return 1;
    case PlyType::I16: case PlyType::U16: return 2;
    case PlyType::I32: case PlyType::U32: case PlyType::F32: return 4;
    case PlyType::F64: return 8;
    }
    return 0;
}

double plyRead(const unsigned char* p, PlyType t, bool swap)
{
    unsigned char b[8];
    const std::size_t n = plySize(t);
    for (std::size_t i = 0; i < n; ++i) b[i] = swap ? p[n - 1 - i] : p[i];
    switch (t) {
    case PlyType::I8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::U8: { std::uint8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::I16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::U16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::I32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::U32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::F32: { float v; std::memcpy(&v, b, 4); return v; }
    case PlyType::F64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0;
}

struct PlyProperty {
    std::string name;
    PlyType type = PlyType::F32;
    bool list = false;
    PlyType countType = PlyType::U8;
};

struct PlyElement {
    std::string name;
    std::size_t count = 0;
    std::vector<PlyProperty> props;
};

PointSet readPly(const std::string& path, std::string_view text)
{
    Lines lines(text);
    std::string_view lv;
    auto failAt = [&](std::size_t line, const std::string& d) { return PointFileError(path, line, 0, false, d); };
    if (!lines.next(lv) || lv != "ply") throw failAt(1, "not a PLY file: expected 'ply' on the first line");
    enum { Ascii, Little, Big } format = Ascii;
    bool haveFormat = false;
    std::vector<PlyElement> elements;
    bool ended = false;
    while (lines.next(lv)) {
        const std::size_t ln = lines.line();
        const auto fs = fields(lv, false);
        if (fs.empty()) continue;
        const std::string key(fs[0]);
        if (key == "comment" || key == "obj_info") continue;
        if (key == "end_header") {
            ended = true;
            break;
        }
        if (key == "format") {
            if (fs.size() != 3) throw failAt(ln, "expected 'format ascii|binary_little_endian|binary_big_endian 1.0'");
            const std::string f(fs[1]);
            if (f == "ascii") format = Ascii;
            else if (f == "binary_little_endian") format = Little;
            else if (f == "binary_big_endian") format = Big;
            else throw failAt(ln, "unknown PLY format \"" + f + "\"");
            haveFormat = true;
        } else if (key == "element") {
            double n = 0;
            if (fs.size() != 3 || !parseNumber(fs[2], n) || n < 0 || n != std::floor(n))
                throw failAt(ln, "expected 'element NAME COUNT'");
            elements.push_back({std::string(fs[1]), std::size_t(n), {}});
        } else if (key == "property") {
            if (elements.empty()) throw failAt(ln, "a property before any element");
            PlyProperty p;
            if (fs.size() == 5 && fs[1] == "list") {
                p.list = true;
                if (!plyType(std::string(fs[2]), p.countType) || !plyType(std::string(fs[3]), p.type))
                    throw failAt(ln, "unknown property type in \"" + std::string(lv) + "\"");
                p.name = std::string(fs[4]);
            } else if (fs.size() == 3) {
                if (!plyType(std::string(fs[1]), p.type))
                    throw failAt(ln, "unknown property type \"" + std::string(fs[1]) + "\"");
                p.name = std::string(fs[2]);
            } else {
                throw failAt(ln, "expected 'property TYPE NAME' or 'property list COUNT_TYPE TYPE NAME'");
            }
            elements.back().props.push_back(p);
        } else {
            throw failAt(ln, "unexpected header line \"" + std::string(lv) + "\"");
        }
    }
    if (!ended) throw failAt(lines.line(), "the header has no end_header line");
    if (!haveFormat) throw failAt(lines.line(), "the header has no format line");
    std::size_t vi = elements.size();
    for (std::size_t i = 0; i < elements.size(); ++i)
        if (elements[i].name == "vertex") vi = i;
    if (vi == elements.size()) throw failAt(lines.line(), "no 'vertex' element: a point file needs vertices with x, y, z");
    const PlyElement& ve = elements[vi];
    int col[3] = {-1, -1, -1}, rcol = -1;
    for (std::size_t k = 0; k < ve.props.size(); ++k) {
        const std::string& n = ve.props[k].name;
        const int c = n == "x" ? 0 : n == "y" ? 1 : n == "z" ? 2 : -1;
        if (c >= 0) col[c] = int(k);
        if ((n == "radius" || n == "pscale") && rcol < 0) rcol = int(k);
        if ((c >= 0 || int(k) == rcol) && ve.props[k].list)
            throw failAt(lines.line(), "vertex property \"" + n + "\" is a list; expected a number");
    }
    for (int a = 0; a < 3; ++a)
        if (col[a] < 0)
            throw failAt(lines.line(), std::string("the vertex element has no '") + "xyz"[a] + "' property");

    PointSet out;
    out.positions.reserve(ve.count);
    if (rcol >= 0) out.radii.reserve(ve.count);
    std::vector<double> row(ve.props.size());
    auto take = [&](auto&& fail) {
        const glm::dvec3 p(row[std::size_t(col[0])], row[std::size_t(col[1])], row[std::size_t(col[2])]);
        const double r = rcol >= 0 ? row[std::size_t(rcol)] : 0;
        checkPoint(p, rcol >= 0 ? &r : nullptr, out.positions.size(), fail);
        out.positions.push_back(p);
        if (rcol >= 0) out.radii.push_back(r);
    };

    if (format == Ascii) {
        for (std::size_t e = 0; e <= vi; ++e) {
            for (std::size_t i = 0; i < elements[e].count; ++i) {
                if (!lines.next(lv))
                    throw failAt(lines.line(), "the file ends after " + std::to_string(i) + " of " +
                                                   std::to_string(elements[e].count) + " " + elements[e].name + " rows");
                const std::size_t ln = lines.line();
                if (e != vi) continue;
                const auto fs = fields(lv, false);
                if (fs.size() < ve.props.size())
                    throw failAt(ln, "vertex " + std::to_string(i) + ": expected " + std::to_string(ve.props.size()) +
                                         " values, got " + std::to_string(fs.size()));
                for (std::size_t k = 0; k < ve.props.size(); ++k) {
                    if (ve.props[k].list) continue; // lists are skipped (their values follow in place)
                    if (!parseNumber(fs[k], row[k]))
                        throw failAt(ln, "vertex " + std::to_string(i) + ": \"" + std::string(fs[k]) + "\" is not a number");
                }
                take([&](const std::string& d) { throw failAt(ln, d); });
            }
        }
    } else {
        const bool swap = format == Big;
        const auto* data = reinterpret_cast<const unsigned char*>(text.data());
        std::size_t pos = lines.pos();
        const std::size_t size = text.size();
        // `what` builds the description only when the file is short.
        auto need = [&](std::size_t n, auto&& what) {
            if (pos + n > size)
                throw PointFileError(path, 0, pos, true, "the file ends inside " + what() + " (" +
                                                              std::to_string(size - pos) + " byte(s) left, " +
                                                              std::to_string(n) + " needed)");
        };
        for (std::size_t e = 0; e <= vi; ++e) {
            const PlyElement& el = elements[e];
            bool fixed = true;
            std::size_t rowBytes = 0;
            for (const PlyProperty& p : el.props) {
                fixed = fixed && !p.list;
                rowBytes += plySize(p.type);
            }
            if (e != vi && fixed) {
                need(rowBytes * el.count, [&] { return "the " + el.name + " element"; });
                pos += rowBytes * el.count;
                continue;
            }
            for (std::size_t i = 0; i < el.count; ++i) {
                const std::size_t rowStart = pos;
                for (std::size_t k = 0; k < el.props.size(); ++k) {
                    const PlyProperty& p = el.props[k];
                    auto what = [&] { return el.name + " " + std::to_string(i) + " property " + p.name; };
                    if (p.list) {
                        need(plySize(p.countType), what);
                        const double n = plyRead(data + pos, p.countType, swap);
                        pos += plySize(p.countType);
                        if (!(n >= 0)) throw PointFileError(path, 0, pos, true, what() + ": negative list length");
                        need(std::size_t(n) * plySize(p.type), what);
                        pos += std::size_t(n) * plySize(p.type);
                    } else {
                        need(plySize(p.type), what);
                        row[k] = e == vi ? plyRead(data + pos, p.type, swap) : 0;
                        pos += plySize(p.type);
                    }
                }
                if (e == vi) take([&](const std::string& d) { throw PointFileError(path, 0, rowStart, true, d); });
            }
        }
    }
    return out;
}

} // namespace

PointSet readPointFile(const std::string& path)
{
    struct stat st {};
    if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode))
        throw InputFileError(path, "is a directory, not a point file");
    const auto slash = path.find_last_of('/');
    const auto dot = path.find_last_of('.');
    const std::string ext = dot == std::string::npos || (slash != std::string::npos && dot < slash)
                                ? std::string()
                                : lower(path.substr(dot));
    if (ext != ".ply" && ext != ".xyz" && ext != ".txt" && ext != ".csv")
        throw BadFileError(path, "unknown point file format " +
                                     (ext.empty() ? std::string("(no extension)") : "'" + ext + "'") +
                                     "; use .ply, .xyz or .csv");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputFileError(path, std::string("cannot open the point file for reading: ") + std::strerror(errno));
    std::string text;
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    in.seekg(0, std::ios::beg);
    if (size > 0) {
        text.resize(std::size_t(size));
        in.read(text.data(), size);
    }
    if (in.bad() || (size > 0 && in.gcount() != size)) throw InputFileError(path, "read error");
    PointSet out = ext == ".ply" ? readPly(path, text) : readText(path, text, ext == ".csv");
    if (out.positions.empty()) throw PointFileError(path, 0, 0, false, "the file holds no points");
    return out;
}

} // namespace lskit

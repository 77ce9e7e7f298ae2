// SPDX-License-Identifier: Apache-2.0
// Wavefront OBJ (see lskit/mesh_io.h): writer and reader.
#include "mesh_format.h"

#include <cmath>

namespace lskit::mesh_detail {

namespace {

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

// ---- reading -----------------------------------------------------------------------------------

Mesh readObj(const std::string& path, const std::string& text)
{
    auto fail = [&](std::size_t line, const std::string& what) { return MeshFileError(path, line, 0, false, what); };
    Mesh m;
    std::vector<glm::vec3> vn;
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

} // namespace

const MeshFormatIo& objFormat()
{
    static const MeshFormatIo io{MeshFormat::Obj, "OBJ", ".obj", &writeObj, &readObj};
    return io;
}

} // namespace lskit::mesh_detail

// SPDX-License-Identifier: Apache-2.0
#include "lskit/mesh.h"
#include "lskit/sample.h"

#include "lskit/error.h"

#include <limits>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace lskit {

const MeshAttribute* Mesh::attribute(const std::string& name) const
{
    for (const auto& a : attributes)
        if (a.name == name) return &a;
    return nullptr;
}

void Mesh::validate() const
{
    const std::size_t n = points.size();
    if (!normals.empty() && normals.size() != n)
        throw InputError("mesh: " + std::to_string(normals.size()) + " normals for " + std::to_string(n) + " vertices");
    if (!colors.empty() && colors.size() != n)
        throw InputError("mesh: " + std::to_string(colors.size()) + " colours for " + std::to_string(n) + " vertices");
    for (const auto& a : attributes)
        if (a.values.size() != n)
            throw InputError("mesh: attribute \"" + a.name + "\" has " + std::to_string(a.values.size())
                             + " values for " + std::to_string(n) + " vertices");
    auto check = [n](const auto& faces, const char* kind) {
        constexpr int N = std::decay_t<decltype(faces[0])>::length();
        const bool bad = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, faces.size(), 1 << 14), false,
            [&](const tbb::blocked_range<std::size_t>& r, bool acc) {
                for (std::size_t i = r.begin(); i != r.end() && !acc; ++i)
                    for (int k = 0; k < N; ++k) acc = acc || faces[i][k] >= n;
                return acc;
            },
            [](bool a, bool b) { return a || b; });
        if (bad) {
            for (std::size_t i = 0; i < faces.size(); ++i)
                for (int k = 0; k < N; ++k)
                    if (faces[i][k] >= n)
                        throw InputError(std::string("mesh: ") + kind + " " + std::to_string(i) + " uses vertex "
                                         + std::to_string(faces[i][k]) + " of " + std::to_string(n));
        }
    };
    check(triangles, "triangle");
    check(quads, "quad");
}

namespace {

using FloatLeaf = openvdb::FloatTree::LeafNodeType;

/// The 32 voxels of the stencil, as offsets (0..3) from the block origin i0 − (1, 1, 1): the 4³
/// block without the voxels that are outside the cell's 2×2×2 corners along two or more axes.
struct StencilTable {
    unsigned char a[32], b[32], c[32];
    StencilTable()
    {
        int n = 0;
        for (int x = 0; x < 4; ++x)
            for (int y = 0; y < 4; ++y)
                for (int z = 0; z < 4; ++z)
                    if ((x == 0 || x == 3) + (y == 0 || y == 3) + (z == 0 || z == 3) <= 1) {
                        a[n] = (unsigned char)x;
                        b[n] = (unsigned char)y;
                        c[n] = (unsigned char)z;
                        ++n;
                    }
    }
};
const StencilTable kStencil;

/// The 8 leaves of the 2×2×2 block of leaves whose lowest one has origin `base` (a multiple of
/// 8 on every axis), looked up once and reused while consecutive lookups stay in that block:
/// volumeToMesh makes its points leaf by leaf, so neighbouring vertices share it.
struct LeafBlock {
    openvdb::Coord base{std::numeric_limits<int>::min()};
    const float* data[8] = {};

    template<class Accessor>
    void moveTo(Accessor& acc, const openvdb::Coord& b)
    {
        if (b == base) return;
        base = b;
        for (int k = 0; k < 8; ++k) {
            const FloatLeaf* leaf = acc.probeConstLeaf(b.offsetBy(8 * (k & 1), 4 * (k & 2), 2 * (k & 4)));
            data[k] = leaf ? leaf->buffer().data() : nullptr;
        }
    }
};

/// Evaluates the interpolated central-difference gradient of a float tree in index space: the
/// central differences at the 8 voxel centres around q, trilinearly weighted. The 32 voxels read
/// lie in at most 8 leaves (`block`, kept from the previous call when it is the same), which are
/// read directly; where one of them is missing (a tile) the values come through the accessor.
template<class Accessor>
openvdb::Vec3d indexGradient(Accessor& acc, LeafBlock& block, const openvdb::Vec3d& q)
{
    const openvdb::Coord i0(int(std::floor(q[0])), int(std::floor(q[1])), int(std::floor(q[2])));
    const double fx = q[0] - i0[0], fy = q[1] - i0[1], fz = q[2] - i0[2];
    const openvdb::Coord lo = i0.offsetBy(-1);
    const openvdb::Coord base(lo[0] & ~7, lo[1] & ~7, lo[2] & ~7);
    // Which axes the 4-voxel block crosses a leaf boundary on.
    const int cross = int((lo[0] & 7) >= 5) | int((lo[1] & 7) >= 5) << 1 | int((lo[2] & 7) >= 5) << 2;
    block.moveTo(acc, base);
    const float* const* data = block.data;
    bool direct = true;
    for (int k = 0; k < 8; ++k)
        if ((k & ~cross) == 0 && !data[k]) direct = false;
    // v[a][b][c] for a, b, c in -1..2 (index +1); the 8 corners of the 4³ block are not needed.
    float v[4][4][4];
    if (direct) {
        for (int n = 0; n < 32; ++n) {
            const int a = kStencil.a[n], b = kStencil.b[n], c = kStencil.c[n];
            const int x = lo[0] + a - base[0], y = lo[1] + b - base[1], z = lo[2] + c - base[2]; // 0..11
            const int k = (x >> 3) | ((y >> 3) << 1) | ((z >> 3) << 2);
            v[a][b][c] = data[k][((x & 7) << 6) | ((y & 7) << 3) | (z & 7)];
        }
    } else {
        for (int n = 0; n < 32; ++n) {
            const int a = kStencil.a[n], b = kStencil.b[n], c = kStencil.c[n];
            v[a][b][c] = acc.getValue(lo.offsetBy(a, b, c));
        }
    }
    const double wx[2] = {1 - fx, fx}, wy[2] = {1 - fy, fy}, wz[2] = {1 - fz, fz};
    openvdb::Vec3d g(0.0);
    for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
            for (int c = 0; c < 2; ++c) {
                const double w = wx[a] * wy[b] * wz[c];
                const int A = a + 1, B = b + 1, C = c + 1;
                g[0] += w * 0.5 * (double(v[A + 1][B][C]) - double(v[A - 1][B][C]));
                g[1] += w * 0.5 * (double(v[A][B + 1][C]) - double(v[A][B - 1][C]));
                g[2] += w * 0.5 * (double(v[A][B][C + 1]) - double(v[A][B][C - 1]));
            }
    return g;
}

/// An accessor that is not registered with the tree (the tree is not modified while it lives).
using FastAccessor = openvdb::tree::ValueAccessor<const openvdb::FloatTree, false>;

openvdb::Vec3d worldGradient(const openvdb::math::Transform& xf, const openvdb::Vec3d& gIndex, const openvdb::Vec3d& q)
{
    return xf.baseMap()->isLinear() ? xf.baseMap()->applyIJT(gIndex) : xf.baseMap()->applyIJT(gIndex, q);
}

glm::vec3 normalised(const openvdb::Vec3d& g)
{
    const double len = g.length();
    if (!(len > 0) || !std::isfinite(len)) return glm::vec3(0.0f);
    return glm::vec3(float(g[0] / len), float(g[1] / len), float(g[2] / len));
}

/// A mesh vertex (float, world) as OpenVDB's double vector, for the grid's transform.
openvdb::Vec3d toVdbWorld(const glm::vec3& p) { return openvdb::Vec3d(p.x, p.y, p.z); }

void checkInterrupt(const MeshSettings& s)
{
    if (s.interrupted && s.interrupted()) throw Interrupted();
}

} // namespace

glm::vec3 levelSetGradient(const openvdb::FloatGrid& grid, const glm::dvec3& p)
{
    FastAccessor acc(grid.tree());
    const openvdb::Vec3d q = grid.worldToIndex(toVdb(p));
    LeafBlock block;
    const openvdb::Vec3d g = worldGradient(grid.transform(), indexGradient(acc, block, q), q);
    return glm::vec3(float(g[0]), float(g[1]), float(g[2]));
}

glm::vec3 levelSetNormal(const openvdb::FloatGrid& grid, const glm::dvec3& p)
{
    FastAccessor acc(grid.tree());
    const openvdb::Vec3d q = grid.worldToIndex(toVdb(p));
    LeafBlock block;
    return normalised(worldGradient(grid.transform(), indexGradient(acc, block, q), q));
}

Mesh meshLevelSet(const openvdb::FloatGrid& grid, const MeshSettings& s)
{
    if (!(s.adaptivity >= 0 && s.adaptivity <= 1))
        throw InputError("adaptivity must be in [0, 1], got " + std::to_string(s.adaptivity));
    if (!std::isfinite(s.isovalue)) throw InputError("isovalue must be finite");
    Mesh mesh;
    if (grid.empty()) return mesh;
    checkInterrupt(s);

    // OpenVDB's free volumeToMesh for a FloatGrid is instantiated in libopenvdb (VolumeToMesh.h
    // declares it extern), so this file does not compile the mesher again (about a minute of
    // build time). It is VolumeToMesh with the same defaults (relaxDisorientedTriangles on); its
    // quads and triangles come pool by pool, as the mesher made them.
    std::vector<openvdb::Vec3s> pts;
    std::vector<openvdb::Vec3I> tris;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(grid, pts, tris, quads, s.isovalue, s.adaptivity);
    checkInterrupt(s);

    const std::size_t np = pts.size();
    mesh.points.resize(np);
    mesh.quads.resize(quads.size());
    mesh.triangles.resize(tris.size());
    // Faces: volumeToMesh winds them inward; reverse each (keep the first vertex).
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, std::max({np, quads.size(), tris.size()}), 1 << 14),
                      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            if (i < np) mesh.points[i] = toGlm(pts[i]);
            if (i < quads.size()) {
                const openvdb::Vec4I& f = quads[i];
                mesh.quads[i] = glm::uvec4(f[0], f[3], f[2], f[1]);
            }
            if (i < tris.size()) {
                const openvdb::Vec3I& f = tris[i];
                mesh.triangles[i] = glm::uvec3(f[0], f[2], f[1]);
            }
        }
    });
    checkInterrupt(s);

    if (s.normals) {
        mesh.normals.resize(np);
        const openvdb::math::Transform& xf = grid.transform();
        if (xf.isLinear()) {
            // Constant maps: world → index, and index gradient → world gradient (inverse
            // Jacobian transpose), applied without a virtual call per vertex.
            const openvdb::Mat4d toIndex = xf.baseMap()->getAffineMap()->getConstMat4().inverse();
            const openvdb::Vec3d ijt[3] = {xf.baseMap()->applyIJT(openvdb::Vec3d(1, 0, 0)),
                                           xf.baseMap()->applyIJT(openvdb::Vec3d(0, 1, 0)),
                                           xf.baseMap()->applyIJT(openvdb::Vec3d(0, 0, 1))};
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
                FastAccessor acc(grid.tree());
                LeafBlock block;
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const openvdb::Vec3d q = toIndex.transform(toVdbWorld(mesh.points[i]));
                    const openvdb::Vec3d g = indexGradient(acc, block, q);
                    mesh.normals[i] = normalised(g[0] * ijt[0] + g[1] * ijt[1] + g[2] * ijt[2]);
                }
            });
        } else {
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
                FastAccessor acc(grid.tree());
                LeafBlock block;
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const openvdb::Vec3d q = xf.worldToIndex(toVdbWorld(mesh.points[i]));
                    mesh.normals[i] = normalised(worldGradient(xf, indexGradient(acc, block, q), q));
                }
            });
        }
        checkInterrupt(s);
    }
    if (s.triangles) triangulate(mesh);
    return mesh;
}

int splitQuad(const std::vector<glm::vec3>& P, const glm::uvec4& f, glm::uvec3 out[2])
{
    unsigned u[4];
    int n = 0;
    for (int k = 0; k < 4; ++k)
        if (n == 0 || f[k] != u[n - 1]) u[n++] = f[k];
    while (n > 1 && u[n - 1] == u[0]) --n;
    if (n < 3) return 0;
    if (n == 3) {
        if (u[0] == u[2]) return 0;
        out[0] = glm::uvec3(u[0], u[1], u[2]);
        return 1;
    }
    if (u[0] == u[2] || u[1] == u[3]) return 0; // (a, b, a, c): zero area
    const unsigned a = f[0], b = f[1], c = f[2], d = f[3];
    const glm::vec3 ac = P[a] - P[c], bd = P[b] - P[d];
    if (glm::dot(ac, ac) <= glm::dot(bd, bd)) {
        out[0] = glm::uvec3(a, b, c);
        out[1] = glm::uvec3(a, c, d);
    } else {
        out[0] = glm::uvec3(a, b, d);
        out[1] = glm::uvec3(b, c, d);
    }
    return 2;
}

void triangulate(Mesh& mesh)
{
    if (mesh.quads.empty()) return;
    std::vector<glm::uvec3> tris;
    tris.reserve(mesh.triangles.size() + 2 * mesh.quads.size());
    tris.insert(tris.end(), mesh.triangles.begin(), mesh.triangles.end());
    glm::uvec3 t[2];
    for (const glm::uvec4& f : mesh.quads) {
        const int n = splitQuad(mesh.points, f, t);
        for (int k = 0; k < n; ++k) tris.push_back(t[k]);
    }
    mesh.triangles = std::move(tris);
    mesh.quads.clear();
    mesh.quads.shrink_to_fit();
}

std::vector<float> sampleAtVertices(const Mesh& mesh, const openvdb::FloatGrid& grid)
{
    std::vector<float> out(mesh.points.size());
    const openvdb::math::Transform& xf = grid.transform();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, out.size(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
        auto acc = grid.getConstAccessor();
        for (std::size_t i = r.begin(); i != r.end(); ++i)
            out[i] = sampleActive(acc, xf.worldToIndex(toVdbWorld(mesh.points[i])))
                         .value_or(std::numeric_limits<float>::quiet_NaN());
    });
    return out;
}

const MeshAttribute& sampleAttribute(Mesh& mesh, const openvdb::FloatGrid& grid, const std::string& name)
{
    std::vector<float> values = sampleAtVertices(mesh, grid);
    for (auto& a : mesh.attributes)
        if (a.name == name) {
            a.values = std::move(values);
            return a;
        }
    mesh.attributes.push_back({name, std::move(values)});
    return mesh.attributes.back();
}

void colorize(Mesh& mesh, const std::vector<float>& values, Colormap map, const std::array<double, 2>& range)
{
    if (values.size() != mesh.points.size())
        throw InputError("colorize: " + std::to_string(values.size()) + " values for " + std::to_string(mesh.points.size())
                         + " vertices");
    mesh.colors.resize(values.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, values.size(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) mesh.colors[i] = mapValue(map, values[i], range[0], range[1]);
    });
}

double enclosedVolume(const Mesh& mesh)
{
    if (mesh.points.empty()) return 0;
    glm::dvec3 lo(mesh.points[0]), hi(mesh.points[0]);
    for (const auto& p : mesh.points) {
        lo = glm::min(lo, glm::dvec3(p));
        hi = glm::max(hi, glm::dvec3(p));
    }
    const glm::dvec3 o = 0.5 * (lo + hi);
    auto P = [&](unsigned i) { return glm::dvec3(mesh.points[i]) - o; };
    auto tri = [&](unsigned a, unsigned b, unsigned c) { return glm::dot(P(a), glm::cross(P(b), P(c))); };
    const double t = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, mesh.triangles.size(), 1 << 14), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const auto& f = mesh.triangles[i];
                acc += tri(f[0], f[1], f[2]);
            }
            return acc;
        },
        std::plus<double>());
    const double q = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, mesh.quads.size(), 1 << 14), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                glm::uvec3 t[2];
                const int n = splitQuad(mesh.points, mesh.quads[i], t);
                for (int k = 0; k < n; ++k) acc += tri(t[k][0], t[k][1], t[k][2]);
            }
            return acc;
        },
        std::plus<double>());
    return (t + q) / 6.0;
}

ManifoldReport checkClosedManifold(const Mesh& mesh)
{
    ManifoldReport rep;
    const std::size_t corners = 3 * mesh.triangles.size() + 4 * mesh.quads.size();
    std::vector<std::uint64_t> e(corners);
    auto key = [](std::uint64_t u, std::uint64_t v) { return (u << 32) | v; };
    constexpr std::uint64_t kSkip = ~std::uint64_t(0);
    // Directed edges; faces with a repeated index are counted as degenerate and contribute none.
    auto fill = [&](const auto& faces, std::size_t base, int n) {
        return tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, faces.size(), 1 << 14), std::size_t(0),
            [&](const tbb::blocked_range<std::size_t>& r, std::size_t deg) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const auto& f = faces[i];
                    bool degenerate = false;
                    for (int a = 0; a < n; ++a)
                        for (int b = a + 1; b < n; ++b) degenerate = degenerate || f[a] == f[b];
                    for (int k = 0; k < n; ++k)
                        e[base + n * i + k] = degenerate ? kSkip : key(f[k], f[(k + 1) % n]);
                    deg += degenerate;
                }
                return deg;
            },
            std::plus<std::size_t>());
    };
    rep.degenerateFaces = fill(mesh.triangles, 0, 3) + fill(mesh.quads, 3 * mesh.triangles.size(), 4);
    tbb::parallel_sort(e.begin(), e.end());
    e.erase(std::lower_bound(e.begin(), e.end(), kSkip), e.end());

    struct Counts {
        std::size_t edges = 0, boundary = 0, nonManifold = 0, misoriented = 0;
    };
    auto count = [&](std::uint64_t k) {
        const auto r = std::equal_range(e.begin(), e.end(), k);
        return std::size_t(r.second - r.first);
    };
    const Counts c = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, e.size(), 1 << 14), Counts(),
        [&](const tbb::blocked_range<std::size_t>& r, Counts acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                if (i > 0 && e[i] == e[i - 1]) continue; // not the first of its run
                std::size_t j = i + 1;
                while (j < e.size() && e[j] == e[i]) ++j;
                const std::uint64_t u = e[i] >> 32, v = e[i] & 0xffffffffu;
                const std::size_t a = j - i;
                const std::size_t b = count(key(v, u));
                if (u > v && b > 0) continue; // counted with its reverse
                ++acc.edges;
                if (a + b == 1) ++acc.boundary;
                else if (a + b >= 3) ++acc.nonManifold;
                else if (a != 1) ++acc.misoriented;
            }
            return acc;
        },
        [](Counts x, const Counts& y) {
            x.edges += y.edges;
            x.boundary += y.boundary;
            x.nonManifold += y.nonManifold;
            x.misoriented += y.misoriented;
            return x;
        });
    rep.edges = c.edges;
    rep.boundaryEdges = c.boundary;
    rep.nonManifoldEdges = c.nonManifold;
    rep.misorientedEdges = c.misoriented;
    return rep;
}

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
#include "lskit/level_set_ops.h"
#include "lskit/edit_distance.h"

#include "lskit/rasterize.h"
#include "lskit/redistance.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/LevelSetFilter.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <array>
#include <cstdint>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <unordered_map>
#include <vector>

namespace lskit {

namespace {

using TreeT = openvdb::FloatTree;
using VecTreeT = openvdb::Vec3fTree;
using openvdb::Coord;

std::string show(double v)
{
    std::ostringstream s;
    s.precision(12);
    s << v;
    return s.str();
}

/// The C¹ tricubic Catmull-Rom interpolant of a grid's values (inactive values are the clamped
/// ±background), with its analytic gradient; world coordinates, one accessor per instance (so one
/// per thread).
class Interpolant {
public:
    Interpolant(const TreeT& tree, double voxelSize) : mAcc(tree), mVs(voxelSize), mInv(1.0 / voxelSize) {}

    double value(const glm::dvec3& world, glm::dvec3& grad)
    {
        int i0[3];
        double w[3][4], dw[3][4];
        for (int a = 0; a < 3; ++a) {
            const double u = world[a] * mInv, f = std::floor(u), t = u - f, t2 = t * t, t3 = t2 * t;
            i0[a] = int(f) - 1;
            w[a][0] = 0.5 * (-t3 + 2 * t2 - t);
            w[a][1] = 0.5 * (3 * t3 - 5 * t2 + 2);
            w[a][2] = 0.5 * (-3 * t3 + 4 * t2 + t);
            w[a][3] = 0.5 * (t3 - t2);
            dw[a][0] = 0.5 * (-3 * t2 + 4 * t - 1);
            dw[a][1] = 0.5 * (9 * t2 - 10 * t);
            dw[a][2] = 0.5 * (-9 * t2 + 8 * t + 1);
            dw[a][3] = 0.5 * (3 * t2 - 2 * t);
        }
        // The 4×4×4 taps lie in at most 2×2×2 leaves: look each up once (s[a] taps along axis a
        // are in the first leaf), then read the buffers directly; a missing leaf is a tile or the
        // background, read through the accessor.
        int s[3];
        for (int a = 0; a < 3; ++a) s[a] = 8 - (i0[a] & 7);
        const float* leafData[2][2][2] = {};
        for (int a = 0; a < (s[0] < 4 ? 2 : 1); ++a)
            for (int b = 0; b < (s[1] < 4 ? 2 : 1); ++b)
                for (int c = 0; c < (s[2] < 4 ? 2 : 1); ++c) {
                    const Coord o(i0[0] + a * s[0], i0[1] + b * s[1], i0[2] + c * s[2]);
                    if (const TreeT::LeafNodeType* leaf = mAcc.probeConstLeaf(o)) leafData[a][b][c] = leaf->buffer().data();
                }
        double v = 0, gx = 0, gy = 0, gz = 0;
        for (int i = 0; i < 4; ++i) {
            const int x = i0[0] + i, lx = (x & 7) << 6, a = i >= s[0];
            double vi = 0, gyi = 0, gzi = 0;
            for (int j = 0; j < 4; ++j) {
                const int y = i0[1] + j, lxy = lx | ((y & 7) << 3), b = j >= s[1];
                double row[4];
                for (int k = 0; k < 4; ++k) {
                    const int z = i0[2] + k;
                    const float* d = leafData[a][b][k >= s[2]];
                    row[k] = d ? d[lxy | (z & 7)] : mAcc.getValue(Coord(x, y, z));
                }
                double vj = 0, gzj = 0;
                for (int k = 0; k < 4; ++k) {
                    vj += w[2][k] * row[k];
                    gzj += dw[2][k] * row[k];
                }
                vi += w[1][j] * vj;
                gyi += dw[1][j] * vj;
                gzi += w[1][j] * gzj;
            }
            v += w[0][i] * vi;
            gx += dw[0][i] * vi;
            gy += w[0][i] * gyi;
            gz += w[0][i] * gzi;
        }
        grad = glm::dvec3(gx, gy, gz) * mInv;
        return v;
    }
    double voxelSize() const { return mVs; }

private:
    openvdb::tree::ValueAccessor<const TreeT> mAcc;
    double mVs, mInv;
};

/// The closest point to `p` of the level set {φ̃ = c}, starting from `seed`: Newton steps onto the
/// level alternated with tangential steps toward p (as redistance.h's footPoint, with the
/// interpolant's analytic gradient). False when it does not converge or wanders off.
bool projectToLevel(Interpolant& f, const glm::dvec3& p, double c, const glm::dvec3& seed, glm::dvec3& x)
{
    // One interpolant evaluation per step: the Newton correction onto the level and the
    // tangential step toward p together. Done when x is on the level to 1e-6 voxel and p − x is
    // normal to it to 1e-4 voxel, or so nearly that the distance is off by less than 1e-5 voxel
    // (a tangential error t changes the distance by about t²/(2·distance)).
    const double vs = f.voxelSize(), tol = 1e-6 * vs, ttol = 1e-4 * vs;
    x = seed;
    const double reach2 = glm::dot(p - seed, p - seed) + 16 * vs * vs;
    glm::dvec3 g;
    for (int it = 0; it < 60; ++it) {
        const double v = f.value(x, g) - c;
        const double g2 = glm::dot(g, g);
        if (!(g2 > 1e-4)) return false;
        const glm::dvec3 n = g / std::sqrt(g2), r = p - x;
        const glm::dvec3 t = r - glm::dot(r, n) * n;
        const bool onLevel = std::abs(v) < tol;
        // Done when the tangential error t is below ttol, or when the distance error it makes,
        // about t²/(2|p − x|), is below 1e-5 voxel (far from the surface a looser t suffices).
        const double t2 = glm::dot(t, t);
        if (onLevel && (t2 < ttol * ttol || t2 < 2e-5 * vs * std::sqrt(glm::dot(r, r)))) return true;
        x -= (v / g2) * g;
        // Tangential steps only once near the level (far from it the normal is not yet right).
        if (std::abs(v) < 0.5 * vs) x += t;
        if (glm::dot(x - seed, x - seed) > 4 * reach2) return false;
    }
    return false;
}

glm::dvec3 worldOf(const openvdb::math::Transform& xf, const Coord& c)
{
    const openvdb::Vec3d w = xf.indexToWorld(c);
    return glm::dvec3(w.x(), w.y(), w.z());
}

void checkLevelSetGrid(const openvdb::FloatGrid& grid)
{
    if (!grid.hasUniformVoxels()) throw InputError("the level set must have uniform (cubic) voxels");
    if (!(grid.background() > 0)) throw InputError("the level set's background must be > 0");
}

void checkHalfWidth(double hw)
{
    if (!(hw >= 1) || !std::isfinite(hw)) throw InputError("half width must be a finite number >= 1 (voxels)");
}

/// Polls the interrupter from many threads.
struct Poller {
    const std::function<bool()>& fn;
    std::atomic<bool> stop{false};
    bool operator()()
    {
        if (stop.load(std::memory_order_relaxed)) return true;
        if (fn && fn()) stop = true;
        return stop.load(std::memory_order_relaxed);
    }
    void check()
    {
        if (stop) throw Interrupted();
    }
};

using LeafT = TreeT::LeafNodeType;

/// The voxel at local (x, y, z) of a leaf (each in [−8, 16)) whose 27 neighbours' numbers are `nb`
/// (index (a + 1)·9 + (b + 1)·3 + c + 1 for the leaf offset by 8·(a, b, c), −1: none), as leaf
/// number · 512 + offset, or −1.
inline int64_t neighbourVoxel(const std::array<int32_t, 27>& nb, int x, int y, int z)
{
    const int32_t l = nb[((x >> 3) + 1) * 9 + ((y >> 3) + 1) * 3 + (z >> 3) + 1];
    return l < 0 ? -1 : int64_t(l) * 512 + (((x & 7) << 6) | ((y & 7) << 3) | (z & 7));
}

/// The 27 leaves around each leaf of a LeafManager (its own in the middle), as leaf indices (−1:
/// no leaf there), so that a stencil reads its neighbours straight from the buffers. A voxel is
/// named by its leaf's index and its local coordinates, each in [−8, 16).
class LeafNeighbours {
public:
    explicit LeafNeighbours(const openvdb::tree::LeafManager<TreeT>& leaves) : mNb(leaves.leafCount())
    {
        std::unordered_map<const LeafT*, int32_t> index;
        index.reserve(leaves.leafCount() * 2);
        for (size_t n = 0; n < leaves.leafCount(); ++n) index.emplace(&leaves.leaf(n), int32_t(n));
        const TreeT& tree = leaves.tree();
        tbb::parallel_for(tbb::blocked_range<size_t>(0, leaves.leafCount()), [&](const tbb::blocked_range<size_t>& r) {
            openvdb::tree::ValueAccessor<const TreeT> acc(tree);
            for (size_t n = r.begin(); n < r.end(); ++n) {
                const Coord o = leaves.leaf(n).origin();
                for (int a = -1; a <= 1; ++a)
                    for (int b = -1; b <= 1; ++b)
                        for (int c = -1; c <= 1; ++c) {
                            const LeafT* l = acc.probeConstLeaf(o.offsetBy(8 * a, 8 * b, 8 * c));
                            const auto it = l ? index.find(l) : index.end();
                            mNb[n][(a + 1) * 9 + (b + 1) * 3 + c + 1] = it == index.end() ? -1 : it->second;
                        }
            }
        });
    }
    /// The voxel at local (x, y, z) of leaf n as leaf index · 512 + offset, or −1.
    int64_t at(size_t n, int x, int y, int z) const
    {
        return neighbourVoxel(mNb[n], x, y, z);
    }

private:
    std::vector<std::array<int32_t, 27>> mNb;
};

/// Leaves of a tree that grows leaf by leaf, numbered in the order they are added, each with its
/// 27 neighbours' numbers (−1: none yet), so that per-voxel arrays (index · 512 + offset) stay
/// valid while the tree grows and stencils read them directly. Adding is serial; lookups may run
/// in parallel between additions.
class LeafRegistry {
public:
    /// The number of the leaf at `origin` (a multiple of 8), or −1.
    int32_t find(const Coord& origin) const
    {
        const auto it = mId.find(key(origin));
        return it == mId.end() ? -1 : it->second;
    }
    /// The number of the leaf at `origin`, added (with its neighbour links) when new.
    int32_t add(const Coord& origin)
    {
        const auto [it, fresh] = mId.emplace(key(origin), int32_t(mOrigin.size()));
        if (!fresh) return it->second;
        const int32_t n = it->second;
        mOrigin.push_back(origin);
        mNb.emplace_back();
        for (int a = -1; a <= 1; ++a)
            for (int b = -1; b <= 1; ++b)
                for (int c = -1; c <= 1; ++c) {
                    const int k = (a + 1) * 9 + (b + 1) * 3 + c + 1;
                    const int32_t m = a == 0 && b == 0 && c == 0 ? n : find(origin.offsetBy(8 * a, 8 * b, 8 * c));
                    mNb[n][k] = m;
                    if (m >= 0) mNb[m][26 - k] = n;
                }
        return n;
    }
    size_t size() const { return mOrigin.size(); }
    const Coord& origin(int32_t n) const { return mOrigin[n]; }
    /// The voxel at local (x, y, z) of leaf n (each in [−8, 16)) as leaf number · 512 + offset, or −1.
    int64_t at(int32_t n, int x, int y, int z) const
    {
        return neighbourVoxel(mNb[n], x, y, z);
    }

private:
    static uint64_t key(const Coord& o)
    {
        return (uint64_t(uint32_t(o.x() >> 3) & 0x1fffff) << 42) | (uint64_t(uint32_t(o.y() >> 3) & 0x1fffff) << 21) |
               uint64_t(uint32_t(o.z() >> 3) & 0x1fffff);
    }
    std::unordered_map<uint64_t, int32_t> mId;
    std::vector<Coord> mOrigin;
    std::vector<std::array<int32_t, 27>> mNb;
};

/// Reads a voxel near leaf n (local coordinates in [−8, 16)) straight from the leaf buffers; where
/// there is no leaf, from the tree (a tile or the background).
class LeafStencil {
public:
    explicit LeafStencil(const openvdb::tree::LeafManager<TreeT>& leaves) : mNb(leaves), mData(leaves.leafCount())
    {
        for (size_t n = 0; n < leaves.leafCount(); ++n) mData[n] = leaves.leaf(n).buffer().data();
    }
    const float* data(size_t n) const { return mData[n]; }
    float get(size_t n, int x, int y, int z, const Coord& origin, openvdb::tree::ValueAccessor<const TreeT>& acc) const
    {
        if (((x | y | z) & ~7) == 0) return mData[n][(x << 6) | (y << 3) | z];
        const int64_t q = mNb.at(n, x, y, z);
        return q >= 0 ? mData[q >> 9][q & 511] : acc.getValue(origin.offsetBy(x, y, z));
    }
    /// The central-difference gradient's length at local (x, y, z) of leaf n, times 2h.
    double gradient2h(size_t n, int x, int y, int z, const Coord& o, openvdb::tree::ValueAccessor<const TreeT>& acc) const
    {
        const double gx = get(n, x + 1, y, z, o, acc) - get(n, x - 1, y, z, o, acc);
        const double gy = get(n, x, y + 1, z, o, acc) - get(n, x, y - 1, z, o, acc);
        const double gz = get(n, x, y, z + 1, o, acc) - get(n, x, y, z - 1, o, acc);
        return std::sqrt(gx * gx + gy * gy + gz * gz);
    }

private:
    LeafNeighbours mNb;
    std::vector<const float*> mData;
};

/// True when the lower bound |c − v| of the distance from p (exact input distance v) to the level
/// set {D = c} of the input's exact distance D is attained: the point x = p + (c − v)·∇D(p), on
/// the ray through p's foot point on the input surface (the zero set of `field`), has D(x) = c to
/// 1e-4 voxel. Then x is on the level set at distance |c − v|, which no point of it can beat.
bool lowerBoundAttained(const Field& field, const glm::dvec3& p, double v, double c, double vs)
{
    glm::dvec3 y;
    if (!footPoint(field, p, vs, y)) return false;
    const double dp = glm::length(p - y);
    // p's own foot must give the input's value (else it is not the nearest one) and a direction.
    if (!(dp > 1e-3 * vs) || std::abs(dp - std::abs(v)) > 1e-3 * vs) return false;
    const glm::dvec3 n = (v < 0 ? -1.0 : 1.0) * (p - y) / dp; // ∇D(p), outward
    const glm::dvec3 x = p + (c - v) * n;
    glm::dvec3 yx;
    if (!footPoint(field, x, vs, yx)) return false;
    const double fx = field(x);
    const double dx = (fx < 0 ? -1.0 : 1.0) * glm::length(x - yx);
    return std::abs(dx - c) < 1e-4 * vs;
}

/// lowerBoundAttained() on the grid itself, for an exact input without an analytic field: the
/// direction of ∇D at p from the interpolant, x = p + (c − v)·∇D/|∇D|, attained when φ̃(x) = c to
/// 1e-3 voxel (then the distance to {φ̃ = c} is |c − v| within that: the lower bound is met). Two
/// interpolant evaluations instead of a projection; false (project) near creases, where φ̃ falls
/// below c along the ray.
bool lowerBoundAttainedOnGrid(Interpolant& f, const glm::dvec3& p, double v, double c, double vs)
{
    glm::dvec3 g;
    f.value(p, g);
    const double gl = glm::length(g);
    if (!(gl > 0.5)) return false;
    const glm::dvec3 x = p + ((c - v) / gl) * g;
    return std::abs(f.value(x, g) - c) < 1e-3 * vs;
}

/// The distance of every active voxel of `grid` (band covering the levels) to the boundary of
/// {φ̃ ≤ c} (shell = false, c = level) or of the wall {|φ̃| ≤ c} (shell = true, c = t/2 > 0).
/// With `only`, just the voxels active in it are projected; the others take φ − c as it is
/// (the smoothing filters: only where the filtered field is not yet a distance, badGradient()).
openvdb::FloatGrid::Ptr distanceToLevels(const openvdb::FloatGrid& grid, double level, bool shell,
                                         const LevelSetOpSettings& settings, const openvdb::MaskTree* only = nullptr)
{
    checkHalfWidth(settings.halfWidth);
    const double vs = grid.voxelSize()[0];
    const float bg = bandBackground(vs, settings.halfWidth);
    const openvdb::math::Transform& xf = grid.transform();
    openvdb::FloatGrid::Ptr out = grid.deepCopy();
    Poller poll{settings.interrupted};
    const bool exactInput = settings.exactInput;
    // The feet of the projected voxels, per leaf (most voxels are not projected: a sparse list,
    // gathered into a tree afterwards, costs far less than a foot tree over the whole band).
    openvdb::tree::LeafManager<TreeT> leaves(out->tree());
    std::vector<std::vector<std::pair<openvdb::Index, openvdb::Vec3f>>> leafFeet(leaves.leafCount());
    {
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t n) {
            if (poll()) return;
            Interpolant f(grid.tree(), vs);
            float* data = leaf.buffer().data();
            const openvdb::MaskTree::LeafNodeType* onlyLeaf = only ? only->probeConstLeaf(leaf.origin()) : nullptr;
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const double v = data[it.pos()];
                const double c = shell ? std::copysign(level, v) : level;
                const double s = shell ? (c < 0 ? -1.0 : 1.0) : 1.0;
                const double e = (v - c) * s; // the distance where it is exact, a lower bound elsewhere
                if (std::abs(e) >= bg) {
                    data[it.pos()] = e < 0 ? -bg : bg;
                    continue;
                }
                if (only && !(onlyLeaf && onlyLeaf->isValueOn(it.pos()))) {
                    data[it.pos()] = float(e);
                    continue;
                }
                if (exactInput && (v - c) * c > 0) {
                    data[it.pos()] = float(e);
                    continue;
                }
                const glm::dvec3 p = worldOf(xf, it.getCoord());
                if (exactInput && settings.inputField && lowerBoundAttained(settings.inputField, p, v, c, vs)) {
                    data[it.pos()] = float(e);
                    continue;
                }
                if (exactInput && !settings.inputField && lowerBoundAttainedOnGrid(f, p, v, c, vs)) {
                    data[it.pos()] = float(e);
                    continue;
                }
                glm::dvec3 x;
                if (projectToLevel(f, p, c, p, x)) {
                    data[it.pos()] = float(std::copysign(glm::length(p - x), e));
                    const glm::dvec3 off = x - p;
                    leafFeet[n].emplace_back(it.pos(), openvdb::Vec3f(float(off.x), float(off.y), float(off.z)));
                } else {
                    data[it.pos()] = float(e);
                }
            }
        });
    }
    poll.check();
    VecTreeT feet(openvdb::Vec3f(0.f));
    {
        openvdb::tree::ValueAccessor<VecTreeT> facc(feet);
        for (std::size_t n = 0; n < leafFeet.size(); ++n) {
            const Coord o = leaves.leaf(n).origin();
            for (const auto& [pos, off] : leafFeet[n]) facc.setValueOn(o + TreeT::LeafNodeType::offsetToLocalCoord(pos), off);
        }
    }
    leafFeet.clear();
    // Near edges and creases the projection can find a foot that is only locally nearest; any
    // neighbour's foot is also on the boundary, so the distance is at most |p − x_q|. (Only the
    // projected voxels: reads the feet, writes each voxel's own value.)
    if (!feet.empty()) {
        openvdb::tree::LeafManager<VecTreeT> footLeaves(feet);
        footLeaves.foreach([&](VecTreeT::LeafNodeType& own, size_t) {
            if (poll()) return;
            openvdb::tree::ValueAccessor<const VecTreeT> facc(feet);
            TreeT::LeafNodeType* leaf = out->tree().probeLeaf(own.origin());
            if (!leaf) return;
            float* data = leaf->buffer().data();
            for (auto it = own.cbeginValueOn(); it; ++it) {
                const float v = data[it.pos()];
                const Coord c = it.getCoord();
                double best = std::abs(double(v));
                for (int dx = -1; dx <= 1; ++dx)
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dz = -1; dz <= 1; ++dz) {
                            if (!(dx | dy | dz)) continue;
                            openvdb::Vec3f off;
                            if (!facc.probeValue(c.offsetBy(dx, dy, dz), off)) continue;
                            const glm::dvec3 r(dx * vs + off.x(), dy * vs + off.y(), dz * vs + off.z());
                            best = std::min(best, glm::length(r));
                        }
                data[it.pos()] = float(std::copysign(best, double(v)));
            }
        });
    }
    poll.check();
    if (shell) {
        // Deeper inside than the input's band is the cavity of the wall: outside.
        for (auto it = out->tree().beginValueOff(); it; ++it)
            if (*it < 0) it.setValue(bg);
    }
    trimToBand(*out, bg);
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    return out;
}

/// The input extended to cover the levels [lo, hi] widened by the result's band plus the
/// interpolant's reach (3 voxels) on the sides where voxels are projected; `exactAbove`
/// (`exactBelow`): beyond hi (below lo) values are taken as they are, the result's band suffices.
openvdb::FloatGrid::Ptr covered(const openvdb::FloatGrid& grid, double lo, double hi, const LevelSetOpSettings& s,
                                bool exactBelow = false, bool exactAbove = false)
{
    const double vs = grid.voxelSize()[0], w = s.halfWidth * vs, reach = 3.5 * vs;
    const bool exact = s.exactInput;
    return extendBand(grid, lo - w - (exact && exactBelow ? vs : reach), hi + w + (exact && exactAbove ? vs : reach),
                      s.interrupted);
}

} // namespace

bool hasInside(const openvdb::FloatGrid& g)
{
    for (auto it = g.cbeginValueOn(); it; ++it)
        if (*it < 0) return true;
    for (auto it = g.tree().cbeginValueOff(); it; ++it)
        if (it.isTileValue() && *it < 0) return true;
    return false;
}

namespace {

void requireSurface(const openvdb::FloatGrid& g, const std::string& what)
{
    if (g.activeVoxelCount() == 0 || !hasInside(g)) throw EmptyResult(what);
}

} // namespace

const char* smoothFilterName(SmoothFilter f)
{
    switch (f) {
    case SmoothFilter::Mean: return "mean";
    case SmoothFilter::Gaussian: return "gaussian";
    case SmoothFilter::Median: return "median";
    case SmoothFilter::MeanCurvature: return "mean_curvature";
    case SmoothFilter::Laplacian: return "laplacian";
    }
    return "?";
}

const std::vector<std::string>& smoothFilterNames()
{
    static const std::vector<std::string> names = {"mean", "gaussian", "median", "mean_curvature", "laplacian"};
    return names;
}

SmoothFilter parseSmoothFilter(const std::string& name)
{
    const auto& names = smoothFilterNames();
    for (std::size_t i = 0; i < names.size(); ++i)
        if (names[i] == name) return SmoothFilter(i);
    std::string best, list;
    std::size_t bestD = 3;
    for (const auto& n : names) {
        const std::size_t d = editDistance(name, n);
        if (d < bestD) { bestD = d; best = n; }
        list += (list.empty() ? "\"" : ", \"") + n + "\"";
    }
    throw InputError("unknown filter \"" + name + "\"" + (best.empty() ? "" : " (did you mean \"" + best + "\"?)")
                     + "; known filters: " + list);
}

double LevelSetOp::reach(double voxelSize) const
{
    switch (kind) {
    case Kind::Offset: return std::abs(amount);
    case Kind::Shell: return 0.5 * amount;
    case Kind::Open:
    case Kind::Close: return 2 * amount;
    case Kind::Smooth: return double(iterations) * double(width) * voxelSize;
    }
    return 0;
}

std::string LevelSetOp::describe() const
{
    switch (kind) {
    case Kind::Offset: return "offset " + show(amount);
    case Kind::Shell: return "shell " + show(amount);
    case Kind::Open: return "open " + show(amount);
    case Kind::Close: return "close " + show(amount);
    case Kind::Smooth:
        return std::string("smooth ") + smoothFilterName(filter) + ":" + std::to_string(iterations) + ":" +
               std::to_string(width);
    }
    return "?";
}

void LevelSetOp::validate() const
{
    if (!std::isfinite(amount)) throw InputError("must be a finite number, got " + show(amount));
    if (kind == Kind::Shell && !(amount > 0)) throw InputError("thickness must be > 0, got " + show(amount));
    if ((kind == Kind::Open || kind == Kind::Close) && amount < 0)
        throw InputError("radius must be >= 0, got " + show(amount));
    if (kind == Kind::Smooth) {
        if (iterations < 1) throw InputError("iterations must be >= 1, got " + std::to_string(iterations));
        if (width < 1) throw InputError("width must be >= 1 (voxels), got " + std::to_string(width));
    }
}

openvdb::FloatGrid::Ptr extendBand(const openvdb::FloatGrid& grid, double lo, double hi,
                                   const std::function<bool()>& interrupted)
{
    checkLevelSetGrid(grid);
    const double vs = grid.voxelSize()[0];
    const float bgIn = grid.background();
    // Half a voxel of slack: the callers ask for three voxels more than the interpolant needs.
    if (lo > -double(bgIn) - 0.5 * vs && hi < double(bgIn) + 0.5 * vs) return grid.deepCopy();
    const float bgNew = std::max(bgIn, float(std::max(std::abs(lo), std::abs(hi)) + vs));
    const openvdb::math::Transform& xf = grid.transform();
    Poller poll{interrupted};
    const double keepLo = std::min(lo, 0.0) - 2 * vs, keepHi = std::max(hi, 0.0) + 2 * vs;
    const double seedDepth = double(bgIn) - 1.5 * vs;
    const int layers =
        int(std::ceil((std::max(std::abs(lo), std::abs(hi)) + 2 * vs - seedDepth) / vs)) + 2;

    // The output: the input with the new background; its leaves, and those added as the band
    // grows, are numbered by `reg`, and every per-voxel array below is indexed by number · 512 +
    // offset: the foot (offset from the voxel, world units) and the layer the voxel was reached in.
    openvdb::FloatGrid::Ptr out = grid.deepCopy();
    openvdb::tools::changeLevelSetBackground(out->tree(), bgNew);
    LeafRegistry reg;
    std::vector<LeafT*> outLeaf;
    for (auto it = out->tree().beginLeaf(); it; ++it) {
        reg.add(it->origin());
        outLeaf.push_back(&*it);
    }
    constexpr uint16_t kFar = 65535; // not (yet) reached (a layer is a voxel: offsets up to 65 k voxels)
    std::vector<openvdb::Vec3f> foot(reg.size() * 512);
    std::vector<uint16_t> layerOf(reg.size() * 512, kFar);
    auto grow = [&] {
        foot.resize(reg.size() * 512);
        layerOf.resize(reg.size() * 512, kFar);
    };

    // Seed foot points of the known voxels well inside the band: one Newton step onto φ̃ = 0.
    openvdb::MaskTree known(false);
    {
        openvdb::tree::LeafManager<const TreeT> leaves(grid.tree());
        std::vector<uint8_t> any(reg.size(), 0);
        leaves.foreach([&](const LeafT& leaf, size_t) {
            if (poll()) return;
            Interpolant f(grid.tree(), vs);
            const int32_t n = reg.find(leaf.origin());
            const float* d = leaf.buffer().data();
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const double v = d[it.pos()];
                if (!(std::abs(v) < seedDepth)) continue;
                const glm::dvec3 p = worldOf(xf, it.getCoord());
                glm::dvec3 g;
                const double fv = f.value(p, g);
                const double g2 = glm::dot(g, g);
                const glm::dvec3 off = g2 > 1e-4 ? -(fv / g2) * g : glm::dvec3(0.0);
                foot[n * 512 + it.pos()] = openvdb::Vec3f(float(off.x), float(off.y), float(off.z));
                layerOf[n * 512 + it.pos()] = 0;
                any[n] = 1;
            }
        });
        poll.check();
        // The seeded voxels as a mask (the frontier's first layer).
        for (size_t n = 0; n < reg.size(); ++n) {
            if (!any[n]) continue;
            openvdb::MaskTree::LeafNodeType* ml = known.touchLeaf(reg.origin(int32_t(n)));
            for (int pos = 0; pos < 512; ++pos)
                if (layerOf[n * 512 + pos] == 0) ml->setValueOn(pos);
        }
    }
    if (known.empty()) throw EmptyResult("the level set has no surface to extend the band from");

    // Carry the feet outward one layer at a time: each new voxel takes the nearest of its 26
    // neighbours' feet. Only the frontier (the voxels accepted in the last layer) is dilated and
    // visited per layer, so the cost is the number of voxels reached, not layers × the whole band.
    // The layers are ordered by distance, not by neighbour steps: layer k accepts only voxels
    // whose estimate is within seedDepth + (k + 1) voxels, and a voxel reached with a farther
    // estimate waits (is visited again next layer). Without that a 26-neighbour front is a cube:
    // along the diagonals it moves √3 voxels a layer, so where fronts from different parts of
    // the surface meet (inward from a convex surface, outward from a concave one) it reaches the
    // voxels near the axes first, from the wrong side, and they kept a foot far from their
    // nearest (the erosion of a sphere by 10 voxels had holes in its extended band near the axes
    // and an error of 0.15 voxel). Accepted voxels beyond the range wanted (plus two voxels) are
    // dropped. The frontier is a mask (dilated by OpenVDB); the feet and layers are flat arrays
    // over the registered leaves, read straight by the 26-neighbour stencil.
    auto frontier = std::make_unique<openvdb::MaskTree>(known);
    auto waiting = std::make_unique<openvdb::MaskTree>(false);
    for (int layer = 1; layer <= layers && layer < kFar; ++layer) {
        const double limit = seedDepth + layer * vs;
        auto next = std::make_unique<openvdb::MaskTree>(*frontier);
        openvdb::tools::dilateActiveValues(*next, 1, openvdb::tools::NN_FACE_EDGE_VERTEX, openvdb::tools::IGNORE_TILES);
        next->topologyUnion(*waiting);
        next->topologyDifference(known);
        openvdb::tools::pruneInactive(*next);
        if (next->empty()) break;
        // Register the new leaves (serial; few per layer), then evaluate the candidates in parallel:
        // each writes only its own foot and its own bits in `next` / `wait`, and reads the feet of
        // the voxels reached before this layer.
        for (auto it = next->cbeginLeaf(); it; ++it) reg.add(it->origin());
        grow();
        auto wait = std::make_unique<openvdb::MaskTree>(*next);
        openvdb::tree::LeafManager<openvdb::MaskTree> leaves(*next);
        leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, size_t) {
            if (poll()) return;
            openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
            Interpolant f(grid.tree(), vs);
            const int32_t n = reg.find(leaf.origin());
            openvdb::MaskTree::LeafNodeType* wl = wait->probeLeaf(leaf.origin());
            const LeafT* inLeaf = acc.probeConstLeaf(leaf.origin());
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const int pos = int(it.pos());
                const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
                double best = std::numeric_limits<double>::infinity();
                openvdb::Vec3f bestOff(0.f);
                for (int dx = -1; dx <= 1; ++dx)
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dz = -1; dz <= 1; ++dz) {
                            if (!(dx | dy | dz)) continue;
                            const int64_t q = reg.at(n, x + dx, y + dy, z + dz);
                            if (q < 0 || layerOf[q] >= layer) continue;
                            const openvdb::Vec3f& o = foot[q];
                            const openvdb::Vec3f r(float(dx * vs) + o.x(), float(dy * vs) + o.y(), float(dz * vs) + o.z());
                            const double d = r.length();
                            if (d < best) { best = d; bestOff = r; }
                        }
                if (std::isfinite(best) && best > limit) { // not yet: visited again next layer
                    leaf.setValueOff(pos);
                    continue;
                }
                wl->setValueOff(pos);
                const bool inBand = inLeaf ? inLeaf->isValueOn(pos) : false;
                const float here = inLeaf ? inLeaf->getValue(pos) : acc.getValue(it.getCoord());
                const double est = (here < 0 ? -1.0 : 1.0) * best;
                // A voxel of the input band that was not seeded (near its edge) keeps its value
                // but carries a foot for its neighbours; others only within the range wanted.
                if (!std::isfinite(best) || (!inBand && (est < keepLo || est > keepHi))) {
                    leaf.setValueOff(pos);
                    continue;
                }
                // A new voxel in the range wanted: its foot refined on φ̃'s zero set now, so that
                // the next layers start from exact feet (fewer steps, nearer estimates).
                if (!inBand && est >= lo - vs && est <= hi + vs) {
                    const glm::dvec3 p = worldOf(xf, leaf.offsetToGlobalCoord(pos));
                    glm::dvec3 xx;
                    if (projectToLevel(f, p, 0.0, p + glm::dvec3(bestOff.x(), bestOff.y(), bestOff.z()), xx)) {
                        const glm::dvec3 off = xx - p;
                        bestOff = openvdb::Vec3f(float(off.x), float(off.y), float(off.z));
                    }
                }
                foot[n * 512 + pos] = bestOff;
            }
        });
        poll.check();
        // Commit the layer: its accepted voxels are known from the next layer on.
        leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, size_t) {
            const int32_t n = reg.find(leaf.origin());
            for (auto it = leaf.cbeginValueOn(); it; ++it) layerOf[n * 512 + it.pos()] = uint16_t(layer);
        });
        openvdb::tools::pruneInactive(*wait);
        waiting = std::move(wait);
        known.topologyUnion(*next);
        frontier = std::move(next);
    }

    // Every new voxel in the range wanted takes the distance to its (refined) foot, straight into
    // the output's leaves (added for the new leaves first, serially).
    const size_t nReg = reg.size();
    outLeaf.resize(nReg, nullptr);
    std::vector<uint8_t> hasNew(nReg, 0);
    for (size_t n = 0; n < nReg; ++n)
        for (int pos = 0; pos < 512 && !hasNew[n]; ++pos) {
            const uint16_t l = layerOf[n * 512 + pos];
            if (l != kFar && l > 0) hasNew[n] = 1;
        }
    for (size_t n = 0; n < nReg; ++n)
        if (hasNew[n] && !outLeaf[n]) outLeaf[n] = out->tree().touchLeaf(reg.origin(int32_t(n)));
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nReg), [&](const tbb::blocked_range<size_t>& r) {
        openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
        for (size_t n = r.begin(); n < r.end(); ++n) {
            if (!hasNew[n] || poll()) continue;
            LeafT* ol = outLeaf[n];
            const LeafT* inLeaf = acc.probeConstLeaf(reg.origin(int32_t(n)));
            for (int pos = 0; pos < 512; ++pos) {
                const uint16_t l = layerOf[n * 512 + pos];
                if (l == kFar || l == 0 || (inLeaf && inLeaf->isValueOn(pos))) continue;
                const openvdb::Vec3f& o = foot[n * 512 + pos];
                const double sgn = ol->getValue(pos) < 0 ? -1.0 : 1.0;
                const double d = std::sqrt(double(o.x()) * o.x() + double(o.y()) * o.y() + double(o.z()) * o.z());
                if (sgn * d < lo - vs || sgn * d > hi + vs || !(d < double(bgNew))) continue;
                ol->setValueOn(pos, float(sgn * d));
            }
        }
    });
    poll.check();
    // The leaves touched but left without a new voxel (all beyond the range) become tiles again.
    openvdb::tools::pruneLevelSet(out->tree());
    return out;
}

openvdb::FloatGrid::Ptr levelSetAt(const openvdb::FloatGrid& grid, double level, const LevelSetOpSettings& settings)
{
    checkLevelSetGrid(grid);
    return distanceToLevels(grid, level, false, settings);
}

openvdb::FloatGrid::Ptr offsetLevelSet(const openvdb::FloatGrid& grid, double d, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(d)) throw InputError("offset distance must be a finite number, got " + show(d));
    openvdb::FloatGrid::Ptr wide = covered(grid, d, d, s, d < 0, d > 0);
    openvdb::FloatGrid::Ptr out = distanceToLevels(*wide, d, false, s);
    if (out->activeVoxelCount() == 0 || !hasInside(*out))
        throw EmptyResult(d < 0 ? "the erosion by " + show(-d) + " removes the whole shape (nothing is thicker than "
                                      + show(-2 * d) + ")"
                                : "the offset leaves no surface in the grid");
    return out;
}

openvdb::FloatGrid::Ptr shellLevelSet(const openvdb::FloatGrid& grid, double t, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(t) || !(t > 0)) throw InputError("shell thickness must be a finite number > 0, got " + show(t));
    openvdb::FloatGrid::Ptr wide = covered(grid, -0.5 * t, 0.5 * t, s, true, true);
    openvdb::FloatGrid::Ptr out = distanceToLevels(*wide, 0.5 * t, true, s);
    requireSurface(*out, "the shell leaves no surface in the grid");
    return out;
}

namespace {
openvdb::FloatGrid::Ptr twoStage(const openvdb::FloatGrid& grid, double first, const LevelSetOpSettings& s)
{
    const double vs = grid.voxelSize()[0];
    LevelSetOpSettings wide = s;
    wide.halfWidth = s.halfWidth + std::abs(first) / vs + 1.5;
    openvdb::FloatGrid::Ptr a = offsetLevelSet(grid, first, wide);
    LevelSetOpSettings second = s;
    second.exactInput = true;
    second.inputField = nullptr; // the second stage's input is the first stage's grid
    return offsetLevelSet(*a, -first, second);
}
} // namespace

openvdb::FloatGrid::Ptr openLevelSet(const openvdb::FloatGrid& grid, double r, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(r) || r < 0) throw InputError("open radius must be a finite number >= 0, got " + show(r));
    return twoStage(grid, -r, s);
}

openvdb::FloatGrid::Ptr closeLevelSet(const openvdb::FloatGrid& grid, double r, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(r) || r < 0) throw InputError("close radius must be a finite number >= 0, got " + show(r));
    return twoStage(grid, r, s);
}

namespace {

/// Grows the band of a level set outward by up to `layers` face-neighbour layers with first-order
/// upwind (Godunov) Eikonal values from the voxels already known, and sets its background to `bg`.
/// Exact for a plane (a linear distance); elsewhere off by about the curvature times the square
/// of the distance grown. Only the smoothing filters' input beyond the result's band is grown
/// this way, so that the filters read distances there and not the clamped background. Voxels
/// whose value would reach `bg` stay inactive. The topology is dilated once by all the layers;
/// layer k (the voxels with a face neighbour in layer k − 1) is then filled leaf-parallel on the
/// leaf buffers, three passes (the first from the layers before only, the next two also from the
/// layer's own values of the pass before: an upwind neighbour can be in the same layer; a value
/// only ever decreases), each pass computing into a scratch array that is committed after it.
void growBandUpwind(openvdb::FloatGrid& g, int layers, float bg, Poller& poll)
{
    const double h = g.voxelSize()[0];
    openvdb::tools::changeLevelSetBackground(g.tree(), bg);
    if (layers <= 0) return;
    openvdb::MaskTree known(g.tree(), false, openvdb::TopologyCopy());
    {
        openvdb::MaskTree grown(known);
        openvdb::tools::dilateActiveValues(grown, layers, openvdb::tools::NN_FACE, openvdb::tools::IGNORE_TILES);
        g.tree().topologyUnion(grown); // the new voxels are active with ±bg (their sign kept)
    }
    openvdb::tree::LeafManager<TreeT> leaves(g.tree());
    const size_t nLeaves = leaves.leafCount();
    const LeafNeighbours nb(leaves);
    // Per voxel: the layer it was reached in (0: known), kUnreached before that.
    constexpr uint16_t kUnreached = 65535;
    std::vector<uint16_t> layerOf(nLeaves * 512, kUnreached);
    std::vector<float> scratch(nLeaves * 512, 0.f);
    std::vector<std::vector<uint16_t>> members(nLeaves); // the leaf's voxels of the current layer
    std::vector<uint8_t> open(nLeaves, 1);               // the leaf still has unreached voxels
    leaves.foreach([&](LeafT& leaf, size_t n) {
        uint16_t* st = &layerOf[n * 512];
        if (const openvdb::MaskTree::LeafNodeType* k = known.probeConstLeaf(leaf.origin()))
            for (auto it = k->cbeginValueOn(); it; ++it) st[it.pos()] = 0;
    });
    float* const* data = nullptr;
    std::vector<float*> bufs(nLeaves);
    for (size_t n = 0; n < nLeaves; ++n) bufs[n] = leaves.leaf(n).buffer().data();
    data = bufs.data();
    auto value = [&](int64_t v) -> float { return data[v >> 9][v & 511]; };
    // The largest u with Σ max(u − m_a, 0)² = h², m_a the smaller |φ| of the two face neighbours
    // along axis a that are in layers ≤ maxLayer.
    auto update = [&](size_t n, int pos, int maxLayer) {
        const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
        double m[3];
        for (int a = 0; a < 3; ++a) {
            m[a] = std::numeric_limits<double>::infinity();
            for (int s : {-1, 1}) {
                const int64_t q = nb.at(n, x + (a == 0) * s, y + (a == 1) * s, z + (a == 2) * s);
                if (q >= 0 && layerOf[q] <= maxLayer) m[a] = std::min(m[a], double(std::abs(value(q))));
            }
        }
        std::sort(m, m + 3);
        double u = m[0] + h;
        if (u > m[1]) {
            const double d = m[0] - m[1];
            u = 0.5 * (m[0] + m[1] + std::sqrt(std::max(0.0, 2 * h * h - d * d)));
            if (u > m[2]) {
                const double sum = m[0] + m[1] + m[2], sq = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
                u = (sum + std::sqrt(std::max(0.0, sum * sum - 3 * (sq - h * h)))) / 3;
            }
        }
        return u;
    };
    for (int layer = 1; layer <= layers && layer < kUnreached; ++layer) {
        // Pass 0: the layer's voxels (unreached, with a face neighbour in the layer before) and
        // their values from the layers before.
        std::atomic<size_t> found{0};
        leaves.foreach([&](LeafT&, size_t n) {
            members[n].clear();
            if (!open[n] || poll()) return;
            const uint16_t* st = &layerOf[n * 512];
            bool any = false;
            for (int pos = 0; pos < 512; ++pos) {
                if (st[pos] != kUnreached) continue;
                any = true;
                const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
                bool reached = false;
                for (int a = 0; a < 3 && !reached; ++a)
                    for (int s : {-1, 1}) {
                        const int64_t q = nb.at(n, x + (a == 0) * s, y + (a == 1) * s, z + (a == 2) * s);
                        if (q >= 0 && layerOf[q] == layer - 1) { reached = true; break; }
                    }
                if (!reached) continue;
                scratch[n * 512 + pos] = float(update(n, pos, layer - 1));
                members[n].push_back(uint16_t(pos));
            }
            if (!any) open[n] = 0;
            found += members[n].size();
        });
        poll.check();
        if (found == 0) break;
        auto commit = [&](bool first) {
            leaves.foreach([&](LeafT&, size_t n) {
                float* d = data[n];
                for (uint16_t pos : members[n]) {
                    const float u = scratch[n * 512 + pos];
                    d[pos] = d[pos] < 0 ? -u : u;
                    if (first) layerOf[n * 512 + pos] = uint16_t(layer);
                }
            });
        };
        commit(true);
        // Passes 1 and 2: also from the layer's own values of the pass before.
        for (int pass = 1; pass < 3; ++pass) {
            leaves.foreach([&](LeafT&, size_t n) {
                if (poll()) return;
                for (uint16_t pos : members[n]) {
                    const double u = update(n, pos, layer);
                    const float cur = std::abs(data[n][pos]);
                    scratch[n * 512 + pos] = u < cur ? float(u) : cur;
                }
            });
            poll.check();
            commit(false);
        }
        // Values that reach bg stay unreached (inactive), and are not read by the next layers.
        leaves.foreach([&](LeafT&, size_t n) {
            for (uint16_t pos : members[n])
                if (!(std::abs(data[n][pos]) < bg)) {
                    data[n][pos] = data[n][pos] < 0 ? -bg : bg;
                    layerOf[n * 512 + pos] = kUnreached;
                }
        });
    }
    leaves.foreach([&](LeafT& leaf, size_t n) {
        const uint16_t* st = &layerOf[n * 512];
        float* d = data[n];
        for (int pos = 0; pos < 512; ++pos)
            if (st[pos] == kUnreached) {
                d[pos] = d[pos] < 0 ? -bg : bg;
                leaf.setValueOff(pos);
            }
    });
    openvdb::tools::pruneLevelSet(g.tree()); // inactive nodes become ±bg tiles by their sign
}

/// Divides every active φ with |φ| < limit (world units) by its central-difference |∇φ| where
/// that is within maxDev of 1: a filtered distance is a distance again up to a smooth scale (a
/// box or Gaussian filter of a distance lowers |∇φ| by about the filter's variance times the
/// curvature squared: 0.2 % for gaussian:2 on a sphere of 50 voxels), which φ/|∇φ| removes to
/// second order in the distance from the surface, keeping the zero set (and every sign) exactly.
/// Voxels off by more than maxDev are left to the projection (badGradient, distanceToLevels).
/// Writes the leaves' first auxiliary buffer, then swaps it in.
void renormalizeByGradient(openvdb::tree::LeafManager<TreeT>& leaves, double h, double limit, double maxDev,
                           Poller& poll)
{
    const LeafStencil st(leaves);
    const TreeT& tree = leaves.tree();
    leaves.foreach([&](LeafT& leaf, size_t n) {
        float* dst = leaves.getBuffer(n, 1).data();
        const float* src = st.data(n);
        std::copy(src, src + LeafT::SIZE, dst);
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(tree);
        const Coord o = leaf.origin();
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const int pos = int(it.pos());
            const double v = src[pos];
            if (!(std::abs(v) < limit)) continue;
            const double gl = st.gradient2h(n, pos >> 6, (pos >> 3) & 7, pos & 7, o, acc) / (2 * h);
            if (std::abs(gl - 1) <= maxDev) dst[pos] = float(v / gl);
        }
    });
    poll.check();
    leaves.swapLeafBuffer(1);
}

/// The data of the leaf-sized block at `origin`: the leaf's buffer, or null and its one value
/// (a tile or the background) when the tree has no leaf there.
const float* blockAt(openvdb::tree::ValueAccessor<const TreeT>& acc, const Coord& origin, float& constant)
{
    if (const LeafT* l = acc.probeConstLeaf(origin)) return l->buffer().data();
    constant = acc.getValue(origin);
    return nullptr;
}

/// One pass of OpenVDB's box filter along `axis`: every active voxel gets the mean of the 2w + 1
/// values on its line (w voxels to either side, inactive ones with their ±background value);
/// inactive voxels keep theirs. Leaf-parallel on the buffers: each leaf reads its own and its
/// neighbours' along the axis and writes its auxiliary buffer, then the buffers swap.
void boxPass(openvdb::tree::LeafManager<TreeT>& leaves, int axis, int w, Poller& poll)
{
    const int nb = (w + 7) / 8, stride = axis == 0 ? 64 : axis == 1 ? 8 : 1;
    const int s1 = axis == 0 ? 8 : 64, s2 = axis == 2 ? 8 : 1; // strides of the other two axes
    const TreeT& tree = leaves.tree();
    const double inv = 1.0 / double(2 * w + 1);
    leaves.foreach([&](LeafT& leaf, size_t n) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(tree);
        std::vector<const float*> blk(2 * nb + 1);
        std::vector<float> cst(2 * nb + 1, 0.f);
        std::vector<double> line(8 + 2 * w);
        for (int b = -nb; b <= nb; ++b) {
            Coord o = leaf.origin();
            o[axis] += 8 * b;
            blk[b + nb] = b == 0 ? leaf.buffer().data() : blockAt(acc, o, cst[b + nb]);
        }
        const float* src = leaf.buffer().data();
        float* dst = leaves.getBuffer(n, 1).data();
        for (int u = 0; u < 8; ++u)
            for (int v = 0; v < 8; ++v) {
                const int base = u * s1 + v * s2;
                for (int i = -w; i < 8 + w; ++i) {
                    const int b = (i >> 3) + nb; // floor(i / 8): arithmetic shift
                    const float* d = blk[b];
                    line[i + w] = d ? d[base + (i & 7) * stride] : cst[b];
                }
                double sum = 0;
                for (int j = 0; j <= 2 * w; ++j) sum += line[j];
                for (int i = 0; i < 8; ++i) {
                    dst[base + i * stride] = float(sum * inv);
                    if (i < 7) sum += line[i + 2 * w + 1] - line[i];
                }
            }
        for (auto it = leaf.cbeginValueOff(); it; ++it) dst[it.pos()] = src[it.pos()];
    });
    poll.check();
    leaves.swapLeafBuffer(1);
}

/// One pass of OpenVDB's median filter: every active voxel gets the median of the (2w + 1)³
/// values around it; inactive voxels keep theirs. Per leaf, the (8 + 2w)³ values around it are
/// gathered once from the leaf and its neighbours' buffers.
void medianPass(openvdb::tree::LeafManager<TreeT>& leaves, int w, Poller& poll)
{
    const int nb = (w + 7) / 8, nbk = 2 * nb + 1, P = 8 + 2 * w, K = 2 * w + 1, mid = (K * K * K - 1) / 2;
    const TreeT& tree = leaves.tree();
    leaves.foreach([&](LeafT& leaf, size_t n) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(tree);
        std::vector<const float*> blk(nbk * nbk * nbk);
        std::vector<float> cst(nbk * nbk * nbk, 0.f), pad(std::size_t(P) * P * P), win(std::size_t(K) * K * K);
        for (int a = -nb; a <= nb; ++a)
            for (int b = -nb; b <= nb; ++b)
                for (int c = -nb; c <= nb; ++c) {
                    const int k = ((a + nb) * nbk + b + nb) * nbk + c + nb;
                    blk[k] = blockAt(acc, leaf.origin().offsetBy(8 * a, 8 * b, 8 * c), cst[k]);
                }
        for (int i = -w; i < 8 + w; ++i)
            for (int j = -w; j < 8 + w; ++j)
                for (int l = -w; l < 8 + w; ++l) {
                    const int k = (((i >> 3) + nb) * nbk + (j >> 3) + nb) * nbk + (l >> 3) + nb;
                    const float* d = blk[k];
                    pad[(std::size_t(i + w) * P + (j + w)) * P + (l + w)] =
                        d ? d[((i & 7) << 6) | ((j & 7) << 3) | (l & 7)] : cst[k];
                }
        const float* src = leaf.buffer().data();
        float* dst = leaves.getBuffer(n, 1).data();
        for (openvdb::Index p = 0; p < LeafT::SIZE; ++p) dst[p] = src[p];
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const int x = int(it.pos() >> 6), y = int((it.pos() >> 3) & 7), z = int(it.pos() & 7);
            std::size_t m = 0;
            for (int i = 0; i < K; ++i)
                for (int j = 0; j < K; ++j) {
                    const float* row = &pad[(std::size_t(x + i) * P + (y + j)) * P + z];
                    for (int l = 0; l < K; ++l) win[m++] = row[l];
                }
            std::nth_element(win.begin(), win.begin() + mid, win.end());
            dst[it.pos()] = win[mid];
        }
    });
    poll.check();
    leaves.swapLeafBuffer(1);
}

/// The active voxels with |φ| < limit (world units) where the central-difference gradient's length
/// is off 1 by more than `tol`: where the filtered field is not (yet) a signed distance.
std::unique_ptr<openvdb::MaskTree> badGradient(const openvdb::FloatGrid& g, double limit, double tol, Poller& poll)
{
    auto mask = std::make_unique<openvdb::MaskTree>(g.tree(), false, openvdb::TopologyCopy());
    const double inv2h = 0.5 / g.voxelSize()[0];
    // The grid is only read: a LeafManager of its const tree.
    openvdb::tree::LeafManager<TreeT> leaves(const_cast<TreeT&>(g.tree()));
    const LeafStencil st(leaves);
    leaves.foreach([&](const LeafT& leaf, size_t n) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(g.tree());
        openvdb::MaskTree::LeafNodeType* ml = mask->probeLeaf(leaf.origin());
        if (!ml) return;
        const float* d = st.data(n);
        const Coord o = leaf.origin();
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const int pos = int(it.pos());
            if (std::abs(d[pos]) < limit &&
                std::abs(st.gradient2h(n, pos >> 6, (pos >> 3) & 7, pos & 7, o, acc) * inv2h - 1) > tol)
                continue;
            ml->setValueOff(pos);
        }
    });
    poll.check();
    openvdb::tools::pruneInactive(*mask);
    return mask;
}

/// OpenVDB's LevelSetFilter (its tracker renormalizes after every pass), then every band voxel
/// projected onto the filtered zero set: mean curvature and Laplacian flow.
openvdb::FloatGrid::Ptr flowLevelSet(const openvdb::FloatGrid& grid, SmoothFilter filter, int iterations,
                                     const LevelSetOpSettings& s)
{
    openvdb::FloatGrid::Ptr g = grid.deepCopy();
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    {
        openvdb::tools::LevelSetFilter<openvdb::FloatGrid> f(*g);
        for (int i = 0; i < iterations; ++i) {
            if (s.interrupted && s.interrupted()) throw Interrupted();
            if (filter == SmoothFilter::MeanCurvature) f.meanCurvature();
            else f.laplacian();
        }
    }
    requireSurface(*g, "the smoothing leaves no surface in the grid");
    LevelSetOpSettings renorm = s;
    renorm.exactInput = false;
    renorm.inputField = nullptr;
    // The band only needs one voxel beyond the result's: every voxel is projected onto the zero
    // set from where it is, and only the first step reads the interpolant that far out; the
    // extension makes the band whole where the filter's band edge falls short of the result's.
    const double w = s.halfWidth * g->voxelSize()[0] + g->voxelSize()[0];
    openvdb::FloatGrid::Ptr wide = extendBand(*g, -w, w, s.interrupted);
    return distanceToLevels(*wide, 0.0, false, renorm);
}

} // namespace

openvdb::FloatGrid::Ptr smoothLevelSet(const openvdb::FloatGrid& grid, SmoothFilter filter, int iterations, int width,
                                       const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    checkHalfWidth(s.halfWidth);
    if (iterations < 1) throw InputError("iterations must be >= 1, got " + std::to_string(iterations));
    if (width < 1) throw InputError("width must be >= 1 (voxels), got " + std::to_string(width));
    if (filter == SmoothFilter::MeanCurvature || filter == SmoothFilter::Laplacian) {
        openvdb::FloatGrid::Ptr out = flowLevelSet(grid, filter, iterations, s);
        requireSurface(*out, "the smoothing leaves no surface in the grid");
        return out;
    }
    const double vs = grid.voxelSize()[0];
    Poller poll{s.interrupted};
    // Each pass moves the band edge's clamping (the filter reads ±background beyond it) one
    // width inward: filter a band `reach` voxels wider than the result's (plus one for the
    // gradient check's stencil), grown by upwind distances, so that the result's band only ever
    // reads distances.
    const int boxes = filter == SmoothFilter::Gaussian ? 4 : 1; // OpenVDB's Gaussian: 4 box filters
    const double reach = double(iterations) * boxes * width;
    const double hwWork = s.halfWidth + reach + 1, hwIn = double(grid.background()) / vs;
    const float bgWork = bandBackground(vs, hwWork);
    openvdb::FloatGrid::Ptr g = grid.deepCopy();
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    if (hwIn >= hwWork) trimToBand(*g, bgWork);
    // Face-neighbour layers grow the distance by at least 1/√3 voxel each.
    else growBandUpwind(*g, int(std::ceil((hwWork - hwIn) * std::sqrt(3.0))) + 1, bgWork, poll);
    {
        openvdb::tree::LeafManager<TreeT> leaves(g->tree(), 1);
        for (int i = 0; i < iterations; ++i) {
            if (filter == SmoothFilter::Median) medianPass(leaves, width, poll);
            else
                for (int b = 0; b < boxes; ++b)
                    for (int axis = 0; axis < 3; ++axis) boxPass(leaves, axis, width, poll);
        }
        // A box-filtered distance is a distance again up to a smooth scale (the filter lowers
        // |∇φ| by about its variance times the curvature: 0.2 % for gaussian:2 on a sphere of 50
        // voxels, which the 1 % test below lets through): φ/|∇φ| near the surface, where that
        // scale varies slowly. Farther out the upwind-grown values the filter read make it vary
        // from voxel to voxel, and φ/|∇φ| would amplify that (by φ·∇|∇φ|): measured on the r = 0.5
        // sphere at 1/100, out to 2.5 voxels for gaussian:2 (its error 0.0023 → 0.0007, vdb_tool's
        // 0.0010), 1.5 voxels for mean:2 (2.5 made 10 k voxels fail the test below; 1.5: none
        // more than without it). Not for the median, whose output is not a smooth rescaling
        // (φ/|∇φ| doubled its error there).
        if (filter != SmoothFilter::Median) {
            const double out = filter == SmoothFilter::Gaussian ? 0.5 : 1.5;
            renormalizeByGradient(leaves, vs, bandBackground(vs, s.halfWidth) - out * vs, 0.05, poll);
        }
    }
    requireSurface(*g, "the smoothing leaves no surface in the grid");
    // Then project only where needed: voxels whose |∇φ| is still off 1 by more than half the 2 %
    // a level set allows are projected onto the filtered zero set (for the r = 0.5 sphere at
    // 1/100: 700 voxels of the 380 k in the widened band for mean:2, 19 k of 770 k for gaussian:2).
    const double bgOut = bandBackground(vs, s.halfWidth);
    // A projected voxel changes the central differences of its neighbours: the mask is widened by
    // one voxel (26 neighbours), and the check repeated (inside the trimmed band) until it passes.
    std::unique_ptr<openvdb::MaskTree> bad = badGradient(*g, bgOut, 0.01, poll);
    openvdb::FloatGrid::Ptr out = g;
    LevelSetOpSettings renorm = s;
    renorm.exactInput = false;
    renorm.inputField = nullptr;
    for (int round = 0; round < 4 && !bad->empty(); ++round) {
        openvdb::tools::dilateActiveValues(*bad, 1, openvdb::tools::NN_FACE_EDGE_VERTEX, openvdb::tools::IGNORE_TILES);
        out = distanceToLevels(*out, 0.0, false, renorm, bad.get());
        bad = badGradient(*out, bgOut - 1.5 * vs, 0.01, poll);
    }
    if (out == g) trimToBand(*out, float(bgOut));
    requireSurface(*out, "the smoothing leaves no surface in the grid");
    return out;
}

openvdb::FloatGrid::Ptr applyLevelSetOp(const openvdb::FloatGrid& grid, const LevelSetOp& op,
                                        const LevelSetOpSettings& s)
{
    op.validate();
    switch (op.kind) {
    case LevelSetOp::Kind::Offset: return offsetLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Shell: return shellLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Open: return openLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Close: return closeLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Smooth: return smoothLevelSet(grid, op.filter, op.iterations, op.width, s);
    }
    return grid.deepCopy();
}

} // namespace lskit

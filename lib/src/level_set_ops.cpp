// SPDX-License-Identifier: Apache-2.0
#include "lskit/level_set_ops.h"
#include "lskit/edit_distance.h"

#include "lskit/rasterize.h"
#include "lskit/redistance.h"
#include "median27.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/LevelSetFilter.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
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

    double value(const glm::dvec3& world, glm::dvec3& grad) { return eval<false>(world, grad, nullptr); }
    /// The value, gradient and Hessian (xx, yy, zz, xy, xz, yz; world units) of the interpolant.
    /// The Hessian is piecewise (the interpolant is C¹: it jumps across voxel faces).
    double valueHessian(const glm::dvec3& world, glm::dvec3& grad, double hess[6]) { return eval<true>(world, grad, hess); }
    double voxelSize() const { return mVs; }

private:
    template <bool kHess> double eval(const glm::dvec3& world, glm::dvec3& grad, double* hess)
    {
        int i0[3];
        double w[3][4], dw[3][4], ddw[3][4];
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
            if (kHess) {
                ddw[a][0] = 0.5 * (-6 * t + 4);
                ddw[a][1] = 0.5 * (18 * t - 10);
                ddw[a][2] = 0.5 * (-18 * t + 8);
                ddw[a][3] = 0.5 * (6 * t - 2);
            }
        }
        // The 4×4×4 taps lie in at most 2×2×2 leaves: look each up once (s[a] taps along axis a
        // are in the first leaf), then read the buffers directly; a missing leaf is a tile or the
        // background, read through the accessor.
        int s[3];
        for (int a = 0; a < 3; ++a) s[a] = 8 - (i0[a] & 7);
        // Successive evaluations (a projection's steps, the feet of neighbouring voxels) mostly
        // have their first tap in the same leaf: the 2×2×2 leaves from that one are looked up
        // again only when it changes.
        const Coord o0(i0[0] & ~7, i0[1] & ~7, i0[2] & ~7);
        if (o0 != mO0) {
            mO0 = o0;
            for (int a = 0; a < 2; ++a)
                for (int b = 0; b < 2; ++b)
                    for (int c = 0; c < 2; ++c) {
                        const TreeT::LeafNodeType* leaf = mAcc.probeConstLeaf(o0.offsetBy(8 * a, 8 * b, 8 * c));
                        mLeafData[a][b][c] = leaf ? leaf->buffer().data() : nullptr;
                    }
        }
        const float* const(&leafData)[2][2][2] = mLeafData;
        double v = 0, gx = 0, gy = 0, gz = 0, hxx = 0, hyy = 0, hzz = 0, hxy = 0, hxz = 0, hyz = 0;
        for (int i = 0; i < 4; ++i) {
            const int x = i0[0] + i, lx = (x & 7) << 6, a = i >= s[0];
            double vi = 0, gyi = 0, gzi = 0, hyyi = 0, hyzi = 0, hzzi = 0;
            for (int j = 0; j < 4; ++j) {
                const int y = i0[1] + j, lxy = lx | ((y & 7) << 3), b = j >= s[1];
                double row[4];
                for (int k = 0; k < 4; ++k) {
                    const int z = i0[2] + k;
                    const float* d = leafData[a][b][k >= s[2]];
                    row[k] = d ? d[lxy | (z & 7)] : mAcc.getValue(Coord(x, y, z));
                }
                double vj = 0, gzj = 0, hzzj = 0;
                for (int k = 0; k < 4; ++k) {
                    vj += w[2][k] * row[k];
                    gzj += dw[2][k] * row[k];
                    if (kHess) hzzj += ddw[2][k] * row[k];
                }
                vi += w[1][j] * vj;
                gyi += dw[1][j] * vj;
                gzi += w[1][j] * gzj;
                if (kHess) {
                    hyyi += ddw[1][j] * vj;
                    hyzi += dw[1][j] * gzj;
                    hzzi += w[1][j] * hzzj;
                }
            }
            v += w[0][i] * vi;
            gx += dw[0][i] * vi;
            gy += w[0][i] * gyi;
            gz += w[0][i] * gzi;
            if (kHess) {
                hxx += ddw[0][i] * vi;
                hyy += w[0][i] * hyyi;
                hzz += w[0][i] * hzzi;
                hxy += dw[0][i] * gyi;
                hxz += dw[0][i] * gzi;
                hyz += w[0][i] * hyzi;
            }
        }
        grad = glm::dvec3(gx, gy, gz) * mInv;
        if (kHess) {
            const double i2 = mInv * mInv;
            hess[0] = hxx * i2;
            hess[1] = hyy * i2;
            hess[2] = hzz * i2;
            hess[3] = hxy * i2;
            hess[4] = hxz * i2;
            hess[5] = hyz * i2;
        }
        return v;
    }

    openvdb::tree::ValueAccessor<const TreeT> mAcc;
    double mVs, mInv;
    Coord mO0{std::numeric_limits<int>::min()}; // the leaf of the first tap of the last evaluation
    const float* mLeafData[2][2][2] = {};        // and its 2×2×2 leaves' buffers (null: none)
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
        const int64_t c = denseCell(origin);
        if (c >= 0) return mDense[size_t(c)];
        const auto it = mId.find(key(origin));
        return it == mId.end() ? -1 : it->second;
    }
    /// Leaves with origins in the leaf cells of the voxels [lo, hi] are then numbered in a dense
    /// array (a lookup without hashing); only while the registry is empty.
    void setDenseBox(const Coord& lo, const Coord& hi)
    {
        mLo = Coord(lo.x() >> 3, lo.y() >> 3, lo.z() >> 3);
        for (int a = 0; a < 3; ++a) mDim[a] = std::max(0, (hi[a] >> 3) - mLo[a] + 1);
        mDense.assign(size_t(mDim[0]) * mDim[1] * mDim[2], -1);
    }
    /// The number of leaf cells of the dense box (0: none set).
    size_t denseCells() const { return mDense.size(); }
    /// The index of the leaf cell at origin `o` in the dense box, or −1 outside it.
    int64_t denseCell(const Coord& o) const
    {
        const int x = (o.x() >> 3) - mLo.x(), y = (o.y() >> 3) - mLo.y(), z = (o.z() >> 3) - mLo.z();
        if (unsigned(x) >= unsigned(mDim[0]) || unsigned(y) >= unsigned(mDim[1]) || unsigned(z) >= unsigned(mDim[2])) return -1;
        return (int64_t(x) * mDim[1] + y) * mDim[2] + z;
    }
    /// The origin of the dense box's leaf cell k (< denseCells()).
    Coord denseOrigin(size_t k) const
    {
        const int z = int(k % size_t(mDim[2])), y = int((k / size_t(mDim[2])) % size_t(mDim[1])),
                  x = int(k / (size_t(mDim[2]) * size_t(mDim[1])));
        return Coord((x + mLo.x()) * 8, (y + mLo.y()) * 8, (z + mLo.z()) * 8);
    }
    /// The number of the leaf at `origin`, added (with its neighbour links) when new.
    int32_t add(const Coord& origin)
    {
        const int64_t c = denseCell(origin);
        if (c >= 0 && mDense[size_t(c)] >= 0) return mDense[size_t(c)];
        int32_t n;
        if (c >= 0) {
            n = mDense[size_t(c)] = int32_t(mOrigin.size());
        } else {
            const auto [it, fresh] = mId.emplace(key(origin), int32_t(mOrigin.size()));
            if (!fresh) return it->second;
            n = it->second;
        }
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
    /// The number of leaf n's neighbour k of the 27 ((a + 1)·9 + (b + 1)·3 + c + 1 for the leaf
    /// offset by 8·(a, b, c)), or −1.
    int32_t neighbour(int32_t n, int k) const { return mNb[n][k]; }
    const Coord& origin(int32_t n) const { return mOrigin[n]; }
    /// The voxel at local (x, y, z) of leaf n (each in [−8, 16)) as leaf number · 512 + offset, or −1.
    int64_t at(int32_t n, int x, int y, int z) const
    {
        return neighbourVoxel(mNb[n], x, y, z);
    }

private:
    Coord mLo;
    int mDim[3] = {0, 0, 0};
    std::vector<int32_t> mDense;
    static uint64_t key(const Coord& o)
    {
        return (uint64_t(uint32_t(o.x() >> 3) & 0x1fffff) << 42) | (uint64_t(uint32_t(o.y() >> 3) & 0x1fffff) << 21) |
               uint64_t(uint32_t(o.z() >> 3) & 0x1fffff);
    }
    std::unordered_map<uint64_t, int32_t> mId;
    std::vector<Coord> mOrigin;
    std::vector<std::array<int32_t, 27>> mNb;
};

/// The 512 voxels of a leaf as bits: word x holds bit (y << 3) | z, so bit `pos` of the leaf's
/// offset (x << 6 | y << 3 | z) is bit pos & 63 of word pos >> 6 (the layout of OpenVDB's NodeMask<3>).
struct LeafBits {
    uint64_t w[8] = {};
    bool any() const
    {
        uint64_t o = 0;
        for (uint64_t v : w) o |= v;
        return o != 0;
    }
    bool test(int pos) const { return (w[pos >> 6] >> (pos & 63)) & 1u; }
};

constexpr uint64_t kZ0 = 0x0101010101010101ull; // the voxels with z = 0 of a word
constexpr uint64_t kZ7 = 0x8080808080808080ull; // z = 7
constexpr uint64_t kY0 = 0x00000000000000ffull; // y = 0
constexpr uint64_t kY7 = 0xff00000000000000ull; // y = 7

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

/// A point of the input's surface {φ̃ = 0} (world units) with its unit outward normal and the
/// Hessian of φ̃ divided by |∇φ̃| there (xx, yy, zz, xy, xz, yz; 1/world units): the surface's
/// normal curvature in a tangent direction τ̂ is τ̂ᵀHτ̂ (positive where it is convex).
struct SurfaceSeed {
    glm::dvec3 foot, normal;
    double hess[6];
    double convex, concave; // max(κ1, 0) and max(−κ2, 0) of the principal curvatures κ1 ≥ κ2
};

inline double quadForm(const double h[6], const glm::dvec3& a)
{
    return h[0] * a.x * a.x + h[1] * a.y * a.y + h[2] * a.z * a.z + 2 * (h[3] * a.x * a.y + h[4] * a.x * a.z + h[5] * a.y * a.z);
}

/// The signed distance (along the seed's normal: > 0 outside) from x to the surface as the seed's
/// osculating circle in the plane through the seed's normal and x models it: exact for a plane
/// and a sphere, second order in the tangential offset elsewhere (for an offset within a voxel of
/// x's own foot, a few 1e-4 voxel on a cylinder of 50 voxels). NaN where x lies beyond the circle's
/// centre (the seed cannot be x's nearest there). `dir`: the unit gradient of that distance at x.
inline double modelDistance(const SurfaceSeed& s, const glm::dvec3& x, glm::dvec3* dir = nullptr)
{
    const glm::dvec3 r = x - s.foot;
    const double h = glm::dot(r, s.normal);
    const glm::dvec3 tau = r - h * s.normal;
    const double s2 = glm::dot(tau, tau);
    const double q = s2 > 0 ? quadForm(s.hess, tau) : 0.0; // s2·k
    const double k = s2 > 0 ? q / s2 : 0.0;
    const double a = 1 + k * h;
    if (!(a > 0.05)) return std::numeric_limits<double>::quiet_NaN();
    if (dir) *dir = glm::normalize(a * s.normal + k * tau);
    // |x − c| − ρ for the circle of radius ρ = 1/k, written so that k → 0 is the plane's h:
    // h + s2·k / (a + √(a² + s2·k²)) (one division and one root; s2·k² = q·k).
    return h + q / (a + std::sqrt(a * a + q * k));
}

/// Whether v is among the first n entries of a (the few candidate seeds of a voxel).
inline bool containsSeed(const int32_t* a, int n, int32_t v)
{
    for (int i = 0; i < n; ++i)
        if (a[i] == v) return true;
    return false;
}

/// The input's surface as seeds (feet of the voxels next to it), the nearest of them along the
/// rays for every voxel the rays reach (paint) and, where asked, the distances over a range of
/// levels (dist): see scatterPaint() and scatterDistances().
struct ScatterModel {
    std::vector<SurfaceSeed> seeds;
    LeafRegistry reg;
    /// Per leaf of reg, per voxel: (|x − foot| as float bits) << 32 | seed number, the smallest
    /// over the rays that reach the voxel (kNone: none).
    static constexpr uint64_t kNone = ~uint64_t(0);
    std::vector<std::unique_ptr<std::atomic<uint64_t>[]>> paint;
    /// Per leaf of reg, per voxel: the signed distance in the range asked for (the input's own in
    /// its band; NaN: none).
    std::vector<std::unique_ptr<float[]>> dist;
    /// Set where the model is not to be trusted: a seed's curvature times the
    /// rays' reach is above 0.5 (near a focal point, or a crease the interpolant rounds), or a
    /// voxel in the range has no seed whose model holds there.
    std::atomic<bool> failed{false};
    /// The distance from the surface (world units) where the rays start when the range lies on
    /// one side (its band's values are exact nearer than that), 0 when they cross the surface.
    double rayStart = 0;
    const openvdb::math::Transform* xf = nullptr;
    /// Where the grid's map is an axis-aligned uniform scale and a translation (as the level sets
    /// lskit writes and reads), world to index as index = (world − t)·inverseScale, the map's own
    /// arithmetic without its virtual call; else through xf.
    bool scaleTranslate = false;
    glm::dvec3 translation{0.0};
    double inverseScale = 1;
    glm::dvec3 worldToIndex(const glm::dvec3& w) const
    {
        if (scaleTranslate) return (w - translation) * inverseScale;
        const openvdb::Vec3d i = xf->worldToIndex(openvdb::Vec3d(w.x, w.y, w.z));
        return glm::dvec3(i.x(), i.y(), i.z());
    }
    /// The paint of the voxel at local (x, y, z) ∈ [−8, 16)³ of leaf n (kNone: none, or no leaf).
    uint64_t paintAt(int32_t n, int x, int y, int z) const
    {
        if (((x | y | z) & ~7) == 0) return paint[n][(x << 6) | (y << 3) | z].load(std::memory_order_relaxed);
        const int64_t q = reg.at(n, x, y, z);
        return q < 0 ? kNone : paint[q >> 9][q & 511].load(std::memory_order_relaxed);
    }
    /// The seed the rays leave at the voxel at local (x, y, z) ∈ [−8, 16)³ of leaf n, or −1.
    int32_t paintSeedAt(int32_t n, int x, int y, int z) const
    {
        const uint64_t v = paintAt(n, x, y, z);
        return v == kNone ? -1 : int32_t(v & 0xffffffffu);
    }
};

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
    // The voxels whose projection failed (the interpolant's gradient vanishes there or nearly, as
    // near the axis on the plane of symmetry between two spheres), per leaf: given a distance
    // from their neighbours' feet below (φ − c is only a lower bound there).
    std::vector<std::vector<openvdb::Index>> leafFailed(leaves.leafCount());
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
                    leafFailed[n].push_back(it.pos());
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
    // The voxels not projected from themselves: projected from the nearest of the feet of the
    // nearest ring of neighbours (1 to 3 voxels away) that has any (each foot is on the level, so
    // its distance is an upper bound; projecting from it finds the locally nearest point). Reads
    // the feet and the input, writes only these voxels' own values (disjoint from the pass
    // above): the same result in any order. Where no foot is within 3 voxels φ − c is kept (none
    // known: the projection fails where the gradient is small, Newton's first step overshooting,
    // a few voxels around the points where it vanishes).
    if (!feet.empty()) {
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t n) {
            if (leafFailed[n].empty() || poll()) return;
            Interpolant f(grid.tree(), vs);
            openvdb::tree::ValueAccessor<const VecTreeT> facc(feet);
            openvdb::tree::ValueAccessor<const TreeT> inAcc(grid.tree());
            float* data = leaf.buffer().data();
            for (const openvdb::Index pos : leafFailed[n]) {
                const Coord ijk = leaf.offsetToGlobalCoord(pos);
                const double v = inAcc.getValue(ijk);
                const double c = shell ? std::copysign(level, v) : level;
                const glm::dvec3 p = worldOf(xf, ijk);
                double best = std::numeric_limits<double>::infinity();
                glm::dvec3 nearest(0.0);
                for (int ring = 1; ring <= 3 && !std::isfinite(best); ++ring)
                    for (int dx = -ring; dx <= ring; ++dx)
                        for (int dy = -ring; dy <= ring; ++dy)
                            for (int dz = -ring; dz <= ring; ++dz) {
                                if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != ring) continue;
                                openvdb::Vec3f off;
                                if (!facc.probeValue(ijk.offsetBy(dx, dy, dz), off)) continue;
                                const glm::dvec3 foot = p + glm::dvec3(dx * vs + off.x(), dy * vs + off.y(), dz * vs + off.z());
                                const double d = glm::length(foot - p);
                                if (d < best) {
                                    best = d;
                                    nearest = foot;
                                }
                            }
                if (!std::isfinite(best)) continue;
                glm::dvec3 x;
                if (projectToLevel(f, p, c, nearest, x)) best = std::min(best, glm::length(p - x));
                data[pos] = float(std::copysign(best, double(data[pos])));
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

openvdb::FloatGrid::Ptr extendBandExact(const openvdb::FloatGrid& grid, double lo, double hi, double exactLo,
                                        double exactHi, const std::function<bool()>& interrupted);
void scatterPaint(const openvdb::FloatGrid& grid, double lo, double hi, ScatterModel& model,
                  const std::function<bool()>& interrupted);
void scatterDistances(const openvdb::FloatGrid& grid, double lo, double hi, double exactLo, double exactHi,
                      double keepLo, double keepHi, ScatterModel& model, const std::function<bool()>& interrupted);
bool ballClear(const openvdb::FloatGrid& grid, const ScatterModel& model, double r, int side, bool modelsAgree,
               const std::function<bool()>& interrupted);
openvdb::FloatGrid::Ptr offsetByScatter(const openvdb::FloatGrid& grid, double d, double wBelow, double wAbove,
                                        const LevelSetOpSettings& s);

/// The input extended to cover the levels [lo, hi] widened by the result's band plus the
/// interpolant's reach (3 voxels) on the sides where voxels are projected; `exactAbove`
/// (`exactBelow`): beyond hi (below lo) values are taken as they are, the result's band suffices.
/// The result's band is settings.halfWidth voxels on both sides, or wBelow / wAbove voxels below
/// lo / above hi when given (≥ 0).
openvdb::FloatGrid::Ptr covered(const openvdb::FloatGrid& grid, double lo, double hi, const LevelSetOpSettings& s,
                                bool exactBelow = false, bool exactAbove = false, double wBelow = -1, double wAbove = -1)
{
    const double vs = grid.voxelSize()[0], reach = 3.5 * vs;
    const double wLo = (wBelow < 0 ? s.halfWidth : wBelow) * vs, wHi = (wAbove < 0 ? s.halfWidth : wAbove) * vs;
    const bool exact = s.exactInput;
    const double below = lo - wLo - (exact && exactBelow ? vs : reach), above = hi + wHi + (exact && exactAbove ? vs : reach);
    // Exact distances are needed where the result takes them as they are (its own values) and
    // within the interpolant's reach of the levels (the taps around a point on a level). Beyond
    // that, on a side where an exact input's voxels are tested by the ray (lowerBoundAttainedOnGrid)
    // or projected, the extension's voxels are only taps of the interpolant's gradient at the
    // result's voxels (a direction: a carried foot's distance, a few hundredths of a voxel over
    // the exact one, is good enough) and need not be refined.
    // On an exact side the result's values reach w beyond the level (the extension one voxel more,
    // so that the band's edge is whole).
    const double exactLo = !exact ? below : exactBelow ? lo - wLo : lo - std::max(wLo, reach);
    const double exactHi = !exact ? above : exactAbove ? hi + wHi : hi + std::max(wHi, reach);
    return extendBandExact(grid, below, above, exactLo, exactHi, s.interrupted);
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

namespace {

/// The per-voxel state of extendBand for one registered leaf: each voxel's foot (offset from the
/// voxel, world units) and the layer it was reached in.
struct ExtLeaf {
    openvdb::Vec3f foot[512];
    uint16_t layer[512];
};

/// The 26-neighbour dilation of the bits `f` of every registered leaf, by axis (z, then y, then
/// x: the cube is the product of three segments), each pass reading the leaf's neighbours across
/// that axis's faces. Every leaf that can receive a bit must be registered.
void dilate26(const LeafRegistry& reg, const std::vector<LeafBits>& f, std::vector<LeafBits>& out)
{
    const size_t n = f.size();
    std::vector<LeafBits> a(n), b(n);
    auto forLeaves = [n](auto&& fn) {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, n), [&](const tbb::blocked_range<size_t>& r) {
            for (size_t i = r.begin(); i < r.end(); ++i) fn(int32_t(i));
        });
    };
    forLeaves([&](int32_t i) {
        const int32_t zm = reg.neighbour(i, 12), zp = reg.neighbour(i, 14);
        for (int x = 0; x < 8; ++x) {
            const uint64_t v = f[i].w[x];
            uint64_t r = v | ((v << 1) & ~kZ0) | ((v >> 1) & ~kZ7);
            if (zm >= 0) r |= (f[zm].w[x] & kZ7) >> 7;
            if (zp >= 0) r |= (f[zp].w[x] & kZ0) << 7;
            a[i].w[x] = r;
        }
    });
    forLeaves([&](int32_t i) {
        const int32_t ym = reg.neighbour(i, 10), yp = reg.neighbour(i, 16);
        for (int x = 0; x < 8; ++x) {
            const uint64_t v = a[i].w[x];
            uint64_t r = v | (v << 8) | (v >> 8);
            if (ym >= 0) r |= a[ym].w[x] >> 56;
            if (yp >= 0) r |= a[yp].w[x] << 56;
            b[i].w[x] = r;
        }
    });
    out.resize(n);
    forLeaves([&](int32_t i) {
        const int32_t xm = reg.neighbour(i, 4), xp = reg.neighbour(i, 22);
        for (int x = 0; x < 8; ++x) {
            uint64_t r = b[i].w[x];
            if (x > 0) r |= b[i].w[x - 1];
            else if (xm >= 0) r |= b[xm].w[7];
            if (x < 7) r |= b[i].w[x + 1];
            else if (xp >= 0) r |= b[xp].w[0];
            out[i].w[x] = r;
        }
    });
}

/// Whether the 26-neighbour dilation of `m` reaches the neighbour leaf offset by (a, b, c) ∈ {−1, 0, 1}³.
bool reachesNeighbour(const LeafBits& m, int a, int b, int c)
{
    const uint64_t ym = b > 0 ? kY7 : b < 0 ? kY0 : ~uint64_t(0), zm = c > 0 ? kZ7 : c < 0 ? kZ0 : ~uint64_t(0);
    for (int x = 0; x < 8; ++x) {
        if ((a > 0 && x != 7) || (a < 0 && x != 0)) continue;
        if (m.w[x] & ym & zm) return true;
    }
    return false;
}

/// extendBand() with exact distances only where asked: every voxel with distance in [lo, hi] is
/// made active, and those in [exactLo, exactHi] (within [lo, hi]) get the distance to their foot
/// refined on φ̃'s zero set; the others keep the distance to the foot carried from a neighbour
/// (an upper bound, off by a few hundredths of a voxel), which the operations read only through
/// the interpolant's gradient direction (see covered()).
openvdb::FloatGrid::Ptr extendBandExact(const openvdb::FloatGrid& grid, double lo, double hi, double exactLo,
                                        double exactHi, const std::function<bool()>& interrupted)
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
    // grows, are numbered by `reg`; per leaf number: the feet and layers (ExtLeaf) and, as 512-bit
    // masks, the voxels known (accepted in a layer before), the frontier (the last layer's) and
    // the waiting ones (reached with an estimate beyond the layer's limit).
    openvdb::FloatGrid::Ptr out = grid.deepCopy();
    openvdb::tools::changeLevelSetBackground(out->tree(), bgNew);
    LeafRegistry reg;
    std::vector<LeafT*> outLeaf;
    std::vector<std::unique_ptr<ExtLeaf>> ext;
    std::vector<LeafBits> known, frontier, waiting;
    constexpr uint16_t kFar = 65535; // not (yet) reached (a layer is a voxel: offsets up to 65 k voxels)
    auto addLeaf = [&](const Coord& origin, LeafT* leaf) {
        reg.add(origin);
        outLeaf.push_back(leaf);
        ext.emplace_back(new ExtLeaf);
        std::fill(ext.back()->layer, ext.back()->layer + 512, kFar);
        known.emplace_back();
        frontier.emplace_back();
        waiting.emplace_back();
    };
    for (auto it = out->tree().beginLeaf(); it; ++it) addLeaf(it->origin(), &*it);
    auto footAt = [&](int64_t q) -> openvdb::Vec3f& { return ext[q >> 9]->foot[q & 511]; };
    auto layerAt = [&](int64_t q) { return ext[q >> 9]->layer[q & 511]; };

    // Seed foot points of the known voxels well inside the band: one Newton step onto φ̃ = 0.
    {
        openvdb::tree::LeafManager<const TreeT> leaves(grid.tree());
        leaves.foreach([&](const LeafT& leaf, size_t) {
            if (poll()) return;
            Interpolant f(grid.tree(), vs);
            const int32_t n = reg.find(leaf.origin());
            ExtLeaf& e = *ext[n];
            const float* d = leaf.buffer().data();
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const double v = d[it.pos()];
                if (!(std::abs(v) < seedDepth)) continue;
                const glm::dvec3 p = worldOf(xf, it.getCoord());
                glm::dvec3 g;
                const double fv = f.value(p, g);
                const double g2 = glm::dot(g, g);
                const glm::dvec3 off = g2 > 1e-4 ? -(fv / g2) * g : glm::dvec3(0.0);
                e.foot[it.pos()] = openvdb::Vec3f(float(off.x), float(off.y), float(off.z));
                e.layer[it.pos()] = 0;
                known[n].w[it.pos() >> 6] |= uint64_t(1) << (it.pos() & 63);
            }
        });
        poll.check();
    }
    frontier = known;
    {
        bool any = false;
        for (const LeafBits& k : known) any = any || k.any();
        if (!any) throw EmptyResult("the level set has no surface to extend the band from");
    }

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
    // dropped. The masks are dilated on their words (dilate26); the leaves they reach are
    // registered first (serially: few per layer).
    std::vector<LeafBits> next;
    for (int layer = 1; layer <= layers && layer < kFar; ++layer) {
        const double limit = seedDepth + layer * vs;
        const size_t before = reg.size();
        for (size_t n = 0; n < before; ++n) {
            if (!frontier[n].any()) continue;
            for (int a = -1; a <= 1; ++a)
                for (int b = -1; b <= 1; ++b)
                    for (int c = -1; c <= 1; ++c) {
                        const int k = (a + 1) * 9 + (b + 1) * 3 + c + 1;
                        if (k == 13 || reg.neighbour(int32_t(n), k) >= 0 || !reachesNeighbour(frontier[n], a, b, c)) continue;
                        addLeaf(reg.origin(int32_t(n)).offsetBy(8 * a, 8 * b, 8 * c), nullptr);
                    }
        }
        dilate26(reg, frontier, next);
        std::atomic<bool> anyNext{false};
        std::vector<LeafBits> accepted(reg.size()), wait(reg.size());
        tbb::parallel_for(tbb::blocked_range<size_t>(0, reg.size()), [&](const tbb::blocked_range<size_t>& r) {
            openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
            Interpolant f(grid.tree(), vs);
            for (size_t nn = r.begin(); nn < r.end(); ++nn) {
                const int32_t n = int32_t(nn);
                LeafBits cand;
                bool any = false;
                for (int x = 0; x < 8; ++x) {
                    cand.w[x] = (next[n].w[x] | waiting[n].w[x]) & ~known[n].w[x];
                    any = any || cand.w[x];
                }
                if (!any || poll()) continue;
                anyNext = true;
                const Coord origin = reg.origin(n);
                const LeafT* inLeaf = acc.probeConstLeaf(origin);
                ExtLeaf& e = *ext[n];
                for (int wx = 0; wx < 8; ++wx)
                    for (uint64_t bits = cand.w[wx]; bits; bits &= bits - 1) {
                        const int pos = (wx << 6) | __builtin_ctzll(bits);
                        const uint64_t bit = uint64_t(1) << (pos & 63);
                        const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
                        double best = std::numeric_limits<double>::infinity();
                        openvdb::Vec3f bestOff(0.f);
                        for (int dx = -1; dx <= 1; ++dx)
                            for (int dy = -1; dy <= 1; ++dy)
                                for (int dz = -1; dz <= 1; ++dz) {
                                    if (!(dx | dy | dz)) continue;
                                    const int64_t q = reg.at(n, x + dx, y + dy, z + dz);
                                    if (q < 0 || layerAt(q) >= layer) continue;
                                    const openvdb::Vec3f& o = footAt(q);
                                    const openvdb::Vec3f rr(float(dx * vs) + o.x(), float(dy * vs) + o.y(), float(dz * vs) + o.z());
                                    const double d = rr.length();
                                    if (d < best) { best = d; bestOff = rr; }
                                }
                        if (std::isfinite(best) && best > limit) { // not yet: visited again next layer
                            wait[n].w[wx] |= bit;
                            continue;
                        }
                        const bool inBand = inLeaf ? inLeaf->isValueOn(pos) : false;
                        const Coord c = origin.offsetBy(x, y, z);
                        const float here = inLeaf ? inLeaf->getValue(pos) : acc.getValue(c);
                        const double est = (here < 0 ? -1.0 : 1.0) * best;
                        // A voxel of the input band that was not seeded (near its edge) keeps its value
                        // but carries a foot for its neighbours; others only within the range wanted.
                        if (!std::isfinite(best) || (!inBand && (est < keepLo || est > keepHi))) continue;
                        // A new voxel in the range wanted exactly (with half a voxel of margin: a
                        // carried estimate is over the exact distance by far less): its foot refined
                        // on φ̃'s zero set now, so that the next layers start from exact feet (fewer
                        // steps, nearer estimates).
                        if (!inBand && est >= exactLo - 0.5 * vs && est <= exactHi + 0.5 * vs) {
                            const glm::dvec3 p = worldOf(xf, c);
                            glm::dvec3 xx;
                            if (projectToLevel(f, p, 0.0, p + glm::dvec3(bestOff.x(), bestOff.y(), bestOff.z()), xx)) {
                                const glm::dvec3 off = xx - p;
                                bestOff = openvdb::Vec3f(float(off.x), float(off.y), float(off.z));
                            }
                        }
                        e.foot[pos] = bestOff;
                        accepted[n].w[wx] |= bit;
                    }
            }
        });
        poll.check();
        if (!anyNext) break;
        // Commit the layer: its accepted voxels are known from the next layer on.
        tbb::parallel_for(tbb::blocked_range<size_t>(0, reg.size()), [&](const tbb::blocked_range<size_t>& r) {
            for (size_t n = r.begin(); n < r.end(); ++n) {
                ExtLeaf& e = *ext[n];
                for (int x = 0; x < 8; ++x) {
                    for (uint64_t bits = accepted[n].w[x]; bits; bits &= bits - 1)
                        e.layer[(x << 6) | __builtin_ctzll(bits)] = uint16_t(layer);
                    known[n].w[x] |= accepted[n].w[x];
                }
            }
        });
        frontier = std::move(accepted);
        waiting = std::move(wait);
    }

    // Every new voxel in the range wanted takes the distance to its (refined) foot, straight into
    // the output's leaves (added for the new leaves first, serially).
    const size_t nReg = reg.size();
    std::vector<uint8_t> hasNew(nReg, 0);
    for (size_t n = 0; n < nReg; ++n)
        for (int pos = 0; pos < 512 && !hasNew[n]; ++pos) {
            const uint16_t l = ext[n]->layer[pos];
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
            const ExtLeaf& e = *ext[n];
            for (int pos = 0; pos < 512; ++pos) {
                const uint16_t l = e.layer[pos];
                if (l == kFar || l == 0 || (inLeaf && inLeaf->isValueOn(pos))) continue;
                const openvdb::Vec3f& o = e.foot[pos];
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


/// The distances to the input's surface over [lo, hi] (world units, signed) by scattering feet
/// instead of sweeping the slab from the input's band, in two steps. scatterPaint(): the voxels of
/// the input next to its surface (|φ| < 0.55 voxel) give seeds (their foot on φ̃'s zero set by
/// Newton steps, the normal and the principal curvatures there: SurfaceSeed); each seed paints the
/// voxels along its normal ray over the range wanted with (|x − foot|, seed number), the minimum
/// kept per voxel (model.paint, a 64-bit atomic minimum: the same result in any order, so
/// reproducible); where the surface curves so that the rays fan out by more than 1.6 voxels, a
/// cube around each sample. Rays start where the input's band ends (its values are exact
/// distances; model.rayStart): a voxel whose nearest surface part is nearer than the range asked
/// for is painted by that part and left out. The paint alone answers ballClear().
/// scatterDistances(): every voxel painted or next to a painted one takes the smallest
/// modelDistance() over its own and its six face neighbours' seeds (all 26 where the rays left a
/// gap; rays converge and cross on concave parts: the minimum is the nearest part). In [exactLo,
/// exactHi] a value is refined on φ̃'s zero set (projectToLevel from the best seed's foot, kept
/// when below every foot's distance) where the models of the seeds whose feet lie within 1.5
/// voxels of the best one disagree by more than 2e-3 voxel or the model exceeds the nearest foot's
/// distance (varying curvature); only values in [keepLo, keepHi] are kept. The distances stay in
/// the model (model.dist, read by offsetByScatter()), which gives up (model.failed) where it is
/// not to be trusted; the side of a voxel is the input's sign.
void scatterPaint(const openvdb::FloatGrid& grid, double lo, double hi, ScatterModel& model,
                  const std::function<bool()>& interrupted)
{
    checkLevelSetGrid(grid);
    const double vs = grid.voxelSize()[0], inv = 1.0 / vs;
    const float bgIn = grid.background();
    const openvdb::math::Transform& xf = grid.transform();
    model.xf = &xf;
    {
        // The maps whose world-to-index is (w − t)·(1/scale) (ScaleMap's and ScaleTranslateMap's
        // applyInverseMap), the scale uniform (checkLevelSetGrid).
        using namespace openvdb::math;
        const MapBase& map = *xf.baseMap();
        model.scaleTranslate = map.isType<UniformScaleTranslateMap>() || map.isType<UniformScaleMap>() ||
                               map.isType<ScaleTranslateMap>() || map.isType<ScaleMap>();
        if (model.scaleTranslate) {
            const openvdb::Mat4d m = map.getAffineMap()->getMat4();
            const openvdb::Vec3d t = m.getTranslation();
            model.translation = glm::dvec3(t.x(), t.y(), t.z());
            model.inverseScale = 1.0 / m[0][0];
        }
    }
    model.failed = false;
    Poller poll{interrupted};

    // Seeds, per input leaf (then in leaf order: reproducible).
    {
        openvdb::tree::LeafManager<const TreeT> leaves(grid.tree());
        std::vector<std::vector<SurfaceSeed>> perLeaf(leaves.leafCount());
        // Accessors per range of leaves, not per leaf (each registers with the tree).
        tbb::parallel_for(tbb::blocked_range<size_t>(0, leaves.leafCount()), [&](const tbb::blocked_range<size_t>& lr) {
          Interpolant f(grid.tree(), vs);
          openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
          for (size_t ln = lr.begin(); ln < lr.end(); ++ln) {
            if (poll()) return;
            const LeafT& leaf = leaves.leaf(ln);
            const float* d = leaf.buffer().data();
            const Coord o = leaf.origin();
            auto at = [&](int x, int y, int z) {
                return ((x | y | z) & ~7) == 0 ? d[(x << 6) | (y << 3) | z] : acc.getValue(o.offsetBy(x, y, z));
            };
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const int pos = int(it.pos());
                const double v = d[pos];
                if (!(std::abs(v) < 0.55 * vs)) continue;
                const glm::dvec3 p = worldOf(xf, it.getCoord());
                // The first Newton step by the grid's central differences (the interpolant takes
                // the grid's values at voxel centres), the second by the interpolant at the
                // point reached, which also gives the normal and the Hessian there.
                const int lx = pos >> 6, ly = (pos >> 3) & 7, lz = pos & 7;
                glm::dvec3 g(at(lx + 1, ly, lz) - at(lx - 1, ly, lz), at(lx, ly + 1, lz) - at(lx, ly - 1, lz),
                             at(lx, ly, lz + 1) - at(lx, ly, lz - 1));
                g *= 0.5 / vs;
                double g2 = glm::dot(g, g);
                if (!(g2 > 0.25)) continue;
                glm::dvec3 x = p - (v / g2) * g;
                SurfaceSeed s;
                double fv = f.valueHessian(x, g, s.hess);
                for (int k = 0; k < 4 && !(std::abs(fv) < 1e-2 * vs); ++k) { // far from linear: more steps
                    g2 = glm::dot(g, g);
                    if (!(g2 > 1e-4)) break;
                    x -= (fv / g2) * g;
                    fv = f.valueHessian(x, g, s.hess);
                }
                if (!(std::abs(fv) < 1e-2 * vs) || glm::dot(x - p, x - p) > 2.25 * vs * vs) continue;
                const double gl = glm::length(g);
                if (!(gl > 0.5)) continue;
                // One more Newton step without evaluating again: off the zero set by O(fv²).
                s.foot = x - (fv / (gl * gl)) * g;
                s.normal = g / gl;
                for (int a = 0; a < 6; ++a) s.hess[a] /= gl;
                // The principal curvatures κ1 ≥ κ2: the eigenvalues of the tangential block of
                // H/|∇φ̃| (PHP, P = I − nnᵀ: its third eigenvalue, along n, is 0), from its trace
                // and Frobenius norm.
                const glm::dmat3 H(s.hess[0], s.hess[3], s.hess[4], s.hess[3], s.hess[1], s.hess[5], s.hess[4],
                                   s.hess[5], s.hess[2]);
                const glm::dmat3 P = glm::dmat3(1.0) - glm::outerProduct(s.normal, s.normal);
                const glm::dmat3 K = P * H * P;
                double tr = 0, fro = 0;
                for (int a = 0; a < 3; ++a) {
                    tr += K[a][a];
                    for (int b = 0; b < 3; ++b) fro += K[a][b] * K[a][b];
                }
                const double disc = std::sqrt(std::max(0.0, 2 * fro - tr * tr));
                s.convex = std::max(0.0, 0.5 * (tr + disc));   // rays outward fan out by 1 + t·κ1
                s.concave = std::max(0.0, -0.5 * (tr - disc)); // rays inward by 1 + t·(−κ2)
                perLeaf[ln].push_back(s);
            }
          }
        });
        poll.check();
        size_t total = 0;
        for (const auto& v : perLeaf) total += v.size();
        model.seeds.reserve(total);
        for (auto& v : perLeaf) model.seeds.insert(model.seeds.end(), v.begin(), v.end());
    }
    if (model.seeds.empty()) throw EmptyResult("the level set has no surface to extend the band from");
    const size_t nSeeds = model.seeds.size();
    if (nSeeds >= size_t(std::numeric_limits<int32_t>::max())) throw InputError("the level set's surface is too large");

    // The range of the rays (voxels along the normal): [lo, hi] and, on a side beyond the input's
    // band, from where its band ends (its values are exact there), half a voxel more either way.
    const double edge = std::max(0.0, double(bgIn) - 1.5 * vs);
    double tlo = lo * inv - 0.5, thi = hi * inv + 0.5;
    if (lo > 0) tlo = std::min(lo, edge) * inv;
    if (hi < 0) thi = std::max(hi, -edge) * inv;
    model.rayStart = tlo > 0 ? tlo * vs : thi < 0 ? -thi * vs : 0.0;
    // Samples 0.6 voxel apart: the nearest voxel of each leaves few gaps along a ray (the face
    // neighbours fill them below).
    const int nSteps = std::max(1, int(std::ceil((thi - tlo) / 0.6)));
    {
        const double reach = std::max(std::abs(tlo), std::abs(thi)) * vs;
        for (const SurfaceSeed& sd : model.seeds)
            if (std::max(sd.convex, sd.concave) * reach > 0.5) {
                model.failed = true;
                return;
            }
    }
    // Calls fn(voxel, r) for the samples of seed i's ray: the nearest voxel (index space) and the
    // half width r of the cube painted around it (0: the voxel alone).
    auto forRay = [&](size_t i, auto&& fn) {
        const SurfaceSeed& s = model.seeds[i];
        const openvdb::Vec3d fi = xf.worldToIndex(openvdb::Vec3d(s.foot.x, s.foot.y, s.foot.z));
        const double kOut = s.convex * vs, kIn = s.concave * vs;
        Coord last(std::numeric_limits<int>::min());
        for (int k = 0; k <= nSteps; ++k) {
            const double t = tlo + (thi - tlo) * k / nSteps;
            const Coord c(int(std::floor(fi.x() + t * s.normal.x + 0.5)), int(std::floor(fi.y() + t * s.normal.y + 0.5)),
                          int(std::floor(fi.z() + t * s.normal.z + 0.5)));
            const double spread = 1 + (t > 0 ? t * kOut : -t * kIn);
            const int r = spread <= 1.6 ? 0 : std::min(4, int(std::ceil(0.5 * spread)));
            if (r == 0 && c == last) continue;
            last = c;
            fn(c, r, fi);
        }
    };
    // Paint: per voxel the smallest (|x − foot| as float bits, seed number), by an atomic
    // minimum (the same in any order).
    constexpr uint64_t kNone = ScatterModel::kNone;
    auto paintVoxel = [&](std::atomic<uint64_t>* leafPaint, const Coord& q, const openvdb::Vec3d& fi, size_t i) {
        const double dx = q.x() - fi.x(), dy = q.y() - fi.y(), dz = q.z() - fi.z();
        const float ub = float(std::sqrt(dx * dx + dy * dy + dz * dz) * vs);
        uint32_t bits;
        std::memcpy(&bits, &ub, 4);
        const uint64_t key = (uint64_t(bits) << 32) | uint64_t(i);
        std::atomic<uint64_t>& slot = leafPaint[((q.x() & 7) << 6) | ((q.y() & 7) << 3) | (q.z() & 7)];
        uint64_t cur = slot.load(std::memory_order_relaxed);
        while (key < cur && !slot.compare_exchange_weak(cur, key, std::memory_order_relaxed)) {}
    };
    auto newPaint = [] {
        std::unique_ptr<std::atomic<uint64_t>[]> p(new std::atomic<uint64_t>[512]);
        for (int k = 0; k < 512; ++k) p[k].store(kNone, std::memory_order_relaxed);
        return p;
    };
    auto& paint = model.paint;
    bool paintedAlready = false;
    // Paints the samples of every seed's ray; leafPaintOf(origin) gives the paint of the leaf at
    // that origin (null: not painted), asked once per run of samples in one leaf.
    auto paintRays = [&](auto&& leafPaintOf) {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, nSeeds, 64), [&](const tbb::blocked_range<size_t>& r) {
            if (poll()) return;
            Coord lastO(std::numeric_limits<int>::min());
            std::atomic<uint64_t>* lastP = nullptr;
            for (size_t i = r.begin(); i < r.end(); ++i)
                forRay(i, [&](const Coord& c, int rr, const openvdb::Vec3d& fi) {
                    for (int a = -rr; a <= rr; ++a)
                        for (int b = -rr; b <= rr; ++b)
                            for (int e = -rr; e <= rr; ++e) {
                                const Coord q(c.x() + a, c.y() + b, c.z() + e);
                                const Coord oq(q.x() & ~7, q.y() & ~7, q.z() & ~7);
                                if (oq != lastO) {
                                    lastO = oq;
                                    lastP = leafPaintOf(oq);
                                }
                                if (lastP) paintVoxel(lastP, q, fi, i);
                            }
                });
        });
    };
    // The leaves the rays reach, registered serially in the order of their origins (x, y, z):
    // where the box of the feet widened by the rays' reach has few leaf cells (16 per input leaf:
    // a pointer each, 128 bytes per input leaf of 2 KiB or more), painted in one pass with a leaf's paint
    // allocated when a ray first reaches it (the box's array then numbers the leaves: see
    // LeafRegistry::setDenseBox()); else collected in chunks of seeds, sorted and merged, and
    // painted after.
    {
        std::vector<Coord> all;
        Coord fLo(std::numeric_limits<int>::max()), fHi(std::numeric_limits<int>::min());
        for (const SurfaceSeed& sd : model.seeds) {
            const openvdb::Vec3d fi = xf.worldToIndex(openvdb::Vec3d(sd.foot.x, sd.foot.y, sd.foot.z));
            for (int a = 0; a < 3; ++a) {
                fLo[a] = std::min(fLo[a], int(std::floor(fi[a])));
                fHi[a] = std::max(fHi[a], int(std::ceil(fi[a])));
            }
        }
        const int pad = int(std::ceil(std::max(std::abs(tlo), std::abs(thi)))) + 6; // the reach, a cube's 4, rounding
        const Coord bLo(fLo.x() - pad, fLo.y() - pad, fLo.z() - pad), bHi(fHi.x() + pad, fHi.y() + pad, fHi.z() + pad);
        const int64_t cells = int64_t((bHi.x() >> 3) - (bLo.x() >> 3) + 1) * ((bHi.y() >> 3) - (bLo.y() >> 3) + 1) *
                              ((bHi.z() >> 3) - (bLo.z() >> 3) + 1);
        if (cells <= 16 * int64_t(grid.tree().leafCount()) + 4096) {
            // (The box's leaf cells number the registry's leaves too, so it is set first.)
            model.reg.setDenseBox(bLo, bHi);
            std::vector<std::atomic<std::atomic<uint64_t>*>> cellPaint(model.reg.denseCells());
            for (auto& c : cellPaint) c.store(nullptr, std::memory_order_relaxed);
            paintRays([&](const Coord& oq) {
                // (The box holds every ray.)
                std::atomic<std::atomic<uint64_t>*>& cp = cellPaint[size_t(model.reg.denseCell(oq))];
                std::atomic<uint64_t>* p = cp.load(std::memory_order_acquire);
                if (!p) {
                    std::atomic<uint64_t>* fresh = newPaint().release();
                    if (cp.compare_exchange_strong(p, fresh, std::memory_order_acq_rel)) p = fresh;
                    else delete[] fresh; // another thread's came first: p is it
                }
                return p;
            });
            for (size_t k = 0; k < cellPaint.size(); ++k)
                if (cellPaint[k].load(std::memory_order_relaxed)) all.push_back(model.reg.denseOrigin(k));
            // Every input leaf first (its voxels take seeds for the bound test), then the rays'.
            for (auto it = grid.tree().cbeginLeaf(); it; ++it) model.reg.add(it->origin());
            for (const Coord& o : all) model.reg.add(o);
            paint.resize(model.reg.size());
            for (size_t n = 0; n < paint.size(); ++n) {
                const int64_t k = model.reg.denseCell(model.reg.origin(int32_t(n)));
                std::atomic<uint64_t>* p = k < 0 ? nullptr : cellPaint[size_t(k)].load(std::memory_order_relaxed);
                if (p) paint[n].reset(p);
                else paint[n] = newPaint(); // an input leaf the rays do not reach
            }
            paintedAlready = true;
        } else {
            const size_t nChunks = std::min<size_t>(256, nSeeds);
            std::vector<std::vector<Coord>> origins(nChunks);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, nChunks), [&](const tbb::blocked_range<size_t>& r) {
                for (size_t ch = r.begin(); ch < r.end(); ++ch) {
                    std::vector<Coord>& o = origins[ch];
                    Coord lastO(std::numeric_limits<int>::min());
                    for (size_t i = nSeeds * ch / nChunks; i < nSeeds * (ch + 1) / nChunks; ++i)
                        forRay(i, [&](const Coord& c, int rr, const openvdb::Vec3d&) {
                            for (int a = -1; a <= 1; a += 2)
                                for (int b = -1; b <= 1; b += 2)
                                    for (int e = -1; e <= 1; e += 2) {
                                        const Coord q(c.x() + a * rr, c.y() + b * rr, c.z() + e * rr);
                                        const Coord oq(q.x() & ~7, q.y() & ~7, q.z() & ~7);
                                        if (oq != lastO) o.push_back(oq);
                                        lastO = oq;
                                        if (rr == 0) return;
                                    }
                        });
                    std::sort(o.begin(), o.end());
                    o.erase(std::unique(o.begin(), o.end()), o.end());
                }
            });
            for (auto& o : origins) all.insert(all.end(), o.begin(), o.end());
            std::sort(all.begin(), all.end());
            all.erase(std::unique(all.begin(), all.end()), all.end());
            // Every input leaf too (its voxels take seeds for the bound test), then the rays'.
            for (auto it = grid.tree().cbeginLeaf(); it; ++it) model.reg.add(it->origin());
            for (const Coord& o : all) model.reg.add(o);
        }
    }
    const size_t nLeaves = model.reg.size();
    if (!paintedAlready) {
        paint.resize(nLeaves);
        tbb::parallel_for(tbb::blocked_range<size_t>(0, nLeaves), [&](const tbb::blocked_range<size_t>& r) {
            for (size_t n = r.begin(); n < r.end(); ++n) paint[n] = newPaint();
        });
        paintRays([&](const Coord& oq) -> std::atomic<uint64_t>* {
            const int32_t n = model.reg.find(oq);
            return n < 0 ? nullptr : paint[size_t(n)].get();
        });
    }
    poll.check();
}

void scatterDistances(const openvdb::FloatGrid& grid, double lo, double hi, double exactLo, double exactHi,
                      double keepLo, double keepHi, ScatterModel& model, const std::function<bool()>& interrupted)
{
    const double vs = grid.voxelSize()[0];
    const float bgIn = grid.background();
    const float bgNew = std::max(bgIn, float(std::max(std::abs(lo), std::abs(hi)) + vs));
    const openvdb::math::Transform& xf = grid.transform();
    constexpr uint64_t kNone = ScatterModel::kNone;
    const auto& paint = model.paint;
    const size_t nLeaves = model.reg.size();
    Poller poll{interrupted};

    // Per voxel painted or next to one: the nearest seed by the models of its own and its face
    // neighbours' seeds; the new voxels' values (beyond the input's band, in [lo, hi] widened by a
    // voxel) into per-leaf lists, written after.
    model.dist.resize(nLeaves);
    auto seedOf = [&](int32_t n, int x, int y, int z) { return model.paintSeedAt(n, x, y, z); };
    // The painted voxels as bits, dilated by one voxel (26 neighbours): the voxels to visit.
    std::vector<LeafBits> painted(nLeaves), visit;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nLeaves), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t n = r.begin(); n < r.end(); ++n)
            for (int pos = 0; pos < 512; ++pos)
                if (paint[n][pos].load(std::memory_order_relaxed) != kNone)
                    painted[n].w[pos >> 6] |= uint64_t(1) << (pos & 63);
    });
    dilate26(model.reg, painted, visit);
    // A voxel whose own foot is nearer than this (world units) is out of the range (|D| ≤ that
    // foot's distance): the range lies on one side of the surface, two voxels of margin.
    const double nearLimit = lo > 0 ? keepLo : hi < 0 ? -keepHi : 0.0;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nLeaves), [&](const tbb::blocked_range<size_t>& r) {
        openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
        Interpolant f(grid.tree(), vs);
        for (size_t nn = r.begin(); nn < r.end(); ++nn) {
            const int32_t n = int32_t(nn);
            model.dist[n].reset(new float[512]);
            float* distOf = model.dist[n].get();
            std::fill(distOf, distOf + 512, std::numeric_limits<float>::quiet_NaN());
            if (poll()) continue;
            const Coord origin = model.reg.origin(n);
            const LeafT* inLeaf = acc.probeConstLeaf(origin);
            const glm::dvec3 wo = worldOf(xf, origin); // the map is a uniform scale and a translation
            const float tileValue = inLeaf ? 0.f : acc.getValue(origin); // the sign where the input has no leaf
            for (int wx = 0; wx < 8; ++wx)
                for (uint64_t bits = visit[n].w[wx]; bits; bits &= bits - 1) {
                const int pos = (wx << 6) | __builtin_ctzll(bits);
                const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
                // A voxel of the input's band is exact already; its seed only directs the bound
                // test, needed where its value is in the range asked for.
                const bool inBand = inLeaf && inLeaf->isValueOn(pos);
                if (inBand) {
                    const double v = inLeaf->getValue(pos);
                    if (v < keepLo || v > keepHi) continue;
                } else if (nearLimit > 0) {
                    // Painted nearer than the range on either side (the rays' first voxels, which
                    // only make sure that such voxels are left out): no more to do.
                    const uint64_t key = paint[n][pos].load(std::memory_order_relaxed);
                    if (key != kNone) {
                        const uint32_t bits = uint32_t(key >> 32);
                        float ubOwn;
                        std::memcpy(&ubOwn, &bits, 4);
                        if (ubOwn < nearLimit) continue;
                    }
                }
                // The seeds of the voxel and its face neighbours; where the rays left a gap
                // (they fan out on convex parts), of all 26 neighbours.
                int32_t cand[27];
                int nc = 0;
                static constexpr int kOff[7][3] = {{0, 0, 0}, {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
                for (const auto& o : kOff) {
                    const int32_t s = seedOf(n, x + o[0], y + o[1], z + o[2]);
                    if (s >= 0 && !containsSeed(cand, nc, s)) cand[nc++] = s;
                }
                if (nc == 0)
                    for (int a = -1; a <= 1; ++a)
                        for (int b = -1; b <= 1; ++b)
                            for (int e = -1; e <= 1; ++e) {
                                if (std::abs(a) + std::abs(b) + std::abs(e) < 2) continue; // done above
                                const int32_t s = seedOf(n, x + a, y + b, z + e);
                                if (s >= 0 && !containsSeed(cand, nc, s)) cand[nc++] = s;
                            }
                if (nc == 0) continue;
                if (inBand) {
                    distOf[pos] = inLeaf->getValue(pos);
                    continue;
                }
                // The side: the input's sign (a level set's inactive values and tiles have it).
                const glm::dvec3 p = wo + vs * glm::dvec3(x, y, z);
                double ub = std::numeric_limits<double>::infinity();
                int kub = 0;
                double ubk[27];
                for (int k = 0; k < nc; ++k) {
                    const glm::dvec3 r = p - model.seeds[cand[k]].foot;
                    ubk[k] = glm::dot(r, r);
                    if (ubk[k] < ub) { ub = ubk[k]; kub = k; }
                }
                ub = std::sqrt(ub);
                const double sgn = (inLeaf ? inLeaf->getValue(pos) : tileValue) < 0 ? -1.0 : 1.0;
                // Range test on the upper bound first where it decides (the near side's edge).
                if ((sgn > 0 && ub < keepLo) || (sgn < 0 && -ub > keepHi)) continue;
                const bool exactHere = sgn * ub >= exactLo - 1.5 * vs && sgn * ub <= exactHi + 1.5 * vs;
                double best = std::numeric_limits<double>::infinity();
                int32_t bestS = -1;
                double md[27];
                for (int k = 0; k < nc; ++k) {
                    // Outside the exact range (the interpolant's gradient only) the nearest foot's model.
                    if (!exactHere && k != kub) { md[k] = std::numeric_limits<double>::quiet_NaN(); continue; }
                    md[k] = sgn * modelDistance(model.seeds[cand[k]], p);
                    if (md[k] >= 0 && md[k] < best) {
                        best = md[k];
                        bestS = cand[k];
                    }
                }
                if (bestS < 0) {
                    // No model holds here: unless the nearest foot puts the voxel out of the range, the
                    // direct offset gives up (offsetByScatter's caller takes the projecting path).
                    if (!(sgn > 0 ? ub < keepLo : -ub > keepHi)) model.failed = true;
                    continue;
                }
                double dist = best;
                const double est = sgn * best;
                if (est < keepLo || est > keepHi || !(best < double(bgNew))) continue;
                if (est >= exactLo - 0.5 * vs && est <= exactHi + 0.5 * vs) {
                    bool refine = best > ub + 1e-4 * vs;
                    const glm::dvec3& fb = model.seeds[bestS].foot;
                    for (int k = 0; k < nc && !refine; ++k) {
                        if (cand[k] == bestS || glm::dot(model.seeds[cand[k]].foot - fb, model.seeds[cand[k]].foot - fb) > 2.25 * vs * vs)
                            continue;
                        if (!(std::abs(md[k] - best) <= 2e-3 * vs)) refine = true;
                    }
                    if (refine) {
                        glm::dvec3 xx;
                        dist = ub;
                        if (projectToLevel(f, p, 0.0, fb, xx)) dist = std::min(dist, glm::length(p - xx));
                    }
                }
                distOf[pos] = float(sgn * dist);
            }
        }
    });
    poll.check();
}

/// Whether the ball of radius r ≥ 0 (world units) on one side of the surface (side = +1: outside,
/// −1: inside) at every seed's foot meets the surface nowhere else, by the rays' paint
/// (scatterPaint(), over a range of levels that covers side·r ± 2 voxels): for each seed the ball's
/// centre y = foot + side·r·n must have distance r from the surface by every seed the rays leave
/// around y (at the 25 voxels within two face steps of y's voxel: each of y's voxel and its six
/// face neighbours with the seeds of its own face neighbours, or of its 26 where the rays left a
/// gap, as a voxel's distance is modelled in scatterDistances()), to 5e-3 voxel: no such seed's
/// foot is nearer to y than r (a point of the surface), nor its modelDistance(). Each of the
/// seven voxels must have a seed (the rays paint every voxel they reach with the nearest foot, so
/// a voxel next to y that is nearer to another part of the surface takes that part's seed). A
/// seed of the same sheet near the foot (within r + 2 voxels, normals within 25°) is no other
/// part: by the focal-point check of scatterPaint() (curvature × the rays' reach ≤ 0.5, the reach
/// beyond r + 2 voxels) the sheet curves less than half as much as the ball within several times
/// that distance of the foot, so it comes no nearer to y than the foot; its model would only
/// bring its own error (6e-3 voxel seen 3 voxels inside a sphere of 25, from a seed 3.1 voxels
/// away). Another part near y faces y, against the foot's normal by more than 25° (the walls of a
/// gap or a thin part face each other). The points y are about one per voxel of the level set
/// {D = side·r}, as dense as the voxels of the result. With `modelsAgree` (the offsets), the seeds
/// of y's voxel and of its six face neighbours are tested even when of the same sheet: their
/// models must put y at r to 5e-3 voxel, as the offsets' values are those models (an osculating
/// circle that is off there, on a small or varying curvature, sends the offset to its exact
/// fallback). Then every point of the surface lies on a ball of radius r on that side that meets
/// the surface nowhere else: its distance along the normal is the distance up to r (the lower
/// bound |c − D| of the distance to the level c = side·r is attained on the side facing the
/// surface), and the opening (side −1) or the closing (+1) by r is the solid itself.
bool ballClear(const openvdb::FloatGrid& grid, const ScatterModel& model, double r, int side, bool modelsAgree,
               const std::function<bool()>& interrupted)
{
    const double vs = grid.voxelSize()[0], tol = 5e-3 * vs;
    // A part of the surface nearer to y than where the rays start is not in the paint: the input's
    // exact value at y's voxel c (within the band: |c − y| ≤ 0.87 voxel) shows it, D(y) ≤ |φ(c)| +
    // |c − y| < r, when r exceeds that start by two such steps (else this cannot tell).
    if (model.rayStart > 0 && !(model.rayStart + 1.75 * vs + tol < r)) return false;
    const size_t nSeeds = model.seeds.size();
    std::atomic<bool> clear{true};
    Poller poll{interrupted};
    static constexpr int kOff[7][3] = {{0, 0, 0}, {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
    const double near2 = (r + 2 * vs) * (r + 2 * vs), far2 = (r - tol) * (r - tol);
    // The voxels within two face steps of the origin, and for each of the seven of kOff the bits of
    // those within one face step of it.
    int kBall[25][3];
    bool kNear[25];
    uint32_t kReach[7] = {};
    {
        int k = 0;
        for (int a = -2; a <= 2; ++a)
            for (int b = -2; b <= 2; ++b)
                for (int c = -2; c <= 2; ++c)
                    if (std::abs(a) + std::abs(b) + std::abs(c) <= 2) {
                        kBall[k][0] = a;
                        kBall[k][1] = b;
                        kBall[k][2] = c;
                        kNear[k] = std::abs(a) + std::abs(b) + std::abs(c) <= 1;
                        for (int o = 0; o < 7; ++o)
                            if (std::abs(a - kOff[o][0]) + std::abs(b - kOff[o][1]) + std::abs(c - kOff[o][2]) <= 1)
                                kReach[o] |= 1u << k;
                        ++k;
                    }
    }
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nSeeds, 256), [&](const tbb::blocked_range<size_t>& range) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
        Coord lastO(std::numeric_limits<int>::min());
        int32_t n = -1;
        for (size_t i = range.begin(); i < range.end() && clear.load(std::memory_order_relaxed); ++i) {
            const SurfaceSeed& sd = model.seeds[i];
            const glm::dvec3 y = sd.foot + (side * r) * sd.normal;
            const glm::dvec3 yi = model.worldToIndex(y);
            const Coord c(int(std::floor(yi.x + 0.5)), int(std::floor(yi.y + 0.5)), int(std::floor(yi.z + 0.5)));
            const Coord o(c.x() & ~7, c.y() & ~7, c.z() & ~7);
            if (o != lastO) {
                lastO = o;
                n = model.reg.find(o);
            }
            if (n < 0) {
                clear = false;
                break;
            }
            // y's voxel on the other side of the surface (inside another part: the rays of a
            // side do not paint the other side's depths), or nearer to it than the rays start.
            float v;
            const bool active = acc.probeValue(c, v);
            if (side * v < 0 || (active && model.rayStart > 0 &&
                                 std::abs(double(v)) + glm::length((yi - glm::dvec3(c.x(), c.y(), c.z())) * vs) < r - tol)) {
                clear = false;
                break;
            }
            const int lx = c.x() - o.x(), ly = c.y() - o.y(), lz = c.z() - o.z();
            // The seeds around y, each tested where it is met (a seed met again is tested again:
            // cheaper than looking it up; most are of the same sheet, rejected at once). The seed's
            // own model puts y at r exactly.
            bool ok = true;
            auto test = [&](int32_t sj, bool near) {
                if (sj == int32_t(i)) return;
                const SurfaceSeed& other = model.seeds[sj];
                const glm::dvec3 df = other.foot - sd.foot;
                if (!(modelsAgree && near) && glm::dot(df, df) < near2 && glm::dot(other.normal, sd.normal) > 0.9)
                    return; // the same sheet
                const glm::dvec3 dy = y - other.foot;
                // Nearer than r − 5e-3 voxel by another seed's foot or model: the ball meets the
                // surface there (a NaN model: y is beyond its circle's centre, not y's nearest).
                if (glm::dot(dy, dy) < far2 || side * modelDistance(other, y) < r - tol) ok = false;
            };
            // The 25 voxels within two face steps of y's voxel, each tested once; bit k of
            // `painted` for the k-th of kBall. Each of the seven voxels is reached when a voxel of
            // its own face stencil is painted (kReach: the bits of those), else by its 26.
            uint32_t painted = 0;
            for (int k = 0; k < 25; ++k) {
                const int32_t sj = model.paintSeedAt(n, lx + kBall[k][0], ly + kBall[k][1], lz + kBall[k][2]);
                if (sj < 0) continue;
                painted |= 1u << k;
                test(sj, kNear[k]);
            }
            for (int a = 0; a < 7 && ok; ++a) {
                if (painted & kReach[a]) continue;
                const int x = lx + kOff[a][0], yy = ly + kOff[a][1], z = lz + kOff[a][2];
                bool reached = false;
                for (int p = -1; p <= 1; ++p)
                    for (int q = -1; q <= 1; ++q)
                        for (int e = -1; e <= 1; ++e) {
                            if (std::abs(p) + std::abs(q) + std::abs(e) < 2) continue; // the face stencil: none
                            const int32_t sj = model.paintSeedAt(n, x + p, yy + q, z + e);
                            if (sj < 0) continue;
                            reached = true;
                            test(sj, false);
                        }
                if (!reached) ok = false; // not reached by the rays
            }
            if (!ok) {
                clear = false;
                break;
            }
        }
    });
    poll.check();
    return clear;
}

/// The offset by d of an exact grid (no analytic field) straight from the scatter model, with a
/// band of wBelow voxels inside the new surface and wAbove outside (background: the larger): the
/// distances D to the input surface in [d − wBelow, d + wAbove] (scatterPaint(),
/// scatterDistances(), exact in the input's band), D − d as it is on both sides of the new
/// surface once the paint shows that the ball of radius |d| at every seed's foot on the grown
/// side meets the surface nowhere else and the models around its centre agree (ballClear(): then
/// the lower bound |D − d| on the side facing the input surface is attained, along the ray
/// through the voxel's foot); the signs elsewhere by flood fill. Null where the ball test or the
/// model fails (near creases of the new surface, focal points): the caller then takes the
/// projecting path (covered(), distanceToLevels()).
openvdb::FloatGrid::Ptr offsetByScatter(const openvdb::FloatGrid& grid, double d, double wBelow, double wAbove,
                                        const LevelSetOpSettings& s)
{
    const double vs = grid.voxelSize()[0];
    const float bg = bandBackground(vs, std::max(wBelow, wAbove));
    const double lo = d - wBelow * vs, hi = d + wAbove * vs;
    ScatterModel model;
    scatterPaint(grid, lo, hi, model, s.interrupted);
    if (model.failed) return nullptr;
    // The lower bound |d − D| on the side facing the input surface is attained where the ball of
    // radius |d| on the grown side touches the surface at the foot only (see ballClear()).
    if (d != 0 && !ballClear(grid, model, std::abs(d), d > 0 ? 1 : -1, true, s.interrupted)) return nullptr;
    // Only the distances the result keeps (|D − d| < bg, within a voxel beyond [lo, hi]).
    scatterDistances(grid, lo, hi, lo, hi, std::max(lo - vs, d - double(bg)), std::min(hi + vs, d + double(bg)), model,
                     s.interrupted);
    if (model.failed) return nullptr;
    // The result's leaves straight from the distances (D − d within the band), made in parallel and
    // added to the tree after, serially; their inactive values the background, as touchLeaf()
    // would make them, for the flood fill to sign.
    const size_t nLeaves = model.reg.size();
    Poller poll{s.interrupted};
    std::vector<std::unique_ptr<LeafT>> leaves(nLeaves);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nLeaves), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t n = r.begin(); n < r.end(); ++n) {
            if (poll()) continue;
            const float* D = model.dist[n].get();
            LeafT* leaf = nullptr;
            for (int pos = 0; pos < 512; ++pos) {
                const double v = D[pos];
                if (!std::isfinite(v)) continue;
                const double e = v - d;
                if (!(std::abs(e) < double(bg))) continue;
                if (!leaf) {
                    leaves[n].reset(new LeafT(model.reg.origin(int32_t(n)), bg));
                    leaf = leaves[n].get();
                }
                leaf->setValueOn(openvdb::Index(pos), float(e));
            }
        }
    });
    poll.check();
    openvdb::FloatGrid::Ptr out = grid.copyWithNewTree();
    out->setTree(std::make_shared<TreeT>(bg));
    for (auto& leaf : leaves)
        if (leaf) out->tree().addLeaf(leaf.release());
    openvdb::tools::signedFloodFill(out->tree());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    return out;
}

} // namespace

openvdb::FloatGrid::Ptr extendBand(const openvdb::FloatGrid& grid, double lo, double hi,
                                   const std::function<bool()>& interrupted)
{
    return extendBandExact(grid, lo, hi, lo, hi, interrupted);
}

openvdb::FloatGrid::Ptr levelSetAt(const openvdb::FloatGrid& grid, double level, const LevelSetOpSettings& settings)
{
    checkLevelSetGrid(grid);
    return distanceToLevels(grid, level, false, settings);
}

namespace {
/// offsetLevelSet() with a result band of wBelow voxels inside the new surface and wAbove outside
/// (trimmed to the larger; the input is extended only as far as each side needs).
openvdb::FloatGrid::Ptr offsetBand(const openvdb::FloatGrid& grid, double d, const LevelSetOpSettings& s,
                                   double wBelow, double wAbove)
{
    LevelSetOpSettings t = s;
    t.halfWidth = std::max(wBelow, wAbove);
    // An exact grid without an analytic field (`lskit filter`, the second stage of an opening or
    // closing): straight from scattered feet (offsetByScatter) where its surface is smooth at the
    // scale of the offset and the seeds confirm every lower bound; else (creases, sharp or
    // rounded-sharp features, focal points) the layered extension and the projections below.
    const bool scatter = s.exactInput && !s.inputField;
    openvdb::FloatGrid::Ptr out = scatter ? offsetByScatter(grid, d, wBelow, wAbove, s) : nullptr;
    if (!out) {
        openvdb::FloatGrid::Ptr wide = covered(grid, d, d, t, d < 0, d > 0, wBelow, wAbove);
        out = distanceToLevels(*wide, d, false, t);
    }
    if (out->activeVoxelCount() == 0 || !hasInside(*out))
        throw EmptyResult(d < 0 ? "the erosion by " + show(-d) + " removes the whole shape (nothing is thicker than "
                                      + show(-2 * d) + ")"
                                : "the offset leaves no surface in the grid");
    return out;
}
} // namespace

openvdb::FloatGrid::Ptr offsetLevelSet(const openvdb::FloatGrid& grid, double d, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    checkHalfWidth(s.halfWidth);
    if (!std::isfinite(d)) throw InputError("offset distance must be a finite number, got " + show(d));
    return offsetBand(grid, d, s, s.halfWidth, s.halfWidth);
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
/// Whether a ball of radius r rolls freely along the whole surface of an exact grid on one side
/// (side = −1: inside, as the opening needs; +1: outside, the closing): ballClear() on the paint of
/// scatterPaint() over the levels r − 2.5 to r + 1.5 voxels on that side (the seeds of the same
/// sheet near the foot left out: see there). Then every point of the surface lies on a ball of
/// radius r on that side that meets the surface nowhere else, so the opening (erosion, then
/// dilation) or the closing (the reverse) is the solid itself, and its distance the input's own.
/// False where the model does not hold (focal points within r + 2 voxels, another part of the
/// surface or a seedless voxel around a ball's centre): the two stages decide.
bool ballRollsFreely(const openvdb::FloatGrid& grid, double r, int side, const std::function<bool()>& interrupted)
{
    const double vs = grid.voxelSize()[0];
    const double lo = side < 0 ? -r - 1.5 * vs : r - 2.5 * vs, hi = side < 0 ? -r + 2.5 * vs : r + 1.5 * vs;
    ScatterModel model;
    scatterPaint(grid, lo, hi, model, interrupted);
    return !model.failed && ballClear(grid, model, r, side, false, interrupted);
}

openvdb::FloatGrid::Ptr twoStage(const openvdb::FloatGrid& grid, double first, const LevelSetOpSettings& s)
{
    // The second stage (the offset by −first, its input exact) reads the first's band over
    // [d2 − h − 1, d2 + h + 3.5] voxels (d2 = −first < 0: the side below is exact, above it the
    // interpolant's reach) or [d2 − h − 3.5, d2 + h + 1] (d2 > 0); the first stage's band covers
    // that and half a voxel more on each side, not |first| + h on both (for an opening by 3 voxels
    // with h = 3: [−4, 7.5] instead of ±7.5, so the erosion extends the input 8 voxels inward, not 11.5).
    checkHalfWidth(s.halfWidth);
    // An exact grid whose surface the ball of radius |first| rolls along freely on the side the
    // first stage grows into is its own opening or closing: the input, in the result's band (when
    // the input's band is that wide; else the two stages extend it).
    const float bg = bandBackground(grid.voxelSize()[0], s.halfWidth);
    if (s.exactInput && !s.inputField && bg <= grid.background() &&
        ballRollsFreely(grid, std::abs(first), first > 0 ? 1 : -1, s.interrupted)) {
        openvdb::FloatGrid::Ptr out = grid.deepCopy();
        trimToBand(*out, bg);
        out->setGridClass(openvdb::GRID_LEVEL_SET);
        return out;
    }
    const double vs = grid.voxelSize()[0], h = s.halfWidth, d2 = -first / vs;
    const double lo2 = d2 - h - (d2 < 0 ? 1.0 : 3.5), hi2 = d2 + h + (d2 > 0 ? 1.0 : 3.5);
    openvdb::FloatGrid::Ptr a = offsetBand(grid, first, s, std::max(1.0, -lo2 + 0.5), std::max(1.0, hi2 + 0.5));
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

/// The face neighbours (6-connected) of the voxels of `m` and of the neighbouring leaves' voxels
/// across the faces (`face[k]`: the leaf at −x, +x, −y, +y, −z, +z, or null), as the bits of this leaf.
LeafBits dilateFaces(const LeafBits& m, const LeafBits* const face[6])
{
    LeafBits d;
    for (int x = 0; x < 8; ++x) {
        const uint64_t v = m.w[x];
        uint64_t r = ((v << 1) & ~kZ0) | ((v >> 1) & ~kZ7) | (v << 8) | (v >> 8);
        if (x > 0) r |= m.w[x - 1];
        else if (face[0]) r |= face[0]->w[7];
        if (x < 7) r |= m.w[x + 1];
        else if (face[1]) r |= face[1]->w[0];
        if (face[2]) r |= face[2]->w[x] >> 56;         // their y = 7 is next to our y = 0
        if (face[3]) r |= face[3]->w[x] << 56;         // their y = 0, our y = 7
        if (face[4]) r |= (face[4]->w[x] & kZ7) >> 7;  // their z = 7, our z = 0
        if (face[5]) r |= (face[5]->w[x] & kZ0) << 7;  // their z = 0, our z = 7
        d.w[x] = r;
    }
    return d;
}

/// Grows the band of a level set outward by up to `layers` face-neighbour layers with first-order
/// upwind (Godunov) Eikonal values from the voxels already known, and sets its background to `bg`.
/// Exact for a plane (a linear distance); elsewhere off by about the curvature times the square
/// of the distance grown. Only the smoothing filters' input beyond the result's band is grown
/// this way, so that the filters read distances there and not the clamped background. Voxels
/// whose value would reach `bg` stay inactive. Layer k is the unreached face neighbours of layer
/// k − 1, found on 512-bit masks per leaf (shifts, and the neighbour leaves' facing rows), so the
/// work is proportional to the voxels reached; a leaf is added only where a layer reaches its
/// face. Each layer is filled on the leaf buffers in two passes (the first from the layers
/// before only, the second also from the layer's own values of the first: an upwind neighbour
/// can be in the same layer; a value only ever decreases), each computing into a per-leaf list
/// that is committed after it.
void growBandUpwind(openvdb::FloatGrid& g, int layers, float bg, Poller& poll)
{
    const double h = g.voxelSize()[0];
    openvdb::tools::changeLevelSetBackground(g.tree(), bg);
    if (layers <= 0) return;
    LeafRegistry reg;
    std::vector<LeafT*> leafOf;
    std::vector<float*> dataOf;
    for (auto it = g.tree().beginLeaf(); it; ++it) {
        reg.add(it->origin());
        leafOf.push_back(&*it);
        dataOf.push_back(it->buffer().data());
    }
    // Per leaf: the voxels known before the current layer, the last layer's and the current one's.
    std::vector<LeafBits> reached(leafOf.size()), prev, cur;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leafOf.size()), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t n = r.begin(); n < r.end(); ++n)
            for (int x = 0; x < 8; ++x) reached[n].w[x] = leafOf[n]->getValueMask().template getWord<uint64_t>(x);
    });
    prev = reached;
    cur.resize(leafOf.size());
    std::vector<std::vector<std::pair<uint16_t, float>>> members(leafOf.size());
    static constexpr int kFace[6] = {4, 22, 10, 16, 12, 14}; // −x, +x, −y, +y, −z, +z in the 27
    // The largest u with Σ max(u − m_a, 0)² = h², m_a the smaller |φ| of the two face neighbours
    // along axis a that are known (in `reached`, and in `cur` when withCurrent).
    auto update = [&](int32_t n, int pos, bool withCurrent) {
        const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
        double m[3];
        // Inside the leaf (x, y, z ∈ [1, 6]) the six neighbours are in its own buffer and masks.
        const bool interior = ((x - 1) | (y - 1) | (z - 1) | (6 - x) | (6 - y) | (6 - z)) >= 0;
        for (int a = 0; a < 3; ++a) {
            m[a] = std::numeric_limits<double>::infinity();
            for (int s : {-1, 1}) {
                int32_t l = n;
                int qp = pos + s * (a == 0 ? 64 : a == 1 ? 8 : 1);
                if (!interior) {
                    const int64_t q = reg.at(n, x + (a == 0) * s, y + (a == 1) * s, z + (a == 2) * s);
                    if (q < 0) continue;
                    l = int32_t(q >> 9);
                    qp = int(q & 511);
                }
                if (reached[l].test(qp) || (withCurrent && cur[l].test(qp)))
                    m[a] = std::min(m[a], double(std::abs(dataOf[l][qp])));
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
    auto forLeaves = [&](auto&& fn) {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, leafOf.size()), [&](const tbb::blocked_range<size_t>& r) {
            for (size_t n = r.begin(); n < r.end(); ++n) fn(int32_t(n));
        });
    };
    for (int layer = 1; layer <= layers; ++layer) {
        // Add the leaves across the faces the last layer reached (serial; few per layer).
        const size_t before = leafOf.size();
        for (size_t n = 0; n < before; ++n) {
            const LeafBits& p = prev[n];
            if (!p.any()) continue;
            uint64_t y0 = 0, y7 = 0, z0 = 0, z7 = 0;
            for (uint64_t v : p.w) {
                y0 |= v & kY0;
                y7 |= v & kY7;
                z0 |= v & kZ0;
                z7 |= v & kZ7;
            }
            const bool reaches[6] = {p.w[0] != 0, p.w[7] != 0, y0 != 0, y7 != 0, z0 != 0, z7 != 0};
            for (int f = 0; f < 6; ++f) {
                if (!reaches[f] || reg.neighbour(int32_t(n), kFace[f]) >= 0) continue;
                const int a = kFace[f] / 9 - 1, b = kFace[f] / 3 % 3 - 1, c = kFace[f] % 3 - 1;
                const Coord o = reg.origin(int32_t(n)).offsetBy(8 * a, 8 * b, 8 * c);
                reg.add(o);
                leafOf.push_back(g.tree().touchLeaf(o)); // the tile's value: ±bg by its sign
                dataOf.push_back(leafOf.back()->buffer().data());
            }
        }
        reached.resize(leafOf.size());
        prev.resize(leafOf.size());
        cur.resize(leafOf.size());
        members.resize(leafOf.size());
        // Pass 0: the layer's voxels (unreached face neighbours of the last layer) and their
        // values from the layers before.
        std::atomic<size_t> found{0};
        forLeaves([&](int32_t n) {
            members[n].clear();
            const LeafBits* face[6];
            bool any = prev[n].any();
            for (int f = 0; f < 6; ++f) {
                const int32_t m = reg.neighbour(n, kFace[f]);
                face[f] = m >= 0 && prev[m].any() ? &prev[m] : nullptr;
                any = any || face[f];
            }
            LeafBits& c = cur[n];
            if (!any || poll()) {
                c = LeafBits();
                return;
            }
            c = dilateFaces(prev[n], face);
            for (int x = 0; x < 8; ++x) c.w[x] &= ~reached[n].w[x];
            for (int x = 0; x < 8; ++x)
                for (uint64_t v = c.w[x]; v; v &= v - 1) {
                    const int pos = (x << 6) | __builtin_ctzll(v);
                    members[n].emplace_back(uint16_t(pos), float(update(n, pos, false)));
                }
            found += members[n].size();
        });
        poll.check();
        if (found == 0) break;
        auto commit = [&] {
            forLeaves([&](int32_t n) {
                float* d = dataOf[n];
                for (const auto& [pos, u] : members[n]) d[pos] = d[pos] < 0 ? -u : u;
            });
        };
        commit();
        // Pass 1: also from the layer's own values of pass 0 (an upwind neighbour can be in the
        // same layer). A second such pass changed 84 % of the voxels again but the smoothing's
        // result hardly (the r = 0.5 sphere at 1/100: mean ||∇φ| − 1| 0.000599 → 0.000612 for
        // mean:2, 0.000659 → 0.000643 for gaussian:2) at a third of the cost.
        forLeaves([&](int32_t n) {
            if (members[n].empty() || poll()) return;
            const float* d = dataOf[n];
            for (auto& [pos, u] : members[n]) u = std::min(float(update(n, pos, true)), std::abs(d[pos]));
        });
        poll.check();
        commit();
        // The layer's voxels become known (active); those that reach bg stay unreached
        // (inactive at ±bg) and are not read by the next layers.
        forLeaves([&](int32_t n) {
            LeafT& leaf = *leafOf[n];
            float* d = dataOf[n];
            LeafBits& c = cur[n];
            for (const auto& [pos, u] : members[n]) {
                if (std::abs(d[pos]) < bg) {
                    leaf.setValueOn(pos);
                } else {
                    d[pos] = d[pos] < 0 ? -bg : bg;
                    c.w[pos >> 6] &= ~(uint64_t(1) << (pos & 63));
                }
            }
            for (int x = 0; x < 8; ++x) reached[n].w[x] |= c.w[x];
        });
        std::swap(prev, cur);
    }
    openvdb::tools::pruneLevelSet(g.tree()); // leaves left without an active voxel become ±bg tiles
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
        if (w == 1) {
            // The 3×3×3 median by the selection network (median27.h), a row of eight voxels
            // along z at once: the same values as nth_element below, bit for bit.
            const auto& vm = leaf.getValueMask();
            for (int x = 0; x < 8; ++x) {
                const uint64_t word = vm.template getWord<uint64_t>(x);
                for (int y = 0; y < 8; ++y) {
                    const unsigned on = unsigned(word >> (8 * y)) & 0xffu;
                    if (!on) continue;
                    const float* in[27];
                    for (int i = 0; i < 3; ++i)
                        for (int j = 0; j < 3; ++j)
                            for (int l = 0; l < 3; ++l) in[(i * 3 + j) * 3 + l] = &pad[((x + i) * P + (y + j)) * P + l];
                    float med[8];
                    median27::select8(in, med);
                    for (unsigned b = on; b; b &= b - 1) {
                        const int z = __builtin_ctz(b);
                        dst[(x << 6) | (y << 3) | z] = med[z];
                    }
                }
            }
            return;
        }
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

/// The leaves of a grid whose topology no longer changes, numbered with their 27 neighbours and
/// buffers, so that stencils and per-voxel masks (LeafBits per leaf) work on flat arrays: no
/// mask or vector tree (each would allocate the tree's internal-node tables again).
struct LeafTable {
    LeafRegistry reg;
    std::vector<LeafT*> leaf;
    std::vector<float*> data;
    explicit LeafTable(TreeT& tree)
    {
        for (auto it = tree.beginLeaf(); it; ++it) {
            reg.add(it->origin());
            leaf.push_back(&*it);
            data.push_back(it->buffer().data());
        }
    }
    size_t size() const { return leaf.size(); }
    /// The value at local (x, y, z) ∈ [−8, 16)³ of leaf n; where there is no leaf, the tree's.
    float get(int32_t n, int x, int y, int z, openvdb::tree::ValueAccessor<const TreeT>& acc) const
    {
        if (((x | y | z) & ~7) == 0) return data[n][(x << 6) | (y << 3) | z];
        const int64_t q = reg.at(n, x, y, z);
        return q >= 0 ? data[q >> 9][q & 511] : acc.getValue(leaf[n]->origin().offsetBy(x, y, z));
    }
    template <typename Fn> void forLeaves(Fn&& fn) const
    {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, size()), [&](const tbb::blocked_range<size_t>& r) {
            for (size_t n = r.begin(); n < r.end(); ++n) fn(int32_t(n));
        });
    }
};

/// The active voxels with |φ| < limit (world units), among those on in `region` when given,
/// where the central-difference gradient's length is off 1 by more than `tol`: where the
/// filtered field is not (yet) a signed distance.
std::vector<LeafBits> badGradientBits(const TreeT& tree, const LeafTable& t, const std::vector<LeafBits>* region,
                                      double limit, double tol, double h, Poller& poll)
{
    std::vector<LeafBits> bad(t.size());
    const double inv2h = 0.5 / h;
    t.forLeaves([&](int32_t n) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(tree);
        const auto& vm = t.leaf[n]->getValueMask();
        const float* d = t.data[n];
        for (int wx = 0; wx < 8; ++wx) {
            uint64_t bits = vm.template getWord<uint64_t>(wx);
            if (region) bits &= (*region)[n].w[wx];
            for (; bits; bits &= bits - 1) {
                const int pos = (wx << 6) | __builtin_ctzll(bits);
                if (!(std::abs(d[pos]) < limit)) continue;
                const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
                const double gx = t.get(n, x + 1, y, z, acc) - t.get(n, x - 1, y, z, acc);
                const double gy = t.get(n, x, y + 1, z, acc) - t.get(n, x, y - 1, z, acc);
                const double gz = t.get(n, x, y, z + 1, acc) - t.get(n, x, y, z - 1, acc);
                if (std::abs(std::sqrt(gx * gx + gy * gy + gz * gz) * inv2h - 1) > tol)
                    bad[n].w[wx] |= uint64_t(1) << (pos & 63);
            }
        }
    });
    poll.check();
    return bad;
}

bool anyBits(const std::vector<LeafBits>& m)
{
    for (const LeafBits& b : m)
        if (b.any()) return true;
    return false;
}

/// Projects, in place, the active voxels of `g` on in `mask` onto the zero set of g's
/// interpolant (the distance to their foot, signed as before), then lets each take the distance
/// to a projected neighbour's (26) foot where that is nearer (as distanceToLevels: near creases
/// the projection can find a foot that is only locally nearest). All read the grid as it was;
/// the values are written after. Voxels whose projection does not converge keep theirs. For the
/// smoothing filters, where few voxels are projected: no copy of the grid, feet only for the
/// leaves with projected voxels.
void projectBits(const openvdb::FloatGrid& g, const LeafTable& t, const std::vector<LeafBits>& mask, Poller& poll)
{
    const double vs = g.voxelSize()[0];
    const openvdb::math::Transform& xf = g.transform();
    std::vector<std::unique_ptr<openvdb::Vec3f[]>> feet(t.size()); // foot − voxel centre, world units
    std::vector<LeafBits> projected(t.size());
    std::vector<std::vector<std::pair<uint16_t, float>>> values(t.size());
    t.forLeaves([&](int32_t n) {
        if (!mask[n].any() || poll()) return;
        Interpolant f(g.tree(), vs);
        const LeafT& leaf = *t.leaf[n];
        const auto& vm = leaf.getValueMask();
        for (int wx = 0; wx < 8; ++wx)
            for (uint64_t bits = mask[n].w[wx] & vm.template getWord<uint64_t>(wx); bits; bits &= bits - 1) {
                const int pos = (wx << 6) | __builtin_ctzll(bits);
                const glm::dvec3 p = worldOf(xf, leaf.offsetToGlobalCoord(pos));
                glm::dvec3 x;
                if (!projectToLevel(f, p, 0.0, p, x)) continue;
                if (!feet[n]) feet[n].reset(new openvdb::Vec3f[512]);
                const glm::dvec3 off = x - p;
                feet[n][pos] = openvdb::Vec3f(float(off.x), float(off.y), float(off.z));
                projected[n].w[wx] |= uint64_t(1) << (pos & 63);
                values[n].emplace_back(uint16_t(pos), float(std::copysign(glm::length(off), double(t.data[n][pos]))));
            }
    });
    poll.check();
    t.forLeaves([&](int32_t n) {
        for (auto& [pos, v] : values[n]) {
            const int x = pos >> 6, y = (pos >> 3) & 7, z = pos & 7;
            double best = std::abs(double(v));
            for (int dx = -1; dx <= 1; ++dx)
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dz = -1; dz <= 1; ++dz) {
                        if (!(dx | dy | dz)) continue;
                        const int64_t q = t.reg.at(n, x + dx, y + dy, z + dz);
                        if (q < 0 || !projected[q >> 9].test(int(q & 511))) continue;
                        const openvdb::Vec3f& o = feet[q >> 9][q & 511];
                        best = std::min(best, glm::length(glm::dvec3(dx * vs + o.x(), dy * vs + o.y(), dz * vs + o.z())));
                    }
            v = float(std::copysign(best, double(v)));
        }
    });
    t.forLeaves([&](int32_t n) {
        for (const auto& [pos, v] : values[n]) t.data[n][pos] = v;
    });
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
    // Not for the median: it commutes with the clamping to ±B (a monotone map), so wherever its
    // result is within ±B it is the same as on an unbounded band, for any iterations. B = the
    // result's band suffices: the gradient check below then stops one voxel short of it (its
    // stencil reads the neighbours, within one voxel, so unclamped), and the outermost voxel is
    // the median of distances as it is (no band to grow: 0.03 s of 0.05 s on the r = 0.5 sphere
    // at 1/100 went to growing it by 1.5 voxels).
    const int boxes = filter == SmoothFilter::Gaussian ? 4 : 1; // OpenVDB's Gaussian: 4 box filters
    const double reach = double(iterations) * boxes * width;
    const bool median = filter == SmoothFilter::Median;
    const double hwWork = median ? s.halfWidth : s.halfWidth + reach + 1;
    const double hwIn = double(grid.background()) / vs;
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
    // In place (few voxels): the projection reads the grid as it was and writes after; the
    // check is repeated only around the projected voxels, the rest is unchanged.
    const LeafTable table(g->tree());
    std::vector<LeafBits> bad = badGradientBits(g->tree(), table, nullptr, median ? bgOut - vs : bgOut, 0.01, vs, poll);
    // After the mean filter only the failing voxels themselves are projected (688 on the r = 0.5
    // sphere at 1/100, against 13 k with their neighbours: 1 ms instead of 9; mean ||∇φ| − 1|
    // 0.00061 → 0.00065, vdb_tool's 0.00092); after the Gaussian the neighbours too (projecting
    // only the failing ones left 0.0010 there, no better than vdb_tool's).
    const bool widen = filter != SmoothFilter::Mean;
    for (int round = 0; round < 4 && anyBits(bad); ++round) {
        std::vector<LeafBits> wide;
        if (widen) {
            dilate26(table.reg, bad, wide);
            projectBits(*g, table, wide, poll);
        } else {
            projectBits(*g, table, bad, poll);
            wide = std::move(bad);
        }
        dilate26(table.reg, wide, bad);
        bad = badGradientBits(g->tree(), table, &bad, bgOut - 1.5 * vs, 0.01, vs, poll);
    }
    trimToBand(*g, float(bgOut));
    requireSurface(*g, "the smoothing leaves no surface in the grid");
    return g;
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

// Differential operators on narrow-band level sets (see lskit/operators.h).
//
// One pass over φ's leaves, in parallel, computes every asked operator at once. Per leaf:
//  1. gather φ's values and active states on the leaf padded by the stencil radius into a dense
//     block (one probe per neighbouring leaf, no per-voxel tree traversal);
//  2. for each active voxel, test that every offset of the scheme's support is active (the
//     topology rule of operators.h), else leave the voxel inactive with value 0;
//  3. evaluate the derivatives: OpenVDB's stencils for Central2 / Weno5, lskit's own 4th-order
//     differences of the dense block (in double) for Central4.
// Each voxel's value depends only on φ, never on the order of work, so results are bitwise the
// same for every thread count.
#include "lskit/operators.h"

#include "lskit/error.h"

#include <openvdb/math/Stencils.h>
#include <openvdb/tools/Prune.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <sstream>
#include <stdexcept>

namespace lskit {

namespace {

using openvdb::Coord;
using openvdb::FloatGrid;
using openvdb::FloatTree;
using openvdb::Vec3d;
using openvdb::Vec3f;
using openvdb::Vec3fGrid;
using openvdb::Vec3fTree;
using FloatLeaf = FloatTree::LeafNodeType;
using Vec3fLeaf = Vec3fTree::LeafNodeType;

struct OpInfo {
    Operator op;
    const char* name;
};
constexpr OpInfo kOps[] = {
    {Operator::Gradient, "gradient"},
    {Operator::Normal, "normal"},
    {Operator::Laplacian, "laplacian"},
    {Operator::MeanCurvature, "mean_curvature"},
    {Operator::GaussianCurvature, "gaussian_curvature"},
    {Operator::K1, "k1"},
    {Operator::K2, "k2"},
};

std::string validNames()
{
    std::string s;
    for (const auto& o : kOps) s += std::string(s.empty() ? "" : ", ") + o.name;
    return s;
}

std::string trim(const std::string& s)
{
    const auto b = s.find_first_not_of(" \t");
    if (b == std::string::npos) return {};
    const auto e = s.find_last_not_of(" \t");
    return s.substr(b, e - b + 1);
}

const char* schemeName(Scheme s)
{
    switch (s) {
    case Scheme::Central2: return "central2";
    case Scheme::Weno5: return "weno5";
    case Scheme::Central4: return "central4";
    }
    return "?";
}

/// The support of a scheme: offsets (besides the centre) every operator of that scheme may read.
/// Central2: the 18 face and edge neighbours (CurvatureStencil's 19-point stencil).
/// Weno5: the axes up to ±3 (WenoStencil) plus the edge neighbours (its curvatures and Laplacian
/// are Central2's). Central4: the axes up to ±2 and, in each coordinate plane, the offsets
/// (±1,±1), (±2,±1), (±1,±2) of the mixed derivatives.
std::vector<Coord> supportOffsets(Scheme scheme)
{
    std::vector<Coord> out;
    auto axes = [&](int r) {
        for (int a = 1; a <= r; ++a)
            for (int axis = 0; axis < 3; ++axis)
                for (int sg : {-1, 1}) {
                    Coord c(0, 0, 0);
                    c[axis] = sg * a;
                    out.push_back(c);
                }
    };
    auto planes = [&](int a, int b) {
        const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
        for (const auto& pq : pairs)
            for (int sa : {-1, 1})
                for (int sb : {-1, 1}) {
                    Coord c(0, 0, 0);
                    c[pq[0]] = sa * a;
                    c[pq[1]] = sb * b;
                    out.push_back(c);
                }
    };
    switch (scheme) {
    case Scheme::Central2:
        axes(1);
        planes(1, 1);
        break;
    case Scheme::Weno5:
        axes(3);
        planes(1, 1);
        break;
    case Scheme::Central4:
        axes(2);
        planes(1, 1);
        planes(2, 1);
        planes(1, 2);
        break;
    }
    return out;
}

/// φ's values and active states on one leaf padded by `pad` voxels on every side, as dense
/// arrays indexed ((x + pad)·N + (y + pad))·N + (z + pad), N = 8 + 2·pad, x, y, z ∈ [−pad, 8 + pad).
class Block {
public:
    explicit Block(int pad) : mPad(pad), mN(FloatLeaf::DIM + 2 * pad), mV(std::size_t(mN) * mN * mN), mOn(mV.size())
    {
    }
    int n() const { return mN; }
    int index(int x, int y, int z) const { return ((x + mPad) * mN + (y + mPad)) * mN + (z + mPad); }
    int delta(const Coord& d) const { return (d.x() * mN + d.y()) * mN + d.z(); }
    float value(int i) const { return mV[std::size_t(i)]; }
    bool on(int i) const { return mOn[std::size_t(i)] != 0; }

    template<class Accessor>
    void gather(Accessor& acc, const Coord& origin)
    {
        const int D = int(FloatLeaf::DIM);
        for (int nx = -1; nx <= 1; ++nx)
            for (int ny = -1; ny <= 1; ++ny)
                for (int nz = -1; nz <= 1; ++nz) {
                    if (mPad == 0 && (nx || ny || nz)) continue;
                    int lo[3], hi[3];
                    const int nn[3] = {nx, ny, nz};
                    for (int a = 0; a < 3; ++a) {
                        lo[a] = nn[a] < 0 ? -mPad : nn[a] == 0 ? 0 : D;
                        hi[a] = nn[a] < 0 ? 0 : nn[a] == 0 ? D : D + mPad;
                    }
                    const Coord nOrigin = origin.offsetBy(D * nx, D * ny, D * nz);
                    if (const FloatLeaf* leaf = acc.probeConstLeaf(nOrigin)) {
                        const auto& mask = leaf->valueMask();
                        for (int x = lo[0]; x < hi[0]; ++x)
                            for (int y = lo[1]; y < hi[1]; ++y) {
                                int i = index(x, y, lo[2]);
                                for (int z = lo[2]; z < hi[2]; ++z, ++i) {
                                    const openvdb::Index off =
                                        FloatLeaf::coordToOffset(origin.offsetBy(x, y, z));
                                    mV[std::size_t(i)] = leaf->getValue(off);
                                    mOn[std::size_t(i)] = mask.isOn(off) ? 1 : 0;
                                }
                            }
                    } else {
                        // A tile (or background) covers the whole neighbouring leaf's extent.
                        const float v = acc.getValue(nOrigin);
                        const std::uint8_t o = acc.isValueOn(nOrigin) ? 1 : 0;
                        for (int x = lo[0]; x < hi[0]; ++x)
                            for (int y = lo[1]; y < hi[1]; ++y) {
                                int i = index(x, y, lo[2]);
                                for (int z = lo[2]; z < hi[2]; ++z, ++i) {
                                    mV[std::size_t(i)] = v;
                                    mOn[std::size_t(i)] = o;
                                }
                            }
                    }
                }
    }

private:
    int mPad, mN;
    std::vector<float> mV;
    std::vector<std::uint8_t> mOn;
};

/// What a voxel's derivatives give, in world units.
struct Values {
    Vec3d grad{0.0}; ///< ∇φ
    double lap = 0;  ///< ∇²φ
    double H = 0, K = 0;
};

/// Mean and Gaussian curvature from the gradient g and Hessian h of φ (any consistent units;
/// Goldman 2005 with H = ½∇·n): H = (|g|² tr h − gᵀhg) / (2|g|³), K = gᵀ adj(h) g / |g|⁴.
/// Returns false (and leaves H, K at 0) where |g| vanishes.
bool curvaturesFromDerivatives(const double g[3], const double h[3][3], double& H, double& K)
{
    const double gx = g[0], gy = g[1], gz = g[2];
    const double n2 = gx * gx + gy * gy + gz * gz;
    if (!(n2 > 1e-12)) return false;
    const double hxx = h[0][0], hyy = h[1][1], hzz = h[2][2], hxy = h[0][1], hxz = h[0][2], hyz = h[1][2];
    const double gHg = gx * gx * hxx + gy * gy * hyy + gz * gz * hzz + 2 * (gx * gy * hxy + gx * gz * hxz + gy * gz * hyz);
    const double n = std::sqrt(n2);
    H = (n2 * (hxx + hyy + hzz) - gHg) / (2 * n2 * n);
    const double axx = hyy * hzz - hyz * hyz, ayy = hxx * hzz - hxz * hxz, azz = hxx * hyy - hxy * hxy;
    const double axy = hxz * hyz - hxy * hzz, axz = hxy * hyz - hxz * hyy, ayz = hxy * hxz - hyz * hxx;
    const double gAg =
        gx * gx * axx + gy * gy * ayy + gz * gz * azz + 2 * (gx * gy * axy + gx * gz * axz + gy * gz * ayz);
    K = gAg / (n2 * n2);
    return true;
}

// ------------------------------------------------------------------------------------------------
// Central4's rounding filter (see docs/operators.md, "Order 4 and the float floor").
//
// φ is stored as float, so every value carries a rounding error of at most half an ulp, and the
// compact 4th-order second differences amplify it by ~1/h² (a floor of order 1e-7/h under H and
// K). A second 4th-order estimate of the Hessian, fitted over all 93 voxels with |offset|² ≤ 8
// (max coordinate 2, so the same padding), carries about half that noise but a larger truncation
// error. Per voxel and per quantity Q ∈ {H, K, ∇²φ}, the two estimates are compared: the part of
// their difference D = Q_wide − Q_compact that rounding can explain is bounded by
// B = Σⱼ |∂D/∂φⱼ| · ½ulp(φⱼ) (exact bound to first order, from the stored values themselves).
// |D| ≤ B/2 takes the wide estimate, |D| ≥ B the compact one, linear in between. Where the
// difference is truncation (coarse grids, high curvature) the result is the compact formula's;
// where it is rounding (fine grids) the wide one's. Both are 4th-order consistent, so is any
// blend of them.

/// A centrally symmetric stencil for one Hessian component, in index units: the centre weight
/// and one weight per offset pair ±o (applied to φ(o) + φ(−o)).
struct PairStencil {
    double centre = 0;
    std::vector<double> pair;
};

/// The offsets o of the wide neighbourhood, one of each pair ±o: 0 < |o|² ≤ 8 and o
/// lexicographically positive (46 pairs).
const std::vector<Coord>& widePairs()
{
    static const std::vector<Coord> pairs = [] {
        std::vector<Coord> out;
        for (int x = -2; x <= 2; ++x)
            for (int y = -2; y <= 2; ++y)
                for (int z = -2; z <= 2; ++z) {
                    const int r2 = x * x + y * y + z * z;
                    const bool positive = x > 0 || (x == 0 && (y > 0 || (y == 0 && z > 0)));
                    if (r2 > 0 && r2 <= 8 && positive) out.emplace_back(x, y, z);
                }
        return out;
    }();
    return pairs;
}

using LD = long double;

LD power(LD x, int k)
{
    LD r = 1;
    while (k-- > 0) r *= x;
    return r;
}

/// Solves A x = b (n×n, row-major) by Gaussian elimination with partial pivoting, in place.
void solveDense(std::vector<LD>& A, std::vector<LD>& b, int n)
{
    for (int c = 0; c < n; ++c) {
        int piv = c;
        for (int r = c + 1; r < n; ++r)
            if (std::fabs(A[std::size_t(r) * n + c]) > std::fabs(A[std::size_t(piv) * n + c])) piv = r;
        if (!(std::fabs(A[std::size_t(piv) * n + c]) > 1e-30L)) throw std::logic_error("operators: singular stencil system");
        if (piv != c) {
            for (int k = 0; k < n; ++k) std::swap(A[std::size_t(c) * n + k], A[std::size_t(piv) * n + k]);
            std::swap(b[c], b[piv]);
        }
        for (int r = c + 1; r < n; ++r) {
            const LD f = A[std::size_t(r) * n + c] / A[std::size_t(c) * n + c];
            if (f == 0) continue;
            for (int k = c; k < n; ++k) A[std::size_t(r) * n + k] -= f * A[std::size_t(c) * n + k];
            b[r] -= f * b[c];
        }
    }
    for (int c = n - 1; c >= 0; --c) {
        LD s = b[c];
        for (int k = c + 1; k < n; ++k) s -= A[std::size_t(c) * n + k] * b[k];
        b[c] = s / A[std::size_t(c) * n + c];
    }
}

/// The wide estimate of ∂²φ/∂x_a∂x_b: among the centrally symmetric stencils on the centre and
/// the 46 pairs that are exact for every polynomial of degree ≤ 5 (so 4th-order accurate), the
/// one minimising  Σⱼ wⱼ² + λ Σ_m (Σⱼ wⱼ m(oⱼ) − Σⱼ cⱼ m(oⱼ))²  over the degree-6 monomials m,
/// where c is the compact formula (its h⁴ truncation term is the sum over m): the first term is
/// the rounding noise (variance ∝ Σw²), the second keeps the truncation error near the compact
/// formula's. λ = 0.005 (the sphere's noise and the ellipsoid's truncation both measured in
/// tests/operators_test.cc and docs/operators.md). Computed once, in long double.
PairStencil wideStencil(int a, int b, const PairStencil& compact)
{
    constexpr LD lambda = 0.005L;
    const std::vector<Coord>& pairs = widePairs();
    const int n = 1 + int(pairs.size()); // unknowns: centre, then pairs
    // Point values of a monomial x^i y^j z^k summed over a pair (even monomials only: odd ones
    // vanish on a symmetric stencil, and so does the derivative functional for a, b).
    struct Mono { int i, j, k; };
    std::vector<Mono> hard, soft;
    for (int d = 0; d <= 6; d += 2)
        for (int i = 0; i <= d; ++i)
            for (int j = 0; j <= d - i; ++j) {
                const int k = d - i - j;
                // Every monomial of even degree (x², x y, x³ y z², ...); of odd degree both the
                // moments of a symmetric stencil and the derivative functional vanish.
                (d <= 4 ? hard : soft).push_back({i, j, k});
            }
    auto row = [&](const Mono& m) {
        std::vector<LD> r(std::size_t(n), 0);
        r[0] = (m.i == 0 && m.j == 0 && m.k == 0) ? 1 : 0;
        for (std::size_t q = 0; q < pairs.size(); ++q)
            r[q + 1] = 2 * power(pairs[q].x(), m.i) * power(pairs[q].y(), m.j) * power(pairs[q].z(), m.k);
        return r;
    };
    int alpha[3] = {0, 0, 0};
    ++alpha[a];
    ++alpha[b];
    auto target = [&](const Mono& m) -> LD {
        if (m.i != alpha[0] || m.j != alpha[1] || m.k != alpha[2]) return 0;
        return a == b ? 2 : 1; // ∂²/∂x² x² = 2, ∂²/∂x∂y xy = 1
    };
    // Keep independent hard rows (modified Gram–Schmidt, twice).
    std::vector<std::vector<LD>> Q, keptRows;
    std::vector<LD> keptTargets;
    for (const Mono& m : hard) {
        std::vector<LD> r = row(m), v = r;
        LD n0 = 0;
        for (LD x : v) n0 += x * x;
        for (int pass = 0; pass < 2; ++pass)
            for (const auto& q : Q) {
                LD d = 0;
                for (int j = 0; j < n; ++j) d += q[std::size_t(j)] * v[std::size_t(j)];
                for (int j = 0; j < n; ++j) v[std::size_t(j)] -= d * q[std::size_t(j)];
            }
        LD nv = 0;
        for (LD x : v) nv += x * x;
        if (!(nv > 1e-18L * n0)) continue;
        nv = std::sqrt(nv);
        for (LD& x : v) x /= nv;
        Q.push_back(v);
        keptRows.push_back(r);
        keptTargets.push_back(target(m));
    }
    // KKT system: [G  Rᵀ; R  0] [w; μ] = [λ Sᵀ t; ℓ], G = diag(metric) + λ SᵀS, where the metric
    // counts each pair's weight twice (two voxels).
    const int mh = int(keptRows.size()), N = n + mh;
    std::vector<LD> A(std::size_t(N) * N, 0), rhs(std::size_t(N), 0);
    A[0] = 1;
    for (int j = 1; j < n; ++j) A[std::size_t(j) * N + j] = 2;
    std::vector<LD> cw(static_cast<std::size_t>(n), 0.0L);
    cw[0] = compact.centre;
    for (std::size_t q = 0; q < pairs.size(); ++q) cw[q + 1] = compact.pair[q];
    for (const Mono& m : soft) {
        const std::vector<LD> r = row(m);
        LD t = 0;
        for (int j = 0; j < n; ++j) t += r[std::size_t(j)] * cw[std::size_t(j)];
        for (int i = 0; i < n; ++i) {
            if (r[std::size_t(i)] == 0) continue;
            for (int j = 0; j < n; ++j) A[std::size_t(i) * N + j] += lambda * r[std::size_t(i)] * r[std::size_t(j)];
            rhs[std::size_t(i)] += lambda * r[std::size_t(i)] * t;
        }
    }
    for (int c = 0; c < mh; ++c) {
        for (int j = 0; j < n; ++j) {
            A[std::size_t(n + c) * N + j] = keptRows[std::size_t(c)][std::size_t(j)];
            A[std::size_t(j) * N + n + c] = keptRows[std::size_t(c)][std::size_t(j)];
        }
        rhs[std::size_t(n + c)] = keptTargets[std::size_t(c)];
    }
    solveDense(A, rhs, N);
    PairStencil w;
    w.centre = double(rhs[0]);
    w.pair.resize(pairs.size());
    for (std::size_t q = 0; q < pairs.size(); ++q) w.pair[q] = double(rhs[q + 1]);
    return w;
}

/// Component order of the Hessian stencils: xx, yy, zz, xy, xz, yz.
constexpr int kCompA[6] = {0, 1, 2, 0, 0, 1};
constexpr int kCompB[6] = {0, 1, 2, 1, 2, 2};

/// The compact 4th-order Hessian formulas (docs/operators.md) written on the wide pairs.
PairStencil compactStencil(int a, int b)
{
    const std::vector<Coord>& pairs = widePairs();
    PairStencil w;
    w.pair.assign(pairs.size(), 0.0);
    auto add = [&](Coord o, double v) {
        // Fold o into its pair representative; a symmetric formula gives both members the same weight.
        const bool positive = o.x() > 0 || (o.x() == 0 && (o.y() > 0 || (o.y() == 0 && o.z() > 0)));
        if (!positive) o = Coord(-o.x(), -o.y(), -o.z());
        for (std::size_t q = 0; q < pairs.size(); ++q)
            if (pairs[q] == o) {
                w.pair[q] += v;
                return;
            }
        throw std::logic_error("operators: compact offset outside the wide neighbourhood");
    };
    auto unit = [](int axis, int t) {
        Coord c(0, 0, 0);
        c[axis] = t;
        return c;
    };
    if (a == b) {
        // (−φ₋₂ + 16φ₋₁ − 30φ₀ + 16φ₁ − φ₂) / 12: each pair weight applies to φ(o) + φ(−o).
        w.centre = -30.0 / 12.0;
        add(unit(a, 1), 16.0 / 12.0);
        add(unit(a, 2), -1.0 / 12.0);
    } else {
        // (10·S(1,1) − S(2,1) − S(1,2)) / 24; S(p,q) = φ(p,q) − φ(p,−q) − φ(−p,q) + φ(−p,−q).
        auto S = [&](int p, int q, double v) {
            Coord pp = unit(a, p) + unit(b, q), pm = unit(a, p) + unit(b, -q);
            add(pp, v);  // φ(p,q) and φ(−p,−q)
            add(pm, -v); // φ(p,−q) and φ(−p,q)
        };
        S(1, 1, 10.0 / 24.0);
        S(2, 1, -1.0 / 24.0);
        S(1, 2, -1.0 / 24.0);
    }
    return w;
}

struct WideStencils {
    std::vector<Coord> pairs;
    /// Per component (kComp order) and pair: the wide stencil and wide − compact.
    std::array<std::vector<double>, 6> wide, diff;
    /// Per pair: |Σ of the diagonal components of wide − compact| (the Laplacian's).
    std::vector<double> diffLap;
    std::array<double, 6> wideCentre{}, diffCentre{};
};

const WideStencils& wideStencils()
{
    static const WideStencils s = [] {
        WideStencils w;
        w.pairs = widePairs();
        for (int c = 0; c < 6; ++c) {
            w.wide[std::size_t(c)].assign(w.pairs.size(), 0.0);
            w.diff[std::size_t(c)].assign(w.pairs.size(), 0.0);
        }
        for (int c = 0; c < 6; ++c) {
            const PairStencil cs = compactStencil(kCompA[c], kCompB[c]);
            const PairStencil ws = wideStencil(kCompA[c], kCompB[c], cs);
            w.wideCentre[std::size_t(c)] = ws.centre;
            w.diffCentre[std::size_t(c)] = ws.centre - cs.centre;
            for (std::size_t q = 0; q < w.pairs.size(); ++q) {
                w.wide[std::size_t(c)][q] = ws.pair[q];
                w.diff[std::size_t(c)][q] = ws.pair[q] - cs.pair[q];
            }
        }
        w.diffLap.resize(w.pairs.size());
        for (std::size_t q = 0; q < w.pairs.size(); ++q)
            w.diffLap[q] = std::abs(w.diff[0][q] + w.diff[1][q] + w.diff[2][q]);
        return w;
    }();
    return s;
}

/// Half an ulp of a normal float (its largest rounding error as the nearest float to a real):
/// 2^(e − 24) for |v| ∈ [2^e, 2^(e+1)). 0 for 0 and subnormals, whose absolute error (< 2^-150)
/// is far below anything the operators resolve.
inline double halfUlp(float v)
{
    std::uint32_t bits;
    std::memcpy(&bits, &v, sizeof bits);
    bits &= 0x7f800000u; // the power of two 2^e (sign and mantissa cleared)
    float p;
    std::memcpy(&p, &bits, sizeof p);
    return double(p) * 0x1p-24;
}

/// ∂H/∂hᵢ and ∂K/∂hᵢ for the 6 Hessian components (kComp order; off-diagonal components counted
/// once, i.e. as the symmetric pair) of Goldman's forms in curvaturesFromDerivatives().
void curvatureSensitivities(const double g[3], const double h[3][3], double dH[6], double dK[6])
{
    const double gx = g[0], gy = g[1], gz = g[2];
    const double n2 = gx * gx + gy * gy + gz * gz, n = std::sqrt(n2);
    const double hxx = h[0][0], hyy = h[1][1], hzz = h[2][2], hxy = h[0][1], hxz = h[0][2], hyz = h[1][2];
    const double a = 1 / (2 * n2 * n);
    dH[0] = (n2 - gx * gx) * a;
    dH[1] = (n2 - gy * gy) * a;
    dH[2] = (n2 - gz * gz) * a;
    dH[3] = -2 * gx * gy * a;
    dH[4] = -2 * gx * gz * a;
    dH[5] = -2 * gy * gz * a;
    const double q = 1 / (n2 * n2);
    dK[0] = q * (gy * gy * hzz + gz * gz * hyy - 2 * gy * gz * hyz);
    dK[1] = q * (gx * gx * hzz + gz * gz * hxx - 2 * gx * gz * hxz);
    dK[2] = q * (gx * gx * hyy + gy * gy * hxx - 2 * gx * gy * hxy);
    dK[3] = q * 2 * (-gz * gz * hxy - gx * gy * hzz + gx * gz * hyz + gy * gz * hxz);
    dK[4] = q * 2 * (-gy * gy * hxz + gx * gy * hyz - gx * gz * hyy + gy * gz * hxy);
    dK[5] = q * 2 * (-gx * gx * hyz + gx * gy * hxz + gx * gz * hxy - gy * gz * hxx);
}

/// Weight of the wide estimate given the difference D of the two estimates and the rounding
/// bound B of that difference: 1 for |D| ≤ B/2, 0 for |D| ≥ B, linear in between.
inline double wideWeight(double D, double B)
{
    const double d = std::abs(D);
    if (d <= 0.5 * B) return 1;
    if (d >= B) return 0;
    return (B - d) / (0.5 * B);
}

/// An output grid being filled: its tree and its leaves in φ's leaf order.
struct Slot {
    Operator op;
    FloatTree::Ptr ftree;
    Vec3fTree::Ptr vtree;
    std::vector<FloatLeaf*> fleaves;
    std::vector<Vec3fLeaf*> vleaves;
};

bool isVector(Operator op) { return op == Operator::Gradient || op == Operator::Normal; }

void checkInput(const FloatGrid& phi)
{
    const std::string name = phi.getName().empty() ? std::string("(unnamed)") : "\"" + phi.getName() + "\"";
    if (phi.getGridClass() != openvdb::GRID_LEVEL_SET)
        throw InputError("grid " + name + " is not a level set (grid class "
                         + openvdb::GridBase::gridClassToString(phi.getGridClass())
                         + "); differential operators need a signed-distance level set");
    if (phi.activeVoxelCount() == 0) throw InputError("level set " + name + " is empty (no active voxels)");
    if (!phi.transform().isLinear() || !phi.transform().baseMap()->hasUniformScale())
        throw InputError("level set " + name + " has a non-uniform or non-linear transform ("
                         + phi.transform().mapType() + "); operators need cubic voxels");
}

openvdb::GridPtrVec run(const FloatGrid& phiIn, const std::vector<Operator>& ops, const OperatorSettings& settings)
{
    checkInput(phiIn);
    if (ops.empty()) return {};
    // Narrow-band level sets have no active tiles; if one does, work on a voxelized copy so that
    // every active value lives in a leaf.
    FloatGrid::ConstPtr holder;
    const FloatGrid* phiPtr = &phiIn;
    if (phiIn.tree().hasActiveTiles()) {
        FloatGrid::Ptr copy = phiIn.deepCopy();
        copy->tree().voxelizeActiveTiles();
        holder = copy;
        phiPtr = copy.get();
    }
    const FloatGrid& phi = *phiPtr;
    const Scheme scheme = settings.scheme;
    const double h = phi.voxelSize()[0];
    const openvdb::math::MapBase::ConstPtr map = phi.transform().baseMap();

    bool wantGrad = false, wantLap = false, wantCurv = false;
    for (Operator op : ops) {
        wantGrad = wantGrad || isVector(op);
        wantLap = wantLap || op == Operator::Laplacian;
        wantCurv = wantCurv || (!isVector(op) && op != Operator::Laplacian);
    }

    // Output trees: φ's topology with value 0; voxels are switched off where the stencil does
    // not fit.
    std::vector<const FloatLeaf*> phiLeaves;
    phiLeaves.reserve(phi.tree().leafCount());
    phi.tree().getNodes(phiLeaves);
    std::vector<Slot> slots(ops.size());
    for (std::size_t s = 0; s < ops.size(); ++s) {
        Slot& slot = slots[s];
        slot.op = ops[s];
        if (isVector(ops[s])) {
            slot.vtree = std::make_shared<Vec3fTree>(phi.tree(), Vec3f(0.0f), openvdb::TopologyCopy());
            slot.vleaves.reserve(phiLeaves.size());
            slot.vtree->getNodes(slot.vleaves);
            if (slot.vleaves.size() != phiLeaves.size()) throw std::logic_error("operators: leaf count mismatch");
        } else {
            slot.ftree = std::make_shared<FloatTree>(phi.tree(), 0.0f, openvdb::TopologyCopy());
            slot.fleaves.reserve(phiLeaves.size());
            slot.ftree->getNodes(slot.fleaves);
            if (slot.fleaves.size() != phiLeaves.size()) throw std::logic_error("operators: leaf count mismatch");
        }
    }

    const int pad = stencilRadius(scheme);
    const std::vector<Coord> support = supportOffsets(scheme);
    // Central4's rounding filter: the wide neighbourhood and its stencils (only where a curvature
    // or the Laplacian is asked; the gradient and normal are the compact formulas').
    const bool filter = scheme == Scheme::Central4 && (wantCurv || wantLap);
    const WideStencils* wide = filter ? &wideStencils() : nullptr;
    std::vector<Coord> wideExtra; // wide offsets outside the support
    if (wide)
        for (const Coord& o : wide->pairs)
            for (const Coord& c : {o, Coord(-o.x(), -o.y(), -o.z())})
                if (std::find(support.begin(), support.end(), c) == support.end()) wideExtra.push_back(c);
    bool wantH = false, wantK = false;
    for (Operator op : ops) {
        wantH = wantH || op == Operator::MeanCurvature || op == Operator::K1 || op == Operator::K2;
        wantK = wantK || op == Operator::GaussianCurvature || op == Operator::K1 || op == Operator::K2;
    }

    auto body = [&](const tbb::blocked_range<std::size_t>& range) {
        Block block(pad);
        std::vector<int> deltas;
        for (const Coord& c : support) deltas.push_back(block.delta(c));
        std::vector<int> extraDeltas, pairDeltas;
        // Per-pair scratch of the rounding filter: φ(o) + φ(−o), their rounding bound, a sum.
        std::vector<double> pe(wide ? wide->pairs.size() : 0), pu(pe.size()), ps(pe.size());
        for (const Coord& c : wideExtra) extraDeltas.push_back(block.delta(c));
        if (wide)
            for (const Coord& c : wide->pairs) pairDeltas.push_back(block.delta(c));
        FloatGrid::ConstAccessor acc = phi.getConstAccessor();
        // OpenVDB stencils (each holds its own accessor); created only when used.
        std::unique_ptr<openvdb::math::CurvatureStencil<FloatGrid>> curv;
        std::unique_ptr<openvdb::math::GradStencil<FloatGrid>> grad;
        std::unique_ptr<openvdb::math::WenoStencil<FloatGrid>> weno;
        if (scheme == Scheme::Central2) {
            if (wantCurv) curv = std::make_unique<openvdb::math::CurvatureStencil<FloatGrid>>(phi);
            else grad = std::make_unique<openvdb::math::GradStencil<FloatGrid>>(phi);
        } else if (scheme == Scheme::Weno5) {
            if (wantCurv || wantLap) curv = std::make_unique<openvdb::math::CurvatureStencil<FloatGrid>>(phi);
            if (wantGrad) weno = std::make_unique<openvdb::math::WenoStencil<FloatGrid>>(phi);
        }
        const int N = block.n();
        const int dx1 = N * N, dy1 = N, dz1 = 1;

        for (std::size_t li = range.begin(); li != range.end(); ++li) {
            const FloatLeaf& leaf = *phiLeaves[li];
            const Coord origin = leaf.origin();
            for (const Slot& s : slots) {
                const Coord o = s.ftree ? s.fleaves[li]->origin() : s.vleaves[li]->origin();
                if (o != origin) throw std::logic_error("operators: leaf order mismatch");
            }
            block.gather(acc, origin);
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const openvdb::Index off = it.pos();
                const Coord ijk = it.getCoord();
                const int p = block.index(ijk.x() - origin.x(), ijk.y() - origin.y(), ijk.z() - origin.z());
                bool fits = true;
                for (int d : deltas)
                    if (!block.on(p + d)) {
                        fits = false;
                        break;
                    }
                if (!fits) {
                    for (Slot& s : slots) {
                        if (s.ftree) s.fleaves[li]->setValueOff(off, 0.0f);
                        else s.vleaves[li]->setValueOff(off, Vec3f(0.0f));
                    }
                    continue;
                }

                Values v;
                if (scheme == Scheme::Central4) {
                    auto at = [&](int d) { return double(block.value(p + d)); };
                    const double c0 = at(0);
                    const int step[3] = {dx1, dy1, dz1};
                    double g[3], hs[3][3];
                    for (int a = 0; a < 3; ++a) {
                        const int s = step[a];
                        const double m2 = at(-2 * s), m1 = at(-s), p1 = at(s), p2 = at(2 * s);
                        g[a] = (m2 - 8 * m1 + 8 * p1 - p2) / 12.0;
                        hs[a][a] = (-m2 + 16 * m1 - 30 * c0 + 16 * p1 - p2) / 12.0;
                    }
                    // Mixed derivatives: with S(a,b) = φ(a,b) − φ(a,−b) − φ(−a,b) + φ(−a,−b) in
                    // the plane of two axes, (10·S(1,1) − S(2,1) − S(1,2)) / 24 = φ_uv + O(h⁴):
                    // the h² terms (∝ a³b φ_uuuv + ab³ φ_uvvv) cancel.
                    const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
                    for (const auto& pq : pairs) {
                        const int su = step[pq[0]], sv = step[pq[1]];
                        auto S = [&](int a, int b) {
                            return at(a * su + b * sv) - at(a * su - b * sv) - at(-a * su + b * sv)
                                   + at(-a * su - b * sv);
                        };
                        const double m = (10 * S(1, 1) - S(2, 1) - S(1, 2)) / 24.0;
                        hs[pq[0]][pq[1]] = hs[pq[1]][pq[0]] = m;
                    }
                    if (wantGrad) v.grad = map->applyIJT(Vec3d(g[0], g[1], g[2]));
                    double lap = hs[0][0] + hs[1][1] + hs[2][2];
                    double Hi = 0, Ki = 0;
                    const bool regular = curvaturesFromDerivatives(g, hs, Hi, Ki);
                    bool wideFits = wide != nullptr;
                    for (std::size_t q = 0; wideFits && q < extraDeltas.size(); ++q) wideFits = block.on(p + extraDeltas[q]);
                    if (wideFits) {
                        // The wide estimate and, per quantity, the rounding bound of its
                        // difference to the compact one (see wideStencils()).
                        double dH[6] = {0, 0, 0, 0, 0, 0}, dK[6] = {0, 0, 0, 0, 0, 0};
                        if (regular) curvatureSensitivities(g, hs, dH, dK);
                        const std::size_t np = pairDeltas.size();
                        for (std::size_t q = 0; q < np; ++q) {
                            const float fa = block.value(p + pairDeltas[q]), fb = block.value(p - pairDeltas[q]);
                            pe[q] = double(fa) + double(fb);
                            pu[q] = halfUlp(fa) + halfUlp(fb);
                        }
                        const double u0 = halfUlp(block.value(p));
                        double hw[6];
                        for (int c = 0; c < 6; ++c) {
                            const double* w = wide->wide[std::size_t(c)].data();
                            double s = wide->wideCentre[std::size_t(c)] * c0;
                            for (std::size_t q = 0; q < np; ++q) s += w[q] * pe[q];
                            hw[c] = s;
                        }
                        // Rounding bound of (wide − compact) for the quantity with sensitivities d.
                        auto bound = [&](const double d[6]) {
                            double s0 = 0;
                            for (int c = 0; c < 6; ++c) s0 += d[c] * wide->diffCentre[std::size_t(c)];
                            for (std::size_t q = 0; q < np; ++q) ps[q] = 0;
                            for (int c = 0; c < 6; ++c) {
                                const double* dw = wide->diff[std::size_t(c)].data();
                                const double dc = d[c];
                                for (std::size_t q = 0; q < np; ++q) ps[q] += dc * dw[q];
                            }
                            double b = std::abs(s0) * u0;
                            for (std::size_t q = 0; q < np; ++q) b += std::abs(ps[q]) * pu[q];
                            return b;
                        };
                        const double bH = wantH ? bound(dH) : 0, bK = wantK ? bound(dK) : 0;
                        double bL = 0;
                        if (wantLap) {
                            bL = std::abs(wide->diffCentre[0] + wide->diffCentre[1] + wide->diffCentre[2]) * u0;
                            for (std::size_t q = 0; q < np; ++q) bL += wide->diffLap[q] * pu[q];
                        }
                        double hsw[3][3];
                        for (int c = 0; c < 6; ++c) hsw[kCompA[c]][kCompB[c]] = hsw[kCompB[c]][kCompA[c]] = hw[c];
                        const double lapW = hw[0] + hw[1] + hw[2];
                        if (wantLap) lap += wideWeight(lapW - lap, bL) * (lapW - lap);
                        double Hw = 0, Kw = 0;
                        if (regular && curvaturesFromDerivatives(g, hsw, Hw, Kw)) {
                            if (wantH) Hi += wideWeight(Hw - Hi, bH) * (Hw - Hi);
                            if (wantK) Ki += wideWeight(Kw - Ki, bK) * (Kw - Ki);
                        }
                    }
                    v.lap = lap / (h * h);
                    if (regular) {
                        v.H = Hi / h;
                        v.K = Ki / (h * h);
                    }
                } else {
                    if (curv) {
                        curv->moveTo(ijk);
                        if (wantCurv) {
                            float Hf = 0, Kf = 0;
                            curv->curvatures(Hf, Kf);
                            v.H = Hf;
                            v.K = Kf;
                        }
                        v.lap = curv->laplacian();
                        if (wantGrad && scheme == Scheme::Central2) v.grad = map->applyIJT(Vec3d(curv->gradient()) * h);
                    } else if (grad) {
                        grad->moveTo(ijk);
                        v.lap = grad->laplacian();
                        v.grad = map->applyIJT(Vec3d(grad->gradient()) * h);
                    }
                    if (weno) {
                        weno->moveTo(ijk);
                        // Upwind along the characteristics of the distance field, which leave
                        // the surface: along +∇φ outside (φ > 0), along −∇φ inside.
                        const Vec3f c = weno->gradient();
                        const Vec3f dir = weno->getValue(0) > 0.0f ? c : -c;
                        v.grad = map->applyIJT(Vec3d(weno->gradient(dir)) * h);
                    }
                }

                const double disc = std::sqrt(std::max(v.H * v.H - v.K, 0.0));
                for (Slot& s : slots) {
                    switch (s.op) {
                    case Operator::Gradient: s.vleaves[li]->setValueOnly(off, Vec3f(v.grad)); break;
                    case Operator::Normal: {
                        const double len = v.grad.length();
                        s.vleaves[li]->setValueOnly(off, len > 0 ? Vec3f(v.grad / len) : Vec3f(0.0f));
                        break;
                    }
                    case Operator::Laplacian: s.fleaves[li]->setValueOnly(off, float(v.lap)); break;
                    case Operator::MeanCurvature: s.fleaves[li]->setValueOnly(off, float(v.H)); break;
                    case Operator::GaussianCurvature: s.fleaves[li]->setValueOnly(off, float(v.K)); break;
                    case Operator::K1: s.fleaves[li]->setValueOnly(off, float(v.H + disc)); break;
                    case Operator::K2: s.fleaves[li]->setValueOnly(off, float(v.H - disc)); break;
                    }
                }
            }
        }
    };

    // Batches of leaves, so the interrupt hook is polled on the calling thread only.
    const std::size_t batch = 2048;
    for (std::size_t b = 0; b < phiLeaves.size(); b += batch) {
        if (settings.interrupted && settings.interrupted()) throw Interrupted();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(b, std::min(b + batch, phiLeaves.size()), 8), body);
    }
    if (settings.interrupted && settings.interrupted()) throw Interrupted();

    openvdb::GridPtrVec out;
    for (Slot& s : slots) {
        openvdb::GridBase::Ptr g;
        if (s.vtree) {
            openvdb::tools::pruneInactive(*s.vtree);
            auto vg = Vec3fGrid::create(s.vtree);
            vg->setVectorType(s.op == Operator::Gradient ? openvdb::VEC_COVARIANT : openvdb::VEC_COVARIANT_NORMALIZE);
            g = vg;
        } else {
            openvdb::tools::pruneInactive(*s.ftree);
            g = FloatGrid::create(s.ftree);
        }
        g->setName(operatorName(s.op));
        g->setGridClass(openvdb::GRID_UNKNOWN);
        g->setTransform(phi.transform().copy());
        g->insertMeta("lskit_operator_scheme", openvdb::StringMetadata(schemeName(scheme)));
        g->insertMeta("lskit_source_grid", openvdb::StringMetadata(phiIn.getName()));
        out.push_back(g);
    }
    return out;
}

} // namespace

const char* operatorName(Operator op)
{
    for (const auto& o : kOps)
        if (o.op == op) return o.name;
    return "?";
}

Operator parseOperator(const std::string& name)
{
    const std::string t = trim(name);
    for (const auto& o : kOps)
        if (t == o.name) return o.op;
    throw InputError("unknown grid \"" + name + "\"; known: " + validNames() + " (or all)");
}

std::vector<Operator> allOperators()
{
    std::vector<Operator> out;
    for (const auto& o : kOps) out.push_back(o.op);
    return out;
}

int stencilRadius(Scheme scheme)
{
    switch (scheme) {
    case Scheme::Central2: return 1;
    case Scheme::Weno5: return 3;
    case Scheme::Central4: return 2;
    }
    return 1;
}

double stencilReach(Scheme scheme)
{
    switch (scheme) {
    case Scheme::Central2: return std::sqrt(2.0);
    case Scheme::Weno5: return 3.0;
    case Scheme::Central4: return std::sqrt(5.0);
    }
    return std::sqrt(2.0);
}

int fullCoverageHalfWidth(Scheme scheme) { return int(std::ceil(1.0 + stencilReach(scheme) - 1e-12)); }

Scheme operatorScheme(Scheme scheme, Operator op)
{
    if (scheme == Scheme::Weno5 && op != Operator::Gradient && op != Operator::Normal) return Scheme::Central2;
    return scheme;
}

int fullCoverageHalfWidth(Scheme scheme, const std::vector<Operator>& ops)
{
    int need = 0;
    for (Operator op : ops) need = std::max(need, fullCoverageHalfWidth(operatorScheme(scheme, op)));
    return need;
}

openvdb::GridBase::Ptr computeOperator(const openvdb::FloatGrid& phi, Operator op, const OperatorSettings& settings)
{
    return computeOperators(phi, {op}, settings).at(0);
}

openvdb::GridPtrVec computeOperators(const openvdb::FloatGrid& phi, const std::vector<Operator>& ops,
                                     const OperatorSettings& settings)
{
    if (settings.scheme != Scheme::Weno5) return run(phi, ops, settings);
    // WENO is a gradient scheme: the other operators are Central2's, on Central2's support (issue
    // 12: the same values as --scheme central, and as many of them).
    std::vector<Operator> wenoOps, centralOps;
    for (Operator op : ops) (operatorScheme(Scheme::Weno5, op) == Scheme::Weno5 ? wenoOps : centralOps).push_back(op);
    OperatorSettings central = settings;
    central.scheme = Scheme::Central2;
    const openvdb::GridPtrVec w = wenoOps.empty() ? openvdb::GridPtrVec() : run(phi, wenoOps, settings);
    const openvdb::GridPtrVec c = centralOps.empty() ? openvdb::GridPtrVec() : run(phi, centralOps, central);
    openvdb::GridPtrVec out;
    std::size_t iw = 0, ic = 0;
    for (Operator op : ops) out.push_back(operatorScheme(Scheme::Weno5, op) == Scheme::Weno5 ? w.at(iw++) : c.at(ic++));
    return out;
}

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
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

#include "central4_stencils.h"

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

/// The offsets o of the wide neighbourhood, one of each pair ±o (central4_stencils.h).
std::vector<Coord> widePairs()
{
    std::vector<Coord> out;
    for (const auto& p : central4::kWidePairs) out.emplace_back(p[0], p[1], p[2]);
    return out;
}

/// Component order of the Hessian stencils: xx, yy, zz, xy, xz, yz.
constexpr int kCompA[6] = {0, 1, 2, 0, 0, 1};
constexpr int kCompB[6] = {0, 1, 2, 1, 2, 2};

/// The compact 4th-order Hessian formulas (central4_stencils.h) written on the wide pairs.
PairStencil compactStencil(const std::vector<Coord>& pairs, int a, int b)
{
    using namespace central4;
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
        w.centre = kSecondNumerators[2] / kAxisDenominator;
        add(unit(a, 1), kSecondNumerators[3] / kAxisDenominator);
        add(unit(a, 2), kSecondNumerators[4] / kAxisDenominator);
    } else {
        // (10·S(1,1) − S(2,1) − S(1,2)) / 24; S(p,q) = φ(p,q) − φ(p,−q) − φ(−p,q) + φ(−p,−q).
        auto S = [&](int p, int q, double v) {
            Coord pp = unit(a, p) + unit(b, q), pm = unit(a, p) + unit(b, -q);
            add(pp, v);  // φ(p,q) and φ(−p,−q)
            add(pm, -v); // φ(p,−q) and φ(−p,q)
        };
        S(1, 1, kMixedNumerators[0] / kMixedDenominator);
        S(2, 1, kMixedNumerators[1] / kMixedDenominator);
        S(1, 2, kMixedNumerators[2] / kMixedDenominator);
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
            const PairStencil cs = compactStencil(w.pairs, kCompA[c], kCompB[c]);
            const double* ws = central4::kWidePair[c];
            w.wideCentre[std::size_t(c)] = central4::kWideCentre[c];
            w.diffCentre[std::size_t(c)] = central4::kWideCentre[c] - cs.centre;
            for (std::size_t q = 0; q < w.pairs.size(); ++q) {
                w.wide[std::size_t(c)][q] = ws[q];
                w.diff[std::size_t(c)][q] = ws[q] - cs.pair[q];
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

/// Narrow-band level sets have no active tiles; if one does, the operators work on a voxelized
/// copy (kept in `holder`) so that every active value lives in a leaf.
const FloatGrid& withoutActiveTiles(const FloatGrid& phiIn, FloatGrid::ConstPtr& holder)
{
    if (!phiIn.tree().hasActiveTiles()) return phiIn;
    FloatGrid::Ptr copy = phiIn.deepCopy();
    copy->tree().voxelizeActiveTiles();
    holder = copy;
    return *copy;
}

/// What the asked operators need computed per voxel.
struct Needs {
    bool grad = false, lap = false, curv = false; ///< the gradient, the Laplacian, any curvature
    bool H = false, K = false;                     ///< mean / Gaussian curvature (k1 and k2 need both)
};

Needs needsOf(const std::vector<Operator>& ops)
{
    Needs n;
    for (Operator op : ops) {
        n.grad = n.grad || isVector(op);
        n.lap = n.lap || op == Operator::Laplacian;
        n.curv = n.curv || (!isVector(op) && op != Operator::Laplacian);
        n.H = n.H || op == Operator::MeanCurvature || op == Operator::K1 || op == Operator::K2;
        n.K = n.K || op == Operator::GaussianCurvature || op == Operator::K1 || op == Operator::K2;
    }
    return n;
}

/// Output trees: φ's topology with value 0, one per operator; voxels are switched off where the
/// stencil does not fit.
std::vector<Slot> makeSlots(const FloatGrid& phi, const std::vector<Operator>& ops, std::size_t leafCount)
{
    std::vector<Slot> slots(ops.size());
    for (std::size_t s = 0; s < ops.size(); ++s) {
        Slot& slot = slots[s];
        slot.op = ops[s];
        if (isVector(ops[s])) {
            slot.vtree = std::make_shared<Vec3fTree>(phi.tree(), Vec3f(0.0f), openvdb::TopologyCopy());
            slot.vleaves.reserve(leafCount);
            slot.vtree->getNodes(slot.vleaves);
            if (slot.vleaves.size() != leafCount) throw std::logic_error("operators: leaf count mismatch");
        } else {
            slot.ftree = std::make_shared<FloatTree>(phi.tree(), 0.0f, openvdb::TopologyCopy());
            slot.fleaves.reserve(leafCount);
            slot.ftree->getNodes(slot.fleaves);
            if (slot.fleaves.size() != leafCount) throw std::logic_error("operators: leaf count mismatch");
        }
    }
    return slots;
}

/// Stores one voxel's values into every output leaf.
void storeValues(std::vector<Slot>& slots, std::size_t li, openvdb::Index off, const Values& v)
{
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

/// What every worker reads: φ, the scheme, what to compute, the support and the rounding filter.
struct RunContext {
    const FloatGrid& phi;
    Scheme scheme;
    double h; ///< voxel size, world units
    openvdb::math::MapBase::ConstPtr map;
    Needs need;
    int pad;                    ///< stencil radius, voxels
    std::vector<Coord> support; ///< supportOffsets(scheme)
    /// Central4's rounding filter: the wide neighbourhood and its stencils (only where a
    /// curvature or the Laplacian is asked; the gradient and normal are the compact formulas').
    const WideStencils* wide = nullptr;
    std::vector<Coord> wideExtra; ///< wide offsets outside the support
};

/// Evaluates the operators on a range of φ's leaves (one per TBB task: it owns the dense block,
/// the scratch buffers and OpenVDB's stencils, each with its own accessor).
class LeafWorker {
public:
    LeafWorker(const RunContext& ctx, const std::vector<const FloatLeaf*>& phiLeaves, std::vector<Slot>& slots)
        : c(ctx), mLeaves(phiLeaves), mSlots(slots), mBlock(ctx.pad), mAcc(ctx.phi.getConstAccessor())
    {
        for (const Coord& o : c.support) mDeltas.push_back(mBlock.delta(o));
        for (const Coord& o : c.wideExtra) mExtraDeltas.push_back(mBlock.delta(o));
        if (c.wide) {
            for (const Coord& o : c.wide->pairs) mPairDeltas.push_back(mBlock.delta(o));
            mPe.resize(c.wide->pairs.size());
            mPu.resize(mPe.size());
            mPs.resize(mPe.size());
        }
        if (c.scheme == Scheme::Central2) {
            if (c.need.curv) mCurv = std::make_unique<openvdb::math::CurvatureStencil<FloatGrid>>(c.phi);
            else mGrad = std::make_unique<openvdb::math::GradStencil<FloatGrid>>(c.phi);
        } else if (c.scheme == Scheme::Weno5) {
            if (c.need.curv || c.need.lap) mCurv = std::make_unique<openvdb::math::CurvatureStencil<FloatGrid>>(c.phi);
            if (c.need.grad) mWeno = std::make_unique<openvdb::math::WenoStencil<FloatGrid>>(c.phi);
        }
        const int N = mBlock.n();
        mStep[0] = N * N;
        mStep[1] = N;
        mStep[2] = 1;
    }

    void operator()(const tbb::blocked_range<std::size_t>& range)
    {
        for (std::size_t li = range.begin(); li != range.end(); ++li) leaf(li);
    }

private:
    void leaf(std::size_t li)
    {
        const FloatLeaf& leaf = *mLeaves[li];
        const Coord origin = leaf.origin();
        for (const Slot& s : mSlots) {
            const Coord o = s.ftree ? s.fleaves[li]->origin() : s.vleaves[li]->origin();
            if (o != origin) throw std::logic_error("operators: leaf order mismatch");
        }
        mBlock.gather(mAcc, origin);
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const openvdb::Index off = it.pos();
            const Coord ijk = it.getCoord();
            const int p = mBlock.index(ijk.x() - origin.x(), ijk.y() - origin.y(), ijk.z() - origin.z());
            if (!fits(p)) {
                for (Slot& s : mSlots) {
                    if (s.ftree) s.fleaves[li]->setValueOff(off, 0.0f);
                    else s.vleaves[li]->setValueOff(off, Vec3f(0.0f));
                }
                continue;
            }
            storeValues(mSlots, li, off, c.scheme == Scheme::Central4 ? central4(p) : openvdbStencils(ijk));
        }
    }

    /// The topology rule of operators.h: every offset of the scheme's support is active.
    bool fits(int p) const
    {
        for (int d : mDeltas)
            if (!mBlock.on(p + d)) return false;
        return true;
    }

    double at(int p, int d) const { return double(mBlock.value(p + d)); }

    /// Central4: lskit's 4th-order differences of the dense block, in double, then the rounding
    /// filter where the wide neighbourhood is active.
    Values central4(int p)
    {
        using namespace central4;
        Values v;
        const double c0 = at(p, 0);
        double g[3], hs[3][3];
        for (int a = 0; a < 3; ++a) {
            const int s = mStep[a];
            const double m2 = at(p, -2 * s), m1 = at(p, -s), p1 = at(p, s), p2 = at(p, 2 * s);
            const double* f = kFirstNumerators;
            const double* d = kSecondNumerators;
            g[a] = (f[0] * m2 + f[1] * m1 + f[3] * p1 + f[4] * p2) / kAxisDenominator;
            hs[a][a] = (d[0] * m2 + d[1] * m1 + d[2] * c0 + d[3] * p1 + d[4] * p2) / kAxisDenominator;
        }
        // Mixed derivatives: with S(a,b) = φ(a,b) − φ(a,−b) − φ(−a,b) + φ(−a,−b) in the plane of
        // two axes, (10·S(1,1) − S(2,1) − S(1,2)) / 24 = φ_uv + O(h⁴): the h² terms
        // (∝ a³b φ_uuuv + ab³ φ_uvvv) cancel.
        const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
        for (const auto& pq : pairs) {
            const int su = mStep[pq[0]], sv = mStep[pq[1]];
            auto S = [&](int a, int b) {
                return at(p, a * su + b * sv) - at(p, a * su - b * sv) - at(p, -a * su + b * sv) + at(p, -a * su - b * sv);
            };
            const double* m = kMixedNumerators;
            const double uv = (m[0] * S(1, 1) + m[1] * S(2, 1) + m[2] * S(1, 2)) / kMixedDenominator;
            hs[pq[0]][pq[1]] = hs[pq[1]][pq[0]] = uv;
        }
        if (c.need.grad) v.grad = c.map->applyIJT(Vec3d(g[0], g[1], g[2]));
        double lap = hs[0][0] + hs[1][1] + hs[2][2];
        double Hi = 0, Ki = 0;
        const bool regular = curvaturesFromDerivatives(g, hs, Hi, Ki);
        if (wideFits(p)) roundingFilter(p, c0, g, hs, regular, lap, Hi, Ki);
        v.lap = lap / (c.h * c.h);
        if (regular) {
            v.H = Hi / c.h;
            v.K = Ki / (c.h * c.h);
        }
        return v;
    }

    bool wideFits(int p) const
    {
        if (!c.wide) return false;
        for (int d : mExtraDeltas)
            if (!mBlock.on(p + d)) return false;
        return true;
    }

    /// Central4's rounding filter (see wideStencils()): the wide estimate and, per quantity, the
    /// rounding bound of its difference to the compact one; lap, Hi and Ki (index units) move
    /// towards the wide estimate by wideWeight().
    void roundingFilter(int p, double c0, const double g[3], const double hs[3][3], bool regular, double& lap,
                        double& Hi, double& Ki)
    {
        const WideStencils& wide = *c.wide;
        double dH[6] = {0, 0, 0, 0, 0, 0}, dK[6] = {0, 0, 0, 0, 0, 0};
        if (regular) curvatureSensitivities(g, hs, dH, dK);
        const std::size_t np = mPairDeltas.size();
        for (std::size_t q = 0; q < np; ++q) {
            const float fa = mBlock.value(p + mPairDeltas[q]), fb = mBlock.value(p - mPairDeltas[q]);
            mPe[q] = double(fa) + double(fb);
            mPu[q] = halfUlp(fa) + halfUlp(fb);
        }
        const double u0 = halfUlp(mBlock.value(p));
        double hw[6];
        for (int k = 0; k < 6; ++k) {
            const double* w = wide.wide[std::size_t(k)].data();
            double s = wide.wideCentre[std::size_t(k)] * c0;
            for (std::size_t q = 0; q < np; ++q) s += w[q] * mPe[q];
            hw[k] = s;
        }
        // Rounding bound of (wide − compact) for the quantity with sensitivities d.
        auto bound = [&](const double d[6]) {
            double s0 = 0;
            for (int k = 0; k < 6; ++k) s0 += d[k] * wide.diffCentre[std::size_t(k)];
            for (std::size_t q = 0; q < np; ++q) mPs[q] = 0;
            for (int k = 0; k < 6; ++k) {
                const double* dw = wide.diff[std::size_t(k)].data();
                const double dk = d[k];
                for (std::size_t q = 0; q < np; ++q) mPs[q] += dk * dw[q];
            }
            double b = std::abs(s0) * u0;
            for (std::size_t q = 0; q < np; ++q) b += std::abs(mPs[q]) * mPu[q];
            return b;
        };
        const double bH = c.need.H ? bound(dH) : 0, bK = c.need.K ? bound(dK) : 0;
        double bL = 0;
        if (c.need.lap) {
            bL = std::abs(wide.diffCentre[0] + wide.diffCentre[1] + wide.diffCentre[2]) * u0;
            for (std::size_t q = 0; q < np; ++q) bL += wide.diffLap[q] * mPu[q];
        }
        double hsw[3][3];
        for (int k = 0; k < 6; ++k) hsw[kCompA[k]][kCompB[k]] = hsw[kCompB[k]][kCompA[k]] = hw[k];
        const double lapW = hw[0] + hw[1] + hw[2];
        if (c.need.lap) lap += wideWeight(lapW - lap, bL) * (lapW - lap);
        double Hw = 0, Kw = 0;
        if (regular && curvaturesFromDerivatives(g, hsw, Hw, Kw)) {
            if (c.need.H) Hi += wideWeight(Hw - Hi, bH) * (Hw - Hi);
            if (c.need.K) Ki += wideWeight(Kw - Ki, bK) * (Kw - Ki);
        }
    }

    /// Central2 and Weno5: OpenVDB's stencils.
    Values openvdbStencils(const Coord& ijk)
    {
        Values v;
        const double h = c.h;
        if (mCurv) {
            mCurv->moveTo(ijk);
            if (c.need.curv) {
                // OpenVDB's curvatures are floats, and k1, k2 are computed from these floats.
                // Read them through volatile: GCC 12 at -O3 otherwise keeps the double quotients
                // of the inlined CurvatureStencil::curvatures() in v.H and v.K, which changes k1
                // and k2 in the last bits (seen when run() was split into these functions).
                float mean = 0, gauss = 0;
                mCurv->curvatures(mean, gauss);
                const volatile float Hf = mean, Kf = gauss;
                v.H = Hf;
                v.K = Kf;
            }
            v.lap = mCurv->laplacian();
            if (c.need.grad && c.scheme == Scheme::Central2) v.grad = c.map->applyIJT(Vec3d(mCurv->gradient()) * h);
        } else if (mGrad) {
            mGrad->moveTo(ijk);
            v.lap = mGrad->laplacian();
            v.grad = c.map->applyIJT(Vec3d(mGrad->gradient()) * h);
        }
        if (mWeno) {
            mWeno->moveTo(ijk);
            // Upwind along the characteristics of the distance field, which leave the surface:
            // along +∇φ outside (φ > 0), along −∇φ inside.
            const Vec3f cg = mWeno->gradient();
            const Vec3f dir = mWeno->getValue(0) > 0.0f ? cg : -cg;
            v.grad = c.map->applyIJT(Vec3d(mWeno->gradient(dir)) * h);
        }
        return v;
    }

    const RunContext& c;
    const std::vector<const FloatLeaf*>& mLeaves;
    std::vector<Slot>& mSlots;
    Block mBlock;
    FloatGrid::ConstAccessor mAcc;
    int mStep[3];
    std::vector<int> mDeltas, mExtraDeltas, mPairDeltas;
    // Per-pair scratch of the rounding filter: φ(o) + φ(−o), their rounding bound, a sum.
    std::vector<double> mPe, mPu, mPs;
    std::unique_ptr<openvdb::math::CurvatureStencil<FloatGrid>> mCurv;
    std::unique_ptr<openvdb::math::GradStencil<FloatGrid>> mGrad;
    std::unique_ptr<openvdb::math::WenoStencil<FloatGrid>> mWeno;
};

/// The filled trees as grids: inactive tiles pruned, named after the operator, φ's transform,
/// the scheme and the source grid's name as metadata.
openvdb::GridPtrVec finishGrids(std::vector<Slot>& slots, const FloatGrid& phi, const std::string& sourceName,
                                Scheme scheme)
{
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
        g->insertMeta("lskit_source_grid", openvdb::StringMetadata(sourceName));
        out.push_back(g);
    }
    return out;
}

openvdb::GridPtrVec run(const FloatGrid& phiIn, const std::vector<Operator>& ops, const OperatorSettings& settings)
{
    checkInput(phiIn);
    if (ops.empty()) return {};
    FloatGrid::ConstPtr holder;
    const FloatGrid& phi = withoutActiveTiles(phiIn, holder);
    const Scheme scheme = settings.scheme;
    RunContext ctx{phi, scheme, phi.voxelSize()[0], phi.transform().baseMap(), needsOf(ops), stencilRadius(scheme),
                   supportOffsets(scheme), nullptr, {}};
    if (scheme == Scheme::Central4 && (ctx.need.curv || ctx.need.lap)) {
        ctx.wide = &wideStencils();
        for (const Coord& o : ctx.wide->pairs)
            for (const Coord& w : {o, Coord(-o.x(), -o.y(), -o.z())})
                if (std::find(ctx.support.begin(), ctx.support.end(), w) == ctx.support.end()) ctx.wideExtra.push_back(w);
    }

    std::vector<const FloatLeaf*> phiLeaves;
    phiLeaves.reserve(phi.tree().leafCount());
    phi.tree().getNodes(phiLeaves);
    std::vector<Slot> slots = makeSlots(phi, ops, phiLeaves.size());

    // Batches of leaves, so the interrupt hook is polled on the calling thread only.
    auto body = [&](const tbb::blocked_range<std::size_t>& range) { LeafWorker(ctx, phiLeaves, slots)(range); };
    const std::size_t batch = 2048;
    for (std::size_t b = 0; b < phiLeaves.size(); b += batch) {
        if (settings.interrupted && settings.interrupted()) throw Interrupted();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(b, std::min(b + batch, phiLeaves.size()), 8), body);
    }
    if (settings.interrupted && settings.interrupted()) throw Interrupted();
    return finishGrids(slots, phi, phiIn.getName(), scheme);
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

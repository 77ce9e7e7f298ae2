// SPDX-License-Identifier: Apache-2.0
#include "warp_build.h"

#include "rasterize_kernel.h"

#include "lskit/error.h"
#include "lskit/redistance.h"
#include "redistance_search.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace lskit::detail {

namespace {

constexpr double kPi = 3.14159265358979323846;


/// The closest point of a warped surface to a world point, found in the child's space.
///
/// The warped surface is the image F(S) of the child's zero set S under F = toWorld ∘ W, a smooth
/// map with a closed-form Jacobian J. Its normal at F(c) is J⁻ᵀ∇g(c) (g the child's field), so
/// the foot-point iteration redistance.h runs on the warped field (tangential step toward p,
/// Newton back onto the surface) can run on c instead: the world tangential offset t of p
/// pulled back by J⁻¹ is a step in S's tangent plane, and the projection back onto S uses the
/// child's field only. Each step costs a few child evaluations and one sine and cosine, where the
/// same step on the warped field costs about twenty warped evaluations (each a sine and cosine,
/// the inverse transforms and the child); and the start, the child's own closest point of
/// W⁻¹(p) mapped by F, is already on the surface and within the warp's distortion of the foot.
/// Converges where S is smooth near the foot; across a crease of S (a box's edge) it does not and
/// the caller falls back to redistance.h's footPoint, which solves creases.
class WarpFoot {
public:
    WarpFoot(const Shape& s, double voxelSize)
        : mW(s.warp()), mChild(s.children.front()), mLeaf(mChild.isLeaf() ? &mChild.leaf() : nullptr),
          mBox(sharpBox(mLeaf)), mBoxAligned(mBox && axisAligned(mLeaf->toWorld)),
          mAxisBox(s.warp().kind == Warp::Kind::Twist && mBoxAligned),
          mA(glm::dmat3(s.warp().toWorld.matrix())), mAinv(glm::inverse(mA)),
          mIdentityFrame(s.warp().toWorld.matrix() == glm::dmat4(1.0)), mVs(voxelSize),
          mH(1e-4 * voxelSize / s.warp().toWorld.scale()), mTol(1e-9 * voxelSize / s.warp().toWorld.scale())
    {
        if (mBoxAligned) {
            mBoxCentre = mLeaf->toWorld.apply(mBox->center);
            mBoxHalf = mLeaf->toWorld.scale() * mBox->halfSize;
        }
        if (mAxisBox) {
            const glm::dvec3 o = mBoxCentre, h = mBoxHalf;
            const double rx = std::abs(o.x) + h.x, ry = std::abs(o.y) + h.y;
            mTwistRate = std::abs(mW.amount) * kPi / 180;
            mRhoMax = std::sqrt(rx * rx + ry * ry);
        }
    }

    /// A twist's angle a'·z at one height (its cosine and sine), the reference for twistCosSin.
    struct TwistAngle {
        double z = 0, c = 1, s = 0;
        bool set = false;
    };

    /// Whether this solver applies (twist, bend, taper: smooth maps with a closed-form Jacobian).
    static bool applies(const Warp& w) { return w.kind != Warp::Kind::Elongate; }

    /// Whether twistBoxBound applies (a twist of a sharp box parallel to the child's axes).
    bool hasTwistBoxBound() const { return mAxisBox; }
    /// The rasterizer's culling value (rasterize_kernel.h's bandDistance contract) for a twist of
    /// an axis-aligned sharp box: twistBoxBound with the solid's sign, a lower bound on the
    /// distance. Warp::bandValue (warp.h: the field over the Lipschitz bound near the point) is
    /// never larger inside the box (there twistBoxBound is min(d_x/√(1 + k²), d_y/√(1 + k²), d_z)
    /// and L(B) ≥ √(1 + t²) ≥ √(1 + k²)); outside, where it may be larger at some points, leaving it
    /// out can only rasterize voxels that the search then finds beyond the band (task 12 rasterizes
    /// the same 1,031,142 voxels and its output is unchanged, byte for byte), and its two square
    /// roots were a sixth of the rasterizer's time per voxel.
    double twistBoxBandValue(const glm::dvec3& world, double band) const
    {
        const glm::dvec3 c = toChild(local(world));
        return axisBoxInside(c) ? -twistBoxBound(c, band) : twistBoxBound(c, band);
    }

    /// A world point in the node's frame (the identity frame skipped: the same value).
    glm::dvec3 local(const glm::dvec3& world) const { return mIdentityFrame ? world : mW.toWorld.applyInverse(world); }
    /// For an axis-aligned sharp box child (mBoxAligned): whether c is inside it, i.e. the sign of
    /// its distance (negative where the largest slab excess is; +0 on the surface) without the
    /// primitive's dispatch, its inverse transform or a square root.
    bool axisBoxInside(const glm::dvec3& c) const
    {
        const glm::dvec3 a = glm::abs(c - mBoxCentre) - mBoxHalf;
        return std::max(a.x, std::max(a.y, a.z)) < 0;
    }
    /// The child's point of a world point; for a twist, `angle` (if not null) gets the twist's
    /// angle at that height.
    glm::dvec3 childOf(const glm::dvec3& world, TwistAngle* angle = nullptr) const
    {
        return toChild(local(world), angle);
    }
    /// Warp::toChild, the same value bit for bit; a twist's cosine and sine come from cosSin.
    glm::dvec3 toChild(const glm::dvec3& x, TwistAngle* angle = nullptr) const
    {
        if (mW.kind != Warp::Kind::Twist) return mW.toChild(x);
        const double t = -mW.amount * kPi / 180 * x.z; // as Warp::toChild
        double c, s;
        cosSin(t, c, s);
        if (angle) *angle = {x.z, c, -s, true}; // the forward angle a'·z = −t
        return {c * x.x - s * x.y, s * x.x + c * x.y, x.z};
    }
    /// The node's field at a world point from the child's point c = childOf(world): the same value,
    /// bit for bit, as Shape::evaluate (warp.h's evaluate(): σ_min · g(c) / L) for twist and bend;
    /// taper's field is continued below k_eps (warp.h), so it is evaluated in full.
    double fieldAt(const Shape& s, const glm::dvec3& world, const glm::dvec3& c) const
    {
        if (mW.kind == Warp::Kind::Taper) return s.evaluate(world);
        return mW.toWorld.scale() * g(c) / mW.lipschitz();
    }
    /// A lower bound on the distance (world units) from the world point of child point c to the
    /// warped surface, tighter than the field's, for a twist of a sharp box whose faces are
    /// parallel to the child's axes (placed by a translation and a uniform scale), else 0.
    ///   For a point s of a face at height c_z + δ, rotating both by −a'c_z (an isometry):
    /// |F(c) − F(s)|² = |c_xy − Rz(a'δ) s_xy|² + δ² ≥ (A₀ − k|δ|)₊² + δ², with A₀ the distance in
    /// the xy plane from c_xy to the face's projection (a side face's segment, the top's square),
    /// k = |a'|ρ and ρ ≥ |s_xy| (a rotation by a'δ moves s_xy by at most |a'δ|·ρ); and |δ| ≥ δ₀,
    /// the distance from c_z to the face's height range. The least of that over |δ| ≥ δ₀ is
    /// A₀²/(1 + k²) where its unconstrained minimum δ* = A₀k/(1 + k²) ≥ δ₀, else its value at δ₀;
    /// the bound is the least over the six faces. ρ is the box's largest distance from the z axis,
    /// or |c_xy| + band (local units) when smaller: the result is then a lower bound wherever the
    /// distance is below `band` (a face point s within `band` of the point has
    /// |s_xy| = |F(s)_xy| < |c_xy| + band), and so everywhere (where it is not, the distance is ≥
    /// band, and a bound ≥ band agrees that the point is beyond the band).
    ///   The field's bound is the box's distance over the shear norm of a'·(r₀ + band) (warp.h):
    /// 1.3 on task 12's box, where this is 1.08-1.14 beside the faces and exact above the top and
    /// bottom: a fifth of the band rasterized by the field's bound lies beyond the exact band.
    double twistBoxBound(const glm::dvec3& c, double band) const
    {
        if (!mAxisBox) return 0;
        const double ws = mW.toWorld.scale();
        const glm::dvec3 q = glm::abs(c - mBoxCentre), h = mBoxHalf; // the box in the child's frame
        const glm::dvec3 out = glm::max(q - h, 0.0), d = glm::abs(q - h); // beyond the slabs; from the planes
        const double rho = std::min(mRhoMax, std::sqrt(c.x * c.x + c.y * c.y) + band / ws);
        const double k = mTwistRate * rho;
        // Each face's bound squared (one square root for the least, not one or two per face):
        // A₀²/(1 + k²) where δ* ≥ δ₀, i.e. A₀k ≥ δ₀(1 + k²), else (A₀ − kδ₀)₊² + δ₀².
        const double K = 1 + k * k, invK = 1 / K;
        auto face2 = [k, K, invK](double a02, double d0) {
            if (a02 * k * k >= d0 * d0 * K * K) return a02 * invK;
            const double e = std::max(std::sqrt(a02) - k * d0, 0.0);
            return e * e + d0 * d0;
        };
        // The nearer side face of each pair (x = ±h_x: its segment |y| ≤ h_y; y likewise), and the
        // nearer of top and bottom (A₀: c_xy to the square).
        const double fx = face2(d.x * d.x + out.y * out.y, out.z);
        const double fy = face2(d.y * d.y + out.x * out.x, out.z);
        const double fz = face2(out.x * out.x + out.y * out.y, d.z);
        return ws * std::sqrt(std::min(fz, std::min(fx, fy)));
    }

    /// The foot point (world) of world point `p` on the warped surface, from child point `c`
    /// (any point near S: it is first projected onto S). False when the iteration does not
    /// converge (crease, vanishing gradient).
    /// `seed`: the twist's angle at c's height when known (childOf's), else null.
    bool solve(const glm::dvec3& p, glm::dvec3 c, glm::dvec3& foot, const TwistAngle* seed = nullptr) const
    {
        glm::dvec3 n;
        if (!project(c, n)) return false;
        // The iterates and their child normals, for the crease solve when the iteration does not
        // settle on one sheet.
        constexpr int kIterations = 12;
        constexpr double kTangentialTolerance = 1e-3; // voxels
        glm::dvec3 cs[kIterations], ns[kIterations];
        // The twist's angle: childOf's, or one sine and cosine for the whole iteration (twistCosSin).
        TwistAngle angle = seed ? *seed : TwistAngle{};
        const double tol2 = kTangentialTolerance * mVs * kTangentialTolerance * mVs;
        for (int it = 0; it < kIterations; ++it) {
            glm::dvec3 X;
            glm::dmat3 Jinv;
            mapInverse(c, X, Jinv, angle);
            const glm::dvec3 m = glm::transpose(Jinv) * n; // the world normal (unnormalized)
            // (Relative to n's length: a box's normal outside its faces is the unnormalized
            // offset of c from its foot.)
            const double mm = glm::dot(m, m);
            if (!(mm > 1e-24 * glm::dot(n, n))) return false;
            const glm::dvec3 r = p - X;
            // (r's part along m by one division: no square roots in the loop, whose latency was
            // a quarter of its time.)
            const glm::dvec3 t = r - (glm::dot(r, m) / mm) * m;
            // Done when the tangential offset is below 1e-3 voxel; the foot is then taken as
            // X + t, p's projection onto the tangent plane, and the distance |p − X − t| = |r·m|
            // is short of the true one by about |t|²/(2(ρ + d)) ≤ κ|t|²/2 (ρ, κ: the radius and
            // the curvature of the surface there, d the distance): below 1e-6 · κh voxel, far
            // below float resolution. (redistance.h's search stops at 1e-5 voxel because it takes
            // X itself, long by |t|²/(2d).)
            if (glm::dot(t, t) < tol2) {
                foot = X + t;
                return true;
            }
            cs[it] = c;
            ns[it] = n;
            c += Jinv * t; // in S's tangent plane at c (n · J⁻¹t = m · t · |m| = 0)
            // Still on S (a flat sheet: the step stays on it): the normal is the same, one
            // evaluation instead of a projection's four. (On a curved sheet |g| < tol only after
            // a step so small that the normal turns by less than 1e-6.)
            // (A box: its closed-form projection, cheaper than one evaluation of its field.)
            if (mBox) {
                boxFoot(c, n);
                continue;
            }
            const double v = g(c);
            if (!(std::abs(v) < mTol) && !project(c, v, n)) return false;
        }
        return creaseFoot(p, cs, ns, kIterations, foot);
    }

private:
    /// std::cos(t) and std::sin(t), remembered per thread in 16 slots keyed by t's bits (a pure
    /// function of t, so never stale): a leaf's voxels share 8 heights, so the rasterizer's and
    /// the first pass's child points of a twist take one sine and cosine per height and leaf, not
    /// one per voxel (they were a tenth of the build).
    static void cosSin(double t, double& c, double& s)
    {
        struct Slot {
            std::uint64_t bits = ~std::uint64_t(0); // a NaN's pattern: no t of a finite height
            double c = 1, s = 0;
        };
        static thread_local Slot slots[16];
        std::uint64_t b;
        std::memcpy(&b, &t, sizeof b);
        Slot& e = slots[(b * 0x9E3779B97F4A7C15ull) >> 60];
        if (e.bits != b) {
            e.bits = b;
            e.c = std::cos(t);
            e.s = std::sin(t);
        }
        c = e.c;
        s = e.s;
    }
    /// True when the affine map is a translation and a uniform scale (no rotation or reflection).
    static bool axisAligned(const Affine& m)
    {
        const glm::dmat4& a = m.matrix();
        const double s = m.scale();
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                if (std::abs(a[i][j] - (i == j ? s : 0.0)) > 1e-12 * s) return false;
        return m.isSimilarity();
    }
    /// The leaf's box when it is a sharp one (no rounding) placed by a similarity, else null.
    static const Box* sharpBox(const PlacedPrimitive* leaf)
    {
        const Box* b = leaf && leaf->toWorld.isSimilarity() ? std::get_if<Box>(&leaf->primitive) : nullptr;
        return b && b->rounding == 0 ? b : nullptr;
    }
    /// The child's field (a leaf's directly: most of the search's time is these calls).
    double g(const glm::dvec3& c) const { return mLeaf ? mLeaf->distance(c) : mChild.evaluate(c); }
    /// The child's gradient at c, where its field is v, by forward differences (three
    /// evaluations, not central differences' six: the step, 1e-4 voxel, makes their error
    /// ~1e-4 voxel × the child's curvature, which tilts the normal by that angle, far below what
    /// the foot's position or the distance would show).
    glm::dvec3 grad(const glm::dvec3& c, double v) const
    {
        const double h = mH;
        return glm::dvec3(g(c + glm::dvec3(h, 0, 0)) - v, g(c + glm::dvec3(0, h, 0)) - v, g(c + glm::dvec3(0, 0, h)) - v) / h;
    }
    /// The same by central differences (six evaluations), for the crease solve.
    glm::dvec3 gradCentral(const glm::dvec3& c) const
    {
        const double h = mH;
        return glm::dvec3(g(c + glm::dvec3(h, 0, 0)) - g(c - glm::dvec3(h, 0, 0)),
                          g(c + glm::dvec3(0, h, 0)) - g(c - glm::dvec3(0, h, 0)),
                          g(c + glm::dvec3(0, 0, h)) - g(c - glm::dvec3(0, 0, h))) / (2 * h);
    }
    /// A box child (mBox): c ← its closest point on S and n its outward normal there (at an edge
    /// or a corner, seen from outside, the direction from the foot to c; a unit vector, but for an
    /// axis-aligned box outside its faces, where it is the offset itself: no caller uses the
    /// length, and its square root and division were a sixth of the iteration's latency), in closed form: one
    /// evaluation's cost where the Newton projection takes four to eight, and exact at the box's
    /// edges, where a forward difference within its step of the edge straddles it (its length is
    /// then wrong and Newton steps bounce across the face: 0.3 % of a twisted box's band, the
    /// voxels outside its edges, fell back to redistance.h's footPoint, 40 % of the first pass).
    void boxFoot(glm::dvec3& c, glm::dvec3& n) const
    {
        if (mBoxAligned) {
            // Parallel to the child's axes: the same in the child's frame, with no transforms
            // (three quarters of this function's arithmetic), n of the same direction.
            const glm::dvec3 q = c - mBoxCentre, h = mBoxHalf;
            const glm::dvec3 a = glm::abs(q) - h;
            if (a.x > 0 || a.y > 0 || a.z > 0) {
                const glm::dvec3 f = glm::clamp(q, -h, h);
                n = q - f; // not normalized: the iteration's steps do not depend on its length
                c = mBoxCentre + f;
            } else {
                const int i = a.x >= a.y && a.x >= a.z ? 0 : a.y >= a.z ? 1 : 2;
                n = glm::dvec3(0.0);
                n[i] = q[i] < 0 ? -1.0 : 1.0;
                c[i] = mBoxCentre[i] + (q[i] < 0 ? -h[i] : h[i]);
            }
            return;
        }
        const Affine& m = mLeaf->toWorld;
        const glm::dvec3 q = m.applyInverse(c) - mBox->center, h = mBox->halfSize;
        const glm::dvec3 a = glm::abs(q) - h;
        glm::dvec3 f, nl;
        if (a.x > 0 || a.y > 0 || a.z > 0) {
            f = glm::clamp(q, -h, h);
            nl = q - f;
            nl /= glm::length(nl);
        } else {
            // Inside (or on S): the nearest face, the one of the largest a.
            const int i = a.x >= a.y && a.x >= a.z ? 0 : a.y >= a.z ? 1 : 2;
            f = q;
            f[i] = q[i] < 0 ? -h[i] : h[i];
            nl = glm::dvec3(0.0);
            nl[i] = q[i] < 0 ? -1.0 : 1.0;
        }
        c = m.apply(f + mBox->center);
        n = m.applyLinear(nl); // a similarity: still normal to S (its length does not matter)
    }
    /// For a box child: whether c, a point of one of its edges or corners (F(c) = p − r), is p's
    /// foot point to first order: moving from c along S in any direction takes F(c) no nearer.
    /// The directions along S from an edge point are the edge's and, into each of its two faces,
    /// the other face's inward normal; from a corner the three edges' (they span the faces'
    /// directions): r · J u ≤ 0 for each, u = −sign(q_k) e_k for each axis k where c is on a face
    /// (|q_k| = h_k, q the box's own coordinates). False at a point on one face only (no such
    /// direction lies along S there). The crease solve can end on the wrong edge of a corner (the
    /// two sheets it took are another edge's) or on an edge where p's foot is on a face beside it.
    bool boxEdgeIsFoot(const glm::dvec3& c, const glm::dvec3& r, const glm::dmat3& J) const
    {
        const Affine& m = mLeaf->toWorld;
        const glm::dvec3 q = m.applyInverse(c) - mBox->center, h = mBox->halfSize;
        const double on = 1e3 * mTol / m.scale(); // on a face plane, box units
        const double tol = 1e-3 * mVs;              // world units along a unit direction
        int active = 0, free = -1;
        for (int k = 0; k < 3; ++k) {
            if (!(std::abs(q[k]) > h[k] - on)) {
                free = k;
                continue;
            }
            ++active;
            glm::dvec3 e(0.0);
            e[k] = q[k] < 0 ? 1.0 : -1.0; // into the box: along the other face(s) at c
            const glm::dvec3 u = J * m.applyLinear(e);
            if (glm::dot(r, u) > tol * glm::length(u)) return false;
        }
        if (active == 2) {
            // Along the edge, both ways.
            glm::dvec3 e(0.0);
            e[free] = 1.0;
            const glm::dvec3 u = J * m.applyLinear(e);
            if (std::abs(glm::dot(r, u)) > tol * glm::length(u)) return false;
        }
        return active >= 2;
    }
    /// For a box child: p's foot on the edge of S nearest the child point c0 (the edge of its two
    /// faces nearest it), by Gauss–Newton along the edge, clamped to its ends (its corners); true
    /// when that point passes boxEdgeIsFoot.
    bool boxEdgeFoot(const glm::dvec3& p, const glm::dvec3& c0, glm::dvec3& foot) const
    {
        const Affine& m = mLeaf->toWorld;
        const glm::dvec3 q0 = m.applyInverse(c0) - mBox->center, h = mBox->halfSize;
        const glm::dvec3 a = glm::abs(q0) - h;
        // The free axis: the one farthest inside its faces (smallest a).
        const int k = a.x <= a.y && a.x <= a.z ? 0 : a.y <= a.z ? 1 : 2;
        glm::dvec3 q;
        for (int i = 0; i < 3; ++i) q[i] = i == k ? std::clamp(q0[i], -h[i], h[i]) : (q0[i] < 0 ? -h[i] : h[i]);
        glm::dvec3 ek(0.0);
        ek[k] = 1.0;
        const glm::dvec3 dk = m.applyLinear(ek); // d(child point)/d(q_k)
        glm::dvec3 c, X;
        glm::dmat3 J;
        for (int it = 0; it < 12; ++it) {
            c = m.apply(q + mBox->center);
            map(c, X, J);
            const glm::dvec3 v = J * dk;
            const double s = std::clamp(q[k] + glm::dot(v, p - X) / glm::dot(v, v), -h[k], h[k]);
            const double moved = std::abs(s - q[k]) * glm::length(v);
            q[k] = s;
            if (moved < 1e-5 * mVs) break;
        }
        c = m.apply(q + mBox->center);
        map(c, X, J);
        if (!boxEdgeIsFoot(c, p - X, J)) return false;
        foot = X;
        return true;
    }
    /// The foot on a crease of S (two sheets meeting at an angle: a box's edge), where the smooth
    /// iteration alternates between the sheets. The two iterates whose normals differ most stand
    /// for the sheets; their tangent planes meet in a line of the child's space (the crease itself
    /// for flat sheets), and the foot is the point F(c(s)) of its image nearest p: Gauss–Newton in
    /// s. Accepted only if c lies on S (|g| within 1e-6 voxel: exact for flat sheets; curved ones
    /// are left to the caller's fallback).
    bool creaseFoot(const glm::dvec3& p, const glm::dvec3* cs, const glm::dvec3* ns, int count, glm::dvec3& foot) const
    {
        // The pairs of iterates whose normals differ most (by more than 8°), most different
        // first: next to a box's corner the iterates visit three faces and the pair decides which
        // edge is solved, so the next pairs are tried when a box's foot fails boxEdgeIsFoot.
        constexpr int kPairs = 4;
        int pa[kPairs], pb[kPairs];
        double pd[kPairs];
        int pairs = 0;
        glm::dvec3 nn[16];
        for (int i = 0; i < count; ++i) nn[i] = glm::normalize(ns[i]);
        for (int i = 0; i < count; ++i)
            for (int j = i + 1; j < count; ++j) {
                const double d = glm::dot(nn[i], nn[j]);
                if (!(d < 0.99)) continue;
                // Skip a pair of the same two sheets as one kept (both normals within 1e-6).
                bool same = false;
                for (int k = 0; k < pairs && !same; ++k)
                    same = (glm::dot(nn[i], nn[pa[k]]) > 1 - 1e-6 && glm::dot(nn[j], nn[pb[k]]) > 1 - 1e-6) ||
                           (glm::dot(nn[i], nn[pb[k]]) > 1 - 1e-6 && glm::dot(nn[j], nn[pa[k]]) > 1 - 1e-6);
                if (same) continue;
                int at;
                if (pairs < kPairs) at = pairs++;
                else if (d < pd[kPairs - 1]) at = kPairs - 1;
                else continue;
                while (at > 0 && d < pd[at - 1]) {
                    pa[at] = pa[at - 1];
                    pb[at] = pb[at - 1];
                    pd[at] = pd[at - 1];
                    --at;
                }
                pa[at] = i;
                pb[at] = j;
                pd[at] = d;
            }
        // A box: the edges nearest the last iterates, solved along the edge itself (the tangent
        // planes of two iterates' normals need not meet in it: next to an edge's end an iterate's
        // normal is the direction from the other edge), then the corner.
        if (mBox)
            for (int i = count - 1; i >= std::max(0, count - 4); --i)
                if (boxEdgeFoot(p, cs[i], foot)) return true;
        // Other children: the most different pair, as before.
        if (!mBox && pairs > 0 && creaseLine(p, cs, ns, count, pa[0], pb[0], foot)) return true;
        // A box's corner, when the iterates alternate between two of its edges right next to it
        // (each projection lands on an edge, never on the corner): the corner nearest the last
        // iterate, if it is the foot.
        if (mBox) {
            const Affine& m = mLeaf->toWorld;
            const glm::dvec3 q = m.applyInverse(cs[count - 1]) - mBox->center, h = mBox->halfSize;
            const glm::dvec3 c = m.apply(glm::dvec3(q.x < 0 ? -h.x : h.x, q.y < 0 ? -h.y : h.y, q.z < 0 ? -h.z : h.z) +
                                         mBox->center);
            glm::dvec3 X;
            glm::dmat3 J;
            map(c, X, J);
            if (boxEdgeIsFoot(c, p - X, J)) {
                foot = X;
                return true;
            }
        }
        return false;
    }
    /// creaseFoot's solve for the sheets of iterates ia and ib.
    bool creaseLine(const glm::dvec3& p, const glm::dvec3* cs, const glm::dvec3* ns, int count, int ia, int ib,
                    glm::dvec3& foot) const
    {
        // The two sheets' normals again by central differences: next to the crease a forward
        // difference can reach across it, and a tilted plane moves the foot along the crease
        // (by 1e-3 voxel above a twisted cylinder's rim).
        // (A box's normals are exact already: at an edge point, where the closed form gives the
        // direction of the voxel's child point from it, central differences see both sheets.)
        const glm::dvec3 ga = mBox ? ns[ia] : gradCentral(cs[ia]), gb = mBox ? ns[ib] : gradCentral(cs[ib]);
        if (!(glm::length(ga) > 1e-12) || !(glm::length(gb) > 1e-12)) return false;
        const glm::dvec3 na = glm::normalize(ga), nb = glm::normalize(gb);
        glm::dvec3 tau = glm::cross(na, nb);
        const double tl = glm::length(tau);
        if (!(tl > 1e-6)) return false;
        tau /= tl;
        // The point of the line nearest the last iterate: c = c_ref + α n_a + β n_b on both planes.
        const glm::dvec3 cref = cs[count - 1];
        const double ab = glm::dot(na, nb), ea = glm::dot(na, cref - cs[ia]), eb = glm::dot(nb, cref - cs[ib]);
        const double det = 1 - ab * ab;
        glm::dvec3 c = cref + ((-ea + ab * eb) / det) * na + ((-eb + ab * ea) / det) * nb;
        for (int it = 0; it < 12; ++it) {
            glm::dvec3 X;
            glm::dmat3 J;
            map(c, X, J);
            const glm::dvec3 v = J * tau, r = p - X;
            const double ds = glm::dot(v, r) / glm::dot(v, v);
            c += ds * tau;
            if (std::abs(ds) * glm::length(v) < 1e-5 * mVs) {
                const double gc = g(c);
                if (!(std::abs(gc) < 1e3 * mTol)) {
                    // The line's nearest point is off S: the crease ends (a box's corner, where a
                    // third sheet meets it) and the foot is its end, the closest point of S to c
                    // (on the line beyond the corner: the corner itself). Closed-form for a box;
                    // other children fall back to the caller's search.
                    if (!mBox) return false;
                    glm::dvec3 nv;
                    boxFoot(c, nv);
                }
                map(c, X, J);
                if (mBox && !boxEdgeIsFoot(c, p - X, J)) return false;
                foot = X;
                return true;
            }
        }
        return false;
    }
    /// Newton steps onto g = 0 (one step for a distance near a smooth sheet); `n` the child's
    /// gradient at the result.
    bool project(glm::dvec3& c, glm::dvec3& n) const
    {
        return project(c, g(c), n);
    }
    /// The same from c where the child's field is v.
    bool project(glm::dvec3& c, double v, glm::dvec3& n) const
    {
        if (mBox) {
            boxFoot(c, n);
            return true;
        }
        for (int i = 0; i < 12; ++i) {
            n = grad(c, v);
            if (std::abs(v) < mTol) return true;
            const double g2 = glm::dot(n, n);
            if (!(g2 > 1e-24)) return false;
            c -= (v / g2) * n;
            v = g(c);
        }
        if (!(std::abs(v) < mTol)) return false;
        n = grad(c, v);
        return true;
    }
    /// The cosine and sine of a twist's angle a'·z: from the reference `r` by the angle-addition
    /// formulas when the angle differs from its by less than 0.05 rad (the iteration's steps are a
    /// few voxels: a'·δz ≲ 0.02 on task 12), with the difference's cosine and sine by their Taylor
    /// series (to δ⁸ and δ⁹: the next terms are below 1e-19 of the value), else by std::cos and
    /// std::sin, which then become the reference. Within a few units in the last place of
    /// std::cos/sin, and a third of the search's sines and cosines.
    void twistCosSin(double z, TwistAngle& r, double& cs, double& sn) const
    {
        const double a = mW.amount * kPi / 180;
        if (r.set) {
            const double d = a * (z - r.z);
            if (std::abs(d) < 0.05) {
                const double d2 = d * d;
                const double cd = 1 + d2 * (-1.0 / 2 + d2 * (1.0 / 24 + d2 * (-1.0 / 720 + d2 * (1.0 / 40320))));
                const double sd = d * (1 + d2 * (-1.0 / 6 + d2 * (1.0 / 120 + d2 * (-1.0 / 5040 + d2 * (1.0 / 362880)))));
                cs = r.c * cd - r.s * sd;
                sn = r.s * cd + r.c * sd;
                return;
            }
        }
        const double t = a * z;
        cs = std::cos(t);
        sn = std::sin(t);
        r = {z, cs, sn, true};
    }
    /// map() and the inverse of J: for a twist in closed form (J = A·Jw with Jw = [Rz(t) | v; 0 1],
    /// v = a'(−x_y, x_x), so Jw⁻¹ = [Rz(−t) | a'(c_y, −c_x); 0 1] and J⁻¹ = Jw⁻¹A⁻¹), with the
    /// angle from twistCosSin; otherwise glm::inverse.
    /// (Not J itself: the iteration needs only J⁻¹. A frame that is the identity is skipped.)
    void mapInverse(const glm::dvec3& c, glm::dvec3& X, glm::dmat3& Jinv, TwistAngle& angle) const
    {
        if (mW.kind != Warp::Kind::Twist) {
            glm::dmat3 J;
            map(c, X, J);
            Jinv = glm::inverse(J);
            return;
        }
        const double a = mW.amount * kPi / 180;
        double cs, sn;
        twistCosSin(c.z, angle, cs, sn);
        const glm::dvec3 x(cs * c.x - sn * c.y, sn * c.x + cs * c.y, c.z);
        const glm::dmat3 jwInv(glm::dvec3(cs, -sn, 0), glm::dvec3(sn, cs, 0), glm::dvec3(a * c.y, -a * c.x, 1));
        if (mIdentityFrame) {
            X = x;
            Jinv = jwInv;
        } else {
            X = mW.toWorld.apply(x);
            Jinv = jwInv * mAinv;
        }
    }
    /// F(c) (world) and its Jacobian ∂F/∂c.
    void map(const glm::dvec3& c, glm::dvec3& X, glm::dmat3& J) const
    {
        glm::dvec3 x = c;
        glm::dmat3 jw(1.0);
        switch (mW.kind) {
        case Warp::Kind::Twist: {
            const double a = mW.amount * kPi / 180, t = a * c.z, cs = std::cos(t), sn = std::sin(t);
            x = glm::dvec3(cs * c.x - sn * c.y, sn * c.x + cs * c.y, c.z);
            jw = glm::dmat3(glm::dvec3(cs, sn, 0), glm::dvec3(-sn, cs, 0), glm::dvec3(-a * x.y, a * x.x, 1));
            break;
        }
        case Warp::Kind::Bend: {
            const double R = mW.amount, th = c.x / R, rho = R - c.y, cs = std::cos(th), sn = std::sin(th);
            x = glm::dvec3(rho * sn, R - rho * cs, c.z);
            jw = glm::dmat3(glm::dvec3(rho / R * cs, rho / R * sn, 0), glm::dvec3(-sn, cs, 0), glm::dvec3(0, 0, 1));
            break;
        }
        case Warp::Kind::Taper: {
            const double s = mW.amount, k = 1 + s * c.z;
            x = glm::dvec3(k * c.x, k * c.y, c.z);
            jw = glm::dmat3(glm::dvec3(k, 0, 0), glm::dvec3(0, k, 0), glm::dvec3(s * c.x, s * c.y, 1));
            break;
        }
        case Warp::Kind::Elongate: x = mW.fromChild(c); break; // not used (applies() is false)
        }
        X = mW.toWorld.apply(x);
        J = mA * jw;
    }

    const Warp& mW;
    const Shape& mChild;
    const PlacedPrimitive* mLeaf; ///< the child when it is a leaf
    /// The child when it is a sharp box placed by a similarity: its closest point is closed-form.
    const Box* mBox;
    /// mBox with its faces parallel to the child's axes (placed by a translation and a uniform
    /// scale): its centre and half sizes in the child's frame.
    bool mBoxAligned;
    glm::dvec3 mBoxCentre{0.0}, mBoxHalf{0.0};
    /// A twist of such a box (twistBoxBound applies).
    bool mAxisBox;
    double mTwistRate = 0, mRhoMax = 0; ///< |a'| (radians per unit height); the box's largest distance from the z axis
    glm::dmat3 mA;   ///< the linear part of toWorld
    glm::dmat3 mAinv; ///< its inverse
    bool mIdentityFrame; ///< toWorld is the identity (the node has no transform)
    double mVs;      ///< voxel size, world units
    double mH, mTol; ///< difference step and zero-set tolerance, child units
};

/// The rasterizer's function for a warp node: bandDistance() divides by the Lipschitz bound over
/// the ball the culling asks about (see warp.h), operator() is the node's field; for a twist of a box WarpFoot's tighter bound
/// (twistBoxBandValue).
struct WarpedField {
    const Shape& s;
    const WarpFoot& foot;
    double operator()(const glm::dvec3& p) const { return s.evaluate(p); }
    double bandDistance(const glm::dvec3& p, double band) const
    {
        if (foot.hasTwistBoxBound()) return foot.twistBoxBandValue(p, band);
        const Shape& c = s.children.front();
        return s.warp().bandValue(p, band, [&c](const glm::dvec3& q) { return c.evaluate(q); });
    }
};

/// redistanceToField (redistance.h) for a warp node: the same two passes
/// (redistance_search.h), with WarpFoot as the foot-point search, and redistance.h's footPoint
/// where WarpFoot does not converge from the voxel's centre.
void redistanceWarp(openvdb::FloatGrid& grid, const Shape& s, double halfWidth,
                    const std::function<bool()>& interrupted, const std::function<void(double)>& progress)
{
    const double vs = grid.voxelSize()[0];
    const WarpFoot solver(s, vs);
    const double band = double(bandBackground(vs, halfWidth)); // the first pass's band
    // The first pass takes a voxel's value from the grid (gridIsBound): the rasterized
    // WarpedField::bandDistance, a lower bound on the distance with its sign, below the band at
    // every active voxel, so the pass searches every one of them (evaluating the field below
    // there skipped none for bend and taper, whose rasterized bound is at least the field's).
    // That evaluation was a tenth of the redistancing's time on a twisted box; the field is now
    // evaluated only where no foot is found, for f/|∇f|.
    const Field field = [&s, &solver, band](const glm::dvec3& p) {
        const glm::dvec3 c = solver.childOf(p);
        const double f = solver.fieldAt(s, p, c);
        // Both are lower bounds on the distance with its sign: the larger skips more searches.
        return std::copysign(std::max(std::abs(f), solver.twistBoxBound(c, band)), f);
    };
    const Field plainField = [&s](const glm::dvec3& x) { return s.evaluate(x); };
    FootSearch search{
        [&](const glm::dvec3& p, glm::dvec3& x) {
            WarpFoot::TwistAngle angle;
            const glm::dvec3 c = solver.childOf(p, &angle);
            return solver.solve(p, c, x, angle.set ? &angle : nullptr) || footPoint(plainField, p, vs, x);
        },
        [&](const glm::dvec3& p, const glm::dvec3& seed, glm::dvec3& x) {
            WarpFoot::TwistAngle angle;
            const glm::dvec3 c = solver.childOf(seed, &angle);
            return solver.solve(p, c, x, angle.set ? &angle : nullptr);
        }};
    search.gridIsBound = true;
    redistanceWithSearch(grid, field, search, halfWidth, interrupted, progress);
}

} // namespace

openvdb::FloatGrid::Ptr buildWarp(const Shape& s, const RasterSettings& settings,
                                  const std::function<void(double)>& progress)
{
    const WarpFoot solver(s, settings.voxelSize);
    const WarpedField f{s, solver};
    openvdb::FloatGrid::Ptr g = rasterizeFunction(f, s.bounds(), settings);
    if (!s.warp().needsRedistance()) {
        if (progress) progress(1.0);
    } else if (WarpFoot::applies(s.warp())) {
        redistanceWarp(*g, s, settings.halfWidth, settings.interrupted, progress);
    } else {
        redistanceToField(*g, [&s](const glm::dvec3& x) { return s.evaluate(x); }, settings.halfWidth,
                          settings.interrupted, progress);
    }
    return g;
}

} // namespace lskit::detail

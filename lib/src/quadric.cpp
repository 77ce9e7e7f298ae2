// SPDX-License-Identifier: Apache-2.0
// quadric.cpp — lskit::Quadric: validation, canonical form, exact closest point, curvature.
//
// Closest point, the method
// -------------------------
// Once, in the constructor: diagonalise Q₃ₓ₃ = Σ λᵢ eᵢeᵢᵀ (cyclic Jacobi, double) and move the
// origin so that, with z = R(x − x0) (R's rows are the eᵢ),
//     f = Σ λᵢ zᵢ² + 2 Σ bᵢ zᵢ + γ,
// where bᵢ = 0 on every axis with λᵢ ≠ 0 (completing the square) and, inside the zero eigenspace,
// the basis is rotated so that the linear part lies along one axis k; if it is non-zero the
// constant is absorbed into z_k (γ = 0). This is the classical canonical form: ellipsoids and
// hyperboloids (Σλz² + γ), cones (γ = 0), cylinders and plane pairs (some λ = 0, b = 0),
// paraboloids and planes (b_k ≠ 0, γ = 0).
//
// Per query q (in that frame): the nearest surface point z satisfies z − q + t(Λz + b) = 0, i.e.
//     zᵢ(t) = (qᵢ − t bᵢ) / (1 + t λᵢ),     g(t) := f(z(t)) = 0,
// with dg/dt = −2 Σ (λᵢzᵢ + bᵢ)² / (1 + tλᵢ) < 0 on the interval I where all 1 + tλᵢ > 0.
// Replace f by σf, σ = sign f(q), so the root is at t ≥ 0. For t ∈ I the Lagrangian
// |z − q|² + t f(z) is strictly convex with minimiser z(t), so a root of g in I gives the GLOBAL
// nearest point (for every surface point y: |y − q|² = L(y) ≥ L(z(t)) = |z(t) − q|²). By the
// S-lemma (f takes both signs) the optimal multiplier always lies in the closure of I, so either
// g has its (unique) root in I, or t sits at the end of I where 1 + tλp = 0 for the most
// negative normalised eigenvalue λp ("pole", q on a symmetry plane / medial axis). At the pole
// the components on the pole axes are free; they are fixed by the constraint, and every choice
// (a circle or a pair of points) is equally near, so one is returned.
//
// Numerics. When a pole exists the unknown is s = 1 + tλp ∈ (0, 1] instead of t, and each
// 1 + tλᵢ is evaluated as cᵢ + s rᵢ with cᵢ = (λp − λᵢ)/λp, rᵢ = λᵢ/λp precomputed, so the
// denominators keep full relative precision however close the root is to the pole (points next to
// a symmetry plane). Without a pole σf is convex in z and g is convex and decreasing in t ≥ 0.
// g', g'' and g''' are cheap by-products of g, so the steps are Householder's third-order method
// (quartic convergence), falling back to Halley, Newton and (geometric) bisection inside a bracket
// kept from the signs of g.
//  * Fast path (most queries near the surface): at t = 0 every denominator is 1, so a first
//    Householder step costs one division; one evaluation at its t1 and a second step that is
//    already below 1e-4 (relative change of every denominator, error left O(1e-16)) finish it,
//    with z updated by the third-order expansion of zᵢ/(1 + dt λᵢ/dᵢ) (no division). Straight-
//    line code: ~50 ns per query for a unit-size ellipsoid within 0.02 of its surface.
//  * General iteration otherwise (far points, near a medial axis or a singular gradient), started
//    from the fast path's t1 or the caller's hint. Near the pole the bracket is tightened with the
//    closed-form bounds of g(s) = λp Q²/s² + rest(s), rest increasing in s, and the exact pole case
//    (Q = 0) is resolved in closed form. It stops when |g| is at rounding level, when a
//    Householder (Halley) step is below 1e-4 (1e-5), or when the bracket collapses to rounding.
#include "lskit/quadric.h"

#include "lskit/error.h"
#include "simd_level.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

namespace lskit {

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
/// Relative threshold below which an eigenvalue (relative to the largest) or a linear term along
/// the zero eigenspace (relative to |ℓ|) is treated as exactly zero.
constexpr double kZeroRel = 1e-12;
constexpr int kMaxIter = 200;

std::string num(double v)
{
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

std::string entry(int i, int j) { return "Q[" + std::to_string(i) + "][" + std::to_string(j) + "]"; }

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations. `a` is destroyed.
/// On return w[i] are the eigenvalues and column i of v (v[k][i], k = 0..2) the unit eigenvectors.
void jacobi3(double a[3][3], double v[3][3], double w[3])
{
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) v[i][j] = i == j ? 1.0 : 0.0;
    static const int P[3] = {0, 0, 1}, Qi[3] = {1, 2, 2};
    for (int sweep = 0; sweep < 64; ++sweep) {
        if (a[0][1] == 0.0 && a[0][2] == 0.0 && a[1][2] == 0.0) break;
        for (int k = 0; k < 3; ++k) {
            const int p = P[k], q = Qi[k];
            const double apq = a[p][q];
            if (apq == 0.0) continue;
            const double app = a[p][p], aqq = a[q][q];
            const double g = 100.0 * std::abs(apq);
            if (std::abs(app) + g == std::abs(app) && std::abs(aqq) + g == std::abs(aqq)) {
                a[p][q] = a[q][p] = 0.0; // below the rounding of both diagonal entries
                continue;
            }
            const double h = aqq - app;
            double t;
            if (std::abs(h) + g == std::abs(h)) {
                t = apq / h;
            } else {
                const double theta = 0.5 * h / apq;
                t = 1.0 / (std::abs(theta) + std::sqrt(1.0 + theta * theta));
                if (theta < 0.0) t = -t;
            }
            const double c = 1.0 / std::sqrt(1.0 + t * t), s = t * c;
            a[p][p] = app - t * apq;
            a[q][q] = aqq + t * apq;
            a[p][q] = a[q][p] = 0.0;
            const int r = 3 - p - q; // the third index
            const double arp = a[r][p], arq = a[r][q];
            a[r][p] = a[p][r] = c * arp - s * arq;
            a[r][q] = a[q][r] = s * arp + c * arq;
            for (int m = 0; m < 3; ++m) {
                const double vp = v[m][p], vq = v[m][q];
                v[m][p] = c * vp - s * vq;
                v[m][q] = s * vp + c * vq;
            }
        }
    }
    for (int i = 0; i < 3; ++i) w[i] = a[i][i];
}

double checkedInvSq(double a, const char* shape, const char* name)
{
    if (!(a > 0.0) || !std::isfinite(a))
        throw InvalidShape(std::string(shape) + ": " + name + " must be finite and > 0, got " + num(a));
    const double v = 1.0 / (a * a);
    if (!std::isfinite(v) || !(v > 0.0) || !std::isnormal(v))
        throw InvalidShape(std::string(shape) + ": " + name + " = " + num(a) +
                           " is out of range (1/" + name + "² is not a normal double)");
    return v;
}

glm::dmat4 diagonal(double A, double E, double H, double J)
{
    glm::dmat4 Q(0.0);
    Q[0][0] = A;
    Q[1][1] = E;
    Q[2][2] = H;
    Q[3][3] = J;
    return Q;
}

} // namespace

// -------------------------------------------------------------------------------------------------
// Construction

Quadric Quadric::fromMatrix(const glm::dmat4& Qin)
{
    double qmax = 0.0;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            if (!std::isfinite(Qin[i][j]))
                throw InvalidShape("quadric: " + entry(i, j) + " = " + num(Qin[i][j]) + " is not finite");
            qmax = std::max(qmax, std::abs(Qin[i][j]));
        }
    if (qmax == 0.0) throw InvalidShape("quadric: Q is the zero matrix (f ≡ 0 has no surface)");
    for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j)
            if (std::abs(Qin[i][j] - Qin[j][i]) > 1e-12 * qmax)
                throw InvalidShape("quadric: Q must be symmetric: " + entry(i, j) + " = " + num(Qin[i][j]) +
                                   " differs from " + entry(j, i) + " = " + num(Qin[j][i]));
    Quadric q;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) q.mQ[i][j] = i == j ? Qin[i][j] : 0.5 * (Qin[i][j] + Qin[j][i]);
    bool quadOrLinear = false;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 3; ++j) quadOrLinear = quadOrLinear || q.mQ[i][j] != 0.0;
    if (!quadOrLinear)
        throw InvalidShape("quadric: only the constant term J = " + num(q.mQ[3][3]) +
                           " is non-zero (f is constant, no surface)");
    q.mO = glm::dvec3(0.0);
    q.mA3 = glm::dmat3(q.mQ);
    q.mL = glm::dvec3(q.mQ[3]);
    q.mC = q.mQ[3][3];
    q.precompute();
    return q;
}

void Quadric::precompute()
{
    // Works on the centred form f = dᵀ A3 d + 2 Lᵀd + C, d = x − mO.
    double a[3][3], v[3][3], w[3];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) a[i][j] = mA3[j][i];
    jacobi3(a, v, w);

    const glm::dvec3 ell = mL;
    const double J = mC;
    const double lmax = std::max({std::abs(w[0]), std::abs(w[1]), std::abs(w[2])});

    glm::dvec3 e[3];
    double lam[3], b[3];
    for (int i = 0; i < 3; ++i) {
        e[i] = glm::dvec3(v[0][i], v[1][i], v[2][i]);
        lam[i] = std::abs(w[i]) <= kZeroRel * lmax ? 0.0 : w[i];
        b[i] = glm::dot(e[i], ell);
    }

    // Zero eigenspace: rotate its basis so the linear part lies along a single axis `lin`.
    int zeroIdx[3], nz = 0;
    for (int i = 0; i < 3; ++i)
        if (lam[i] == 0.0) zeroIdx[nz++] = i;
    glm::dvec3 wv(0.0);
    for (int k = 0; k < nz; ++k) wv += b[zeroIdx[k]] * e[zeroIdx[k]];
    const double wn = glm::length(wv);
    int lin = -1;
    if (nz > 0 && wn > 0.0 && wn > kZeroRel * glm::length(ell)) {
        const glm::dvec3 ek = wv / wn;
        if (nz == 1) {
            lin = zeroIdx[0];
            e[lin] = ek;
        } else if (nz == 2) {
            const int i1 = zeroIdx[0], i2 = zeroIdx[1];
            const glm::dvec3 other = glm::normalize(-b[i2] * e[i1] + b[i1] * e[i2]);
            lin = i1;
            e[i1] = ek;
            e[i2] = other;
        } else {
            lin = 0;
            int m = 0; // the world axis least aligned with ek
            for (int k = 1; k < 3; ++k)
                if (std::abs(ek[k]) < std::abs(ek[m])) m = k;
            glm::dvec3 axis(0.0);
            axis[m] = 1.0;
            e[0] = ek;
            e[1] = glm::normalize(glm::cross(ek, axis));
            e[2] = glm::cross(ek, e[1]);
        }
    }
    for (int k = 0; k < nz; ++k) b[zeroIdx[k]] = 0.0;
    if (lin >= 0) b[lin] = wn;

    // Centre: complete the squares, then absorb the constant into the linear axis if there is one.
    glm::dvec3 x0(0.0);
    double gam0 = J, cscale = std::abs(J);
    for (int i = 0; i < 3; ++i) {
        if (lam[i] == 0.0) continue;
        const double yc = -b[i] / lam[i];
        x0 += yc * e[i];
        gam0 += b[i] * yc;
        cscale += b[i] * b[i] / std::abs(lam[i]);
        b[i] = 0.0;
    }
    double gam;
    if (lin >= 0) {
        x0 += (-gam0 / (2.0 * b[lin])) * e[lin];
        gam = 0.0;
    } else {
        gam = std::abs(gam0) <= 64.0 * kEps * cscale ? 0.0 : gam0;
    }

    // Validation: f must take both signs.
    bool anyPos = false, anyNeg = false;
    for (double l : lam) {
        anyPos = anyPos || l > 0.0;
        anyNeg = anyNeg || l < 0.0;
    }
    if (lin < 0) {
        if (!anyPos && !anyNeg)
            throw InvalidShape("quadric: f is constant up to rounding (no surface)");
        if (gam > 0.0 && !anyNeg)
            throw InvalidShape("quadric has no real points: f > 0 everywhere (e.g. x² + y² + z² + 1), "
                               "minimum of f = " + num(gam));
        if (gam < 0.0 && !anyPos)
            throw InvalidShape("quadric has no surface: f < 0 everywhere, every point is inside "
                               "(e.g. −x² − y² − z² − 1), maximum of f = " + num(gam));
        if (gam == 0.0 && !(anyPos && anyNeg))
            throw InvalidShape("degenerate quadric: f never changes sign; its zero set (a point, a line or a "
                               "double plane, e.g. x² + y² + z² = 0) bounds no inside");
    }

    for (int i = 0; i < 3; ++i) {
        mAxis[i] = e[i];
        mLam[i] = lam[i];
        mB[i] = b[i];
    }
    mGam = gam;
    // Re-centre the stored form on the canonical centre (vertex for paraboloids): f = dᵀA3 d +
    // 2 Lᵀd + γ with d = x − x0 and L along the linear axis only. transformed() maps this form
    // (centre by M, A3 and L by M⁻ᵀ·M⁻¹, γ unchanged), so moving a quadric far from the origin never
    // goes through the cancellation J = x0ᵀA3x0 − … of the 4×4 matrix.
    mO += x0;
    mL = lin >= 0 ? b[lin] * e[lin] : glm::dvec3(0.0);
    mC = gam;
    mBounded = nz == 0 && !anyNeg; // Q₃ₓ₃ positive definite: the inside is a solid ellipsoid

    for (int sd = 0; sd < 2; ++sd) {
        const double sigma = sd == 0 ? 1.0 : -1.0;
        Side& S = mSide[sd];
        int p = 0;
        for (int i = 0; i < 3; ++i) {
            S.lam[i] = sigma * lam[i];
            S.b[i] = sigma * b[i];
            if (S.lam[i] < S.lam[p]) p = i;
        }
        S.gam = sigma * gam;
        S.poleMask = 0;
        S.centralOut = lin < 0 && S.gam < 0.0;
        for (int i = 0; i < 3; ++i) S.centralOut = S.centralOut && S.lam[i] >= 0.0;
        if (S.lam[p] < 0.0) {
            S.pole = 1;
            S.lamP = S.lam[p];
            for (int i = 0; i < 3; ++i) {
                S.r[i] = S.lam[i] / S.lamP;
                S.c[i] = (S.lamP - S.lam[i]) / S.lamP;
                if (S.c[i] == 0.0) S.poleMask |= 1u << i;
                S.invc[i] = S.c[i] == 0.0 ? 0.0 : 1.0 / S.c[i];
            }
            S.alpha = 1.0 / S.lamP;
            S.tau = -1.0 / S.lamP;
            S.xStart = 1.0;
        } else {
            S.pole = 0;
            S.lamP = 0.0;
            for (int i = 0; i < 3; ++i) {
                S.r[i] = S.lam[i];
                S.c[i] = 1.0;
                S.invc[i] = 1.0;
            }
            S.alpha = 1.0;
            S.tau = 0.0;
            S.xStart = 0.0;
        }
    }
}

Quadric Quadric::plane(const glm::dvec3& normal, double offset)
{
    if (!std::isfinite(normal.x) || !std::isfinite(normal.y) || !std::isfinite(normal.z))
        throw InvalidShape("plane: normal must be finite, got (" + num(normal.x) + ", " + num(normal.y) + ", " +
                           num(normal.z) + ")");
    if (!std::isfinite(offset)) throw InvalidShape("plane: offset must be finite, got " + num(offset));
    const double m = std::max({std::abs(normal.x), std::abs(normal.y), std::abs(normal.z)});
    if (m == 0.0) throw InvalidShape("plane: normal must be non-zero");
    const glm::dvec3 nm = normal / m; // scaled first so |n| cannot overflow or underflow
    const double len = glm::length(nm);
    const glm::dvec3 n = nm / len;
    const double off = (offset / m) / len;
    if (!std::isfinite(off))
        throw InvalidShape("plane: offset / |normal| = " + num(offset) + " / " + num(m * len) + " overflows");
    glm::dmat4 Q(0.0);
    for (int i = 0; i < 3; ++i) Q[3][i] = Q[i][3] = 0.5 * n[i];
    Q[3][3] = off;
    return fromMatrix(Q);
}

Quadric Quadric::ellipticCylinder(double a, double b)
{
    return fromMatrix(diagonal(checkedInvSq(a, "elliptic cylinder", "a"), checkedInvSq(b, "elliptic cylinder", "b"),
                               0.0, -1.0));
}

Quadric Quadric::sphere(double r)
{
    const double v = checkedInvSq(r, "sphere", "radius");
    return fromMatrix(diagonal(v, v, v, -1.0));
}

Quadric Quadric::ellipsoid(double a, double b, double c)
{
    return fromMatrix(diagonal(checkedInvSq(a, "ellipsoid", "a"), checkedInvSq(b, "ellipsoid", "b"),
                               checkedInvSq(c, "ellipsoid", "c"), -1.0));
}

Quadric Quadric::ellipticCone(double a, double b, double c)
{
    return fromMatrix(diagonal(checkedInvSq(a, "elliptic cone", "a"), checkedInvSq(b, "elliptic cone", "b"),
                               -checkedInvSq(c, "elliptic cone", "c"), 0.0));
}

Quadric Quadric::ellipticParaboloid(double a, double b)
{
    glm::dmat4 Q = diagonal(checkedInvSq(a, "elliptic paraboloid", "a"),
                            checkedInvSq(b, "elliptic paraboloid", "b"), 0.0, 0.0);
    Q[3][2] = Q[2][3] = -0.5;
    return fromMatrix(Q);
}

Quadric Quadric::hyperbolicParaboloid(double a, double b)
{
    glm::dmat4 Q = diagonal(checkedInvSq(a, "hyperbolic paraboloid", "a"),
                            -checkedInvSq(b, "hyperbolic paraboloid", "b"), 0.0, 0.0);
    Q[3][2] = Q[2][3] = -0.5;
    return fromMatrix(Q);
}

Quadric Quadric::hyperboloid(double a, double b, double c, int sheets)
{
    if (sheets != 1 && sheets != 2)
        throw InvalidShape("hyperboloid: sheets must be 1 or 2, got " + std::to_string(sheets));
    return fromMatrix(diagonal(checkedInvSq(a, "hyperboloid", "a"), checkedInvSq(b, "hyperboloid", "b"),
                               -checkedInvSq(c, "hyperboloid", "c"), sheets == 1 ? -1.0 : 1.0));
}

Quadric Quadric::transformed(const glm::dmat4& M) const
{
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j)
            if (!std::isfinite(M[i][j]))
                throw InvalidShape("transform: M[" + std::to_string(i) + "][" + std::to_string(j) + "] = " +
                                   num(M[i][j]) + " is not finite");
    if (std::abs(M[0][3]) > 1e-12 || std::abs(M[1][3]) > 1e-12 || std::abs(M[2][3]) > 1e-12 ||
        std::abs(M[3][3] - 1.0) > 1e-12)
        throw InvalidShape("transform is not affine: its last row must be (0 0 0 1), got (" + num(M[0][3]) + " " +
                           num(M[1][3]) + " " + num(M[2][3]) + " " + num(M[3][3]) + ")");
    const glm::dmat3 A(M);
    const glm::dvec3 T(M[3]);
    const double det = glm::determinant(A);
    const double hadamard = glm::length(A[0]) * glm::length(A[1]) * glm::length(A[2]);
    if (!(std::abs(det) > 1e-12 * hadamard))
        throw InvalidShape("transform is singular: det = " + num(det) + " (columns' length product " + num(hadamard) +
                           ")");
    const glm::dmat3 Ai = glm::inverse(A);
    // Map the centred form: with x = M y, f'(x) = f(M⁻¹x) and M⁻¹x − o = A⁻¹(x − o'), o' = M o.
    Quadric out;
    out.mO = A * mO + T;
    const glm::dmat3 An = glm::transpose(Ai) * mA3 * Ai;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) out.mA3[i][j] = i == j ? An[i][j] : 0.5 * (An[i][j] + An[j][i]);
    out.mL = glm::transpose(Ai) * mL;
    out.mC = mC;
    // The 4×4 matrix M⁻ᵀ Q M⁻¹, assembled from the centred form (for matrix() only).
    const glm::dvec3 o = out.mO, lf = out.mL - out.mA3 * o;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) out.mQ[i][j] = out.mA3[i][j];
        out.mQ[3][i] = out.mQ[i][3] = lf[i];
    }
    out.mQ[3][3] = glm::dot(o, out.mA3 * o) - 2.0 * glm::dot(out.mL, o) + out.mC;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j)
            if (!std::isfinite(out.mQ[i][j]))
                throw InvalidShape("transformed quadric: " + entry(i, j) + " = " + num(out.mQ[i][j]) +
                                   " is not finite (the transform overflows)");
    try {
        out.precompute();
    } catch (const InvalidShape& e) {
        throw InvalidShape(std::string("transformed ") + e.what());
    }
    return out;
}

// -------------------------------------------------------------------------------------------------
// Field values

double Quadric::value(const glm::dvec3& p) const
{
    const glm::dvec3 d = p - mO;
    return glm::dot(d, mA3 * d) + 2.0 * glm::dot(mL, d) + mC;
}

glm::dvec3 Quadric::gradient(const glm::dvec3& p) const { return 2.0 * (mA3 * (p - mO) + mL); }

glm::dmat3 Quadric::hessian() const { return 2.0 * mA3; }

glm::dvec3 Quadric::normal(const glm::dvec3& p) const
{
    const glm::dvec3 g = gradient(p);
    const double len = glm::length(g);
    return len > 0.0 ? g / len : glm::dvec3(0.0);
}

// -------------------------------------------------------------------------------------------------
// Curvature

Quadric::SurfaceCurvature Quadric::curvature(const glm::dvec3& x) const
{
    const glm::dvec3 g = gradient(x);
    const glm::dmat3 Hs = hessian();
    const double gg = glm::dot(g, g), gl = std::sqrt(gg);
    if (!(gl > 0.0) || !std::isfinite(gl)) {
        const glm::dvec3 nanv(kNaN);
        return {kNaN, kNaN, kNaN, kNaN, nanv, nanv, nanv};
    }
    const glm::dvec3 n = g / gl;
    // adj(Hs) for a symmetric matrix: its columns are the cross products of pairs of columns.
    const glm::dmat3 adj(glm::cross(Hs[1], Hs[2]), glm::cross(Hs[2], Hs[0]), glm::cross(Hs[0], Hs[1]));
    const double K = glm::dot(g, adj * g) / (gg * gg);
    const double trace = Hs[0][0] + Hs[1][1] + Hs[2][2];
    const double H = (gg * trace - glm::dot(g, Hs * g)) / (2.0 * gg * gl);

    // Tangent frame (u, v, n) right-handed, then the 2×2 shape operator.
    int m = 0;
    for (int k = 1; k < 3; ++k)
        if (std::abs(n[k]) < std::abs(n[m])) m = k;
    glm::dvec3 axis(0.0);
    axis[m] = 1.0;
    const glm::dvec3 u = glm::normalize(glm::cross(n, axis));
    const glm::dvec3 v = glm::cross(n, u);
    const glm::dvec3 Hu = Hs * u, Hv = Hs * v;
    const double a = glm::dot(u, Hu) / gl, b = 0.5 * (glm::dot(u, Hv) + glm::dot(v, Hu)) / gl,
                 d = glm::dot(v, Hv) / gl;
    const double disc = std::hypot(0.5 * (a - d), b); // = √(H² − K), without the cancellation
    const double theta = 0.5 * std::atan2(2.0 * b, a - d);
    const double c = std::cos(theta), s = std::sin(theta);
    SurfaceCurvature out;
    out.H = H;
    out.K = K;
    out.k1 = H + disc;
    out.k2 = H - disc;
    out.normal = n;
    out.dir1 = c * u + s * v;
    out.dir2 = -s * u + c * v;
    return out;
}

// -------------------------------------------------------------------------------------------------
// Closest point

namespace {

/// One root-finding step for g(t) = 0 from g and its first three t-derivatives. Returns the
/// order of the step taken: 3 = Householder (quartic convergence), 2 = Halley (cubic), 1 = Newton.
/// The higher orders are used only where their correction to Newton is moderate
/// (|g g''| ≤ g'², |g² g'''| ≤ |g'|³); elsewhere (g' ≈ 0: the centre of an ellipsoid, the axis of
/// a cylinder) their steps are tiny but meaningless, and Newton, which then leaves the bracket,
/// hands over to bisection.
inline int rootStep(double g, double gt, double gtt, double gttt, double& dt)
{
    const double gt2 = gt * gt, gt3 = gt2 * gt;
    const double a2 = g * gtt; // Halley ratio r2 = a2 / g'²
    if (gt != 0.0 && std::abs(a2) <= gt2) {
        const double a3 = g * g * gttt; // r3 = a3 / g'³
        // Householder: dt = 3g(2g'² − g g'') / (−6g'³ + 6g g' g'' − g² g''').
        const double den = -6.0 * gt3 + 6.0 * a2 * gt - a3;
        if (std::abs(a3) <= std::abs(gt3) && -den * gt > 0.5 * gt2 * gt2) {
            dt = 3.0 * g * (2.0 * gt2 - a2) / den;
            return 3;
        }
        dt = -2.0 * g * gt / (2.0 * gt2 - a2);
        return 2;
    }
    dt = -g / gt;
    return 1;
}

/// Converged when a step of this order moves every denominator 1 + tλᵢ by less than this
/// (relative): the error left is then O(step⁴) resp. O(step³), ~1e-16.
constexpr double kStopOrder3 = 1e-4;
constexpr double kStopOrder2 = 1e-5;

} // namespace

/// Pole side: bracket from g(s) = λp Q²/s² + rest(s), rest increasing on [0, 1] (Q² = the query's
/// squared components on the pole axes): g ≤ 0 at s = xneg, g ≥ 0 at s = xpos. If Q² = 0 and
/// rest(0) ≥ 0 there is no root in (0, 1]: the nearest points are at the pole, s = 0, where the
/// pole components are free; atPole is set and z, t hold one of those points.
[[gnu::noinline]] Quadric::PoleInfo Quadric::poleAnalysis(const Side& S, const double q[3], double G0)
{
    PoleInfo out;
    double Q2 = 0.0, rest0 = S.gam;
    int best = -1;
    for (int i = 0; i < 3; ++i) {
        if (S.poleMask & (1u << i)) {
            Q2 += q[i] * q[i];
            if (best < 0 || std::abs(q[i]) > std::abs(q[best])) best = i;
            out.z[i] = 0.0;
        } else {
            out.z[i] = (q[i] - S.tau * S.b[i]) * S.invc[i];
            rest0 += (S.lam[i] * out.z[i] + 2.0 * S.b[i]) * out.z[i];
        }
    }
    if (Q2 == 0.0) {
        if (rest0 >= 0.0) {
            out.z[best] = std::copysign(std::sqrt(rest0 / -S.lamP), q[best]);
            out.t = S.tau;
            out.atPole = true;
        }
        return out; // else g(0+) = rest0 < 0: s = 0 is a valid bracket end
    }
    const double A = -S.lamP * Q2;
    out.xneg = std::sqrt(A / (G0 + A));             // g ≤ 0 there since rest ≤ rest(1) = G0 + A
    if (rest0 > 0.0) out.xpos = std::sqrt(A / rest0); // g ≥ 0 there since rest ≥ rest(0)
    return out;
}

/// The signed distance |q − z| (with the query's sign) and the outputs of solve().
double Quadric::finish(double sigma, double t, const double q[3], const double z[3], glm::dvec3& zOut,
                       double* tHint)
{
    if (tHint) *tHint = sigma * t;
    zOut = glm::dvec3(z[0], z[1], z[2]);
    return sigma * std::sqrt((q[0] - z[0]) * (q[0] - z[0]) + (q[1] - z[1]) * (q[1] - z[1]) +
                             (q[2] - z[2]) * (q[2] - z[2]));
}

template<bool WantT>
double Quadric::solve(const glm::dvec3& qv, glm::dvec3& zOut, double* tHint) const
{
    const double q[3] = {qv.x, qv.y, qv.z};
    // f at the query, in the canonical frame.
    double g0 = mGam, mag0 = std::abs(mGam);
    for (int i = 0; i < 3; ++i) {
        g0 += (mLam[i] * q[i] + 2.0 * mB[i]) * q[i];
        mag0 += std::abs(mLam[i]) * q[i] * q[i] + 2.0 * std::abs(mB[i] * q[i]);
    }
    if (!(std::abs(g0) > 4.0 * kEps * mag0)) { // on the surface (or a non-finite query)
        zOut = qv;
        if (WantT) *tHint = 0.0;
        return std::isfinite(mag0) ? 0.0 : kNaN;
    }
    const double sigma = g0 > 0.0 ? 1.0 : -1.0;
    const Side& S = mSide[g0 > 0.0 ? 0 : 1];
    const double G0 = std::abs(g0);

    double tStart = 0.0;
    // Fast path, straight-line code for the common case (the query is not near a pole or a
    // singular point of the gradient): one Householder step from t = 0, where g and its
    // derivatives need no division, one evaluation at that t1, and a second Householder step that
    // must already be below the convergence threshold. Anything else goes to the general,
    // bracketed iteration. The first step is t1 = N/Dn; the denominators are evaluated as
    // 1/(1 + t1 λᵢ) = Dn/(Dn + N λᵢ) so that none of the four divisions waits for another.
    {
        double gt = 0.0, gtt = 0.0, gttt = 0.0;
        for (int i = 0; i < 3; ++i) {
            const double w = S.lam[i] * q[i] + S.b[i], w2 = w * w;
            gt += w2;
            gtt += S.lam[i] * w2;
            gttt += S.lam[i] * S.lam[i] * w2;
        }
        gt *= -2.0;
        gtt *= 6.0;
        gttt *= -24.0;
        const double gt2 = gt * gt, gt3 = gt2 * gt, a2 = G0 * gtt, a3 = G0 * G0 * gttt;
        const double Dn = -6.0 * gt3 + 6.0 * a2 * gt - a3, N = 3.0 * G0 * (2.0 * gt2 - a2);
        // Householder conditions as in rootStep() (g' < 0 here, so Dn > 0 and t1 > 0).
        bool ok = std::abs(a2) <= gt2 && std::abs(a3) <= -gt3 && -Dn * gt > 0.5 * gt2 * gt2;
        double z[3], id[3], u[3];
        for (int i = 0; i < 3; ++i) {
            const double dD = Dn + N * S.lam[i]; // Dn (1 + t1 λᵢ), t1 = N/Dn
            ok = ok && dD >= 0.25 * Dn;           // far enough from the pole for full precision
            id[i] = Dn / dD;
        }
        if (ok) {
            const double t1 = N / Dn;
            double g = S.gam, nl = 0.0;
            gt = gtt = gttt = 0.0;
            for (int i = 0; i < 3; ++i) {
                z[i] = (q[i] - t1 * S.b[i]) * id[i];
                const double lz = S.lam[i] * z[i], w = lz + S.b[i], w2 = w * w * id[i];
                u[i] = S.lam[i] * id[i];
                g += (lz + 2.0 * S.b[i]) * z[i];
                gt += w2;
                gtt += u[i] * w2;
                gttt += u[i] * u[i] * w2;
                nl = std::max(nl, std::abs(u[i]));
            }
            gt *= -2.0;
            gtt *= 6.0;
            gttt *= -24.0;
            const double h2 = gt * gt, h3 = h2 * gt, b2 = g * gtt, b3 = g * g * gttt;
            const double D2 = -6.0 * h3 + 6.0 * b2 * gt - b3, N2 = 3.0 * g * (2.0 * h2 - b2);
            if (std::abs(b2) <= h2 && std::abs(b3) <= -h3 && -D2 * gt > 0.5 * h2 * h2 &&
                std::abs(N2) * nl <= kStopOrder3 * D2) {
                const double dt = N2 / D2;
                for (int i = 0; i < 3; ++i) {
                    const double v = dt * u[i];
                    z[i] = z[i] * (1.0 - v * (1.0 - v * (1.0 - v))) - dt * S.b[i];
                }
                return finish(sigma, t1 + dt, q, z, zOut, WantT ? tHint : nullptr);
            }
            tStart = t1; // a good start for the general iteration
        }
    }
    return iterate<WantT>(S, sigma, G0, q, tStart, zOut, tHint);
}

/// The general iteration: bracketed Householder/Halley/Newton with bisection fallback and pole
/// handling, started at tStart (normalised multiplier, 0 for none), else at the caller's hint,
/// else at t = 0.
template<bool WantT>
[[gnu::noinline]] double Quadric::iterate(const Side& S, double sigma, double G0, const double q[3], double tStart,
                        glm::dvec3& zOut, double* tHint) const
{
    double z[3], id[3];
    double x = S.xStart, t = 0.0;
    // Bracket: g(xpos) > 0, g(xneg) < 0 (the root lies strictly between, in either order).
    double xpos = S.xStart, xneg = S.pole ? 0.0 : kInf;
    bool boundsDone = !S.pole;

    if (S.pole) {
        bool exactPole = true;
        for (int i = 0; i < 3; ++i)
            if ((S.poleMask & (1u << i)) && q[i] != 0.0) exactPole = false;
        if (exactPole) {
            const PoleInfo pi = poleAnalysis(S, q, G0);
            boundsDone = true;
            if (pi.atPole) {
                for (int i = 0; i < 3; ++i) z[i] = pi.z[i];
                t = pi.t;
                return finish(sigma, t, q, z, zOut, WantT ? tHint : nullptr);
            }
        }
    }

    if (S.centralOut) {
        // No pole, no linear term, γ < 0 (outside an ellipsoid or a cylinder): g − γ is a sum of
        // terms Aᵢ/(1 + tλᵢ)², Aᵢ = λᵢqᵢ² ≥ 0, so each term alone bounds the root from below and
        // their sum with the smallest positive λ from above. Far from elongated shapes this
        // replaces dozens of Newton steps that would each grow t by at most 1.5×.
        double lo = 0.0, sum = 0.0, lmin = kInf;
        for (int i = 0; i < 3; ++i) {
            if (!(S.lam[i] > 0.0)) continue;
            const double A = S.lam[i] * q[i] * q[i];
            lo = std::max(lo, (std::sqrt(A / -S.gam) - 1.0) / S.lam[i]);
            sum += A;
            lmin = std::min(lmin, S.lam[i]);
        }
        const double hi = (std::sqrt(sum / -S.gam) - 1.0) / lmin;
        if (lo > 0.0) {
            xpos = lo; // g(lo) ≥ 0
            if (!(tStart > lo)) tStart = lo;
        }
        if (hi > xpos && hi < xneg) xneg = hi; // g(hi) ≤ 0
    }

    double dxPrev = kInf; // the previous step in x
    bool unit = true;     // x is t = 0: every denominator is exactly 1 (no division needed)
    {                     // start from tStart, else from the caller's hint, if inside the bracket
        const double th = tStart > 0.0 ? tStart : WantT ? sigma * *tHint : 0.0;
        if (th > 0.0 && std::isfinite(th)) {
            const double xh = (th - S.tau) / S.alpha;
            if (xh >= std::min(xpos, xneg) && xh <= std::max(xpos, xneg) && xh != 0.0) {
                x = xh;
                t = th;
                unit = false;
            }
        }
    }

    for (int it = 0;; ++it) {
        // g and its t-derivatives at x. With uᵢ = λᵢ/dᵢ and wᵢ = λᵢzᵢ + bᵢ:
        //   g' = −2 Σ wᵢ²/dᵢ,  g'' = 6 Σ uᵢ wᵢ²/dᵢ,  g''' = −24 Σ uᵢ² wᵢ²/dᵢ.
        double qs = 0.0, gt = 0.0, gtt = 0.0, gttt = 0.0, mag = std::abs(S.gam), nl = 0.0;
        if (unit) {
            for (int i = 0; i < 3; ++i) {
                id[i] = 1.0;
                z[i] = q[i];
            }
        } else {
            for (int i = 0; i < 3; ++i) {
                id[i] = 1.0 / (S.c[i] + x * S.r[i]);
                z[i] = (q[i] - t * S.b[i]) * id[i];
            }
        }
        unit = false;
        for (int i = 0; i < 3; ++i) {
            const double lz = S.lam[i] * z[i], w = lz + S.b[i];
            const double w2 = w * w * id[i], u = S.lam[i] * id[i];
            qs += (lz + 2.0 * S.b[i]) * z[i];
            mag += std::abs(lz * z[i]) + 2.0 * std::abs(S.b[i] * z[i]);
            gt += w2;
            gtt += u * w2;
            gttt += u * u * w2;
            nl = std::max(nl, std::abs(u));
        }
        const double g = S.gam + qs;
        gt *= -2.0;
        gtt *= 6.0;
        gttt *= -24.0;
        if (std::abs(g) <= 4.0 * kEps * mag) break; // z is on the surface to rounding
        // Tighten the bracket (g increases with x = s on the pole side, decreases with x = t else).
        if (S.pole) {
            if (g > 0.0) xpos = std::min(xpos, x);
            else xneg = std::max(xneg, x);
        } else {
            if (g > 0.0) xpos = std::max(xpos, x);
            else xneg = std::min(xneg, x);
        }

        double dt;
        const int order = rootStep(g, gt, gtt, gttt, dt);
        const double rel = std::abs(dt) * nl;
        if ((order == 3 && rel <= kStopOrder3) || (order == 2 && rel <= kStopOrder2)) {
            // Converged. Finish with z(t + dt) = zᵢ/(1 + dt uᵢ) − dt bᵢ (exact: bᵢ ≠ 0 only where
            // λᵢ = 0), the reciprocal expanded to third order (error ≤ rel⁴).
            for (int i = 0; i < 3; ++i) {
                const double v = dt * S.lam[i] * id[i];
                z[i] = z[i] * (1.0 - v * (1.0 - v * (1.0 - v))) - dt * S.b[i];
            }
            t += dt;
            break;
        }
        const double lo = std::min(xpos, xneg), hi = std::max(xpos, xneg);
        bool rational = false;
        if (order == 1 && gtt != 0.0) {
            // Far from the root (Newton regime) g is typically dominated by one term C/(1 + tλ)²
            // (far from an elongated shape, or near a pole), on which Newton only moves t by a
            // factor ≤ 1.5 per step. Fit g ≈ E + C/(1 + dt m)² to g, g', g'' (m = −g''/(3g'),
            // E = g − 3g'²/(2g'')) and jump to its root: exact for a single term (a sphere), third
            // order in general; the higher-order steps take over near the root.
            const double m = -gtt / (3.0 * gt), E = g - 1.5 * gt * gt / gtt, ratio = (g - E) / -E;
            if (ratio > 0.0 && std::isfinite(ratio)) {
                const double dr = (std::sqrt(ratio) - 1.0) / m, xr = x + dr / S.alpha;
                // (closed bracket: for a sphere the bound from centralOut is the root itself)
                if (xr >= lo && xr <= hi && xr != x && !(S.pole && xr <= 0.0)) {
                    dt = dr;
                    rational = true;
                }
            }
        }
        double xn = x + dt / S.alpha;
        if (!rational && !(xn > lo && xn < hi) && order > 1) { // the step left the bracket: Newton
            dt = -g / gt;
            xn = x + dt / S.alpha;
        }
        // Plain Newton steps that do not at least halve (rtsafe's rule: g far from its tangent,
        // e.g. two competing poles of a narrow cone) are replaced by bisection.
        const bool slow = order == 1 && !rational && std::abs(xn - x) > 0.5 * dxPrev;
        if (!rational && (slow || !(xn > lo && xn < hi))) { // bisect (geometric across decades)
            if (!boundsDone) { // cannot end at the pole here: some pole component is non-zero
                const PoleInfo pi = poleAnalysis(S, q, G0);
                boundsDone = true;
                xneg = std::max(xneg, pi.xneg);
                xpos = std::min(xpos, pi.xpos);
            }
            const double l = std::min(xpos, xneg), h = std::max(xpos, xneg);
            if (!std::isfinite(h)) xn = l > 0.0 ? 2.0 * l : 1.0;
            else if (l > 0.0 && h > 4.0 * l) xn = std::sqrt(l * h);
            else xn = 0.5 * (l + h);
            if (std::isfinite(h) && !(h - l > 4.0 * kEps * h)) { // collapsed to rounding: root = xn
                t = S.alpha * xn + S.tau;
                for (int i = 0; i < 3; ++i) z[i] = (q[i] - t * S.b[i]) / (S.c[i] + xn * S.r[i]);
                break;
            }
        }
        if (it >= kMaxIter) break;
        dxPrev = std::abs(xn - x);
        x = xn;
        t = S.alpha * x + S.tau;
    }
    return finish(sigma, t, q, z, zOut, WantT ? tHint : nullptr);
}

Quadric::ClosestPoint Quadric::closestPoint(const glm::dvec3& p) const
{
    const glm::dvec3 d = p - mO;
    const glm::dvec3 q(glm::dot(mAxis[0], d), glm::dot(mAxis[1], d), glm::dot(mAxis[2], d));
    glm::dvec3 z;
    const double dist = solve<false>(q, z, nullptr);
    if (dist == 0.0) return {p, 0.0};
    return {mO + z.x * mAxis[0] + z.y * mAxis[1] + z.z * mAxis[2], dist};
}

double Quadric::signedDistance(const glm::dvec3& p) const
{
    const glm::dvec3 d = p - mO;
    const glm::dvec3 q(glm::dot(mAxis[0], d), glm::dot(mAxis[1], d), glm::dot(mAxis[2], d));
    glm::dvec3 z;
    return solve<false>(q, z, nullptr);
}

double Quadric::signedDistance(const glm::dvec3& p, double& tHint) const
{
    const glm::dvec3 d = p - mO;
    const glm::dvec3 q(glm::dot(mAxis[0], d), glm::dot(mAxis[1], d), glm::dot(mAxis[2], d));
    glm::dvec3 z;
    return solve<true>(q, z, &tHint);
}

// -------------------------------------------------------------------------------------------------
// Batched distances: the fast path of solve(), W queries at a time
//
// The kernels are in quadric_batch.inc, compiled three times: for AVX-512 (eight doubles to a
// register), AVX2 (four) and the baseline (two: SSE2 on x86-64). The instruction
// set is chosen once, when the program loads. With -ffp-contract=off every variant computes the
// same doubles as the scalar solve().

namespace {

struct BatchFrame {
    double o[3], e[3][3], lam[3], b[3], gam;
    double lmax; // max |λᵢ|: |f(p + δ) − f(p) − ∇f(p)·δ| = |δᵀQ₃ₓ₃δ| ≤ lmax |δ|²
    bool linear; // some bᵢ ≠ 0 (paraboloids, planes): the solve keeps its terms in b
};

#if defined(__x86_64__) && defined(__GNUC__)
#define LSKIT_BATCH_DISPATCH 1
// Every function of a variant is compiled for its instruction set: GCC's target pragma, or
// clang's attribute pragma (clang ignores the former; the fuzzers are built with clang).
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx512f,avx512dq,avx512vl"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx512f,avx512dq,avx512vl")
#endif
namespace batch_avx512 {
constexpr int W = 8;
#define LSKIT_BATCH_AVX512 1 // the kernels may use AVX-512 intrinsics (lane compression)
#include "quadric_batch.inc"
#undef LSKIT_BATCH_AVX512
} // namespace batch_avx512
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2")
#endif
namespace batch_avx2 {
constexpr int W = 4;
#include "quadric_batch.inc"
} // namespace batch_avx2
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
#endif

namespace batch_base {
constexpr int W = 2; // one SSE2 register
#include "quadric_batch.inc"
} // namespace batch_base

/// The instruction set the batched kernels use: 2 = AVX-512, 1 = AVX2, 0 = baseline
/// (detail::simdLevel(), LSKIT_SIMD lowering it; baseline where the dispatch is not compiled).
int batchIsa()
{
#ifdef LSKIT_BATCH_DISPATCH
    return detail::simdLevel();
#else
    return 0;
#endif
}

/// The kernels' view of a quadric: its canonical frame and form.
BatchFrame frameOf(const glm::dvec3& origin, const glm::dvec3 axis[3], const double lam[3], const double b[3],
                   double gam)
{
    BatchFrame F;
    F.lmax = 0.0;
    for (int i = 0; i < 3; ++i) {
        F.o[i] = origin[i];
        for (int j = 0; j < 3; ++j) F.e[i][j] = axis[i][j];
        F.lam[i] = lam[i];
        F.b[i] = b[i];
        F.lmax = std::max(F.lmax, std::abs(lam[i]));
    }
    F.linear = b[0] != 0.0 || b[1] != 0.0 || b[2] != 0.0;
    F.gam = gam;
    return F;
}

} // namespace

const char* Quadric::batchInstructionSet()
{
    static const char* const names[] = {"base", "avx2", "avx512"};
    return names[batchIsa()];
}

void Quadric::bandDistances(const glm::dvec3* p, std::size_t n, double band, double* out) const
{
    const BatchFrame F = frameOf(mO, mAxis, mLam, mB, mGam);
    switch (batchIsa()) {
#ifdef LSKIT_BATCH_DISPATCH
    case 2: return batch_avx512::pointsKernel(*this, F, p, n, band, out);
    case 1: return batch_avx2::pointsKernel(*this, F, p, n, band, out);
#endif
    default: return batch_base::pointsKernel(*this, F, p, n, band, out);
    }
}

void Quadric::bandDistancesBlock(const glm::ivec3& origin, double h, double band, double* out) const
{
    const BatchFrame F = frameOf(mO, mAxis, mLam, mB, mGam);
    const int o[3] = {origin.x, origin.y, origin.z};
    switch (batchIsa()) {
#ifdef LSKIT_BATCH_DISPATCH
    case 2: return batch_avx512::blockKernel(*this, F, o, h, band, out);
    case 1: return batch_avx2::blockKernel(*this, F, o, h, band, out);
#endif
    default: return batch_base::blockKernel(*this, F, o, h, band, out);
    }
}

// -------------------------------------------------------------------------------------------------
// Extent

void Quadric::bounds(glm::dvec3& lo, glm::dvec3& hi) const
{
    if (!mBounded) {
        lo = glm::dvec3(-kInf);
        hi = glm::dvec3(kInf);
        return;
    }
    // Canonical form Σ λᵢ zᵢ² + γ = 0 with all λᵢ of the sign opposite to γ: an ellipsoid with
    // semi-axes √(−γ/λᵢ) along eᵢ; its support in direction eⱼ is √(Σᵢ eᵢ[j]² (−γ/λᵢ)).
    for (int j = 0; j < 3; ++j) {
        double s = 0.0;
        for (int i = 0; i < 3; ++i) s += mAxis[i][j] * mAxis[i][j] * (-mGam / mLam[i]);
        const double h = std::sqrt(s);
        lo[j] = mO[j] - h;
        hi[j] = mO[j] + h;
    }
}

} // namespace lskit

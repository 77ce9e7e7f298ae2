// SPDX-License-Identifier: Apache-2.0
// lskit/quadric.h — general quadric surfaces with exact signed distance and closed-form curvature.
//
// A quadric is the zero set of f(p) = pᵀ Q p, p = (x, y, z, 1), with Q a symmetric 4×4 matrix
//
//         | A B C D |
//     Q = | B E F G |      f = A x² + E y² + H z² + 2B xy + 2C xz + 2F yz + 2D x + 2G y + 2I z + J
//         | C F H I |
//         | D G I J |
//
// Conventions (used everywhere in this file; all quantities are in world length units):
//   * Inside is f < 0, outside f > 0. Signed distances are negative inside.
//   * Q₃ₓ₃ is the upper-left 3×3 block (A..H), ℓ = (D, G, I) the linear part, J the constant.
//     ∇f(p) = 2 (Q₃ₓ₃ p + ℓ) (the first three rows of Q times (p, 1), doubled); the Hessian is the
//     constant 2 Q₃ₓ₃.
//   * The unit normal is n = ∇f / |∇f|: it points outwards (towards f > 0).
//   * Mean curvature H = ½ ∇·n, Gaussian curvature K = k1 k2, H = (k1 + k2) / 2, k1 ≥ k2.
//     With these signs a sphere of radius R (inside f < 0) has H = 1/R, K = 1/R², k1 = k2 = 1/R;
//     convex surfaces have positive curvatures; curvatures are in 1/length.
//   * GLM matrices are column-major: M[c][r] is column c, row r. Q is symmetric, so Q[i][j] and
//     Q[j][i] are the same number and the storage order does not matter for Q (error messages
//     name entries in GLM's Q[column][row] form). Affine transforms are standard GLM affine
//     matrices: world = M · (local, 1), the linear part is M[0..2] (columns), the translation is
//     the column M[3], and the last row (M[0][3], M[1][3], M[2][3], M[3][3]) must be (0, 0, 0, 1).
//
// Distances are exact (up to double rounding): closestPoint() solves the Lagrange condition
// x − p + (t/2)∇f(x) = 0, f(x) = 0 for the global minimiser (see quadric.cpp for the method and
// the proof sketch that the root found is the global one). Every query is a const member function
// that touches no mutable state and allocates nothing, so one Quadric may be queried from many
// threads at once.
#pragma once

#include <glm/glm.hpp>

#include <cstddef>

namespace lskit {

class Quadric {
public:
    // ---------------------------------------------------------------------------------------------
    // Construction. Every factory validates its input and throws lskit::InvalidShape with a message
    // that names the bad value.

    /// A quadric from its 4×4 matrix. Requirements:
    ///  * every entry finite;
    ///  * Q symmetric: |Q[i][j] − Q[j][i]| ≤ 1e-12 · max|Q| (the stored matrix is then the exact
    ///    symmetrisation (Q + Qᵀ)/2); the message names the entries, e.g.
    ///    "Q[0][1] = 2 differs from Q[1][0] = 3";
    ///  * Q describes a real surface that separates an inside from an outside, i.e. f takes both
    ///    signs. Rejected: the zero matrix; a constant f (Q₃ₓ₃ = 0 and ℓ = 0); quadrics without
    ///    real points such as x² + y² + z² + 1 (f > 0 everywhere); quadrics that are inside
    ///    everywhere such as −x² − y² − z² − 1 (f < 0 everywhere); and the sign-definite degenerate
    ///    ones whose zero set is a point, a line or a double plane with no inside (x² + y² + z²,
    ///    x² + y², x²).
    /// Numerical snapping, done once here: eigenvalues of Q₃ₓ₃ below 1e-12 · max|eigenvalue| are
    /// treated as exactly zero (so a rotated cylinder or paraboloid stays one), and so is a linear
    /// term along those directions below 1e-12 · |ℓ| and a centred constant term at rounding level.
    static Quadric fromMatrix(const glm::dmat4& Q);

    /// The plane n·x + offset = 0; inside where n·x + offset < 0. n is normalised (offset divided
    /// by |n|) so that f itself is the exact signed distance. n must be finite and non-zero, offset
    /// finite.
    static Quadric plane(const glm::dvec3& normal, double offset);
    /// x²/a² + y²/b² − 1 (axis z). a, b finite and > 0.
    static Quadric ellipticCylinder(double a, double b);
    /// x² + y² + z² − r², written as x²/r² + y²/r² + z²/r² − 1 (same surface and sign as
    /// ellipsoid(r, r, r)). r finite and > 0.
    static Quadric sphere(double r);
    /// x²/a² + y²/b² + z²/c² − 1.
    static Quadric ellipsoid(double a, double b, double c);
    /// x²/a² + y²/b² − z²/c² (double cone, apex at the origin, axis z; inside is the solid
    /// double cone around the axis).
    static Quadric ellipticCone(double a, double b, double c);
    /// x²/a² + y²/b² − z (opens towards +z; inside is the solid above the surface).
    static Quadric ellipticParaboloid(double a, double b);
    /// x²/a² − y²/b² − z (saddle at the origin).
    static Quadric hyperbolicParaboloid(double a, double b);
    /// sheets = 1: x²/a² + y²/b² − z²/c² − 1 (one sheet, waist ellipse in z = 0, inside is the
    /// solid around the axis); sheets = 2: x²/a² + y²/b² − z²/c² + 1 (two sheets, vertices at
    /// z = ±c, inside is the two solid bowls). Any other value of sheets throws InvalidShape.
    static Quadric hyperboloid(double a, double b, double c, int sheets);

    /// The image of this surface under the invertible affine map M (world = M · local):
    /// Q' = M⁻ᵀ Q M⁻¹ (inside maps to inside). Computed on the centred form (centre ↦ M·centre,
    /// Q₃ₓ₃ ↦ A⁻ᵀQ₃ₓ₃A⁻¹ with A the linear part, f(centre) unchanged), so a translation far from
    /// the origin costs no precision; matrix() returns the assembled M⁻ᵀ Q M⁻¹. Throws
    /// InvalidShape when M has a non-finite entry, when its last row differs from (0, 0, 0, 1) by
    /// more than 1e-12, or when A is singular: |det A| ≤ 1e-12 · |a₀||a₁||a₂| with aᵢ the columns
    /// of A (by Hadamard's inequality the ratio is 1 for orthogonal columns and 0 for dependent
    /// ones, whatever the overall scale).
    Quadric transformed(const glm::dmat4& M) const;

    // ---------------------------------------------------------------------------------------------
    // Field values.

    /// The symmetric matrix Q (after symmetrisation, see fromMatrix()).
    const glm::dmat4& matrix() const { return mQ; }
    /// f(p) = pᵀQp, in the units of Q (a length only for plane()). Evaluated in the centred form
    /// (p − c)ᵀQ₃ₓ₃(p − c) + 2ℓ_cᵀ(p − c) + f(c) about the quadric's centre (vertex) c, which equals
    /// pᵀQp up to rounding (and the snapping described at fromMatrix()) but keeps its digits when
    /// the quadric sits far from the origin.
    double value(const glm::dvec3& p) const;
    /// ∇f(p) = 2 (Q₃ₓ₃ p + ℓ) (centred form, as value()).
    glm::dvec3 gradient(const glm::dvec3& p) const;
    /// The constant Hessian 2 Q₃ₓ₃.
    glm::dmat3 hessian() const;
    /// ∇f/|∇f| (outward). Returns (0, 0, 0) where ∇f vanishes (cone apex, centre of an
    /// ellipsoid, axis of a cylinder).
    glm::dvec3 normal(const glm::dvec3& p) const;

    // ---------------------------------------------------------------------------------------------
    // Curvature.

    struct SurfaceCurvature {
        double H;          ///< mean curvature ½∇·n = (k1 + k2)/2, 1/length (sphere: +1/R)
        double K;          ///< Gaussian curvature k1·k2, 1/length²
        double k1, k2;     ///< principal curvatures, k1 ≥ k2
        glm::dvec3 normal; ///< unit outward normal n
        glm::dvec3 dir1;   ///< unit principal direction of k1 (tangent)
        glm::dvec3 dir2;   ///< unit principal direction of k2; (dir1, dir2, normal) is right-handed
    };
    /// Closed-form curvature of the level set of f through x (Goldman 2005, "Curvature formulas
    /// for implicit curves and surfaces"), with g = ∇f(x), Hs = 2Q₃ₓ₃:
    ///     K = gᵀ adj(Hs) g / |g|⁴,        H = (|g|² tr Hs − gᵀ Hs g) / (2 |g|³)
    /// (Goldman's H with the sign flipped to our H = ½∇·n convention). k1,2 = H ± √(H² − K),
    /// evaluated stably as the eigenvalues of the shape operator P Hs P / |g| (P = I − nnᵀ)
    /// restricted to the tangent plane, whose eigenvectors are dir1, dir2. At umbilics (sphere,
    /// poles of a spheroid) the directions are an arbitrary orthonormal tangent pair.
    /// For x on the surface this is the surface's curvature. For x off the surface it is the
    /// curvature of the level set {f = f(x)} through x, which is NOT the curvature of the parallel
    /// surface at that distance (quadric level sets are not parallel surfaces); use
    /// closestPoint() first if you want the curvature of the surface nearest x.
    /// Where ∇f(x) = 0 (cone apex, ellipsoid centre, cylinder axis) the level set is singular and
    /// every field of the result is NaN.
    SurfaceCurvature curvature(const glm::dvec3& x) const;

    // ---------------------------------------------------------------------------------------------
    // Exact distance.

    struct ClosestPoint {
        glm::dvec3 point; ///< the nearest surface point (one of them if several are equally near)
        double distance;  ///< signed: sign of f(p) (negative inside), magnitude |p − point|
    };
    /// The nearest point of the surface to p and the signed distance, in double precision.
    /// When several surface points are equally near (p on a medial axis or symmetry plane: centre
    /// of a sphere, axis of a cylinder or cone) any one of them is returned. When p is on the
    /// surface (|f| at rounding level) the result is {p, 0}. The sign is taken from f evaluated in
    /// the quadric's eigenframe; it can differ from the sign of value(p) only when |distance| is at
    /// the level of rounding error. A non-finite p gives NaN.
    ClosestPoint closestPoint(const glm::dvec3& p) const;
    /// closestPoint(p).distance without forming the world-space point. Allocation-free and meant
    /// for per-voxel use (tens of nanoseconds for points near the surface).
    double signedDistance(const glm::dvec3& p) const;
    /// Same, warm-started: tHint is the Lagrange multiplier t of a previous nearby query (in
    /// x − p + (t/2)∇f(x) = 0; pass 0 for none) and receives this query's t. Points near the
    /// surface are solved from t = 0 by a two-step fast path that needs no hint; the hint only
    /// seeds the general iteration used farther out or near a medial axis, where it saves little
    /// (0–15% on voxel sweeps of bands ±0.02 … ±0.3 around a unit-size ellipsoid): the overload
    /// is mostly useful for getting t back. A bad hint (wrong sign, outside the admissible
    /// interval, NaN) is ignored; a poor one costs iterations, never accuracy.
    double signedDistance(const glm::dvec3& p, double& tHint) const;
    /// Batched, band-limited signed distances of the n points p[0..n) (world units), for per-voxel
    /// use on arbitrary points (the rasterizer uses bandDistancesBlock() below). Where |signedDistance(p[k])| < band,
    /// out[k] is signedDistance(p[k]) (the same arithmetic, so the same double up to the last bit
    /// on any one build; it is tested to agree within 1e-13 relative). Elsewhere out[k] may instead
    /// be ±2·band with the sign of f(p[k]): a point is skipped that way when the conservative bound
    /// |f(p)| > r|∇f(p)| + r²·max|λᵢ(Q₃ₓ₃)| (r = band; the exact change of f within distance r)
    /// proves that no surface point is within r. band = +∞ gives signedDistance() for every point.
    /// Several points at a time are evaluated in SIMD (eight with AVX-512, four with AVX2, two
    /// otherwise; the common near-surface case: two Householder steps from t = 0, see quadric.cpp);
    /// the rare points that need the general iteration (far away, near a medial axis or a singular
    /// gradient, on the surface) fall back to signedDistance(). Allocation-free and thread-safe
    /// like every query. p and out may not alias.
    void bandDistances(const glm::dvec3* p, std::size_t n, double band, double* out) const;
    /// bandDistances() on the 8×8×8 lattice block with corner index `origin` and spacing h (world
    /// units): out[(i << 6) | (j << 3) | k] for the point (double(origin.x + i)·h,
    /// double(origin.y + j)·h, double(origin.z + k)·h), i, j, k ∈ [0, 8) — a leaf of the
    /// rasterizer's grid, in OpenVDB's leaf order. The same contract per point, with one more way
    /// to be skipped: a whole row along z whose midpoint has no surface point within
    /// band + 3.5h (the bound above) gets ±2·band. No point coordinates are stored or copied,
    /// which is what makes it several times cheaper per voxel than bandDistances().
    void bandDistancesBlock(const glm::ivec3& origin, double h, double band, double* out) const;
    /// The instruction set of the batched evaluators on this processor: "avx512", "avx2" or
    /// "base". The environment variable LSKIT_SIMD (same names), read once, can lower it.
    static const char* batchInstructionSet();

    // ---------------------------------------------------------------------------------------------
    // Extent.

    /// True when the inside {f < 0} is bounded: ellipsoids and spheres, i.e. Q₃ₓ₃ positive
    /// definite (the surface is then real by validation). The complement of an ellipsoid
    /// (Q₃ₓ₃ negative definite, e.g. −x² − y² − z² + 1) has a bounded surface but an unbounded
    /// inside, and reports false; so does every other quadric.
    bool bounded() const { return mBounded; }
    /// Exact axis-aligned bounding box of the surface (and inside) of a bounded() quadric. With
    /// the surface written as (x − c)ᵀ A (x − c) = 1, A symmetric positive definite (A = Q₃ₓ₃/(−γ)
    /// with c the centre and γ the value of f there), the half-extent along world axis j is
    /// √((A⁻¹)ⱼⱼ): the support function of the ellipsoid in direction eⱼ. When !bounded(),
    /// lo = (−∞, −∞, −∞) and hi = (+∞, +∞, +∞), with no per-axis refinement (not even for a
    /// cylinder whose axis is aligned with z, nor for the complement of an ellipsoid).
    void bounds(glm::dvec3& lo, glm::dvec3& hi) const;

private:
    Quadric() = default;
    void precompute(); // eigenframe, canonical form, validation; throws InvalidShape

    // One side of the closest-point problem, with f replaced by σf (σ = ±1, the sign of f at the
    // query) so that the multiplier t is ≥ 0. The search variable x is s = 1 + tλp ∈ (0, 1] when
    // some normalised eigenvalue λp < 0 (a pole at s = 0), else t ∈ [0, ∞). dᵢ = 1 + tλᵢ = cᵢ + x rᵢ.
    struct Side {
        double lam[3], b[3], gam; // σ·(canonical eigenvalues, linear terms, constant)
        double c[3], r[3];        // dᵢ(x) = c[i] + x·r[i]
        double invc[3];           // 1/c[i] for axes off the pole set, 0 on it
        double alpha, tau;        // t = alpha·x + tau
        double lamP;              // the most negative normalised eigenvalue (pole side only)
        double xStart;            // x at t = 0 (1 on the pole side, 0 otherwise)
        int pole;                 // 1 when a pole exists
        bool centralOut;          // no pole, no linear term, gam < 0 (outside ellipsoid/cylinder)
        unsigned poleMask;        // bit i set when axis i has dᵢ = x exactly (c[i] = 0)
    };
    struct PoleInfo {
        bool atPole = false;
        double xneg = 0.0, xpos = 1.0, t = 0.0;
        double z[3] = {0.0, 0.0, 0.0};
    };
    static PoleInfo poleAnalysis(const Side& S, const double q[3], double G0);
    static double finish(double sigma, double t, const double q[3], const double z[3], glm::dvec3& zOut,
                         double* tHint);
    template<bool WantT>
    double solve(const glm::dvec3& q, glm::dvec3& z, double* tHint) const;
    template<bool WantT>
    double iterate(const Side& S, double sigma, double G0, const double q[3], double tStart, glm::dvec3& zOut,
                   double* tHint) const;

    glm::dmat4 mQ{0.0};
    // Centred form f = dᵀ A3 d + 2 Lᵀd + C with d = x − mO, mO the canonical centre (the vertex
    // of a paraboloid): evaluated by value()/gradient() and mapped by transformed() without
    // cancellation.
    glm::dvec3 mO{0.0};
    glm::dmat3 mA3{0.0};
    glm::dvec3 mL{0.0};
    double mC = 0.0;
    // Canonical frame: z = R (x − mO) with R's rows the orthonormal eigen-axes eᵢ, and
    // f = Σ λᵢ zᵢ² + 2 Σ bᵢ zᵢ + γ with bᵢ ≠ 0 only on (at most) one zero-eigenvalue axis.
    glm::dvec3 mAxis[3]{};
    double mLam[3]{}, mB[3]{}, mGam = 0.0;
    Side mSide[2]{}; // [0]: σ = +1 (query outside), [1]: σ = −1 (query inside)
    bool mBounded = false;
};

} // namespace lskit

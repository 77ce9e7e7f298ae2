// SPDX-License-Identifier: Apache-2.0
// Tests of lskit::Affine (lskit/transform.h): the TRS convention, inverse and composition,
// similarity detection, singular values, transformed bounds and input validation.
//
// Expected matrices are built here independently of GLM's storage order: a small row-major 3×3
// type, rotations from Rodrigues' axis-angle formula. All random numbers come from
// std::mt19937_64 with fixed seeds.
#include "lskit/transform.h"

#include "lskit/error.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>

namespace {

using glm::dvec3;
using lskit::Affine;
using lskit::Bounds;

constexpr double kPi = 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Row-major 3×3 matrix: m[row][col].
struct M3 {
    double m[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
};

M3 identity3()
{
    M3 r;
    for (int i = 0; i < 3; ++i) r.m[i][i] = 1;
    return r;
}

M3 diag3(const dvec3& s)
{
    M3 r;
    for (int i = 0; i < 3; ++i) r.m[i][i] = s[i];
    return r;
}

M3 operator*(const M3& a, const M3& b)
{
    M3 r;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            for (int k = 0; k < 3; ++k) r.m[i][j] += a.m[i][k] * b.m[k][j];
    return r;
}

dvec3 operator*(const M3& a, const dvec3& v)
{
    dvec3 r(0.0);
    for (int i = 0; i < 3; ++i)
        for (int k = 0; k < 3; ++k) r[i] += a.m[i][k] * v[k];
    return r;
}

M3 transpose3(const M3& a)
{
    M3 r;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r.m[i][j] = a.m[j][i];
    return r;
}

/// Rotation by `degrees` about the unit `axis` (right-handed), Rodrigues' formula
/// R = cos θ I + sin θ [k]× + (1 − cos θ) k kᵀ.
M3 rotation(const dvec3& axis, double degrees)
{
    const double t = degrees * kPi / 180.0, c = std::cos(t), s = std::sin(t);
    const dvec3 k = glm::normalize(axis);
    const double cross[3][3] = {{0, -k.z, k.y}, {k.z, 0, -k.x}, {-k.y, k.x, 0}};
    M3 r;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r.m[i][j] = (i == j ? c : 0.0) + s * cross[i][j] + (1 - c) * k[i] * k[j];
    return r;
}

/// The 4×4 affine matrix [l t; 0 0 0 1] in GLM's column-major layout (m[col][row]).
glm::dmat4 toGlm(const M3& l, const dvec3& t)
{
    glm::dmat4 g(1.0);
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) g[c][r] = l.m[r][c];
        g[3][r] = t[r];
    }
    return g;
}

/// The expected TRS linear part: Rz · Ry · Rx · S.
M3 expectedTRSLinear(const dvec3& rotDeg, const dvec3& scale)
{
    return rotation(dvec3(0, 0, 1), rotDeg.z) * rotation(dvec3(0, 1, 0), rotDeg.y)
           * rotation(dvec3(1, 0, 0), rotDeg.x) * diag3(scale);
}

double maxAbsDiff(const dvec3& a, const dvec3& b)
{
    const dvec3 d = glm::abs(a - b);
    return std::max(d.x, std::max(d.y, d.z));
}

#define EXPECT_VEC_NEAR(actual, expected, tol)                                                    \
    do {                                                                                        \
        const dvec3 a_ = (actual), e_ = (expected);                                             \
        EXPECT_LE(maxAbsDiff(a_, e_), (tol)) << "actual (" << a_.x << ", " << a_.y << ", " << a_.z \
                                             << "), expected (" << e_.x << ", " << e_.y << ", "  \
                                             << e_.z << ")";                                    \
    } while (0)

struct RandomTRS {
    dvec3 t, r, s;
};

RandomTRS randomTRS(std::mt19937_64& rng, bool uniformScale = false)
{
    std::uniform_real_distribution<double> tr(-10, 10), rot(-360, 360), mag(0.2, 5), coin(0, 1);
    RandomTRS x;
    x.t = dvec3(tr(rng), tr(rng), tr(rng));
    x.r = dvec3(rot(rng), rot(rng), rot(rng));
    if (uniformScale) x.s = dvec3(mag(rng));
    else x.s = dvec3(mag(rng), mag(rng), mag(rng));
    for (int i = 0; i < 3; ++i)
        if (coin(rng) < 0.3) x.s[i] = -x.s[i];
    return x;
}

dvec3 randomPoint(std::mt19937_64& rng, double half = 10)
{
    std::uniform_real_distribution<double> u(-half, half);
    return dvec3(u(rng), u(rng), u(rng));
}

// ---------------------------------------------------------------------------------------------
// fromTRS: the convention
// ---------------------------------------------------------------------------------------------

// Rotations by multiples of 90° on axis points. Tolerance 1e-15: cos 90° evaluates to 6e-17,
// so the results are exact up to a few ulps of 1.
TEST(AffineTRS, RotationsAboutEachAxis)
{
    const double tol = 1e-15;
    const auto rz = Affine::fromTRS(dvec3(0.0), dvec3(0, 0, 90), dvec3(1.0));
    EXPECT_VEC_NEAR(rz.apply(dvec3(1, 0, 0)), dvec3(0, 1, 0), tol);
    EXPECT_VEC_NEAR(rz.apply(dvec3(0, 1, 0)), dvec3(-1, 0, 0), tol);
    EXPECT_VEC_NEAR(rz.apply(dvec3(0, 0, 1)), dvec3(0, 0, 1), tol);
    const auto rx = Affine::fromTRS(dvec3(0.0), dvec3(90, 0, 0), dvec3(1.0));
    EXPECT_VEC_NEAR(rx.apply(dvec3(0, 1, 0)), dvec3(0, 0, 1), tol);
    EXPECT_VEC_NEAR(rx.apply(dvec3(0, 0, 1)), dvec3(0, -1, 0), tol);
    EXPECT_VEC_NEAR(rx.apply(dvec3(1, 0, 0)), dvec3(1, 0, 0), tol);
    const auto ry = Affine::fromTRS(dvec3(0.0), dvec3(0, 90, 0), dvec3(1.0));
    EXPECT_VEC_NEAR(ry.apply(dvec3(0, 0, 1)), dvec3(1, 0, 0), tol);
    EXPECT_VEC_NEAR(ry.apply(dvec3(1, 0, 0)), dvec3(0, 0, -1), tol);
    EXPECT_VEC_NEAR(ry.apply(dvec3(0, 1, 0)), dvec3(0, 1, 0), tol);
    // Negative and more-than-a-turn angles.
    const auto rzNeg = Affine::fromTRS(dvec3(0.0), dvec3(0, 0, -90), dvec3(1.0));
    EXPECT_VEC_NEAR(rzNeg.apply(dvec3(1, 0, 0)), dvec3(0, -1, 0), tol);
    const auto rz450 = Affine::fromTRS(dvec3(0.0), dvec3(0, 0, 450), dvec3(1.0));
    EXPECT_VEC_NEAR(rz450.apply(dvec3(1, 0, 0)), dvec3(0, 1, 0), 1e-14);
}

// The order x, then y, then z: each case gives a different result for any other order.
TEST(AffineTRS, RotationOrderIsXThenYThenZ)
{
    const double tol = 1e-15;
    auto rot = [](double x, double y, double z) { return Affine::fromTRS(dvec3(0.0), dvec3(x, y, z), dvec3(1.0)); };
    // (0,1,0) —x→ (0,0,1) —y→ (1,0,0). (y first: (0,1,0) —y→ (0,1,0) —x→ (0,0,1).)
    EXPECT_VEC_NEAR(rot(90, 90, 0).apply(dvec3(0, 1, 0)), dvec3(1, 0, 0), tol);
    // (1,0,0) —x→ (1,0,0) —z→ (0,1,0). (z first: (0,1,0) —x→ (0,0,1).)
    EXPECT_VEC_NEAR(rot(90, 0, 90).apply(dvec3(1, 0, 0)), dvec3(0, 1, 0), tol);
    // (1,0,0) —y→ (0,0,−1) —z→ (0,0,−1). (z first: (0,1,0) —y→ (0,1,0).)
    EXPECT_VEC_NEAR(rot(0, 90, 90).apply(dvec3(1, 0, 0)), dvec3(0, 0, -1), tol);
    // (0,0,1) —x→ (0,−1,0) —y→ (0,−1,0) —z→ (1,0,0).
    EXPECT_VEC_NEAR(rot(90, 90, 90).apply(dvec3(0, 0, 1)), dvec3(1, 0, 0), tol);
}

// Scale first, then rotate, then translate. Tolerance 1e-14: a few ulps of the coordinates (≤ 7).
TEST(AffineTRS, ScaleThenRotateThenTranslate)
{
    const auto m = Affine::fromTRS(dvec3(1, 2, 3), dvec3(0, 0, 90), dvec3(2, 3, 4));
    // (1,1,1) —S→ (2,3,4) —Rz→ (−3,2,4) —T→ (−2,4,7).
    EXPECT_VEC_NEAR(m.apply(dvec3(1, 1, 1)), dvec3(-2, 4, 7), 1e-14);
    // Scale before rotation: (1,0,0) —S→ (2,0,0) —Rz→ (0,2,0) (rotating first would give (0,3,0)).
    EXPECT_VEC_NEAR(m.applyLinear(dvec3(1, 0, 0)), dvec3(0, 2, 0), 1e-14);
    // Translation last: the origin goes to the translation, unscaled and unrotated.
    EXPECT_VEC_NEAR(m.apply(dvec3(0.0)), dvec3(1, 2, 3), 0.0);
}

// The whole matrix against T · Rz · Ry · Rx · S built by hand (Rodrigues rotations, row-major).
// Tolerance: entries of the linear part are sums of products of ≤ 4 factors of magnitude ≤ 5,
// rounding ≈ 1e-15; 1e-13 leaves margin. The translation column must be exact and the last row
// exactly 0 0 0 1.
TEST(AffineTRS, MatchesHandBuiltMatrix)
{
    std::mt19937_64 rng(7);
    for (int iter = 0; iter < 200; ++iter) {
        const RandomTRS x = randomTRS(rng);
        const Affine a = Affine::fromTRS(x.t, x.r, x.s);
        const M3 l = expectedTRSLinear(x.r, x.s);
        const glm::dmat4& m = a.matrix();
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) EXPECT_NEAR(m[c][r], l.m[r][c], 1e-13) << "entry [" << r << "][" << c << "]";
            EXPECT_EQ(m[3][r], x.t[r]);
        }
        EXPECT_EQ(m[0][3], 0.0);
        EXPECT_EQ(m[1][3], 0.0);
        EXPECT_EQ(m[2][3], 0.0);
        EXPECT_EQ(m[3][3], 1.0);
        // And on points (|p| ≤ 10, so 1e-12 covers the 1e-13 entry tolerance times |p|).
        for (int k = 0; k < 5; ++k) {
            const dvec3 p = randomPoint(rng);
            EXPECT_VEC_NEAR(a.apply(p), l * p + x.t, 1e-11);
            EXPECT_VEC_NEAR(a.applyLinear(p), l * p, 1e-11);
        }
    }
}

TEST(AffineTRS, IdentityCases)
{
    const Affine id;
    EXPECT_TRUE(id.isIdentity());
    EXPECT_TRUE(id.isSimilarity());
    EXPECT_EQ(id.sigmaMin(), 1.0);
    EXPECT_EQ(id.sigmaMax(), 1.0);
    EXPECT_EQ(id.apply(dvec3(1.5, -2, 3)), dvec3(1.5, -2, 3));
    EXPECT_TRUE(Affine::fromTRS(dvec3(0.0), dvec3(0.0), dvec3(1.0)).isIdentity());
    EXPECT_FALSE(Affine::fromTRS(dvec3(0, 0, 1e-9), dvec3(0.0), dvec3(1.0)).isIdentity());
    EXPECT_FALSE(Affine::fromTRS(dvec3(0.0), dvec3(0, 0, 1), dvec3(1.0)).isIdentity());
    EXPECT_FALSE(Affine::fromTRS(dvec3(0.0), dvec3(0.0), dvec3(1, 1, -1)).isIdentity());
}

// ---------------------------------------------------------------------------------------------
// Inverse and composition
// ---------------------------------------------------------------------------------------------

// applyInverse(apply(p)) = p. Tolerance 1e-11·(1 + |p| + |t|): with |p|, |t| ≤ 17 and condition
// numbers ≤ 25 the rounding error of a 4×4 inverse and two products is ≲ 25·10·eps·30 ≈ 2e-12.
TEST(AffineAlgebra, ApplyInverseRoundTrip)
{
    std::mt19937_64 rng(11);
    for (int iter = 0; iter < 200; ++iter) {
        const RandomTRS x = randomTRS(rng);
        const Affine a = Affine::fromTRS(x.t, x.r, x.s);
        for (int k = 0; k < 5; ++k) {
            const dvec3 p = randomPoint(rng);
            const double tol = 1e-11 * (1 + glm::length(p) + glm::length(x.t));
            EXPECT_VEC_NEAR(a.applyInverse(a.apply(p)), p, tol);
            EXPECT_VEC_NEAR(a.apply(a.applyInverse(p)), p, tol);
        }
        // inverse() · matrix() = I.
        const glm::dmat4 prod = a.inverse() * a.matrix();
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) EXPECT_NEAR(prod[c][r], c == r ? 1.0 : 0.0, 1e-11);
    }
    // A general (non-TRS) matrix: random entries, kept well conditioned (|det| ≥ 1).
    int tested = 0;
    for (int iter = 0; tested < 100 && iter < 10000; ++iter) {
        M3 l;
        std::uniform_real_distribution<double> e(-2, 2);
        for (auto& row : l.m)
            for (double& v : row) v = e(rng);
        const double det = l.m[0][0] * (l.m[1][1] * l.m[2][2] - l.m[1][2] * l.m[2][1])
                           - l.m[0][1] * (l.m[1][0] * l.m[2][2] - l.m[1][2] * l.m[2][0])
                           + l.m[0][2] * (l.m[1][0] * l.m[2][1] - l.m[1][1] * l.m[2][0]);
        if (std::abs(det) < 1) continue;
        ++tested;
        const dvec3 t = randomPoint(rng);
        const Affine a = Affine::fromMatrix(toGlm(l, t));
        const dvec3 p = randomPoint(rng);
        EXPECT_VEC_NEAR(a.apply(p), l * p + t, 1e-13);
        EXPECT_VEC_NEAR(a.applyInverse(a.apply(p)), p, 1e-10);
    }
    EXPECT_EQ(tested, 100);
}

// (outer * inner)(p) = outer(inner(p)). Tolerance 1e-10 (coordinates ≲ 300, a few ulps each).
TEST(AffineAlgebra, CompositionAppliesInnerFirst)
{
    // Concrete: translate by (1,0,0) after / before a 90° turn about z.
    const Affine shift = Affine::fromTRS(dvec3(1, 0, 0), dvec3(0.0), dvec3(1.0));
    const Affine turn = Affine::fromTRS(dvec3(0.0), dvec3(0, 0, 90), dvec3(1.0));
    EXPECT_VEC_NEAR((shift * turn).apply(dvec3(1, 0, 0)), dvec3(1, 1, 0), 1e-15); // turn, then shift
    EXPECT_VEC_NEAR((turn * shift).apply(dvec3(1, 0, 0)), dvec3(0, 2, 0), 1e-15); // shift, then turn
    EXPECT_VEC_NEAR((shift * turn).applyInverse(dvec3(1, 1, 0)), dvec3(1, 0, 0), 1e-15);

    std::mt19937_64 rng(13);
    for (int iter = 0; iter < 100; ++iter) {
        const RandomTRS x = randomTRS(rng), y = randomTRS(rng), z = randomTRS(rng);
        const Affine a = Affine::fromTRS(x.t, x.r, x.s), b = Affine::fromTRS(y.t, y.r, y.s),
                     c = Affine::fromTRS(z.t, z.r, z.s);
        const dvec3 p = randomPoint(rng);
        EXPECT_VEC_NEAR((a * b).apply(p), a.apply(b.apply(p)), 1e-10);
        EXPECT_VEC_NEAR((a * b).applyInverse(p), b.applyInverse(a.applyInverse(p)), 1e-10);
        EXPECT_VEC_NEAR(((a * b) * c).apply(p), (a * (b * c)).apply(p), 1e-9);
        EXPECT_VEC_NEAR((a * b).applyLinear(p), a.applyLinear(b.applyLinear(p)), 1e-10);
    }
}

// ---------------------------------------------------------------------------------------------
// Similarity, singular values
// ---------------------------------------------------------------------------------------------

TEST(AffineSimilarity, RotationWithUniformScaleIsSimilarity)
{
    std::mt19937_64 rng(17);
    for (int iter = 0; iter < 200; ++iter) {
        RandomTRS x = randomTRS(rng, true);
        x.s = glm::abs(x.s); // no mirror here
        const Affine a = Affine::fromTRS(x.t, x.r, x.s);
        EXPECT_TRUE(a.isSimilarity()) << "scale " << x.s.x;
        // scale() is the uniform scale; relative tolerance 1e-12 (eigenvalues of a nearly
        // scalar matrix are computed to a few ulps).
        EXPECT_NEAR(a.scale(), x.s.x, 1e-12 * x.s.x);
        EXPECT_NEAR(a.sigmaMin(), x.s.x, 1e-12 * x.s.x);
        EXPECT_NEAR(a.sigmaMax(), x.s.x, 1e-12 * x.s.x);
    }
    // A rotation matrix given directly (Rodrigues), with translation.
    const Affine r = Affine::fromMatrix(toGlm(rotation(dvec3(1, 2, 3), 37), dvec3(4, 5, 6)));
    EXPECT_TRUE(r.isSimilarity());
    EXPECT_NEAR(r.scale(), 1.0, 1e-12);
}

TEST(AffineSimilarity, MirrorIsSimilarity)
{
    for (const dvec3 s : {dvec3(-1, 1, 1), dvec3(1, -1, 1), dvec3(-1, -1, -1), dvec3(-2, 2, 2), dvec3(-3, -3, -3)}) {
        const Affine a = Affine::fromTRS(dvec3(1, 2, 3), dvec3(10, 20, 30), s);
        EXPECT_TRUE(a.isSimilarity()) << "scale (" << s.x << ", " << s.y << ", " << s.z << ")";
        EXPECT_NEAR(a.scale(), std::abs(s.x), 1e-12 * std::abs(s.x));
    }
    const Affine m = Affine::fromTRS(dvec3(0.0), dvec3(0.0), dvec3(-1, 1, 1));
    EXPECT_VEC_NEAR(m.apply(dvec3(1, 2, 3)), dvec3(-1, 2, 3), 0.0);
}

TEST(AffineSimilarity, NonUniformScaleAndShearAreNot)
{
    // The documented relative tolerance is 1e-9: a spread of 1e-6 is far outside it, 1e-12 inside.
    for (const dvec3 s : {dvec3(2, 1, 1), dvec3(1, 1, 1.001), dvec3(1, 1, 1 + 1e-6), dvec3(-1, 1, 2), dvec3(0.5, 3, 3)})
        EXPECT_FALSE(Affine::fromTRS(dvec3(0.0), dvec3(10, 20, 30), s).isSimilarity())
            << "scale (" << s.x << ", " << s.y << ", " << s.z << ")";
    EXPECT_TRUE(Affine::fromTRS(dvec3(0.0), dvec3(10, 20, 30), dvec3(1, 1, 1 + 1e-12)).isSimilarity());
    // Shear x += 0.5 y.
    M3 shear = identity3();
    shear.m[0][1] = 0.5;
    EXPECT_FALSE(Affine::fromMatrix(toGlm(shear, dvec3(0.0))).isSimilarity());
    // Composition: similarity ∘ similarity is one, similarity ∘ non-uniform scale is not.
    const Affine sim1 = Affine::fromTRS(dvec3(1, 0, 0), dvec3(30, 0, 0), dvec3(2.0));
    const Affine sim2 = Affine::fromTRS(dvec3(0, 1, 0), dvec3(0, 45, 10), dvec3(-0.5));
    EXPECT_TRUE((sim1 * sim2).isSimilarity());
    EXPECT_NEAR((sim1 * sim2).scale(), 1.0, 1e-12);
    const Affine squash = Affine::fromTRS(dvec3(0.0), dvec3(0.0), dvec3(1, 1, 0.5));
    EXPECT_FALSE((sim1 * squash).isSimilarity());
    EXPECT_FALSE((squash * sim1).isSimilarity());
}

/// L = U · diag(s) · Vᵀ with rotations U, V (a mirror in V when `mirror`).
M3 fromSvd(const dvec3& s, bool mirror, M3* vOut = nullptr)
{
    const M3 u = rotation(dvec3(1, -2, 0.5), 41) * rotation(dvec3(0, 1, 0), 17);
    M3 v = rotation(dvec3(-0.3, 0.4, 1), 73);
    if (mirror) v = v * diag3(dvec3(1, 1, -1));
    if (vOut) *vOut = v;
    return u * diag3(s) * transpose3(v);
}

// Tolerance 1e-12 relative: for distinct, well-separated singular values the eigenvalues of LᵀL
// are well conditioned (errors of a few ulps of σmax²).
TEST(AffineSingularValues, KnownMatrices)
{
    // diag(1, 2, 3) rotated, via fromTRS and via fromMatrix.
    const Affine a = Affine::fromTRS(dvec3(5, -6, 7), dvec3(30, 40, 50), dvec3(1, 2, 3));
    EXPECT_NEAR(a.sigmaMin(), 1.0, 1e-12);
    EXPECT_NEAR(a.sigmaMax(), 3.0, 3e-12);
    EXPECT_NEAR(a.scale(), 1.0, 1e-12); // not a similarity: scale() is sigmaMin()
    const Affine b = Affine::fromMatrix(toGlm(fromSvd(dvec3(1, 2, 3), false), dvec3(1, 2, 3)));
    EXPECT_NEAR(b.sigmaMin(), 1.0, 1e-12);
    EXPECT_NEAR(b.sigmaMax(), 3.0, 3e-12);
    const Affine c = Affine::fromMatrix(toGlm(fromSvd(dvec3(0.5, 2, 7), true), dvec3(0.0)));
    EXPECT_NEAR(c.sigmaMin(), 0.5, 0.5e-12);
    EXPECT_NEAR(c.sigmaMax(), 7.0, 7e-12);
    // Shear [[1, 1], [0, 1]] in the xy plane: σ = (1 ± √5)/2 in magnitude, and 1 for z.
    M3 shear = identity3();
    shear.m[0][1] = 1;
    const Affine s = Affine::fromMatrix(toGlm(shear, dvec3(0.0)));
    EXPECT_NEAR(s.sigmaMin(), (std::sqrt(5.0) - 1) / 2, 1e-12);
    EXPECT_NEAR(s.sigmaMax(), (std::sqrt(5.0) + 1) / 2, 1e-12);
}

// Repeated singular values. Tolerance 1e-7 relative: with a double eigenvalue the closed-form
// solution evaluates acos near ±1, where an ulp of its argument moves the angle by √eps ≈ 1.5e-8.
TEST(AffineSingularValues, RepeatedValues)
{
    for (const dvec3 sv : {dvec3(2, 2, 5), dvec3(1, 3, 3), dvec3(1, 1, 2)}) {
        const Affine a = Affine::fromMatrix(toGlm(fromSvd(sv, false), dvec3(0.0)));
        EXPECT_NEAR(a.sigmaMin(), sv.x, 1e-7 * sv.x) << sv.x << " " << sv.y << " " << sv.z;
        EXPECT_NEAR(a.sigmaMax(), sv.z, 1e-7 * sv.z) << sv.x << " " << sv.y << " " << sv.z;
        EXPECT_FALSE(a.isSimilarity());
    }
}

/// Checks, for L = U·diag(sv)·Vᵀ, that sigmaMin/sigmaMax equal sv.x/sv.z and bound the stretch
/// |L v| of the right singular vectors (where the bounds are attained) and of random directions.
void checkStretchBounds(const dvec3& sv, std::mt19937_64& rng)
{
    SCOPED_TRACE("singular values " + std::to_string(sv.x) + ", " + std::to_string(sv.y) + ", " + std::to_string(sv.z));
    std::normal_distribution<double> g(0, 1);
    M3 v;
    const M3 l = fromSvd(sv, false, &v);
    const Affine a = Affine::fromMatrix(toGlm(l, dvec3(0.0)));
    EXPECT_NEAR(a.sigmaMin(), sv.x, 1e-9 * sv.x);
    EXPECT_NEAR(a.sigmaMax(), sv.z, 1e-9 * sv.z);
    for (int k = 0; k < 3; ++k) {
        const dvec3 dir(v.m[0][k], v.m[1][k], v.m[2][k]);
        const double stretch = glm::length(a.applyLinear(dir));
        EXPECT_GE(stretch, a.sigmaMin() * (1 - 1e-9)) << "right singular vector " << k;
        EXPECT_LE(stretch, a.sigmaMax() * (1 + 1e-9)) << "right singular vector " << k;
    }
    for (int k = 0; k < 100; ++k) {
        const dvec3 dir = glm::normalize(dvec3(g(rng), g(rng), g(rng)));
        const double stretch = glm::length(a.applyLinear(dir));
        EXPECT_GE(stretch, a.sigmaMin() * (1 - 1e-9));
        EXPECT_LE(stretch, a.sigmaMax() * (1 + 1e-9));
    }
}

// The documented meaning of the singular values: for every direction v,
// sigmaMin·|v| ≤ |L v| ≤ sigmaMax·|v| (PlacedPrimitive relies on it for a conservative distance).
// Relative slack 1e-9: a backward-stable singular value computation is accurate to ≈ eps·σmax,
// i.e. eps·κ relative to σmin, ≤ 2.2e-10 for the condition numbers κ ≤ 1e6 used here.
TEST(AffineSingularValues, BoundStretchInEveryDirection)
{
    std::mt19937_64 rng(19);
    for (const dvec3 sv : {dvec3(0.5, 2, 7), dvec3(0.1, 1, 10), dvec3(1e-3, 1, 1), dvec3(1e-3, 1e-3, 1)})
        checkStretchBounds(sv, rng);
}

// The same for ill-conditioned matrices that fromMatrix accepts (|det| = 1 ≥ 1e-12·max|entry|³
// = 1e-6 and 1e-3): κ = 1e4 and 1e6. Squaring the matrix (eigenvalues of LᵀL) loses σmin there.
TEST(AffineSingularValues, IllConditionedMatrices)
{
    std::mt19937_64 rng(29);
    for (const dvec3 sv : {dvec3(1e-2, 1, 1e2), dvec3(1e-3, 1, 1e3)}) checkStretchBounds(sv, rng);
}

// ---------------------------------------------------------------------------------------------
// Bounds
// ---------------------------------------------------------------------------------------------

TEST(AffineBounds, RotatedCube)
{
    // [−1, 1]³ turned 45° about z, then moved by (10, 0, 0): x ∈ 10 ± √2, y ∈ ±√2, z ∈ ±1.
    const Affine a = Affine::fromTRS(dvec3(10, 0, 0), dvec3(0, 0, 45), dvec3(1.0));
    const Bounds b = a.apply(Bounds{dvec3(-1.0), dvec3(1.0)});
    const double r2 = std::sqrt(2.0);
    EXPECT_VEC_NEAR(b.min, dvec3(10 - r2, -r2, -1), 1e-14);
    EXPECT_VEC_NEAR(b.max, dvec3(10 + r2, r2, 1), 1e-14);
}

// The result contains every transformed corner and every transformed interior point (slack
// 1e-12·(1 + |coordinates|) for the independent matrix), and each face of it is reached by a
// transformed corner (it is the box of the eight corners, nothing larger).
TEST(AffineBounds, ContainsTransformedCornersAndIsTight)
{
    std::mt19937_64 rng(23);
    std::uniform_real_distribution<double> uni(0, 1);
    for (int iter = 0; iter < 200; ++iter) {
        const RandomTRS x = randomTRS(rng);
        const Affine a = Affine::fromTRS(x.t, x.r, x.s);
        const M3 l = expectedTRSLinear(x.r, x.s);
        const dvec3 p = randomPoint(rng), q = randomPoint(rng);
        const Bounds local{glm::min(p, q), glm::max(p, q)};
        const Bounds world = a.apply(local);
        ASSERT_TRUE(world.isFinite());
        dvec3 lo(kInf), hi(-kInf);
        for (int i = 0; i < 8; ++i) {
            const dvec3 corner((i & 1) ? local.max.x : local.min.x, (i & 2) ? local.max.y : local.min.y,
                               (i & 4) ? local.max.z : local.min.z);
            const dvec3 w = l * corner + x.t;
            const double slack = 1e-12 * (1 + glm::length(w)) * 100;
            for (int k = 0; k < 3; ++k) {
                EXPECT_GE(w[k], world.min[k] - slack);
                EXPECT_LE(w[k], world.max[k] + slack);
            }
            lo = glm::min(lo, w);
            hi = glm::max(hi, w);
        }
        const double slack = 1e-10;
        EXPECT_VEC_NEAR(world.min, lo, slack);
        EXPECT_VEC_NEAR(world.max, hi, slack);
        for (int k = 0; k < 20; ++k) {
            const dvec3 t(uni(rng), uni(rng), uni(rng));
            const dvec3 w = a.apply(local.min + t * local.extent());
            for (int j = 0; j < 3; ++j) {
                EXPECT_GE(w[j], world.min[j] - slack);
                EXPECT_LE(w[j], world.max[j] + slack);
            }
        }
    }
}

TEST(AffineBounds, EmptyAndInfinite)
{
    const Affine a = Affine::fromTRS(dvec3(1, 2, 3), dvec3(10, 20, 30), dvec3(2, 3, 4));
    EXPECT_TRUE(a.apply(Bounds::empty()).isEmpty());
    const Bounds inf = a.apply(Bounds::infinite());
    EXPECT_FALSE(inf.isEmpty());
    EXPECT_FALSE(inf.isFinite());
    for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(inf.min[k], -kInf);
        EXPECT_EQ(inf.max[k], kInf);
    }
    // Unbounded on one side only: the image of a half-infinite slab under a rotation is
    // unbounded in several directions; the result must at least contain it.
    const Bounds half = a.apply(Bounds{dvec3(-1, -1, -kInf), dvec3(1, 1, 1)});
    EXPECT_FALSE(half.isEmpty());
    const dvec3 far = a.apply(dvec3(0, 0, -1e6));
    for (int k = 0; k < 3; ++k) {
        EXPECT_LE(half.min[k], far[k]);
        EXPECT_GE(half.max[k], far[k]);
    }
}

// ---------------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------------

/// `make` must throw lskit::InvalidShape whose message contains `needle`.
template<class F>
void expectInvalid(F&& make, const std::string& needle, const std::string& what)
{
    SCOPED_TRACE(what);
    try {
        make();
        ADD_FAILURE() << "no exception; expected lskit::InvalidShape mentioning \"" << needle << "\"";
    } catch (const lskit::InvalidShape& e) {
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
            << "message \"" << e.what() << "\" does not mention \"" << needle << "\"";
    } catch (const std::exception& e) {
        ADD_FAILURE() << "wrong exception type: " << e.what();
    }
}

TEST(AffineErrors, FromMatrixRejectsNonAffineLastRow)
{
    for (int c = 0; c < 4; ++c)
        for (double bad : {0.1, -1.0, 2.0}) {
            glm::dmat4 m(1.0);
            m[c][3] = bad; // last row, column c (GLM: m[col][row])
            expectInvalid([&] { Affine::fromMatrix(m); }, "last row", "last row column " + std::to_string(c));
        }
    glm::dmat4 m(1.0);
    m[3][3] = 0.0;
    expectInvalid([&] { Affine::fromMatrix(m); }, "last row", "m33 = 0");
}

TEST(AffineErrors, FromMatrixRejectsSingular)
{
    M3 rank2; // third row = first + second
    const double rows[3][3] = {{1, 2, 3}, {0, 1, 4}, {1, 3, 7}};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) rank2.m[i][j] = rows[i][j];
    expectInvalid([&] { Affine::fromMatrix(toGlm(rank2, dvec3(1, 2, 3))); }, "singular", "rank 2");
    M3 rank1 = diag3(dvec3(0.0));
    rank1.m[0][0] = 1;
    rank1.m[1][0] = 2;
    expectInvalid([&] { Affine::fromMatrix(toGlm(rank1, dvec3(0.0))); }, "singular", "rank 1");
    expectInvalid([&] { Affine::fromMatrix(toGlm(diag3(dvec3(0.0)), dvec3(1, 0, 0))); }, "singular", "zero");
    // Relative threshold 1e-12 of the cube of the largest entry: diag(1, 1, 1e-13) is singular,
    // diag(1, 1, 1e-11) is not, and a uniformly tiny rotation is fine.
    expectInvalid([&] { Affine::fromMatrix(toGlm(diag3(dvec3(1, 1, 1e-13)), dvec3(0.0))); }, "singular", "near");
    EXPECT_NO_THROW(Affine::fromMatrix(toGlm(diag3(dvec3(1, 1, 1e-11)), dvec3(0.0))));
    M3 tiny = rotation(dvec3(1, 1, 0), 30);
    for (auto& row : tiny.m)
        for (double& v : row) v *= 1e-6;
    EXPECT_NO_THROW(Affine::fromMatrix(toGlm(tiny, dvec3(0.0))));
}

TEST(AffineErrors, FromMatrixRejectsNonFinite)
{
    for (double bad : {kNaN, kInf, -kInf})
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) {
                glm::dmat4 m(1.0);
                m[c][r] = bad;
                expectInvalid([&] { Affine::fromMatrix(m); }, "not finite",
                              "entry row " + std::to_string(r) + " col " + std::to_string(c));
            }
}

TEST(AffineErrors, FromTRSRejectsZeroAndNonFinite)
{
    for (int k = 0; k < 3; ++k)
        for (double bad : {0.0, -0.0, kNaN, kInf}) {
            dvec3 s(1.0);
            s[k] = bad;
            expectInvalid([&] { Affine::fromTRS(dvec3(0.0), dvec3(0.0), s); }, "scale",
                          "scale[" + std::to_string(k) + "]");
            dvec3 t(0.0), r(0.0);
            if (bad != 0.0) {
                t[k] = bad;
                r[k] = bad;
                expectInvalid([&] { Affine::fromTRS(t, dvec3(0.0), dvec3(1.0)); }, "translate", "translate");
                expectInvalid([&] { Affine::fromTRS(dvec3(0.0), r, dvec3(1.0)); }, "rotate", "rotate");
            }
        }
    EXPECT_NO_THROW(Affine::fromTRS(dvec3(0.0), dvec3(0.0), dvec3(-1e-3, 1e3, 1)));
}

TEST(AffineErrors, ErrorsAreInputErrors)
{
    // The CLI maps InputError to exit code 2: InvalidShape must be one.
    try {
        Affine::fromTRS(dvec3(0.0), dvec3(0.0), dvec3(0.0));
        FAIL() << "no exception";
    } catch (const lskit::InputError& e) {
        EXPECT_NE(dynamic_cast<const lskit::InvalidShape*>(&e), nullptr);
    }
}

} // namespace

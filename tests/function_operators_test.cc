// SPDX-License-Identifier: Apache-2.0
// Tests for lskit/function_operators.h (the lab's ε operators on analytic fields) and the
// cross-check of Quadric::curvature against numerical differentiation of the exact distance.
//
// Error model used for every tolerance below (double precision, u = 2^-53 ≈ 1.1e-16):
//   truncation of the central differences  C·ε²  (C from the field's 3rd/4th derivatives),
//   round-off                              ~ u·S/ε (gradient), ~ u·S/ε² (2nd derivatives),
// with S the size of the sampled values and coordinates (≈ 1 here). Order checks use steps
// where the truncation term exceeds the round-off by several decades.
#include "lskit/function_operators.h"

#include "lskit/error.h"
#include "lskit/primitives.h"
#include "lskit/quadric.h"
#include "lskit/shape.h"

#include <gtest/gtest.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "test_random.h"

namespace {

using glm::dmat3;
using glm::dmat4;
using glm::dvec3;
using lskit::Field;
using lskit::Quadric;

using lskit_test::Rng;

/// A random affine map world = A·local + T: rotation · diag(0.6…1.6) · shear, translation in [−1, 1]³.
dmat4 randomAffine(std::uint64_t seed)
{
    Rng r(seed);
    const dmat3 R = lskit_test::randomRotation(r);
    dmat3 S(1.0);
    for (int i = 0; i < 3; ++i) S[i][i] = r.uni(0.6, 1.6);
    dmat3 Sh(1.0);
    Sh[1][0] = r.uni(-0.3, 0.3);
    Sh[2][1] = r.uni(-0.3, 0.3);
    dmat4 M(R * S * Sh);
    M[3] = glm::dvec4(r.box(1.0), 1.0);
    return M;
}

double observedOrder(double eCoarse, double eFine, double ratio) { return std::log(eCoarse / eFine) / std::log(ratio); }

} // namespace

// -------------------------------------------------------------------------------------------------
// The exact sphere distance: everything, the Laplacian form included, converges at order 2.

TEST(FunctionOperators, SphereDistanceConvergesAtSecondOrder)
{
    const lskit::Sphere sphere(0.8, dvec3(0.1, -0.2, 0.3));
    const Field f = [&](const dvec3& p) { return sphere.distance(p); };
    Rng rng(1);
    std::vector<dvec3> dirs;
    for (int i = 0; i < 40; ++i) dirs.push_back(rng.unit());
    const std::vector<double> radii = {0.6, 0.8, 1.0}; // inside, on, outside the surface
    const std::vector<double> steps = {0.04, 0.02, 0.01, 0.005};
    // max errors per step: gradient (vector), H divergence, K, H Laplacian
    std::vector<std::array<double, 4>> err(steps.size(), {0, 0, 0, 0});
    for (std::size_t s = 0; s < steps.size(); ++s)
        for (const dvec3& d : dirs)
            for (double r : radii) {
                const dvec3 x = sphere.center + r * d;
                const lskit::FdCurvature c = lskit::fdCurvature(f, x, steps[s]);
                err[s][0] = std::max(err[s][0], glm::length(c.gradient - d));
                err[s][1] = std::max(err[s][1], std::abs(c.H - 1 / r));
                err[s][2] = std::max(err[s][2], std::abs(c.K - 1 / (r * r)));
                err[s][3] = std::max(err[s][3], std::abs(c.laplacianH - 1 / r));
                EXPECT_FALSE(std::isnan(c.k1) || std::isnan(c.k2)); // umbilic: H² − K clamped
                EXPECT_GE(c.k1, c.k2);
                // the single-purpose entry points agree with fdCurvature exactly
                if (s == 0 && r == 0.8) {
                    EXPECT_EQ(lskit::fdMeanCurvature(f, x, steps[s]), c.H);
                    EXPECT_EQ(lskit::fdGaussianCurvature(f, x, steps[s]), c.K);
                    EXPECT_EQ(lskit::fdLaplacianMeanCurvature(f, x, steps[s]), c.laplacianH);
                    EXPECT_EQ(lskit::fdGradient(f, x, steps[s]), c.gradient);
                    EXPECT_EQ(lskit::fdNormal(f, x, steps[s]), c.normal);
                }
            }
    for (std::size_t s = 1; s < steps.size(); ++s)
        for (int q = 0; q < 4; ++q) {
            const double p = observedOrder(err[s - 1][q], err[s][q], 2.0);
            EXPECT_GT(p, 1.9) << "quantity " << q << " step " << steps[s];
            EXPECT_LT(p, 2.1) << "quantity " << q << " step " << steps[s];
        }
    // Absolute size at ε = 0.005 on radii ≥ 0.6: C·ε² with C ≲ 1/r³ ≈ 5 → ≤ 1.2e-4 (H, K ~ 2/r⁴).
    EXPECT_LT(err.back()[1], 1.2e-4);
    EXPECT_LT(err.back()[3], 1.2e-4);
    EXPECT_LT(err.back()[2], 4e-4);
}

TEST(FunctionOperators, RoundOffTakesOverForTinySteps)
{
    // The lab's "smaller ε is better, down to floating-point limits": below ε ≈ 1e-4 the
    // 2nd-derivative round-off u/ε² exceeds the truncation ε²; at ε = 1e-7 it is ~1e-2.
    const lskit::Sphere sphere(1.0, dvec3(0.3, 0.2, 0.1));
    const Field f = [&](const dvec3& p) { return sphere.distance(p); };
    Rng rng(2);
    double eBest = 0, eTiny = 0;
    for (int i = 0; i < 50; ++i) {
        const dvec3 x = sphere.center + rng.unit();
        eBest = std::max(eBest, std::abs(lskit::fdMeanCurvature(f, x, 1e-4) - 1.0));
        eTiny = std::max(eTiny, std::abs(lskit::fdMeanCurvature(f, x, 1e-7) - 1.0));
    }
    EXPECT_LT(eBest, 1e-6);
    EXPECT_GT(eTiny, 100 * eBest);
}

// -------------------------------------------------------------------------------------------------
// The algebraic value of quadrics: the divergence form and K converge to Quadric::curvature, the
// Laplacian form converges to ½Δf = tr Q₃ₓ₃, which is not H.

TEST(FunctionOperators, QuadricAlgebraicValue)
{
    struct Preset {
        const char* name;
        Quadric q;
    };
    const std::vector<Preset> presets = {
        {"sphere", Quadric::sphere(1.0)},
        {"ellipsoid", Quadric::ellipsoid(1.0, 0.8, 0.6)},
        {"elliptic_cylinder", Quadric::ellipticCylinder(0.8, 0.5)},
        {"elliptic_paraboloid", Quadric::ellipticParaboloid(1.0, 0.8)},
        {"hyperboloid1", Quadric::hyperboloid(0.8, 0.6, 0.7, 1)},
    };
    const std::vector<double> steps = {0.02, 0.01, 0.005};
    for (std::size_t pi = 0; pi < presets.size(); ++pi) {
        const Quadric q = presets[pi].q.transformed(randomAffine(10 + pi));
        const Field f = [&](const dvec3& p) { return q.value(p); };
        const dmat3 hs = q.hessian();
        const double halfLaplacian = 0.5 * (hs[0][0] + hs[1][1] + hs[2][2]);
        Rng rng(20 + pi);
        std::vector<double> eH(steps.size(), 0.0);
        double lapGap = 1e300, lapDrift = 0, eK = 0;
        int got = 0;
        for (int k = 0; k < 400 && got < 30; ++k) {
            const dvec3 x = q.closestPoint(rng.box(1.5)).point;
            const auto cv = q.curvature(x);
            const double kmax = std::max(std::abs(cv.k1), std::abs(cv.k2));
            if (!(kmax < 6.0)) continue; // keep ε·k small: the order check needs the asymptotic regime
            ++got;
            for (std::size_t s = 0; s < steps.size(); ++s) {
                const lskit::FdCurvature c = lskit::fdCurvature(f, x, steps[s]);
                eH[s] = std::max(eH[s], std::abs(c.H - cv.H));
                // f is quadratic: the FD gradient and Hessian are exact up to round-off
                // (u·S/ε² ≈ 1e-12 at ε = 0.005, amplified by |g|⁻² ≲ 1e2): K to 1e-8.
                eK = std::max(eK, std::abs(c.K - cv.K));
                EXPECT_LT(glm::length(c.normal - cv.normal), 1e-10) << presets[pi].name;
                lapDrift = std::max(lapDrift, std::abs(c.laplacianH - halfLaplacian));
                lapGap = std::min(lapGap, std::abs(c.laplacianH - cv.H));
            }
        }
        ASSERT_EQ(got, 30) << presets[pi].name;
        for (std::size_t s = 1; s < steps.size(); ++s) {
            const double p = observedOrder(eH[s - 1], eH[s], 2.0);
            EXPECT_GT(p, 1.8) << presets[pi].name;
            EXPECT_LT(p, 2.2) << presets[pi].name;
        }
        EXPECT_LT(eK, 1e-8) << presets[pi].name;
        // The Laplacian form does not converge to H: it sits at ½Δf (to round-off) for every ε,
        // at least 0.1 away from H at every sampled point.
        EXPECT_LT(lapDrift, 1e-8) << presets[pi].name;
        EXPECT_GT(lapGap, 0.1) << presets[pi].name;
    }
}

TEST(FunctionOperators, TorusDistanceAndCsgNode)
{
    // A torus distance: H from the closed form (tube 1/r, around the axis cosθ/(R + r cosθ)).
    const lskit::Torus torus(1.0, 0.4);
    const Field f = [&](const dvec3& p) { return torus.distance(p); };
    const double R = 1.0, r = 0.4;
    std::vector<double> err = {0, 0};
    const double steps[2] = {0.01, 0.005};
    for (int s = 0; s < 2; ++s)
        for (double th = 0.1; th < 6.2; th += 0.7)
            for (double ph : {0.3, 2.0, 4.1}) {
                const dvec3 x((R + r * std::cos(th)) * std::cos(ph), (R + r * std::cos(th)) * std::sin(ph),
                              r * std::sin(th));
                const double kTube = 1 / r, kRing = std::cos(th) / (R + r * std::cos(th));
                const lskit::FdCurvature c = lskit::fdCurvature(f, x, steps[s]);
                err[s] = std::max({err[s], std::abs(c.H - 0.5 * (kTube + kRing)), std::abs(c.K - kTube * kRing),
                                   std::abs(c.laplacianH - 0.5 * (kTube + kRing))});
            }
    const double p = observedOrder(err[0], err[1], 2.0);
    EXPECT_GT(p, 1.8);
    EXPECT_LT(p, 2.2);

    // A scene node (sharp union of two spheres) evaluated as a field: away from the other
    // sphere and the intersection curve it is that sphere's distance.
    lskit::Shape node;
    node.node = lskit::CsgOp::Union;
    lskit::Shape a, b;
    a.node = lskit::PlacedPrimitive{lskit::Sphere(0.5, dvec3(-0.4, 0, 0)), lskit::Affine()};
    b.node = lskit::PlacedPrimitive{lskit::Sphere(0.5, dvec3(0.4, 0, 0)), lskit::Affine()};
    node.children = {a, b};
    const Field g = [&](const dvec3& p) { return node.evaluate(p); };
    const dvec3 x(-0.9, 0.0, 0.0); // on the left sphere, far from the right one
    const lskit::FdCurvature c = lskit::fdCurvature(g, x, 1e-3);
    EXPECT_NEAR(c.H, 2.0, 1e-5);
    EXPECT_NEAR(c.K, 4.0, 1e-4);
    EXPECT_NEAR(glm::length(c.normal - dvec3(-1, 0, 0)), 0.0, 1e-9);
}

TEST(FunctionOperators, ErrorsAndSingularPoints)
{
    const Quadric s = Quadric::sphere(1.0);
    const Field f = [&](const dvec3& p) { return s.value(p); };
    for (double bad : {0.0, -1e-3, std::nan(""), HUGE_VAL}) {
        EXPECT_THROW(lskit::fdGradient(f, dvec3(1, 0, 0), bad), lskit::InputError);
        EXPECT_THROW(lskit::fdCurvature(f, dvec3(1, 0, 0), bad), lskit::InputError);
        EXPECT_THROW(lskit::fdHessian(f, dvec3(1, 0, 0), bad), lskit::InputError);
        EXPECT_THROW(lskit::fdMeanCurvature(f, dvec3(1, 0, 0), bad), lskit::InputError);
    }
    // At the centre the FD gradient vanishes exactly (symmetric samples): no normal, NaN curvature.
    const lskit::FdCurvature c = lskit::fdCurvature(f, dvec3(0.0), 0.125);
    EXPECT_EQ(c.normal, dvec3(0.0));
    EXPECT_TRUE(std::isnan(c.H));
    EXPECT_TRUE(std::isnan(c.K));
    EXPECT_TRUE(std::isnan(lskit::fdMeanCurvature(f, dvec3(0.0), 0.125)));
    EXPECT_EQ(lskit::fdNormal(f, dvec3(0.0), 0.125), dvec3(0.0));
    // The FD Hessian of a quadratic is its exact Hessian 2Q₃ₓ₃ (up to round-off).
    const Quadric e = Quadric::ellipsoid(1.0, 0.8, 0.6).transformed(randomAffine(3));
    const dmat3 h = lskit::fdHessian([&](const dvec3& p) { return e.value(p); }, dvec3(0.2, 0.1, -0.3), 0.01);
    const dmat3 he = e.hessian();
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(h[i][j], he[i][j], 1e-9);
}

// -------------------------------------------------------------------------------------------------
// Cross-check required by issue 4: Quadric::curvature's closed forms against the Hessian of the
// exact distance (Quadric::signedDistance) by Richardson-extrapolated central differences.
//
// At a surface point x with normal n the distance d is smooth, ∇d = n and ∇²d is the shape
// operator Σ kᵢ dirᵢ dirᵢᵀ (zero along n). Off the surface, at y = x + t·n, the level set of d is
// the offset surface with curvatures kᵢ/(1 + t kᵢ) and the same principal directions (the
// correction the accuracy report applies). The FD Hessian D(h) has error c₂h² + c₄h⁴ + round-off
// ~u·S/h²; R(h) = (4 D(h/2) − D(h)) / 3 removes c₂h². With h = 5e-3·ρ (ρ = the smallest radius of
// curvature, capped at 1) the budget is c₄h⁴ ~ (h/ρ)⁴/ρ ≈ 6e-10/ρ plus round-off
// ≈ 5·u·S/h² ≈ 1e-10/ρ² (S ≈ 3, the size of the coordinates). Measured worst case over the
// 7 presets × 3 transforms × 6 points × 3 offsets: 2.1e-8 (elliptic cone near its apex cut-off,
// where the higher derivatives of the curvature are largest). Tolerance 1e-7·max(1, |k|max),
// 200× tighter than the plain-FD check in quadric_test.cc.

TEST(QuadricCurvature, MatchesRichardsonHessianOfExactDistance)
{
    struct Preset {
        const char* name;
        Quadric q;
        bool cone;
    };
    const std::vector<Preset> presets = {
        {"ellipsoid", Quadric::ellipsoid(1.0, 0.7, 0.5), false},
        {"elliptic_cylinder", Quadric::ellipticCylinder(0.9, 0.5), false},
        {"elliptic_cone", Quadric::ellipticCone(0.6, 0.4, 1.0), true},
        {"elliptic_paraboloid", Quadric::ellipticParaboloid(1.0, 0.7), false},
        {"hyperbolic_paraboloid", Quadric::hyperbolicParaboloid(1.0, 0.8), false},
        {"hyperboloid1", Quadric::hyperboloid(0.8, 0.6, 0.7, 1), false},
        {"hyperboloid2", Quadric::hyperboloid(0.8, 0.6, 0.7, 2), false},
    };
    for (int transform = 0; transform < 3; ++transform)
        for (std::size_t pi = 0; pi < presets.size(); ++pi) {
            const dmat4 M = transform == 0 ? dmat4(1.0) : randomAffine(100 * transform + pi);
            const Quadric q = presets[pi].q.transformed(M);
            const Field d = [&](const dvec3& p) { return q.signedDistance(p); };
            const dvec3 apex = dvec3(M[3]); // cone apex (the local origin)
            Rng rng(1000 * transform + pi);
            int got = 0;
            for (int k = 0; k < 500 && got < 6; ++k) {
                const dvec3 x = q.closestPoint(dvec3(M[3]) + rng.box(1.5)).point;
                if (presets[pi].cone && glm::length(x - apex) < 0.4) continue;
                const auto cv = q.curvature(x);
                const double kmax = std::max(std::abs(cv.k1), std::abs(cv.k2));
                if (!(kmax < 10.0)) continue;
                const double rho = std::min(1.0, 1.0 / std::max(kmax, 1e-12));
                for (double t : {0.0, 0.05 * rho, -0.05 * rho}) {
                    const dvec3 y = x + t * cv.normal;
                    const double h = 5e-3 * rho;
                    const dmat3 Dh = lskit::fdHessian(d, y, h), Dh2 = lskit::fdHessian(d, y, h / 2);
                    const dmat3 R = (4.0 * Dh2 - Dh) / 3.0;
                    const double k1 = cv.k1 / (1 + t * cv.k1), k2 = cv.k2 / (1 + t * cv.k2);
                    const dmat3 expect = k1 * glm::outerProduct(cv.dir1, cv.dir1) + k2 * glm::outerProduct(cv.dir2, cv.dir2);
                    const double tol = 1e-7 * std::max(1.0, kmax);
                    for (int i = 0; i < 3; ++i)
                        for (int j = 0; j < 3; ++j)
                            EXPECT_NEAR(R[i][j], expect[i][j], tol)
                                << presets[pi].name << " transform " << transform << " t " << t << " (" << i << "," << j
                                << ")";
                    const double H = 0.5 * (R[0][0] + R[1][1] + R[2][2]);
                    // K = σ₂(∇²d) (sum of principal 2×2 minors, the n direction contributing 0)
                    const double K = R[0][0] * R[1][1] - R[0][1] * R[1][0] + R[0][0] * R[2][2] - R[0][2] * R[2][0]
                                     + R[1][1] * R[2][2] - R[1][2] * R[2][1];
                    EXPECT_NEAR(H, 0.5 * (k1 + k2), tol) << presets[pi].name;
                    EXPECT_NEAR(K, k1 * k2, tol * std::max(1.0, kmax)) << presets[pi].name;
                    // and ∇d = n (the closed-form normal), by the FD gradient
                    const dvec3 g = (4.0 * lskit::fdGradient(d, y, h / 2) - lskit::fdGradient(d, y, h)) / 3.0;
                    EXPECT_LT(glm::length(g - cv.normal), 1e-9) << presets[pi].name;
                }
                ++got;
            }
            EXPECT_EQ(got, 6) << presets[pi].name << " transform " << transform;
        }
}

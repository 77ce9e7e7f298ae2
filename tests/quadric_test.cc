// SPDX-License-Identifier: Apache-2.0
// Tests for lskit::Quadric: exact closest point / signed distance against an independent brute-force
// reference, curvature against closed forms and finite differences, bounds, and every error path.
//
// The reference never uses Quadric's matrix or solver: it samples each preset's own
// parametrisation S(u, v) (written out below from the textbook equations), maps the samples by the
// affine transform M, takes the best few candidates, and refines each by damped Newton on
// D(u, v) = |M S(u, v) − p|² with finite-difference derivatives. At a minimum D is stationary, so
// a parameter error δ only changes D by O(δ²); with δ ~ 1e-10 (finite-difference gradient error)
// the reference distance is good to ~1e-15, far below the 1e-9 tolerance under test.
#include "lskit/quadric.h"

#include "lskit/error.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "test_random.h"

namespace {

using glm::dmat3;
using glm::dmat4;
using glm::dvec3;
using glm::dvec4;
using lskit::InvalidShape;
using lskit::Quadric;

constexpr double kPi = 3.14159265358979323846;

// Deterministic uniform numbers: mt19937_64's output sequence is fixed by the standard, the
// standard distributions are not, so we convert the raw bits ourselves.
using lskit_test::Rng;

// ---------------------------------------------------------------------------------------------
// Affine transforms (world = A·local + T).

struct Affine {
    dmat3 A{1.0};
    dvec3 T{0.0};
    dmat4 matrix() const
    {
        dmat4 M(A);
        M[3] = glm::dvec4(T, 1.0);
        return M;
    }
    dvec3 apply(const dvec3& p) const { return A * p + T; }
    dvec3 applyInverse(const dvec3& p) const { return glm::inverse(A) * (p - T); }
    static double frob(const dmat3& m)
    {
        double s = 0.0;
        for (int i = 0; i < 3; ++i) s += glm::dot(m[i], m[i]);
        return std::sqrt(s);
    }
    double norm() const { return frob(A); }                     // ≥ the largest singular value
    double invNorm() const { return frob(glm::inverse(A)); }    // ≥ 1 / the smallest singular value
};

using lskit_test::randomRotation;

// kind 0: identity; 1: rotation + translation; 2: + non-uniform scale; 3: + shear.
Affine randomAffine(int kind, std::uint64_t seed)
{
    Rng r(seed);
    Affine a;
    if (kind == 0) return a;
    const dmat3 R1 = randomRotation(r);
    a.T = r.box(1.0);
    if (kind == 1) {
        a.A = R1;
        return a;
    }
    dmat3 S(1.0);
    for (int i = 0; i < 3; ++i) S[i][i] = r.uni(0.6, 1.6);
    if (kind == 2) {
        a.A = R1 * S;
        return a;
    }
    dmat3 Sh(1.0);
    Sh[1][0] = r.uni(-0.3, 0.3);
    Sh[2][0] = r.uni(-0.3, 0.3);
    Sh[2][1] = r.uni(-0.3, 0.3);
    a.A = R1 * Sh * S * randomRotation(r);
    return a;
}

// ---------------------------------------------------------------------------------------------
// Preset descriptions: the quadric, its equation (local, written independently) and a
// parametrisation of the surface part inside the box |x|∞ ≤ kWindow.

constexpr double kWindow = 8.0;

struct Chart {
    std::function<dvec3(double, double)> S;
    double u0, u1;
    int nu;
    bool uPeriodic;
    double v0, v1;
    int nv;
};

struct Spec {
    std::string name;
    Quadric q;
    std::function<double(const dvec3&)> f; // local implicit function, inside < 0
    std::vector<Chart> charts;
    double scale;              // a length typical of the shape (largest radius)
    std::vector<dvec3> special; // local points of interest (centre, apex, axis, vertices)
    bool thin = false;          // curvature up to ~1e3: beyond the finite-difference curvature check
};

Chart periodicChart(std::function<dvec3(double, double)> S, double v0, double v1, int nv, int nphi = 96)
{
    return Chart{std::move(S), 0.0, 2.0 * kPi, nphi, true, v0, v1, nv};
}

std::vector<Spec> allSpecs()
{
    std::vector<Spec> s;
    const double W = kWindow;
    {
        Spec p{"plane", Quadric::plane({0, 0, 1}, 0.0), [](const dvec3& x) { return x.z; }, {}, 1.0, {{0, 0, 0.5}}};
        p.charts.push_back({[](double u, double v) { return dvec3(u, v, 0.0); }, -W, W, 40, false, -W, W, 40});
        s.push_back(p);
    }
    auto ellipsoid = [&](const std::string& name, double a, double b, double c) {
        Spec e{name, Quadric::ellipsoid(a, b, c),
               [=](const dvec3& x) { return x.x * x.x / (a * a) + x.y * x.y / (b * b) + x.z * x.z / (c * c) - 1.0; },
               {}, std::max({a, b, c}),
               {{0, 0, 0}, {0.3 * a, 0, 0}, {0, 0.5 * b, 0}, {0, 0, 0.2 * c}, {0.1, 0.1, 0}, {2 * a, 0, 0}, {0, 0, 2 * c}}};
        e.charts.push_back(periodicChart(
            [=](double phi, double th) {
                return dvec3(a * std::sin(th) * std::cos(phi), b * std::sin(th) * std::sin(phi), c * std::cos(th));
            },
            0.0, kPi, 64, 128));
        s.push_back(e);
    };
    {
        const double r = 1.1;
        Spec e{"sphere", Quadric::sphere(r), [=](const dvec3& x) { return glm::dot(x, x) - r * r; }, {}, r,
               {{0, 0, 0}, {0.4, 0, 0}, {0, 0, 2.0}}};
        e.charts.push_back(periodicChart(
            [=](double phi, double th) {
                return dvec3(r * std::sin(th) * std::cos(phi), r * std::sin(th) * std::sin(phi), r * std::cos(th));
            },
            0.0, kPi, 64, 128));
        s.push_back(e);
    }
    ellipsoid("ellipsoid(1,0.7,0.4)", 1.0, 0.7, 0.4);
    ellipsoid("spheroid(1.3,1.3,0.6)", 1.3, 1.3, 0.6);
    ellipsoid("needle(1,0.05,0.03)", 1.0, 0.05, 0.03);
    s.back().thin = true;
    auto cylinder = [&](double a, double b) {
        Spec e{"cylinder(" + std::to_string(a) + "," + std::to_string(b) + ")", Quadric::ellipticCylinder(a, b),
               [=](const dvec3& x) { return x.x * x.x / (a * a) + x.y * x.y / (b * b) - 1.0; }, {}, std::max(a, b),
               {{0, 0, 0}, {0, 0, 1.3}, {0.2 * a, 0, 0.5}, {0, 0.3 * b, -0.7}, {3 * a, 0, 0}}};
        e.charts.push_back(periodicChart(
            [=](double phi, double z) { return dvec3(a * std::cos(phi), b * std::sin(phi), z); }, -W, W, 160));
        s.push_back(e);
    };
    cylinder(1.0, 0.6);
    cylinder(0.8, 0.8);
    auto cone = [&](double a, double b, double c) {
        Spec e{"cone(" + std::to_string(a) + "," + std::to_string(b) + "," + std::to_string(c) + ")",
               Quadric::ellipticCone(a, b, c),
               [=](const dvec3& x) { return x.x * x.x / (a * a) + x.y * x.y / (b * b) - x.z * x.z / (c * c); }, {},
               std::max({a, b, c}),
               {{0, 0, 0}, {0, 0, 1.0}, {0, 0, -0.7}, {0.5, 0, 0}, {0, 0.4, 0}, {0.3, 0, 0.2}, {1e-3, 0, 0}}};
        e.charts.push_back(periodicChart(
            [=](double phi, double r) { return dvec3(a * r * std::cos(phi), b * r * std::sin(phi), c * r); },
            -W / c, W / c, 140));
        s.push_back(e);
    };
    cone(1.0, 0.6, 1.2);
    cone(0.7, 0.7, 1.0);
    cone(0.05, 0.08, 1.0);
    s.back().thin = true;
    auto paraboloid = [&](double a, double b) {
        Spec e{"elliptic paraboloid(" + std::to_string(a) + "," + std::to_string(b) + ")",
               Quadric::ellipticParaboloid(a, b),
               [=](const dvec3& x) { return x.x * x.x / (a * a) + x.y * x.y / (b * b) - x.z; }, {},
               std::max(a, b), {{0, 0, 0.3}, {0, 0, 1.5}, {0, 0, -1}, {0.2, 0, 1}, {0, 0.3, 0.8}}};
        e.charts.push_back({[=](double u, double v) { return dvec3(u, v, u * u / (a * a) + v * v / (b * b)); }, -W, W,
                            160, false, -W, W, 160});
        s.push_back(e);
    };
    paraboloid(1.0, 0.7);
    paraboloid(0.8, 0.8);
    auto saddle = [&](double a, double b) {
        Spec e{"hyperbolic paraboloid(" + std::to_string(a) + "," + std::to_string(b) + ")",
               Quadric::hyperbolicParaboloid(a, b),
               [=](const dvec3& x) { return x.x * x.x / (a * a) - x.y * x.y / (b * b) - x.z; }, {}, std::max(a, b),
               {{0, 0, 0}, {0, 0, 0.5}, {0, 0, -0.5}, {0.3, 0, 0}, {0, 0.3, 0}, {0, 0, 2}}};
        e.charts.push_back({[=](double u, double v) { return dvec3(u, v, u * u / (a * a) - v * v / (b * b)); }, -W, W,
                            160, false, -W, W, 160});
        s.push_back(e);
    };
    saddle(1.0, 0.8);
    saddle(1.0, 1.0);
    auto hyp1 = [&](double a, double b, double c) {
        Spec e{"hyperboloid1(" + std::to_string(a) + "," + std::to_string(b) + "," + std::to_string(c) + ")",
               Quadric::hyperboloid(a, b, c, 1),
               [=](const dvec3& x) {
                   return x.x * x.x / (a * a) + x.y * x.y / (b * b) - x.z * x.z / (c * c) - 1.0;
               },
               {}, std::max({a, b, c}), {{0, 0, 0}, {0, 0, 1}, {0.3, 0, 0}, {2, 0, 0}, {0, 1.5, 0}, {0, 0.2, 0.5}}};
        const double um = std::asinh(W / c);
        e.charts.push_back(periodicChart(
            [=](double phi, double u) {
                return dvec3(a * std::cosh(u) * std::cos(phi), b * std::cosh(u) * std::sin(phi), c * std::sinh(u));
            },
            -um, um, 120));
        s.push_back(e);
    };
    hyp1(1.0, 0.7, 0.8);
    hyp1(0.05, 0.04, 1.0);
    s.back().thin = true;
    auto hyp2 = [&](double a, double b, double c) {
        Spec e{"hyperboloid2(" + std::to_string(a) + "," + std::to_string(b) + "," + std::to_string(c) + ")",
               Quadric::hyperboloid(a, b, c, 2),
               [=](const dvec3& x) {
                   return x.x * x.x / (a * a) + x.y * x.y / (b * b) - x.z * x.z / (c * c) + 1.0;
               },
               {}, std::max({a, b, c}), {{0, 0, 0}, {0, 0, 2}, {0, 0, -1.5}, {0.5, 0, 0}, {0, 0, 0.3}, {0.2, 0, 1.2}}};
        const double um = std::acosh(W / c);
        for (double sgn : {1.0, -1.0})
            e.charts.push_back(periodicChart(
                [=](double phi, double u) {
                    return dvec3(a * std::sinh(u) * std::cos(phi), b * std::sinh(u) * std::sin(phi),
                                 sgn * c * std::cosh(u));
                },
                0.0, um, 90));
        s.push_back(e);
    };
    hyp2(0.9, 0.6, 0.7);
    hyp2(1.0, 1.0, 1.0);
    return s;
}

// ---------------------------------------------------------------------------------------------
// Brute-force reference.

class Reference {
public:
    Reference(const Spec& spec, const Affine& M) : mSpec(spec), mM(M)
    {
        for (const Chart& c : spec.charts) {
            std::vector<dvec3> pts;
            pts.reserve(std::size_t(c.nu) * c.nv);
            for (int i = 0; i < c.nu; ++i)
                for (int j = 0; j < c.nv; ++j) pts.push_back(M.apply(c.S(uAt(c, i), vAt(c, j))));
            mSamples.push_back(std::move(pts));
        }
    }

    struct Result {
        double distance; // unsigned
        dvec3 point;
        double upper;    // distance to the nearest raw sample (an upper bound)
    };

    Result nearest(const dvec3& p) const
    {
        struct Cand {
            double D;
            int chart, i, j;
        };
        constexpr int B = 8; // block size: the best sample of each B×B block is a candidate
        std::vector<Cand> cands;
        double best = std::numeric_limits<double>::infinity();
        for (std::size_t k = 0; k < mSamples.size(); ++k) {
            const Chart& c = mSpec.charts[k];
            const int nbu = (c.nu + B - 1) / B, nbv = (c.nv + B - 1) / B;
            std::vector<Cand> blocks(std::size_t(nbu) * nbv, Cand{std::numeric_limits<double>::infinity(), int(k), 0, 0});
            const dvec3* s = mSamples[k].data();
            for (int i = 0; i < c.nu; ++i)
                for (int j = 0; j < c.nv; ++j) {
                    const dvec3 r = s[std::size_t(i) * c.nv + j] - p;
                    const double D = glm::dot(r, r);
                    Cand& b = blocks[std::size_t(i / B) * nbv + j / B];
                    if (D < b.D) b = Cand{D, int(k), i, j};
                }
            for (const Cand& b : blocks) {
                best = std::min(best, b.D);
                cands.push_back(b);
            }
        }
        std::sort(cands.begin(), cands.end(), [](const Cand& a, const Cand& b) { return a.D < b.D; });
        Result res{std::numeric_limits<double>::infinity(), dvec3(0.0), std::sqrt(best)};
        for (std::size_t n = 0; n < std::min<std::size_t>(cands.size(), 8); ++n) {
            const Chart& c = mSpec.charts[cands[n].chart];
            dvec3 X;
            const double D = refine(c, uAt(c, cands[n].i), vAt(c, cands[n].j), p, X);
            if (std::sqrt(D) < res.distance) {
                res.distance = std::sqrt(D);
                res.point = X;
            }
        }
        return res;
    }

private:
    static double uAt(const Chart& c, int i)
    {
        return c.uPeriodic ? c.u0 + (c.u1 - c.u0) * i / c.nu : c.u0 + (c.u1 - c.u0) * i / (c.nu - 1);
    }
    static double vAt(const Chart& c, int j) { return c.v0 + (c.v1 - c.v0) * j / (c.nv - 1); }

    // Damped Newton (Levenberg–Marquardt) on D(u, v) = |r|², r = M S(u, v) − p. The derivatives of
    // the surface point X = M S are central differences of X (not of D): the gradient Jᵀr is then
    // exact at r = 0, and at r ≠ 0 the stationary point has r orthogonal to tangents that are
    // off by ~1e-10, a second-order (~1e-20 relative) effect on |r|.
    double refine(const Chart& c, double u, double v, const dvec3& p, dvec3& X) const
    {
        auto P = [&](double uu, double vv) { return mM.apply(c.S(uu, vv)); };
        auto D = [&](double uu, double vv) {
            const dvec3 r = P(uu, vv) - p;
            return glm::dot(r, r);
        };
        double d0 = D(u, v), mu = 0.0;
        for (int it = 0; it < 100; ++it) {
            const double h = 1e-5, h2 = 1e-4;
            const dvec3 X0 = P(u, v), r = X0 - p;
            const dvec3 Xu = (P(u + h, v) - P(u - h, v)) / (2 * h), Xv = (P(u, v + h) - P(u, v - h)) / (2 * h);
            const dvec3 Xuu = (P(u + h2, v) - 2.0 * X0 + P(u - h2, v)) / (h2 * h2);
            const dvec3 Xvv = (P(u, v + h2) - 2.0 * X0 + P(u, v - h2)) / (h2 * h2);
            const dvec3 Xuv = (P(u + h2, v + h2) - P(u + h2, v - h2) - P(u - h2, v + h2) + P(u - h2, v - h2)) /
                              (4 * h2 * h2);
            const double gu = glm::dot(Xu, r), gv = glm::dot(Xv, r);
            const double huu = glm::dot(Xu, Xu) + glm::dot(Xuu, r), hvv = glm::dot(Xv, Xv) + glm::dot(Xvv, r),
                         huv = glm::dot(Xu, Xv) + glm::dot(Xuv, r);
            const double hs = std::abs(huu) + std::abs(hvv) + 1e-300;
            bool accepted = false;
            double du = 0, dv = 0;
            for (int tries = 0; tries < 60; ++tries) {
                const double a = huu + mu, d = hvv + mu, det = a * d - huv * huv;
                if (a > 0 && det > 0) {
                    du = -(d * gu - huv * gv) / det;
                    dv = -(a * gv - huv * gu) / det;
                    const double d1 = D(u + du, v + dv);
                    if (d1 <= d0) {
                        u += du;
                        v += dv;
                        d0 = d1;
                        accepted = true;
                        mu *= 0.25;
                        if (mu < 1e-9 * hs) mu = 0.0;
                        break;
                    }
                }
                mu = std::max(4.0 * mu, 1e-6 * hs);
            }
            if (!accepted || std::abs(du) + std::abs(dv) < 1e-13) break;
        }
        X = P(u, v);
        return d0;
    }

    const Spec& mSpec;
    Affine mM;
    std::vector<std::vector<dvec3>> mSamples;
};

dvec3 localNormal(const Spec& s, const dvec3& x)
{
    const double h = 1e-6;
    dvec3 g;
    for (int i = 0; i < 3; ++i) {
        dvec3 e(0.0);
        e[i] = h;
        g[i] = (s.f(x + e) - s.f(x - e)) / (2 * h);
    }
    const double l = glm::length(g);
    return l > 0 ? g / l : dvec3(0, 0, 1);
}

// Test points in local coordinates: near the surface (both sides, 1e-9..0.3), exactly on it, in a
// box, inside, on the symmetry planes, on the coordinate axes, and the spec's special points.
std::vector<dvec3> testPoints(const Spec& s, Rng& r)
{
    std::vector<dvec3> pts = s.special;
    auto surfacePoint = [&]() {
        for (;;) {
            const Chart& c = s.charts[std::size_t(r.uni() * s.charts.size()) % s.charts.size()];
            // uniform in the parameters, kept if near the centre of the window (|x|∞ < 2.5)
            const double u = r.uni(c.u0, c.u1), v = r.uni(c.v0, c.v1);
            const dvec3 x = c.S(u, v);
            if (std::abs(x.x) < 2.5 && std::abs(x.y) < 2.5 && std::abs(x.z) < 2.5) return x;
        }
    };
    for (int k = 0; k < 40; ++k) {
        const dvec3 x = surfacePoint();
        const double mag = std::pow(10.0, r.uni(-9.0, -0.5)) * s.scale;
        pts.push_back(x + (k % 2 ? mag : -mag) * localNormal(s, x));
    }
    for (int k = 0; k < 5; ++k) pts.push_back(surfacePoint());
    for (int k = 0; k < 30; ++k) pts.push_back(r.box(2.5));
    for (int k = 0, got = 0; k < 2000 && got < 15; ++k) {
        const dvec3 x = r.box(2.0);
        if (s.f(x) < 0) {
            pts.push_back(x);
            ++got;
        }
    }
    for (int k = 0; k < 15; ++k) {
        dvec3 x = r.box(2.0);
        x[k % 3] = 0.0;
        pts.push_back(x);
    }
    for (int k = 0; k < 6; ++k) {
        dvec3 x(0.0);
        x[k % 3] = r.uni(-2.0, 2.0);
        pts.push_back(x);
    }
    return pts;
}

} // namespace

// ---------------------------------------------------------------------------------------------
// Distance against the reference.

TEST(Quadric, SignedDistanceMatchesBruteForceReference)
{
    // Tolerances:
    //  * distance: |(|d|) − d_ref| ≤ 1e-9 · max(|d_ref|, L) with L = scale · ‖A‖_F, the brief's
    //    bound (the solver and the reference are both good to ~1e-13 here);
    //  * sign: must match the sign of the local equation at M⁻¹p whenever d_ref > 1e-10 · L;
    //  * on-surface: |f(x)| / |∇f(x)| ≤ 1e-10 · L (first-order distance of x to the surface);
    //  * parallel: |(p − x) × n(x)| ≤ 1e-9 · max(|p − x|, L) (sine of the angle, scaled).
    const std::vector<Spec> specs = allSpecs();
    int checked = 0, skipped = 0, failures = 0;
    for (std::size_t si = 0; si < specs.size(); ++si) {
        const Spec& spec = specs[si];
        double worst = 0.0;
        for (int kind = 0; kind < 5; ++kind) {
            const Affine M = randomAffine(std::min(kind, 3), 1000 + 17 * si + kind);
            const Quadric q = kind == 0 ? spec.q : spec.q.transformed(M.matrix());
            const Reference ref(spec, M);
            Rng rng(77 + 31 * si + kind);
            const double L = spec.scale * M.norm();
            double tHint = 0.0;
            // Typical |∇f| on the surface near the centre: the on-surface and parallel checks are
            // first-order, meaningless where ∇f → 0 (cone apex), so they are skipped where
            // |∇f(x)| < 1e-6 of it.
            double G = 0.0;
            for (int k = 0; k < 64; ++k) {
                const Chart& c = spec.charts[std::size_t(k) % spec.charts.size()];
                const dvec3 x = c.S(c.u0 + (c.u1 - c.u0) * (k % 8) / 8.0, c.v0 + (c.v1 - c.v0) * (k / 8) / 8.0);
                if (std::abs(x.x) < 2.5 && std::abs(x.y) < 2.5 && std::abs(x.z) < 2.5)
                    G = std::max(G, glm::length(q.gradient(M.apply(x))));
            }
            for (const dvec3& pl : testPoints(spec, rng)) {
                const dvec3 p = M.apply(pl);
                const Reference::Result rr = ref.nearest(p);
                // The window [−8, 8]³ (local) certainly contains the nearest point only if
                // |p_local|∞ + ‖A⁻¹‖·upper ≤ 8.
                const double reach = std::max({std::abs(pl.x), std::abs(pl.y), std::abs(pl.z)}) + M.invNorm() * rr.upper;
                if (reach > kWindow) {
                    ++skipped;
                    continue;
                }
                ++checked;
                const Quadric::ClosestPoint cp = q.closestPoint(p);
                const double d = q.signedDistance(p);
                const double dh = q.signedDistance(p, tHint); // hint from the previous point: any value
                const double tol = 1e-9 * std::max(rr.distance, L);
                const double err = std::abs(std::abs(d) - rr.distance);
                worst = std::max(worst, err / std::max(rr.distance, L));
                bool ok = err <= tol && d == cp.distance && std::abs(dh - d) <= tol;
                if (rr.distance > 1e-10 * L) ok = ok && ((d < 0) == (spec.f(pl) < 0));
                const double pdist = glm::length(p - cp.point);
                ok = ok && std::abs(pdist - std::abs(d)) <= 1e-12 * std::max(pdist, L);
                const glm::dvec3 g = q.gradient(cp.point);
                const double gl = glm::length(g);
                if (gl > 1e-6 * G) {
                    ok = ok && std::abs(q.value(cp.point)) / gl <= 1e-10 * L;
                    ok = ok && glm::length(glm::cross(p - cp.point, g / gl)) <= 1e-9 * std::max(pdist, L);
                }
                if (!ok && ++failures <= 15) {
                    ADD_FAILURE() << spec.name << " transform " << kind << " p_local=(" << pl.x << ", " << pl.y
                                  << ", " << pl.z << ")  d=" << d << " closest.d=" << cp.distance << " hinted=" << dh
                                  << " ref=" << rr.distance << " err=" << err << " f(x)=" << q.value(cp.point)
                                  << " |p-x|=" << pdist;
                }
            }
        }
        std::printf("  %-36s worst relative distance error %.2e\n", spec.name.c_str(), worst);
    }
    EXPECT_EQ(failures, 0);
    EXPECT_LT(skipped, checked / 10) << "too many points outside the reference window";
    std::printf("  %d points checked, %d outside the reference window\n", checked, skipped);
}

// ---------------------------------------------------------------------------------------------
// Degenerate quadrics built with fromMatrix (zero eigenvalues): against the same reference.

TEST(Quadric, DegenerateQuadricsMatchBruteForceReference)
{
    // Parabolic cylinder x²/a² − z (two zero eigenvalues, linear term), parallel planes
    // x² − 1 (two zero eigenvalues, no linear term), intersecting planes x²/a² − y²/b². Same
    // tolerances as above.
    const double W = kWindow, a = 0.9, b = 0.6;
    std::vector<Spec> specs;
    {
        dmat4 Q(0.0);
        Q[0][0] = 1 / (a * a);
        Q[3][2] = Q[2][3] = -0.5;
        Spec s{"parabolic cylinder", Quadric::fromMatrix(Q),
               [=](const dvec3& x) { return x.x * x.x / (a * a) - x.z; }, {}, 1.0, {{0, 0, 0}, {0, 0, 1}, {0, 0.3, 2}}};
        s.charts.push_back({[=](double u, double v) { return dvec3(u, v, u * u / (a * a)); }, -W, W, 160, false, -W,
                            W, 40});
        specs.push_back(s);
    }
    {
        dmat4 Q(0.0);
        Q[0][0] = 1.0;
        Q[3][3] = -1.0;
        Spec s{"planes x = ±1", Quadric::fromMatrix(Q), [](const dvec3& x) { return x.x * x.x - 1.0; }, {}, 1.0,
               {{0, 0, 0}, {0, 1, 2}, {3, 0, 0}}};
        for (double sx : {1.0, -1.0})
            s.charts.push_back({[=](double u, double v) { return dvec3(sx, u, v); }, -W, W, 40, false, -W, W, 40});
        specs.push_back(s);
    }
    {
        dmat4 Q(0.0);
        Q[0][0] = 1 / (a * a);
        Q[1][1] = -1 / (b * b);
        Spec s{"planes x/a = ±y/b", Quadric::fromMatrix(Q),
               [=](const dvec3& x) { return x.x * x.x / (a * a) - x.y * x.y / (b * b); }, {}, 1.0,
               {{0, 0, 0}, {0, 0, 1}, {0.5, 0, 0}, {0, 0.5, 0}}};
        for (double sy : {1.0, -1.0})
            s.charts.push_back(
                {[=](double u, double v) { return dvec3(a * u, sy * b * u, v); }, -W / b, W / b, 120, false, -W, W, 40});
        specs.push_back(s);
    }
    int failures = 0, checked = 0;
    for (std::size_t si = 0; si < specs.size(); ++si) {
        const Spec& spec = specs[si];
        for (int kind = 0; kind < 4; ++kind) {
            const Affine M = randomAffine(kind, 5000 + 7 * si + kind);
            const Quadric q = kind == 0 ? spec.q : spec.q.transformed(M.matrix());
            const Reference ref(spec, M);
            Rng rng(900 + 13 * si + kind);
            const double L = spec.scale * M.norm();
            for (const dvec3& pl : testPoints(spec, rng)) {
                const dvec3 p = M.apply(pl);
                const Reference::Result rr = ref.nearest(p);
                if (std::max({std::abs(pl.x), std::abs(pl.y), std::abs(pl.z)}) + M.invNorm() * rr.upper > kWindow)
                    continue;
                ++checked;
                const Quadric::ClosestPoint cp = q.closestPoint(p);
                const double err = std::abs(std::abs(cp.distance) - rr.distance);
                bool ok = err <= 1e-9 * std::max(rr.distance, L);
                if (rr.distance > 1e-10 * L) ok = ok && ((cp.distance < 0) == (spec.f(pl) < 0));
                if (!ok && ++failures <= 10)
                    ADD_FAILURE() << spec.name << " transform " << kind << " p_local=(" << pl.x << ", " << pl.y << ", "
                                  << pl.z << ") d=" << cp.distance << " ref=" << rr.distance;
            }
        }
    }
    EXPECT_EQ(failures, 0);
    EXPECT_GT(checked, 1000);
}

TEST(Quadric, ScaleAndTranslationInvariance)
{
    // Uniform scaling by k scales distances by k; translating far away changes nothing; the
    // answer is continuous across symmetry planes; and it satisfies the optimality conditions
    // (on the surface, p − x parallel to ∇f(x)). Covers extreme aspect ratios (1 : 1e-3), sizes
    // 1e-6 .. 1e6 and translations of 2e3 sizes. Tolerances, relative to max(|d|, size):
    // scaling 1e-13 (observed ~2e-15); translation 2e-12 (the query's own coordinates carry
    // rounding 2e3·eps ≈ 5e-13); continuity: a 1e-13 move changes d by ≤ 2e-13; optimality 1e-12.
    const std::vector<Quadric> shapes = {
        Quadric::ellipsoid(1, 0.7, 0.4), Quadric::ellipsoid(1, 1e-3, 1e-3), Quadric::ellipsoid(1, 1, 1e-4),
        Quadric::sphere(1), Quadric::ellipticCylinder(1, 0.6), Quadric::ellipticCone(1, 0.6, 1.2),
        Quadric::ellipticCone(0.01, 0.01, 1), Quadric::ellipticParaboloid(1, 0.7),
        Quadric::hyperbolicParaboloid(1, 0.8), Quadric::hyperboloid(1, 0.7, 0.8, 1),
        Quadric::hyperboloid(0.9, 0.6, 0.7, 2), Quadric::hyperboloid(1e-3, 1e-3, 1, 1), Quadric::plane({1, 2, 3}, 0.5)};
    int bad = 0;
    for (std::size_t si = 0; si < shapes.size(); ++si) {
        const Quadric& q0 = shapes[si];
        Rng r(400 + si);
        for (double k : {1e-6, 1e-3, 1.0, 1e3, 1e6}) {
            dmat4 S(k);
            S[3][3] = 1.0;
            const Quadric qs = q0.transformed(S);
            dmat4 T(1.0);
            T[3] = dvec4(1e3 * k, -2e3 * k, 5e2 * k, 1.0);
            const Quadric qt = qs.transformed(T);
            for (int i = 0; i < 200; ++i) {
                dvec3 p = r.box(2.0);
                const int mode = i % 5; // symmetry planes, the axis, next to z = 0
                if (mode == 1) p.x = 0;
                if (mode == 2) p.y = 0;
                if (mode == 3) p.x = p.y = 0;
                if (mode == 4) p.z = 1e-12 * r.uni(-1.0, 1.0);
                const double d0 = q0.signedDistance(p), sc = std::max(std::abs(d0), 1.0);
                bool ok = std::abs(qs.signedDistance(k * p) / k - d0) <= 1e-13 * sc;
                ok = ok && std::abs(qt.signedDistance(k * p + dvec3(T[3])) / k - d0) <= 2e-12 * sc;
                ok = ok && std::abs(q0.signedDistance(p + dvec3(1e-13, 0, 0)) - d0) <= 2e-13 * sc;
                const auto c = q0.closestPoint(p);
                const dvec3 g = q0.gradient(c.point);
                const double gl = glm::length(g);
                if (gl > 1e-6 && c.distance != 0.0)
                    ok = ok && glm::length(glm::cross(p - c.point, g / gl)) <= 1e-12 * sc &&
                         std::abs(q0.value(c.point)) / gl <= 1e-12 * sc;
                if (!ok && ++bad <= 10)
                    ADD_FAILURE() << "shape " << si << " k=" << k << " p=(" << p.x << ", " << p.y << ", " << p.z
                                  << ") d0=" << d0 << " scaled=" << qs.signedDistance(k * p) / k
                                  << " translated=" << qt.signedDistance(k * p + dvec3(T[3])) / k;
            }
        }
    }
    EXPECT_EQ(bad, 0);
}

// ---------------------------------------------------------------------------------------------
// Exact answers at symmetric points (identity frame: the pole cases hit exactly).

TEST(Quadric, ExactAnswersAtSymmetricPoints)
{
    // Tolerance 1e-14 (relative to the shape's size): these are a few roundings of closed forms.
    const double tol = 1e-14;
    {
        const Quadric s = Quadric::sphere(1.7);
        const auto c = s.closestPoint({0, 0, 0}); // every surface point is nearest
        EXPECT_NEAR(c.distance, -1.7, tol);
        EXPECT_NEAR(glm::length(c.point), 1.7, tol);
        const auto on = s.closestPoint({1.7, 0, 0}); // exactly on the surface: {p, 0}
        EXPECT_EQ(on.distance, 0.0);
        EXPECT_EQ(on.point, dvec3(1.7, 0, 0));
        EXPECT_NEAR(s.signedDistance({0, 3, 0}), 1.3, tol);
    }
    {
        const double a = 1.0, b = 0.7, c = 0.4;
        const Quadric e = Quadric::ellipsoid(a, b, c);
        const auto ctr = e.closestPoint({0, 0, 0});
        EXPECT_NEAR(ctr.distance, -c, tol);
        EXPECT_NEAR(std::abs(ctr.point.z), c, tol);
        // On the major axis inside, |x0| < (a² − c²)/a: the nearest points leave the axis, in the
        // x–z plane: x = a² x0 / (a² − c²), z = ±c √(1 − x²/a²).
        const double x0 = 0.5, x = a * a * x0 / (a * a - c * c), z = c * std::sqrt(1 - x * x / (a * a));
        const auto m = e.closestPoint({x0, 0, 0});
        EXPECT_NEAR(m.distance, -std::hypot(x - x0, z), tol);
        EXPECT_NEAR(m.point.x, x, tol);
        EXPECT_NEAR(std::abs(m.point.z), z, tol);
        EXPECT_EQ(m.point.y, 0.0);
        // Beyond (a² − c²)/a the axis point itself is nearest... along the axis.
        EXPECT_NEAR(e.signedDistance({0.9, 0, 0}), -0.1, tol);
        EXPECT_NEAR(e.signedDistance({0, 0.5, 0}), -0.2, tol); // (b² − c²)/b = 0.471 < 0.5
        EXPECT_NEAR(e.signedDistance({0, 0, 1.0}), 0.6, tol);
    }
    {
        const Quadric cyl = Quadric::ellipticCylinder(1.0, 0.6);
        EXPECT_NEAR(cyl.signedDistance({0, 0, 5}), -0.6, tol);
        const Quadric circ = Quadric::ellipticCylinder(0.8, 0.8);
        const auto c = circ.closestPoint({0, 0, -2});
        EXPECT_NEAR(c.distance, -0.8, tol);
        EXPECT_NEAR(std::hypot(c.point.x, c.point.y), 0.8, tol);
        EXPECT_NEAR(c.point.z, -2.0, tol);
    }
    {
        const double a = 1.0, b = 0.6, c = 1.2;
        const Quadric cone = Quadric::ellipticCone(a, b, c);
        const auto apex = cone.closestPoint({0, 0, 0});
        EXPECT_EQ(apex.distance, 0.0);
        EXPECT_EQ(apex.point, dvec3(0.0));
        // On the axis at height h the nearest points are on the narrower (b) generator:
        // distance h·b/√(b² + c²).
        const double h = 1.5;
        const auto ax = cone.closestPoint({0, 0, h});
        EXPECT_NEAR(ax.distance, -h * b / std::hypot(b, c), tol);
        EXPECT_NEAR(ax.point.x, 0.0, tol);
        // Outside, in the apex plane: two symmetric nearest points, one on each nappe.
        const auto side = cone.closestPoint({2.0, 0, 0});
        EXPECT_NEAR(side.distance, 2.0 * c / std::hypot(a, c), tol);
        EXPECT_NEAR(std::abs(side.point.z), std::abs(side.point.x) * c / a, tol);
    }
    {
        // Circular paraboloid z = r²/a², on the axis at height h > a²/2: nearest points on the
        // circle r² = a²(h − a²/2), distance² = a² h − a⁴/4.
        const double a = 0.8, h = 1.0;
        const Quadric p = Quadric::ellipticParaboloid(a, a);
        const auto c = p.closestPoint({0, 0, h});
        EXPECT_NEAR(c.distance, -std::sqrt(a * a * h - a * a * a * a / 4), tol);
        EXPECT_NEAR(std::hypot(c.point.x, c.point.y), std::sqrt(a * a * (h - a * a / 2)), tol);
        EXPECT_NEAR(p.signedDistance({0, 0, 0.2}), -0.2, tol); // below a²/2: the vertex
        EXPECT_NEAR(p.signedDistance({0, 0, -0.7}), 0.7, tol);
    }
    {
        const Quadric h1 = Quadric::hyperboloid(1.0, 0.7, 0.8, 1);
        EXPECT_NEAR(h1.signedDistance({0, 0, 0}), -0.7, tol); // the waist's minor semi-axis
        const Quadric h2 = Quadric::hyperboloid(0.9, 0.6, 0.7, 2);
        EXPECT_NEAR(h2.signedDistance({0, 0, 0}), 0.7, tol); // the vertices (0, 0, ±c)
        const Quadric saddle = Quadric::hyperbolicParaboloid(1.0, 0.8);
        EXPECT_EQ(saddle.signedDistance({0, 0, 0}), 0.0);
    }
    // A non-finite query gives NaN, not a spurious 0.
    const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
    EXPECT_TRUE(std::isnan(Quadric::sphere(1).signedDistance({inf, 0, 0})));
    EXPECT_TRUE(std::isnan(Quadric::ellipticCone(1, 1, 1).signedDistance({nan, 0, 0})));
    EXPECT_TRUE(std::isnan(Quadric::plane({0, 0, 1}, 0).closestPoint({0, 0, -inf}).distance));
}

TEST(Quadric, PlaneIsNormalisedAndSigned)
{
    // f itself is the signed distance once normalised: exact to a few roundings (1e-14).
    const Quadric pl = Quadric::plane({3.0, -4.0, 12.0}, 6.5); // |n| = 13
    Rng r(5);
    for (int k = 0; k < 100; ++k) {
        const dvec3 p = r.box(5.0);
        const double expect = (3.0 * p.x - 4.0 * p.y + 12.0 * p.z + 6.5) / 13.0;
        EXPECT_NEAR(pl.value(p), expect, 1e-14);
        EXPECT_NEAR(pl.signedDistance(p), expect, 1e-14);
        const auto c = pl.closestPoint(p);
        EXPECT_NEAR(pl.value(c.point), 0.0, 1e-14);
    }
    EXPECT_NEAR(glm::length(pl.normal({1, 2, 3}) - dvec3(3, -4, 12) / 13.0), 0.0, 1e-15);
    EXPECT_LT(pl.value({0, 0, -10}), 0.0); // inside where n·x + offset < 0
    // Tiny and huge normals are normalised without overflow or underflow.
    EXPECT_NEAR(Quadric::plane({1e-300, 0, 0}, 2e-300).signedDistance({1, 0, 0}), 3.0, 1e-14);
    EXPECT_NEAR(Quadric::plane({0, 1e300, 0}, 0).signedDistance({0, 2, 0}), 2.0, 1e-14);
}

TEST(Quadric, HintNeverChangesTheAnswer)
{
    // A hint only changes the starting point: the answer must agree with the unhinted one to
    // solver precision (1e-12 of the size), whatever the hint.
    const std::vector<Spec> specs = allSpecs();
    const double hints[] = {0.0, 1e-3, -1e-3, 0.3, -0.3, 5.0, -5.0, 1e30, -1e30,
                            std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()};
    for (std::size_t si = 0; si < specs.size(); ++si) {
        const Quadric q = specs[si].q.transformed(randomAffine(3, 42 + si).matrix());
        Rng r(3 + si);
        double carried = 0.0;
        for (int k = 0; k < 200; ++k) {
            const dvec3 p = r.box(2.5);
            const double d = q.signedDistance(p);
            double h = hints[k % (sizeof hints / sizeof hints[0])];
            const double dh = q.signedDistance(p, h);
            const double dc = q.signedDistance(p, carried); // carried from the previous point
            ASSERT_NEAR(dh, d, 1e-12 * std::max(1.0, std::abs(d))) << specs[si].name;
            ASSERT_NEAR(dc, d, 1e-12 * std::max(1.0, std::abs(d))) << specs[si].name;
            // The multiplier returned satisfies x − p + (t/2)∇f(x) = 0 at the nearest point.
            const auto c = q.closestPoint(p);
            if (d != 0.0 && glm::length(q.gradient(c.point)) > 1e-6) {
                const dvec3 res = c.point - p + 0.5 * carried * q.gradient(c.point);
                EXPECT_LT(glm::length(res), 1e-9 * std::max(1.0, std::abs(d))) << specs[si].name;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Field values and transforms.

TEST(Quadric, GradientHessianNormalAreConsistent)
{
    // Central differences of a quadratic are exact up to rounding: f and ∇f are O(1) here, the
    // step 1e-4, so the rounding error is ~1e-16/1e-4 ≈ 1e-12; tolerance 1e-9.
    const Quadric q = Quadric::hyperboloid(1.0, 0.7, 0.8, 1).transformed(randomAffine(3, 9).matrix());
    Rng r(11);
    const double h = 1e-4;
    for (int k = 0; k < 50; ++k) {
        const dvec3 p = r.box(2.0);
        const dvec3 g = q.gradient(p);
        const dmat3 H = q.hessian();
        for (int i = 0; i < 3; ++i) {
            dvec3 e(0.0);
            e[i] = h;
            EXPECT_NEAR((q.value(p + e) - q.value(p - e)) / (2 * h), g[i], 1e-9);
            const dvec3 dg = (q.gradient(p + e) - q.gradient(p - e)) / (2 * h);
            for (int j = 0; j < 3; ++j) EXPECT_NEAR(dg[j], H[i][j], 1e-9);
        }
        EXPECT_NEAR(glm::length(q.normal(p) - g / glm::length(g)), 0.0, 1e-15);
    }
    EXPECT_EQ(Quadric::sphere(1.0).normal({0, 0, 0}), dvec3(0.0)); // ∇f = 0: zero vector
}

TEST(Quadric, TransformedMapsInsideToInside)
{
    // f'(M x) = f(x): Q' = M⁻ᵀ Q M⁻¹. f is O(1) at these points; tolerance 1e-12.
    const std::vector<Spec> specs = allSpecs();
    for (std::size_t si = 0; si < specs.size(); ++si) {
        const Affine M = randomAffine(3, 77 + si);
        const Quadric qt = specs[si].q.transformed(M.matrix());
        Rng r(si);
        for (int k = 0; k < 20; ++k) {
            const dvec3 x = r.box(2.0);
            EXPECT_NEAR(qt.value(M.apply(x)), specs[si].q.value(x), 1e-12 * std::max(1.0, std::abs(specs[si].f(x))));
        }
        const dmat4 Qt = qt.matrix();
        for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 4; ++j) EXPECT_EQ(Qt[i][j], Qt[j][i]); // stored exactly symmetric
    }
    // Composition: transforming twice equals transforming by the product (up to rounding).
    const Affine A = randomAffine(3, 1), B = randomAffine(2, 2);
    const Quadric e = Quadric::ellipsoid(1, 0.7, 0.4);
    const Quadric twice = e.transformed(A.matrix()).transformed(B.matrix());
    const Quadric once = e.transformed(B.matrix() * A.matrix());
    Rng r(8);
    for (int k = 0; k < 20; ++k) {
        const dvec3 p = r.box(3.0);
        EXPECT_NEAR(twice.signedDistance(p), once.signedDistance(p), 1e-12);
    }
}

// ---------------------------------------------------------------------------------------------
// Curvature.

namespace {

// Principal curvatures of the level set of the signed distance d at x: the Hessian of d by
// central differences, restricted to the tangent plane (u, v). With h = 1e-4 the truncation
// error is ~h²κ³/12 ≲ 1e-6 for κ ≤ 7 and the rounding error ~1e-16/h² = 1e-8.
struct FdCurvature {
    double kuu, kvv, kuv, halfLaplacian;
};
FdCurvature fdCurvature(const Quadric& q, const dvec3& x, const dvec3& u, const dvec3& v, double h)
{
    auto d = [&](const dvec3& p) { return q.signedDistance(p); };
    dmat3 H;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            dvec3 ei(0.0), ej(0.0);
            ei[i] = h;
            ej[j] = h;
            H[i][j] = i == j ? (d(x + ei) - 2 * d(x) + d(x - ei)) / (h * h)
                             : (d(x + ei + ej) - d(x + ei - ej) - d(x - ei + ej) + d(x - ei - ej)) / (4 * h * h);
        }
    return {glm::dot(u, H * u), glm::dot(v, H * v), glm::dot(u, H * v), 0.5 * (H[0][0] + H[1][1] + H[2][2])};
}

void expectFrame(const Quadric::SurfaceCurvature& c)
{
    // Orthonormal, tangent, right-handed; K = k1 k2 and H = (k1 + k2)/2 to rounding.
    EXPECT_NEAR(glm::length(c.normal), 1.0, 1e-14);
    EXPECT_NEAR(glm::length(c.dir1), 1.0, 1e-14);
    EXPECT_NEAR(glm::length(c.dir2), 1.0, 1e-14);
    EXPECT_NEAR(glm::dot(c.dir1, c.normal), 0.0, 1e-14);
    EXPECT_NEAR(glm::dot(c.dir2, c.normal), 0.0, 1e-14);
    EXPECT_NEAR(glm::length(glm::cross(c.dir1, c.dir2) - c.normal), 0.0, 1e-14);
    EXPECT_GE(c.k1, c.k2);
    const double s = std::max({1.0, std::abs(c.k1), std::abs(c.k2)});
    EXPECT_NEAR(c.H, 0.5 * (c.k1 + c.k2), 1e-13 * s);
    EXPECT_NEAR(c.K, c.k1 * c.k2, 1e-12 * s * s);
}

} // namespace

TEST(Quadric, CurvatureClosedForms)
{
    // Closed forms evaluated in double: tolerance 1e-12 relative.
    const double tol = 1e-12;
    {
        const double R = 1.7;
        const Affine M = randomAffine(1, 3); // rigid: still a sphere of radius R
        const Quadric s = Quadric::sphere(R).transformed(M.matrix());
        Rng r(1);
        for (int k = 0; k < 20; ++k) {
            const auto c = s.curvature(M.apply(R * r.unit()));
            EXPECT_NEAR(c.H, 1 / R, tol);
            EXPECT_NEAR(c.K, 1 / (R * R), tol);
            EXPECT_NEAR(c.k1, 1 / R, tol);
            EXPECT_NEAR(c.k2, 1 / R, tol);
            expectFrame(c);
        }
        // Off the surface: the level set through x is the sphere of radius |x − centre|.
        const auto off = s.curvature(M.apply(dvec3(0, 0.5, 0)));
        EXPECT_NEAR(off.H, 1 / 0.5, tol);
    }
    {
        const double R = 0.8;
        const Quadric cyl = Quadric::ellipticCylinder(R, R);
        for (double phi : {0.0, 0.3, 1.0, 2.5, 4.0}) {
            const auto c = cyl.curvature({R * std::cos(phi), R * std::sin(phi), 0.7});
            EXPECT_NEAR(c.H, 1 / (2 * R), tol);
            EXPECT_NEAR(c.K, 0.0, tol);
            EXPECT_NEAR(c.k1, 1 / R, tol);
            EXPECT_NEAR(c.k2, 0.0, tol);
            EXPECT_NEAR(std::abs(c.dir2.z), 1.0, tol); // the flat direction is the axis
            EXPECT_NEAR(std::abs(glm::dot(c.dir1, dvec3(-std::sin(phi), std::cos(phi), 0))), 1.0, tol);
            expectFrame(c);
        }
    }
    {
        const double a = 1.0, b = 0.7, c = 0.4;
        const Quadric e = Quadric::ellipsoid(a, b, c);
        // Vertices: at (a, 0, 0) the normal sections are the ellipses (a, c) and (a, b), with
        // curvatures a/c² (along z) and a/b² (along y).
        auto at = e.curvature({a, 0, 0});
        EXPECT_NEAR(at.k1, a / (c * c), tol);
        EXPECT_NEAR(at.k2, a / (b * b), tol);
        EXPECT_NEAR(std::abs(at.dir1.z), 1.0, tol);
        EXPECT_NEAR(std::abs(at.dir2.y), 1.0, tol);
        expectFrame(at);
        at = e.curvature({0, b, 0});
        EXPECT_NEAR(at.k1, b / (c * c), tol);
        EXPECT_NEAR(at.k2, b / (a * a), tol);
        at = e.curvature({0, 0, -c});
        EXPECT_NEAR(at.k1, c / (b * b), tol);
        EXPECT_NEAR(at.k2, c / (a * a), tol);
        EXPECT_NEAR(at.normal.z, -1.0, tol);
        // Equator (a cos θ, b sin θ, 0): z = 0 is a symmetry plane, so one principal curvature is
        // that of the ellipse, ab / (a² sin²θ + b² cos²θ)^(3/2), and the other is K over it with
        // K = 1 / (a²b²c² (x²/a⁴ + y²/b⁴ + z²/c⁴)²).
        for (double th : {0.2, 0.9, 1.4, 2.0, 3.0, 4.5}) {
            const dvec3 x(a * std::cos(th), b * std::sin(th), 0);
            const double kin = a * b / std::pow(a * a * std::sin(th) * std::sin(th) + b * b * std::cos(th) * std::cos(th), 1.5);
            const double w = x.x * x.x / (a * a * a * a) + x.y * x.y / (b * b * b * b);
            const double K = 1 / (a * a * b * b * c * c * w * w);
            const auto cv = e.curvature(x);
            EXPECT_NEAR(cv.K, K, tol * K);
            EXPECT_NEAR(std::max(cv.k1, cv.k2), std::max(kin, K / kin), tol * 10);
            EXPECT_NEAR(std::min(cv.k1, cv.k2), std::min(kin, K / kin), tol * 10);
            expectFrame(cv);
        }
    }
    {
        // Saddle z = (x² − y²)/a² at the origin: k = ±2/a², H = 0, K = −4/a⁴, normal −z.
        const double a = 1.3;
        const auto c = Quadric::hyperbolicParaboloid(a, a).curvature({0, 0, 0});
        EXPECT_NEAR(c.H, 0.0, tol);
        EXPECT_NEAR(c.K, -4 / (a * a * a * a), tol);
        EXPECT_NEAR(c.k1, 2 / (a * a), tol);
        EXPECT_NEAR(c.k2, -2 / (a * a), tol);
        EXPECT_NEAR(c.normal.z, -1.0, tol);
        EXPECT_NEAR(std::abs(c.dir1.x), 1.0, tol);
        expectFrame(c);
        const auto d = Quadric::hyperbolicParaboloid(1.0, 0.5).curvature({0, 0, 0});
        EXPECT_NEAR(d.H, 1.0 - 4.0, tol);
    }
    {
        // Singular level sets: every field NaN.
        for (const auto& c : {Quadric::ellipticCone(1, 1, 1).curvature({0, 0, 0}),
                              Quadric::ellipsoid(1, 2, 3).curvature({0, 0, 0}),
                              Quadric::ellipticCylinder(1, 2).curvature({0, 0, 4})}) {
            EXPECT_TRUE(std::isnan(c.H) && std::isnan(c.K) && std::isnan(c.k1) && std::isnan(c.k2));
            EXPECT_TRUE(std::isnan(c.normal.x) && std::isnan(c.dir1.x) && std::isnan(c.dir2.x));
        }
    }
}

TEST(Quadric, CurvatureMatchesFiniteDifferencesOfTheDistance)
{
    // At a surface point the principal curvatures are the eigenvalues of the Hessian of the
    // signed distance in the tangent plane, and H = ½ Δd = ½ ∇·n (the sign convention under test).
    // Tolerance 2e-5 · max(|k|, 1): see fdCurvature() for the error budget.
    const std::vector<Spec> specs = allSpecs();
    for (std::size_t si = 0; si < specs.size(); ++si) {
        const Spec& spec = specs[si];
        if (spec.name == "plane" || spec.thin) continue;
        int got = 0;
        const Affine M = randomAffine(3, 300 + si);
        const Quadric q = spec.q.transformed(M.matrix());
        Rng r(600 + si);
        for (int k = 0; k < 2000 && got < 8; ++k) {
            const Chart& c = spec.charts[std::size_t(k) % spec.charts.size()];
            const dvec3 xl = c.S(r.uni(c.u0, c.u1), r.uni(c.v0, c.v1));
            if (glm::length(xl) > 2.0 || glm::length(xl) < 0.3) continue; // skip the far part and the cone apex
            const dvec3 x = M.apply(xl);
            const auto cv = q.curvature(x);
            if (std::max(std::abs(cv.k1), std::abs(cv.k2)) > 8.0) continue; // too close to a high-curvature tip
            expectFrame(cv);
            const FdCurvature fd = fdCurvature(q, x, cv.dir1, cv.dir2, 1e-4);
            const double s = std::max({1.0, std::abs(cv.k1), std::abs(cv.k2)});
            EXPECT_NEAR(fd.kuu, cv.k1, 2e-5 * s) << spec.name;
            EXPECT_NEAR(fd.kvv, cv.k2, 2e-5 * s) << spec.name;
            EXPECT_NEAR(fd.kuv, 0.0, 2e-5 * s) << spec.name;
            EXPECT_NEAR(fd.halfLaplacian, cv.H, 2e-5 * s) << spec.name;
            ++got;
        }
        EXPECT_EQ(got, 8) << spec.name;
    }
}

TEST(Quadric, CurvatureOffTheSurfaceIsThatOfTheLevelSet)
{
    // H at an off-surface x equals ½ ∇·(∇f/|∇f|) there (central differences of normal(), step
    // 1e-5: error ~1e-10 truncation + 1e-11 rounding; tolerance 1e-7).
    const Quadric q = Quadric::ellipsoid(1, 0.7, 0.4).transformed(randomAffine(3, 5).matrix());
    Rng r(2);
    const double h = 1e-5;
    for (int k = 0; k < 20; ++k) {
        const dvec3 x = r.box(1.5);
        const auto c = q.curvature(x);
        if (std::isnan(c.H)) continue;
        double div = 0.0;
        for (int i = 0; i < 3; ++i) {
            dvec3 e(0.0);
            e[i] = h;
            div += (q.normal(x + e)[i] - q.normal(x - e)[i]) / (2 * h);
        }
        EXPECT_NEAR(c.H, 0.5 * div, 1e-7 * std::max(1.0, std::abs(c.H)));
    }
}

// ---------------------------------------------------------------------------------------------
// Bounds.

TEST(Quadric, BoundsAreExact)
{
    // Independent closed form: the image of the ellipsoid {diag(a,b,c) u : |u| = 1} under
    // x ↦ A x + T has half-extent |row j of A·diag(a,b,c)| along axis j. Tolerance 1e-12.
    const double a = 1.0, b = 0.7, c = 0.4;
    for (int kind = 0; kind < 4; ++kind) {
        const Affine M = randomAffine(kind, 70 + kind);
        const Quadric e = Quadric::ellipsoid(a, b, c).transformed(M.matrix());
        ASSERT_TRUE(e.bounded());
        dvec3 lo, hi;
        e.bounds(lo, hi);
        const dmat3 L = M.A * dmat3(dvec3(a, 0, 0), dvec3(0, b, 0), dvec3(0, 0, c));
        for (int j = 0; j < 3; ++j) {
            const double half = glm::length(dvec3(L[0][j], L[1][j], L[2][j]));
            EXPECT_NEAR(lo[j], M.T[j] - half, 1e-12);
            EXPECT_NEAR(hi[j], M.T[j] + half, 1e-12);
        }
    }
    dmat4 T(1.0);
    T[3] = glm::dvec4(1, 2, 3, 1);
    dvec3 lo, hi;
    Quadric::sphere(2.0).transformed(T).bounds(lo, hi);
    EXPECT_NEAR(glm::length(lo - dvec3(-1, 0, 1)), 0.0, 1e-14);
    EXPECT_NEAR(glm::length(hi - dvec3(3, 4, 5)), 0.0, 1e-14);

    // Everything else, including the complement of a ball, reports unbounded and infinite bounds.
    dmat4 inv(-1.0);
    inv[3][3] = 1.0; // −x² − y² − z² + 1: inside is the outside of the unit ball
    for (const Quadric& q :
         {Quadric::plane({0, 0, 1}, 0), Quadric::ellipticCylinder(1, 2), Quadric::ellipticCone(1, 1, 1),
          Quadric::ellipticParaboloid(1, 1), Quadric::hyperbolicParaboloid(1, 1), Quadric::hyperboloid(1, 1, 1, 1),
          Quadric::hyperboloid(1, 1, 1, 2), Quadric::fromMatrix(inv)}) {
        EXPECT_FALSE(q.bounded());
        q.bounds(lo, hi);
        for (int j = 0; j < 3; ++j) {
            EXPECT_EQ(lo[j], -std::numeric_limits<double>::infinity());
            EXPECT_EQ(hi[j], std::numeric_limits<double>::infinity());
        }
    }
    EXPECT_NEAR(Quadric::fromMatrix(inv).signedDistance({0, 0, 0}), 1.0, 1e-15); // the centre is outside
}

// ---------------------------------------------------------------------------------------------
// Errors.

namespace {

std::string messageOf(const std::function<void()>& f)
{
    try {
        f();
    } catch (const InvalidShape& e) {
        // InvalidShape is an InputError, an Error, a std::runtime_error.
        const lskit::Error& base = e;
        const std::runtime_error& rt = base;
        return rt.what();
    } catch (...) {
        return "<other exception>";
    }
    return "<no exception>";
}

void expectMessage(const std::function<void()>& f, const std::string& part)
{
    const std::string m = messageOf(f);
    EXPECT_NE(m.find(part), std::string::npos) << "message: " << m << "\nexpected to contain: " << part;
}

} // namespace

TEST(Quadric, FromMatrixRejectsBadMatrices)
{
    dmat4 m(0.0);
    m[0][0] = m[1][1] = 1.0;
    m[3][3] = -1.0;
    m[0][1] = 2.0;
    m[1][0] = 3.0;
    expectMessage([&] { Quadric::fromMatrix(m); }, "Q[0][1] = 2 differs from Q[1][0] = 3");

    dmat4 n = dmat4(1.0);
    n[2][3] = std::numeric_limits<double>::quiet_NaN();
    expectMessage([&] { Quadric::fromMatrix(n); }, "Q[2][3] = nan is not finite");
    n[2][3] = std::numeric_limits<double>::infinity();
    expectMessage([&] { Quadric::fromMatrix(n); }, "Q[2][3] = inf is not finite");

    expectMessage([] { Quadric::fromMatrix(dmat4(0.0)); }, "zero matrix");
    dmat4 c(0.0);
    c[3][3] = 5.0;
    expectMessage([&] { Quadric::fromMatrix(c); }, "only the constant term");

    expectMessage([] { Quadric::fromMatrix(dmat4(1.0)); }, "no real points"); // x² + y² + z² + 1
    expectMessage([] { Quadric::fromMatrix(dmat4(-1.0)); }, "f < 0 everywhere");
    dmat4 cyl(1.0);
    cyl[2][2] = 0.0; // x² + y² + 1
    expectMessage([&] { Quadric::fromMatrix(cyl); }, "no real points");
    dmat4 pt(1.0);
    pt[3][3] = 0.0; // x² + y² + z² = 0: a single point
    expectMessage([&] { Quadric::fromMatrix(pt); }, "degenerate");
    dmat4 dbl(0.0);
    dbl[0][0] = 1.0; // x² = 0: a double plane
    expectMessage([&] { Quadric::fromMatrix(dbl); }, "degenerate");
    // A translated single point is still degenerate (snapping of the centred constant).
    expectMessage([&] {
        dmat4 T(1.0);
        T[3] = glm::dvec4(0.3, -1.7, 2.9, 1);
        Quadric::fromMatrix(glm::transpose(glm::inverse(T)) * pt * glm::inverse(T));
    }, "degenerate");

    // Asymmetry within 1e-12 of max|Q| is accepted and symmetrised exactly.
    dmat4 s = dmat4(1.0);
    s[3][3] = -1.0;
    s[0][1] = 1e-13;
    const Quadric q = Quadric::fromMatrix(s);
    EXPECT_EQ(q.matrix()[0][1], q.matrix()[1][0]);
    EXPECT_EQ(q.matrix()[0][1], 0.5e-13);
}

TEST(Quadric, PresetsRejectBadParameters)
{
    const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
    expectMessage([] { Quadric::sphere(0.0); }, "sphere: radius must be finite and > 0, got 0");
    expectMessage([] { Quadric::sphere(-1.0); }, "got -1");
    expectMessage([&] { Quadric::sphere(nan); }, "got nan");
    expectMessage([&] { Quadric::sphere(inf); }, "got inf");
    expectMessage([] { Quadric::sphere(1e-200); }, "out of range");
    expectMessage([] { Quadric::sphere(1e200); }, "out of range");
    expectMessage([] { Quadric::ellipsoid(1, 0, 1); }, "ellipsoid: b must be");
    expectMessage([] { Quadric::ellipticCylinder(-1, 1); }, "elliptic cylinder: a must be");
    expectMessage([] { Quadric::ellipticCone(1, 1, 0); }, "elliptic cone: c must be");
    expectMessage([&] { Quadric::ellipticParaboloid(nan, 1); }, "elliptic paraboloid: a must be");
    expectMessage([] { Quadric::hyperbolicParaboloid(1, -2); }, "hyperbolic paraboloid: b must be");
    expectMessage([] { Quadric::hyperboloid(1, 1, 1, 3); }, "sheets must be 1 or 2, got 3");
    expectMessage([] { Quadric::hyperboloid(1, 1, 1, 0); }, "sheets must be 1 or 2, got 0");
    expectMessage([] { Quadric::hyperboloid(1, 1, -1, 1); }, "hyperboloid: c must be");
    expectMessage([] { Quadric::plane({0, 0, 0}, 1.0); }, "plane: normal must be non-zero");
    expectMessage([&] { Quadric::plane({nan, 0, 1}, 1.0); }, "plane: normal must be finite");
    expectMessage([&] { Quadric::plane({0, 0, 1}, inf); }, "plane: offset must be finite");
    expectMessage([] { Quadric::plane({1e-300, 0, 0}, 1e300); }, "overflows");
}

TEST(Quadric, TransformedRejectsBadTransforms)
{
    const Quadric e = Quadric::ellipsoid(1, 0.7, 0.4);
    dmat4 M(1.0);
    M[1][1] = 0.0;
    expectMessage([&] { e.transformed(M); }, "singular");
    dmat4 R(1.0); // two equal columns: rank 2
    R[1] = R[0];
    expectMessage([&] { e.transformed(R); }, "singular");
    dmat4 tiny(1e-9); // uniformly tiny but orthogonal columns: not singular (scale-free test)
    tiny[3][3] = 1.0;
    EXPECT_NO_THROW(e.transformed(tiny));
    dmat4 sh(1.0); // nearly dependent columns: det/(|a0||a1||a2|) ≈ 1e-14
    sh[1] = dvec4(1.0, 1e-14, 0.0, 0.0);
    expectMessage([&] { e.transformed(sh); }, "singular");
    dmat4 P(1.0);
    P[2][3] = 0.5; // last row (0 0 0.5 1): projective
    expectMessage([&] { e.transformed(P); }, "not affine");
    dmat4 W(1.0);
    W[3][3] = 2.0;
    expectMessage([&] { e.transformed(W); }, "not affine");
    dmat4 N(1.0);
    N[3][0] = std::numeric_limits<double>::quiet_NaN();
    expectMessage([&] { e.transformed(N); }, "M[3][0] = nan is not finite");
}

// ---------------------------------------------------------------------------------------------
// Speed (reported, not asserted: timing depends on the machine and the build type).

TEST(Quadric, SignedDistanceSpeedReport)
{
    const Quadric e = Quadric::ellipsoid(1, 0.7, 0.4);
    Rng r(123);
    std::vector<dvec3> pts;
    for (int i = 0; i < 4096; ++i) {
        const double th = std::acos(r.uni(-1.0, 1.0)), ph = r.uni(0.0, 2 * kPi);
        const dvec3 s(std::sin(th) * std::cos(ph), 0.7 * std::sin(th) * std::sin(ph), 0.4 * std::cos(th));
        pts.push_back(s + r.uni(-0.02, 0.02) * e.normal(s));
    }
    std::vector<double> ns;
    double sum = 0.0;
    for (int rep = 0; rep < 50; ++rep) {
        const auto t0 = std::chrono::steady_clock::now();
        for (const dvec3& p : pts) sum += e.signedDistance(p);
        const auto t1 = std::chrono::steady_clock::now();
        ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / pts.size());
    }
    std::sort(ns.begin(), ns.end());
    std::printf("  ellipsoid(1, 0.7, 0.4), random points within 0.02 of the surface: %.1f ns/call (best of 50 "
                "bursts of %zu; median %.1f)\n",
                ns.front(), pts.size(), ns[ns.size() / 2]);
    EXPECT_TRUE(std::isfinite(sum));
}

// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/operators.h: the grid operators against analytic curvatures of exact level sets
// (spheres and an ellipsoid), their convergence orders, topology, metadata and error paths.
//
// Reference values. At a voxel x with exact signed distance d to the surface, the level set of φ
// through x is the offset surface at distance d, whose principal curvatures are kᵢ / (1 + d·kᵢ)
// with kᵢ the curvatures at the closest surface point (sign check: outside a sphere of radius R,
// d = r − R and (1/R) / (1 + (r − R)/R) = 1/r), and whose normal is the surface normal there.
#include "lskit/error.h"
#include "lskit/operators.h"
#include "lskit/quadric.h"
#include "lskit/rasterize.h"
#include "lskit/shape.h"
#include "lskit/vdb_io.h"

#include "test_util.h"

#include <glm/gtc/matrix_transform.hpp>
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace lskit {
/// Readable test parameters (ctest names of the value-parameterised tests, failure messages).
inline void PrintTo(Scheme s, std::ostream* os)
{
    *os << (s == Scheme::Central2 ? "central2" : s == Scheme::Weno5 ? "weno5" : "central4");
}
} // namespace lskit

namespace {

using lskit::Operator;
using lskit::Scheme;
using openvdb::Coord;
using openvdb::FloatGrid;
using openvdb::Vec3fGrid;

// ------------------------------------------------------------------------------------------------
// Exact surfaces.

/// The exact geometry at a point: signed distance, the outward normal and principal curvatures at
/// the closest surface point.
struct Exact {
    double d;
    glm::dvec3 n;
    double k1, k2;
};

struct TestSurface {
    std::string name;
    lskit::PlacedPrimitive shape;
    std::function<Exact(const glm::dvec3&)> exact;
};

/// A sphere slightly off the grid (so no voxel symmetry helps the stencils).
TestSurface sphere(double R, const glm::dvec3& c = {0.0123, -0.0217, 0.0071})
{
    return {"sphere", {lskit::Sphere(R, c), lskit::Affine()}, [R, c](const glm::dvec3& p) {
                const glm::dvec3 v = p - c;
                const double r = glm::length(v);
                return Exact{r - R, v / r, 1 / R, 1 / R};
            }};
}

/// The ellipsoid x²/1 + y²/0.8² + z²/0.6², off the grid; curvatures 0.6 … 2.8.
TestSurface ellipsoid()
{
    const lskit::Quadric q = lskit::Quadric::ellipsoid(1.0, 0.8, 0.6).transformed(
        glm::translate(glm::dmat4(1.0), glm::dvec3(0.0173, 0.0091, -0.0137)));
    return {"ellipsoid", {q, lskit::Affine()}, [q](const glm::dvec3& p) {
                const auto cp = q.closestPoint(p);
                const auto c = q.curvature(cp.point);
                return Exact{cp.distance, c.normal, c.k1, c.k2};
            }};
}

FloatGrid::Ptr levelSet(const TestSurface& s, double h, double halfWidth)
{
    lskit::RasterSettings rs;
    rs.voxelSize = h;
    rs.halfWidth = halfWidth;
    auto g = lskit::rasterize(s.shape, rs);
    g->setName("surface");
    return g;
}

glm::dvec3 world(const openvdb::GridBase& g, const Coord& ijk)
{
    const openvdb::Vec3d w = g.indexToWorld(ijk);
    return {w.x(), w.y(), w.z()};
}

// ------------------------------------------------------------------------------------------------
// Errors near the surface.

struct Errors {
    double H = 0, K = 0, normal = 0, k1 = 0, k2 = 0, lap = 0; ///< max abs errors (normal: angle, radians)
    std::size_t count = 0;   ///< voxels compared
    std::size_t missing = 0; ///< voxels within one voxel of the surface without a derived value
};

/// Applies the operators of `scheme` to the level set of `s` at voxel size h and compares them with
/// the analytic values at every voxel within one voxel of the surface (|d| ≤ h).
Errors measure(const TestSurface& s, double h, Scheme scheme, double halfWidth = 4)
{
    const auto phi = levelSet(s, h, halfWidth);
    lskit::OperatorSettings st;
    st.scheme = scheme;
    const auto grids = lskit::computeOperators(
        *phi, {Operator::Normal, Operator::MeanCurvature, Operator::GaussianCurvature, Operator::K1, Operator::K2,
               Operator::Laplacian},
        st);
    const auto N = openvdb::gridPtrCast<Vec3fGrid>(grids[0]);
    const auto H = openvdb::gridPtrCast<FloatGrid>(grids[1]);
    const auto K = openvdb::gridPtrCast<FloatGrid>(grids[2]);
    const auto K1 = openvdb::gridPtrCast<FloatGrid>(grids[3]);
    const auto K2 = openvdb::gridPtrCast<FloatGrid>(grids[4]);
    const auto L = openvdb::gridPtrCast<FloatGrid>(grids[5]);
    auto nAcc = N->getConstAccessor();
    auto hAcc = H->getConstAccessor(), kAcc = K->getConstAccessor(), k1Acc = K1->getConstAccessor(),
         k2Acc = K2->getConstAccessor(), lAcc = L->getConstAccessor();
    Errors e;
    for (auto it = phi->cbeginValueOn(); it; ++it) {
        const Coord ijk = it.getCoord();
        const Exact x = s.exact(world(*phi, ijk));
        if (std::abs(x.d) > h) continue;
        if (!hAcc.isValueOn(ijk)) {
            ++e.missing;
            continue;
        }
        const double k1 = x.k1 / (1 + x.d * x.k1), k2 = x.k2 / (1 + x.d * x.k2);
        const double Hx = 0.5 * (k1 + k2), Kx = k1 * k2;
        const openvdb::Vec3f n = nAcc.getValue(ijk);
        const double dot = std::min(1.0, double(n.x()) * x.n.x + double(n.y()) * x.n.y + double(n.z()) * x.n.z);
        // The angle from |n × n_exact| keeps its digits for tiny angles (acos(dot) does not).
        const glm::dvec3 nn(n.x(), n.y(), n.z());
        const double angle = std::atan2(glm::length(glm::cross(nn, x.n)), dot);
        e.normal = std::max(e.normal, angle);
        e.H = std::max(e.H, std::abs(hAcc.getValue(ijk) - Hx));
        e.K = std::max(e.K, std::abs(kAcc.getValue(ijk) - Kx));
        e.k1 = std::max(e.k1, std::abs(k1Acc.getValue(ijk) - k1));
        e.k2 = std::max(e.k2, std::abs(k2Acc.getValue(ijk) - k2));
        e.lap = std::max(e.lap, std::abs(lAcc.getValue(ijk) - 2 * Hx));
        ++e.count;
    }
    return e;
}

double order(double coarse, double fine) { return std::log2(coarse / fine); }

// ------------------------------------------------------------------------------------------------
// Convergence.

struct ConvergenceCase {
    const char* surface;
    Scheme scheme;
    std::vector<int> levels; ///< R/h (voxels per unit length), a halving sequence of h
    double minOrder;
    // Absolute max-error bounds at the finest level: H and K in 1/length and 1/length², normal angle.
    double maxH, maxK, maxNormal;
};

/// Readable ctest names (gtest_discover_tests shows the printed parameter, not a byte dump).
void PrintTo(const ConvergenceCase& c, std::ostream* os)
{
    *os << c.surface << " scheme " << int(c.scheme) << " (" << c.levels.size() << " levels)";
}

std::string caseName(const ::testing::TestParamInfo<ConvergenceCase>& info)
{
    const char* s = info.param.scheme == Scheme::Central2 ? "Central2" : "Central4";
    return std::string(info.param.surface) + "_" + s;
}

class OperatorsConvergence : public ::testing::TestWithParam<ConvergenceCase> {};

TEST_P(OperatorsConvergence, ObservedOrderAndFinestErrors)
{
    const ConvergenceCase& c = GetParam();
    const TestSurface s = std::string(c.surface) == "sphere" ? sphere(1.0) : ellipsoid();
    std::vector<Errors> errs;
    for (int n : c.levels) {
        errs.push_back(measure(s, 1.0 / n, c.scheme));
        const Errors& e = errs.back();
        std::printf("  %s %s h=1/%-3d  H %.3e  K %.3e  normal %.3e  k1 %.3e  k2 %.3e  lap %.3e  (%zu voxels)\n",
                    c.surface, c.scheme == Scheme::Central2 ? "central2" : "central4", n, e.H, e.K, e.normal, e.k1,
                    e.k2, e.lap, e.count);
        ASSERT_GT(e.count, 100u);
        EXPECT_EQ(e.missing, 0u) << "voxels within one voxel of the surface without a value (band of 4)";
    }
    for (std::size_t i = 1; i < errs.size(); ++i) {
        const double oH = order(errs[i - 1].H, errs[i].H), oK = order(errs[i - 1].K, errs[i].K),
                     oN = order(errs[i - 1].normal, errs[i].normal);
        std::printf("  order 1/%d → 1/%d: H %.2f  K %.2f  normal %.2f\n", c.levels[i - 1], c.levels[i], oH, oK, oN);
        EXPECT_GE(oH, c.minOrder) << "H between 1/" << c.levels[i - 1] << " and 1/" << c.levels[i];
        EXPECT_GE(oK, c.minOrder) << "K between 1/" << c.levels[i - 1] << " and 1/" << c.levels[i];
        EXPECT_GE(oN, c.minOrder) << "normal between 1/" << c.levels[i - 1] << " and 1/" << c.levels[i];
    }
    EXPECT_LE(errs.back().H, c.maxH);
    EXPECT_LE(errs.back().K, c.maxK);
    EXPECT_LE(errs.back().normal, c.maxNormal);
}

// Levels. The 2nd-order cases run R/h = 8 … 64. The 4th-order ones stop where their truncation
// error meets the noise of φ's float storage: each stored distance is rounded by up to
// 2⁻²⁴·|φ| ≤ 2⁻²⁴·3h, and second differences amplify that by Σ|wᵢ|/h² (16/3 for the 5-point
// formula), so H carries a floor of order 10⁻⁷/h (the compact formula alone: 1.2e-5 at h = 1/64
// on the unit sphere; with Central4's rounding filter 5.1e-6), while the 4th-order truncation
// error of H on the unit sphere is ≈ 2e-5 at h = 1/16 and 16× smaller per halving. Past R/h = 16
// (sphere) or 32 (ellipsoid, whose truncation constants are larger) the observed "order" would
// measure float rounding, not the stencil, so those levels are left out. The finest-level bounds
// are the measured errors with a margin of about 1.5× (regression bounds; the analytic values
// they are checked against are exact).
INSTANTIATE_TEST_SUITE_P(Operators, OperatorsConvergence,
                         ::testing::Values(
                             ConvergenceCase{"sphere", Scheme::Central2, {8, 16, 32, 64}, 1.8, 1e-4, 2e-4, 5e-5},
                             ConvergenceCase{"sphere", Scheme::Central4, {8, 16}, 3.5, 3e-5, 6e-5, 1.5e-5},
                             ConvergenceCase{"ellipsoid", Scheme::Central2, {8, 16, 32, 64}, 1.8, 2e-3, 7e-3, 5e-4},
                             ConvergenceCase{"ellipsoid", Scheme::Central4, {8, 16, 32}, 3.5, 3e-4, 1e-3, 8e-5}),
                         caseName);

// The target: at voxel size R/64 the 4th-order max mean-curvature error within one voxel
// of the surface is at least 10× below OpenVDB's CurvatureStencil, on the ellipsoid (R = its
// largest semi-axis, 1; smallest radius of curvature 0.36 = 23 voxels) and on the unit sphere.
// On the sphere the compact 4th-order formula alone sits on the float-rounding floor described
// above (1.18e-5, ratio 5.8); Central4's rounding filter (docs/operators.md) takes the wide,
// lower-noise fit where the two estimates differ by no more than rounding can explain: measured
// 5.13e-6 (ratio 13.3) on the sphere, 1.86e-5 (ratio 75) on the ellipsoid. K improves likewise
// on the sphere (2.4e-5 → 1.0e-5) and does not regress on the ellipsoid.
TEST(OperatorsTarget, Central4TenTimesBelowCurvatureStencilAtR64)
{
    const Errors e2 = measure(ellipsoid(), 1.0 / 64, Scheme::Central2);
    const Errors e4 = measure(ellipsoid(), 1.0 / 64, Scheme::Central4);
    std::printf("  ellipsoid h=R/64: max |H error| central2 %.3e, central4 %.3e, ratio %.1f; K central4 %.3e\n", e2.H,
                e4.H, e2.H / e4.H, e4.K);
    EXPECT_GE(e2.H / e4.H, 10.0);
    EXPECT_LE(e4.K, 7.5e-5); // compact formula alone: 7.04e-5
    const Errors s2 = measure(sphere(1.0), 1.0 / 64, Scheme::Central2);
    const Errors s4 = measure(sphere(1.0), 1.0 / 64, Scheme::Central4);
    std::printf("  sphere    h=R/64: max |H error| central2 %.3e, central4 %.3e, ratio %.1f; K central4 %.3e\n", s2.H,
                s4.H, s2.H / s4.H, s4.K);
    EXPECT_GE(s2.H / s4.H, 10.0);
    EXPECT_LE(s4.K, 1.5e-5); // compact formula alone: 2.4e-5
}

// The filter only takes the wide fit where the difference is rounding: on values that carry a
// larger error than float rounding (here every value perturbed by up to ±1e-4·h, pseudo-randomly, some
// 400 ulps) it must fall back to the compact formula exactly, voxel for voxel.
TEST(OperatorsTarget, Central4FilterFallsBackToCompactOnNoisyValues)
{
    const double h = 1.0 / 32;
    const auto phi = levelSet(sphere(1.0), h, 4);
    auto noisy = phi->deepCopy();
    for (auto it = noisy->tree().beginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        std::uint32_t k = std::uint32_t(c.x()) * 73856093u ^ std::uint32_t(c.y()) * 19349663u ^ std::uint32_t(c.z()) * 83492791u;
        k ^= k >> 13;
        k *= 0x5bd1e995u;
        k ^= k >> 15;
        const double r = double(k & 0xffffu) / 65535.0 * 2 - 1; // pseudo-random in [−1, 1]
        it.setValue(float(*it + r * 1e-4 * h));
    }
    lskit::OperatorSettings st;
    st.scheme = Scheme::Central4;
    // Reference: the compact formulas evaluated here directly from the same values.
    const auto H = openvdb::gridPtrCast<FloatGrid>(lskit::computeOperator(*noisy, Operator::MeanCurvature, st));
    auto acc = noisy->getConstAccessor();
    std::size_t n = 0, differ = 0;
    for (auto it = H->cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        auto at = [&](int dx, int dy, int dz) { return double(acc.getValue(c.offsetBy(dx, dy, dz))); };
        const double c0 = at(0, 0, 0);
        double g[3], hs[3][3];
        const Coord e[3] = {Coord(1, 0, 0), Coord(0, 1, 0), Coord(0, 0, 1)};
        auto v = [&](const Coord& d) { return at(d.x(), d.y(), d.z()); };
        auto mul = [](const Coord& d, int s) { return Coord(d.x() * s, d.y() * s, d.z() * s); };
        for (int a = 0; a < 3; ++a) {
            const double m2 = v(mul(e[a], -2)), m1 = v(mul(e[a], -1)), p1 = v(e[a]), p2 = v(mul(e[a], 2));
            g[a] = (m2 - 8 * m1 + 8 * p1 - p2) / 12.0;
            hs[a][a] = (-m2 + 16 * m1 - 30 * c0 + 16 * p1 - p2) / 12.0;
        }
        for (int a = 0; a < 3; ++a)
            for (int b = a + 1; b < 3; ++b) {
                auto S = [&](int p, int q) {
                    return v(mul(e[a], p) + mul(e[b], q)) - v(mul(e[a], p) + mul(e[b], -q))
                           - v(mul(e[a], -p) + mul(e[b], q)) + v(mul(e[a], -p) + mul(e[b], -q));
                };
                hs[a][b] = hs[b][a] = (10 * S(1, 1) - S(2, 1) - S(1, 2)) / 24.0;
            }
        const double n2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
        double gHg = 0, tr = hs[0][0] + hs[1][1] + hs[2][2];
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) gHg += g[a] * hs[a][b] * g[b];
        const double Hc = (n2 * tr - gHg) / (2 * n2 * std::sqrt(n2)) / h;
        ++n;
        if (std::abs(double(*it) - Hc) > 1e-6 * std::abs(Hc)) ++differ;
    }
    std::printf("  noisy sphere h=1/32: %zu of %zu voxels differ from the compact formula\n", differ, n);
    EXPECT_GT(n, 10000u);
    // The wide fit may still win where its difference happens to be tiny; it must be rare.
    EXPECT_LE(differ, n / 100);
}

// ------------------------------------------------------------------------------------------------
// Sphere: mean curvature at the voxel's own distance r from the centre, |H − 1/r| ≤ 0.1 % of 1/r
// (OpenVDB's TestMeanCurvature bar), at every voxel that gets a value. R = 0.7 at h = R/32
// (a voxel size that is not a power of two, so the 1/h scaling is exercised).

class OperatorsSphere : public ::testing::TestWithParam<Scheme> {};

TEST_P(OperatorsSphere, MeanCurvatureIsOneOverOwnRadius)
{
    const double R = 0.7, h = R / 32;
    const glm::dvec3 c(0.0123, -0.0217, 0.0071);
    const auto phi = levelSet(sphere(R, c), h, 3);
    lskit::OperatorSettings st;
    st.scheme = GetParam();
    const auto grids = lskit::computeOperators(*phi, {Operator::MeanCurvature, Operator::Laplacian}, st);
    const auto H = openvdb::gridPtrCast<FloatGrid>(grids[0]);
    const auto L = openvdb::gridPtrCast<FloatGrid>(grids[1]);
    auto lAcc = L->getConstAccessor();
    double worst = 0, worstLap = 0;
    std::size_t n = 0;
    for (auto it = H->cbeginValueOn(); it; ++it) {
        const double r = glm::length(world(*H, it.getCoord()) - c);
        worst = std::max(worst, std::abs(*it - 1 / r) * r);
        worstLap = std::max(worstLap, std::abs(lAcc.getValue(it.getCoord()) - 2 / r) * r / 2);
        ++n;
    }
    std::printf("  sphere R=0.7 h=R/32: max |H − 1/r|·r = %.3e, max |∇²φ − 2/r|·r/2 = %.3e over %zu voxels\n", worst,
                worstLap, n);
    EXPECT_GT(n, 10000u);
    EXPECT_LE(worst, 1e-3);
    EXPECT_LE(worstLap, 1e-3);
}

TEST_P(OperatorsSphere, PrincipalCurvaturesAreNeverNaNAndOrdered)
{
    for (const TestSurface& s : {sphere(1.0), ellipsoid()}) {
        const auto phi = levelSet(s, 1.0 / 32, 3);
        lskit::OperatorSettings st;
        st.scheme = GetParam();
        const auto grids =
            lskit::computeOperators(*phi, {Operator::K1, Operator::K2, Operator::MeanCurvature}, st);
        const auto K1 = openvdb::gridPtrCast<FloatGrid>(grids[0]);
        const auto K2 = openvdb::gridPtrCast<FloatGrid>(grids[1]);
        const auto H = openvdb::gridPtrCast<FloatGrid>(grids[2]);
        auto a2 = K2->getConstAccessor();
        auto aH = H->getConstAccessor();
        std::size_t n = 0, bad = 0;
        for (auto it = K1->cbeginValueOn(); it; ++it) {
            const float k1 = *it, k2 = a2.getValue(it.getCoord()), hm = aH.getValue(it.getCoord());
            ++n;
            if (!std::isfinite(k1) || !std::isfinite(k2) || k1 < k2) ++bad;
            // k1 + k2 = 2H up to float rounding of the three stored values.
            EXPECT_NEAR(k1 + k2, 2 * hm, 1e-5 * (std::abs(hm) + 1)) << s.name << " " << it.getCoord();
        }
        EXPECT_GT(n, 1000u);
        EXPECT_EQ(bad, 0u) << s.name << ": NaN or k1 < k2";
        EXPECT_EQ(K2->activeVoxelCount(), n);
    }
}

INSTANTIATE_TEST_SUITE_P(Operators, OperatorsSphere,
                         ::testing::Values(Scheme::Central2, Scheme::Weno5, Scheme::Central4),
                         [](const ::testing::TestParamInfo<Scheme>& i) {
                             return i.param == Scheme::Central2 ? "Central2"
                                    : i.param == Scheme::Weno5  ? "Weno5"
                                                                : "Central4";
                         });

// WENO5 upwind gradient: on the unit sphere at h = 1/32, a unit gradient and the right normal
// at voxels within one voxel of the surface (5th order on smooth data: measured 1.8e-7 for both,
// the level of float rounding; the bounds leave 5×, still 300× below central differences' 3.5e-4).
TEST(OperatorsWeno, GradientOfSphereIsUnitAndRadial)
{
    const TestSurface s = sphere(1.0);
    const double h = 1.0 / 32;
    const auto phi = levelSet(s, h, 4);
    lskit::OperatorSettings st;
    st.scheme = Scheme::Weno5;
    const auto g = openvdb::gridPtrCast<Vec3fGrid>(lskit::computeOperator(*phi, Operator::Gradient, st));
    st.scheme = Scheme::Central2;
    const auto g2 = openvdb::gridPtrCast<Vec3fGrid>(lskit::computeOperator(*phi, Operator::Gradient, st));
    auto acc = g->getConstAccessor(), acc2 = g2->getConstAccessor();
    double worstNorm = 0, worstDir = 0, worstNorm2 = 0;
    for (auto it = phi->cbeginValueOn(); it; ++it) {
        const Exact x = s.exact(world(*phi, it.getCoord()));
        if (std::abs(x.d) > h) continue;
        ASSERT_TRUE(acc.isValueOn(it.getCoord()));
        const openvdb::Vec3f v = acc.getValue(it.getCoord());
        const glm::dvec3 gv(v.x(), v.y(), v.z());
        worstNorm = std::max(worstNorm, std::abs(glm::length(gv) - 1));
        worstDir = std::max(worstDir, glm::length(glm::cross(glm::normalize(gv), x.n)));
        worstNorm2 = std::max(worstNorm2, std::abs(double(acc2.getValue(it.getCoord()).length()) - 1));
    }
    std::printf("  weno5 sphere h=1/32: max ||∇φ| − 1| %.3e (central2 %.3e), max normal angle %.3e\n", worstNorm,
                worstNorm2, worstDir);
    EXPECT_LE(worstNorm, 1e-6);
    EXPECT_LE(worstDir, 1e-6);
}

// ------------------------------------------------------------------------------------------------
// Topology: active exactly at φ's active voxels whose support (the offsets every operator of the
// scheme reads, as documented in operators.h) is active in φ.

std::vector<Coord> documentedSupport(Scheme s)
{
    std::vector<Coord> o;
    const int axisReach = s == Scheme::Central2 ? 1 : s == Scheme::Central4 ? 2 : 3;
    for (int a = 1; a <= axisReach; ++a) {
        for (int sg : {-1, 1}) {
            o.emplace_back(sg * a, 0, 0);
            o.emplace_back(0, sg * a, 0);
            o.emplace_back(0, 0, sg * a);
        }
    }
    std::vector<std::pair<int, int>> diag = {{1, 1}};
    if (s == Scheme::Central4) diag = {{1, 1}, {2, 1}, {1, 2}};
    for (auto [a, b] : diag)
        for (int sa : {-1, 1})
            for (int sb : {-1, 1}) {
                o.emplace_back(sa * a, sb * b, 0);
                o.emplace_back(sa * a, 0, sb * b);
                o.emplace_back(0, sa * a, sb * b);
            }
    return o;
}

class OperatorsTopology : public ::testing::TestWithParam<Scheme> {};

TEST_P(OperatorsTopology, BandMinusStencilMargin)
{
    const Scheme scheme = GetParam();
    const auto phi = levelSet(ellipsoid(), 1.0 / 24, 3);
    lskit::OperatorSettings st;
    st.scheme = scheme;
    const auto grids = lskit::computeOperators(*phi, lskit::allOperators(), st);
    auto pAcc = phi->getConstAccessor();
    for (std::size_t gi = 0; gi < grids.size(); ++gi) {
        const auto& g = grids[gi];
        SCOPED_TRACE(g->getName());
        // Weno5's Laplacian and curvatures are Central2's, on Central2's support (operatorScheme).
        const Scheme own = lskit::operatorScheme(scheme, lskit::allOperators()[gi]);
        EXPECT_EQ(own, scheme == Scheme::Weno5 && g->getName() != "gradient" && g->getName() != "normal"
                           ? Scheme::Central2
                           : scheme);
        const auto support = documentedSupport(own);
        EXPECT_EQ(int(support.size()), own == Scheme::Central2 ? 18 : own == Scheme::Weno5 ? 30 : 48);
        std::size_t expected = 0;
        std::vector<Coord> expectedOn;
        for (auto it = phi->cbeginValueOn(); it; ++it) {
            bool fits = true;
            for (const Coord& d : support) fits = fits && pAcc.isValueOn(it.getCoord() + d);
            if (fits) {
                ++expected;
                expectedOn.push_back(it.getCoord());
            }
        }
        ASSERT_GT(expected, 1000u);
        EXPECT_LT(expected, phi->activeVoxelCount());
        EXPECT_EQ(g->activeVoxelCount(), expected);
        if (auto f = openvdb::gridPtrCast<FloatGrid>(g)) {
            EXPECT_EQ(f->background(), 0.0f);
            auto a = f->getConstAccessor();
            for (const Coord& c : expectedOn) ASSERT_TRUE(a.isValueOn(c)) << c;
            for (auto it = f->cbeginValueOff(); it; ++it) ASSERT_EQ(*it, 0.0f) << it.getCoord();
        } else {
            auto v = openvdb::gridPtrCast<Vec3fGrid>(g);
            ASSERT_TRUE(v);
            auto a = v->getConstAccessor();
            for (const Coord& c : expectedOn) ASSERT_TRUE(a.isValueOn(c)) << c;
            for (auto it = v->cbeginValueOff(); it; ++it) ASSERT_EQ(*it, openvdb::Vec3f(0.0f)) << it.getCoord();
        }
    }
}

INSTANTIATE_TEST_SUITE_P(Operators, OperatorsTopology,
                         ::testing::Values(Scheme::Central2, Scheme::Weno5, Scheme::Central4),
                         [](const ::testing::TestParamInfo<Scheme>& i) {
                             return i.param == Scheme::Central2 ? "Central2"
                                    : i.param == Scheme::Weno5  ? "Weno5"
                                                                : "Central4";
                         });

// With the default band of 3 voxels, Central2 covers every voxel within one voxel of the surface
// (its reach is √2 voxels). Central4 (reach √5) needs a band of 4 for that, which the
// convergence tests above check (missing == 0).
TEST(OperatorsTopology, Central2CoversOneVoxelOfTheSurfaceInTheDefaultBand)
{
    const Errors e = measure(ellipsoid(), 1.0 / 32, Scheme::Central2, 3);
    EXPECT_GT(e.count, 1000u);
    EXPECT_EQ(e.missing, 0u);
    // What the CLI's note for --order 4 says: a band of 3 leaves gaps near the surface, 4 none.
    EXPECT_GT(measure(ellipsoid(), 1.0 / 32, Scheme::Central4, 3).missing, 0u);
    EXPECT_EQ(measure(ellipsoid(), 1.0 / 32, Scheme::Central4, 4).missing, 0u);
}

// ------------------------------------------------------------------------------------------------
// Metadata, files and determinism.

TEST(OperatorsGrids, NamesTypesClassesAndTransform)
{
    const auto phi = levelSet(sphere(0.5), 0.05, 3);
    const auto grids = lskit::computeOperators(*phi, lskit::allOperators());
    ASSERT_EQ(grids.size(), 7u);
    const std::map<std::string, std::string> types = {{"gradient", "vec3s"},       {"normal", "vec3s"},
                                                      {"laplacian", "float"},      {"mean_curvature", "float"},
                                                      {"gaussian_curvature", "float"}, {"k1", "float"},
                                                      {"k2", "float"}};
    const auto ops = lskit::allOperators();
    lskit_test::TempDir dir;
    openvdb::GridCPtrVec all{phi};
    for (std::size_t i = 0; i < grids.size(); ++i) {
        const auto& g = grids[i];
        EXPECT_EQ(g->getName(), lskit::operatorName(ops[i]));
        EXPECT_EQ(g->valueType(), types.at(g->getName()));
        EXPECT_EQ(g->getGridClass(), openvdb::GRID_UNKNOWN);
        EXPECT_EQ(g->transform(), phi->transform());
        EXPECT_NE(&g->transform(), &phi->transform()); // a copy: changing one leaves the other
        const auto vt = g->getName() == "gradient" ? openvdb::VEC_COVARIANT
                        : g->getName() == "normal" ? openvdb::VEC_COVARIANT_NORMALIZE
                                                   : openvdb::VEC_INVARIANT;
        EXPECT_EQ(g->getVectorType(), vt) << g->getName();
        all.push_back(g);
    }
    const std::string path = (dir / "derived.vdb").string();
    lskit::writeVdb(path, all);
    const auto back = lskit::readVdb(path);
    ASSERT_EQ(back.grids.size(), 8u);
    for (std::size_t i = 0; i < grids.size(); ++i) {
        const auto& a = grids[i];
        const auto& b = back.grids[i + 1];
        EXPECT_EQ(b->getName(), a->getName());
        EXPECT_EQ(b->valueType(), a->valueType());
        EXPECT_EQ(b->getGridClass(), openvdb::GRID_UNKNOWN);
        EXPECT_EQ(b->getVectorType(), a->getVectorType()) << a->getName();
        EXPECT_EQ(b->transform(), phi->transform());
        EXPECT_EQ(b->activeVoxelCount(), a->activeVoxelCount());
        if (auto fa = openvdb::gridPtrCast<FloatGrid>(a)) {
            auto fb = openvdb::gridPtrCast<FloatGrid>(b);
            ASSERT_TRUE(fb);
            auto acc = fb->getConstAccessor();
            for (auto it = fa->cbeginValueOn(); it; ++it) ASSERT_EQ(acc.getValue(it.getCoord()), *it);
        }
    }
}

/// Every value and active state of `a` and `b` equal, bit for bit.
template<class GridT>
bool identical(const GridT& a, const GridT& b)
{
    if (a.activeVoxelCount() != b.activeVoxelCount() || a.tree().leafCount() != b.tree().leafCount()) return false;
    auto acc = b.getConstAccessor();
    for (auto it = a.cbeginValueOn(); it; ++it) {
        if (!acc.isValueOn(it.getCoord())) return false;
        const auto va = *it, vb = acc.getValue(it.getCoord());
        if (std::memcmp(&va, &vb, sizeof va) != 0) return false;
    }
    return true;
}

TEST(OperatorsGrids, DeterministicAcrossThreadCounts)
{
    const auto phi = levelSet(ellipsoid(), 1.0 / 40, 4);
    for (Scheme scheme : {Scheme::Central2, Scheme::Weno5, Scheme::Central4}) {
        lskit::OperatorSettings st;
        st.scheme = scheme;
        openvdb::GridPtrVec one, two;
        {
            tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
            one = lskit::computeOperators(*phi, lskit::allOperators(), st);
        }
        {
            tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
            two = lskit::computeOperators(*phi, lskit::allOperators(), st);
        }
        const auto many = lskit::computeOperators(*phi, lskit::allOperators(), st);
        for (std::size_t i = 0; i < one.size(); ++i) {
            SCOPED_TRACE(one[i]->getName());
            if (auto f = openvdb::gridPtrCast<FloatGrid>(one[i])) {
                EXPECT_TRUE(identical(*f, *openvdb::gridPtrCast<FloatGrid>(two[i])));
                EXPECT_TRUE(identical(*f, *openvdb::gridPtrCast<FloatGrid>(many[i])));
            } else {
                const auto v = openvdb::gridPtrCast<Vec3fGrid>(one[i]);
                EXPECT_TRUE(identical(*v, *openvdb::gridPtrCast<Vec3fGrid>(two[i])));
                EXPECT_TRUE(identical(*v, *openvdb::gridPtrCast<Vec3fGrid>(many[i])));
            }
        }
    }
}

// One operator alone gives the same values as in a batch (the shared pass changes nothing).
TEST(OperatorsGrids, SingleOperatorEqualsBatch)
{
    const auto phi = levelSet(ellipsoid(), 1.0 / 24, 3);
    for (Scheme scheme : {Scheme::Central2, Scheme::Weno5, Scheme::Central4}) {
        lskit::OperatorSettings st;
        st.scheme = scheme;
        const auto batch = lskit::computeOperators(*phi, lskit::allOperators(), st);
        for (std::size_t i = 0; i < batch.size(); ++i) {
            const auto single = lskit::computeOperator(*phi, lskit::allOperators()[i], st);
            SCOPED_TRACE(single->getName());
            if (auto f = openvdb::gridPtrCast<FloatGrid>(single))
                EXPECT_TRUE(identical(*f, *openvdb::gridPtrCast<FloatGrid>(batch[i])));
            else
                EXPECT_TRUE(identical(*openvdb::gridPtrCast<Vec3fGrid>(single), *openvdb::gridPtrCast<Vec3fGrid>(batch[i])));
        }
    }
}

// ------------------------------------------------------------------------------------------------
// Names and errors.

TEST(OperatorsNames, RoundTripAndLists)
{
    for (Operator op : lskit::allOperators()) EXPECT_EQ(lskit::parseOperator(lskit::operatorName(op)), op);
    EXPECT_EQ(lskit::allOperators().size(), 7u);
    // Lists of names (--grids) are parsed by the CLI: tests/cli_options_test.cc.
    EXPECT_EQ(lskit::stencilRadius(Scheme::Central2), 1);
    EXPECT_EQ(lskit::stencilRadius(Scheme::Weno5), 3);
    EXPECT_EQ(lskit::stencilRadius(Scheme::Central4), 2);
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Central2), 3);
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Central4), 4);
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Weno5), 4);
    // Weno5's curvatures are Central2's: a band of 3 covers them; its gradient needs 4.
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Weno5, {Operator::MeanCurvature, Operator::K1}), 3);
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Weno5, {Operator::MeanCurvature, Operator::Normal}), 4);
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Central4, {Operator::Laplacian}), 4);
    EXPECT_EQ(lskit::fullCoverageHalfWidth(Scheme::Central2, {}), 0);
}

// fullCoverageHalfWidth() is what it says: with that band every voxel closer than one voxel to
// the surface of a sphere gets a derived value, and with one voxel less some do not.
TEST(OperatorsTopology, FullCoverageHalfWidthIsTight)
{
    for (Scheme scheme : {Scheme::Central2, Scheme::Central4, Scheme::Weno5}) {
        const int need = lskit::fullCoverageHalfWidth(scheme);
        for (int band : {need - 1, need}) {
            lskit::RasterSettings rs;
            rs.voxelSize = 1.0 / 40;
            rs.halfWidth = band;
            const auto phi = lskit::rasterize({lskit::Sphere(0.5), lskit::Affine()}, rs);
            lskit::OperatorSettings os;
            os.scheme = scheme;
            const auto g = openvdb::gridConstPtrCast<Vec3fGrid>(lskit::computeOperator(*phi, Operator::Gradient, os));
            ASSERT_TRUE(g);
            const auto acc = g->getConstAccessor();
            std::size_t near = 0, missing = 0;
            for (auto it = phi->cbeginValueOn(); it; ++it) {
                if (std::abs(*it) >= rs.voxelSize) continue;
                ++near;
                missing += !acc.isValueOn(it.getCoord()) ? 1 : 0;
            }
            ASSERT_GT(near, 1000u);
            if (band == need) EXPECT_EQ(missing, 0u) << "scheme " << int(scheme) << " band " << band;
            else EXPECT_GT(missing, 0u) << "scheme " << int(scheme) << " band " << band;
        }
    }
}

TEST(OperatorsNames, BadNamesThrowInputErrorNamingTheWord)
{
    try {
        lskit::parseOperator("curvature");
        FAIL() << "no throw";
    } catch (const lskit::InputError& e) {
        EXPECT_TRUE(lskit_test::contains(e.what(), "\"curvature\"")) << e.what();
        EXPECT_TRUE(lskit_test::contains(e.what(), "gaussian_curvature")) << e.what();
    }
    EXPECT_THROW(lskit::parseOperator("Normal"), lskit::InputError);
    EXPECT_THROW(lskit::parseOperator(""), lskit::InputError);
}

TEST(OperatorsErrors, NotALevelSetEmptyOrSkewedGridsAreInputErrors)
{
    auto phi = levelSet(sphere(0.5), 0.05, 3);
    auto fog = phi->deepCopy();
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    fog->setName("density");
    try {
        lskit::computeOperator(*fog, Operator::MeanCurvature);
        FAIL() << "no throw";
    } catch (const lskit::InputError& e) {
        EXPECT_TRUE(lskit_test::contains(e.what(), "\"density\"")) << e.what();
        EXPECT_TRUE(lskit_test::contains(e.what(), "not a level set")) << e.what();
    }
    auto empty = FloatGrid::create(0.15f);
    empty->setGridClass(openvdb::GRID_LEVEL_SET);
    EXPECT_THROW(lskit::computeOperators(*empty, {Operator::Normal}), lskit::InputError);
    auto skewed = phi->deepCopy();
    auto stretched = openvdb::math::Transform::createLinearTransform(0.05);
    stretched->preScale(openvdb::Vec3d(1, 2, 1));
    skewed->setTransform(stretched);
    EXPECT_THROW(lskit::computeOperators(*skewed, {Operator::Normal}), lskit::InputError);
}

TEST(OperatorsErrors, InterruptHookThrowsInterrupted)
{
    const auto phi = levelSet(sphere(0.5), 0.05, 3);
    lskit::OperatorSettings st;
    st.interrupted = [] { return true; };
    EXPECT_THROW(lskit::computeOperators(*phi, {Operator::MeanCurvature}, st), lskit::Interrupted);
}

} // namespace

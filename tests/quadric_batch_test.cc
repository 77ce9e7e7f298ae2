// SPDX-License-Identifier: Apache-2.0
// Tests for Quadric::bandDistances, the batched (SIMD) evaluator used by the rasterizer: it must
// give signedDistance()'s answer for every point it does not cull, cull only points that are
// certainly outside the band (with the right sign), and handle every degenerate case the scalar
// solver handles (it hands those lanes back to it): symmetry planes, medial axes, the cone's apex,
// points on the surface, zero eigenvalues (paraboloids, cylinders, planes), non-finite input.
// The same for Quadric::bandDistancesBlock(), the rasterizer's whole-leaf evaluator. ctest also
// runs these tests with LSKIT_SIMD=avx2 and LSKIT_SIMD=base, so every compiled variant is tested.
#include "lskit/quadric.h"

#include <glm/gtc/matrix_transform.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "test_random.h"

namespace {

using glm::dmat3;
using glm::dmat4;
using glm::dvec3;
using lskit::Quadric;

using lskit_test::Rng;

struct Named {
    std::string name;
    Quadric q;
};

std::vector<Named> presets()
{
    std::vector<Named> v = {
        {"plane", Quadric::plane({0.3, -0.5, 0.8}, 0.2)},
        {"elliptic cylinder", Quadric::ellipticCylinder(0.9, 0.5)},
        {"sphere", Quadric::sphere(0.8)},
        {"ellipsoid", Quadric::ellipsoid(1.0, 0.7, 0.4)},
        {"spheroid", Quadric::ellipsoid(0.6, 0.6, 1.1)},
        {"elliptic cone", Quadric::ellipticCone(0.8, 0.5, 1.0)},
        {"elliptic paraboloid", Quadric::ellipticParaboloid(0.7, 0.4)},
        {"hyperbolic paraboloid", Quadric::hyperbolicParaboloid(0.6, 0.9)},
        {"hyperboloid 1", Quadric::hyperboloid(0.7, 0.5, 0.9, 1)},
        {"hyperboloid 2", Quadric::hyperboloid(0.7, 0.5, 0.9, 2)},
    };
    dmat4 Q(0.0);
    Q[0][0] = 1 / 0.81;
    Q[3][2] = Q[2][3] = -0.5;
    v.push_back({"parabolic cylinder", Quadric::fromMatrix(Q)});
    Q = dmat4(0.0);
    Q[0][0] = 1.0;
    Q[3][3] = -1.0;
    v.push_back({"planes x = ±1", Quadric::fromMatrix(Q)});
    Q = dmat4(0.0);
    Q[0][0] = 1.0;
    Q[1][1] = -2.0;
    v.push_back({"intersecting planes", Quadric::fromMatrix(Q)});
    return v;
}

/// A random affine map: rotation, non-uniform scale, shear and translation (kind 0: identity).
dmat4 randomAffine(int kind, Rng& r)
{
    if (kind == 0) return dmat4(1.0);
    const double a = r.uni(0, 6.283), b = r.uni(0, 6.283);
    const dmat3 Rz(std::cos(a), std::sin(a), 0, -std::sin(a), std::cos(a), 0, 0, 0, 1);
    const dmat3 Rx(1, 0, 0, 0, std::cos(b), std::sin(b), 0, -std::sin(b), std::cos(b));
    dmat3 S(1.0);
    if (kind >= 2)
        for (int i = 0; i < 3; ++i) S[i][i] = r.uni(0.6, 1.6);
    dmat3 Sh(1.0);
    if (kind >= 3) {
        Sh[1][0] = r.uni(-0.3, 0.3);
        Sh[2][1] = r.uni(-0.3, 0.3);
    }
    dmat4 M(Rz * Rx * Sh * S);
    M[3] = glm::dvec4(r.uni(-1, 1), r.uni(-1, 1), r.uni(-1, 1), 1.0);
    return M;
}

/// Points near the surface of q (on it, and offset along the normal by up to a few voxels of
/// 1/512), far from it, on the coordinate planes and axes (the symmetry planes and medial axes of
/// the untransformed presets), and the origin (centre, apex, vertex, saddle point of a preset).
std::vector<dvec3> localPoints(const Quadric& q, Rng& r)
{
    std::vector<dvec3> pts;
    for (int i = 0; i < 400; ++i) {
        const dvec3 p(r.uni(-1.5, 1.5), r.uni(-1.5, 1.5), r.uni(-1.5, 1.5));
        const Quadric::ClosestPoint cp = q.closestPoint(p);
        const dvec3 n = q.normal(cp.point);
        pts.push_back(cp.point);
        for (double h : {1.0 / 512, 3.0 / 512, 0.02})
            pts.push_back(cp.point + r.uni(-h, h) * n);
        pts.push_back(p);
        pts.push_back(dvec3(0.0, p.y, p.z)); // symmetry planes
        pts.push_back(dvec3(p.x, 0.0, p.z));
        pts.push_back(dvec3(p.x, p.y, 0.0));
        pts.push_back(dvec3(0.0, 0.0, p.z)); // axes (medial axis of cylinders, cones, ...)
        pts.push_back(dvec3(p.x, 0.0, 0.0));
        pts.push_back(dvec3(1e-9 * p.x, p.y, 1e-7 * p.z)); // next to the planes
        pts.push_back(8.0 * p);                             // far away
    }
    pts.push_back(dvec3(0.0)); // the centre, apex, vertex, saddle
    pts.push_back(dvec3(1e-12, -1e-12, 1e-12));
    return pts;
}

bool sameDistance(double a, double b)
{
    if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b);
    return std::abs(a - b) <= 1e-13 * std::max(1.0, std::abs(b));
}

/// A culled value is allowed only outside the band, with |value| ≥ band and f's sign.
bool culledCorrectly(double value, double ref, double band)
{
    return std::abs(ref) >= band && std::abs(value) >= band && (value < 0) == (ref < 0);
}

} // namespace

TEST(QuadricBatch, MatchesSignedDistanceEverywhereWithoutBand)
{
    const double inf = std::numeric_limits<double>::infinity();
    int failures = 0;
    std::size_t checked = 0;
    for (const Named& pr : presets()) {
        for (int kind = 0; kind < 4; ++kind) {
            Rng r(1000 + kind + 17 * pr.name.size());
            const Quadric q = kind == 0 ? pr.q : pr.q.transformed(randomAffine(kind, r));
            std::vector<dvec3> pts;
            for (const dvec3& p : localPoints(q, r)) pts.push_back(p);
            pts.push_back(dvec3(std::numeric_limits<double>::quiet_NaN(), 0, 0));
            pts.push_back(dvec3(inf, 0, 0));
            std::vector<double> out(pts.size());
            q.bandDistances(pts.data(), pts.size(), inf, out.data());
            for (std::size_t i = 0; i < pts.size(); ++i) {
                ++checked;
                const double ref = q.signedDistance(pts[i]);
                if (!sameDistance(out[i], ref) && ++failures <= 10)
                    ADD_FAILURE() << pr.name << " kind " << kind << " p=(" << pts[i].x << ", " << pts[i].y << ", "
                                  << pts[i].z << ") batch " << out[i] << " scalar " << ref;
            }
        }
    }
    EXPECT_EQ(failures, 0);
    EXPECT_GT(checked, 100000u);
}

TEST(QuadricBatch, BandCullsOnlyPointsOutsideTheBand)
{
    int failures = 0, culled = 0, exact = 0;
    for (const Named& pr : presets()) {
        for (int kind = 0; kind < 4; ++kind) {
            Rng r(7000 + kind + 31 * pr.name.size());
            const Quadric q = kind == 0 ? pr.q : pr.q.transformed(randomAffine(kind, r));
            const std::vector<dvec3> pts = localPoints(q, r);
            for (double band : {3.0 / 512, 0.05, 0.5}) {
                std::vector<double> out(pts.size());
                q.bandDistances(pts.data(), pts.size(), band, out.data());
                for (std::size_t i = 0; i < pts.size(); ++i) {
                    const double ref = q.signedDistance(pts[i]);
                    bool ok;
                    if (sameDistance(out[i], ref)) {
                        ok = true;
                        ++exact;
                    } else {
                        ok = culledCorrectly(out[i], ref, band);
                        ++culled;
                    }
                    if (!ok && ++failures <= 10)
                        ADD_FAILURE() << pr.name << " kind " << kind << " band " << band << " p=(" << pts[i].x
                                      << ", " << pts[i].y << ", " << pts[i].z << ") batch " << out[i] << " scalar "
                                      << ref;
                }
            }
        }
    }
    EXPECT_EQ(failures, 0);
    EXPECT_GT(culled, 1000); // the test exercises both outcomes
    EXPECT_GT(exact, 1000);
}

TEST(QuadricBatch, AnyCountAndRowsOfVoxels)
{
    // Counts that are not multiples of the SIMD width (tail padding), and the rasterizer's use: a
    // 4×4×4 octant of voxels at 1/512 straddling the surface of the ellipsoid of the benchmark.
    const Quadric e = Quadric::ellipsoid(1.0, 0.7, 0.4);
    const double h = 1.0 / 512, band = 3 * h;
    for (std::size_t n : {1u, 2u, 3u, 5u, 7u, 63u, 64u, 65u, 130u}) {
        std::vector<dvec3> pts(n);
        for (std::size_t i = 0; i < n; ++i)
            pts[i] = dvec3(std::round(0.6 / h) * h + h * double(i % 4), std::round(0.3 / h) * h + h * double(i / 4 % 4),
                           0.25 + h * double(i / 16));
        std::vector<double> out(n, 12345.0);
        e.bandDistances(pts.data(), n, band, out.data());
        for (std::size_t i = 0; i < n; ++i) {
            const double ref = e.signedDistance(pts[i]);
            if (std::abs(ref) < band) EXPECT_TRUE(sameDistance(out[i], ref)) << "n=" << n << " i=" << i;
            else EXPECT_TRUE(culledCorrectly(out[i], ref, band)) << "n=" << n << " i=" << i;
        }
    }
    e.bandDistances(nullptr, 0, band, nullptr); // nothing to do, nothing touched
}

namespace {

/// The 8³ lattice block of Quadric::bandDistancesBlock() at corner index o, spacing h: the
/// world point of slot n, formed as the rasterizer forms voxel centres.
dvec3 blockPoint(const glm::ivec3& o, double h, int n)
{
    return dvec3(double(o.x + (n >> 6)) * h, double(o.y + ((n >> 3) & 7)) * h, double(o.z + (n & 7)) * h);
}

/// Corners of blocks around the surface of q at spacing h: blocks that straddle it, and blocks
/// a few voxels to either side of it (whole rows culled, partly culled, none).
std::vector<glm::ivec3> blockCorners(const Quadric& q, double h, Rng& r)
{
    std::vector<glm::ivec3> corners;
    for (int i = 0; i < 40; ++i) {
        const dvec3 p(r.uni(-1.2, 1.2), r.uni(-1.2, 1.2), r.uni(-1.2, 1.2));
        const Quadric::ClosestPoint cp = q.closestPoint(p);
        const dvec3 n = q.normal(cp.point);
        for (double off : {0.0, 6.0, -9.0}) {
            const dvec3 c = cp.point + off * h * n;
            corners.push_back(glm::ivec3(int(std::floor(c.x / h)) - 4, int(std::floor(c.y / h)) - 4,
                                         int(std::floor(c.z / h)) - 4));
        }
    }
    corners.push_back(glm::ivec3(-4, -4, -4)); // around the origin: centre, apex, vertex, saddle
    return corners;
}

} // namespace

TEST(QuadricBatch, BlockMatchesSignedDistanceWithoutBand)
{
    const double inf = std::numeric_limits<double>::infinity();
    int failures = 0;
    std::size_t checked = 0;
    for (const Named& pr : presets()) {
        for (int kind = 0; kind < 4; kind += 3) {
            Rng r(4000 + kind + 13 * pr.name.size());
            const Quadric q = kind == 0 ? pr.q : pr.q.transformed(randomAffine(kind, r));
            for (double h : {1.0 / 512, 1.0 / 40}) {
                for (const glm::ivec3& o : blockCorners(q, h, r)) {
                    double out[512];
                    q.bandDistancesBlock(o, h, inf, out);
                    for (int n = 0; n < 512; ++n, ++checked) {
                        const dvec3 p = blockPoint(o, h, n);
                        const double ref = q.signedDistance(p);
                        if (!sameDistance(out[n], ref) && ++failures <= 10)
                            ADD_FAILURE() << pr.name << " kind " << kind << " h " << h << " slot " << n << " p=("
                                          << p.x << ", " << p.y << ", " << p.z << ") block " << out[n] << " scalar "
                                          << ref;
                    }
                }
            }
        }
    }
    EXPECT_EQ(failures, 0);
    EXPECT_GT(checked, 1000000u);
}

TEST(QuadricBatch, BlockCullsOnlyPointsOutsideTheBand)
{
    // Every slot is either signedDistance() or, only where |signedDistance| ≥ band, a value with
    // |v| ≥ band and f's sign; the blocks are placed so that whole rows, parts of rows and no
    // points are culled.
    int failures = 0;
    std::size_t culled = 0, exact = 0;
    for (const Named& pr : presets()) {
        for (int kind = 0; kind < 4; ++kind) {
            Rng r(9000 + kind + 7 * pr.name.size());
            const Quadric q = kind == 0 ? pr.q : pr.q.transformed(randomAffine(kind, r));
            for (double h : {1.0 / 512, 1.0 / 64}) {
                for (double bandVoxels : {1.0, 3.0, 4.5}) {
                    const double band = bandVoxels * h;
                    for (const glm::ivec3& o : blockCorners(q, h, r)) {
                        double out[512];
                        q.bandDistancesBlock(o, h, band, out);
                        for (int n = 0; n < 512; ++n) {
                            const dvec3 p = blockPoint(o, h, n);
                            const double ref = q.signedDistance(p);
                            bool ok;
                            if (sameDistance(out[n], ref)) {
                                ok = true;
                                ++exact;
                            } else {
                                ok = culledCorrectly(out[n], ref, band);
                                ++culled;
                            }
                            if (!ok && ++failures <= 10)
                                ADD_FAILURE() << pr.name << " kind " << kind << " h " << h << " band " << band
                                              << " slot " << n << " block " << out[n] << " scalar " << ref;
                        }
                    }
                }
            }
        }
    }
    EXPECT_EQ(failures, 0);
    EXPECT_GT(culled, 100000u);
    EXPECT_GT(exact, 100000u);
}

TEST(QuadricBatch, BlockFarFromTheOrigin)
{
    // Index coordinates near the rasterizer's limit (2^29 voxels): the margin for the rounding of
    // the points' coordinates in the row test must hold there too.
    const double h = 1.0 / 512;
    const dvec3 c(1e5, -2e5, 3e5); // world centre, about 2^27 voxels out
    const Quadric q = Quadric::ellipsoid(1.0, 0.7, 0.4).transformed(glm::translate(dmat4(1.0), c));
    Rng r(55);
    int failures = 0;
    for (const glm::ivec3& o : blockCorners(q, h, r)) {
        double out[512];
        q.bandDistancesBlock(o, h, 3 * h, out);
        for (int n = 0; n < 512; ++n) {
            const double ref = q.signedDistance(blockPoint(o, h, n));
            const bool ok = sameDistance(out[n], ref) || culledCorrectly(out[n], ref, 3 * h);
            if (!ok && ++failures <= 5) ADD_FAILURE() << "slot " << n << " block " << out[n] << " scalar " << ref;
        }
    }
    EXPECT_EQ(failures, 0);
}

TEST(QuadricBatch, ReportsItsInstructionSet)
{
    const std::string isa = Quadric::batchInstructionSet();
    EXPECT_TRUE(isa == "avx512" || isa == "avx2" || isa == "base") << isa;
    if (const char* env = std::getenv("LSKIT_SIMD")) {
        if (std::string(env) == "base") {
            EXPECT_EQ(isa, "base");
        }
        if (std::string(env) == "avx2") {
            EXPECT_NE(isa, "avx512");
        }
    }
}

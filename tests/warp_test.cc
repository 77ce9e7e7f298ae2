// SPDX-License-Identifier: Apache-2.0
// Warp nodes (twist, bend, taper, elongate; lskit/warp.h, docs/scene-format.md) against analytic
// answers: elongate of a sphere is a capsule or rounded box (exact, no redistancing), of a box a
// larger box; twist of a cylinder about its axis is the cylinder; taper of a cylinder is a cone
// frustum; twist and bend of a box are checked for |∇φ| = 1 and for the zero set against the
// analytic warped field. And the errors: located, exit 2, nothing written.
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/scene.h"
#include "lskit/warp_accuracy.h"

#include "test_util.h"

#include <openvdb/openvdb.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>

using lskit_test::contains;
using glm::dvec3;

namespace {

constexpr double kPi = 3.14159265358979323846;

lskit::Scene scene(const std::string& shape, double vs) { return lskit::parseScene(lskit_test::sceneText(shape, vs)); }

openvdb::FloatGrid::Ptr build(const std::string& shape, double vs) { return lskit::buildScene(scene(shape, vs)); }

dvec3 world(const openvdb::FloatGrid& g, const openvdb::Coord& c)
{
    const openvdb::Vec3d w = g.indexToWorld(c);
    return {w.x(), w.y(), w.z()};
}

/// Largest |grid − exact| over the active voxels, in voxels; counts inside and outside voxels.
double maxError(const openvdb::FloatGrid& g, const std::function<double(const dvec3&)>& exact, double vs,
                std::size_t& inside, std::size_t& outside)
{
    double worst = 0;
    inside = outside = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const double e = exact(world(g, it.getCoord()));
        worst = std::max(worst, std::abs(double(*it) - e) / vs);
        (e < 0 ? inside : outside) += 1;
    }
    return worst;
}

/// Expects every active voxel within `tolVoxels` of `exact`, with at least `minInside` voxels
/// inside and `minOutside` outside (so the check covers both sides of the surface).
void expectNearExact(const openvdb::FloatGrid& g, const std::function<double(const dvec3&)>& exact, double vs,
                     double tolVoxels, std::size_t minInside = 1000, std::size_t minOutside = 1000)
{
    std::size_t in = 0, out = 0;
    EXPECT_LT(maxError(g, exact, vs, in, out), tolVoxels);
    EXPECT_GT(in, minInside);
    EXPECT_GT(out, minOutside);
}

double boxDistance(const dvec3& p, const dvec3& half, double rounding = 0)
{
    const dvec3 q = glm::abs(p) - (half - rounding);
    return glm::length(glm::max(q, 0.0)) + std::min(std::max(q.x, std::max(q.y, q.z)), 0.0) - rounding;
}

/// Whether the band values are the distances to the zero set of the analytic warped field F,
/// within `tol` voxels, checked without a closest-point solver: for a voxel with value φ
/// (|φ| > tol voxels), F must keep the voxel's sign inside the ball of radius |φ| − tol (sampled on
/// 2 concentric spheres of 400 directions) and take the other sign somewhere on the sphere of
/// radius |φ| + tol (2,000 directions; only when `outer`). Returns the voxels that fail either, out of `checked`.
/// (A distance has |∇φ| = 1 and its zero set is F's; this checks both at once.)
struct DistanceCheck {
    std::size_t checked = 0, tooFar = 0, tooNear = 0;
};
std::vector<dvec3> sphereDirections(int n)
{
    std::vector<dvec3> d;
    const double golden = kPi * (3 - std::sqrt(5.0));
    for (int i = 0; i < n; ++i) {
        const double z = 1 - (i + 0.5) * 2.0 / n, r = std::sqrt(1 - z * z);
        d.emplace_back(r * std::cos(golden * i), r * std::sin(golden * i), z);
    }
    return d;
}
DistanceCheck checkDistances(const openvdb::FloatGrid& g, const std::function<double(const dvec3&)>& F, double vs,
                             double tol, bool outer = true)
{
    static const std::vector<dvec3> inner = sphereDirections(400), around = sphereDirections(2000);
    DistanceCheck out;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const double phi = *it;
        if (std::abs(phi) <= tol * vs) continue;
        const dvec3 p = world(g, it.getCoord());
        const bool in = phi < 0;
        ++out.checked;
        bool crossed = false;
        for (double f : {1.0, 0.5}) {
            const double r = f * (std::abs(phi) - tol * vs);
            for (const dvec3& d : inner)
                if ((F(p + r * d) < 0) != in) crossed = true;
        }
        if (crossed) ++out.tooFar;
        if (!outer) continue;
        bool reached = false;
        const double r = std::abs(phi) + tol * vs;
        for (const dvec3& d : around)
            if ((F(p + r * d) < 0) != in) { reached = true; break; }
        if (!reached) ++out.tooNear;
    }
    return out;
}

/// For voxels with |φ| < vs whose six neighbours are active and where φ is smooth at the stencil's
/// scale (every second difference below 0.05 voxel; next to an edge the central-difference
/// direction, and so the estimate, is off by more than the grid's error): the largest world
/// distance (voxels) from the grid's zero-set estimate p − φ∇φ/|∇φ| to the zero set of `field`
/// (first order: |F|/|∇F|, F's gradient by central differences of step vs/100).
struct ZeroSetCheck {
    double zeroSet = 0;
    std::size_t nearVoxels = 0;
};
ZeroSetCheck checkZeroSet(const openvdb::FloatGrid& g, const std::function<double(const dvec3&)>& field, double vs)
{
    ZeroSetCheck out;
    auto acc = g.getConstAccessor();
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const openvdb::Coord c = it.getCoord();
        const double phi = *it;
        if (!(std::abs(phi) < vs)) continue;
        dvec3 grad;
        bool all = true, smooth = true;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord lo = c, hi = c;
            lo[a] -= 1;
            hi[a] += 1;
            all = all && acc.isValueOn(lo) && acc.isValueOn(hi);
            const double vl = acc.getValue(lo), vh = acc.getValue(hi);
            grad[a] = (vh - vl) / (2 * vs);
            smooth = smooth && std::abs(vh + vl - 2 * phi) < 0.05 * vs;
        }
        if (!all || !smooth) continue;
        const dvec3 x = world(g, c) - phi * grad / glm::length(grad);
        const double h = vs / 100;
        dvec3 gf;
        for (int a = 0; a < 3; ++a) {
            dvec3 e(0.0);
            e[a] = h;
            gf[a] = (field(x + e) - field(x - e)) / (2 * h);
        }
        out.zeroSet = std::max(out.zeroSet, std::abs(field(x)) / glm::length(gf) / vs);
        ++out.nearVoxels;
    }
    return out;
}

/// The checks of a redistanced warp (twist, bend): its zero set within 0.01 voxel of `field`'s
/// (checkZeroSet, over more than 2,000 voxels), and its distances, as issue 16 asks: no value
/// overestimates by 0.01 voxel (next to the medial axis, where two sheets are nearly as near,
/// that needs redistance_search.h's second look from the neighbours' feet on the other sheet).
/// Underestimates are checked at 0.1 voxel and only printed: near edges and corners the cap of
/// the other sign on the sampled sphere can fall between the 2,000 directions.
void expectRedistancedWarp(const openvdb::FloatGrid& g, const std::function<double(const dvec3&)>& field, double vs)
{
    const ZeroSetCheck z = checkZeroSet(g, field, vs);
    EXPECT_GT(z.nearVoxels, 2000u);
    EXPECT_LT(z.zeroSet, 0.01);
    const DistanceCheck fine = checkDistances(g, field, vs, 0.01, false);
    EXPECT_GT(fine.checked, 5000u);
    EXPECT_EQ(fine.tooFar, 0u) << "of " << fine.checked;
    const DistanceCheck c = checkDistances(g, field, vs, 0.1);
    std::printf("[ info ] of %zu voxels: %zu overestimate by 0.01 voxel; no other sign found within 0.1 voxel "
                "beyond the value at %zu (sampled)\n",
                fine.checked, fine.tooFar, c.tooNear);
}

std::string errorOf(const std::string& shape)
{
    try {
        lskit::parseScene(lskit_test::sceneText(shape, 0.02), "w.json");
    } catch (const lskit::SceneError& e) {
        return e.what();
    }
    return "(no error)";
}

} // namespace

TEST(ElongateNode, SphereIsTheExactCapsule)
{
    const double vs = 0.02;
    // Placed by a rotation, a translation and a uniform scale: the capsule moves with it.
    const std::string shape = R"({"type": "elongate", "length": [0.4, 0, 0],
        "transform": {"rotate": [0, 0, 30], "translate": [0.1, -0.05, 0.02], "scale": 1.5},
        "child": {"type": "sphere", "radius": 0.2}})";
    const lskit::Scene s = scene(shape, vs);
    EXPECT_FALSE(s.shape.needsRedistance());
    const auto g = lskit::buildScene(s);
    const dvec3 a(0.1 - 1.5 * 0.2 * std::cos(kPi / 6), -0.05 - 1.5 * 0.2 * std::sin(kPi / 6), 0.02);
    const dvec3 b(0.1 + 1.5 * 0.2 * std::cos(kPi / 6), -0.05 + 1.5 * 0.2 * std::sin(kPi / 6), 0.02);
    auto capsule = [&](const dvec3& p) {
        const double t = std::clamp(glm::dot(p - a, b - a) / glm::dot(b - a, b - a), 0.0, 1.0);
        return glm::length(p - (a + t * (b - a))) - 0.3;
    };
    expectNearExact(*g, capsule, vs, 1e-3);
}

TEST(ElongateNode, SphereIsTheExactRoundedBox)
{
    const double vs = 0.02;
    const std::string shape =
        R"({"type": "elongate", "length": [0.4, 0.2, 0.3], "child": {"type": "sphere", "radius": 0.15}})";
    const lskit::Scene s = scene(shape, vs);
    EXPECT_FALSE(s.shape.needsRedistance());
    const auto g = lskit::buildScene(s);
    auto rbox = [](const dvec3& p) { return boxDistance(p, dvec3(0.35, 0.25, 0.3), 0.15); };
    expectNearExact(*g, rbox, vs, 1e-3);
    // The interior term: the core box's centre is 0.15 + 0.1 deep (the nearest face, along y).
    auto acc = g->getConstAccessor();
    EXPECT_NEAR(acc.getValue(openvdb::Coord(0, 0, 0)), -float(g->background()), 1e-6); // deeper than the band
}

TEST(ElongateNode, OffCentreBoxIsTheLargerBoxRedistanced)
{
    // A box whose x range [−0.12, 0.18] contains the cut plane: its parts move to [−0.27, −0.15]
    // and [0.15, 0.33], the gap filled: the box [−0.27, 0.33] × [−0.1, 0.1] × [−0.12, 0.12]. Not a
    // centred sphere, so the field is redistanced (the bound field is not the distance inside).
    const double vs = 0.02;
    const std::string shape = R"({"type": "elongate", "length": [0.3, 0, 0],
        "child": {"type": "box", "size": [0.3, 0.2, 0.24], "center": [0.03, 0, 0]}})";
    const lskit::Scene s = scene(shape, vs);
    EXPECT_TRUE(s.shape.needsRedistance());
    const auto g = lskit::buildScene(s);
    auto box = [](const dvec3& p) { return boxDistance(p - dvec3(0.03, 0, 0), dvec3(0.3, 0.1, 0.12)); };
    expectNearExact(*g, box, vs, 1e-3, 500);
}

TEST(TwistNode, CylinderAboutItsAxisIsItself)
{
    const double vs = 0.02;
    const auto g = build(R"({"type": "twist", "angle": 150, "child": {"type": "cylinder", "radius": 0.25, "height": 0.6}})", vs);
    const lskit::Cylinder cyl(0.25, 0.6);
    expectNearExact(*g, [&](const dvec3& p) { return cyl.distance(p); }, vs, 1e-2);
}

TEST(TwistNode, BoxIsADistanceToTheWarpedBox)
{
    // 90° over the box's height of 0.8.
    const double vs = 0.02;
    const auto g = build(R"({"type": "twist", "angle": 112.5, "child": {"type": "box", "size": [0.5, 0.3, 0.8]}})", vs);
    const double a = 112.5 * kPi / 180;
    auto field = [&](const dvec3& p) {
        const double t = -a * p.z, c = std::cos(t), s = std::sin(t);
        return boxDistance(dvec3(c * p.x - s * p.y, s * p.x + c * p.y, p.z), dvec3(0.25, 0.15, 0.4));
    };
    expectRedistancedWarp(*g, field, vs);
}

TEST(TwistNode, OffCentreBoxIsADistanceAndItsBandIsComplete)
{
    // An off-centre box (WarpFoot's closed-form box and twistBoxBound, whose culling bound uses the
    // box's distance from the z axis): the distances as for the centred box, and no voxel culled
    // that is within the band: at every inactive voxel the analytic field keeps the voxel's sign
    // over the ball of radius 0.999 band (sampled), so its distance is at least that.
    const double vs = 0.02, a = 90.0 * kPi / 180;
    const auto g = build(R"({"type": "twist", "angle": 90, "child": {"type": "box", "size": [0.3, 0.2, 0.6], "center": [0.12, -0.05, 0.1]}})", vs);
    auto field = [&](const dvec3& p) {
        const double t = -a * p.z, c = std::cos(t), s = std::sin(t);
        return boxDistance(dvec3(c * p.x - s * p.y, s * p.x + c * p.y, p.z) - dvec3(0.12, -0.05, 0.1), dvec3(0.15, 0.1, 0.3));
    };
    expectRedistancedWarp(*g, field, vs);
    const double band = g->background();
    static const std::vector<dvec3> dirs = sphereDirections(400);
    auto acc = g->getConstAccessor();
    std::size_t checked = 0, missing = 0;
    for (int i = -25; i <= 25; ++i)
        for (int j = -25; j <= 25; ++j)
            for (int k = -15; k <= 25; ++k) {
                const openvdb::Coord c(i, j, k);
                if (acc.isValueOn(c)) continue;
                const dvec3 p = world(*g, c);
                const double f = field(p);
                if (std::abs(f) > 2 * band) continue; // the box's distance is at most 1.5x the warped one here
                ++checked;
                bool crossed = false;
                for (double r : {0.999 * band, 0.5 * band})
                    for (const dvec3& d : dirs)
                        if ((field(p + r * d) < 0) != (f < 0)) crossed = true;
                if (crossed) ++missing;
            }
    EXPECT_GT(checked, 2000u);
    EXPECT_EQ(missing, 0u) << "of " << checked;
}

TEST(TaperNode, CylinderIsTheConeFrustum)
{
    // Radius 0.2 at z = 0, rate 1: 0.14 at z = −0.3, 0.26 at z = 0.3.
    const double vs = 0.02;
    const auto g = build(R"({"type": "taper", "rate": 1, "child": {"type": "cylinder", "radius": 0.2, "height": 0.6}})", vs);
    // The exact distance of the solid of revolution: the 2-D distance in (ρ, z) to the trapezoid.
    const glm::dvec2 poly[4] = {{0, -0.3}, {0.14, -0.3}, {0.26, 0.3}, {0, 0.3}};
    auto frustum = [&](const dvec3& p) {
        const glm::dvec2 q(std::hypot(p.x, p.y), p.z);
        double d = 1e300;
        bool inside = true;
        for (int i = 0; i < 4; ++i) {
            const glm::dvec2 a = poly[i], b = poly[(i + 1) % 4], e = b - a;
            const double t = std::clamp(glm::dot(q - a, e) / glm::dot(e, e), 0.0, 1.0);
            if (i != 3) d = std::min(d, glm::length(q - (a + t * e))); // edge 3 is the axis, not a surface
            if (e.x * (q.y - a.y) - e.y * (q.x - a.x) < 0) inside = false; // counter-clockwise
        }
        return inside ? -d : d;
    };
    // 0.01 voxel, as issue 16 asks (at 8 interior voxels near the bottom rim the bottom face and
    // the side are nearly as near: 0.04 and 0.0395 away; the search from the neighbours' feet on
    // the side finds the nearer).
    expectNearExact(*g, frustum, vs, 0.01);
}

TEST(BendNode, BoxIsADistanceToTheBentBox)
{
    // A bar along x bent about (0, R, 0) with R = 0.5: x ∈ [−0.6, 0.6] turns by ±69°.
    const double vs = 0.02, R = 0.5;
    const auto g = build(R"({"type": "bend", "radius": 0.5, "child": {"type": "box", "size": [1.2, 0.16, 0.3]}})", vs);
    auto field = [&](const dvec3& p) {
        const double dx = p.x, dy = R - p.y;
        const dvec3 c(R * std::atan2(dx, dy), R - std::hypot(dx, dy), p.z);
        return boxDistance(c, dvec3(0.6, 0.08, 0.15));
    };
    expectRedistancedWarp(*g, field, vs);
}

// The accuracy report's warped shapes (warp_accuracy.h) at 1/50: the mean curvature `lskit
// analyze` computes (Central2) on a twisted cylinder, a bent box and a twisted box, against the
// closed forms (the cylinder; the bent box's flat z faces H = 0 and cylindrical faces ∓1/(2ρ)) and
// against the twisted box built at 1/200. Tolerances: |H − H_ref| < 0.05/length, 2.5 % of the
// cylinder's H = 2: a redistancing error of e voxels at one voxel is a spike of about 3e/h = 150e
// here, so this fails for any such error above 3e-4 voxel, while Central2's own truncation on
// these radii (≥ 0.25) is below 4e-3 (measured: 3.6e-3, 3.2e-4, 4.8e-4). Distances: 1e-3 voxel
// against the closed forms and against the fine build alike (measured ≤ 2.5e-5: since the
// redistancing's second pass also searches from neighbours' feet on another sheet, no voxel keeps
// a local foot near the edges; before, 5.2e-2 there).
TEST(WarpAccuracy, CurvatureHasNoSpikesFromTheWarp)
{
    const double vs = 0.02;
    const std::vector<lskit::WarpAccuracy> rows = lskit::measureWarpAccuracy(vs);
    ASSERT_EQ(rows.size(), 3u);
    for (const lskit::WarpAccuracy& r : rows) {
        std::printf("[ info ] %s of %s vs %s: φ %zu voxels, max %.2e RMS %.2e voxel; H %zu voxels, max %.3g RMS %.3g "
                    "(|H_ref| ≤ %.3g) 1/length\n",
                    r.warp.c_str(), r.shape.c_str(), r.reference.c_str(), r.distanceVoxels, r.distanceMax, r.distanceRms,
                    r.curvatureVoxels, r.curvatureMax, r.curvatureRms, r.curvatureScale);
        EXPECT_GT(r.distanceVoxels, 5000u) << r.warp;
        EXPECT_GT(r.curvatureVoxels, 1000u) << r.warp;
        EXPECT_LT(r.distanceMax, 1e-3) << r.warp;
        EXPECT_LT(r.curvatureMax, 0.05) << r.warp;
    }
    EXPECT_THROW(lskit::measureWarpAccuracy(0), lskit::InputError);
    EXPECT_THROW(lskit::measureWarpAccuracy(0.06), lskit::InputError);
}

TEST(WarpNodes, ErrorsAreLocated)
{
    const std::string box = R"({"type": "box", "size": [0.4, 0.2, 0.2]})";
    std::string e = errorOf(R"({"type": "twist", "angle": 10})");
    EXPECT_TRUE(contains(e, "/shape: missing required key \"child\"")) << e;
    e = errorOf(R"({"type": "elongate", "length": [1, 1, 1]})");
    EXPECT_TRUE(contains(e, "/shape: missing required key \"child\"")) << e;
    e = errorOf(R"({"type": "twist", "angle": "x", "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "/shape/angle: must be a number, got a string")) << e;
    // JSON has no infinities: an overflowing number is a located syntax error.
    e = errorOf(R"({"type": "taper", "rate": 1e999, "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "w.json:1:73: number overflow parsing '1e999'")) << e;
    e = errorOf(R"({"type": "bend", "radius": 0, "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "/shape/radius: must be > 0, got 0")) << e;
    e = errorOf(R"({"type": "bend", "radius": 0.05, "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "w.json:1:")) << e;
    EXPECT_TRUE(contains(e, "/shape: bend: the child's x extent [-0.2, 0.2] bends by up to 229.183 degrees")) << e;
    e = errorOf(R"({"type": "bend", "radius": 0.08, "child": {"type": "sphere", "radius": 0.1}})");
    EXPECT_TRUE(contains(e, "/shape: bend: the child reaches y = 0.1, at or beyond the centre line")) << e;
    e = errorOf(R"({"type": "taper", "rate": -12, "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "/shape: taper: 1 + rate·z = -0.2 at z = 0.1")) << e;
    e = errorOf(R"({"type": "taper", "rate": 10, "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "/shape: taper: 1 + rate·z = 0 at z = -0.1")) << e;
    e = errorOf(R"({"type": "elongate", "length": [1, -1, 1], "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "/shape/length/1: must be >= 0, got -1")) << e;
    e = errorOf(R"({"type": "elongate", "length": [1, 1], "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "/shape/length: must be an array of 3 numbers >= 0, got an array of 2")) << e;
    e = errorOf(R"({"type": "twist", "angle": 10, "child": {"type": "halfspace", "normal": [0, 0, 1]}})");
    EXPECT_TRUE(contains(e, "/shape: twist: the child is unbounded")) << e;
    e = errorOf(R"({"type": "twist", "angle": 10, "radius": 1, "child": )" + box + "}");
    EXPECT_TRUE(contains(e, "unknown key \"radius\"")) << e;
}

TEST(WarpNodes, CliBadWarpExitsTwoAndWritesNothing)
{
    lskit_test::TempDir dir;
    lskit_test::writeFile(dir / "scene.json",
                          lskit_test::sceneText(R"({"type": "taper", "rate": -20, "child": {"type": "sphere", "radius": 0.1}})", 0.02));
    const auto r = lskit_test::runCli({"build", (dir / "scene.json").string(), "-o", (dir / "out.vdb").string()});
    EXPECT_EQ(r.exitCode, 2) << lskit_test::describe(r);
    EXPECT_TRUE(contains(r.err, "/shape: taper: 1 + rate·z = -1 at z = 0.1")) << lskit_test::describe(r);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"scene.json"}));
}

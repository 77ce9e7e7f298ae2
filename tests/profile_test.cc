// SPDX-License-Identifier: Apache-2.0
// 2-D profiles (profile.h) and the extrude / revolve nodes: distances against analytic answers
// and a brute-force reference (the distance to a densely sampled boundary), the built level sets
// against the equivalent 3-D primitives to 1e-3 voxel, and the located errors.
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/primitives.h"
#include "lskit/profile.h"
#include "lskit/scene.h"

#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <sstream>

using lskit::Profile;
using lskit_test::contains;

namespace {

constexpr double kPiP = 3.14159265358979323846;

std::string profileScene(const std::string& shape, double vs = 0.01)
{
    std::ostringstream o;
    o.precision(17);
    o << R"({"lskit": 1, "voxel_size": )" << vs << R"(, "shape": )" << shape << "}";
    return o.str();
}

/// Distance from p to a closed curve given by `at(t)`, t in [0, 1), sampled at n points (n is a
/// multiple of 6 and of 4, so the sample hits every vertex of the test polygons).
double sampledDistance(const std::function<glm::dvec2(double)>& at, const glm::dvec2& p, int n = 60000)
{
    double best = std::numeric_limits<double>::infinity();
    glm::dvec2 prev = at(0);
    for (int i = 1; i <= n; ++i) {
        const glm::dvec2 q = at(double(i % n) / n);
        // Distance to the chord prev–q (exact for straight edges, within (s/2)²/(2R) for curves).
        const glm::dvec2 e = q - prev, w = p - prev;
        const double t = std::clamp(glm::dot(w, e) / std::max(glm::dot(e, e), 1e-300), 0.0, 1.0);
        best = std::min(best, glm::length(w - t * e));
        prev = q;
    }
    return best;
}

/// |profile.distance(p)| against the sampled boundary at a grid of points, sign against `inside`.
void expectMatchesBoundary(const Profile& pr, const std::function<glm::dvec2(double)>& at,
                           const std::function<bool(const glm::dvec2&)>& inside, double lo, double hi, double tol)
{
    for (int i = 0; i < 7; ++i)
        for (int j = 0; j < 7; ++j) {
            const glm::dvec2 p(lo + (hi - lo) * (i + 0.37) / 7, lo + (hi - lo) * (j + 0.61) / 7);
            const double ref = sampledDistance(at, p);
            const double d = pr.distance(p);
            ASSERT_NEAR(std::abs(d), ref, tol) << p.x << "," << p.y;
            if (ref > tol) {
                ASSERT_EQ(d < 0, inside(p)) << p.x << "," << p.y;
            }
        }
}

/// Max |grid value − reference| over the active voxels, in voxels.
double maxErrorVoxels(const openvdb::FloatGrid& g, const std::function<double(const glm::dvec3&)>& ref)
{
    const double vs = g.voxelSize()[0];
    double worst = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const openvdb::Vec3d w = g.indexToWorld(it.getCoord());
        worst = std::max(worst, std::abs(double(*it) - ref(glm::dvec3(w.x(), w.y(), w.z()))) / vs);
    }
    return worst;
}

openvdb::FloatGrid::Ptr build(const std::string& shape, double vs = 0.01)
{
    return lskit::buildScene(lskit::parseScene(profileScene(shape, vs)));
}

std::string errorOf(const std::string& shape)
{
    try {
        lskit::parseScene(profileScene(shape), "p.json");
    } catch (const lskit::SceneError& e) {
        return e.what();
    }
    return "(no error)";
}

// A float stores a distance of ~0.05 world units to ~4e-9: 1e-3 voxel (1e-5 at 0.01) is well
// above rounding, so these tolerances test the formulas, not float storage.
constexpr double kVoxelTol = 1e-3;

} // namespace

TEST(Profile, LeavesMatchTheirSampledBoundaries)
{
    const double tol = 1e-7;
    expectMatchesBoundary(
        Profile::circle(0.4, {0.1, -0.05}),
        [](double t) { return glm::dvec2(0.1, -0.05) + 0.4 * glm::dvec2(std::cos(2 * kPiP * t), std::sin(2 * kPiP * t)); },
        [](const glm::dvec2& p) { return glm::length(p - glm::dvec2(0.1, -0.05)) < 0.4; }, -0.7, 0.7, 2e-6);
    // An ellipse: the exact distance, not the algebraic one (that would be off by far more).
    const double a = 0.5, b = 0.2;
    expectMatchesBoundary(
        Profile::ellipse({a, b}),
        [&](double t) { return glm::dvec2(a * std::cos(2 * kPiP * t), b * std::sin(2 * kPiP * t)); },
        [&](const glm::dvec2& p) { return p.x * p.x / (a * a) + p.y * p.y / (b * b) < 1; }, -0.7, 0.7, 2e-6);
    // A concave polygon (an L), both windings.
    std::vector<glm::dvec2> l = {{-0.3, -0.3}, {0.4, -0.3}, {0.4, 0.0}, {0.0, 0.0}, {0.0, 0.4}, {-0.3, 0.4}};
    auto inL = [](const glm::dvec2& p) {
        return (p.x > -0.3 && p.x < 0.4 && p.y > -0.3 && p.y < 0.0) || (p.x > -0.3 && p.x < 0.0 && p.y > -0.3 && p.y < 0.4);
    };
    auto onL = [l](double t) {
        const double s = t * 6;
        const int i = int(s);
        return l[std::size_t(i)] + (s - i) * (l[std::size_t((i + 1) % 6)] - l[std::size_t(i)]);
    };
    expectMatchesBoundary(Profile::polygon(l), onL, inL, -0.6, 0.6, tol);
    std::vector<glm::dvec2> r(l.rbegin(), l.rend());
    expectMatchesBoundary(Profile::polygon(r), onL, inL, -0.6, 0.6, tol);
    // A rounded rectangle: straight sides and quarter circles of radius 0.05.
    expectMatchesBoundary(
        Profile::rectangle({0.6, 0.3}, {0, 0}, 0.05),
        [](double t) {
            // Perimeter walked as 4 straight parts and 4 arcs.
            const double w = 0.25, h = 0.1, rr = 0.05, L[8] = {2 * h, kPiP * rr / 2, 2 * w, kPiP * rr / 2, 2 * h, kPiP * rr / 2, 2 * w, kPiP * rr / 2};
            double total = 0;
            for (double x : L) total += x;
            double s = t * total;
            const glm::dvec2 c[4] = {{w, h}, {-w, h}, {-w, -h}, {w, -h}};
            for (int k = 0; k < 4; ++k) {
                const double a0 = k * kPiP / 2;
                if (s < L[2 * k]) {
                    const glm::dvec2 dir(-std::sin(a0), std::cos(a0));
                    const glm::dvec2 start = c[(k + 3) % 4] + rr * glm::dvec2(std::cos(a0), std::sin(a0));
                    return start + s * dir;
                }
                s -= L[2 * k];
                if (s < L[2 * k + 1]) {
                    const double ang = a0 + s / rr;
                    return c[k] + rr * glm::dvec2(std::cos(ang), std::sin(ang));
                }
                s -= L[2 * k + 1];
            }
            return c[3] + rr * glm::dvec2(1, 0);
        },
        [](const glm::dvec2& p) { return std::abs(p.x) < 0.3 && std::abs(p.y) < 0.15 && Profile::rectangle({0.6, 0.3}, {0, 0}, 0.05).distance(p) < 0; },
        -0.5, 0.5, 2e-6);
}

TEST(Profile, PlacementIsASimilarity)
{
    // rotate 30°, scale 2, translate: the distance of the placed square is the distance of the
    // rotated, scaled square computed by hand.
    const Profile sq = Profile::rectangle({0.2, 0.1}).placed({{0.3, -0.1}, 30, 2});
    const double c = std::cos(kPiP / 6), s = std::sin(kPiP / 6);
    for (const glm::dvec2 p : {glm::dvec2(0.5, 0.2), glm::dvec2(0.3, -0.1), glm::dvec2(-0.2, 0.4), glm::dvec2(0.41, -0.03)}) {
        const glm::dvec2 q = (p - glm::dvec2(0.3, -0.1)) / 2.0;
        const glm::dvec2 local(c * q.x + s * q.y, -s * q.x + c * q.y);
        EXPECT_NEAR(sq.distance(p), 2 * Profile::rectangle({0.2, 0.1}).distance(local), 1e-14);
    }
    const lskit::Bounds2 b = sq.bounds();
    EXPECT_LE(b.min.x, 0.3 - 2 * (0.1 * c + 0.05 * s) + 1e-12);
    EXPECT_GE(b.max.x, 0.3 + 2 * (0.1 * c + 0.05 * s) - 1e-12);
}

TEST(Profile, SharpCsgIsExactOutsideTheUnionAndBlendsNeedRedistancing)
{
    const Profile a = Profile::circle(0.3, {-0.2, 0}), b = Profile::circle(0.3, {0.2, 0});
    const Profile u = Profile::combined(Profile::Kind::Union, {a, b});
    EXPECT_TRUE(u.exact());
    EXPECT_NEAR(u.distance({0, 0.5}), std::hypot(0.2, 0.5) - 0.3, 1e-15);
    EXPECT_NEAR(u.distance({0.9, 0}), 0.4, 1e-15);
    const Profile d = Profile::combined(Profile::Kind::Difference, {a, b});
    EXPECT_NEAR(d.distance({-0.45, 0}), -0.05, 1e-15);
    EXPECT_FALSE(Profile::combined(Profile::Kind::Union, {a, b}, 0.05).exact());
    const lskit::Scene s = lskit::parseScene(profileScene(
        R"({"type": "extrude", "height": 0.2, "profile": {"type": "union", "blend": 0.05, "children": [{"type": "circle", "radius": 0.3}, {"type": "rectangle", "size": [0.8, 0.1]}]}})"));
    EXPECT_TRUE(s.shape.needsRedistance());
}

TEST(ExtrudeNode, MatchesTheBoxAndTheCylinderToAThousandthOfAVoxel)
{
    const lskit::Cylinder cyl(0.2, 0.3);
    EXPECT_LT(maxErrorVoxels(*build(R"({"type": "extrude", "height": 0.3, "profile": {"type": "circle", "radius": 0.2}})"),
                             [&](const glm::dvec3& p) { return cyl.distance(p); }),
              kVoxelTol);
    // A rectangle with a 2-D transform, extruded and placed: a box with the same 3-D transform.
    const lskit::Box box({0.3, 0.14, 0.2});
    const lskit::Affine m = lskit::Affine::fromTRS({0.02, 0.01, 0}, {0, 0, 30}, glm::dvec3(1.5));
    const lskit::Affine tilt = lskit::Affine::fromTRS({0, 0, 0}, {20, 0, 0}, glm::dvec3(1.0));
    const auto g = build(
        R"({"type": "extrude", "height": 0.2, "transform": {"rotate": [20, 0, 0]}, "profile": {"type": "rectangle", "size": [0.3, 0.14], "transform": {"translate": [0.02, 0.01], "rotate": 30, "scale": 1.5}}})");
    // The 2-D placement scales the profile but not the height: compare against the equivalent
    // box in the profile's own frame (height 0.2 / 1.5 before the uniform scale).
    const lskit::Box scaled({0.3, 0.14, 0.2 / 1.5});
    EXPECT_LT(maxErrorVoxels(*g,
                             [&](const glm::dvec3& p) {
                                 const glm::dvec3 q = tilt.applyInverse(p);
                                 const glm::dvec3 r = m.applyInverse(q);
                                 return 1.5 * scaled.distance(r);
                             }),
              kVoxelTol);
    // A square polygon in both windings is the box.
    for (const std::string pts : {"[[-0.15,-0.07],[0.15,-0.07],[0.15,0.07],[-0.15,0.07]]", "[[-0.15,0.07],[0.15,0.07],[0.15,-0.07],[-0.15,-0.07]]"})
        EXPECT_LT(maxErrorVoxels(*build(R"({"type": "extrude", "height": 0.2, "profile": {"type": "polygon", "points": )" + pts + "}}"),
                                 [&](const glm::dvec3& p) { return box.distance(p); }),
                  kVoxelTol);
    (void)box;
}

TEST(RevolveNode, MatchesTheTorusAndTheSphereToAThousandthOfAVoxel)
{
    const lskit::Torus torus(0.3, 0.1);
    EXPECT_LT(maxErrorVoxels(*build(R"({"type": "revolve", "offset": 0.3, "profile": {"type": "circle", "radius": 0.1}})"),
                             [&](const glm::dvec3& p) { return torus.distance(p); }),
              kVoxelTol);
    // The same torus with the offset in the profile instead.
    EXPECT_LT(maxErrorVoxels(*build(R"({"type": "revolve", "profile": {"type": "circle", "radius": 0.1, "center": [0.3, 0]}})"),
                             [&](const glm::dvec3& p) { return torus.distance(p); }),
              kVoxelTol);
    // A disc across the axis revolves (with its mirror image) to a sphere: the crossing path.
    const lskit::Sphere sphere(0.25, {0, 0, 0.05});
    const lskit::Scene s = lskit::parseScene(profileScene(
        R"({"type": "revolve", "profile": {"type": "circle", "radius": 0.25, "center": [0, 0.05]}})"));
    EXPECT_TRUE(s.shape.needsRedistance());
    EXPECT_LT(maxErrorVoxels(*lskit::buildScene(s), [&](const glm::dvec3& p) { return sphere.distance(p); }), kVoxelTol);
}

TEST(ProfileNodes, ErrorsAreLocated)
{
    std::string e = errorOf(R"({"type": "extrude", "height": 0.2, "profile": {"type": "polygon", "points": [[0,0],[1,0]]}})");
    EXPECT_TRUE(contains(e, "p.json:1:109: /shape/profile/points: a polygon needs at least 3 points, got 2")) << e;
    e = errorOf(R"({"type": "extrude", "height": 0.2, "profile": {"type": "polygon", "points": [[0,0],[1,1],[1,0],[0,1]]}})");
    EXPECT_TRUE(contains(e, "/shape/profile/points: the polygon intersects itself: edge 0 (points 0–1) meets edge 2")) << e;
    e = errorOf(R"({"type": "extrude", "height": 0, "profile": {"type": "circle", "radius": 1}})");
    EXPECT_TRUE(contains(e, "/shape/height: must be > 0, got 0")) << e;
    e = errorOf(R"({"type": "extrude", "height": 1, "profile": {"type": "circel", "radius": 1}})");
    EXPECT_TRUE(contains(e, "/shape/profile/type: unknown profile type \"circel\" (did you mean \"circle\"?)")) << e;
    e = errorOf(R"({"type": "extrude", "height": 1, "profile": {"type": "circle", "radius": -1}})");
    EXPECT_TRUE(contains(e, "/shape/profile/radius: must be > 0, got -1")) << e;
    e = errorOf(R"({"type": "extrude", "height": 1, "profile": {"type": "ellipse", "radii": [1, 0]}})");
    EXPECT_TRUE(contains(e, "/shape/profile/radii/1: must be > 0, got 0")) << e;
    e = errorOf(R"({"type": "extrude", "height": 1, "profile": {"type": "rectangle", "size": [1, 2], "rounding": 0.6}})");
    EXPECT_TRUE(contains(e, "/shape/profile/rounding: must be between 0 and half the smaller size (0.5), got 0.6")) << e;
    e = errorOf(R"({"type": "extrude", "height": 1, "profile": {"type": "union", "children": [{"type": "circle", "radius": 1}]}})");
    EXPECT_TRUE(contains(e, "/shape/profile/children: union needs at least 2 children, got 1")) << e;
    e = errorOf(R"({"type": "extrude", "height": 1, "profile": {"type": "circle", "radius": 1, "transform": {"scale": [1, 2]}}})");
    EXPECT_TRUE(contains(e, "/shape/profile/transform/scale: must be a number > 0 (profiles take a uniform scale)")) << e;
    e = errorOf(R"({"type": "revolve", "radius": 1, "profile": {"type": "circle", "radius": 1}})");
    EXPECT_TRUE(contains(e, "/shape/radius: unknown key \"radius\"")) << e;
    e = errorOf(R"({"type": "revolve", "profile": {"type": "rectangle", "size": [1, 1], "center": [0.5, 0]}})");
    EXPECT_TRUE(contains(e, "/shape/profile: revolve: the profile's edge lies on the revolution axis")) << e;
    e = errorOf(R"({"type": "revolve", "offset": -2, "profile": {"type": "circle", "radius": 1}})");
    EXPECT_TRUE(contains(e, "/shape/profile: revolve: the profile lies wholly across the axis")) << e;
    // Several errors of one profile tree are all reported.
    try {
        lskit::parseScene(profileScene(
            R"({"type": "extrude", "height": 1, "profile": {"type": "union", "children": [{"type": "circle", "radius": 0}, {"type": "ellipse", "radii": [-1, 1]}]}})"));
        ADD_FAILURE() << "no error";
    } catch (const lskit::SceneError& err) {
        EXPECT_EQ(err.total(), 2u) << err.what();
    }
}

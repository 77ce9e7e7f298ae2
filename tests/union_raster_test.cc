// SPDX-License-Identifier: Apache-2.0
// The one-pass union (union_raster.h) against the composite it replaces: every leaf rasterized
// alone and combined with csgUnion, then pruned. Compared exactly: tree structure, every leaf's
// values and active mask bit for bit, every tile's value (its sign), on random scenes.
#include "lskit/build.h"
#include "lskit/csg.h"
#include "lskit/error.h"
#include "lskit/rasterize.h"
#include "lskit/scene.h"
#include "lskit/union_raster.h"

#include "grid_compare.h"
#include "test_random.h"

#include <gtest/gtest.h>
#include <openvdb/tools/Prune.h>

#include <cstring>
#include <sstream>
#include <string>
#include <vector>

using lskit::Affine;
using lskit::PlacedPrimitive;
using lskit::RasterSettings;
using lskit::Shape;
using lskit_test::Rng;

namespace {

using lskit_test::compareExactly;

Shape leafShape(const PlacedPrimitive& p)
{
    Shape s;
    s.node = p;
    return s;
}

/// A union node over `kids`; with `wrap`, every leaf is put under a union of its own, which makes
/// the build compose it as its own grid (the composite path, as before the one-pass union).
Shape unionOf(const std::vector<Shape>& kids, bool wrap, double blend = 0)
{
    Shape u;
    u.node = lskit::CsgOp::Union;
    u.blend = blend;
    for (const Shape& k : kids) {
        if (wrap && k.isLeaf()) {
            Shape w;
            w.node = lskit::CsgOp::Union;
            w.children.push_back(k);
            u.children.push_back(w);
        } else {
            u.children.push_back(k);
        }
    }
    return u;
}


enum class Mix { Spheres, Boxes, Quadrics, Mixed };

/// Random leaves in the cube [−1, 1]³, overlapping.
std::vector<Shape> randomLeaves(Rng& r, Mix mix, int n)
{
    std::vector<Shape> out;
    for (int i = 0; i < n; ++i) {
        const int kind = mix == Mix::Spheres ? 0 : mix == Mix::Boxes ? 1 : mix == Mix::Quadrics ? 2 : int(r.uni() * 5);
        const glm::dvec3 c = r.box(0.8);
        const glm::dvec3 rot(r.uni(0, 360), r.uni(0, 360), r.uni(0, 360));
        const double s = r.uni(0.5, 1.5);
        switch (kind) {
        case 0:
            out.push_back(leafShape({lskit::Sphere(r.uni(0.05, 0.4), c), Affine()}));
            break;
        case 1: {
            const glm::dvec3 size(r.uni(0.1, 0.6), r.uni(0.1, 0.6), r.uni(0.1, 0.6));
            out.push_back(leafShape({lskit::Box(size, glm::dvec3(0.0), 0.2 * std::min({size.x, size.y, size.z}) * r.uni()),
                                     Affine::fromTRS(c, rot, glm::dvec3(s))}));
            break;
        }
        case 2: {
            lskit::Quadric q = lskit::Quadric::ellipsoid(r.uni(0.1, 0.4), r.uni(0.1, 0.4), r.uni(0.1, 0.4));
            q = q.transformed(Affine::fromTRS(c, rot, glm::dvec3(1.0)).matrix());
            out.push_back(leafShape({q, Affine()}));
            break;
        }
        case 3:
            out.push_back(leafShape({lskit::Torus(r.uni(0.2, 0.3), r.uni(0.05, 0.1)), Affine::fromTRS(c, rot, glm::dvec3(s))}));
            break;
        default:
            out.push_back(leafShape({lskit::Capsule(glm::dvec3(0.0), r.box(0.3), r.uni(0.03, 0.15)), Affine::fromTRS(c, rot, glm::dvec3(1.0))}));
            break;
        }
    }
    return out;
}

RasterSettings settings(double vs, double hw)
{
    RasterSettings s;
    s.voxelSize = vs;
    s.halfWidth = hw;
    return s;
}

} // namespace

TEST(UnionRaster, UsesOnePassForLeaves)
{
    // The build of a union of leaves does no grid composite: interrupting on the first CSG
    // progress report would throw (the composite path reports "CSG" steps).
    Rng r(7);
    const Shape u = unionOf(randomLeaves(r, Mix::Spheres, 20), false);
    RasterSettings s = settings(0.02, 3);
    bool sawCsg = false;
    s.progress = [&](double, const char* step) { sawCsg = sawCsg || std::string(step) == "CSG"; };
    lskit::buildLevelSet(u, s);
    EXPECT_FALSE(sawCsg);
    const Shape w = unionOf(randomLeaves(r, Mix::Spheres, 20), true);
    lskit::buildLevelSet(w, s);
    EXPECT_TRUE(sawCsg); // the check can fail: the wrapped form composes grids
}

struct RandomCase {
    Mix mix;
    int count;
    double voxel, halfWidth;
    std::uint64_t seed;
};

/// A readable ctest name (issue 12 item 13): "mixed x80, voxel 0.01, band 3, seed 5".
void PrintTo(const RandomCase& c, std::ostream* os)
{
    const char* mix = c.mix == Mix::Spheres ? "spheres" : c.mix == Mix::Boxes ? "boxes" : c.mix == Mix::Quadrics ? "quadrics" : "mixed";
    *os << mix << " x" << c.count << ", voxel " << c.voxel << ", band " << c.halfWidth << ", seed " << c.seed;
}

class UnionRandom : public ::testing::TestWithParam<RandomCase> {};

TEST_P(UnionRandom, BitIdenticalToComposite)
{
    const RandomCase c = GetParam();
    Rng r(c.seed);
    const std::vector<Shape> kids = randomLeaves(r, c.mix, c.count);
    const RasterSettings s = settings(c.voxel, c.halfWidth);
    const auto fast = lskit::buildLevelSet(unionOf(kids, false), s);
    const auto ref = lskit::buildLevelSet(unionOf(kids, true), s);
    ASSERT_GT(ref->activeVoxelCount(), 1000u);
    EXPECT_EQ(compareExactly(*fast, *ref), "");
    EXPECT_EQ(compareExactly(*ref, *fast), "");
}

INSTANTIATE_TEST_SUITE_P(Scenes, UnionRandom,
    ::testing::Values(RandomCase{Mix::Spheres, 60, 0.01, 3, 1}, RandomCase{Mix::Spheres, 200, 0.015, 2, 2},
                      RandomCase{Mix::Boxes, 40, 0.01, 3, 3}, RandomCase{Mix::Quadrics, 25, 0.015, 3, 4},
                      RandomCase{Mix::Mixed, 80, 0.01, 3, 5}, RandomCase{Mix::Mixed, 30, 0.007, 1.5, 6},
                      // Voxel sizes that are powers of two: the background is the band, and the
                      // spheres (6–51 voxels in radius, not particles) take sphereLeafBlocks().
                      RandomCase{Mix::Spheres, 60, 1.0 / 128, 3, 7}, RandomCase{Mix::Spheres, 120, 1.0 / 64, 1.5, 8},
                      RandomCase{Mix::Mixed, 60, 1.0 / 128, 2, 9}));

TEST(UnionRaster, MixedWithSubtreesStillComposes)
{
    // A union of leaves, a smooth-union subtree, an intersection and a difference: the leaves go
    // in one pass, the subtrees compose as grids, and the result equals the all-composite build.
    Rng r(11);
    std::vector<Shape> kids = randomLeaves(r, Mix::Mixed, 30);
    kids.push_back(unionOf(randomLeaves(r, Mix::Spheres, 3), false, 0.1));
    Shape inter;
    inter.node = lskit::CsgOp::Intersection;
    inter.children = randomLeaves(r, Mix::Spheres, 2);
    inter.children[0] = leafShape({lskit::Sphere(0.5, glm::dvec3(0.2)), Affine()});
    inter.children[1] = leafShape({lskit::Box(glm::dvec3(0.6), glm::dvec3(0.4)), Affine()});
    kids.push_back(inter);
    const RasterSettings s = settings(0.012, 3);
    const auto fast = lskit::buildLevelSet(unionOf(kids, false), s);
    const auto ref = lskit::buildLevelSet(unionOf(kids, true), s);
    EXPECT_EQ(compareExactly(*fast, *ref), "");

    // The subtrahends of a difference are a union too.
    Shape diff;
    diff.node = lskit::CsgOp::Difference;
    diff.children.push_back(leafShape({lskit::Box(glm::dvec3(1.6)), Affine()}));
    Shape diffRef = diff;
    for (const Shape& k : randomLeaves(r, Mix::Mixed, 25)) {
        diff.children.push_back(k);
        diffRef.children.push_back(unionOf({k}, true));
    }
    EXPECT_EQ(compareExactly(*lskit::buildLevelSet(diff, s), *lskit::buildLevelSet(diffRef, s)), "");
}

TEST(UnionRaster, ClippedByIntersectionOrDomain)
{
    // Under an intersection the union's children are clipped to the intersection's bounds: the
    // clipped leaves compose as grids, the others go in one pass, and the result is the same.
    Rng r(12);
    const std::vector<Shape> kids = randomLeaves(r, Mix::Mixed, 40);
    const Shape box = leafShape({lskit::Box(glm::dvec3(0.9, 0.7, 1.1), glm::dvec3(0.1, -0.2, 0.05)), Affine()});
    Shape a, b;
    a.node = b.node = lskit::CsgOp::Intersection;
    a.children = {unionOf(kids, false), box};
    b.children = {unionOf(kids, true), box};
    const RasterSettings s = settings(0.01, 3);
    EXPECT_EQ(compareExactly(*lskit::buildLevelSet(a, s), *lskit::buildLevelSet(b, s)), "");

    // With a domain that clips some leaves the whole union composes as before (the wrapped form
    // is no reference there: its extra per-leaf pruning changes tile signs outside the domain,
    // where a clipped leaf's signs depend on how its own tree was cut). Inside the domain the
    // values and the active set agree.
    RasterSettings d = s;
    d.domain = lskit::Bounds{glm::dvec3(-0.5, -0.6, -0.4), glm::dvec3(0.55, 0.3, 0.7)};
    bool sawCsg = false;
    d.progress = [&](double, const char* step) { sawCsg = sawCsg || std::string(step) == "CSG"; };
    const auto clipped = lskit::buildLevelSet(unionOf(kids, false), d);
    EXPECT_TRUE(sawCsg);
    const auto wrapped = lskit::buildLevelSet(unionOf(kids, true), d);
    ASSERT_EQ(clipped->activeVoxelCount(), wrapped->activeVoxelCount());
    auto acc = wrapped->getConstAccessor();
    for (auto it = clipped->cbeginValueOn(); it; ++it) {
        ASSERT_TRUE(acc.isValueOn(it.getCoord())) << it.getCoord();
        ASSERT_EQ(*it, acc.getValue(it.getCoord())) << it.getCoord();
    }
}

/// A sphere set at voxel `vs` against the analytic answer: the active values are the exact min
/// of the sphere distances rounded once to float, the active set is {|φ| < background},
/// inactive values ±background with the sign of the min; a fifth of the voxels of the box of
/// ±70 voxels around the origin, which holds all of the spheres' bands.
static void expectMinOfSphereDistances(const std::vector<lskit::Sphere>& spheres, double vs)
{
    const lskit::SphereSet set(spheres);
    const RasterSettings s = settings(vs, 3);
    const PlacedPrimitive p{set, Affine()};
    const auto g = lskit::rasterizeUnion({&p}, s);
    const float bg = g->background();
    std::size_t checked = 0;
    const openvdb::CoordBBox box(openvdb::Coord(-70), openvdb::Coord(70));
    for (auto it = box.begin(); it; ++it) {
        const openvdb::Coord ijk = *it;
        if ((ijk.x() + 3 * ijk.y() + 7 * ijk.z()) % 5 != 0) continue; // a fifth of the voxels
        const glm::dvec3 w(ijk.x() * vs, ijk.y() * vs, ijk.z() * vs);
        double d = 1e300;
        for (const auto& sp : spheres) d = std::min(d, glm::length(w - sp.center) - sp.radius);
        const float v = g->tree().getValue(ijk);
        const bool on = g->tree().isValueOn(ijk);
        if (std::abs(float(d)) < bg) {
            ASSERT_TRUE(on) << ijk;
            ASSERT_EQ(v, float(d)) << ijk; // exactly: one rounding of the exact min
        } else {
            ASSERT_FALSE(on) << ijk;
            ASSERT_EQ(v, d < 0 ? -bg : bg) << ijk;
        }
        ++checked;
    }
    EXPECT_GT(checked, 500000u);
}

TEST(UnionRaster, MatchesMinOfSphereDistances)
{
    Rng r(21);
    std::vector<lskit::Sphere> spheres;
    for (int i = 0; i < 300; ++i) spheres.emplace_back(r.uni(0.02, 0.1), r.box(0.5));
    expectMinOfSphereDistances(spheres, 0.01);
}

TEST(UnionRaster, MatchesMinOfSphereDistancesWhereBandIsFloat)
{
    // At a voxel size that is a power of two the background is the band and the spheres, of
    // 2.5–22 voxels (not all particles), take sphereLeafBlocks(): deep blocks filled without a
    // square root, no octant culling. The same exact answer.
    Rng r(22);
    const double vs = 1.0 / 128;
    std::vector<lskit::Sphere> spheres;
    for (int i = 0; i < 150; ++i) spheres.emplace_back(r.uni(0.02, 0.17), r.box(0.3));
    ASSERT_EQ(double(lskit::bandBackground(vs, 3)), 3 * vs);
    expectMinOfSphereDistances(spheres, vs);
}

/// Particles: `n` spheres of radius 1.5–3 voxels, half of them packed in a ball of 12 voxels
/// around the origin (a corner of 8 internal nodes and of 8 root nodes), so that they overlap
/// densely, the others spread over ±60 voxels.
static std::vector<lskit::Sphere> randomParticles(Rng& r, int n, double vs)
{
    std::vector<lskit::Sphere> out;
    for (int i = 0; i < n; ++i) {
        glm::dvec3 c;
        do c = r.box(1.0);
        while (glm::length(c) > 1);
        out.emplace_back(r.uni(1.5, 3) * vs, c * (i % 2 ? 12 * vs : 60 * vs));
    }
    return out;
}

TEST(UnionRaster, ParticlesBitIdenticalToComposite)
{
    // Where the band is a float (a voxel size that is a power of two) a union of small spheres
    // takes the particle path (each sphere scattered once into the voxels within its reach, no
    // culling tests); elsewhere (voxel 0.0083) the general path. Both must give the composite's
    // grid exactly.
    const struct {
        double vs, hw;
        std::uint64_t seed;
    } cases[] = {{1.0 / 128, 3, 31}, {1.0 / 64, 2, 32}, {1.0 / 128, 1.5, 33}, {0.0083, 3, 34}};
    for (const auto& c : cases) {
        Rng r(c.seed);
        std::vector<Shape> kids;
        for (const lskit::Sphere& sp : randomParticles(r, 300, c.vs)) kids.push_back(leafShape({sp, Affine()}));
        const RasterSettings s = settings(c.vs, c.hw);
        const auto fast = lskit::buildLevelSet(unionOf(kids, false), s);
        const auto ref = lskit::buildLevelSet(unionOf(kids, true), s);
        ASSERT_GT(ref->activeVoxelCount(), 20000u) << c.vs;
        EXPECT_EQ(compareExactly(*fast, *ref), "") << "voxel " << c.vs << ", band " << c.hw;
        EXPECT_EQ(compareExactly(*ref, *fast), "") << "voxel " << c.vs << ", band " << c.hw;
    }
}

TEST(UnionRaster, ParticleSetMatchesMinOfSphereDistances)
{
    // A sphere set of particles on the particle path against the analytic answer (as
    // MatchesMinOfSphereDistances): every voxel of the box around them.
    Rng r(41);
    const double vs = 1.0 / 128;
    const std::vector<lskit::Sphere> spheres = randomParticles(r, 2000, vs);
    const lskit::SphereSet set(spheres);
    const PlacedPrimitive p{set, Affine()};
    const auto g = lskit::rasterizeUnion({&p}, settings(vs, 3));
    const float bg = g->background();
    ASSERT_EQ(double(bg), 3 * vs); // the particle path's condition
    // The reference, sphere by sphere on a dense box: min over the spheres of float(d), each
    // rounded once, on the voxels closer than the band plus a voxel along every axis (the
    // others are ≥ background).
    const int h = 68, n = 2 * h + 1;
    std::vector<float> ref(std::size_t(n) * n * n, bg);
    auto at = [&](int x, int y, int z) -> float& { return ref[(std::size_t(x + h) * n + (y + h)) * n + (z + h)]; };
    for (const auto& sp : spheres) {
        const double reach = sp.radius + 4 * vs;
        for (int x = int(std::floor((sp.center.x - reach) / vs)); x <= int(std::ceil((sp.center.x + reach) / vs)); ++x)
            for (int y = int(std::floor((sp.center.y - reach) / vs)); y <= int(std::ceil((sp.center.y + reach) / vs)); ++y)
                for (int z = int(std::floor((sp.center.z - reach) / vs)); z <= int(std::ceil((sp.center.z + reach) / vs)); ++z) {
                    const glm::dvec3 w(x * vs, y * vs, z * vs);
                    float& f = at(x, y, z);
                    f = std::min(f, float(glm::length(w - sp.center) - sp.radius));
                }
    }
    std::size_t active = 0;
    auto acc = g->getConstAccessor();
    for (auto it = openvdb::CoordBBox(openvdb::Coord(-h), openvdb::Coord(h)).begin(); it; ++it) {
        const openvdb::Coord ijk = *it;
        const float f = at(ijk.x(), ijk.y(), ijk.z());
        const float v = acc.getValue(ijk);
        if (std::abs(f) < bg) {
            ASSERT_TRUE(acc.isValueOn(ijk)) << ijk;
            ASSERT_EQ(v, f) << ijk; // exactly: one rounding of the exact distance
            ++active;
        } else {
            ASSERT_FALSE(acc.isValueOn(ijk)) << ijk;
            ASSERT_EQ(v, f < 0 ? -bg : bg) << ijk;
        }
    }
    EXPECT_EQ(active, g->activeVoxelCount()); // none outside the box
    EXPECT_GT(active, 100000u);
}

TEST(UnionRaster, RejectsMeshesAndUnboundedWithoutDomain)
{
    const PlacedPrimitive h{lskit::HalfSpace(glm::dvec3(0, 0, 1), 0), Affine()};
    const PlacedPrimitive sph{lskit::Sphere(0.3), Affine()};
    EXPECT_THROW(lskit::rasterizeUnion({&sph, &h}, settings(0.05, 3)), lskit::InputError);
    RasterSettings d = settings(0.05, 3);
    d.domain = lskit::Bounds{glm::dvec3(-1), glm::dvec3(1)};
    const auto g = lskit::rasterizeUnion({&sph, &h}, d);
    EXPECT_GT(g->activeVoxelCount(), 0u);
    EXPECT_FALSE(lskit::unclippedByDomain(h, d));
    EXPECT_TRUE(lskit::unclippedByDomain(sph, d));
}

TEST(UnionRaster, InterruptedThrows)
{
    Rng r(3);
    const Shape u = unionOf(randomLeaves(r, Mix::Spheres, 30), false);
    RasterSettings s = settings(0.01, 3);
    s.interrupted = [] { return true; };
    EXPECT_THROW(lskit::buildLevelSet(u, s), lskit::Interrupted);
}

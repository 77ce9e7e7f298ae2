// SPDX-License-Identifier: Apache-2.0
// Tests of the primitive shapes (lskit/primitives.h): exact signed distances checked against
// independent descriptions of each surface, bounds, and constructor validation.
//
// Every primitive is described here a second time, independently of primitives.h:
//   * a parametrization of its surface as a set of patches (u, v) ∈ [0, 1]² → point;
//   * an inside test written from the shape's definition.
// The checks below compare the library's distance() and bounds() against those descriptions:
//   1. surface points have |distance| ≈ 0;
//   2. the sign of distance() agrees with the inside test;
//   3. |distance()| equals the brute-force distance to the sampled-and-refined surface;
//   4. |∇distance| = 1 (central differences) away from kinks;
//   5. the surface lies inside bounds(), and touches every face of it.
// All random numbers come from std::mt19937_64 with fixed seeds.
#include "lskit/primitives.h"

#include "lskit/error.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace {

using glm::dvec3;
using lskit::Bounds;

constexpr double kPi = 3.14159265358979323846;
constexpr double kHalfPi = 0.5 * kPi;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------------
// Independent surface descriptions
// ---------------------------------------------------------------------------------------------

/// One smooth piece of a surface: (u, v) ∈ [0, 1]² → point. A periodic parameter wraps around
/// (its patch is closed in that direction), a non-periodic one is clamped to [0, 1].
struct Patch {
    std::function<dvec3(double, double)> at;
    bool periodicU = false, periodicV = false;
    int grid = 32;       // brute-force grid resolution (per parameter)
    double weight = 1;   // relative frequency as the start of near-surface random points
};

/// A primitive under test together with its independent description.
struct Case {
    std::string name;
    std::function<double(const dvec3&)> distance; // the library's distance()
    Bounds bounds;                                  // the library's bounds()
    bool bounded = true;
    std::vector<Patch> patches;                     // independent surface parametrization
    std::function<bool(const dvec3&)> inside;       // independent inside test (open set)
    dvec3 center{0.0};  // a point of the shape's middle, for "far" random points
    double size = 1;    // a characteristic length of the shape (half its largest extent)
    double scale = 1;   // size + |position|: the magnitude of the coordinates, for relative tolerances
    Bounds sampleBox;   // region of the uniform random points
    double nearRange = 1; // near-surface points start from (u, v) ∈ 0.5 ± nearRange/2
};

template<class P>
Case makeCase(std::string name, const P& prim)
{
    Case c;
    c.name = std::move(name);
    c.distance = [prim](const dvec3& p) { return prim.distance(p); };
    c.bounds = prim.bounds();
    c.bounded = c.bounds.isFinite();
    if (c.bounded) {
        c.center = 0.5 * (c.bounds.min + c.bounds.max);
        const dvec3 e = c.bounds.extent();
        c.size = 0.5 * std::max(e.x, std::max(e.y, e.z));
        c.scale = c.size + glm::length(c.center);
        c.sampleBox = c.bounds.expanded(c.size); // half an extent of margin on every side
    }
    return c;
}

/// Orthonormal e1, e2 perpendicular to the unit vector w (right-handed e1, e2, w).
void perpendicularFrame(const dvec3& w, dvec3& e1, dvec3& e2)
{
    const dvec3 helper = std::abs(w.x) < 0.9 ? dvec3(1, 0, 0) : dvec3(0, 1, 0);
    e1 = glm::normalize(glm::cross(helper, w));
    e2 = glm::cross(w, e1);
}

/// A sphere as the six faces of a cube projected onto it ("cube sphere"): no singular points.
std::vector<Patch> spherePatches(const dvec3& c, double r)
{
    std::vector<Patch> out;
    for (int axis = 0; axis < 3; ++axis)
        for (double s : {-1.0, 1.0})
            out.push_back({[c, r, axis, s](double u, double v) {
                dvec3 q;
                q[axis] = s;
                q[(axis + 1) % 3] = 2 * u - 1;
                q[(axis + 2) % 3] = 2 * v - 1;
                return c + r * (q / std::sqrt(glm::dot(q, q)));
            }});
    return out;
}

/// A box of half extents h around c with edges/corners rounded by r, as the union of 6 flat
/// face patches, 12 quarter-cylinder edges and 8 sphere-octant corners (the last two only when
/// r > 0: they are degenerate otherwise).
std::vector<Patch> boxPatches(const dvec3& c, const dvec3& h, double r)
{
    const dvec3 k = h - r; // half extents of the inner (sharp) box
    std::vector<Patch> out;
    for (int i = 0; i < 3; ++i) {
        const int j = (i + 1) % 3, l = (i + 2) % 3;
        for (double s : {-1.0, 1.0}) // face with normal s·e_i
            out.push_back({[=](double u, double v) {
                dvec3 p;
                p[i] = c[i] + s * h[i];
                p[j] = c[j] + (2 * u - 1) * k[j];
                p[l] = c[l] + (2 * v - 1) * k[l];
                return p;
            }});
    }
    if (r <= 0) return out;
    for (int i = 0; i < 3; ++i) { // edges parallel to e_i
        const int j = (i + 1) % 3, l = (i + 2) % 3;
        for (double sj : {-1.0, 1.0})
            for (double sl : {-1.0, 1.0})
                out.push_back({[=](double u, double v) {
                    const double a = u * kHalfPi;
                    dvec3 p;
                    p[i] = c[i] + (2 * v - 1) * k[i];
                    p[j] = c[j] + sj * (k[j] + r * std::cos(a));
                    p[l] = c[l] + sl * (k[l] + r * std::sin(a));
                    return p;
                },
                false, false, 16});
    }
    for (double sx : {-1.0, 1.0}) // corners
        for (double sy : {-1.0, 1.0})
            for (double sz : {-1.0, 1.0})
                out.push_back({[=](double u, double v) {
                    const double th = u * kHalfPi, ph = v * kHalfPi;
                    const dvec3 n(std::sin(ph) * std::cos(th), std::sin(ph) * std::sin(th), std::cos(ph));
                    return c + dvec3(sx, sy, sz) * (k + r * n);
                },
                false, false, 12});
    return out;
}

// ---------------------------------------------------------------------------------------------
// The cases: several parameter sets and positions per primitive
// ---------------------------------------------------------------------------------------------

std::vector<Case> sphereCases()
{
    std::vector<Case> out;
    const struct { double r; dvec3 c; } params[] = {
        {1.0, dvec3(0.0)}, {0.3, dvec3(1.5, -2.0, 0.7)}, {7.5, dvec3(-3.0, 4.0, 10.0)}, {0.05, dvec3(0.2, 0.1, -0.3)}};
    for (const auto& s : params) {
        Case c = makeCase("sphere r=" + std::to_string(s.r), lskit::Sphere(s.r, s.c));
        c.patches = spherePatches(s.c, s.r);
        c.inside = [s](const dvec3& p) { return glm::dot(p - s.c, p - s.c) < s.r * s.r; };
        out.push_back(std::move(c));
    }
    return out;
}

/// Sharp (rounding == 0) or rounded boxes.
std::vector<Case> boxCases(bool rounded)
{
    std::vector<Case> out;
    struct P { dvec3 size, c; double r; };
    const P sharp[] = {{dvec3(1.0), dvec3(0.0), 0.0},
                       {dvec3(2.0, 0.5, 3.0), dvec3(1.0, -1.0, 2.0), 0.0},
                       {dvec3(0.2, 4.0, 1.0), dvec3(-5.0, 0.3, 0.0), 0.0}};
    const P round[] = {{dvec3(1.0), dvec3(0.0), 0.25},
                       {dvec3(2.0, 0.5, 3.0), dvec3(1.0, -1.0, 2.0), 0.25}, // rounding = half the smallest size
                       {dvec3(3.0, 2.0, 1.0), dvec3(0.5, 0.5, -4.0), 0.1},
                       {dvec3(1.0), dvec3(2.0, 0.0, 0.0), 0.5}};            // a sphere of radius 0.5
    const P* first = rounded ? round : sharp;
    const P* last = rounded ? std::end(round) : std::end(sharp);
    for (const P* it = first; it != last; ++it) {
        const P& s = *it;
        Case c = makeCase(std::string(rounded ? "rounded " : "") + "box size=(" + std::to_string(s.size.x) + ","
                              + std::to_string(s.size.y) + "," + std::to_string(s.size.z)
                              + ") r=" + std::to_string(s.r),
                          lskit::Box(s.size, s.c, s.r));
        const dvec3 h = 0.5 * s.size;
        c.patches = boxPatches(s.c, h, s.r);
        // Definition: the rounded box is the inner box [c − (h − r), c + (h − r)] grown by r
        // (Minkowski sum with a ball of radius r); with r = 0 it is the open box itself.
        c.inside = [s, h](const dvec3& p) {
            const dvec3 k = h - s.r;
            bool inInner = true;
            dvec3 nearest;
            for (int i = 0; i < 3; ++i) {
                const double lo = s.c[i] - k[i], hi = s.c[i] + k[i];
                inInner = inInner && p[i] > lo && p[i] < hi;
                nearest[i] = p[i] < lo ? lo : (p[i] > hi ? hi : p[i]);
            }
            return inInner || glm::length(p - nearest) < s.r;
        };
        out.push_back(std::move(c));
    }
    return out;
}

std::vector<Case> torusCases()
{
    std::vector<Case> out;
    const struct { double R, r; } params[] = {{1.0, 0.25}, {3.0, 0.5}, {0.7, 0.69}, {2.0, 0.05}};
    for (const auto& s : params) {
        Case c = makeCase("torus R=" + std::to_string(s.R) + " r=" + std::to_string(s.r), lskit::Torus(s.R, s.r));
        c.patches = {{[s](double u, double v) {
                          const double th = 2 * kPi * u, ph = 2 * kPi * v;
                          const double w = s.R + s.r * std::cos(ph);
                          return dvec3(w * std::cos(th), w * std::sin(th), s.r * std::sin(ph));
                      },
                      true, true}};
        // Definition: the points closer than r to the circle of radius R in the xy plane. The
        // nearest point of the circle to p is R·(x, y, 0)/|(x, y)| (any circle point on the axis).
        c.inside = [s](const dvec3& p) {
            const double rho = std::sqrt(p.x * p.x + p.y * p.y);
            const dvec3 onCircle = rho > 0 ? dvec3(s.R * p.x / rho, s.R * p.y / rho, 0.0) : dvec3(s.R, 0, 0);
            return glm::length(p - onCircle) < s.r;
        };
        out.push_back(std::move(c));
    }
    return out;
}

std::vector<Case> cylinderCases()
{
    std::vector<Case> out;
    const struct { double r, h; } params[] = {{1.0, 1.0}, {0.3, 4.0}, {5.0, 0.2}};
    for (const auto& s : params) {
        Case c = makeCase("cylinder r=" + std::to_string(s.r) + " h=" + std::to_string(s.h), lskit::Cylinder(s.r, s.h));
        c.patches.push_back({[s](double u, double v) { // lateral surface
                                 const double th = 2 * kPi * u;
                                 return dvec3(s.r * std::cos(th), s.r * std::sin(th), (v - 0.5) * s.h);
                             },
                             true, false});
        for (double side : {-1.0, 1.0}) // caps, polar coordinates (ρ = u·r, θ = 2πv)
            c.patches.push_back({[s, side](double u, double v) {
                                     const double th = 2 * kPi * v;
                                     return dvec3(u * s.r * std::cos(th), u * s.r * std::sin(th), side * 0.5 * s.h);
                                 },
                                 false, true});
        c.inside = [s](const dvec3& p) { return p.x * p.x + p.y * p.y < s.r * s.r && std::abs(p.z) < 0.5 * s.h; };
        out.push_back(std::move(c));
    }
    return out;
}

std::vector<Case> capsuleCases()
{
    std::vector<Case> out;
    const struct { dvec3 a, b; double r; } params[] = {
        {dvec3(0.0), dvec3(0, 0, 1), 0.25},
        {dvec3(1, 2, 3), dvec3(-1, 0.5, 2), 0.6},
        {dvec3(0.5, -1, 2), dvec3(0.5, -1, 2), 0.7}, // a == b: a sphere
        {dvec3(0.0), dvec3(3, 0, 0), 0.1}};
    for (const auto& s : params) {
        Case c = makeCase("capsule r=" + std::to_string(s.r) + (s.a == s.b ? " a==b" : ""),
                          lskit::Capsule(s.a, s.b, s.r));
        const double len = glm::length(s.b - s.a);
        if (len == 0) {
            c.patches = spherePatches(s.a, s.r);
        } else {
            const dvec3 w = (s.b - s.a) / len;
            dvec3 e1, e2;
            perpendicularFrame(w, e1, e2);
            c.patches.push_back({[=](double u, double v) { // cylindrical part
                                     const double th = 2 * kPi * u;
                                     return s.a + v * (s.b - s.a) + s.r * (std::cos(th) * e1 + std::sin(th) * e2);
                                 },
                                 true, false});
            for (int end = 0; end < 2; ++end) { // hemispheres (θ = 2πu, polar angle φ = v·π/2 from ∓w)
                const dvec3 o = end ? s.b : s.a;
                const dvec3 outward = end ? w : -w;
                c.patches.push_back({[=](double u, double v) {
                                         const double th = 2 * kPi * u, ph = v * kHalfPi;
                                         return o + s.r * (std::cos(ph) * outward
                                                           + std::sin(ph) * (std::cos(th) * e1 + std::sin(th) * e2));
                                     },
                                     true, false});
            }
        }
        // Definition: within r of a or of b, or of the segment's interior — projection onto the
        // line inside the segment and perpendicular distance |ab × ap|/|ab| below r.
        c.inside = [s](const dvec3& p) {
            if (glm::length(p - s.a) < s.r || glm::length(p - s.b) < s.r) return true;
            const dvec3 ab = s.b - s.a;
            const double len = glm::length(ab);
            if (len == 0) return false;
            const double along = glm::dot(p - s.a, ab) / len;
            return along >= 0 && along <= len && glm::length(glm::cross(ab, p - s.a)) / len < s.r;
        };
        out.push_back(std::move(c));
    }
    return out;
}

std::vector<Case> coneCases()
{
    std::vector<Case> out;
    const struct { double r, h; } params[] = {{1.0, 1.0}, {0.5, 3.0}, {4.0, 0.5}};
    for (const auto& s : params) {
        Case c = makeCase("cone r=" + std::to_string(s.r) + " h=" + std::to_string(s.h), lskit::Cone(s.r, s.h));
        c.patches.push_back({[s](double u, double v) { // base disc z = 0, polar coordinates
                                 const double th = 2 * kPi * v;
                                 return dvec3(u * s.r * std::cos(th), u * s.r * std::sin(th), 0.0);
                             },
                             false, true});
        // Lateral surface from the rim (v = 0) to within 1e-9 of the apex, and the apex as a
        // patch of its own. The apex is a kink of the surface where every θ meets: a compass
        // search that lands on it can stall although the nearest point is a hair below it. Cut
        // off, the lateral patch is smooth and regular; the missing sliver (slant length
        // ε = 1e-9·L) hides a minimum by at most ≈ ε²/distance, below 1e-11 for points farther
        // than 1e-6 from the apex (all test points are).
        c.patches.push_back({[s](double u, double v) {
                                 const double th = 2 * kPi * u, t = v * (1 - 1e-9), rho = (1 - t) * s.r;
                                 return dvec3(rho * std::cos(th), rho * std::sin(th), t * s.h);
                             },
                             true, false});
        c.patches.push_back({[s](double, double) { return dvec3(0, 0, s.h); }, false, false, 2, 0.05});
        // Definition: 0 ≤ z ≤ h and ρ ≤ r (1 − z/h).
        c.inside = [s](const dvec3& p) {
            const double rho = std::sqrt(p.x * p.x + p.y * p.y);
            return p.z > 0 && p.z < s.h && rho < s.r * (1 - p.z / s.h);
        };
        out.push_back(std::move(c));
    }
    return out;
}

std::vector<Case> halfSpaceCases()
{
    std::vector<Case> out;
    const struct { dvec3 n; double offset; } params[] = {
        {dvec3(0, 0, 1), 0.0}, {dvec3(1, 2, -2), 3.0}, {dvec3(-0.3, 0.1, 5), -7.0}, {dvec3(0, -4, 0), 1.0}};
    for (const auto& s : params) {
        Case c = makeCase("halfspace offset=" + std::to_string(s.offset), lskit::HalfSpace(s.n, s.offset));
        // The plane n·x + offset = 0 (n as given, not normalised): its point nearest the origin
        // is x0 = −offset·n/|n|². A square of half side L = 10 around x0 holds the foot of
        // every test point (they lie within 6 of x0).
        const dvec3 x0 = -s.offset * s.n / glm::dot(s.n, s.n);
        dvec3 e1, e2;
        perpendicularFrame(glm::normalize(s.n), e1, e2);
        const double L = 10;
        c.patches = {{[=](double u, double v) { return x0 + (2 * u - 1) * L * e1 + (2 * v - 1) * L * e2; }}};
        c.inside = [s](const dvec3& p) { return glm::dot(s.n, p) + s.offset < 0; };
        c.center = x0;
        c.size = 1;
        c.scale = L + glm::length(x0);
        c.sampleBox = Bounds{x0 - 2.0, x0 + 2.0};
        c.nearRange = 0.2; // near points start within 2 of x0, far ones within 6

        out.push_back(std::move(c));
    }
    return out;
}

// ---------------------------------------------------------------------------------------------
// Random points and brute force
// ---------------------------------------------------------------------------------------------

dvec3 randomDirection(std::mt19937_64& rng)
{
    std::normal_distribution<double> g(0.0, 1.0);
    for (;;) {
        const dvec3 v(g(rng), g(rng), g(rng));
        const double l = glm::length(v);
        if (l > 1e-6) return v / l;
    }
}

dvec3 randomSurfacePoint(const Case& c, std::mt19937_64& rng)
{
    std::uniform_real_distribution<double> uni(0.5 - 0.5 * c.nearRange, 0.5 + 0.5 * c.nearRange);
    std::vector<double> weights;
    for (const Patch& patch : c.patches) weights.push_back(patch.weight);
    std::discrete_distribution<std::size_t> which(weights.begin(), weights.end());
    const Patch& patch = c.patches[which(rng)];
    const double u = uni(rng);
    return patch.at(u, uni(rng));
}

/// Random test points: uniform in the sample box (inside and outside, near), close to the
/// surface on either side (offsets log-uniform from 1e-6 to 0.3 of the size), and far away
/// (2 to 6 sizes from the middle).
std::vector<dvec3> randomPoints(const Case& c, std::uint64_t seed, int nUniform, int nNear, int nFar)
{
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    std::vector<dvec3> pts;
    for (int i = 0; i < nUniform; ++i) {
        const dvec3 t(uni(rng), uni(rng), uni(rng));
        pts.push_back(c.sampleBox.min + t * c.sampleBox.extent());
    }
    for (int i = 0; i < nNear; ++i) {
        const dvec3 s = randomSurfacePoint(c, rng);
        const double len = c.size * std::pow(10.0, -6.0 + 5.5 * uni(rng));
        pts.push_back(s + len * randomDirection(rng));
    }
    for (int i = 0; i < nFar; ++i) pts.push_back(c.center + c.size * (2 + 4 * uni(rng)) * randomDirection(rng));
    return pts;
}

/// Local minimisation of |patch(u, v) − p| by compass search from (u, v): try the 8 neighbours
/// at ±step; move to the best one if it improves (and double the step, up to its initial value),
/// otherwise halve the step, down to 1e-14 (parameter units).
double refineOnPatch(const Patch& patch, const dvec3& p, double u, double v, double step)
{
    auto wrapU = [&](double a) { return patch.periodicU ? a : std::clamp(a, 0.0, 1.0); };
    auto wrapV = [&](double a) { return patch.periodicV ? a : std::clamp(a, 0.0, 1.0); };
    const double maxStep = step;
    double best = glm::length(patch.at(u, v) - p);
    for (int iter = 0; iter < 100000 && step > 1e-14; ++iter) {
        double bu = u, bv = v, bf = best;
        for (int du = -1; du <= 1; ++du)
            for (int dv = -1; dv <= 1; ++dv) {
                if (du == 0 && dv == 0) continue;
                const double a = wrapU(u + du * step), b = wrapV(v + dv * step);
                const double f = glm::length(patch.at(a, b) - p);
                if (f < bf) { bf = f; bu = a; bv = b; }
            }
        if (bf < best) { best = bf; u = bu; v = bv; step = std::min(2 * step, maxStep); }
        else step *= 0.5;
    }
    return best;
}

/// Brute-force distance from p to the surface: an n×n grid on every patch (n = Patch::grid), then the best four
/// discrete local minima of each patch refined by compass search.
/// Degenerate parametrizations (the cone apex or a disc centre is one point for every θ) make
/// neighbouring samples tie. Ties are broken by the lowest strictly larger neighbour, and a tied
/// minimum is also refined from that neighbour: from the apex itself no small (θ, v) step may
/// lead downhill, while from a sample beside it the search can turn θ towards p first.
double bruteForceDistance(const Case& c, const dvec3& p)
{
    double best = kInf;
    std::vector<double> f;
    for (const Patch& patch : c.patches) {
        const int n = patch.grid;
        f.resize(static_cast<std::size_t>(n) * n);
        // A periodic parameter samples [0, 1) (no duplicate seam), a clamped one [0, 1].
        const double du = patch.periodicU ? 1.0 / n : 1.0 / (n - 1);
        const double dv = patch.periodicV ? 1.0 / n : 1.0 / (n - 1);
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) f[i * n + j] = glm::length(patch.at(i * du, j * dv) - p);
        struct Cand { double f, neighbour; int i, j, ni, nj; bool tied; };
        std::vector<Cand> minima;
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) {
                Cand cand{f[i * n + j], kInf, i, j, i, j, false};
                bool isMin = true;
                for (int a = -1; a <= 1 && isMin; ++a)
                    for (int b = -1; b <= 1 && isMin; ++b) {
                        int ii = i + a, jj = j + b;
                        if (patch.periodicU) ii = (ii + n) % n;
                        if (patch.periodicV) jj = (jj + n) % n;
                        if ((a == 0 && b == 0) || ii < 0 || ii >= n || jj < 0 || jj >= n) continue;
                        const double g = f[ii * n + jj];
                        if (g < cand.f) isMin = false;
                        else if (g == cand.f) cand.tied = true;
                        else if (g < cand.neighbour) { cand.neighbour = g; cand.ni = ii; cand.nj = jj; }
                    }
                if (isMin) minima.push_back(cand);
            }
        std::sort(minima.begin(), minima.end(), [](const Cand& x, const Cand& y) {
            return x.f != y.f ? x.f < y.f : x.neighbour < y.neighbour;
        });
        const double step = std::max(du, dv);
        for (std::size_t k = 0; k < std::min<std::size_t>(4, minima.size()); ++k) {
            const Cand& m = minima[k];
            best = std::min(best, refineOnPatch(patch, p, m.i * du, m.j * dv, step));
            if (m.tied && m.neighbour < kInf)
                best = std::min(best, refineOnPatch(patch, p, m.ni * du, m.nj * dv, step));
        }
    }
    return best;
}

// ---------------------------------------------------------------------------------------------
// The generic checks
// ---------------------------------------------------------------------------------------------

/// 1. Random points of the independent parametrization have |distance| ≤ 1e-12·scale.
/// Tolerance: a surface point is computed with a rounding error of a few ulps of the
/// coordinates (≈ 1e-16·scale), and so is distance(); 1e-12·scale leaves a wide margin while
/// any real error in the formula (a wrong radius, a misplaced face) is far larger.
void checkSurfacePoints(const Case& c, std::uint64_t seed)
{
    SCOPED_TRACE(c.name);
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    double worst = 0;
    for (const Patch& patch : c.patches)
        for (int k = 0; k < 300; ++k) {
            const double u = uni(rng), v = uni(rng);
            const dvec3 p = patch.at(u, v);
            const double d = c.distance(p);
            worst = std::max(worst, std::abs(d));
            ASSERT_LE(std::abs(d), 1e-12 * c.scale) << "surface point (" << p.x << ", " << p.y << ", " << p.z << ")";
        }
    // Also the patch corners and edges (seams between patches, rims, apexes).
    for (const Patch& patch : c.patches)
        for (double u : {0.0, 0.5, 1.0})
            for (double v : {0.0, 0.5, 1.0}) EXPECT_LE(std::abs(c.distance(patch.at(u, v))), 1e-12 * c.scale);
}

/// 2. The sign of distance() agrees with the independent inside test. Points within
/// 1e-9·scale of the surface are skipped (rounding could flip either test there); the test
/// fails if more than 1% of the points are skipped or if the points are not a real mix of
/// inside and outside (≥ 5% of each).
void checkSign(const Case& c, std::uint64_t seed)
{
    SCOPED_TRACE(c.name);
    const auto pts = randomPoints(c, seed, 3000, 3000, 500);
    int skipped = 0, in = 0, out = 0, mismatches = 0;
    for (const dvec3& p : pts) {
        const double d = c.distance(p);
        if (std::abs(d) <= 1e-9 * c.scale) { ++skipped; continue; }
        const bool inside = c.inside(p);
        (inside ? in : out)++;
        if ((d < 0) != inside && ++mismatches <= 5)
            ADD_FAILURE() << "sign mismatch at (" << p.x << ", " << p.y << ", " << p.z << "): distance " << d
                          << ", independent inside test " << inside;
    }
    EXPECT_EQ(mismatches, 0);
    EXPECT_LE(skipped, static_cast<int>(pts.size()) / 100);
    EXPECT_GE(in, static_cast<int>(pts.size()) / 20);
    EXPECT_GE(out, static_cast<int>(pts.size()) / 20);
}

/// 3. |distance(p)| equals the brute-force distance to the surface.
/// Tolerances: every surface sample is a point of the surface, so the brute-force value can
/// never be below the true distance — |distance| ≤ brute + 1e-12·scale (rounding only). The
/// refined brute-force value sits at a local minimum located to 1e-14 in parameter space, so
/// brute ≤ |distance| + 1e-9·scale bounds the refinement residual with a wide margin (the
/// unrefined 32×32 grid alone misses by up to its spacing, a few percent of the size, near the
/// surface).
void checkBruteForce(const Case& c, std::uint64_t seed)
{
    SCOPED_TRACE(c.name);
    const auto pts = randomPoints(c, seed, 60, 60, 20);
    int failures = 0;
    for (const dvec3& p : pts) {
        const double d = std::abs(c.distance(p));
        const double brute = bruteForceDistance(c, p);
        const bool ok = d <= brute + 1e-12 * c.scale && brute <= d + 1e-9 * c.scale;
        if (!ok && ++failures <= 5)
            ADD_FAILURE() << "at (" << p.x << ", " << p.y << ", " << p.z << "): |distance| " << d
                          << ", brute force " << brute << ", difference " << d - brute;
    }
    EXPECT_EQ(failures, 0);
}

/// 4. |∇distance| = 1 by central differences with step h = 1e-6.
/// Tolerance 1e-6: the rounding error of a difference quotient is ≈ ulp(coordinates)/h ≲ 1e-9
/// here, the truncation error h²·|d'''| ≲ 1e-10 away from the medial axis. Points where the
/// h and h/2 gradients differ by more than 1e-6 straddle a kink (medial axis, sharp edge) and
/// are skipped; the test fails if more than 1% of the points are skipped.
void checkEikonal(const Case& c, std::uint64_t seed)
{
    SCOPED_TRACE(c.name);
    const auto pts = randomPoints(c, seed, 1000, 1000, 200);
    auto gradient = [&](const dvec3& p, double h) {
        dvec3 g;
        for (int i = 0; i < 3; ++i) {
            dvec3 a = p, b = p;
            a[i] += h;
            b[i] -= h;
            g[i] = (c.distance(a) - c.distance(b)) / (2 * h);
        }
        return g;
    };
    int skipped = 0, failures = 0;
    for (const dvec3& p : pts) {
        const dvec3 g1 = gradient(p, 1e-6), g2 = gradient(p, 0.5e-6);
        const dvec3 diff = glm::abs(g1 - g2);
        if (std::max(diff.x, std::max(diff.y, diff.z)) > 1e-6) { ++skipped; continue; }
        const double len = glm::length(g2);
        if (std::abs(len - 1) > 1e-6 && ++failures <= 5)
            ADD_FAILURE() << "|grad| = " << len << " at (" << p.x << ", " << p.y << ", " << p.z << ")";
    }
    EXPECT_EQ(failures, 0);
    EXPECT_LE(skipped, static_cast<int>(pts.size()) / 100);
}

/// 5. Every surface sample lies in bounds() (slack 1e-12·scale for rounding), and each of the
/// six faces of bounds() has a sample within 1e-3 (the bounds are tight). The samples are a
/// 129×129 grid on every patch, which includes the extreme points of the axis-aligned shapes
/// exactly and passes within ~3e-4·size of those of the tilted capsules.
void checkBounds(const Case& c)
{
    SCOPED_TRACE(c.name);
    ASSERT_TRUE(c.bounds.isFinite());
    const int n = 129;
    dvec3 lo(kInf), hi(-kInf);
    int outside = 0;
    for (const Patch& patch : c.patches)
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) {
                const dvec3 p = patch.at(i / double(n - 1), j / double(n - 1));
                lo = glm::min(lo, p);
                hi = glm::max(hi, p);
                const double slack = 1e-12 * c.scale;
                for (int k = 0; k < 3; ++k)
                    if (p[k] < c.bounds.min[k] - slack || p[k] > c.bounds.max[k] + slack) {
                        if (++outside <= 5)
                            ADD_FAILURE() << "surface point (" << p.x << ", " << p.y << ", " << p.z
                                          << ") outside bounds on axis " << k;
                        break;
                    }
            }
    EXPECT_EQ(outside, 0);
    for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(lo[k], c.bounds.min[k], 1e-3) << "bounds.min not tight on axis " << k;
        EXPECT_NEAR(hi[k], c.bounds.max[k], 1e-3) << "bounds.max not tight on axis " << k;
    }
}

void checkAll(const std::vector<Case>& cases, void (*check)(const Case&, std::uint64_t), std::uint64_t seed)
{
    for (const Case& c : cases) check(c, seed++);
}

// Test names: one suite per primitive, one test per property.
#define LSKIT_PRIMITIVE_TESTS(Suite, cases)                                                      \
    TEST(Suite, SurfacePointsHaveZeroDistance) { checkAll(cases, checkSurfacePoints, 101); }     \
    TEST(Suite, SignMatchesIndependentInsideTest) { checkAll(cases, checkSign, 202); }           \
    TEST(Suite, DistanceMatchesBruteForce) { checkAll(cases, checkBruteForce, 303); }            \
    TEST(Suite, GradientHasUnitLength) { checkAll(cases, checkEikonal, 404); }

LSKIT_PRIMITIVE_TESTS(PrimSphere, sphereCases())
LSKIT_PRIMITIVE_TESTS(PrimBox, boxCases(false))
LSKIT_PRIMITIVE_TESTS(PrimRoundedBox, boxCases(true))
LSKIT_PRIMITIVE_TESTS(PrimTorus, torusCases())
LSKIT_PRIMITIVE_TESTS(PrimCylinder, cylinderCases())
LSKIT_PRIMITIVE_TESTS(PrimCapsule, capsuleCases())
LSKIT_PRIMITIVE_TESTS(PrimCone, coneCases())
LSKIT_PRIMITIVE_TESTS(PrimHalfSpace, halfSpaceCases())

#define LSKIT_BOUNDS_TEST(Suite, cases)                                                          \
    TEST(Suite, BoundsContainSurfaceAndAreTight)                                                 \
    {                                                                                            \
        for (const Case& c : cases) checkBounds(c);                                              \
    }

LSKIT_BOUNDS_TEST(PrimSphere, sphereCases())
LSKIT_BOUNDS_TEST(PrimBox, boxCases(false))
LSKIT_BOUNDS_TEST(PrimRoundedBox, boxCases(true))
LSKIT_BOUNDS_TEST(PrimTorus, torusCases())
LSKIT_BOUNDS_TEST(PrimCylinder, cylinderCases())
LSKIT_BOUNDS_TEST(PrimCapsule, capsuleCases())
LSKIT_BOUNDS_TEST(PrimCone, coneCases())

TEST(PrimHalfSpace, BoundsAreInfinite)
{
    const Bounds b = lskit::HalfSpace(dvec3(1, 2, 3), -4).bounds();
    EXPECT_FALSE(b.isEmpty());
    EXPECT_FALSE(b.isFinite());
    for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(b.min[k], -kInf);
        EXPECT_EQ(b.max[k], kInf);
    }
}

// Exact values at a few hand-computed points (tolerance: a few ulps, 1e-15 relative).
TEST(PrimExactValues, HandComputedDistances)
{
    const lskit::Sphere s(2.0, dvec3(1, 0, 0));
    EXPECT_NEAR(s.distance(dvec3(1, 0, 0)), -2.0, 1e-15);
    EXPECT_NEAR(s.distance(dvec3(1, 3, 4)), 3.0, 1e-15);
    const lskit::Box box(dvec3(2, 4, 6));
    EXPECT_NEAR(box.distance(dvec3(0.0)), -1.0, 1e-15);         // nearest face x = ±1
    EXPECT_NEAR(box.distance(dvec3(2, 3, 0)), std::sqrt(2.0), 1e-15); // nearest edge (1, 2, z)
    EXPECT_NEAR(box.distance(dvec3(4, 6, 7)), std::sqrt(9.0 + 16.0 + 16.0), 1e-14); // corner (1, 2, 3)
    const lskit::Box rbox(dvec3(2, 4, 6), dvec3(0.0), 0.5);
    EXPECT_NEAR(rbox.distance(dvec3(0.0)), -1.0, 1e-15);
    // Corner sphere around (0.5, 1.5, 2.5), radius 0.5.
    EXPECT_NEAR(rbox.distance(dvec3(1.5, 2.5, 3.5)), std::sqrt(3.0) - 0.5, 1e-15);
    const lskit::Torus t(2.0, 0.5);
    EXPECT_NEAR(t.distance(dvec3(0.0)), 1.5, 1e-15);
    EXPECT_NEAR(t.distance(dvec3(0, 2, 0)), -0.5, 1e-15);
    const lskit::Cylinder cyl(1.0, 2.0);
    EXPECT_NEAR(cyl.distance(dvec3(0.0)), -1.0, 1e-15);
    EXPECT_NEAR(cyl.distance(dvec3(4, 0, 5)), 5.0, 1e-15); // rim point (1, 0, 1)
    const lskit::Capsule cap(dvec3(0.0), dvec3(0, 0, 2), 0.5);
    EXPECT_NEAR(cap.distance(dvec3(0, 0, 1)), -0.5, 1e-15);
    EXPECT_NEAR(cap.distance(dvec3(0, 0, -2)), 1.5, 1e-15);
    const lskit::Capsule point(dvec3(1, 1, 1), dvec3(1, 1, 1), 1.0);
    EXPECT_NEAR(point.distance(dvec3(1, 1, 4)), 2.0, 1e-15);
    const lskit::Cone cone(1.0, 1.0);
    EXPECT_NEAR(cone.distance(dvec3(0, 0, 2)), 1.0, 1e-15);    // above the apex
    EXPECT_NEAR(cone.distance(dvec3(0, 0, -1)), 1.0, 1e-15);   // below the base centre
    EXPECT_NEAR(cone.distance(dvec3(1, 0, 1)), std::sqrt(0.5), 1e-15); // off the slant's middle
    EXPECT_NEAR(cone.distance(dvec3(0, 0, 0.25)), -0.25, 1e-15); // base nearer than slant (0.53)
}

// ---------------------------------------------------------------------------------------------
// 6. Constructor validation
// ---------------------------------------------------------------------------------------------

/// `make` must throw lskit::InvalidShape whose message contains every string of `names`.
template<class F>
void expectInvalid(F&& make, std::initializer_list<const char*> names, const char* what)
{
    SCOPED_TRACE(what);
    try {
        make();
        ADD_FAILURE() << "no exception; expected lskit::InvalidShape naming " << *names.begin();
    } catch (const lskit::InvalidShape& e) {
        for (const char* name : names)
            EXPECT_NE(std::string(e.what()).find(name), std::string::npos)
                << "message \"" << e.what() << "\" does not name " << name;
    } catch (const std::exception& e) {
        ADD_FAILURE() << "wrong exception type: " << e.what();
    }
}

const double kBadPositive[] = {0.0, -0.0, -1.0, kNaN, kInf, -kInf};

TEST(PrimErrors, SphereRejectsBadRadiusAndCenter)
{
    for (double r : kBadPositive) expectInvalid([&] { lskit::Sphere s(r); }, {"radius"}, "sphere radius");
    expectInvalid([] { lskit::Sphere s(1.0, dvec3(0, kNaN, 0)); }, {"center"}, "sphere center NaN");
    expectInvalid([] { lskit::Sphere s(1.0, dvec3(kInf, 0, 0)); }, {"center"}, "sphere center inf");
    EXPECT_NO_THROW(lskit::Sphere(1e-9));
}

TEST(PrimErrors, BoxRejectsBadSizeRoundingAndCenter)
{
    const char* names[] = {"size[0]", "size[1]", "size[2]"};
    for (int k = 0; k < 3; ++k)
        for (double bad : kBadPositive) {
            dvec3 size(1.0);
            size[k] = bad;
            expectInvalid([&] { lskit::Box b(size); }, {names[k]}, names[k]);
        }
    for (double r : {-0.1, -1e-300, kNaN, kInf})
        expectInvalid([&] { lskit::Box b(dvec3(1, 2, 3), dvec3(0.0), r); }, {"rounding"}, "rounding bad");
    // Rounding above half the smallest size (1/2 = 0.5) is rejected, 0.5 itself is allowed.
    expectInvalid([] { lskit::Box b(dvec3(1, 2, 3), dvec3(0.0), 0.5000001); }, {"rounding"}, "rounding too big");
    expectInvalid([] { lskit::Box b(dvec3(3, 2, 1), dvec3(0.0), 0.75); }, {"rounding"}, "rounding too big z");
    EXPECT_NO_THROW(lskit::Box(dvec3(1, 2, 3), dvec3(0.0), 0.5));
    EXPECT_NO_THROW(lskit::Box(dvec3(1, 2, 3), dvec3(0.0), 0.0));
    expectInvalid([] { lskit::Box b(dvec3(1.0), dvec3(0, 0, kNaN)); }, {"center"}, "box center");
}

TEST(PrimErrors, TorusRejectsBadRadii)
{
    for (double bad : kBadPositive) {
        expectInvalid([&] { lskit::Torus t(bad, 0.25); }, {"major_radius"}, "major");
        expectInvalid([&] { lskit::Torus t(1.0, bad); }, {"minor_radius"}, "minor");
    }
    // A horn (minor == major) or spindle (minor > major) torus is rejected; the message names both.
    expectInvalid([] { lskit::Torus t(1.0, 1.0); }, {"minor_radius", "major_radius"}, "horn torus");
    expectInvalid([] { lskit::Torus t(1.0, 2.0); }, {"minor_radius", "major_radius"}, "spindle torus");
    EXPECT_NO_THROW(lskit::Torus(1.0, 0.999999));
}

TEST(PrimErrors, CylinderRejectsBadRadiusAndHeight)
{
    for (double bad : kBadPositive) {
        expectInvalid([&] { lskit::Cylinder c(bad, 1.0); }, {"radius"}, "cylinder radius");
        expectInvalid([&] { lskit::Cylinder c(1.0, bad); }, {"height"}, "cylinder height");
    }
}

TEST(PrimErrors, CapsuleRejectsBadRadiusAndEnds)
{
    for (double bad : kBadPositive)
        expectInvalid([&] { lskit::Capsule c(dvec3(0.0), dvec3(0, 0, 1), bad); }, {"radius"}, "capsule radius");
    expectInvalid([] { lskit::Capsule c(dvec3(kNaN, 0, 0), dvec3(0, 0, 1), 1); }, {"a"}, "capsule a");
    expectInvalid([] { lskit::Capsule c(dvec3(0.0), dvec3(0, kInf, 1), 1); }, {"b"}, "capsule b");
    EXPECT_NO_THROW(lskit::Capsule(dvec3(1.0), dvec3(1.0), 0.5)); // a == b is a sphere
}

TEST(PrimErrors, ConeRejectsBadRadiusAndHeight)
{
    for (double bad : kBadPositive) {
        expectInvalid([&] { lskit::Cone c(bad, 1.0); }, {"radius"}, "cone radius");
        expectInvalid([&] { lskit::Cone c(1.0, bad); }, {"height"}, "cone height");
    }
}

TEST(PrimErrors, HalfSpaceRejectsBadNormalAndOffset)
{
    expectInvalid([] { lskit::HalfSpace h(dvec3(0.0), 1.0); }, {"normal"}, "zero normal");
    expectInvalid([] { lskit::HalfSpace h(dvec3(0, kNaN, 1), 1.0); }, {"normal"}, "NaN normal");
    expectInvalid([] { lskit::HalfSpace h(dvec3(kInf, 0, 0), 1.0); }, {"normal"}, "inf normal");
    for (double bad : {kNaN, kInf, -kInf})
        expectInvalid([&] { lskit::HalfSpace h(dvec3(0, 0, 1), bad); }, {"offset"}, "offset");
}

TEST(PrimHalfSpace, NormalisesNormalAndOffset)
{
    // n = (0, 0, 2), offset 2: the plane 2z + 2 = 0, i.e. z = −1; the origin is 1 above it.
    const lskit::HalfSpace h(dvec3(0, 0, 2), 2.0);
    EXPECT_NEAR(h.distance(dvec3(0.0)), 1.0, 1e-15);
    EXPECT_NEAR(h.distance(dvec3(5, -3, -1)), 0.0, 1e-15);
    EXPECT_NEAR(h.distance(dvec3(0, 0, -4)), -3.0, 1e-15);
    EXPECT_NEAR(glm::length(h.normal), 1.0, 1e-15);
    EXPECT_NEAR(h.offset, 1.0, 1e-15);
}

TEST(PrimHalfSpace, NormalisesExtremeMagnitudeNormals)
{
    // Any finite, non-zero normal describes a valid plane, and the header promises it is stored
    // normalised. Huge and tiny (but not subnormal) magnitudes must normalise like moderate
    // ones; computed naively, n·n overflows to inf (normal becomes 0: distance ≡ 0) or underflows
    // to 0 (the plane is rejected as "non-zero normal"). Tolerance 1e-15 (ulps).
    const lskit::HalfSpace huge(dvec3(0, 0, 2e300), 2e300);
    EXPECT_NEAR(glm::length(huge.normal), 1.0, 1e-15);
    EXPECT_NEAR(huge.distance(dvec3(0.0)), 1.0, 1e-15);
    try {
        const lskit::HalfSpace tiny(dvec3(0, 0, 2e-170), 2e-170);
        EXPECT_NEAR(glm::length(tiny.normal), 1.0, 1e-15);
        EXPECT_NEAR(tiny.distance(dvec3(0.0)), 1.0, 1e-15);
    } catch (const lskit::InvalidShape& e) {
        ADD_FAILURE() << "non-zero normal (0, 0, 2e-170) rejected: " << e.what();
    }
}

} // namespace

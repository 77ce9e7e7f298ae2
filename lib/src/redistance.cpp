// SPDX-License-Identifier: Apache-2.0
#include "lskit/redistance.h"
#include "redistance_search.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <cmath>

namespace lskit {

void trimToBand(openvdb::FloatGrid& grid, float bg)
{
    using TreeT = openvdb::FloatTree;
    openvdb::tree::LeafManager<TreeT> leaves(grid.tree());
    leaves.foreach([bg](TreeT::LeafNodeType& leaf, size_t) {
        float* data = leaf.buffer().data();
        for (openvdb::Index n = 0; n < TreeT::LeafNodeType::SIZE; ++n) {
            const float v = data[n];
            if (leaf.isValueOn(n) && std::abs(v) < bg) continue;
            data[n] = std::signbit(v) ? -bg : bg;
            leaf.setValueOff(n);
        }
    });
    openvdb::tools::changeLevelSetBackground(grid.tree(), bg);
    openvdb::tools::pruneLevelSet(grid.tree());
}

namespace {

glm::dvec3 gradient(const Field& f, const glm::dvec3& x, double h)
{
    return glm::dvec3(f(x + glm::dvec3(h, 0, 0)) - f(x - glm::dvec3(h, 0, 0)),
                      f(x + glm::dvec3(0, h, 0)) - f(x - glm::dvec3(0, h, 0)),
                      f(x + glm::dvec3(0, 0, h)) - f(x - glm::dvec3(0, 0, h))) / (2 * h);
}

/// Newton steps x ← x − f∇f/|∇f|² onto the zero set; false if the gradient vanishes.
bool newton(const Field& f, glm::dvec3& x, double h, double tol, int steps)
{
    for (int i = 0; i < steps; ++i) {
        const double v = f(x);
        if (std::abs(v) < tol) return true;
        const glm::dvec3 g = gradient(f, x, h);
        const double g2 = glm::dot(g, g);
        if (!(g2 > 1e-24)) return false;
        x -= (v / g2) * g;
    }
    return std::abs(f(x)) < tol;
}

} // namespace

namespace {

/// The smooth foot-point iteration from `seed`: Newton onto f = 0, then tangential steps toward p
/// alternated with Newton. On failure, `a` and `b` are the two of the last iterates (all on the
/// zero set) whose normals differ most: across a crease they lie on its two sheets.
bool smoothFoot(const Field& f, const glm::dvec3& p, const glm::dvec3& seed, double scale, glm::dvec3& x,
                glm::dvec3& a, glm::dvec3& b)
{
    const double h = 1e-4 * scale, tol = 1e-9 * scale;
    constexpr int kKeep = 6;
    glm::dvec3 xs[kKeep], ns[kKeep];
    int kept = 0;
    x = seed;
    a = b = x;
    if (!newton(f, x, h, tol, 20)) return false;
    for (int it = 0; it < 30; ++it) {
        const glm::dvec3 g = gradient(f, x, h);
        const double gl = glm::length(g);
        if (!(gl > 1e-12)) return false;
        const glm::dvec3 n = g / gl, r = p - x;
        const glm::dvec3 t = r - glm::dot(r, n) * n; // tangential offset of p from x
        // The distance error of a foot point off by a tangential t is about |t|²/(2·distance):
        // 1e-5 of a voxel in t is far below float resolution.
        if (glm::length(t) < 1e-5 * scale) return true;
        xs[kept % kKeep] = x;
        ns[kept % kKeep] = n;
        ++kept;
        x += t;
        if (!newton(f, x, h, tol, 20)) return false;
    }
    double lowest = 2;
    for (int i = 0; i < std::min(kept, kKeep); ++i)
        for (int j = i + 1; j < std::min(kept, kKeep); ++j) {
            const double c = glm::dot(ns[i], ns[j]);
            if (c < lowest) {
                lowest = c;
                a = xs[i];
                b = xs[j];
            }
        }
    return false;
}

// Beyond what redistance.h says: where the closest point is on a crease of the zero set (two smooth
// sheets meeting at an angle: the junction of two children of a sharp union or intersection), the
// smooth iteration oscillates between the sheets and creaseFoot() solves for the crease point; in
// pass 2 a voxel whose foot is farther than a neighbour's, or that has none, searches again from
// that neighbour's foot. Only voxels where no search converges (corners where three sheets meet)
// keep the first-order estimate.

/// The closest point to p of a crease of the zero set: a curve where two smooth sheets of it meet
/// at an angle (the junction of two children of a sharp union or intersection). There the smooth
/// iteration oscillates between the sheets, `a` on one and `b` on the other. Each step models
/// both sheets by their tangent planes at points δ to either side of the current crease estimate,
/// takes the point of the planes' intersection line nearest p, and repeats until it stops moving.
/// The field is only evaluated, so this works for any kinked field (min/max of smooth ones).
bool creaseFoot(const Field& f, const glm::dvec3& p, glm::dvec3 a, glm::dvec3 b, double scale, glm::dvec3& x)
{
    const double h = 1e-4 * scale, tol = 1e-9 * scale, minDelta = 2e-3 * scale;
    glm::dvec3 na = gradient(f, a, h), nb = gradient(f, b, h);
    if (!(glm::length(na) > 1e-12) || !(glm::length(nb) > 1e-12)) return false;
    na = glm::normalize(na);
    nb = glm::normalize(nb);
    // δ shrinks with the steps (the planes are a good model of the sheets near the crease: the
    // crease estimate is off by about curvature·δ²), but not below minDelta, where the
    // difference gradients (step h) still see one sheet only.
    double delta = std::max(minDelta, 0.25 * glm::length(a - b));
    glm::dvec3 y = 0.5 * (a + b);
    for (int it = 0; it < 40; ++it) {
        const glm::dvec3 t = glm::cross(na, nb);
        const double s2 = glm::dot(t, t);
        if (!(s2 > 1e-8)) return false; // the sheets are (nearly) tangent: not a crease
        // Nearest point to p on {na·(y − a) = 0} ∩ {nb·(y − b) = 0}: p − (λa na + λb nb).
        const double ab = glm::dot(na, nb);
        const double ra = glm::dot(na, p - a), rb = glm::dot(nb, p - b);
        const double det = 1 - ab * ab;
        const double la = (ra - ab * rb) / det, lb = (rb - ab * ra) / det;
        const glm::dvec3 yn = p - la * na - lb * nb;
        const double moved = glm::length(yn - y);
        y = yn;
        if (moved < 1e-7 * scale && delta <= minDelta) {
            x = y;
            // On the zero set (both sheets pass through it) to well below a voxel's float resolution.
            return std::abs(f(x)) < 1e-6 * scale;
        }
        delta = std::max(minDelta, std::min(delta, 2 * moved));
        // Fresh points on either sheet, δ from y in each sheet's plane, away from the other
        // sheet; each must land on its own sheet (its normal nearer to that sheet's), else δ
        // is doubled.
        const glm::dvec3 tu = t / std::sqrt(s2);
        glm::dvec3 ua = glm::cross(tu, na), ub = glm::cross(tu, nb);
        if (glm::dot(ua, a - b) < 0) ua = -ua;
        if (glm::dot(ub, b - a) < 0) ub = -ub;
        bool found = false;
        for (int k = 0; k < 8 && !found; ++k, delta *= 2) {
            glm::dvec3 a2 = y + delta * ua, b2 = y + delta * ub;
            if (!newton(f, a2, h, tol, 20) || !newton(f, b2, h, tol, 20)) continue;
            glm::dvec3 ga = gradient(f, a2, h), gb = gradient(f, b2, h);
            if (!(glm::length(ga) > 1e-12) || !(glm::length(gb) > 1e-12)) continue;
            ga = glm::normalize(ga);
            gb = glm::normalize(gb);
            if (!(glm::dot(ga, na) > glm::dot(ga, nb)) || !(glm::dot(gb, nb) > glm::dot(gb, na))) continue;
            a = a2;
            b = b2;
            na = ga;
            nb = gb;
            found = true;
        }
        if (!found) return false;
        delta *= 0.5; // undo the last doubling
    }
    return false;
}

/// The foot point from `seed`: the smooth iteration, and where it oscillates across a crease, the
/// crease solve.
bool footPointFrom(const Field& f, const glm::dvec3& p, const glm::dvec3& seed, double scale, glm::dvec3& x)
{
    glm::dvec3 a, b;
    if (smoothFoot(f, p, seed, scale, x, a, b)) return true;
    if (glm::length(a - b) > 0 && creaseFoot(f, p, a, b, scale, x)) return true;
    return false;
}

} // namespace

bool footPoint(const Field& f, const glm::dvec3& p, double scale, glm::dvec3& x)
{
    return footPointFrom(f, p, p, scale, x);
}

void redistanceToField(openvdb::FloatGrid& grid, const Field& field, double halfWidth,
                       const std::function<bool()>& interrupted, const std::function<void(double)>& progress)
{
    const double vs = grid.voxelSize()[0];
    const detail::FootSearch search{
        [&field, vs](const glm::dvec3& p, glm::dvec3& x) { return footPoint(field, p, vs, x); },
        [&field, vs](const glm::dvec3& p, const glm::dvec3& seed, glm::dvec3& x) {
            return footPointFrom(field, p, seed, vs, x);
        }};
    detail::redistanceWithSearch(grid, field, search, halfWidth, interrupted, progress);
}

} // namespace lskit

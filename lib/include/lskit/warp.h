// SPDX-License-Identifier: Apache-2.0
// lskit/warp.h — space warps of a child shape: twist, bend, taper and elongate.
//
// Each warp is a map W from the child's space to the warped space, both in the warp node's own
// frame ("local", world = toWorld · local); the warped solid is {p : W⁻¹(p) ∈ child}. Lengths
// are local units, angles degrees, distances negative inside.
//   twist    (a°/unit):  (x, y, z) ↦ Rz(a·z)(x, y, z) — counter-clockwise seen from +z.
//   bend     (radius R): (x, y, z) ↦ (ρ sin θ, R − ρ cos θ, z), θ = x/R, ρ = R − y (towards +y).
//   taper    (rate s):   (x, y, z) ↦ ((1 + s z) x, (1 + s z) y, z).
//   elongate (l ≥ 0):    the child cut by the three coordinate planes, its parts moved apart by
//                        l, the gaps filled by the extruded sections: p ∈ solid ⟺ q(p) ∈ child with
//                        q = p − clamp(p, −l/2, l/2).
//
// Fields. The warped field is the child's field at the inverse-warped point, φ(W⁻¹p). Twist,
// bend and taper are not isometries: φ(W⁻¹p) has the right sign and zero set but |∇| ≠ 1, so the
// build rasterizes it divided by a bound on the Lipschitz constant of W⁻¹ and redistances the
// band to the exact signed distance of the warped solid (redistance.h). Elongate's field
// φ(q(p)) + min(max_i(|p_i| − l_i/2), 0) (the second term only where φ(q) < 0, i.e. in the core
// box |p_i| ≤ l_i/2 when the origin is inside the child) is 1-Lipschitz and never larger in magnitude than the true distance (q is 1-Lipschitz and
// maps the solid's boundary onto the child's); it is the exact distance for a sphere centred at
// the origin (a capsule or rounded box), and redistanced like the others for any other child.
//
// Culling stays conservative. If a surface point s lies within distance r of p, the segment p–s
// stays in the ball B(p, r), so |φ(W⁻¹p)| ≤ L(B)·r where L(B) bounds ‖∂W⁻¹/∂p‖ over that ball:
// dividing by L(B) keeps every band voxel and every node that may reach the band. The bounds, per
// ball of radius r around a point at distance r₀ from the z axis (height z):
//   twist: W⁻¹ = Rz(−a'z)·(shear of x, y by −a'·(the radius vector's normal)·z), a' = aπ/180,
//          ‖J‖ = (t + √(t² + 4))/2 with t = |a'|·(r₀ + r) (the norm of a unit shear by t);
//   bend:  in polar coordinates about the centre line, J = diag(R/ρ, 1, 1): ‖J‖ = max(1, R/ρ_min)
//          with ρ_min = (distance from the centre line) − r (unbounded, i.e. no culling, ≤ 0);
//   taper: J = diag(1/k, 1/k, 1) + (the column −s(x, y)/k² under z), k = 1 + s z:
//          ‖J‖ ≤ max(1, 1/k_min) + |s|·(r₀ + r)/k_min² over the ball's height range (plus 1 where the
//          field is continued below k = k_min(child)/2, see below);
//   elongate: ‖J‖ ≤ 1.
// The same bound over the warped bounds scales evaluate() (parents' fields).
//
// Where W⁻¹ is not defined the field is continued with the right sign: taper below
// k = k_min(child)/2 takes the value at that height plus the height beyond it; bend measures θ from
// the child's angular centre, so its seam (θ = ±180° from there) lies outside the child.
#pragma once

#include "lskit/bounds.h"
#include "lskit/transform.h"

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>
#include <string>

namespace lskit {

struct Warp {
    enum class Kind { Twist, Bend, Taper, Elongate };
    Kind kind = Kind::Twist;
    /// twist: degrees per unit height; bend: radius R (> 0); taper: rate s (1/length). Local units.
    double amount = 0;
    /// elongate: l (each ≥ 0), local units.
    glm::dvec3 length{0.0};
    /// The node's frame: local → world. The child is compiled in the local frame.
    Affine toWorld;
    /// True when the elongate field is the exact distance (the child is an exactly placed sphere
    /// centred at the local origin) and the frame a similarity: no redistancing.
    bool exact = false;

    /// Builds and checks a warp of a child with local bounds `child`. Throws InvalidShape when a
    /// number is not finite, the child is unbounded or empty, a bend's radius is ≤ 0, the child
    /// wraps past 180° (|x|/R ≥ π) or reaches the bend's centre line (y ≥ R), a taper flips
    /// (1 + s z ≤ 0 somewhere in the child's z range), or an elongation length is negative.
    static Warp make(Kind kind, double amount, const glm::dvec3& length, const Affine& toWorld,
                     const Bounds& child);

    /// The inverse warp: the child's point of a local point.
    glm::dvec3 toChild(const glm::dvec3& local) const;
    /// The forward warp: the local point of a child's point.
    glm::dvec3 fromChild(const glm::dvec3& childPoint) const;
    /// Local bounds of the warped child (conservative).
    Bounds localBounds() const { return mLocalBounds; }
    /// World bounds of the warped child (conservative).
    Bounds bounds() const { return toWorld.apply(mLocalBounds); }
    /// Bound on ‖∂W⁻¹/∂p‖ (local) over the ball of `radius` (local units) around `local`; may be
    /// +inf (bend at its centre line).
    double lipschitzNear(const glm::dvec3& local, double radius) const;
    /// The same bound over the warped bounds (the scale of evaluate()).
    double lipschitz() const { return mLipschitz; }
    /// True unless the field is the exact distance (see `exact`).
    bool needsRedistance() const { return !(kind == Kind::Elongate && exact && toWorld.isSimilarity()); }
    /// "twist", "bend", "taper", "elongate".
    const char* typeName() const;

    /// The warped field at a world point (world units): σ_min · g(local) / L with g the child's
    /// field at W⁻¹(local) (continued where W⁻¹ is undefined) and L = lipschitz(); elongate adds
    /// its interior term and is not divided. `child(q)` is the child's field at a child point.
    template<class F>
    double evaluate(const glm::dvec3& world, const F& child) const
    {
        const glm::dvec3 x = toWorld.applyInverse(world);
        return toWorld.scale() * localValue(x, child) / (kind == Kind::Elongate ? 1.0 : mLipschitz);
    }
    /// For the rasterizer's culling (rasterize_kernel.h's bandDistance contract): the warped field
    /// divided by the Lipschitz bound over the ball of radius `band` (world units) around `world`,
    /// so that |value| < band wherever the warped solid's surface is within `band`, with the sign
    /// of the solid.
    template<class F>
    double bandValue(const glm::dvec3& world, double band, const F& child) const
    {
        const glm::dvec3 x = toWorld.applyInverse(world);
        const double s = toWorld.scale();
        const double v = localValue(x, child);
        if (kind == Kind::Elongate) return s * v;
        const double L = lipschitzNear(x, band / s);
        return std::isfinite(L) ? s * v / L : 0.0 * v;
    }

private:
    template<class F>
    double localValue(const glm::dvec3& x, const F& child) const
    {
        if (kind == Kind::Taper) {
            const double k = 1 + amount * x.z;
            if (k < mKeps) {
                // Continue below k_eps: the value there plus the height beyond (both positive).
                const glm::dvec3 c(x.x, x.y, mZeps);
                return child(toChild(c)) + std::abs(x.z - mZeps);
            }
        }
        const double v = child(toChild(x));
        if (kind == Kind::Elongate && v < 0) {
            // In the core box q = 0 and v = φ(0): only there is the term non-zero.
            const glm::dvec3 w = glm::abs(x) - 0.5 * length;
            return v + std::min(std::max(w.x, std::max(w.y, w.z)), 0.0);
        }
        return v;
    }

    Bounds mLocalBounds;
    double mLipschitz = 1;
    double mThetaCentre = 0;  ///< bend: the child's angular centre, radians
    double mKeps = 0, mZeps = 0; ///< taper: k_min(child)/2 and the height where k = k_eps
};

} // namespace lskit

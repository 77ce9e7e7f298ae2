// SPDX-License-Identifier: Apache-2.0
// lskit/shape.h — the compiled shape tree: placed primitives combined by CSG.
//
// A Shape is what a scene's `shape` node becomes once parsed: every transform has been pushed
// down to the leaves, so each leaf is a primitive (or quadric) with its local→world map, and
// interior nodes are union / intersection / difference with an optional smooth blend radius.
// Distances are in world units, negative inside.
#pragma once

#include "lskit/bounds.h"
#include "lskit/level_set_ops.h"
#include "lskit/mesh_solid.h"
#include "lskit/primitives.h"
#include "lskit/profile.h"
#include "lskit/quadric.h"
#include "lskit/sphere_set.h"
#include "lskit/transform.h"
#include "lskit/warp.h"

#include <glm/glm.hpp>

#include <string>
#include <variant>
#include <vector>

namespace lskit {

/// Any leaf shape (SphereSet: the union of many spheres, one leaf; Extrusion, Revolution: solids
/// from a 2-D profile, profile.h). Quadrics carry their transform folded into Q and meshes into their vertices
/// (both stay exact under every affine map), so their placement is always the identity.
using Primitive =
    std::variant<Sphere, Box, Torus, Cylinder, Capsule, Cone, HalfSpace, Quadric, MeshSolid, SphereSet,
                 Extrusion, Revolution>;

/// A primitive placed in world space by an affine map (world = toWorld · local).
struct PlacedPrimitive {
    Primitive primitive;
    Affine toWorld;

    /// True when distance() is the exact world-space signed distance: the placement is a
    /// similarity (or the primitive is a quadric) and the primitive's own field is exact (a
    /// profile with a smooth blend, a revolution across its axis are not: profile.h). Otherwise distance() is a conservative
    /// bound with the right sign and zero set (see distance()).
    bool exact() const;
    /// Signed distance in world units. For a non-similarity placement this is
    /// sigmaMin · d_local(M⁻¹p): 1-Lipschitz, the same sign and zero set as the true distance,
    /// and never larger in magnitude (a lower bound on |distance|).
    double distance(const glm::dvec3& world) const;
    /// World-space bounds (infinite for unbounded primitives).
    Bounds bounds() const;
    /// The primitive's scene type name ("sphere", "quadric", ...).
    const char* typeName() const;
};

enum class CsgOp { Union, Intersection, Difference };

/// The smooth minimum of the scene format: h = max(k − |a − b|, 0)/k,
/// smin(a, b) = min(a, b) − h²·k/4; k = 0 is min(a, b).
inline double smoothMin(double a, double b, double k)
{
    if (k <= 0) return std::min(a, b);
    const double h = std::max(k - std::abs(a - b), 0.0) / k;
    return std::min(a, b) - h * h * k * 0.25;
}
/// smax(a, b) = −smin(−a, −b).
inline double smoothMax(double a, double b, double k) { return -smoothMin(-a, -b, k); }

/// Combines two values as the CSG op does: union smin(a,b), intersection smax(a,b),
/// difference smax(a, −b).
inline double combine(CsgOp op, double a, double b, double k)
{
    switch (op) {
    case CsgOp::Union: return smoothMin(a, b, k);
    case CsgOp::Intersection: return smoothMax(a, b, k);
    case CsgOp::Difference: return smoothMax(a, -b, k);
    }
    return a;
}

/// A node of the compiled tree.
struct Shape {
    /// A leaf, a CSG node over `children` (≥ 2; difference = first minus all others), a
    /// level-set operation (offset, shell, open, close, smooth; level_set_ops.h) of its one child,
    /// or a warp (twist, bend, taper, elongate; warp.h) of its one child, which is compiled in the
    /// warp's own frame (Warp::toWorld), not in world space.
    std::variant<CsgOp, PlacedPrimitive, LevelSetOp, Warp> node;
    std::vector<Shape> children;
    /// Smooth blend radius k (world units, ≥ 0) of a CSG node; 0 is sharp.
    double blend = 0;
    /// JSON pointer of the scene node this came from (for messages); may be empty.
    std::string pointer;

    bool isLeaf() const { return std::holds_alternative<PlacedPrimitive>(node); }
    const PlacedPrimitive& leaf() const { return std::get<PlacedPrimitive>(node); }
    CsgOp op() const { return std::get<CsgOp>(node); }
    bool isLevelSetOp() const { return std::holds_alternative<LevelSetOp>(node); }
    const LevelSetOp& levelSetOp() const { return std::get<LevelSetOp>(node); }
    bool isWarp() const { return std::holds_alternative<Warp>(node); }
    const Warp& warp() const { return std::get<Warp>(node); }
    bool isCsg() const { return std::holds_alternative<CsgOp>(node); }

    /// The analytic field: exact distance at leaves, combined by (smooth) min/max. For sharp CSG
    /// this is the lab's min/max field, which is a distance bound, not the exact distance, near
    /// the intersection curves. A level-set operation gives its child's field minus d (offset),
    /// |child| − t/2 (shell), or the child's field (open, close, smooth: an approximation; the
    /// build computes these on grids). A warp gives Warp::evaluate() of its child's field.
    double evaluate(const glm::dvec3& world) const;
    /// Conservative world bounds of the solid (difference: the first child's bounds;
    /// intersection: the intersection of the children's; union: their union), grown by the
    /// blend radius where smooth CSG can add material.
    Bounds bounds() const;
    /// True when some leaf is not exact (a non-similarity placement) or some CSG node is smooth:
    /// the build then redistances that part. False means the composed grid is a valid level set
    /// as it is (level-set operations always return exact distances: false for them; warps:
    /// Warp::needsRedistance()).
    bool needsRedistance() const;
    /// Number of leaves.
    std::size_t leafCount() const;
};

} // namespace lskit

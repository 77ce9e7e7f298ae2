// SPDX-License-Identifier: Apache-2.0
// lskit/profile.h — 2-D profiles and the solids made from them: extrusions and revolutions.
//
// A Profile is a small tree of 2-D shapes in a plane with coordinates (u, v): circles, rounded
// rectangles, ellipses and simple polygons, combined by union / intersection / difference with an
// optional smooth blend, each node placed by a 2-D similarity (scale, then rotate counter-
// clockwise in degrees, then translate). distance() is the signed distance in the plane (profile
// units, negative inside).
//
// Exactness, as for the 3-D shapes (shape.h): every leaf is the exact 2-D signed distance (the
// ellipse by the same closest-point solver as the quadrics, quadric.h); a similarity keeps it
// exact; sharp 2-D CSG gives the min/max field, exact outside a union and inside an intersection
// (the lab's convention, which the 3-D sharp CSG follows too, and never redistanced); a smooth
// blend is only a 1-Lipschitz bound, so exact() is false and the build redistances the solid.
//
// Extrusion and Revolution are leaf primitives (primitives.h style: distance() and bounds() in
// their own frame, placed by PlacedPrimitive). Their 3-D distance is computed from the profile's
// 2-D distance in closed form and is exact wherever the profile's distance is:
//  - Extrusion: the profile in the x–y plane (u = x, v = y) from z = −h/2 to h/2; with
//    d = profile(x, y) and e = |z| − h/2, distance = |(max(d,0), max(e,0))| + min(max(d,e), 0).
//  - Revolution: the profile's plane revolved about z, u = √(x²+y²) − offset, v = z; distance =
//    profile(u, v) (the nearest point of a solid of revolution lies in the point's meridian
//    plane). A profile that crosses the axis (some u < −offset) is revolved with its mirror image
//    across the axis: distance = min(profile(ρ − o, z), profile(−ρ − o, z)), a sharp union, exact
//    outside; inside the overlap it is a bound, so such a revolution reports exact() false and is
//    redistanced. A profile whose least u is exactly −offset (an edge lying on the axis) has a
//    spurious zero on the axis: the scene parser rejects it (let it cross the axis instead).
#pragma once

#include "lskit/bounds.h"
#include "lskit/quadric.h"

#include <glm/glm.hpp>

#include <memory>
#include <optional>
#include <vector>

namespace lskit {

/// A 2-D box (min, max) in profile units; empty when any min > max.
struct Bounds2 {
    glm::dvec2 min{std::numeric_limits<double>::infinity()};
    glm::dvec2 max{-std::numeric_limits<double>::infinity()};
    bool isEmpty() const { return min.x > max.x || min.y > max.y; }
};

/// A 2-D similarity: p_parent = translate + scale · R(rotate) · p_local.
struct Similarity2 {
    glm::dvec2 translate{0.0};
    double rotateDegrees = 0;
    double scale = 1;  ///< > 0
};

/// One node of a profile tree. Build leaves with the static constructors (they validate their
/// parameters and throw InvalidShape naming the parameter) and combine them with combined().
class Profile {
public:
    enum class Kind { Circle, Rectangle, Ellipse, Polygon, Union, Intersection, Difference };

    /// Circle of `radius` (> 0) about `center`.
    static Profile circle(double radius, const glm::dvec2& center = glm::dvec2(0.0));
    /// Rectangle of full extents `size` (> 0) about `center`, corners rounded by `rounding`
    /// (0 ≤ rounding ≤ half the smaller extent) while the outer size stays `size`.
    static Profile rectangle(const glm::dvec2& size, const glm::dvec2& center = glm::dvec2(0.0),
                             double rounding = 0);
    /// Axis-aligned ellipse with semi-axes `radii` (> 0) about `center`: exact distance.
    static Profile ellipse(const glm::dvec2& radii, const glm::dvec2& center = glm::dvec2(0.0));
    /// Simple polygon (≥ 3 points, either winding, no repeated consecutive point, no two edges
    /// crossing or touching except neighbours at their shared vertex). Throws InvalidShape naming
    /// the first offending edges otherwise. Distance: the nearest edge, sign by crossing parity.
    static Profile polygon(std::vector<glm::dvec2> points);
    /// CSG over ≥ 2 children (difference: the first minus the others) with smooth blend radius
    /// k ≥ 0 (profile units; 0 is sharp), the combination of shape.h's combine().
    static Profile combined(Kind op, std::vector<Profile> children, double blend = 0);

    /// This node placed by `t` (composed after any placement it already has).
    Profile placed(const Similarity2& t) const;

    /// Signed distance in the profile's plane (profile units, negative inside); see the file
    /// comment for when it is exact.
    double distance(const glm::dvec2& p) const;
    /// Conservative bounds (a smooth union grows by k/4).
    Bounds2 bounds() const;
    /// True when distance() is the exact signed distance wherever the 3-D sharp-CSG convention
    /// holds: false when some node has a smooth blend.
    bool exact() const;
    Kind kind() const { return mKind; }

private:
    Kind mKind = Kind::Circle;
    // Placement: local = invRot · (p − translate) / scale; distance scales by `scale`.
    glm::dvec2 mTranslate{0.0};
    glm::dmat2 mInvRot{1.0};
    glm::dmat2 mRot{1.0};
    double mScale = 1;
    bool mPlaced = false;
    // Leaf parameters.
    glm::dvec2 mCenter{0.0}, mHalf{0.5};
    double mRadius = 1, mRounding = 0;
    std::shared_ptr<const Quadric> mEllipse;
    std::shared_ptr<const std::vector<glm::dvec2>> mPoints;
    // CSG.
    std::vector<Profile> mChildren;
    double mBlend = 0;

    double localDistance(const glm::dvec2& q) const;
    Bounds2 localBounds() const;
};

/// The profile in the x–y plane extruded from z = −height/2 to height/2 (height > 0).
struct Extrusion {
    std::shared_ptr<const Profile> profile;
    double height = 1;

    Extrusion(Profile p, double height);
    double distance(const glm::dvec3& p) const
    {
        const double d = profile->distance(glm::dvec2(p.x, p.y));
        const double e = std::abs(p.z) - 0.5 * height;
        return std::hypot(std::max(d, 0.0), std::max(e, 0.0)) + std::min(std::max(d, e), 0.0);
    }
    Bounds bounds() const { return mBounds; }
    bool exact() const { return profile->exact(); }

private:
    Bounds mBounds;
};

/// The profile's (u, v) plane revolved about the z axis: u = √(x² + y²) − offset, v = z.
struct Revolution {
    std::shared_ptr<const Profile> profile;
    double offset = 0;
    /// True when the profile crosses the axis (some u < −offset): see the file comment.
    bool crossesAxis = false;

    /// Throws InvalidShape when the profile's least u equals −offset (an edge on the axis, to a
    /// relative 1e-9 of the profile's size) or the whole profile lies across the axis (max u ≤
    /// −offset: nothing to revolve).
    Revolution(Profile p, double offset);
    double distance(const glm::dvec3& p) const
    {
        const double rho = std::sqrt(p.x * p.x + p.y * p.y);
        const double d = profile->distance(glm::dvec2(rho - offset, p.z));
        return crossesAxis ? std::min(d, profile->distance(glm::dvec2(-rho - offset, p.z))) : d;
    }
    Bounds bounds() const { return mBounds; }
    bool exact() const { return profile->exact() && !crossesAxis; }

private:
    Bounds mBounds;
};

} // namespace lskit

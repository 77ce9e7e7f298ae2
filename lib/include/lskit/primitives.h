// SPDX-License-Identifier: Apache-2.0
// lskit/primitives.h — the primitive shapes as small value types.
//
// Each primitive knows its exact signed distance (world units, negative inside, zero on the
// surface, 1-Lipschitz) and its bounds. Constructors validate their parameters and throw
// InvalidShape with a message naming the parameter. distance() is inline: the rasterizer calls
// it for every voxel near the surface.
#pragma once

#include "lskit/bounds.h"

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>

namespace lskit {

/// Sphere of `radius` around `center`.
struct Sphere {
    glm::dvec3 center{0.0};
    double radius = 1;

    Sphere(double radius, const glm::dvec3& center = glm::dvec3(0.0));
    double distance(const glm::dvec3& p) const { return glm::length(p - center) - radius; }
    Bounds bounds() const { return {center - radius, center + radius}; }
};

/// Axis-aligned box of full extents `size` around `center`, edges and corners rounded with
/// radius `rounding` (0 ≤ rounding ≤ half the smallest extent) while the outer size stays `size`.
struct Box {
    glm::dvec3 center{0.0};
    glm::dvec3 halfSize{0.5};
    double rounding = 0;

    Box(const glm::dvec3& size, const glm::dvec3& center = glm::dvec3(0.0), double rounding = 0);
    double distance(const glm::dvec3& p) const
    {
        const glm::dvec3 q = glm::abs(p - center) - (halfSize - rounding);
        const double outside = glm::length(glm::max(q, 0.0));
        const double inside = std::min(std::max(q.x, std::max(q.y, q.z)), 0.0);
        return outside + inside - rounding;
    }
    Bounds bounds() const { return {center - halfSize, center + halfSize}; }
};

/// Torus around the z axis, centred at the origin: the tube of radius `minorRadius` around the
/// circle of radius `majorRadius` in the xy plane. Requires minorRadius < majorRadius (a ring
/// torus; horn and spindle tori have no exact closed-form distance inside).
struct Torus {
    double majorRadius = 1, minorRadius = 0.25;

    Torus(double majorRadius, double minorRadius);
    double distance(const glm::dvec3& p) const
    {
        const double rho = std::sqrt(p.x * p.x + p.y * p.y) - majorRadius;
        return std::sqrt(rho * rho + p.z * p.z) - minorRadius;
    }
    Bounds bounds() const
    {
        const double r = majorRadius + minorRadius;
        return {glm::dvec3(-r, -r, -minorRadius), glm::dvec3(r, r, minorRadius)};
    }
};

/// Capped cylinder of `radius`, axis z, centred at the origin, from z = −height/2 to +height/2.
struct Cylinder {
    double radius = 1, height = 1;

    Cylinder(double radius, double height);
    double distance(const glm::dvec3& p) const
    {
        const double dr = std::sqrt(p.x * p.x + p.y * p.y) - radius;
        const double dz = std::abs(p.z) - 0.5 * height;
        const double outside = std::hypot(std::max(dr, 0.0), std::max(dz, 0.0));
        return outside + std::min(std::max(dr, dz), 0.0);
    }
    Bounds bounds() const
    {
        return {glm::dvec3(-radius, -radius, -0.5 * height), glm::dvec3(radius, radius, 0.5 * height)};
    }
};

/// All points within `radius` of the segment from `a` to `b` (a sphere when a == b).
struct Capsule {
    glm::dvec3 a{0.0}, b{0.0, 0.0, 1.0};
    double radius = 0.25;

    Capsule(const glm::dvec3& a, const glm::dvec3& b, double radius);
    double distance(const glm::dvec3& p) const
    {
        const glm::dvec3 ab = b - a, ap = p - a;
        const double len2 = glm::dot(ab, ab);
        const double t = len2 > 0 ? std::clamp(glm::dot(ap, ab) / len2, 0.0, 1.0) : 0.0;
        return glm::length(ap - t * ab) - radius;
    }
    Bounds bounds() const { return {glm::min(a, b) - radius, glm::max(a, b) + radius}; }
};

/// Solid cone, axis z: base disc of `radius` at z = 0, apex at z = `height`.
/// The distance is the exact 2-D distance, in the meridian half-plane (ρ = √(x²+y²), z), to the
/// triangle (0,0), (radius,0), (0,height).
struct Cone {
    double radius = 1, height = 1;

    Cone(double radius, double height);
    double distance(const glm::dvec3& p) const
    {
        const double rho = std::sqrt(p.x * p.x + p.y * p.y), z = p.z;
        // Base segment (0,0)–(radius,0).
        const double bx = rho - std::min(rho, radius);
        const double dBase2 = bx * bx + z * z;
        // Slanted segment (radius,0)–(0,height).
        const double ex = -radius, ez = height; // edge vector from (radius, 0)
        const double t = std::clamp(((rho - radius) * ex + z * ez) / (ex * ex + ez * ez), 0.0, 1.0);
        const double sx = rho - (radius + t * ex), sz = z - t * ez;
        const double dSlant2 = sx * sx + sz * sz;
        const double d = std::sqrt(std::min(dBase2, dSlant2));
        const bool inside = z > 0 && rho * height + z * radius < radius * height;
        return inside ? -d : d;
    }
    Bounds bounds() const
    {
        return {glm::dvec3(-radius, -radius, 0.0), glm::dvec3(radius, radius, height)};
    }
};

/// The half-space normal·x + offset < 0 (unbounded). Stored normalised, so distance() is exact.
struct HalfSpace {
    glm::dvec3 normal{0.0, 0.0, 1.0};
    double offset = 0;

    HalfSpace(const glm::dvec3& normal, double offset);
    double distance(const glm::dvec3& p) const { return glm::dot(normal, p) + offset; }
    Bounds bounds() const { return Bounds::infinite(); }
};

} // namespace lskit

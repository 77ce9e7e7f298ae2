// SPDX-License-Identifier: Apache-2.0
#include "lskit/primitives.h"

#include "lskit/error.h"

#include <sstream>
#include <string>

namespace lskit {

namespace {

void requirePositive(const char* name, double v)
{
    if (!std::isfinite(v) || !(v > 0)) {
        std::ostringstream s;
        s << name << " must be a finite number > 0, got " << v;
        throw InvalidShape(s.str());
    }
}

void requireFinite(const char* name, const glm::dvec3& v)
{
    if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
        throw InvalidShape(std::string(name) + " must be finite");
}

} // namespace

Sphere::Sphere(double r, const glm::dvec3& c) : center(c), radius(r)
{
    requirePositive("radius", r);
    requireFinite("center", c);
}

Box::Box(const glm::dvec3& size, const glm::dvec3& c, double r) : center(c), halfSize(0.5 * size), rounding(r)
{
    requirePositive("size[0]", size.x);
    requirePositive("size[1]", size.y);
    requirePositive("size[2]", size.z);
    requireFinite("center", c);
    const double maxRounding = std::min(halfSize.x, std::min(halfSize.y, halfSize.z));
    if (!std::isfinite(r) || r < 0 || r > maxRounding) {
        std::ostringstream s;
        s << "rounding must be between 0 and half the smallest size (" << maxRounding << "), got " << r;
        throw InvalidShape(s.str());
    }
}

Torus::Torus(double major, double minor) : majorRadius(major), minorRadius(minor)
{
    requirePositive("major_radius", major);
    requirePositive("minor_radius", minor);
    if (!(minor < major)) {
        std::ostringstream s;
        s << "minor_radius (" << minor << ") must be smaller than major_radius (" << major << ")";
        throw InvalidShape(s.str());
    }
}

Cylinder::Cylinder(double r, double h) : radius(r), height(h)
{
    requirePositive("radius", r);
    requirePositive("height", h);
}

Capsule::Capsule(const glm::dvec3& a_, const glm::dvec3& b_, double r) : a(a_), b(b_), radius(r)
{
    requireFinite("a", a_);
    requireFinite("b", b_);
    requirePositive("radius", r);
}

Cone::Cone(double r, double h) : radius(r), height(h)
{
    requirePositive("radius", r);
    requirePositive("height", h);
}

HalfSpace::HalfSpace(const glm::dvec3& n, double off)
{
    requireFinite("normal", n);
    if (!std::isfinite(off)) throw InvalidShape("offset must be finite");
    // Scale by the largest component first so that the length neither overflows nor underflows.
    const double m = std::max(std::abs(n.x), std::max(std::abs(n.y), std::abs(n.z)));
    if (!(m > 0)) throw InvalidShape("normal must be non-zero");
    const glm::dvec3 u = n / m;
    const double len = glm::length(u);
    normal = u / len;
    offset = (off / m) / len;
    if (!std::isfinite(offset)) throw InvalidShape("offset is too large for the normal's magnitude");
}

} // namespace lskit

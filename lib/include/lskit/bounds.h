// SPDX-License-Identifier: Apache-2.0
// lskit/bounds.h — axis-aligned boxes in world space.
#pragma once

#include <glm/glm.hpp>

#include <algorithm>
#include <limits>

namespace lskit {

/// An axis-aligned box [min, max] in world units. A box with any min > max is empty; an
/// unbounded shape reports the infinite box (±infinity on every axis).
struct Bounds {
    glm::dvec3 min{std::numeric_limits<double>::infinity()};
    glm::dvec3 max{-std::numeric_limits<double>::infinity()};

    static Bounds infinite()
    {
        const double inf = std::numeric_limits<double>::infinity();
        return {glm::dvec3(-inf), glm::dvec3(inf)};
    }
    static Bounds empty() { return {}; }

    bool isEmpty() const { return min.x > max.x || min.y > max.y || min.z > max.z; }
    /// True when every coordinate is finite (the box is bounded and not empty).
    bool isFinite() const
    {
        return !isEmpty() && std::isfinite(min.x) && std::isfinite(min.y) && std::isfinite(min.z)
               && std::isfinite(max.x) && std::isfinite(max.y) && std::isfinite(max.z);
    }
    glm::dvec3 extent() const { return max - min; }

    /// Grows the box by `r` world units on every side.
    Bounds expanded(double r) const { return isEmpty() ? *this : Bounds{min - r, max + r}; }

    Bounds united(const Bounds& o) const { return {glm::min(min, o.min), glm::max(max, o.max)}; }
    Bounds intersected(const Bounds& o) const { return {glm::max(min, o.min), glm::min(max, o.max)}; }
};

} // namespace lskit

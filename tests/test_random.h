// SPDX-License-Identifier: Apache-2.0
// Seeded random numbers for the tests: uniform doubles, points, unit vectors and rotations, the
// same sequence on every machine (std::mt19937_64 with explicit conversions, no distributions).
#pragma once

#include <glm/glm.hpp>

#include <cmath>
#include <cstdint>
#include <random>

namespace lskit_test {

struct Rng {
    std::mt19937_64 eng;
    explicit Rng(std::uint64_t seed) : eng(seed) {}
    /// Uniform in [0, 1), 53 random bits.
    double uni() { return double(eng() >> 11) * 0x1.0p-53; }
    double uni(double a, double b) { return a + (b - a) * uni(); }
    /// Uniform in the cube [−h, h]³.
    glm::dvec3 box(double h) { return glm::dvec3(uni(-h, h), uni(-h, h), uni(-h, h)); }
    /// A unit vector, uniform on the sphere (rejection from the cube).
    glm::dvec3 unit()
    {
        for (;;) {
            const glm::dvec3 v = box(1.0);
            const double l = glm::length(v);
            if (l > 0.1 && l <= 1.0) return v / l;
        }
    }
};

/// A uniformly random rotation, from a unit quaternion drawn by rejection from [−1, 1]⁴.
inline glm::dmat3 randomRotation(Rng& r)
{
    double q[4];
    for (;;) {
        double n = 0.0;
        for (double& c : q) {
            c = r.uni(-1.0, 1.0);
            n += c * c;
        }
        if (n > 0.01 && n <= 1.0) {
            n = std::sqrt(n);
            for (double& c : q) c /= n;
            break;
        }
    }
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    glm::dmat3 R;
    R[0] = glm::dvec3(1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y));
    R[1] = glm::dvec3(2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x));
    R[2] = glm::dvec3(2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y));
    return R;
}

} // namespace lskit_test

// SPDX-License-Identifier: Apache-2.0
#include "lskit/sphere_set.h"

#include "lskit/error.h"

#include <limits>

namespace lskit {

SphereSet::SphereSet(std::vector<Sphere> s, std::string src) : source(std::move(src))
{
    if (s.empty()) throw InvalidShape("a sphere set needs at least one sphere");
    for (const Sphere& sp : s) mBounds = mBounds.united(sp.bounds());
    spheres = std::make_shared<const std::vector<Sphere>>(std::move(s));
}

double SphereSet::distance(const glm::dvec3& p) const
{
    double d = std::numeric_limits<double>::infinity();
    for (const Sphere& s : *spheres) d = std::min(d, s.distance(p));
    return d;
}

} // namespace lskit

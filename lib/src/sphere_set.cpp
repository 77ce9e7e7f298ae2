// SPDX-License-Identifier: Apache-2.0
#include "lskit/sphere_set.h"

#include "lskit/error.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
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
    const std::vector<Sphere>& all = *spheres;
    auto minOver = [&](std::size_t begin, std::size_t end, double d) {
        for (std::size_t i = begin; i < end; ++i) d = std::min(d, all[i].distance(p));
        return d;
    };
    const double inf = std::numeric_limits<double>::infinity();
    // Large sets (point clouds: a shard plan or an estimate evaluates the field at a few hundred
    // points) are split over the threads; the minimum is exact, so the value does not depend on
    // the split.
    constexpr std::size_t kSerial = std::size_t(1) << 16;
    if (all.size() <= kSerial) return minOver(0, all.size(), inf);
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, all.size(), kSerial / 4), inf,
        [&](const tbb::blocked_range<std::size_t>& r, double d) { return minOver(r.begin(), r.end(), d); },
        [](double a, double b) { return std::min(a, b); });
}

} // namespace lskit

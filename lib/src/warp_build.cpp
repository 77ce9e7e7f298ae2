// SPDX-License-Identifier: Apache-2.0
#include "warp_build.h"

#include "rasterize_kernel.h"

#include "lskit/redistance.h"

namespace lskit::detail {

namespace {

/// The rasterizer's function for a warp node: bandDistance() divides by the Lipschitz bound over
/// the ball the culling asks about (see warp.h), operator() is the node's field.
struct WarpedField {
    const Shape& s;
    double operator()(const glm::dvec3& p) const { return s.evaluate(p); }
    double bandDistance(const glm::dvec3& p, double band) const
    {
        const Shape& c = s.children.front();
        return s.warp().bandValue(p, band, [&c](const glm::dvec3& q) { return c.evaluate(q); });
    }
};

} // namespace

openvdb::FloatGrid::Ptr buildWarp(const Shape& s, const RasterSettings& settings,
                                  const std::function<void(double)>& progress)
{
    const WarpedField f{s};
    openvdb::FloatGrid::Ptr g = rasterizeFunction(f, s.bounds(), settings);
    if (s.warp().needsRedistance())
        redistanceToField(*g, [&s](const glm::dvec3& x) { return s.evaluate(x); }, settings.halfWidth,
                          settings.interrupted, progress);
    else if (progress)
        progress(1.0);
    return g;
}

} // namespace lskit::detail

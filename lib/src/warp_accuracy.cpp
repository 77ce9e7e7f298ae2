// SPDX-License-Identifier: Apache-2.0
#include "lskit/warp_accuracy.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/operators.h"
#include "lskit/primitives.h"
#include "lskit/scene.h"

#include <glm/glm.hpp>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <sstream>

namespace lskit {

namespace {

constexpr double kPi = 3.14159265358979323846;

openvdb::FloatGrid::Ptr build(const std::string& shape, double vs, double halfWidth)
{
    std::ostringstream t;
    t.precision(17);
    t << R"({"lskit": 1, "voxel_size": )" << vs << R"(, "half_width": )" << halfWidth << R"(, "shape": )" << shape
      << "}";
    return buildScene(parseScene(t.str(), "warp_accuracy.json"));
}

openvdb::FloatGrid::Ptr meanCurvature(const openvdb::FloatGrid& g)
{
    return openvdb::gridPtrCast<openvdb::FloatGrid>(computeOperator(g, Operator::MeanCurvature));
}

glm::dvec3 worldOf(const openvdb::FloatGrid& g, const openvdb::Coord& c)
{
    const openvdb::Vec3d w = g.indexToWorld(c);
    return {w.x(), w.y(), w.z()};
}

/// Running max and RMS of |a − b|.
struct Norms {
    std::size_t n = 0;
    double max = 0, sum2 = 0;
    void add(double e)
    {
        max = std::max(max, std::abs(e));
        sum2 += e * e;
        ++n;
    }
    double rms() const { return n ? std::sqrt(sum2 / double(n)) : 0; }
};

/// One case's row: the distance and curvature norms against `reference`.
WarpAccuracy result(const std::string& warp, const std::string& shapeName, const std::string& reference, double vs,
                    const Norms& d, const Norms& h, double curvatureScale)
{
    WarpAccuracy r;
    r.warp = warp;
    r.shape = shapeName;
    r.reference = reference;
    r.voxelSize = vs;
    r.distanceVoxels = d.n;
    r.distanceMax = d.max;
    r.distanceRms = d.rms();
    r.curvatureVoxels = h.n;
    r.curvatureMax = h.max;
    r.curvatureRms = h.rms();
    r.curvatureScale = curvatureScale;
    return r;
}

/// A case with a closed-form reference: `exact(p)` the signed distance (or NaN where not
/// compared), `curvature(p, φ)` the mean curvature of the level set through p (or NaN where not
/// compared).
WarpAccuracy closedForm(const std::string& warp, const std::string& shapeName, const std::string& reference,
                        const std::string& scene, double vs, const std::function<double(const glm::dvec3&)>& exact,
                        const std::function<double(const glm::dvec3&, double)>& curvature)
{
    const auto g = build(scene, vs, 3);
    const auto H = meanCurvature(*g);
    Norms d, h;
    double scale = 0;
    for (auto it = g->cbeginValueOn(); it; ++it) {
        const glm::dvec3 p = worldOf(*g, it.getCoord());
        const double e = exact(p);
        if (std::isnan(e)) continue;
        d.add((*it - e) / vs);
    }
    auto hacc = H->getConstAccessor();
    for (auto it = g->cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < vs)) continue;
        float hv;
        if (!hacc.probeValue(it.getCoord(), hv)) continue;
        const double ref = curvature(worldOf(*g, it.getCoord()), *it);
        if (std::isnan(ref)) continue;
        h.add(hv - ref);
        scale = std::max(scale, std::abs(ref));
    }
    return result(warp, shapeName, reference, vs, d, h, scale);
}

/// A case against the same scene at h/4 (band ±6 fine voxels, 1.5 coarse voxels: enough for the
/// fine H at 4 fine voxels from the surface, whose stencil reaches √2 fine voxels); `awayFromEdges`
/// selects the voxels where H is compared.
WarpAccuracy fineReference(const std::string& warp, const std::string& shapeName, const std::string& scene, double vs,
                           const std::function<bool(const glm::dvec3&)>& awayFromEdges)
{
    const auto g = build(scene, vs, 3);
    const auto fine = build(scene, vs / 4, 6);
    const auto H = meanCurvature(*g), Hf = meanCurvature(*fine);
    auto facc = fine->getConstAccessor();
    auto hacc = H->getConstAccessor();
    auto hfacc = Hf->getConstAccessor();
    Norms d, h;
    double scale = 0;
    for (auto it = g->cbeginValueOn(); it; ++it) {
        const openvdb::Coord c = it.getCoord(), cf(4 * c.x(), 4 * c.y(), 4 * c.z());
        float ref;
        if (std::abs(*it) < 1.5 * vs && facc.probeValue(cf, ref)) d.add((*it - ref) / vs);
        if (!(std::abs(*it) < vs) || !awayFromEdges(worldOf(*g, c))) continue;
        float hv, hf;
        if (!hacc.probeValue(c, hv) || !hfacc.probeValue(cf, hf)) continue;
        h.add(hv - hf);
        scale = std::max(scale, std::abs(double(hf)));
    }
    return result(warp, shapeName, "the same scene at h/4", vs, d, h, scale);
}

} // namespace

std::vector<WarpAccuracy> measureWarpAccuracy(double vs)
{
    if (!(vs > 0 && vs <= 0.05))
        throw InputError("warp accuracy: the voxel size must be > 0 and <= 0.05 (world units), got " + std::to_string(vs));
    const double nan = std::nan("");
    const double m = 4 * vs; // how far from an edge or rim H is compared
    std::vector<WarpAccuracy> out;

    // A cylinder twisted about its own axis is the cylinder.
    {
        const double R = 0.25, hh = 0.3;
        const Cylinder cyl(R, 2 * hh);
        out.push_back(closedForm(
            "twist 150°/unit", "cylinder r=0.25 h=0.6", "closed form: the cylinder",
            R"({"type": "twist", "angle": 150, "child": {"type": "cylinder", "radius": 0.25, "height": 0.6}})", vs,
            [&](const glm::dvec3& p) { return cyl.distance(p); },
            [&](const glm::dvec3& p, double) {
                const double rho = std::hypot(p.x, p.y);
                return std::abs(p.z) < hh - m && std::abs(rho - R) < vs ? 1 / (2 * rho) : nan;
            }));
    }
    // A box bent about (0, R, 0): in polar coordinates (ρ, θ) about the centre line its section
    // is the rectangle ρ − R ∈ [−hy, hy], z ∈ [−hz, hz] over |θ| ≤ hx/R. Compared where the end
    // faces (θ = ±hx/R) are farther than the band and the stencil (6 voxels at the inner radius).
    {
        const double R = 0.8, hx = 0.6, hy = 0.25, hz = 0.25;
        const double thetaMax = hx / R - 6 * vs / (R - hy);
        auto polar = [=](const glm::dvec3& p, double& u, double& rho) {
            rho = std::hypot(p.x, R - p.y);
            u = rho - R;
            return std::abs(std::atan2(p.x, R - p.y)) < thetaMax;
        };
        out.push_back(closedForm(
            "bend radius 0.8", "box 1.2×0.5×0.5", "closed form: flat z faces, cylinders about the centre line",
            R"({"type": "bend", "radius": 0.8, "child": {"type": "box", "size": [1.2, 0.5, 0.5]}})", vs,
            [=](const glm::dvec3& p) {
                double u, rho;
                if (!polar(p, u, rho)) return nan;
                const glm::dvec2 q(std::abs(u) - hy, std::abs(p.z) - hz);
                return glm::length(glm::max(q, 0.0)) + std::min(std::max(q.x, q.y), 0.0);
            },
            [=](const glm::dvec3& p, double) {
                double u, rho;
                if (!polar(p, u, rho)) return nan;
                if (std::abs(std::abs(p.z) - hz) < vs && std::abs(u) < hy - m) return 0.0; // a flat face
                if (std::abs(std::abs(u) - hy) < vs && std::abs(p.z) < hz - m)
                    return u > 0 ? 1 / (2 * rho) : -1 / (2 * rho); // outer convex, inner concave
                return nan;
            }));
    }
    // A box twisted by 90° over its height: helicoidal faces, against the fine build. A voxel is
    // near an edge when, in the child's frame, a second face is within m of it.
    {
        const double a = 112.5 * kPi / 180;
        const glm::dvec3 half(0.25, 0.15, 0.4);
        out.push_back(fineReference(
            "twist 112.5°/unit (90° over the height)", "box 0.5×0.3×0.8",
            R"({"type": "twist", "angle": 112.5, "child": {"type": "box", "size": [0.5, 0.3, 0.8]}})", vs,
            [=](const glm::dvec3& p) {
                const double t = -a * p.z, c = std::cos(t), s = std::sin(t);
                const glm::dvec3 q(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
                double d[3];
                for (int i = 0; i < 3; ++i) d[i] = std::abs(q[i]) - half[i];
                std::sort(d, d + 3);
                return d[1] < -m;
            }));
    }
    return out;
}

} // namespace lskit

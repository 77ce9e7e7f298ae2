// SPDX-License-Identifier: Apache-2.0
#include "lskit/level_set_ops_accuracy.h"

#include "lskit/build.h"
#include "lskit/level_set_ops.h"
#include "lskit/rasterize.h"
#include "lskit/scene.h"

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <sstream>

namespace lskit {

namespace {

using Exact = std::function<double(const glm::dvec3&)>;
/// Which voxels a case compares (all when empty).
using Where = std::function<bool(const glm::dvec3&, double value)>;

LevelSetOpAccuracy measure(const openvdb::FloatGrid& g, const Exact& exact, const Where& where = {})
{
    LevelSetOpAccuracy r;
    const double vs = g.voxelSize()[0];
    double sum = 0, sum2 = 0;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const openvdb::Vec3d w = g.transform().indexToWorld(it.getCoord());
        const glm::dvec3 p(w.x(), w.y(), w.z());
        if (where && !where(p, *it)) continue;
        const double e = std::abs(*it - exact(p)) / vs;
        r.maxError = std::max(r.maxError, e);
        sum += e;
        sum2 += e * e;
        ++r.voxels;
    }
    r.meanError = r.voxels ? sum / double(r.voxels) : 0;
    r.rmsError = r.voxels ? std::sqrt(sum2 / double(r.voxels)) : 0;
    r.voxelSize = vs;
    return r;
}

openvdb::FloatGrid::Ptr build(const std::string& shape, double vs)
{
    std::ostringstream t;
    t.precision(17);
    t << R"({"lskit": 1, "voxel_size": )" << vs << R"(, "shape": )" << shape << "}";
    return buildScene(parseScene(t.str(), "accuracy.json"));
}

double roundedBox(const glm::dvec3& p, const glm::dvec3& half, double r)
{
    const glm::dvec3 q = glm::abs(p) - half;
    return glm::length(glm::max(q, 0.0)) + std::min(std::max({q.x, q.y, q.z}), 0.0) - r;
}

void add(std::vector<LevelSetOpAccuracy>& out, LevelSetOpAccuracy r, const char* op, const char* shape,
         const char* path, const char* exact)
{
    r.operation = op;
    r.shape = shape;
    r.path = path;
    r.exact = exact;
    out.push_back(std::move(r));
}

} // namespace

std::vector<LevelSetOpAccuracy> measureLevelSetOpAccuracy(double vs)
{
    std::vector<LevelSetOpAccuracy> out;
    const std::string sphere = R"({"type": "sphere", "radius": 0.5})";
    const std::string box = R"({"type": "box", "size": [0.6, 0.4, 0.3]})";
    auto sph = [](double R) { return [R](const glm::dvec3& p) { return glm::length(p) - R; }; };
    auto wall = [](double R, double h) { return [R, h](const glm::dvec3& p) { return std::abs(glm::length(p) - R) - h; }; };

    // Scene nodes.
    add(out, measure(*build(R"({"type": "offset", "distance": 0.1, "child": )" + sphere + "}", vs), sph(0.6)),
        "offset +0.1", "sphere r=0.5", "scene", "|p| − 0.6");
    add(out, measure(*build(R"({"type": "offset", "distance": -0.1, "child": )" + sphere + "}", vs), sph(0.4)),
        "offset −0.1", "sphere r=0.5", "scene", "|p| − 0.4");
    add(out, measure(*build(R"({"type": "offset", "distance": 0.1, "child": )" + box + "}", vs),
                     [](const glm::dvec3& p) { return roundedBox(p, {0.3, 0.2, 0.15}, 0.1); }),
        "offset +0.1", "box 0.6×0.4×0.3", "scene", "rounded box, radius 0.1");
    add(out, measure(*build(R"({"type": "offset", "distance": -0.05, "child": )" + box + "}", vs),
                     [](const glm::dvec3& p) { return roundedBox(p, {0.25, 0.15, 0.1}, 0); }),
        "offset −0.05", "box 0.6×0.4×0.3", "scene", "box 0.5×0.3×0.2 (sharp edges)");
    add(out, measure(*build(R"({"type": "offset", "distance": 0.1, "child": {"type": "intersection", "children": [)" +
                                box + R"(, {"type": "sphere", "radius": 5}]}})", vs),
                     [](const glm::dvec3& p) { return roundedBox(p, {0.3, 0.2, 0.15}, 0.1); }),
        "offset +0.1", "box ∩ big sphere (sharp CSG)", "scene", "rounded box, radius 0.1");
    {
        // Erosion of the union of two unit spheres at x = ∓0.5 by 0.15: inside, D_U + r; on the
        // plane x = 0 near the inner crease circle, the distance to the torus of radius r around it.
        const double h = 0.5, R = 1, r = 0.15, rho = std::sqrt(R * R - h * h);
        auto circle = [rho](const glm::dvec3& p) { return std::hypot(p.x, std::hypot(p.y, p.z) - rho); };
        auto dU = [=](const glm::dvec3& p) {
            double best = 1e9;
            for (double cx : {-h, h}) {
                const glm::dvec3 c(cx, 0, 0);
                const glm::dvec3 foot = c + R * glm::normalize(p - c);
                const bool exposed = glm::length(foot - glm::dvec3(-cx, 0, 0)) >= R;
                best = std::min(best, exposed ? R - glm::length(p - c) : circle(p));
            }
            return -best;
        };
        const auto g = build(R"({"type": "offset", "distance": -0.15, "child": {"type": "union", "children": [
            {"type": "sphere", "radius": 1, "center": [-0.5, 0, 0]}, {"type": "sphere", "radius": 1, "center": [0.5, 0, 0]}]}})",
                             vs);
        add(out, measure(*g, [=](const glm::dvec3& p) { return dU(p) + r; }, [](const glm::dvec3&, double v) { return v < 0; }),
            "offset −0.15 (inside)", "union of two unit spheres", "scene", "D_union + 0.15");
        const double half = 0.5 * vs;
        add(out,
            measure(*g, [=](const glm::dvec3& p) { return r - circle(p); },
                    [=](const glm::dvec3& p, double v) { return v >= 0 && std::abs(p.x) < half && std::hypot(p.y, p.z) < rho; }),
            "offset −0.15 (crease)", "union of two unit spheres", "scene", "0.15 − distance to the crease circle");
    }
    add(out, measure(*build(R"({"type": "shell", "thickness": 0.1, "child": )" + sphere + "}", vs), wall(0.5, 0.05)),
        "shell 0.1", "sphere r=0.5", "scene", "||p| − 0.5| − 0.05");
    add(out, measure(*build(R"({"type": "open", "radius": 0.06, "child": )" + sphere + "}", vs), sph(0.5)),
        "open 0.06", "sphere r=0.5", "scene", "|p| − 0.5");
    add(out, measure(*build(R"({"type": "close", "radius": 0.06, "child": )" + sphere + "}", vs), sph(0.5)),
        "close 0.06", "sphere r=0.5", "scene", "|p| − 0.5");

    // Grid operations (lskit filter) on the rasterized sphere.
    RasterSettings rs;
    rs.voxelSize = vs;
    const auto g = rasterize(PlacedPrimitive{Sphere(0.5), Affine()}, rs);
    add(out, measure(*offsetLevelSet(*g, 0.1), sph(0.6)), "offset +0.1", "sphere r=0.5", "grid", "|p| − 0.6");
    add(out, measure(*offsetLevelSet(*g, -0.1), sph(0.4)), "offset −0.1", "sphere r=0.5", "grid", "|p| − 0.4");
    add(out, measure(*shellLevelSet(*g, 0.1), wall(0.5, 0.05)), "shell 0.1", "sphere r=0.5", "grid", "||p| − 0.5| − 0.05");
    add(out, measure(*openLevelSet(*g, 0.06), sph(0.5)), "open 0.06", "sphere r=0.5", "grid", "|p| − 0.5");
    add(out, measure(*closeLevelSet(*g, 0.06), sph(0.5)), "close 0.06", "sphere r=0.5", "grid", "|p| − 0.5");
    return out;
}

} // namespace lskit

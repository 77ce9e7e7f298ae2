// SPDX-License-Identifier: Apache-2.0
// Preview pictures: ray tracing with OpenVDB's LevelSetRayIntersector (see render.h).
#include "lskit/render.h"
#include "lskit/sample.h"

#include "lskit/error.h"
#include "lskit/operators.h"

#include <openvdb/math/Ray.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/RayIntersector.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <sstream>

namespace lskit {

namespace {

using Vec3d = openvdb::Vec3d;

using Intersector = openvdb::tools::LevelSetRayIntersector<openvdb::FloatGrid>;

constexpr double kPi = 3.14159265358979323846;

double tanHalfFov(double fovDegrees) { return std::tan(0.5 * fovDegrees * kPi / 180.0); }

void checkFov(double fov)
{
    if (!(fov > 0 && fov < 170)) throw InputError("field of view must be in (0, 170) degrees, got " + std::to_string(fov));
}

/// Direction from the target towards the eye, and the world up, of a standard view.
void viewAxes(View view, Vec3d& towardsEye, Vec3d& up)
{
    switch (view) {
    case View::Front: towardsEye = Vec3d(0, -1, 0); up = Vec3d(0, 0, 1); break;
    case View::Side: towardsEye = Vec3d(1, 0, 0); up = Vec3d(0, 0, 1); break;
    case View::Top: towardsEye = Vec3d(0, 0, 1); up = Vec3d(0, 1, 0); break;
    case View::Iso:
    default: towardsEye = Vec3d(1, -1, 1); up = Vec3d(0, 0, 1); break;
    }
    towardsEye.normalize();
}

std::uint8_t toByte(double v) { return std::uint8_t(std::lround(std::clamp(v, 0.0, 255.0))); }

Rgb8 lerp(Rgb8 a, Rgb8 b, double t)
{
    return {toByte(a[0] + (b[0] - a[0]) * t), toByte(a[1] + (b[1] - a[1]) * t), toByte(a[2] + (b[2] - a[2]) * t)};
}

void checkLevelSetGrid(const openvdb::FloatGrid& g)
{
    const std::string name = g.getName().empty() ? std::string("(unnamed)") : g.getName();
    if (g.getGridClass() != openvdb::GRID_LEVEL_SET)
        throw InputError("grid \"" + name + "\" is not a level set (grid class "
                         + openvdb::GridBase::gridClassToString(g.getGridClass()) + ")");
    if (!g.hasUniformVoxels()) throw InputError("grid \"" + name + "\" has non-uniform voxels; cannot ray-trace it");
    if (g.activeVoxelCount() == 0) throw InputError("grid \"" + name + "\" is empty; nothing to render");
}

std::string formatLabel(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.4g", v);
    return buf;
}

/// Layout of the colour bar strip at the right edge.
struct BarLayout {
    int strip = 0; ///< width reserved at the right edge (0: no bar)
    int fontPx = 12, barWidth = 14, pad = 8, labelWidth = 0;
};

BarLayout barLayout(const RenderSettings& s, const std::array<double, 2>* range, const std::string& label)
{
    BarLayout b;
    if (s.color != ColorMode::Scalar || !s.colorBar) return b;
    b.fontPx = std::clamp(s.height / 28, 9, 16);
    b.barWidth = std::clamp(s.width / 40, 8, 20);
    b.pad = std::clamp(s.width / 80, 4, 10);
    const Image probe(1, 1);
    int lw = 0;
    if (range) {
        lw = std::max(probe.textWidth(formatLabel((*range)[0]), b.fontPx),
                      probe.textWidth(formatLabel((*range)[1]), b.fontPx));
        lw = std::max(lw, probe.textWidth(formatLabel(0.5 * ((*range)[0] + (*range)[1])), b.fontPx));
    } else {
        lw = probe.textWidth("-0.0000", b.fontPx);
    }
    (void)label;
    b.labelWidth = lw;
    b.strip = b.pad + lw + b.pad / 2 + b.barWidth + b.pad;
    // Never take more than a third of the picture.
    b.strip = std::min(b.strip, s.width / 3);
    return b;
}

void drawColorBar(Image& img, const RenderSettings& s, const BarLayout& b, const std::array<double, 2>& range,
                  const std::string& label)
{
    const int W = img.width(), H = img.height();
    const Rgb8 ink{30, 30, 36};
    const int titleH = b.fontPx + b.pad;
    const int x1 = W - b.pad - 1, x0 = x1 - b.barWidth + 1;
    const int y0 = b.pad + titleH + b.fontPx / 2, y1 = H - b.pad - b.fontPx / 2 - 1;
    if (y1 - y0 < 8 || x0 < 0) return;
    for (int y = y0; y <= y1; ++y) {
        const double t = double(y1 - y) / double(y1 - y0);
        const Rgb8 c = sampleColormap(s.colormap, t);
        img.fillRect(x0, y, x1, y, c);
    }
    // Frame.
    img.fillRect(x0 - 1, y0 - 1, x1 + 1, y0 - 1, ink);
    img.fillRect(x0 - 1, y1 + 1, x1 + 1, y1 + 1, ink);
    img.fillRect(x0 - 1, y0 - 1, x0 - 1, y1 + 1, ink);
    img.fillRect(x1 + 1, y0 - 1, x1 + 1, y1 + 1, ink);
    // Labels: max at the top, middle, min at the bottom; right-aligned against the bar.
    auto labelAt = [&](double value, int y) {
        const std::string t = formatLabel(value);
        const int w = img.textWidth(t, b.fontPx);
        img.fillRect(x0 - 4, y, x0 - 2, y, ink);
        img.drawText(x0 - 6 - w, y + b.fontPx * 4 / 10, t, ink, b.fontPx);
    };
    labelAt(range[1], y0);
    labelAt(0.5 * (range[0] + range[1]), (y0 + y1) / 2);
    labelAt(range[0], y1);
    // Title, right-aligned at the top.
    const int tw = img.textWidth(label, b.fontPx);
    img.drawText(std::max(2, W - b.pad - tw), b.pad + b.fontPx, label, ink, b.fontPx);
}

/// Parallel over leaves; `visit(leaf, out)` appends to a per-leaf vector; results concatenated in
/// leaf order (deterministic).
template<class T, class Visit>
std::vector<T> gatherOverLeaves(const openvdb::FloatTree& tree, Visit visit)
{
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(tree);
    std::vector<std::vector<T>> per(leaves.leafCount());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.leafCount(), 16), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) visit(leaves.leaf(i), per[i]);
    });
    std::vector<T> all;
    std::size_t n = 0;
    for (const auto& v : per) n += v.size();
    all.reserve(n);
    for (auto& v : per) all.insert(all.end(), v.begin(), v.end());
    return all;
}

std::array<double, 2> surfaceRange(const openvdb::FloatGrid& phi, const openvdb::FloatGrid& colorGrid)
{
    const float halfVoxel = float(0.5 * phi.voxelSize()[0]);
    const openvdb::math::Transform& xf = phi.transform();
    const openvdb::math::Transform& cxf = colorGrid.transform();
    const bool sameTransform = xf == cxf;
    std::vector<double> values = gatherOverLeaves<double>(
        phi.tree(), [&](const openvdb::FloatTree::LeafNodeType& leaf, std::vector<double>& out) {
            openvdb::FloatGrid::ConstAccessor acc = colorGrid.getConstAccessor();
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                if (std::abs(*it) > halfVoxel) continue;
                const openvdb::Coord ijk = it.getCoord();
                float v = 0;
                if (sameTransform) {
                    if (acc.probeValue(ijk, v)) out.push_back(v);
                } else {
                    const Vec3d w = xf.indexToWorld(ijk);
                    if (acc.isValueOn(cxf.worldToIndexNodeCentered(w)))
                        if (const auto v = sampleActive(acc, cxf.worldToIndex(w))) out.push_back(*v);
                }
            }
        });
    if (values.empty())
        throw InputError("colour grid \"" + colorGrid.getName() + "\" has no active values at the surface of \""
                         + phi.getName() + "\"; give --range or another grid");
    return robustRange(std::move(values));
}

Vec3d levelSetGradient(const openvdb::FloatGrid::ConstAccessor& acc, const openvdb::Coord& c, double dx)
{
    using openvdb::Coord;
    const double gx = acc.getValue(c.offsetBy(1, 0, 0)) - acc.getValue(c.offsetBy(-1, 0, 0));
    const double gy = acc.getValue(c.offsetBy(0, 1, 0)) - acc.getValue(c.offsetBy(0, -1, 0));
    const double gz = acc.getValue(c.offsetBy(0, 0, 1)) - acc.getValue(c.offsetBy(0, 0, -1));
    return Vec3d(gx, gy, gz) / (2 * dx);
}

/// Surface sample points for arrows: in each block of `block`³ voxels, the voxel closest to the
/// surface (|φ| ≤ ½ voxel; ties: smaller coordinate), projected onto the surface.
struct SurfaceSample {
    Vec3d point, normal;
};

std::vector<SurfaceSample> arrowSamples(const openvdb::FloatGrid& phi, int block)
{
    struct Cand {
        openvdb::Coord key, ijk;
        float absPhi;
    };
    const float halfVoxel = float(0.5 * phi.voxelSize()[0]);
    auto floorDiv = [block](int v) { return v >= 0 ? v / block : -((-v + block - 1) / block); };
    std::vector<Cand> cands =
        gatherOverLeaves<Cand>(phi.tree(), [&](const openvdb::FloatTree::LeafNodeType& leaf, std::vector<Cand>& out) {
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const float a = std::abs(*it);
                if (a > halfVoxel) continue;
                const openvdb::Coord c = it.getCoord();
                out.push_back({openvdb::Coord(floorDiv(c.x()), floorDiv(c.y()), floorDiv(c.z())), c, a});
            }
        });
    std::map<openvdb::Coord, Cand> best;
    for (const Cand& c : cands) {
        auto [it, inserted] = best.emplace(c.key, c);
        if (!inserted && (c.absPhi < it->second.absPhi || (c.absPhi == it->second.absPhi && c.ijk < it->second.ijk)))
            it->second = c;
    }
    const double dx = phi.voxelSize()[0];
    openvdb::FloatGrid::ConstAccessor acc = phi.getConstAccessor();
    std::vector<SurfaceSample> out;
    out.reserve(best.size());
    for (const auto& [key, c] : best) {
        Vec3d g = levelSetGradient(acc, c.ijk, dx);
        const double g2 = g.lengthSqr();
        if (!(g2 > 1e-12)) continue;
        const double v = acc.getValue(c.ijk);
        const Vec3d p = phi.transform().indexToWorld(c.ijk) - g * (v / g2);
        out.push_back({p, g / std::sqrt(g2)});
    }
    return out;
}

void drawArrow(Image& img, double ax, double ay, double bx, double by, Rgb8 c, double width)
{
    const double dx = bx - ax, dy = by - ay, len = std::sqrt(dx * dx + dy * dy);
    if (len < 1.0) return;
    img.drawLine(ax, ay, bx, by, c, width);
    const double head = std::clamp(0.3 * len, 2.5, 10.0);
    const double ux = dx / len, uy = dy / len;
    const double ca = std::cos(0.45), sa = std::sin(0.45);
    for (double sgn : {-1.0, 1.0}) {
        const double rx = -(ux * ca - sgn * uy * sa), ry = -(uy * ca + sgn * ux * sa);
        img.drawLine(bx, by, bx + head * rx, by + head * ry, c, width);
    }
}

} // namespace

View parseView(const std::string& name)
{
    if (name == "iso") return View::Iso;
    if (name == "front") return View::Front;
    if (name == "side") return View::Side;
    if (name == "top") return View::Top;
    throw InputError("unknown view \"" + name + "\" (valid: iso, front, side, top)");
}

const char* viewName(View view)
{
    switch (view) {
    case View::Iso: return "iso";
    case View::Front: return "front";
    case View::Side: return "side";
    case View::Top: return "top";
    }
    return "?";
}

Camera makeCamera(const glm::dvec3& eye, const glm::dvec3& target, double fovDegrees)
{
    for (int k = 0; k < 3; ++k)
        if (!std::isfinite(eye[k]) || !std::isfinite(target[k]))
            throw InputError("bad camera: the eye and target coordinates must be finite numbers");
    Camera c;
    c.eye = eye;
    c.target = target;
    c.fovDegrees = fovDegrees;
    if (!(c.fovDegrees > 0 && c.fovDegrees < 170))
        throw InputError("bad camera: the field of view must be in (0, 170) degrees, got " + std::to_string(fovDegrees));
    const Vec3d d = toVdb(c.target - c.eye);
    if (!(d.length() > 0)) throw InputError("bad camera: eye and target coincide");
    const Vec3d dn = d / d.length();
    c.up = std::abs(dn.z()) > 0.999 ? glm::dvec3(0, 1, 0) : glm::dvec3(0, 0, 1);
    return c;
}

CameraBasis cameraBasis(const Camera& c)
{
    Vec3d f = toVdb(c.target - c.eye);
    if (!(f.length() > 0)) throw InputError("camera eye and target coincide");
    f.normalize();
    Vec3d r = f.cross(toVdb(c.up));
    if (!(r.length() > 1e-9)) throw InputError("camera up direction is parallel to the view direction");
    r.normalize();
    const Vec3d u = r.cross(f);
    return {toGlm(f), toGlm(r), toGlm(u)};
}

glm::dvec3 cameraRay(const Camera& c, int width, int height, double px, double py)
{
    const CameraBasis b = cameraBasis(c);
    const double t = tanHalfFov(c.fovDegrees), h2 = 0.5 * height;
    const double x = (px - 0.5 * width) / h2 * t, y = (h2 - py) / h2 * t;
    Vec3d d = toVdb(b.forward) + toVdb(b.right) * x + toVdb(b.up) * y;
    d.normalize();
    return toGlm(d);
}

std::array<double, 3> projectPoint(const Camera& c, int width, int height, const glm::dvec3& world)
{
    const CameraBasis b = cameraBasis(c);
    const Vec3d q = toVdb(world - c.eye);
    const double z = q.dot(toVdb(b.forward));
    const double t = tanHalfFov(c.fovDegrees), h2 = 0.5 * height;
    if (!(z > 0)) return {0, 0, z};
    return {0.5 * width + q.dot(toVdb(b.right)) / z / t * h2, h2 - q.dot(toVdb(b.up)) / z / t * h2, z};
}

Camera frameBox(const Bounds& boundsIn, View view, int width, int height, double margin, double fovDegrees,
                int viewportWidth)
{
    const openvdb::BBoxd boxIn = toVdb(boundsIn);
    if (boundsIn.isEmpty() || boxIn.empty() || !(boxIn.extents().length() >= 0))
        throw InputError("cannot frame an empty bounding box");
    checkFov(fovDegrees);
    if (width < 1 || height < 1) throw InputError("picture size must be positive");
    margin = std::clamp(margin, 0.0, 0.9);
    openvdb::BBoxd box = boxIn;
    const double diag = box.extents().length();
    if (!(diag > 0)) box.expand(1e-3);
    const Vec3d centre = box.getCenter();

    Vec3d towardsEye, up;
    viewAxes(view, towardsEye, up);
    Camera probe;
    probe.target = toGlm(centre);
    probe.eye = toGlm(centre + towardsEye);
    probe.up = toGlm(up);
    probe.fovDegrees = fovDegrees;
    const CameraBasis basis = cameraBasis(probe);
    const struct {
        Vec3d forward, right, up;
    } b{toVdb(basis.forward), toVdb(basis.right), toVdb(basis.up)};

    const double t = tanHalfFov(fovDegrees), h2 = 0.5 * height;
    const int vw = viewportWidth > 0 ? std::min(viewportWidth, width) : width;
    // Targets in tangent units (x right, y up, relative to the picture centre).
    const double cx = (0.5 * vw - 0.5 * width) / h2 * t;
    const double ax = 0.5 * vw * (1 - margin) / h2 * t, ay = (1 - margin) * t;

    struct Q {
        double r, u, f;
    };
    std::vector<Q> q;
    for (int i = 0; i < 8; ++i) {
        const Vec3d p((i & 1) ? box.max().x() : box.min().x(), (i & 2) ? box.max().y() : box.min().y(),
                      (i & 4) ? box.max().z() : box.min().z());
        const Vec3d d = p - centre;
        q.push_back({d.dot(b.right), d.dot(b.up), d.dot(b.forward)});
    }
    const double radius = 0.5 * box.extents().length();
    double minF = 0;
    for (const Q& c : q) minF = std::min(minF, c.f);

    // For an eye distance D (eye = centre' − D·forward, centre' = centre + sr·right + su·up), the
    // projection of a corner is x = (r − sr)/(D + f); sr, su centre the projected box on the target.
    auto extent = [&](double D, double& sr, double& su) {
        auto centreOn = [&](auto coord, double want) {
            double lo = -1e3 * (radius + D + 1), hi = 1e3 * (radius + D + 1);
            for (int it = 0; it < 200; ++it) {
                const double s = 0.5 * (lo + hi);
                double mn = std::numeric_limits<double>::max(), mx = -mn;
                for (const Q& c : q) {
                    const double x = (coord(c) - s) / (D + c.f);
                    mn = std::min(mn, x);
                    mx = std::max(mx, x);
                }
                if (0.5 * (mn + mx) > want) lo = s;
                else hi = s;
            }
            return 0.5 * (lo + hi);
        };
        sr = centreOn([](const Q& c) { return c.r; }, cx);
        su = centreOn([](const Q& c) { return c.u; }, 0.0);
        double xmn = 1e300, xmx = -1e300, ymn = 1e300, ymx = -1e300;
        for (const Q& c : q) {
            const double x = (c.r - sr) / (D + c.f), y = (c.u - su) / (D + c.f);
            xmn = std::min(xmn, x);
            xmx = std::max(xmx, x);
            ymn = std::min(ymn, y);
            ymx = std::max(ymx, y);
        }
        return std::max((xmx - xmn) / (2 * ax), (ymx - ymn) / (2 * ay));
    };
    double sr = 0, su = 0;
    double lo = -minF + 1e-9 * (radius + 1), hi = std::max(lo, 0.0) + radius / std::min(ax, ay) + radius + 1;
    while (extent(hi, sr, su) > 1) hi *= 2;
    for (int it = 0; it < 100; ++it) {
        const double mid = 0.5 * (lo + hi);
        if (extent(mid, sr, su) > 1) lo = mid;
        else hi = mid;
    }
    extent(hi, sr, su);
    Camera cam;
    const Vec3d target = centre + b.right * sr + b.up * su;
    cam.target = toGlm(target);
    cam.eye = toGlm(target - b.forward * hi);
    cam.up = toGlm(up);
    cam.fovDegrees = fovDegrees;
    return cam;
}

namespace {

/// surfaceBoundingBox() in OpenVDB's box type (renderLevelSet measures the arrows' spacing on it).
openvdb::BBoxd surfaceBox(const openvdb::FloatGrid& phi)
{
    if (phi.activeVoxelCount() == 0) throw InputError("grid \"" + phi.getName() + "\" is empty");
    const double dx = phi.voxelSize()[0];
    const float voxel = float(dx);
    const openvdb::math::Transform& xf = phi.transform();
    // Voxel centres within a voxel of the surface, projected onto it along the gradient
    // (x − φ∇φ/|∇φ|²: exact for a signed distance, so the box is the surface's to well under a voxel).
    const std::vector<openvdb::BBoxd> boxes = gatherOverLeaves<openvdb::BBoxd>(
        phi.tree(), [&](const openvdb::FloatTree::LeafNodeType& leaf, std::vector<openvdb::BBoxd>& out) {
            openvdb::FloatGrid::ConstAccessor acc = phi.getConstAccessor();
            openvdb::BBoxd bb;
            bool any = false;
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                if (std::abs(*it) > voxel) continue;
                const Vec3d g = levelSetGradient(acc, it.getCoord(), dx);
                const double g2 = g.lengthSqr();
                Vec3d w = xf.indexToWorld(it.getCoord());
                if (g2 > 0.25) w -= g * (double(*it) / g2); // near-distance gradient: project
                if (!any) bb = openvdb::BBoxd(w, w);
                else bb.expand(w);
                any = true;
            }
            if (any) out.push_back(bb);
        });
    if (boxes.empty()) {
        // No voxel that close: the active box (transform may rotate: take all corners).
        const openvdb::CoordBBox ib = phi.evalActiveVoxelBoundingBox();
        openvdb::BBoxd wb;
        for (int i = 0; i < 8; ++i) {
            const Vec3d c((i & 1) ? ib.max().x() : ib.min().x(), (i & 2) ? ib.max().y() : ib.min().y(),
                          (i & 4) ? ib.max().z() : ib.min().z());
            const Vec3d w = xf.indexToWorld(c);
            if (i == 0) wb = openvdb::BBoxd(w, w);
            else wb.expand(w);
        }
        return wb;
    }
    openvdb::BBoxd wb = boxes.front();
    for (const auto& b : boxes) wb.expand(b);
    return wb;
}

} // namespace

Bounds surfaceBoundingBox(const openvdb::FloatGrid& phi) { return toBounds(surfaceBox(phi)); }

Image renderLevelSet(const openvdb::FloatGrid& phi, const RenderSettings& s, RenderStats* stats)
{
    const auto t0 = std::chrono::steady_clock::now();
    checkLevelSetGrid(phi);
    if (s.width < 1 || s.height < 1 || s.width > 16384 || s.height > 16384)
        throw InputError("picture size must be 1..16384 pixels each way, got " + std::to_string(s.width) + "x"
                         + std::to_string(s.height));
    if (s.samples < 1 || s.samples > 4)
        throw InputError("samples must be 1..4 (rays per pixel along each axis), got " + std::to_string(s.samples));
    if (s.color == ColorMode::Scalar && !s.colorGrid) throw InputError("colour by a grid needs the colour grid");
    auto poll = [&] {
        if (s.interrupted && s.interrupted()) throw Interrupted();
    };
    poll();

    const int W = s.width, H = s.height, N = s.samples;
    const std::string label = s.color == ColorMode::Scalar
                                  ? (s.colorLabel.empty() ? s.colorGrid->getName() : s.colorLabel)
                                  : std::string();
    std::array<double, 2> range{0, 1};
    if (s.color == ColorMode::Scalar) range = s.range ? *s.range : surfaceRange(phi, *s.colorGrid);
    if (!(range[1] > range[0])) throw InputError("colour range needs LO < HI");
    const BarLayout bar = barLayout(s, s.color == ColorMode::Scalar ? &range : nullptr, label);

    Camera cam;
    if (s.camera) {
        cam = *s.camera;
        checkFov(cam.fovDegrees);
    } else {
        cam = frameBox(surfaceBoundingBox(phi), s.view, W, H, s.margin, s.fovDegrees, W - bar.strip);
    }
    const CameraBasis basisG = cameraBasis(cam);
    const struct {
        Vec3d forward, right, up;
    } basis{toVdb(basisG.forward), toVdb(basisG.right), toVdb(basisG.up)};
    const Vec3d eye = toVdb(cam.eye);
    Vec3d light = basis.right * s.lightDirection.x + basis.up * s.lightDirection.y
                  - basis.forward * s.lightDirection.z;
    if (!(light.length() > 0)) throw InputError("light direction must not be zero");
    light.normalize();

    const double tanHalf = tanHalfFov(cam.fovDegrees), h2 = 0.5 * H;
    const Intersector proto(phi);
    const Rgb8 base = s.baseColor;

    Image img(W, H);
    std::vector<float> depth(std::size_t(W) * H, std::numeric_limits<float>::infinity());
    std::vector<std::uint8_t> covered(std::size_t(W) * H, 0);

    auto renderRows = [&](int yBegin, int yEnd) {
        Intersector isect(proto);
        std::optional<openvdb::FloatGrid::ConstAccessor> cacc;
        if (s.color == ColorMode::Scalar) cacc.emplace(s.colorGrid->getConstAccessor());
        for (int y = yBegin; y < yEnd; ++y) {
            const double tb = H > 1 ? double(y) / double(H - 1) : 0.0;
            const Rgb8 bg = s.background == Background::Flat ? s.backgroundTop
                                                             : lerp(s.backgroundTop, s.backgroundBottom, tb);
            for (int x = 0; x < W; ++x) {
                double acc[3] = {0, 0, 0};
                int hits = 0;
                float nearest = std::numeric_limits<float>::infinity();
                for (int sy = 0; sy < N; ++sy) {
                    for (int sx = 0; sx < N; ++sx) {
                        const double px = x + (sx + 0.5) / N, py = y + (sy + 0.5) / N;
                        const double nx = (px - 0.5 * W) / h2 * tanHalf, ny = (h2 - py) / h2 * tanHalf;
                        Vec3d dir = basis.forward + basis.right * nx + basis.up * ny;
                        dir.normalize();
                        const Intersector::RayType ray(eye, dir);
                        Vec3d hit, n;
                        if (!isect.intersectsWS(ray, hit, n)) {
                            acc[0] += bg[0];
                            acc[1] += bg[1];
                            acc[2] += bg[2];
                            continue;
                        }
                        ++hits;
                        nearest = std::min(nearest, float((hit - eye).dot(dir)));
                        double c[3];
                        if (s.color == ColorMode::Normal) {
                            for (int k = 0; k < 3; ++k) c[k] = 127.5 * (n[k] + 1);
                        } else if (s.color == ColorMode::Scalar) {
                            // Over the active voxels only: a hole of a derived grid is grey
                            // (no value), never the background 0 (sample.h).
                            const double v = sampleActive(*cacc, s.colorGrid->transform().worldToIndex(hit))
                                                 .value_or(std::numeric_limits<float>::quiet_NaN());
                            const Rgb8 m = mapValue(s.colormap, v, range[0], range[1]);
                            for (int k = 0; k < 3; ++k) c[k] = m[k];
                        } else {
                            for (int k = 0; k < 3; ++k) c[k] = base[k];
                        }
                        if (!(n.lengthSqr() > 0.5)) n = -dir; // degenerate gradient: face the eye
                        if (n.dot(dir) > 0) n = -n;          // two-sided
                        const double diff = std::max(0.0, n.dot(light));
                        Vec3d h = light - dir;
                        h.normalize();
                        const double spec = diff > 0 ? s.specular * std::pow(std::max(0.0, n.dot(h)), s.shininess) : 0;
                        const double shade = s.ambient + s.diffuse * diff;
                        for (int k = 0; k < 3; ++k) acc[k] += std::min(255.0, c[k] * shade + 255.0 * spec);
                    }
                }
                const double inv = 1.0 / (N * N);
                img.set(x, y, {toByte(acc[0] * inv), toByte(acc[1] * inv), toByte(acc[2] * inv)});
                const std::size_t i = std::size_t(y) * W + x;
                depth[i] = nearest;
                covered[i] = 2 * hits > N * N;
            }
        }
    };

    const int bands = std::clamp(H / 8, 1, 64);
    for (int band = 0; band < bands; ++band) {
        poll();
        const int y0 = int(std::int64_t(H) * band / bands), y1 = int(std::int64_t(H) * (band + 1) / bands);
        tbb::parallel_for(tbb::blocked_range<int>(y0, y1, 1),
                          [&](const tbb::blocked_range<int>& r) { renderRows(r.begin(), r.end()); });
        if (s.progress) s.progress(double(band + 1) / bands);
    }
    poll();

    std::size_t arrows = 0;
    if (s.arrowGrid) {
        const openvdb::BBoxd sb = surfaceBox(phi);
        const double dx = phi.voxelSize()[0];
        const double spacing = s.arrowSpacing > 0 ? s.arrowSpacing : std::max(dx, sb.extents().length() / 24);
        const double length = s.arrowLength > 0 ? s.arrowLength : 0.8 * spacing;
        const int block = std::max(1, int(std::lround(spacing / dx)));
        const std::vector<SurfaceSample> samples = arrowSamples(phi, block);
        poll();
        openvdb::Vec3SGrid::ConstAccessor vacc = s.arrowGrid->getConstAccessor();
        const double footprint = 2 * tanHalf / H; // world size of a pixel per unit distance
        for (const SurfaceSample& sm : samples) {
            const Vec3d toEye = eye - sm.point;
            const double dist = toEye.length();
            if (!(dist > 0) || sm.normal.dot(toEye) <= 0) continue; // back-facing
            const auto a = projectPoint(cam, W, H, toGlm(sm.point));
            if (a[2] <= 0) continue;
            const int ix = int(std::floor(a[0])), iy = int(std::floor(a[1]));
            if (ix < 0 || iy < 0 || ix >= W || iy >= H) continue;
            const float d = depth[std::size_t(iy) * W + ix];
            if (!std::isfinite(d)) continue;
            // The depth buffer holds the nearest hit distance along the pixel's rays; a sample point
            // farther than that (beyond a tolerance for the pixel's footprint and the intersector's
            // sub-voxel error) is hidden behind nearer surface.
            const double tol = std::max(2 * dx, 3 * footprint * dist);
            if (dist > d + tol) continue;
            const auto sampled = sampleActive(vacc, s.arrowGrid->transform().worldToIndex(sm.point));
            if (!sampled) continue; // no value here (a hole of a derived grid): no arrow
            const openvdb::Vec3s v = *sampled;
            if (!(v.lengthSqr() > 1e-12f)) continue;
            const Vec3d tip = sm.point + Vec3d(v) * length;
            const auto b = projectPoint(cam, W, H, toGlm(tip));
            if (b[2] <= 0) continue;
            drawArrow(img, a[0], a[1], b[0], b[1], s.arrowColor, s.arrowWidth);
            ++arrows;
        }
    }

    if (bar.strip > 0) drawColorBar(img, s, bar, range, label);

    if (stats) {
        stats->camera = cam;
        stats->range = range;
        stats->hitPixels = std::size_t(std::count(covered.begin(), covered.end(), 1));
        stats->arrows = arrows;
        stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    return img;
}

// ------------------------------------------------------------------------------------------------

namespace {

std::string describeGrids(const openvdb::GridPtrVec& grids)
{
    if (grids.empty()) return "no grids";
    std::ostringstream ss;
    ss << "grids present: ";
    for (std::size_t i = 0; i < grids.size(); ++i) {
        const auto& g = grids[i];
        ss << (i ? ", " : "") << "\"" << g->getName() << "\" (" << g->valueType();
        if (g->getGridClass() != openvdb::GRID_UNKNOWN)
            ss << ", " << openvdb::GridBase::gridClassToString(g->getGridClass());
        ss << ")";
    }
    return ss.str();
}

openvdb::GridBase::Ptr byName(const openvdb::GridPtrVec& grids, const std::string& name)
{
    for (const auto& g : grids)
        if (g && g->getName() == name) return g;
    return nullptr;
}

} // namespace

bool canComputePreviewGrid(const std::string& name)
{
    try {
        parseOperator(name);
        return true;
    } catch (const InputError&) {
        return false;
    }
}

Image renderPreview(const openvdb::GridPtrVec& grids, const PreviewRequest& req, const RenderSettings& settings,
                    const std::string& source, RenderStats* stats, std::vector<std::string>* computed)
{
    // The surface.
    openvdb::FloatGrid::Ptr phi;
    if (req.surface.empty()) {
        for (const auto& g : grids)
            if (g && g->getGridClass() == openvdb::GRID_LEVEL_SET && g->isType<openvdb::FloatGrid>()) {
                phi = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
                break;
            }
        if (!phi) throw BadFileError(source, "no float level-set grid to render; " + describeGrids(grids));
    } else {
        const auto g = byName(grids, req.surface);
        if (!g) throw BadFileError(source, "no grid named \"" + req.surface + "\"; " + describeGrids(grids));
        if (!g->isType<openvdb::FloatGrid>() || g->getGridClass() != openvdb::GRID_LEVEL_SET)
            throw BadFileError(source, "grid \"" + req.surface + "\" is not a float level set (it is "
                                           + g->valueType() + ", class "
                                           + openvdb::GridBase::gridClassToString(g->getGridClass()) + "); "
                                           + describeGrids(grids));
        phi = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
    }
    checkLevelSetGrid(*phi);

    // A derived grid the input lacks, computed from the level set (operators.h, 2nd order).
    auto derive = [&](const std::string& name) {
        OperatorSettings os;
        os.interrupted = settings.interrupted;
        auto g = computeOperator(*phi, parseOperator(name), os);
        if (computed) computed->push_back(name);
        return g;
    };
    const std::string computable = "mean_curvature, gaussian_curvature, laplacian, k1, k2";

    RenderSettings s = settings;
    openvdb::FloatGrid::Ptr colorGrid;
    openvdb::Vec3SGrid::Ptr arrowGrid;
    if (req.color == "normal") {
        s.color = ColorMode::Normal;
    } else if (req.color == "none") {
        s.color = ColorMode::None;
    } else {
        openvdb::GridBase::Ptr g = byName(grids, req.color);
        if (!g && canComputePreviewGrid(req.color)) {
            const Operator op = parseOperator(req.color);
            if (op == Operator::Gradient || op == Operator::Normal)
                throw InputError("\"" + req.color + "\" is a vector grid; colour by normal, none or a float grid ("
                                 + computable + " are computed when missing), or draw it with --arrows");
            g = derive(req.color);
        }
        if (!g)
            throw BadFileError(source, "no grid named \"" + req.color + "\" to colour by (use normal, none, a float grid "
                                       "of the file, or one of " + computable + "; " + describeGrids(grids) + ")");
        if (!g->isType<openvdb::FloatGrid>())
            throw BadFileError(source, "colour grid \"" + req.color + "\" is " + g->valueType()
                                           + ", not a float grid; " + describeGrids(grids));
        colorGrid = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        s.color = ColorMode::Scalar;
        s.colorGrid = colorGrid.get();
        if (s.colorLabel.empty()) s.colorLabel = req.color;
    }
    if (!req.arrows.empty()) {
        openvdb::GridBase::Ptr g = byName(grids, req.arrows);
        if (!g && (req.arrows == "gradient" || req.arrows == "normal")) g = derive(req.arrows);
        if (!g)
            throw BadFileError(source, "no grid named \"" + req.arrows + "\" for arrows (gradient and normal are "
                                       "computed when missing); " + describeGrids(grids));
        if (!g->isType<openvdb::Vec3SGrid>())
            throw BadFileError(source, "arrow grid \"" + req.arrows + "\" is " + g->valueType()
                                           + ", not a vec3s grid; " + describeGrids(grids));
        arrowGrid = openvdb::gridPtrCast<openvdb::Vec3SGrid>(g);
        s.arrowGrid = arrowGrid.get();
    }
    return renderLevelSet(*phi, s, stats);
}

RenderStats writePreview(const std::string& pngPath, const openvdb::GridPtrVec& grids, const PreviewRequest& request,
                         const RenderSettings& settings, const std::string& source, std::vector<std::string>* computed)
{
    RenderStats stats;
    const Image img = renderPreview(grids, request, settings, source, &stats, computed);
    writePng(pngPath, img);
    return stats;
}

} // namespace lskit

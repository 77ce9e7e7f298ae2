// SPDX-License-Identifier: Apache-2.0
// Preview pictures (render.h) and `lskit render`: geometry of the picture against the camera model,
// framing, shading, colour mapping, determinism, error paths.
#include "test_util.h"

#include "lskit/build.h"
#include "lskit/colormap.h"
#include "lskit/error.h"
#include "lskit/image.h"
#include "lskit/render.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <tbb/global_control.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using lskit::Image;
using lskit::Rgb8;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;
using openvdb::Vec3d;

constexpr double kPi = 3.14159265358979323846;
const Rgb8 kBlack{0, 0, 0};

openvdb::FloatGrid::Ptr sphere(double radius, const openvdb::Vec3f& centre, double voxel)
{
    openvdb::initialize();
    auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(float(radius), centre, float(voxel), 3.0f);
    g->setName("surface");
    return g;
}

openvdb::FloatGrid::Ptr fromScene(const std::string& json)
{
    openvdb::initialize();
    return lskit::buildScene(lskit::parseScene(json));
}

/// Grey surface on a flat black background, one ray per pixel: a pixel is "hit" iff it is not black.
lskit::RenderSettings plainSettings(int w, int h)
{
    lskit::RenderSettings s;
    s.width = w;
    s.height = h;
    s.samples = 1;
    s.color = lskit::ColorMode::None;
    s.background = lskit::Background::Flat;
    s.backgroundTop = kBlack;
    s.ambient = 0.3; // surface ≥ 0.3·200 = 60 grey: never black
    return s;
}

struct Coverage {
    std::size_t count = 0;
    double cx = 0, cy = 0;          ///< centroid of hit pixel centres
    int x0 = 1 << 30, y0 = 1 << 30, x1 = -1, y1 = -1; ///< inclusive bbox of hit pixels
};

Coverage coverage(const Image& img, Rgb8 background = kBlack)
{
    Coverage c;
    for (int y = 0; y < img.height(); ++y)
        for (int x = 0; x < img.width(); ++x) {
            if (img.pixel(x, y) == background) continue;
            ++c.count;
            c.cx += x + 0.5;
            c.cy += y + 0.5;
            c.x0 = std::min(c.x0, x);
            c.y0 = std::min(c.y0, y);
            c.x1 = std::max(c.x1, x);
            c.y1 = std::max(c.y1, y);
        }
    if (c.count) {
        c.cx /= double(c.count);
        c.cy /= double(c.count);
    }
    return c;
}

/// Projected radius in pixels of a sphere of radius R whose centre is at distance D on the optical
/// axis of a pinhole camera: the silhouette cone has half-angle asin(R/D), and the picture plane
/// maps tan(angle) = tan(fov/2) to H/2 pixels.
double projectedRadius(double R, double D, double fovDegrees, int height)
{
    return std::tan(std::asin(R / D)) / std::tan(0.5 * fovDegrees * kPi / 180) * 0.5 * height;
}

// ------------------------------------------------------------------------------------------------
// Parsing.

TEST(Render, ParsesSizesViewsAndCameras)
{
    // Sizes and camera lists are parsed by the CLI (tests/cli_options_test.cc); the library
    // takes the numbers (makeCamera) and checks what they mean.
    EXPECT_EQ(lskit::parseView("top"), lskit::View::Top);
    EXPECT_EQ(lskit::parseView("iso"), lskit::View::Iso);
    try {
        lskit::parseView("diagonal");
        ADD_FAILURE() << "no throw";
    } catch (const lskit::InputError& e) {
        EXPECT_TRUE(contains(e.what(), "diagonal")) << e.what();
        EXPECT_TRUE(contains(e.what(), "front")) << e.what();
    }
    const lskit::Camera c = lskit::makeCamera(glm::dvec3(1, 2, 3), glm::dvec3(0, 0, 0), 45);
    EXPECT_EQ(c.eye, glm::dvec3(1, 2, 3));
    EXPECT_EQ(c.target, glm::dvec3(0, 0, 0));
    EXPECT_EQ(c.fovDegrees, 45);
    EXPECT_EQ(c.up, glm::dvec3(0, 0, 1));
    EXPECT_EQ(lskit::makeCamera(glm::dvec3(0, 0, 5), glm::dvec3(0, 0, 0)).up, glm::dvec3(0, 1, 0)); // looking down z: up is +y
    EXPECT_EQ(lskit::makeCamera(glm::dvec3(0, 0, 5), glm::dvec3(0, 0, 0)).fovDegrees, 30);
    const double nan = std::nan("");
    EXPECT_THROW(lskit::makeCamera(glm::dvec3(1, 2, 3), glm::dvec3(1, 2, 3)), lskit::InputError);  // eye == target
    EXPECT_THROW(lskit::makeCamera(glm::dvec3(1, 2, 3), glm::dvec3(0, 0, 0), 0), lskit::InputError);
    EXPECT_THROW(lskit::makeCamera(glm::dvec3(1, 2, 3), glm::dvec3(0, 0, 0), 180), lskit::InputError);
    EXPECT_THROW(lskit::makeCamera(glm::dvec3(1, 2, 3), glm::dvec3(0, 0, nan)), lskit::InputError);
    EXPECT_THROW(lskit::makeCamera(glm::dvec3(nan, 2, 3), glm::dvec3(0, 0, 0)), lskit::InputError);
}

TEST(Render, ProjectionInvertsCameraRays)
{
    lskit::Camera c;
    c.eye = glm::dvec3(3, -4, 2);
    c.target = glm::dvec3(0.5, 0.2, -0.1);
    c.fovDegrees = 40;
    for (double px : {0.0, 13.5, 200.0, 319.9})
        for (double py : {0.0, 77.25, 239.0}) {
            const glm::dvec3 p = c.eye + lskit::cameraRay(c, 320, 240, px, py) * 3.7;
            const auto q = lskit::projectPoint(c, 320, 240, p);
            EXPECT_NEAR(q[0], px, 1e-9);
            EXPECT_NEAR(q[1], py, 1e-9);
            EXPECT_GT(q[2], 0);
        }
    const auto centre = lskit::projectPoint(c, 320, 240, c.target);
    EXPECT_NEAR(centre[0], 160, 1e-9);
    EXPECT_NEAR(centre[1], 120, 1e-9);
}

// ------------------------------------------------------------------------------------------------
// Geometry of the picture.

// A sphere seen by an explicit camera covers a disc of the analytic projected radius, centred on the
// projection of its centre. Tolerance 0.2 px on the radius √(count/π) (observed: 0.02 px):
// counting pixel centres in a disc of radius ~95 px has an area error of some tens of pixels
// (≈ 0.05 px of radius), and a grazing ray misses the surface only where its chord through the
// sphere is under a voxel, i.e. within dx²/(8R) ≈ 0.01 px of the silhouette here.
TEST(Render, SphereCoversDiscOfProjectedRadius)
{
    const double R = 1.0, voxel = 0.02;
    const auto g = sphere(R, {0.2f, -0.1f, 0.3f}, voxel);
    lskit::RenderSettings s = plainSettings(400, 300);
    lskit::Camera cam;
    cam.target = glm::dvec3(0.2, -0.1, 0.3);
    cam.eye = cam.target + glm::dvec3(0, -6, 0);
    cam.fovDegrees = 30;
    s.camera = cam;
    lskit::RenderStats stats;
    const Image img = lskit::renderLevelSet(*g, s, &stats);
    const Coverage c = coverage(img);
    const double expected = projectedRadius(R, 6, 30, 300);
    EXPECT_NEAR(std::sqrt(double(c.count) / kPi), expected, 0.2) << "expected radius " << expected << " px";
    EXPECT_NEAR(c.cx, 200, 0.25);
    EXPECT_NEAR(c.cy, 150, 0.25);
    EXPECT_EQ(stats.hitPixels, c.count);
}

// The same from the framed front view: the camera looks along +y at the sphere's centre (the
// bounding box is symmetric about it), so the disc is centred and has the analytic radius for the
// framed eye distance.
TEST(Render, FramedFrontViewOfSphere)
{
    const double R = 0.8, voxel = 0.01;
    const auto g = sphere(R, {-0.3f, 0.4f, 0.1f}, voxel);
    lskit::RenderSettings s = plainSettings(360, 240);
    s.view = lskit::View::Front;
    lskit::RenderStats stats;
    const Image img = lskit::renderLevelSet(*g, s, &stats);
    const lskit::CameraBasis b = lskit::cameraBasis(stats.camera);
    EXPECT_NEAR(glm::dot(b.forward, glm::dvec3(0, 1, 0)), 1.0, 1e-12);
    EXPECT_NEAR(glm::dot(b.up, glm::dvec3(0, 0, 1)), 1.0, 1e-12);
    const glm::dvec3 centre(-0.3, 0.4, 0.1);
    // The surface box is symmetric about the centre to within a voxel.
    EXPECT_LT(glm::length(stats.camera.target - centre), voxel);
    const double D = glm::length(stats.camera.eye - centre);
    const Coverage c = coverage(img);
    EXPECT_NEAR(std::sqrt(double(c.count) / kPi), projectedRadius(R, D, s.fovDegrees, 240), 0.2);
    EXPECT_NEAR(c.cx, 180, 0.5);
    EXPECT_NEAR(c.cy, 120, 0.5);
}

// A box seen from each view: its silhouette is the projection of its bounding box, so the framed
// picture shows it inside the margin, centred, and filling the margin rectangle on one axis.
TEST(Render, FramingKeepsObjectInsideMarginForEachView)
{
    const auto g = fromScene(R"({"lskit": 1, "voxel_size": 0.02,
        "shape": {"type": "box", "size": [2.0, 1.0, 0.6], "center": [0.3, 0.2, -0.1]}})");
    const int W = 320, H = 240;
    for (lskit::View view : {lskit::View::Iso, lskit::View::Front, lskit::View::Side, lskit::View::Top}) {
        SCOPED_TRACE(lskit::viewName(view));
        lskit::RenderSettings s = plainSettings(W, H);
        s.view = view;
        s.margin = 0.1;
        const Coverage c = coverage(lskit::renderLevelSet(*g, s));
        ASSERT_GT(c.count, 0u);
        const double mx = 0.1 * W / 2, my = 0.1 * H / 2;
        // Inside the margin (a pixel of slack for pixels the silhouette just touches).
        EXPECT_GE(c.x0, mx - 1);
        EXPECT_LE(c.x1 + 1, W - mx + 1);
        EXPECT_GE(c.y0, my - 1);
        EXPECT_LE(c.y1 + 1, H - my + 1);
        // Centred.
        EXPECT_NEAR(0.5 * (c.x0 + c.x1 + 1), W / 2.0, 1.5);
        EXPECT_NEAR(0.5 * (c.y0 + c.y1 + 1), H / 2.0, 1.5);
        // Filling: on the tighter axis the object spans the margin rectangle to within 3 px (the
        // surface box is the box of voxel centres within a voxel of the surface, ≤ 1 voxel larger).
        const double fillX = (c.x1 - c.x0 + 1) / (W - 2 * mx), fillY = (c.y1 - c.y0 + 1) / (H - 2 * my);
        EXPECT_GT(std::max(fillX, fillY), 1.0 - 3.0 / (H - 2 * my)) << fillX << " " << fillY;
    }
}

// The surface box of a sphere is the sphere's box to a small fraction of a voxel (voxel centres
// projected onto the surface of an exact distance field; 0.1 voxel allowed for the float values and
// the central-difference gradient).
TEST(Render, SurfaceBoundingBoxIsTight)
{
    const double voxel = 0.05;
    const auto g = sphere(1.0, {0.5f, 0.f, -0.25f}, voxel);
    const lskit::Bounds b = lskit::surfaceBoundingBox(*g);
    for (int k = 0; k < 3; ++k) {
        const double c = k == 0 ? 0.5 : k == 1 ? 0.0 : -0.25;
        EXPECT_NEAR(b.min[k], c - 1.0, 0.1 * voxel);
        EXPECT_NEAR(b.max[k], c + 1.0, 0.1 * voxel);
    }
    // The active box includes the band (3 voxels) and is looser.
    const openvdb::CoordBBox ib = g->evalActiveVoxelBoundingBox();
    EXPECT_LT(g->transform().indexToWorld(ib.min()).x(), b.min.x - 2 * voxel);
}

// ------------------------------------------------------------------------------------------------
// Shading.

// The brightest pixel of a lit sphere is where the normal lies between the light direction l and
// the Blinn half vector h (diffuse peaks at l, the highlight at h), so its normal n has n·l ≥ l·h,
// and it sits on the light's side; the darkest lit pixel is on the opposite side. Both checked for
// two opposite lights.
TEST(Render, BrightestTowardTheLight)
{
    const auto g = sphere(1.0, {0, 0, 0}, 0.02);
    for (const Vec3d light : {Vec3d(-0.5, 0.5, 0.7), Vec3d(0.6, -0.4, 0.7)}) {
        SCOPED_TRACE(light);
        lskit::RenderSettings s = plainSettings(300, 300);
        lskit::Camera cam;
        cam.eye = glm::dvec3(0, -8, 0);
        cam.target = glm::dvec3(0, 0, 0);
        s.camera = cam;
        s.lightDirection = lskit::toGlm(light);
        const Image img = lskit::renderLevelSet(*g, s);
        const double r = projectedRadius(1.0, 8, cam.fovDegrees, 300);
        int bx = 0, by = 0, best = -1;
        for (int y = 0; y < 300; ++y)
            for (int x = 0; x < 300; ++x) {
                const Rgb8 p = img.pixel(x, y);
                if (p == kBlack) continue;
                const double u = (x + 0.5 - 150) / r, v = (150 - y - 0.5) / r;
                if (u * u + v * v > 0.9) continue; // away from the silhouette's anti-aliasing
                const int lum = p[0] + p[1] + p[2];
                if (lum > best) best = lum, bx = x, by = y;
            }
        ASSERT_GE(best, 0);
        const Vec3d l = light.unit();
        const Vec3d h = (l + Vec3d(0, 0, 1)).unit();
        const double u = (bx + 0.5 - 150) / r, v = (150 - by - 0.5) / r;
        const Vec3d n(u, v, std::sqrt(std::max(0.0, 1 - u * u - v * v))); // camera space, orthographic estimate
        EXPECT_GE(n.dot(l), l.dot(h) - 0.05) << "brightest at " << bx << "," << by;
        EXPECT_GT((bx - 150) * l.x(), 0);
        EXPECT_GT((150 - by) * l.y(), 0);
        // The half of the disc facing the light is brighter than the other half, and the pixel
        // opposite the brightest one (through the centre) is much darker.
        double lit = 0, unlit = 0;
        for (int y = 0; y < 300; ++y)
            for (int x = 0; x < 300; ++x) {
                const Rgb8 p = img.pixel(x, y);
                if (p == kBlack) continue;
                const double side = (x + 0.5 - 150) * l.x() + (150 - y - 0.5) * l.y();
                (side > 0 ? lit : unlit) += p[0] + p[1] + p[2];
            }
        EXPECT_GT(lit, 1.5 * unlit);
        const Rgb8 opposite = img.pixel(299 - bx, 299 - by);
        EXPECT_LT(opposite[0] + opposite[1] + opposite[2] + 200, best);
    }
}

// ------------------------------------------------------------------------------------------------
// Colour mapping.

/// A float grid with the level set's active topology, every active value `value`.
openvdb::FloatGrid::Ptr constantGrid(const openvdb::FloatGrid& phi, float value, const std::string& name)
{
    auto g = openvdb::FloatGrid::create(0.0f);
    g->setTransform(phi.transform().copy());
    g->tree().topologyUnion(phi.tree());
    for (auto it = g->beginValueOn(); it; ++it) it.setValue(value);
    g->setName(name);
    return g;
}

TEST(Render, ConstantGridGivesOneColour)
{
    const auto phi = sphere(1.0, {0, 0, 0}, 0.03);
    const auto k = constantGrid(*phi, 3.0f, "k");
    lskit::RenderSettings s = plainSettings(200, 160);
    s.ambient = 1;
    s.diffuse = 0;
    s.specular = 0; // unshaded: the picture shows the mapped colour itself
    s.color = lskit::ColorMode::Scalar;
    s.colorGrid = k.get();
    s.colorBar = false;
    s.colormap = lskit::Colormap::Viridis;
    for (const auto& [range, t] : std::vector<std::pair<std::optional<std::array<double, 2>>, double>>{
             {std::nullopt, 0.5}, {std::array<double, 2>{0, 6}, 0.5}, {std::array<double, 2>{3, 5}, 0.0}}) {
        s.range = range;
        lskit::RenderStats stats;
        const Image img = lskit::renderLevelSet(*phi, s, &stats);
        const Rgb8 want = lskit::sampleColormap(lskit::Colormap::Viridis, t);
        std::size_t hits = 0, other = 0;
        for (int y = 0; y < img.height(); ++y)
            for (int x = 0; x < img.width(); ++x) {
                const Rgb8 p = img.pixel(x, y);
                if (p == kBlack) continue;
                ++hits;
                other += p != want;
            }
        EXPECT_GT(hits, 1000u);
        EXPECT_EQ(other, 0u) << "t = " << t;
        if (!range) { // robust range of a constant widened about it
            EXPECT_LT(stats.range[0], 3.0);
            EXPECT_GT(stats.range[1], 3.0);
        }
    }
}

/// A float grid with the level set's topology holding the world z coordinate of each voxel.
openvdb::FloatGrid::Ptr heightGrid(const openvdb::FloatGrid& phi)
{
    auto g = constantGrid(phi, 0, "height");
    for (auto it = g->beginValueOn(); it; ++it) it.setValue(float(g->transform().indexToWorld(it.getCoord()).z()));
    return g;
}

TEST(Render, ColourBarLegend)
{
    const auto phi = sphere(1.0, {0, 0, 0}, 0.03);
    const auto z = heightGrid(*phi);
    lskit::RenderSettings s = plainSettings(320, 240);
    s.color = lskit::ColorMode::Scalar;
    s.colorGrid = z.get();
    s.colormap = lskit::Colormap::Hsv;
    // Unshaded, so every surface pixel is a bright colormap colour (one channel ≥ 200), and a range
    // wider than the data, so the surface shows t ∈ [0.25, 0.75] only: the ends are the bar's.
    s.ambient = 1;
    s.diffuse = 0;
    s.specular = 0;
    s.range = std::array<double, 2>{-2, 2};
    const Image with = lskit::renderLevelSet(*phi, s);
    s.colorBar = false;
    const Image without = lskit::renderLevelSet(*phi, s);

    const Rgb8 top = lskit::sampleColormap(lskit::Colormap::Hsv, 1.0);
    const Rgb8 bottom = lskit::sampleColormap(lskit::Colormap::Hsv, 0.0);
    int topRow = -1, bottomRow = -1, barX0 = 1 << 30;
    for (int y = 0; y < 240; ++y)
        for (int x = 0; x < 320; ++x) {
            const Rgb8 p = with.pixel(x, y);
            if (p == top && topRow < 0) topRow = y;
            if (p == bottom) bottomRow = y;
            if (p == top || p == bottom) barX0 = std::min(barX0, x);
        }
    ASSERT_GE(topRow, 0) << "no t = 1 colour";
    ASSERT_GE(bottomRow, 0) << "no t = 0 colour";
    EXPECT_LT(topRow, 60);
    EXPECT_GT(bottomRow, 180);
    EXPECT_GT(barX0, 320 * 3 / 4);
    // Labels and title: dark ink in the right third; none without the bar.
    auto ink = [](const Image& img, int x0, int x1) {
        int n = 0;
        for (int y = 0; y < img.height(); ++y)
            for (int x = x0; x < x1; ++x) {
                const Rgb8 p = img.pixel(x, y);
                n += p[0] > 10 && p[0] < 90 && p[1] < 90 && p[2] < 90; // ink (30, 30, 36), anti-aliased
            }
        return n;
    };
    EXPECT_GT(ink(with, 320 * 2 / 3, 320), 40);
    EXPECT_EQ(ink(without, 0, 320), 0);
    // The object is framed left of the legend: the surface's right edge moves left, clear of the bar.
    auto surfaceRight = [](const Image& img, int xEnd) {
        int right = -1;
        for (int y = 0; y < img.height(); ++y)
            for (int x = 0; x < xEnd; ++x) {
                const Rgb8 p = img.pixel(x, y);
                if (std::max({p[0], p[1], p[2]}) >= 200) right = std::max(right, x);
            }
        return right;
    };
    const int rWith = surfaceRight(with, barX0), rWithout = surfaceRight(without, 320);
    EXPECT_GT(rWith, 0);
    EXPECT_LT(rWith, rWithout);
    EXPECT_LT(rWith, barX0 - 20);
}

// ------------------------------------------------------------------------------------------------
// Arrows.

/// The analytic outward normal of a sphere centred at `centre` on the level set's topology.
openvdb::Vec3SGrid::Ptr sphereNormals(const openvdb::FloatGrid& phi, const Vec3d& centre)
{
    auto g = openvdb::Vec3SGrid::create(openvdb::Vec3s(0));
    g->setTransform(phi.transform().copy());
    g->tree().topologyUnion(phi.tree());
    for (auto it = g->beginValueOn(); it; ++it)
        it.setValue(openvdb::Vec3s((g->transform().indexToWorld(it.getCoord()) - centre).unit()));
    g->setName("normal");
    return g;
}

TEST(Render, ArrowsAreDrawnOnVisibleSurfaceOnly)
{
    // A big sphere in front, a small one hidden right behind it (seen from the front, -y).
    const auto front = sphere(1.0, {0, 0, 0}, 0.04);
    const auto behind = sphere(0.4, {0, 2.0f, 0}, 0.04);
    auto both = front->deepCopy();
    {
        auto b = behind->deepCopy();
        openvdb::tools::csgUnion(*both, *b);
    }
    auto normals = sphereNormals(*front, Vec3d(0, 0, 0));
    // Normals for the hidden sphere too, so arrows would be drawn there if the depth test failed.
    {
        auto nb = sphereNormals(*behind, Vec3d(0, 2, 0));
        normals->tree().combineExtended(nb->tree(), [](openvdb::CombineArgs<openvdb::Vec3s>& a) {
            a.setResult(a.aIsActive() ? a.a() : a.b());
            a.setResultIsActive(a.aIsActive() || a.bIsActive());
        });
    }
    lskit::RenderSettings s = plainSettings(300, 300);
    lskit::Camera cam;
    cam.eye = glm::dvec3(0, -7, 0);
    cam.target = glm::dvec3(0, 0, 0);
    s.camera = cam;
    s.arrowGrid = normals.get();
    s.arrowSpacing = 0.25;
    s.arrowColor = {0, 0, 255};
    lskit::RenderStats one, two;
    const Image a = lskit::renderLevelSet(*front, s, &one);
    const Image b = lskit::renderLevelSet(*both, s, &two);
    EXPECT_GT(one.arrows, 20u);
    // Front-facing samples only: fewer than all the sphere's samples (~4πR²/spacing² ≈ 200).
    EXPECT_LT(one.arrows, 150u);
    EXPECT_EQ(two.arrows, one.arrows); // none on the hidden sphere
    EXPECT_EQ(a.bytes(), b.bytes());
    int blue = 0;
    for (int y = 0; y < 300; ++y)
        for (int x = 0; x < 300; ++x) {
            const Rgb8 p = a.pixel(x, y);
            blue += p[2] > p[0] + 60 && p[2] > p[1] + 60;
        }
    EXPECT_GT(blue, 100);
}

// ------------------------------------------------------------------------------------------------
// Determinism.

TEST(Render, DeterministicAcrossRunsAndThreadCounts)
{
    const auto phi = fromScene(R"({"lskit": 1, "voxel_size": 0.03, "shape": {"type": "difference", "children": [
        {"type": "box", "size": [1.6, 1.6, 1.6], "rounding": 0.1},
        {"type": "sphere", "radius": 1.0, "center": [0.5, -0.5, 0.5]}]}})");
    const auto z = heightGrid(*phi);
    auto normals = openvdb::Vec3SGrid::create(openvdb::Vec3s(0));
    normals->setTransform(phi->transform().copy());
    normals->tree().topologyUnion(phi->tree());
    for (auto it = normals->beginValueOn(); it; ++it) it.setValue(openvdb::Vec3s(0, 0, 1));
    lskit::RenderSettings s;
    s.width = 240;
    s.height = 180;
    s.samples = 2;
    s.color = lskit::ColorMode::Scalar;
    s.colorGrid = z.get();
    s.arrowGrid = normals.get();
    const Image a = lskit::renderLevelSet(*phi, s);
    const Image b = lskit::renderLevelSet(*phi, s);
    EXPECT_EQ(a.bytes(), b.bytes());
    for (std::size_t threads : {1u, 2u, 3u}) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
        EXPECT_EQ(lskit::renderLevelSet(*phi, s).bytes(), a.bytes()) << threads << " thread(s)";
    }
}

// ------------------------------------------------------------------------------------------------
// Errors and interruption.

TEST(Render, RejectsGridsThatAreNotLevelSets)
{
    auto fog = sphere(1.0, {0, 0, 0}, 0.1);
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    lskit::RenderSettings s = plainSettings(40, 30);
    try {
        lskit::renderLevelSet(*fog, s);
        ADD_FAILURE() << "no throw";
    } catch (const lskit::InputError& e) {
        EXPECT_TRUE(contains(e.what(), "not a level set")) << e.what();
    }
    auto empty = openvdb::FloatGrid::create(0.3f);
    empty->setGridClass(openvdb::GRID_LEVEL_SET);
    EXPECT_THROW(lskit::renderLevelSet(*empty, s), lskit::InputError);
    const auto phi = sphere(1.0, {0, 0, 0}, 0.1);
    s.samples = 5;
    EXPECT_THROW(lskit::renderLevelSet(*phi, s), lskit::InputError);
    s.samples = 1;
    s.color = lskit::ColorMode::Scalar; // without a colour grid
    EXPECT_THROW(lskit::renderLevelSet(*phi, s), lskit::InputError);
}

TEST(Render, PreviewNamesMissingGridsAndListsThePresentOnes)
{
    const auto phi = sphere(1.0, {0, 0, 0}, 0.1);
    const auto z = heightGrid(*phi);
    openvdb::GridPtrVec grids{phi, z};
    lskit::RenderSettings s = plainSettings(40, 30);
    lskit::PreviewRequest req;
    req.color = "curl";
    try {
        lskit::renderPreview(grids, req, s, "in.vdb");
        ADD_FAILURE() << "no throw";
    } catch (const lskit::BadFileError& e) {
        EXPECT_TRUE(contains(e.what(), "curl")) << e.what();
        EXPECT_TRUE(contains(e.what(), "\"surface\"")) << e.what();
        EXPECT_TRUE(contains(e.what(), "\"height\"")) << e.what();
        EXPECT_EQ(e.path(), "in.vdb");
    }
    req.color = "height";
    std::vector<std::string> computed;
    EXPECT_NO_THROW(lskit::renderPreview(grids, req, s, "in.vdb", nullptr, &computed));
    EXPECT_TRUE(computed.empty());
    req.color = "gradient"; // a vector operator cannot colour
    EXPECT_THROW(lskit::renderPreview(grids, req, s, "in.vdb"), lskit::InputError);
    req.surface = "height"; // not a level set
    try {
        lskit::renderPreview(grids, req, s, "in.vdb");
        ADD_FAILURE() << "no throw";
    } catch (const lskit::BadFileError& e) {
        EXPECT_TRUE(contains(e.what(), "not a float level set")) << e.what();
    }
    req.surface = "";
    req.color = "normal";
    req.arrows = "height"; // not a vector grid
    EXPECT_THROW(lskit::renderPreview(grids, req, s, "in.vdb"), lskit::BadFileError);
    // No level set at all.
    EXPECT_THROW(lskit::renderPreview({z}, lskit::PreviewRequest{}, s, "in.vdb"), lskit::BadFileError);
}

// Curvature the grids lack is computed from the level set: a sphere of radius R has H = 1/R, so
// with the range 1/R ± 0.5 the unshaded disc has the colormap's middle colour, to within 12 levels
// per channel (an error in H of about ±0.05, 4 % of 1/R, well above the 2nd-order stencil's error at
// 40 voxels per radius) on all but 1 % of the pixels.
TEST(Render, PreviewComputesMissingCurvature)
{
    const double R = 0.8;
    const auto phi = sphere(R, {0, 0, 0}, 0.02);
    lskit::RenderSettings s = plainSettings(240, 180);
    s.ambient = 1;
    s.diffuse = 0;
    s.specular = 0;
    s.colorBar = false;
    s.colormap = lskit::Colormap::Viridis;
    s.range = std::array<double, 2>{1 / R - 0.5, 1 / R + 0.5};
    lskit::PreviewRequest req;
    req.color = "mean_curvature";
    std::vector<std::string> computed;
    const Image img = lskit::renderPreview({phi}, req, s, "mem", nullptr, &computed);
    EXPECT_EQ(computed, (std::vector<std::string>{"mean_curvature"}));
    const Rgb8 mid = lskit::sampleColormap(lskit::Colormap::Viridis, 0.5);
    std::size_t hits = 0, far = 0;
    int worst = 0;
    for (int y = 0; y < img.height(); ++y)
        for (int x = 0; x < img.width(); ++x) {
            const Rgb8 p = img.pixel(x, y);
            if (p == kBlack) continue;
            ++hits;
            int d = 0;
            for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(p[k]) - int(mid[k])));
            far += d > 12;
            worst = std::max(worst, d);
        }
    EXPECT_GT(hits, 3000u);
    EXPECT_LT(double(far), 0.01 * hits) << far << " of " << hits << ", worst " << worst;

    // Gradient arrows computed the same way.
    computed.clear();
    lskit::RenderStats stats;
    req.color = "none";
    req.arrows = "gradient";
    lskit::renderPreview({phi}, req, s, "mem", &stats, &computed);
    EXPECT_EQ(computed, (std::vector<std::string>{"gradient"}));
    EXPECT_GT(stats.arrows, 10u);
}

TEST(Render, WritePreviewWritesThePicture)
{
    TempDir dir;
    const auto phi = sphere(1.0, {0, 0, 0}, 0.1);
    lskit::RenderSettings s = plainSettings(64, 48);
    const std::string png = (dir / "p.png").string();
    const lskit::RenderStats st = lskit::writePreview(png, {phi}, lskit::PreviewRequest{}, s, "out.vdb");
    const Image back = lskit::readPng(png);
    s.color = lskit::ColorMode::Normal; // the request's colour ("normal" by default) decides
    EXPECT_EQ(back.bytes(), lskit::renderLevelSet(*phi, s).bytes());
    EXPECT_GT(st.hitPixels, 0u);
    lskit::PreviewRequest bad;
    bad.color = "curl";
    lskit_test::writeFile(png, "old");
    EXPECT_THROW(lskit::writePreview(png, {phi}, bad, s, "out.vdb"), lskit::BadFileError);
    EXPECT_EQ(lskit_test::readFile(png), "old");
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"p.png"}));
}

TEST(Render, InterruptedThrows)
{
    const auto phi = sphere(1.0, {0, 0, 0}, 0.05);
    lskit::RenderSettings s = plainSettings(200, 200);
    int polls = 0;
    s.interrupted = [&] { return ++polls > 3; };
    std::vector<double> progress;
    s.progress = [&](double f) { progress.push_back(f); };
    EXPECT_THROW(lskit::renderLevelSet(*phi, s), lskit::Interrupted);
    EXPECT_FALSE(progress.empty());
    EXPECT_LT(progress.back(), 1.0);
    s.interrupted = {};
    progress.clear();
    lskit::renderLevelSet(*phi, s);
    ASSERT_FALSE(progress.empty());
    EXPECT_DOUBLE_EQ(progress.back(), 1.0);
    EXPECT_TRUE(std::is_sorted(progress.begin(), progress.end()));
}

// ------------------------------------------------------------------------------------------------
// The command line.

std::string writeSphereVdb(const TempDir& dir)
{
    const auto scene = dir / "s.json";
    lskit_test::writeFile(scene, R"({"lskit": 1, "voxel_size": 0.05, "shape": {"type": "sphere", "radius": 0.6}})");
    const std::string vdb = (dir / "s.vdb").string();
    const auto r = runCli({"build", scene.string(), "-o", vdb, "-q"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    return vdb;
}

TEST(RenderCli, WritesPngOfTheRequestedSize)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir);
    const std::string png = (dir / "p.png").string();
    const auto r = runCli({"render", vdb, "-o", png, "--size", "160x120", "--view", "top", "--samples", "1"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "wrote")) << describe(r);
    const Image img = lskit::readPng(png);
    EXPECT_EQ(img.width(), 160);
    EXPECT_EQ(img.height(), 120);
    // Quiet: nothing printed; an explicit camera works.
    const auto q = runCli({"render", vdb, "-o", png, "--size", "64x48", "--camera", "0,-4,0,0,0,0,35", "-q",
                           "--color", "none"});
    ASSERT_EQ(q.exitCode, 0) << describe(q);
    EXPECT_TRUE(q.out.empty()) << describe(q);
    EXPECT_EQ(lskit::readPng(png).width(), 64);
}

TEST(RenderCli, HelpListsItsOptions)
{
    const auto r = runCli({"render", "--help"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    for (const char* opt : {"--output", "--grid", "--color", "--colormap", "--range", "--size", "--view", "--camera",
                            "--arrows", "--samples", "--quiet"})
        EXPECT_TRUE(contains(r.out, opt)) << opt << "\n" << describe(r);
}

TEST(RenderCli, BadOptionsAreUsageErrorsAndWriteNothing)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir);
    const std::string png = (dir / "p.png").string();
    struct Case {
        std::vector<std::string> extra;
        std::string message;
    };
    for (const Case& c : std::vector<Case>{{{"--size", "800by600"}, "bad size \"800by600\""},
                                           {{"--view", "diagonal"}, "unknown view \"diagonal\""},
                                           {{"--colormap", "jet"}, "jet"},
                                           {{"--range", "5,1"}, "bad range"},
                                           {{"--camera", "1,2,3"}, "bad camera"},
                                           {{"--color", "curl"}, "grids present: \"surface\""},
                                           {{"--grid", "nothing"}, "grids present: \"surface\""}}) {
        std::vector<std::string> args{"render", vdb, "-o", png};
        args.insert(args.end(), c.extra.begin(), c.extra.end());
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_TRUE(contains(r.err, c.message)) << c.message << "\n" << describe(r);
        EXPECT_FALSE(fs::exists(png)) << describe(r);
    }
}

TEST(RenderCli, NonLevelSetGridIsAnError)
{
    TempDir dir;
    auto fog = sphere(0.5, {0, 0, 0}, 0.05);
    fog->setName("density");
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    const std::string vdb = (dir / "fog.vdb").string();
    lskit::writeVdb(vdb, {fog});
    const std::string png = (dir / "p.png").string();
    const auto r = runCli({"render", vdb, "-o", png, "--grid", "density"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "not a float level set")) << describe(r);
    const auto r2 = runCli({"render", vdb, "-o", png});
    EXPECT_EQ(r2.exitCode, 2) << describe(r2);
    EXPECT_TRUE(contains(r2.err, "no float level-set grid")) << describe(r2);
    EXPECT_FALSE(fs::exists(png));
}

TEST(RenderCli, UnwritableOutputLeavesNothing)
{
    TempDir dir;
    const std::string vdb = writeSphereVdb(dir);
    // The output path is an existing directory: an I/O error, nothing written into or beside it.
    fs::create_directory(dir / "out.png");
    const auto before = lskit_test::listDir(dir.path());
    const auto r = runCli({"render", vdb, "-o", (dir / "out.png").string(), "--size", "40x30"});
    EXPECT_EQ(r.exitCode, 1) << describe(r);
    EXPECT_FALSE(r.err.empty());
    EXPECT_TRUE(fs::is_directory(dir / "out.png"));
    EXPECT_TRUE(lskit_test::listDir(dir / "out.png").empty());
    EXPECT_EQ(lskit_test::listDir(dir.path()), before);
    // A missing directory.
    const auto m = runCli({"render", vdb, "-o", (dir / "missing" / "p.png").string(), "--size", "40x30"});
    EXPECT_EQ(m.exitCode, 1) << describe(m);
    EXPECT_FALSE(fs::exists(dir / "missing"));
    // An existing picture is left untouched when the render fails.
    const std::string png = (dir / "keep.png").string();
    lskit_test::writeFile(png, "old");
    const auto bad = runCli({"render", vdb, "-o", png, "--color", "curl"});
    EXPECT_EQ(bad.exitCode, 2) << describe(bad);
    EXPECT_EQ(lskit_test::readFile(png), "old");
}

} // namespace

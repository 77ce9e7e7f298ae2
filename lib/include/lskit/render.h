// SPDX-License-Identifier: Apache-2.0
// lskit/render.h — preview pictures of narrow-band level sets, ray-traced with OpenVDB's
// tools::LevelSetRayIntersector.
//
// Conventions
// - World space is z-up (as the scene format: cylinders, cones and tori stand on the z axis).
//   The views look at the target from: front −y (looking along +y), side +x (looking along −x),
//   top +z (looking down, +y up in the picture), iso (+x, −y, +z) (all three axes visible).
// - The camera is a pinhole with square pixels; `fovDegrees` is the full vertical field of view.
//   Pixel (x, y) has its centre at (x + ½, y + ½); (0, 0) is the top-left corner, as in Image.
// - Distances are in world units; light directions are in camera space: x to the right, y up,
//   z towards the viewer.
// - Shading is Blinn–Phong, two-sided (a surface seen from inside, where a domain clipped it, is
//   lit like its outside): colour = base·(ambient + diffuse·max(0, n·l)) + specular·(n·h)^shininess.
//
// What the picture shows is the trilinear reconstruction of the grid, which is what the
// intersector (OpenVDB's LinearSearchImpl root search) intersects: CSG edges sharper than the
// voxel grid resolves, such as a cap meeting an undercut wall, show voxel-period serrations. They
// are in the level set, not the renderer (a search sampling 8× finer along the rays was tried and
// changed them only slightly), and shrink with the voxel size.
//
// A render is deterministic: each pixel is computed from its own rays (a fixed N×N grid of
// sub-pixel positions, no random sampling), colour ranges come from a sorted selection and arrows
// are drawn in a fixed order, so the same input gives the same bytes for any thread count.
#pragma once

#include "lskit/colormap.h"
#include "lskit/image.h"
#include "lskit/vec.h"

#include <openvdb/openvdb.h>

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace lskit {

/// Standard viewing directions (see the conventions above).
enum class View { Iso, Front, Side, Top };

/// Parses "iso" | "front" | "side" | "top"; throws InputError naming the word and the valid ones.
View parseView(const std::string& name);
const char* viewName(View view);

/// A pinhole camera.
struct Camera {
    glm::dvec3 eye{0, -5, 0};   ///< world position of the eye
    glm::dvec3 target{0, 0, 0}; ///< the point at the centre of the picture
    glm::dvec3 up{0, 0, 1};     ///< world direction that appears upwards (need not be ⟂ to the view)
    double fovDegrees = 30;         ///< full vertical field of view, degrees, in (0, 170)
};

/// A camera at `eye` looking at `target` with a full vertical field of view of `fovDegrees`
/// (degrees). Up is +z, or +y when the camera looks straight along z. Throws InputError on
/// non-finite coordinates, eye == target or a field of view outside (0, 170). (The command line
/// parses its --camera list into these numbers: tools/lskit/options.h.)
Camera makeCamera(const glm::dvec3& eye, const glm::dvec3& target, double fovDegrees = 30);

/// The right-handed camera basis: `forward` towards the target, `right`, and `up` ⟂ to both.
struct CameraBasis {
    glm::dvec3 forward, right, up;
};
/// Throws InputError when eye == target or `up` is parallel to the view direction.
CameraBasis cameraBasis(const Camera& camera);

/// The unit direction of the ray through the picture point (px, py) (pixel units, see conventions).
glm::dvec3 cameraRay(const Camera& camera, int width, int height, double px, double py);

/// Projects a world point to picture coordinates (px, py) and its depth along the view direction
/// (≤ 0: behind the eye, then px, py are meaningless).
std::array<double, 3> projectPoint(const Camera& camera, int width, int height, const glm::dvec3& world);

/// A camera of the given view that frames `box`: all eight corners project inside the rectangle
/// [0, viewportWidth) × [0, height) shrunk by `margin` (a fraction of its half extents on each side,
/// e.g. 0.05) and the box's projection is centred in it and touches the shrunk rectangle on at
/// least one axis. viewportWidth ≤ 0 means the whole width. Throws InputError on an empty box.
Camera frameBox(const Bounds& box, View view, int width, int height, double margin = 0.05,
                double fovDegrees = 30, int viewportWidth = 0);

/// The world bounding box of the zero crossing of a level set: the box of the voxel centres with
/// |φ| ≤ one voxel size, each moved onto the surface along the gradient (x − φ∇φ/|∇φ|², exact for
/// a signed distance), so it matches the surface to well under a voxel — much tighter than the
/// active box, which includes the band. Falls back to the active-voxel box when no voxel is that
/// close. Throws InputError for an empty grid.
Bounds surfaceBoundingBox(const openvdb::FloatGrid& levelSet);

enum class ColorMode {
    None,   ///< plain grey (`baseColor`)
    Normal, ///< the outward unit normal n as RGB = (n + 1)/2
    Scalar, ///< a float grid sampled (trilinearly) at the hit point, through `colormap`
};

enum class Background { Gradient, Flat };

struct RenderSettings {
    int width = 800, height = 600; ///< picture size in pixels
    View view = View::Iso;
    /// An explicit camera; when unset the camera frames surfaceBoundingBox() for `view`.
    std::optional<Camera> camera;
    double fovDegrees = 30;  ///< field of view of framed cameras (degrees, full vertical)
    double margin = 0.06;    ///< framing margin, fraction of the half extents on each side
    /// Rays per pixel along each axis: 1 (one ray through the centre) to 4 (4×4 supersampling).
    int samples = 2;

    ColorMode color = ColorMode::Normal;
    /// ColorMode::Scalar: the float grid to sample (must outlive the call); the surface's transform
    /// need not be shared (it is sampled in world space).
    const openvdb::FloatGrid* colorGrid = nullptr;
    std::string colorLabel;  ///< legend title (default: the colour grid's name)
    Colormap colormap = Colormap::Hsv;
    /// Colour range [lo, hi]; when unset, robustRange() (2–98 %) of the colour grid's values at the
    /// level set's surface voxels (|φ| ≤ ½ voxel), the same for every view of the same file.
    std::optional<std::array<double, 2>> range;
    bool colorBar = true;    ///< draw the colour bar legend (ColorMode::Scalar only)

    Rgb8 baseColor{200, 200, 200};                    ///< ColorMode::None surface colour
    Background background = Background::Gradient;
    Rgb8 backgroundTop{236, 239, 245}, backgroundBottom{168, 175, 188}; ///< Flat uses backgroundTop

    glm::dvec3 lightDirection{-0.45, 0.6, 0.75};  ///< towards the key light, camera space
    double ambient = 0.3, diffuse = 0.7, specular = 0.25, shininess = 40;

    /// Arrows overlay: a vector grid (gradient, normal, ...) drawn as arrows at surface sample points
    /// that the camera sees (depth-tested against the traced surface, front-facing only).
    const openvdb::Vec3SGrid* arrowGrid = nullptr;
    double arrowSpacing = 0; ///< world distance between sample points (0: surface box diagonal / 24)
    double arrowLength = 0;  ///< world length of a unit vector's arrow (0: 0.8 × spacing)
    Rgb8 arrowColor{25, 70, 220};
    double arrowWidth = 1.5; ///< line width in pixels

    /// Polled between bands of rows (on the calling thread); true → throws lskit::Interrupted.
    std::function<bool()> interrupted;
    /// Called on the calling thread with the fraction done, 0..1.
    std::function<void(double)> progress;
};

/// What a render did.
struct RenderStats {
    Camera camera;                 ///< the camera used (framed or given)
    std::array<double, 2> range{0, 0}; ///< the colour range used (ColorMode::Scalar)
    std::size_t hitPixels = 0;     ///< pixels whose centre-most ray hit the surface
    std::size_t arrows = 0;        ///< arrows drawn
    double seconds = 0;            ///< wall time
};

/// Ray-traces the level set (grid class level set, uniform voxels, not empty) into a picture.
/// Throws InputError for a grid that is not a level set, has non-uniform voxels or is empty, for
/// ColorMode::Scalar without a colour grid, and for bad sizes, samples or cameras; Interrupted
/// when `interrupted` says so.
Image renderLevelSet(const openvdb::FloatGrid& levelSet, const RenderSettings& settings,
                     RenderStats* stats = nullptr);

// ------------------------------------------------------------------------------------------------
// Rendering from a set of named grids (a .vdb file's, or a build's result).

/// Which grids to render, by name.
struct PreviewRequest {
    std::string surface;          ///< level set to trace; "" → the first level-set grid
    /// "normal" | "none" | the name of a float grid; the float operators of operators.h
    /// ("mean_curvature", "gaussian_curvature", "laplacian", "k1", "k2") are computed from the level
    /// set (2nd order) when the grids do not contain them.
    std::string color = "normal";
    /// "" (no arrows) | the name of a Vec3f grid; "gradient" / "normal" are computed from the level
    /// set when the grids do not contain them.
    std::string arrows;
};

/// Selects the grids of `request` among `grids` and renders them with `settings` (its colour and
/// arrow fields are filled in from the request). `source` names the grids' origin in error
/// messages (a file name). Throws BadFileError listing the grids present when a named grid is
/// missing (and cannot be computed) or has the wrong type or class. `computed`, when given,
/// receives the names of the grids that had to be computed.
Image renderPreview(const openvdb::GridPtrVec& grids, const PreviewRequest& request,
                    const RenderSettings& settings, const std::string& source,
                    RenderStats* stats = nullptr, std::vector<std::string>* computed = nullptr);

/// renderPreview() and then writePng() (atomic: on any failure nothing is written and an existing
/// picture is untouched). The entry point for `lskit build SCENE -o OUT.vdb --preview OUT.png`:
/// `writePreview(png, {grid}, request, settings, outVdbPath)`.
RenderStats writePreview(const std::string& pngPath, const openvdb::GridPtrVec& grids, const PreviewRequest& request,
                         const RenderSettings& settings, const std::string& source,
                         std::vector<std::string>* computed = nullptr);

/// True when `name` is an operator of operators.h, which renderPreview() computes when missing.
bool canComputePreviewGrid(const std::string& name);

} // namespace lskit

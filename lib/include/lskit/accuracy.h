// SPDX-License-Identifier: Apache-2.0
// lskit/accuracy.h — the stencil accuracy report: how the grid operators (operators.h) and the
// lab's function operators (function_operators.h) converge on surfaces with known curvature.
//
// For each test surface and each voxel size h of a halving sequence, the exact narrow-band level
// set is built with lskit's rasterizer (values = the exact signed distance, stored as float) and
// every grid operator is applied. At every voxel centre x within one voxel of the surface
// (|d(x)| ≤ h, d the exact signed distance in double precision) the derived values are compared
// with the analytic answer for the level set through x: the exact closest point c (Quadric::
// closestPoint, or the torus's closed form), its outward normal n(c), and its principal
// curvatures kᵢ(c) corrected to the offset surface at signed distance d, kᵢ/(1 + d·kᵢ) (a sphere
// of radius R seen from distance d is a sphere of radius R + d). Since φ is a distance, the exact
// |∇φ| is 1 and ½∇²φ is the offset surface's mean curvature.
//
// The function operators are evaluated, for each step ε of a sequence, at surface points (the
// closest points of a subsample of the coarsest level's sample voxels), on two fields with the
// same zero set: the exact signed distance and the algebraic value (f = pᵀQp for quadrics,
// (|p|² + R² − r²)² − 4R²(x² + y²) for the torus). On the surface the level set of both fields
// is the surface itself, so the exact answers are the surface's n, H, K, k1, k2.
//
// Errors are absolute, in the quantity's units (radians; 1; 1/length; 1/length²), as L∞ (max)
// and RMS over the sample points. The observed order between successive levels is
// log(e_prev/e) / log(step_prev/step); NaN where undefined (first level, zero or NaN errors).
// The library computes; the CLI (`lskit accuracy`) formats and plots.
#pragma once

#include "lskit/level_set_ops_accuracy.h"
#include "lskit/warp_accuracy.h"

#include <array>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace lskit {

/// The test surfaces (world units; each about unit size, smallest radius of curvature ≥ 0.5
/// in the compared region).
enum class TestSurface {
    Sphere,              ///< "sphere": radius 1 at the origin
    Ellipsoid,           ///< "ellipsoid": semi-axes 1.2, 1, 0.8
    EllipticCylinder,    ///< "elliptic_cylinder": x²/1² + y²/0.8² = 1, compared for |z| ≤ 0.75
    EllipticCone,        ///< "elliptic_cone": x²/1² + y²/0.8² = z², compared for 1 ≤ z ≤ 2 (away from the apex)
    EllipticParaboloid,  ///< "elliptic_paraboloid": x²/1.4² + y²/1.2² = z, compared for z ≤ 1
    Hyperboloid,         ///< "hyperboloid": one sheet, x²/1² + y²/0.8² − z²/1² = 1, compared for |z| ≤ 0.8
    Torus,               ///< "torus": major radius 1.2, minor radius 0.5, around the z axis
};

const char* testSurfaceName(TestSurface s);
/// A one-line description with the parameters ("ellipsoid 1.2 × 1 × 0.8").
std::string describeTestSurface(TestSurface s);
/// Parses a name; throws InputError naming the bad word and listing the valid ones.
TestSurface parseTestSurface(const std::string& name);
std::vector<TestSurface> allTestSurfaces();

/// What is measured: the three grid schemes of operators.h, and the function operators on the
/// two fields.
enum class AccuracyMethod {
    Central2,     ///< "central2": grid, Scheme::Central2 (OpenVDB's GradStencil / CurvatureStencil)
    Weno5,        ///< "weno5": grid, Scheme::Weno5 (gradient and normal only)
    Central4,     ///< "central4": grid, Scheme::Central4 (lskit's 4th-order stencil)
    FdDistance,   ///< "fd_distance": function operators on the exact signed distance
    FdAlgebraic,  ///< "fd_algebraic": function operators on the algebraic value
};

const char* accuracyMethodName(AccuracyMethod m);
/// True for the grid schemes (the step is a voxel size), false for the function operators (ε).
bool isGridMethod(AccuracyMethod m);
std::vector<AccuracyMethod> allAccuracyMethods();

/// The compared quantities, in this order in AccuracyLevel::error.
enum class Quantity {
    NormalAngle,       ///< "normal_angle": angle between the computed and exact normal, radians
    GradientNorm,      ///< "gradient_norm": | |∇φ| − 1 |, unitless (NaN for fd_algebraic: not a distance)
    MeanCurvature,     ///< "mean_curvature": |H − H_exact|, 1/length (grid: mean_curvature grid;
                       ///< functions: the divergence form ½∇·(∇f/|∇f|))
    GaussianCurvature, ///< "gaussian_curvature": |K − K_exact|, 1/length²
    Principal,         ///< "principal": max(|k1 − k1_exact|, |k2 − k2_exact|), 1/length
    LaplacianH,        ///< "laplacian_h": |½∇²φ − H_exact|, the lab's Laplacian form of H
};
constexpr std::size_t kQuantityCount = 6;
const char* quantityName(Quantity q);
/// Units of the quantity's error ("rad", "1", "1/length", "1/length^2").
const char* quantityUnit(Quantity q);
std::vector<Quantity> allQuantities();

struct ErrorNorms {
    double max; ///< L∞ over the samples (NaN when not measured)
    double rms; ///< root mean square over the samples
};

/// One step of one series.
struct AccuracyLevel {
    double step = 0;          ///< voxel size h (grid methods) or ε (function operators), world units
    std::size_t samples = 0;  ///< points compared
    std::size_t missing = 0;  ///< sample voxels where some derived grid had no active value (skipped)
    double seconds = 0;       ///< wall time of this step (operators and comparison; grid build excluded)
    /// Errors per Quantity (index = enum value); {NaN, NaN} when the method does not provide it
    /// (weno5 curvatures, fd_algebraic gradient norm).
    std::array<ErrorNorms, kQuantityCount> error{};
    /// Observed orders of the max and RMS errors against the previous step (NaN on the first).
    std::array<ErrorNorms, kQuantityCount> order{};
};

struct AccuracySeries {
    TestSurface surface;
    AccuracyMethod method;
    std::vector<AccuracyLevel> levels; ///< in the order of the steps (decreasing)
};

struct AccuracySettings {
    /// Number of voxel sizes: coarsest, coarsest/2, … (1 ≤ levels ≤ 8).
    int levels = 5;
    /// The first voxel size, world units (0 < coarsest ≤ 0.25). The finest voxel size
    /// coarsest / 2^(levels−1) must be ≥ 1/1024 (the band of the finest sphere then has ~1e8
    /// voxels; anything finer is refused rather than exhausting memory).
    double coarsest = 0.125;
    std::vector<TestSurface> surfaces = allTestSurfaces();
    std::vector<AccuracyMethod> methods = allAccuracyMethods();
    /// The steps ε of the function operators, world units, each finite and > 0.
    std::vector<double> epsilons = {1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6};
    /// At most this many surface points for the function operators (≥ 1).
    std::size_t functionSamples = 400;
    /// Also measure the level-set operations (offset, shell, open, close) against their exact
    /// answers (level_set_ops_accuracy.h), at `levelSetOpVoxelSize` (world units, 0 < h ≤ 0.1).
    bool levelSetOps = true;
    double levelSetOpVoxelSize = 0.025;
    /// Also measure the redistanced warps (twist, bend) and the curvature on them against closed
    /// forms and a fine build (warp_accuracy.h), at `warpVoxelSize` (world units, 0 < h ≤ 0.05).
    bool warps = true;
    double warpVoxelSize = 0.025;
    /// Polled between steps; when it returns true runAccuracy throws Interrupted.
    std::function<bool()> interrupted;
};

struct AccuracyReport {
    AccuracySettings settings;          ///< as run (interrupted cleared)
    std::vector<double> voxelSizes;     ///< the grid steps, coarsest first
    std::vector<AccuracySeries> series; ///< surface-major, methods in settings order
    /// The level-set operations' errors (empty when settings.levelSetOps is false).
    std::vector<LevelSetOpAccuracy> levelSetOps;
    /// The warped shapes' errors (empty when settings.warps is false).
    std::vector<WarpAccuracy> warps;
    double seconds = 0;                 ///< total wall time

    /// The series of (surface, method), or nullptr when it was not run.
    const AccuracySeries* find(TestSurface s, AccuracyMethod m) const;
};

/// Runs the sweep. Throws InputError for bad settings (levels, coarsest, empty lists, bad ε),
/// Interrupted when the hook fires.
AccuracyReport runAccuracy(const AccuracySettings& settings);

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/level_set_ops.h — level-set operations: offset, shell, opening, closing and smoothing.
//
// Conventions: φ is a signed distance in world units, negative inside. An offset by d grows the
// solid by d (d > 0: dilation, the Minkowski sum with a ball of radius d; d < 0: erosion). The
// shell of thickness t is the wall {|φ| ≤ t/2}. Opening by r is erosion then dilation by r,
// closing by r is dilation then erosion by r.
//
// Offsets and shells return the exact signed distance of the result (up to the interpolation of
// the input grid), not φ − d. On the side of the new surface facing away from the input surface
// (outside a dilation, inside an erosion) φ − d is the distance and is taken as it is. On the
// other side it is a lower bound, attained except near edges and creases: each voxel tests it,
// on the analytic field when one is given (inputField) or else on the grid (p + (d − φ)·n, n the
// unit gradient of a C¹ tricubic Catmull-Rom interpolant φ̃, must lie on {φ̃ = d}: two
// evaluations), and only where the test fails is projected onto {φ̃ = d} by Newton and tangential
// steps (the 64 taps read straight from at most 8 leaf buffers), then checked against its
// projected neighbours' feet. An offset of a grid (no analytic field; also both stages of open
// and close) first tries scattering feet: the voxels within 0.55 voxel of the surface are
// projected onto φ̃'s zero set (foot, normal, principal curvatures from φ̃'s Hessian), each paints
// the result-band voxels along its normal ray with |x − foot| (an atomic minimum: the same result
// in any thread order), and each painted voxel takes the smallest osculating-circle distance over
// its own and its neighbours' seeds, projected onto φ̃ only where nearby seeds disagree; only the
// result's band is computed. Its lower bounds (the side facing the input surface) are confirmed
// once per seed rather than per voxel: the ball of radius |d| on the grown side at each seed's
// foot must meet the surface nowhere else, by the feet and models the rays left around its centre
// (then every point of that side lies on such a ball, and D − d is the distance). It falls back
// to the layered extension below wherever its model does not hold (curvature × reach above 0.5,
// a voxel no seed reaches, a ball not clear to 5e-3 voxel: creases, gaps); a voxel whose
// projection fails (φ̃'s gradient vanishing between two surfaces) takes the nearest foot of its
// neighbours within 3 voxels and projects from there. Opening and closing of a grid first ask
// the same of the ball of radius r on the side the first stage grows into, from the seeds and
// the rays' paint alone; if it rolls freely along the whole surface, the shape is its own opening
// (closing) and the input's distances are the result, else the two stages run. Where the band must reach
// beyond the input's it is extended first:
// the feet of the voxels near the surface are carried outward from the frontier of the last
// layer only (26 neighbours), the layers ordered by distance, each new voxel's foot refined on
// φ̃'s zero set as it is accepted (so the next layer starts from exact feet) where the operation
// reads exact distances: the result's values and the interpolant's reach of the new level.
// Smoothing (mean, gaussian) filters leaf-parallel on the leaf buffers a band widened by the
// filter's reach with upwind distances (each face-neighbour layer found on 512-bit leaf masks and
// filled on the leaf buffers, two passes a layer); the median runs on the band itself (it commutes
// with clamping to the band) by a selection network of the 27 values, eight voxels at a time. The
// mean and gaussian then divide φ by its central-difference |∇φ| near the surface where that is
// within 5 % of 1 (box filters lower |∇φ| by about their variance times the curvature squared; the
// zero set and the signs are kept); every filter then projects the voxels whose |∇φ| is still off
// 1 by more than 1 % (gaussian and median with their neighbours); mean curvature and Laplacian
// flow use OpenVDB's LevelSetFilter
// (smoothLevelSet).
//
// The scene nodes of the same names (scene.h, docs/scene-format.md) run these functions on their
// child built with a widened band (or, for a primitive child, rasterize φ − d directly). All run
// in parallel over leaves (TBB), keep the grid's transform, name and metadata, return a band of
// settings.halfWidth voxels, and throw InputError for bad arguments, EmptyResult for no surface.
#pragma once

#include "lskit/error.h"
#include "lskit/redistance.h"

#include <openvdb/openvdb.h>

#include <functional>
#include <string>
#include <vector>

namespace lskit {

/// The operation removed the whole shape (or left no surface in the grid).
class EmptyResult : public InputError {
public:
    using InputError::InputError;
};

/// The smoothing filters of OpenVDB's tools::LevelSetFilter.
enum class SmoothFilter { Mean, Gaussian, Median, MeanCurvature, Laplacian };

/// "mean", "gaussian", "median", "mean_curvature", "laplacian".
const char* smoothFilterName(SmoothFilter f);
/// All names, in the order of the enum.
const std::vector<std::string>& smoothFilterNames();
/// The filter of a name; throws InputError naming the known filters (with a did-you-mean).
SmoothFilter parseSmoothFilter(const std::string& name);

/// One operation, as a scene node or a `lskit filter` option holds it.
struct LevelSetOp {
    enum class Kind { Offset, Shell, Open, Close, Smooth };
    Kind kind = Kind::Offset;
    /// Offset: distance d (world units, > 0 grows). Shell: thickness t (world units, > 0).
    /// Open/Close: radius r (world units, ≥ 0). Unused by Smooth.
    double amount = 0;
    SmoothFilter filter = SmoothFilter::Mean;  ///< Smooth only
    int iterations = 1;                        ///< Smooth only, ≥ 1
    int width = 1;                             ///< Smooth only: filter radius, voxels, ≥ 1

    /// How far (world units) the input's band must reach beyond the result's band for the
    /// operation to be exact: |d|, t/2, 2r; for Smooth iterations·width voxels (`voxelSize`).
    double reach(double voxelSize) const;
    /// "offset 0.1", "shell 0.02", "open 0.03", "smooth mean:2:1" (for metadata and messages).
    std::string describe() const;
    /// Throws InputError when a number is not finite or out of range.
    void validate() const;
};

/// Options shared by the operations.
struct LevelSetOpSettings {
    /// Half width of the result's band, voxels (≥ 1).
    double halfWidth = 3;
    /// True when the input's active values are exact signed distances (a build, a mesh
    /// conversion): then φ − d is used as it is on the side where it is exact. False (after a
    /// smoothing filter, or for an input of unknown quality): every voxel is projected.
    bool exactInput = true;
    /// Polled once per leaf in every pass; when it returns true the operation throws Interrupted.
    std::function<bool()> interrupted;
    /// Optional (scene nodes): an analytic field whose zero set is the input's surface (1-Lipschitz,
    /// callable from many threads; footPoint() of redistance.h is run on it). With it, a voxel on
    /// the side of the new surface where φ − d is only a lower bound takes that bound when it is
    /// attained — when the point p + (d − φ)·∇φ, reached along the ray from p's own foot, is at
    /// distance d from the input surface — and is projected onto the interpolant only where it is
    /// not (near the new surface's creases). Offset and shell only; exactInput must be true.
    Field inputField;
};

/// The exact signed distance of the offset solid {φ ≤ d} (see the file comment). The input must
/// be a level set (FloatGrid, uniform voxels) whose band is at least 2 voxels wide; its band is
/// extended as far as needed. Throws EmptyResult when an erosion removes everything.
openvdb::FloatGrid::Ptr offsetLevelSet(const openvdb::FloatGrid& grid, double distance,
                                       const LevelSetOpSettings& settings = {});
/// The exact signed distance of the wall {|φ| ≤ t/2}, t > 0 (world units).
openvdb::FloatGrid::Ptr shellLevelSet(const openvdb::FloatGrid& grid, double thickness,
                                      const LevelSetOpSettings& settings = {});
/// Opening (erosion then dilation by r ≥ 0, world units), each stage exact.
openvdb::FloatGrid::Ptr openLevelSet(const openvdb::FloatGrid& grid, double radius,
                                     const LevelSetOpSettings& settings = {});
/// Closing (dilation then erosion by r ≥ 0, world units), each stage exact.
openvdb::FloatGrid::Ptr closeLevelSet(const openvdb::FloatGrid& grid, double radius,
                                      const LevelSetOpSettings& settings = {});
/// `iterations` passes of OpenVDB's filter of that name (radius `width` voxels, ignored by the flows),
/// then renormalized as far as needed: |∇φ| = 1 within 1 % (central differences) in the band; mean,
/// gaussian and median on our leaf buffers (see the file comment), the flows by LevelSetFilter.
openvdb::FloatGrid::Ptr smoothLevelSet(const openvdb::FloatGrid& grid, SmoothFilter filter, int iterations = 1,
                                       int width = 1, const LevelSetOpSettings& settings = {});
/// Applies one operation (dispatch over LevelSetOp::kind).
openvdb::FloatGrid::Ptr applyLevelSetOp(const openvdb::FloatGrid& grid, const LevelSetOp& op,
                                        const LevelSetOpSettings& settings = {});

/// The exact signed distance, at every active voxel of `grid`, to the level set {φ̃ = level}
/// of the input's interpolant (the core of the operations above; `grid` must already have a band
/// covering level ± (halfWidth + 3) voxels). The result is trimmed to settings.halfWidth.
openvdb::FloatGrid::Ptr levelSetAt(const openvdb::FloatGrid& grid, double level, const LevelSetOpSettings& settings);

/// True when some voxel or tile of `grid` is inside (negative): false for an empty solid.
bool hasInside(const openvdb::FloatGrid& grid);

/// Extends the band of a level set with exact distances to its zero set so that every voxel with
/// distance in [lo, hi] (world units) is active; values already active are kept. Returns the
/// extended grid (background max(|lo|, |hi|) + one voxel, or the input's when larger).
openvdb::FloatGrid::Ptr extendBand(const openvdb::FloatGrid& grid, double lo, double hi,
                                   const std::function<bool()>& interrupted = {});

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/operators.h — differential operators on narrow-band level-set grids.
//
// Each operator reads a FloatGrid level set φ (a signed distance in world units, negative inside)
// and returns a new grid with φ's transform and with active voxels only where the operator's
// stencil fits entirely inside φ's active band: values near the band's edge, where a stencil
// would read the background, are meaningless and are left out (inactive, background value)
// rather than written. Work is done in parallel over leaf nodes; results do not depend on the
// thread count.
//
// Conventions (as in quadric.h): the normal n = ∇φ/|∇φ| points outward; mean curvature
// H = ½∇·n = (k1 + k2)/2, Gaussian curvature K = k1·k2, k1 ≥ k2, so a sphere of radius R has
// H = 1/R, K = 1/R², k1 = k2 = 1/R. Curvatures are in 1/world length; the Laplacian ∇²φ in
// 1/world length (for a distance to a surface it equals 2H of the level set through the voxel).
//
// Order 2 uses OpenVDB's stencils (math::GradStencil / CurvatureStencil, and math::WenoStencil
// for the upwind gradient); order 4 uses wider 4th-order central differences of φ (5 points per
// axis for first and second derivatives, and the matching mixed derivatives), evaluated in double
// from φ's float values, then the closed-form H and K of quadric.h (Goldman 2005). For H, K and
// the Laplacian, order 4 also has a rounding filter: a wider 4th-order fit of the Hessian (all
// voxels with |offset|² ≤ 8) with about half the float-rounding noise replaces the compact
// formula's value wherever the two differ by no more than the rounding of the stored values can
// explain (docs/operators.md, "Stencils"); it never changes which voxels are active. Principal
// curvatures clamp H² − K at zero, so umbilic points (spheres) give k1 = k2 = H, never NaN.
#pragma once

#include <openvdb/openvdb.h>

#include <functional>
#include <string>
#include <vector>

namespace lskit {

/// The derived grids lskit knows, by their grid names.
enum class Operator {
    Gradient,          ///< "gradient", Vec3f, ∇φ (1 for a true distance, unitless)
    Normal,            ///< "normal", Vec3f, ∇φ/|∇φ|
    Laplacian,         ///< "laplacian", float, ∇²φ, 1/length
    MeanCurvature,     ///< "mean_curvature", float, H, 1/length
    GaussianCurvature, ///< "gaussian_curvature", float, K, 1/length²
    K1,                ///< "k1", float, larger principal curvature, 1/length
    K2,                ///< "k2", float, smaller principal curvature, 1/length
};

/// Finite-difference scheme.
enum class Scheme {
    Central2,  ///< 2nd-order central differences (OpenVDB's GradStencil / CurvatureStencil)
    Weno5,     ///< 5th-order WENO upwind gradient (math::WenoStencil); gradient and normal only,
               ///< curvatures fall back to Central2
    Central4,  ///< 4th-order central differences on a radius-2 stencil (lskit's own), with a
               ///< rounding filter for H, K and the Laplacian (see above)
};

/// The grid name of an operator ("mean_curvature", ...).
const char* operatorName(Operator op);
/// Parses a grid name; throws InputError naming the bad word and listing the valid ones.
Operator parseOperator(const std::string& name);
/// All operators, in enum order.
std::vector<Operator> allOperators();

/// Half width, in voxels, of the stencil of `scheme` (1 for Central2, 3 for Weno5, 2 for Central4):
/// a voxel gets a derived value only when every voxel within this distance along each axis (and
/// the diagonal neighbours the mixed derivatives use) is active in φ.
///
/// Precisely, the topology rule: an output voxel is active iff it is active in φ and so is every
/// offset of the scheme's support, the union of what all operators of that scheme read (so every
/// grid of one scheme has the same active set, Weno5's Laplacian and curvatures being Central2's):
///   * Central2: the 6 face neighbours (±1 on one axis) and the 12 edge neighbours (±1, ±1 on two
///     axes) — CurvatureStencil's 19-point stencil;
///   * Weno5: ±1, ±2, ±3 on each axis (WenoStencil) for gradient and normal; the Laplacian and
///     the curvatures are Central2's (values and support: operatorScheme());
///   * Central4: ±1, ±2 on each axis and, in each of the three coordinate planes, the offsets
///     (±1, ±1), (±2, ±1), (±1, ±2) of the 4th-order mixed derivatives (48 offsets in all). Its
///     rounding filter also reads (±2, ±2, 0), (±2, ±1, ±1), (±1, ±1, ±1) and permutations, but
///     only where they are active; elsewhere the voxel keeps the compact formula's value.
/// A voxel at distance d from the surface therefore keeps its values when d + reach < band, with
/// reach √2 voxels for Central2, √5 for Central4 and 3 for Weno5 along the worst direction: with
/// the default band of 3 voxels Central2 covers every voxel within one voxel of the surface;
/// Central4 and Weno5 need a band of 4 for that (fullCoverageHalfWidth). Inactive output voxels
/// hold 0, the background of every derived grid.
int stencilRadius(Scheme scheme);
/// How far, in voxels, the support of `scheme` reaches from its centre along the worst direction:
/// √2 (Central2: the edge neighbours), √5 (Central4: the (±2, ±1) offsets), 3 (Weno5: ±3 on an
/// axis).
double stencilReach(Scheme scheme);
/// The smallest whole half width of φ's band (voxels) with which `scheme` gives a value at every
/// voxel closer than one voxel to the surface: such a voxel's support lies within
/// 1 + stencilReach(scheme) of the surface, strictly, so B = ⌈1 + reach⌉ is enough: 3 for Central2,
/// 4 for Central4 and Weno5. With a narrower band the derived grids have holes next to the surface.
int fullCoverageHalfWidth(Scheme scheme);
/// The scheme `op` is computed with when `scheme` is asked for: `scheme` itself, except that Weno5
/// (an upwind gradient scheme) computes the Laplacian and the curvatures as Central2 does.
Scheme operatorScheme(Scheme scheme, Operator op);
/// The largest fullCoverageHalfWidth() of the operators `ops` under `scheme` (0 for no operator).
int fullCoverageHalfWidth(Scheme scheme, const std::vector<Operator>& ops);

struct OperatorSettings {
    Scheme scheme = Scheme::Central2;
    /// Polled between leaf batches; when it returns true the operator throws lskit::Interrupted.
    std::function<bool()> interrupted;
};

/// Computes `op` on the level set `phi`. The result is named operatorName(op), has phi's
/// transform, grid class GRID_UNKNOWN (vector grids: VEC_COVARIANT for "gradient",
/// VEC_COVARIANT_NORMALIZE for "normal"), and is active exactly where the stencil fits (see above).
/// Throws InputError when phi is not a level set (grid class) or is empty.
openvdb::GridBase::Ptr computeOperator(const openvdb::FloatGrid& phi, Operator op,
                                       const OperatorSettings& settings = {});

/// Several operators at once, sharing one pass of derivatives where possible; results in the
/// order asked.
openvdb::GridPtrVec computeOperators(const openvdb::FloatGrid& phi, const std::vector<Operator>& ops,
                                     const OperatorSettings& settings = {});

} // namespace lskit

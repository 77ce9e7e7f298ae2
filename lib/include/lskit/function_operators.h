// SPDX-License-Identifier: Apache-2.0
// lskit/function_operators.h — the lab's finite-difference operators on analytic fields.
//
// These act on any Field (redistance.h): a primitive's exact distance, a quadric's algebraic
// value f = pᵀQp, a CSG node's Shape::evaluate. Every derivative is a central difference with
// one step ε (world units, > 0), evaluated in double precision:
//
//   gradient      D_i f(x)  = (f(x + ε eᵢ) − f(x − ε eᵢ)) / 2ε
//   Hessian       D_ii f(x) = (f(x + ε eᵢ) − 2 f(x) + f(x − ε eᵢ)) / ε²
//                 D_ij f(x) = (f(x + ε eᵢ + ε eⱼ) − f(x + ε eᵢ − ε eⱼ)
//                              − f(x − ε eᵢ + ε eⱼ) + f(x − ε eᵢ − ε eⱼ)) / 4ε²      (i ≠ j)
//   normal        n_ε(x) = D f(x) / |D f(x)|
//   mean curvature, divergence form (the lab's ½∇·(∇f/|∇f|), discretised with the same central
//   differences, nested):
//                 H_ε(x) = ½ Σᵢ (n_ε,ᵢ(x + ε eᵢ) − n_ε,ᵢ(x − ε eᵢ)) / 2ε
//     i.e. the normal is formed by central differences at the six neighbours x ± ε eᵢ and its
//     divergence is taken by central differences again (f is sampled up to 2ε away).
//   Gaussian curvature (closed form on the FD derivatives, Goldman 2005, as Quadric::curvature):
//                 K_ε = gᵀ adj(Hs) g / |g|⁴,  g = D f, Hs = the FD Hessian above
//   principal curvatures  k1,2 = H_ε ± √max(H_ε² − K_ε, 0)   (clamped: never NaN at umbilics)
//   Laplacian form (the lab's cruder approximation):
//                 H_lap,ε = ½ (D_xx f + D_yy f + D_zz f)
//
// All are O(ε²) accurate for smooth f, until round-off, which grows like u·|f|/ε for first and
// u·|f|/ε² for second derivatives (u ≈ 1.1e-16; |f| counts the size of the values sampled and
// of the coordinates, since x ± ε is rounded too). The Laplacian form equals the mean curvature
// only when f is a signed distance (|∇f| = 1, so ∇·n = Δf); for any other f — the algebraic
// value of a quadric, say — it converges, as ε → 0, to ½Δf, which is not H.
//
// Conventions as in quadric.h: n points outwards (towards f > 0); H = ½∇·n = (k1 + k2)/2,
// K = k1·k2, k1 ≥ k2, so a sphere of radius R (f < 0 inside) has H = 1/R, K = 1/R². Curvatures
// are those of the level set {f = f(x)} through x, in 1/length (for a true distance that level
// set is the offset surface at distance f(x)). Where the FD gradient vanishes the normal is
// (0, 0, 0) and the curvatures are NaN. The functions allocate nothing and are safe to call
// from many threads at once when the field is.
#pragma once

#include "lskit/redistance.h"

#include <glm/glm.hpp>

namespace lskit {

/// Central-difference gradient with step eps (see above). Units: those of f per length.
/// Throws InputError unless eps is finite and > 0.
glm::dvec3 fdGradient(const Field& f, const glm::dvec3& x, double eps);

/// fdGradient normalised (outward, unitless); (0, 0, 0) where the FD gradient is zero.
glm::dvec3 fdNormal(const Field& f, const glm::dvec3& x, double eps);

/// The 3-point / 4-point central-difference Hessian with step eps (symmetric; f per length²).
glm::dmat3 fdHessian(const Field& f, const glm::dvec3& x, double eps);

/// Mean curvature ½∇·(∇f/|∇f|) in the nested divergence form, 1/length.
double fdMeanCurvature(const Field& f, const glm::dvec3& x, double eps);

/// Gaussian curvature from the FD gradient and Hessian (Goldman's closed form), 1/length².
double fdGaussianCurvature(const Field& f, const glm::dvec3& x, double eps);

/// The lab's Laplacian approximation ½(f_xx + f_yy + f_zz), in f per length². It is the mean
/// curvature (1/length) only when f is a signed distance.
double fdLaplacianMeanCurvature(const Field& f, const glm::dvec3& x, double eps);

/// Everything at once, sharing the samples of f.
struct FdCurvature {
    glm::dvec3 gradient{0.0};  ///< D f
    glm::dvec3 normal{0.0};    ///< D f / |D f|, (0,0,0) where D f = 0
    double H = 0;              ///< divergence form ½∇·n
    double K = 0;              ///< Goldman's K on the FD gradient and Hessian
    double k1 = 0, k2 = 0;     ///< H ± √max(H² − K, 0), k1 ≥ k2
    double laplacianH = 0;     ///< ½ (D_xx + D_yy + D_zz) f
};
FdCurvature fdCurvature(const Field& f, const glm::dvec3& x, double eps);

} // namespace lskit

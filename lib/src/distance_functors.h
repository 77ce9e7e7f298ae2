// SPDX-License-Identifier: Apache-2.0
// Private: the distance functors the rasterizers evaluate per voxel, one type per primitive
// type so that the inner loops inline the distance. Shared by rasterize.cpp (one leaf) and
// union_raster.cpp (many leaves in one pass) so that both compute the same bits.
#pragma once

#include "lskit/primitives.h"
#include "lskit/quadric.h"

#include <openvdb/openvdb.h>

#include <glm/glm.hpp>

#include <cmath>

namespace lskit::detail {

/// World distance of a primitive under a similarity: s · d(M⁻¹ p), with M⁻¹ = (lin, shift).
/// One functor type per primitive type so that the rasterizer's inner loop inlines the distance.
template<class P>
struct PlacedDistance {
    const P& prim;
    glm::dmat3 lin;
    glm::dvec3 shift;
    double scale;
    double operator()(const glm::dvec3& p) const { return scale * prim.distance(lin * p + shift); }
};

/// The identity placement: the primitive's own distance.
template<class P>
struct LocalDistance {
    const P& prim;
    double operator()(const glm::dvec3& p) const { return prim.distance(p); }
};

/// A quadric's exact distance, with a cheap test that skips the exact solve for voxels that are
/// certainly outside the band: within distance r of p, |∇f| ≤ |∇f(p)| + r·‖H‖ (H = 2Q₃ₓ₃ is
/// constant), so f changes by less than r·(|∇f(p)| + r‖H‖) there; when |f(p)| exceeds that for
/// r = band, no surface point is within the band of p.
struct QuadricDistance {
    const Quadric& q;
    double hessianNorm; // Frobenius norm of the Hessian, an upper bound of its spectral norm
    explicit QuadricDistance(const Quadric& quadric) : q(quadric)
    {
        const glm::dmat3 h = quadric.hessian();
        double s = 0;
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 3; ++r) s += h[c][r] * h[c][r];
        hessianNorm = std::sqrt(s);
    }
    double operator()(const glm::dvec3& p) const { return q.signedDistance(p); }
    double bandDistance(const glm::dvec3& p, double band) const
    {
        const double f = q.value(p);
        const double reach = band * (glm::length(q.gradient(p)) + band * hessianNorm);
        if (std::abs(f) > reach * (1 + 1e-9)) return std::copysign(2 * band, f);
        return q.signedDistance(p);
    }
    /// The same (with the tighter, still conservative, bounds of Quadric::bandDistancesBlock())
    /// for the 512 voxels of the leaf at `origin`, in SIMD.
    void bandDistancesBlock(const openvdb::Coord& origin, double h, double band, double* out) const
    {
        q.bandDistancesBlock(glm::ivec3(origin.x(), origin.y(), origin.z()), h, band, out);
    }
};

} // namespace lskit::detail

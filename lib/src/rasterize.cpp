#include "lskit/rasterize.h"

#include "rasterize_kernel.h"

#include <openvdb/math/Transform.h>

#include <cmath>
#include <limits>

namespace lskit {

namespace {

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

} // namespace

float bandBackground(double voxelSize, double halfWidth)
{
    const double w = halfWidth * voxelSize;
    float bg = float(w);
    while (double(bg) < w) bg = std::nextafter(bg, std::numeric_limits<float>::infinity());
    return bg;
}

openvdb::math::Transform::Ptr voxelTransform(double voxelSize)
{
    return openvdb::math::Transform::createLinearTransform(voxelSize);
}

openvdb::FloatGrid::Ptr rasterize(const PlacedPrimitive& shape, const RasterSettings& settings)
{
    if (!(settings.voxelSize > 0) || !std::isfinite(settings.voxelSize))
        throw InputError("voxel size must be a finite number > 0");
    if (!(settings.halfWidth >= 1) || !std::isfinite(settings.halfWidth))
        throw InputError("half width must be a finite number >= 1 (voxels)");
    const Bounds bounds = shape.bounds();
    if (const auto* q = std::get_if<Quadric>(&shape.primitive))
        return detail::rasterizeFunction(QuadricDistance(*q), bounds, settings);
    if (const auto* m = std::get_if<MeshSolid>(&shape.primitive)) return m->rasterize(settings);
    return std::visit(
        [&](const auto& prim) -> openvdb::FloatGrid::Ptr {
            using P = std::decay_t<decltype(prim)>;
            if constexpr (std::is_same_v<P, Quadric> || std::is_same_v<P, MeshSolid>) {
                return nullptr; // handled above
            } else {
                if (shape.toWorld.isIdentity())
                    return detail::rasterizeFunction(LocalDistance<P>{prim}, bounds, settings);
                const glm::dmat4& inv = shape.toWorld.inverse();
                const PlacedDistance<P> fn{prim, glm::dmat3(inv), glm::dvec3(inv[3]), shape.toWorld.scale()};
                return detail::rasterizeFunction(fn, bounds, settings);
            }
        },
        shape.primitive);
}

} // namespace lskit

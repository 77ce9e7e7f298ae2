// SPDX-License-Identifier: Apache-2.0
#include "lskit/rasterize.h"

#include "lskit/union_raster.h"

#include "distance_functors.h"
#include "rasterize_kernel.h"

#include <openvdb/math/Transform.h>

#include <cmath>
#include <limits>

namespace lskit {

using detail::LocalDistance;
using detail::PlacedDistance;
using detail::QuadricDistance;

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
    if (std::holds_alternative<SphereSet>(shape.primitive)) return rasterizeUnion({&shape}, settings);
    return std::visit(
        [&](const auto& prim) -> openvdb::FloatGrid::Ptr {
            using P = std::decay_t<decltype(prim)>;
            if constexpr (std::is_same_v<P, Quadric> || std::is_same_v<P, MeshSolid> || std::is_same_v<P, SphereSet>) {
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

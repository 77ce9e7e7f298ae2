// SPDX-License-Identifier: Apache-2.0
// lskit/sample.h — trilinear sampling of a grid over its active voxels only.
//
// Derived grids (operators.h) hold a value only at their active voxels; an inactive voxel holds
// the background 0, which is not a value (a curvature of 0 would be wrong). Renderers and mesh
// attributes therefore sample through sampleActive(): the trilinear weights of the eight corners
// are renormalised over the active ones, and a point with no active corner has no value.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include <cmath>
#include <optional>

namespace lskit {

/// Trilinear interpolation of the active voxels of `acc` at the index-space point `p` (voxel
/// centres at integer coordinates, as openvdb::tools::BoxSampler): Σ wᵢ vᵢ / Σ wᵢ over the active
/// corners i; std::nullopt when none of the eight corners is active (or their weights are all 0).
/// Exactly BoxSampler's value where all eight corners are active.
template<class Accessor>
std::optional<typename Accessor::ValueType> sampleActive(const Accessor& acc, const openvdb::Vec3d& p)
{
    using Value = typename Accessor::ValueType;
    const openvdb::Coord base(int(std::floor(p.x())), int(std::floor(p.y())), int(std::floor(p.z())));
    const double fx = p.x() - base.x(), fy = p.y() - base.y(), fz = p.z() - base.z();
    Value sum = openvdb::zeroVal<Value>();
    double weight = 0;
    int active = 0;
    for (int k = 0; k < 8; ++k) {
        const openvdb::Coord c = base.offsetBy(k & 1, (k >> 1) & 1, (k >> 2) & 1);
        Value v;
        if (!acc.probeValue(c, v)) continue;
        ++active;
        const double w = ((k & 1) ? fx : 1 - fx) * (((k >> 1) & 1) ? fy : 1 - fy) * (((k >> 2) & 1) ? fz : 1 - fz);
        if (w <= 0) continue;
        sum = sum + v * static_cast<typename openvdb::VecTraits<Value>::ElementType>(w);
        weight += w;
    }
    if (active == 8) return openvdb::tools::BoxSampler::sample(acc, p);
    if (!(weight > 0)) return std::nullopt;
    return sum * static_cast<typename openvdb::VecTraits<Value>::ElementType>(1.0 / weight);
}

} // namespace lskit

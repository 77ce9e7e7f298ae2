// SPDX-License-Identifier: Apache-2.0
// lskit/vec.h — the one vector type of lskit's public API, and its conversions at the OpenVDB
// boundary.
//
// Every point, direction and face index that lskit's headers take or return is a GLM vector:
// glm::dvec3 for world points and directions (world length units), glm::vec3 for the float
// positions and normals of meshes, glm::uvec3 / glm::uvec4 for triangles and quads (0-based vertex
// indices). OpenVDB's own math types (openvdb::Vec3d, Vec3s, Vec3I, Vec4I, BBoxd) appear only
// where lskit talks to OpenVDB: its grids, its mesher, its transforms. These functions convert at
// that boundary, component for component (no rounding beyond the float/double cast the types
// imply).
#pragma once

#include "lskit/bounds.h"

#include <glm/glm.hpp>
#include <openvdb/Types.h>
#include <openvdb/math/BBox.h>
#include <openvdb/math/Vec3.h>
#include <openvdb/math/Vec4.h>

#include <cstdint>

namespace lskit {

// Mesh arrays are written to files and handed to NumPy as packed floats and 32-bit indices.
static_assert(sizeof(glm::vec3) == 3 * sizeof(float) && sizeof(glm::uvec3) == 3 * sizeof(std::uint32_t)
                  && sizeof(glm::uvec4) == 4 * sizeof(std::uint32_t),
              "lskit's mesh arrays must be packed");

inline glm::dvec3 toGlm(const openvdb::math::Vec3<double>& v) { return {v[0], v[1], v[2]}; }
inline glm::vec3 toGlm(const openvdb::math::Vec3<float>& v) { return {v[0], v[1], v[2]}; }
inline glm::uvec3 toGlm(const openvdb::math::Vec3<openvdb::Index32>& v) { return {v[0], v[1], v[2]}; }
inline glm::uvec4 toGlm(const openvdb::math::Vec4<openvdb::Index32>& v) { return {v[0], v[1], v[2], v[3]}; }

inline openvdb::math::Vec3<double> toVdb(const glm::dvec3& v) { return {v.x, v.y, v.z}; }
inline openvdb::math::Vec3<float> toVdb(const glm::vec3& v) { return {v.x, v.y, v.z}; }

/// An OpenVDB world box as a Bounds (an empty BBoxd, min > max, stays empty).
inline Bounds toBounds(const openvdb::math::BBox<openvdb::math::Vec3<double>>& b)
{
    return {toGlm(b.min()), toGlm(b.max())};
}
inline openvdb::math::BBox<openvdb::math::Vec3<double>> toVdb(const Bounds& b)
{
    return openvdb::math::BBox<openvdb::math::Vec3<double>>(toVdb(b.min), toVdb(b.max));
}

} // namespace lskit

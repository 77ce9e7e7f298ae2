// SPDX-License-Identifier: Apache-2.0
// lskit/mesh_solid.h — a polygon mesh used as a scene shape: {"type": "mesh", "file": "part.obj"}.
//
// The mesh's vertices are placed in world space when the scene is parsed (any affine transform of
// a polygon mesh is again a polygon mesh, so every transform is exact, as for quadrics), and the
// level set is made by openvdb::tools::meshToLevelSet at the build's voxel size and band: an
// exact signed distance to the faces inside the band, negative inside. A closed mesh is required
// (every edge shared by exactly two faces); an open one is an error unless the node says
// "unsigned": true, which makes the shape the thin shell of points within the band of the faces:
// its "distance" is the unsigned distance minus nothing, so the zero set is the faces themselves
// and the whole band is positive — only useful as an unsigned field for meshing offsets, not for
// CSG (documented in docs/scene-format.md).
//
// distance() (used by smooth blends and function operators) samples a level set of the mesh
// built once, lazily, at the scene's voxel size with a wide band (kSampleBand voxels), trilinearly;
// beyond that band it returns the band width (with the sign of the region), a lower bound of |d|.
#pragma once

#include "lskit/bounds.h"
#include "lskit/mesh.h"

#include <glm/glm.hpp>
#include <openvdb/openvdb.h>

#include <memory>
#include <string>

namespace lskit {

struct RasterSettings;

class MeshSolid {
public:
    /// Half width, in voxels, of the sampled level set behind distance().
    static constexpr double kSampleBand = 8;

    /// `mesh` in world coordinates. `source` names it in messages (the file); `sampleVoxelSize`
    /// is the voxel size of the level set distance() samples (world units, > 0). Throws
    /// InvalidShape when the mesh is empty, has non-finite points, or (unless `unsignedField`) is
    /// not closed and manifold.
    MeshSolid(const Mesh& mesh, bool unsignedField, double sampleVoxelSize, std::string source);

    bool isUnsigned() const;
    const std::string& source() const;
    std::size_t pointCount() const;
    std::size_t faceCount() const;

    /// Signed distance estimate in world units (see the header comment).
    double distance(const glm::dvec3& world) const;
    /// The box of the vertices (world units).
    Bounds bounds() const;
    /// Total area of the faces (world units², quads split along one diagonal), for estimates.
    double surfaceArea() const;

    /// The level set of the mesh at settings.voxelSize with a band of settings.halfWidth voxels
    /// (meshToLevelSet, or meshToUnsignedDistanceField for an unsigned shell), clipped to
    /// settings.domain. Throws Interrupted when settings.interrupted() becomes true.
    openvdb::FloatGrid::Ptr rasterize(const RasterSettings& settings) const;

    struct Data; ///< opaque; shared by copies (a MeshSolid is cheap to copy)

private:
    std::shared_ptr<const Data> mData;
};

} // namespace lskit

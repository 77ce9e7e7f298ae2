// SPDX-License-Identifier: Apache-2.0
// lskit/mesh.h — polygon meshes of level sets: extraction, per-vertex normals and attributes,
// colouring, and the quality checks (closed manifold, enclosed volume) used by tests and users.
//
// Conventions:
//   * Positions are world coordinates (the grid's transform applied), in world length units.
//   * Faces are wound counter-clockwise seen from outside, so the right-hand normal of every face
//     points outward (towards φ > isovalue). OpenVDB's volumeToMesh winds its polygons the other
//     way (as do vdb_tool's PLY/OBJ files); meshLevelSet() reverses them. A closed mesh wound this
//     way has a positive enclosedVolume().
//   * Vertex normals are unit vectors pointing outward: the normalised gradient of φ at the
//     vertex, from central differences at the 8 voxels around it interpolated trilinearly (not
//     averages of face normals), so they are as smooth as the level set itself.
//   * Indices are 0-based into `points`. A mesh holds triangles and quads (quads are planar only
//     approximately; split them with triangulate() where a consumer needs triangles).
#pragma once

#include "lskit/colormap.h"
#include "lskit/vec.h"

#include <openvdb/openvdb.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace lskit {

/// A named per-vertex scalar (e.g. "mean_curvature", in that quantity's units).
struct MeshAttribute {
    std::string name;
    std::vector<float> values; ///< one per vertex
};

/// An indexed polygon mesh. `normals`, each attribute's `values` and `colors` are either empty or
/// have one entry per point.
struct Mesh {
    std::vector<glm::vec3> points;     ///< world coordinates
    std::vector<glm::vec3> normals;    ///< unit outward vertex normals, or empty
    std::vector<glm::uvec3> triangles; ///< counter-clockwise seen from outside
    std::vector<glm::uvec4> quads;     ///< counter-clockwise seen from outside
    std::vector<MeshAttribute> attributes; ///< per-vertex scalars, written to PLY as float properties
    std::vector<Rgb8> colors;              ///< per-vertex sRGB colours, or empty

    std::size_t faceCount() const { return triangles.size() + quads.size(); }
    /// Triangles after splitting every quad in two.
    std::size_t triangleCount() const { return triangles.size() + 2 * quads.size(); }
    /// The attribute called `name`, or nullptr.
    const MeshAttribute* attribute(const std::string& name) const;
    /// Throws InputError when a per-vertex array has the wrong length or a face index is out of
    /// range (writers call it before writing anything).
    void validate() const;
};

struct MeshSettings {
    /// The surface meshed is {φ = isovalue}, in the grid's value units (world length for a level
    /// set: a positive isovalue gives an offset surface outside the zero set).
    double isovalue = 0;
    /// volumeToMesh's adaptivity in [0, 1]: 0 is a uniform mesh (one vertex per surface voxel,
    /// quads only), larger values merge flat regions into fewer, larger polygons (and triangles).
    double adaptivity = 0;
    /// Split quads into triangles (along the shorter diagonal).
    bool triangles = false;
    /// Compute per-vertex normals from the gradient (see the header comment).
    bool normals = true;
    /// Polled between stages; when it returns true meshLevelSet throws Interrupted.
    std::function<bool()> interrupted;
};

/// The mesh of the isosurface of a scalar FloatGrid (a level set, or any float grid whose inside is
/// below the isovalue) with openvdb::tools::VolumeToMesh, outward wound, with gradient normals.
/// Throws InputError when adaptivity is outside [0, 1] or isovalue is not finite. An empty grid
/// (or an isovalue the grid never crosses) gives an empty mesh.
Mesh meshLevelSet(const openvdb::FloatGrid& grid, const MeshSettings& settings = {});

/// Unit outward normal of φ at world point p: the trilinear interpolation of the central-difference
/// gradients at the 8 voxel centres around p, normalised. (0, 0, 0) where that gradient vanishes.
glm::vec3 levelSetNormal(const openvdb::FloatGrid& grid, const glm::dvec3& worldPoint);
/// The same gradient, not normalised (unitless for a distance field: |∇φ| ≈ 1).
glm::vec3 levelSetGradient(const openvdb::FloatGrid& grid, const glm::dvec3& worldPoint);

/// Splits every quad (a, b, c, d) into two triangles along its shorter diagonal, keeping the
/// winding (splitQuad()). Degenerate quads (repeated indices) become one triangle or none.
void triangulate(Mesh& mesh);
/// The triangles of one quad as triangulate() makes them: writes 0, 1 or 2 triangles to `out` and
/// returns how many. (a, b, c, d) → (a, b, c), (a, c, d) when |ac| ≤ |bd|, else (a, b, d), (b, c, d);
/// a quad with one repeated corner gives the triangle of its three distinct corners.
int splitQuad(const std::vector<glm::vec3>& points, const glm::uvec4& quad, glm::uvec3 out[2]);

/// Trilinear samples of `grid`'s active voxels at every vertex (lskit::sampleActive, sample.h), in
/// the grid's units: a vertex next to a hole of a derived grid is interpolated from the active
/// corners only, and a vertex with no active corner gets NaN (never the background 0).
std::vector<float> sampleAtVertices(const Mesh& mesh, const openvdb::FloatGrid& grid);
/// sampleAtVertices() stored as the attribute `name` (replacing one of that name). Returns it.
const MeshAttribute& sampleAttribute(Mesh& mesh, const openvdb::FloatGrid& grid, const std::string& name);

/// Sets mesh.colors from one value per vertex through `map` on the range {lo, hi} (mapValue()).
/// Throws InputError when values.size() differs from the vertex count.
void colorize(Mesh& mesh, const std::vector<float>& values, Colormap map, const std::array<double, 2>& range);

/// Signed volume enclosed by the faces (divergence theorem; quads split as splitQuad() does, so
/// the value is that of the triangulated mesh and of the STL file),
/// world units³. Positive for a closed mesh wound outward, negative when wound inward;
/// meaningless for an open mesh. Summed in double relative to the bounding-box centre.
double enclosedVolume(const Mesh& mesh);

/// What checkClosedManifold() found. Edges are undirected vertex pairs used by some face.
struct ManifoldReport {
    std::size_t edges = 0;            ///< distinct undirected edges
    std::size_t boundaryEdges = 0;    ///< used by one face only (the mesh has a hole)
    std::size_t nonManifoldEdges = 0; ///< used by three or more faces
    std::size_t misorientedEdges = 0; ///< used by two faces that traverse it in the same direction
    std::size_t degenerateFaces = 0;  ///< faces with a repeated vertex index
    /// Closed, edge-manifold and consistently oriented: every edge is shared by exactly two faces
    /// that traverse it in opposite directions, and no face is degenerate.
    bool ok() const { return boundaryEdges == 0 && nonManifoldEdges == 0 && misorientedEdges == 0 && degenerateFaces == 0; }
};
/// Checks that every edge is shared by exactly two faces with opposite orientation (parallel sort
/// of the directed edges; memory ~16 bytes per face corner). Consistent orientation says nothing
/// about inward/outward: combine with enclosedVolume() > 0 for that.
ManifoldReport checkClosedManifold(const Mesh& mesh);

} // namespace lskit

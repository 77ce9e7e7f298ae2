// SPDX-License-Identifier: Apache-2.0
// lskit/glyphs.h — vector glyphs: small arrows on a level set's surface, as ordinary mesh geometry.
//
// Each arrow is a closed, outward-wound solid (mesh.h conventions): a hexagonal prism shaft with
// a hexagonal pyramid head, 19 vertices and 22 faces (4 cap triangles, 12 quads, 6 head
// triangles), so Blender, Houdini or any mesh viewer shows it without plug-ins. Arrows start at
// points on the surface and point along the sampled vector.
#pragma once

#include "lskit/colormap.h"
#include "lskit/mesh.h"

#include <openvdb/openvdb.h>

#include <functional>
#include <vector>

namespace lskit {

/// A point on the surface and the vector drawn there.
struct GlyphSample {
    glm::dvec3 position; ///< world coordinates, on the zero level set (to ~1e-3 voxel)
    glm::dvec3 vector;   ///< in the vector grid's units (unitless for gradient and normal)
};

struct GlyphSettings {
    /// Distance between sample points, in voxels (≥ 1): the index space is cut into cubes of this
    /// edge and each cube that the surface crosses gets one sample.
    double spacing = 8;
    /// World length of the arrow of a unit vector; arrows are `length · |v|` long. 0 means
    /// 0.8 · spacing · voxel size (neighbouring arrows of unit vectors do not touch).
    double length = 0;
    /// Shaft radius and head radius and length, as fractions of the arrow's length.
    double shaftRadius = 0.035, headRadius = 0.09, headLength = 0.3;
    /// Vertex colour of every arrow (the lab drew gradients in blue).
    Rgb8 color{30, 80, 255};
    /// Polled between stages; when it returns true the functions throw Interrupted.
    std::function<bool()> interrupted;
};

/// Surface sample points of the level set φ (FloatGrid, negative inside), one per crossed cube of
/// `spacing` voxels: the active voxel with the smallest |φ| in the cube (ties: lowest coordinate),
/// projected onto the surface along the gradient (two Newton steps). Deterministic; sorted by cube.
/// Vectors are left zero. Throws InputError when spacing < 1.
std::vector<GlyphSample> surfaceSamples(const openvdb::FloatGrid& phi, double spacing,
                                        const std::function<bool()>& interrupted = {});

/// Fills samples[i].vector by trilinear interpolation of `field` at each position.
void sampleVectors(std::vector<GlyphSample>& samples, const openvdb::Vec3fGrid& field);
/// Fills samples[i].vector with φ's interpolated central-difference gradient (levelSetGradient),
/// normalised when `normalise` (the "normal" grid) — for files without a vector grid.
void sampleGradient(std::vector<GlyphSample>& samples, const openvdb::FloatGrid& phi, bool normalise);

/// Arrows for samples (skipping zero vectors), `length · |v|` long (settings.length must be > 0
/// here), coloured settings.color, without vertex normals (flat faces).
Mesh arrowMesh(const std::vector<GlyphSample>& samples, const GlyphSettings& settings);

/// The whole pipeline: samples of φ, vectors from `field` (or from φ's gradient, normalised when
/// `normalise`, if field is null), arrows. settings.length 0 takes the default above.
Mesh makeGlyphs(const openvdb::FloatGrid& phi, const openvdb::Vec3fGrid* field, const GlyphSettings& settings,
                bool normalise = false);

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/build.h — the build pipeline: a Shape (or a whole Scene) → one narrow-band level set.
//
// Each leaf is rasterized (rasterize.h), the CSG tree is reduced with grid composites (csg.h),
// and the result is redistanced (redistance.h) where a smooth blend or a non-uniform placement
// broke the distance property. Smooth blends get their children rasterized with a band widened by
// smoothBlendMargin(k), so the blend is right wherever the result is in its band.
#pragma once

#include "lskit/rasterize.h"
#include "lskit/scene.h"

#include <openvdb/openvdb.h>

#include <cstddef>

namespace lskit {

/// What a build did (for reports; nothing here changes the result).
struct BuildStats {
    std::size_t leafShapes = 0;     ///< primitives rasterized (each sphere of a `spheres` node counts)
    std::size_t csgOperations = 0;  ///< grid composites applied
    bool redistanced = false;       ///< true when fast sweeping ran on some part of the tree
    double seconds = 0;             ///< wall time of the build
};

/// Builds `shape` as a FloatGrid level set with the band and voxel size of `settings`.
/// The result may be empty (no surface inside the domain); buildScene() rejects that.
openvdb::FloatGrid::Ptr buildLevelSet(const Shape& shape, const RasterSettings& settings,
                                      BuildStats* stats = nullptr);

/// Builds a scene: the level set named scene.name, with metadata `creator` ("lskit <version>"),
/// `lskit_scene` (the scene text), `lskit_redistanced` (bool). `settings.voxelSize`/`halfWidth`
/// come from the scene unless overridden by the caller via the optional arguments (≤ 0: keep).
/// Throws SceneError when the surface does not cross the domain (an empty grid).
/// `interrupted` and `progress` are optional and behave as in RasterSettings: the build polls
/// `interrupted` in every long step (rasterizing, CSG, redistancing) and throws Interrupted;
/// `progress` gets the fraction of the whole build done and the current step's name.
/// `nodeDone` (RasterSettings::nodeDone) gets the result's 128³ nodes as they are rasterized:
/// only for a scene that buildsInOnePass() (else std::invalid_argument).
openvdb::FloatGrid::Ptr buildScene(const Scene& scene, BuildStats* stats = nullptr,
                                   double voxelSizeOverride = 0, double halfWidthOverride = 0,
                                   std::function<bool()> interrupted = {},
                                   RasterSettings::ProgressFn progress = {},
                                   RasterSettings::NodeFn nodeDone = {});

/// Whether the level set of `scene` is one rasterizer's result as it leaves the rasterizer, with
/// no composite, redistancing or operation after: an exact primitive other than a mesh, or a
/// sharp union of at least two of them none of which the scene's domain clips (the one pass of
/// union_raster.h). Then its 128³ nodes are final as they are made (RasterSettings::nodeDone).
bool buildsInOnePass(const Scene& scene);

/// "lskit <version>".
const char* versionString();

} // namespace lskit

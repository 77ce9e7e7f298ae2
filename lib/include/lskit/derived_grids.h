// SPDX-License-Identifier: Apache-2.0
// lskit/derived_grids.h — the derived grids of a level set built from a scene, with a band wide
// enough for their stencils.
//
// Shared by `lskit build --grids` and the Python module (Grid.analyze, Grid.write(grids=...)), so
// that both give the same grids. (`lskit analyze` has no scene to rebuild from: it computes on the
// file's band, analyze.h.)
#pragma once

#include "lskit/operators.h"
#include "lskit/rasterize.h"
#include "lskit/scene.h"

#include <openvdb/openvdb.h>

#include <functional>
#include <vector>

namespace lskit {

/// The derived grids `ops` of `grid`, a level set just built from `scene` (buildScene), merged
/// into `grids` (addDerivedGrids, with `grid`'s name as the surface). When `grid`'s band is too
/// narrow for the stencils (fullCoverageHalfWidth), they are computed on a level set of the same
/// scene built with a band wide enough (same voxel size `voxelSize`, world units) and then
/// restricted to the active voxels of `grid` (values off them set to 0 and pruned), so that every
/// voxel within one voxel of the surface has its values. `interrupted` and `progress` are passed to
/// that wider build (see buildScene). Returns the half width (voxels) of the wider band, 0 when
/// `grid`'s own band was wide enough. Throws what buildScene, computeOperators and
/// addDerivedGrids throw.
int deriveSceneGrids(openvdb::GridPtrVec& grids, const openvdb::FloatGrid::Ptr& grid, const Scene& scene,
                     const std::vector<Operator>& ops, const OperatorSettings& settings, double voxelSize,
                     std::function<bool()> interrupted = {}, const RasterSettings::ProgressFn& progress = {});

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// Private: the build of a piece of a sharded build (shard.cpp), the way the whole build builds it.
#pragma once

#include "lskit/bounds.h"
#include "lskit/build.h"
#include "lskit/rasterize.h"
#include "lskit/shape.h"

#include <openvdb/openvdb.h>

namespace lskit::detail {

/// buildLevelSet(shape, settings, stats) where `settings.domain` is `wholeDomain` cut by a
/// piece's box: the values are those of the build with `wholeDomain` wherever the cut leaves the
/// domain's overlap with a node unchanged (the piece's root slots, whose box the cut keeps with a
/// margin). The way each union is built (one pass, or a composite of grids: build.cpp's
/// sharpUnion()) is chosen as the build with `wholeDomain` chooses it, so that a leaf crossing the
/// piece's cut does not push a union of thousands of leaves onto the composite path.
openvdb::FloatGrid::Ptr buildLevelSetPiece(const Shape& shape, const RasterSettings& settings,
                                           const Bounds& wholeDomain, BuildStats* stats);

/// rasterizeUnion(leaves, settings) where `settings.domain` is `wholeDomain` cut by a piece's box:
/// the particle path (union_raster.h) is taken when the build with `wholeDomain` takes it, so a
/// piece of a particle cloud is scattered as the whole cloud is (inside the piece's nodes the same
/// bits), not pushed onto the general path by its cut. rasterizeUnion() is this with
/// wholeDomain = settings.domain.
openvdb::FloatGrid::Ptr rasterizeUnionOfPiece(const std::vector<const PlacedPrimitive*>& leaves,
                                              const RasterSettings& settings, const Bounds& wholeDomain);

} // namespace lskit::detail

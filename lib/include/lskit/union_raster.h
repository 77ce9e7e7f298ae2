// SPDX-License-Identifier: Apache-2.0
// lskit/union_raster.h — the sharp union of many leaves, rasterized in one pass.
//
// A union of N leaves composed as N grids and N − 1 csgUnion composites costs N tree walks and
// N − 1 merges. rasterizeUnion() instead descends one VDB tree top-down (root children →
// internal nodes of 128³ voxels → leaves of 8³ → octants of 4³) with a spatial index: each
// leaf's items (a primitive, a quadric, or each sphere of a SphereSet) are binned by their bounds
// grown by the band into the nodes they can reach, and every node evaluates only its own items.
// A node is culled, as in rasterize(), when the minimum over its items of the distance at its
// centre exceeds its half-diagonal plus the band; it becomes an inactive ±background tile with
// that sign. Inside a leaf, each item is culled per leaf and per octant exactly as its own
// rasterization would be, and the voxel keeps the minimum of the items' float values.
//
// Particles (every item a sphere at the identity placement whose reach, radius + band, spans
// at most 72 voxels and whose radius is at most the band + 8 voxels) take a shorter path when
// the band is a float (e.g. a voxel size that is a power of two) and the domain clips nothing:
// the spheres are sorted in the Morton order of their leaves, and each internal node of 128³
// voxels scatters each of its spheres once into the voxels within its reach (AVX2 where the
// processor has it), allocating a leaf on first touch, without the per-leaf and per-octant
// culling tests; the grid is the same (union_raster.cpp says why).
//
// The result is bit-identical (values, active set, the signs of inactive tiles, after
// pruneLevelSet) to rasterizing each item alone and combining the grids with
// openvdb::tools::csgUnion, for every item whose band is not clipped by the domain (see
// unionRasterizable()); the tests check it voxel by voxel on random scenes.
#pragma once

#include "lskit/rasterize.h"
#include "lskit/shape.h"

#include <openvdb/openvdb.h>

#include <vector>

namespace lskit {

/// True when `p` can take part in rasterizeUnion(): an exact leaf (similarity placement or a
/// quadric) that is not a mesh (meshes go through meshToLevelSet and are composed as grids).
bool unionRasterizable(const PlacedPrimitive& p);

/// True when rasterizing `p` with `settings` is not clipped by the domain: its band-grown
/// index box is the same with and without settings.domain. Only then is the one-pass union
/// bit-identical to the composite of separately rasterized grids.
bool unclippedByDomain(const PlacedPrimitive& p, const RasterSettings& settings);

/// The sharp union of `leaves` (each unionRasterizable()) as one narrow-band level set with
/// the band, voxel size and domain of `settings`, pruned with pruneLevelSet. Polls
/// settings.interrupted (throws Interrupted) and reports settings.progress with step
/// "rasterize". Throws InputError for an unbounded leaf without a finite domain.
openvdb::FloatGrid::Ptr rasterizeUnion(const std::vector<const PlacedPrimitive*>& leaves,
                                       const RasterSettings& settings);

} // namespace lskit

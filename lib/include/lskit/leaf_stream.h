// SPDX-License-Identifier: Apache-2.0
// lskit/leaf_stream.h — a level set's leaf buffers serialized as the rasterizer makes them.
//
// A .vdb file holds a grid's topology (every node's masks) before any voxel value, so a writer
// needs the whole tree first, and a build then holds every leaf's 512 values (2 KiB) until the
// write compresses them to about a third of that. The memory is touched once, by the build, and
// the first touch is its cost: on a virtual machine whose host takes back free memory (this
// one's: a balloon with free page reporting), 1–3 ms a 2 MiB page, as much as all the build's
// arithmetic for the 1/1024 sphere. LeafStream takes each 128³ node from the rasterizer as it is
// finished (RasterSettings::nodeDone), writes the buffers of its leaves with active voxels as
// OpenVDB's LeafNode::writeBuffers would at the file's codec and precision (the same function,
// so the same bytes), and leaves them their masks only: the values' memory goes back to the
// allocator while the node is still in the cache, and the next node's leaves reuse it. Writing
// the file then copies those bytes where the leaf buffers go (vdb_io.h: VdbWriteOptions::leaves);
// the file is byte for byte the one written from the values.
//
// Leaves without active voxels keep their values (a level set's pruning reads them: tiles take
// their sign) and are written from them. Only a grid whose nodes are final as the rasterizer
// finishes them can be streamed: buildsInOnePass() (build.h) says which; a piece of one
// (buildShard(), shard.h) keeps some of the nodes of its boxes' builds, the same objects.
#pragma once

#include "lskit/estimate.h"
#include "lskit/rasterize.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <iosfwd>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

namespace lskit {

class LeafStream {
public:
    /// Leaf buffers as writeVdb() with `options` (codec, half) writes them for a level set of
    /// background `background` (world units: the band, bandBackground()).
    LeafStream(const VdbWriteOptions& options, float background);

    /// The callback for RasterSettings::nodeDone (it holds this stream: keep the stream alive
    /// while the build runs).
    RasterSettings::NodeFn sink();

    /// Serializes the leaves of `node` that have active voxels and frees their values. Safe to
    /// call from several threads at once, once per node.
    void take(RasterSettings::Int1Node& node);

    /// Names the grid built with this stream (its tree: shallow copies share it), the one whose
    /// leaf buffers writeVdb() then takes from here, and drops the bytes of nodes the build made
    /// and did not keep (a piece's margins: shard.h). The nodes are known by their address, which
    /// they keep when a piece takes them over; a node made later at a freed node's address
    /// replaces its bytes.
    void bind(const openvdb::FloatGrid& grid);
    /// Whether `grid`'s tree is the bound one.
    bool holds(const openvdb::FloatGrid& grid) const;
    /// Whether the bytes this stream holds are `grid`'s leaf buffers as written with compression
    /// `flags` (the archive's for the grid) at the grid's precision (saveFloatAsHalf).
    bool matches(const openvdb::FloatGrid& grid, std::uint32_t flags) const;

    /// Writes the leaf buffers of `tree` in OpenVDB's order to `os` (in the archive's state for
    /// the grid: compression flags and background set): a taken leaf's bytes from this stream,
    /// any other leaf from its values. Throws std::logic_error when a taken leaf's bytes are
    /// missing (a tree that is not the one built with this stream).
    void write(const openvdb::FloatTree& tree, std::ostream& os, bool half) const;

    /// Leaves of the bound grid whose values were freed (each 2 KiB less than LeafNode::memUsage()
    /// counts with them); 0 before bind().
    std::uint64_t takenLeaves() const;
    /// The bytes held for them.
    std::uint64_t bytes() const;

private:
    struct NodeBytes {
        std::vector<char> bytes;          ///< the taken leaves' records, in the node's child order
        std::vector<std::uint32_t> sizes; ///< each record's length
    };
    std::uint32_t mFlags;
    float mBackground;
    bool mHalf;
    mutable std::mutex mMutex;
    std::map<const RasterSettings::Int1Node*, NodeBytes> mNodes; ///< by the 128³ node
    std::uint64_t mTaken = 0, mBytes = 0;
    const openvdb::TreeBase* mTree = nullptr; ///< bind()'s
};

/// Whether building `scene` (with the overrides of buildScene(), ≤ 0: the scene's) through a
/// LeafStream pays: the scene builds in one pass (buildsInOnePass()) and its leaves are estimated
/// (estimateScene()) at most half active, so that the bytes kept are at most about half the
/// values they replace (about 4 bytes an active voxel against 2 KiB a leaf). Denser leaves keep
/// nearly as many bytes as values, and the write then copies them into the file with no
/// compression left to overlap that serial copy: 1,000,000 overlapping particles (94 % of their
/// leaves' voxels active) took 1.82–1.84 s and 713 MiB written from the values, 2.10–2.27 s and
/// 730 MiB streamed.
bool leafStreamPays(const Scene& scene, double voxelSizeOverride = 0, double halfWidthOverride = 0);
/// The same with the scene's estimate (estimateScene() with the build's overrides) made already.
bool leafStreamPays(const Scene& scene, const BuildEstimate& estimate);

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
#include "lskit/leaf_stream.h"

#include "vdb_archive.h"
#include "lskit/build.h"
#include "lskit/estimate.h"

#include <openvdb/io/io.h>

#include <ostream>
#include <set>
#include <stdexcept>

namespace lskit {

namespace {

using Int1 = RasterSettings::Int1Node;
using Leaf = openvdb::FloatTree::LeafNodeType;

} // namespace

LeafStream::LeafStream(const VdbWriteOptions& options, float background)
    : mFlags(detail::levelSetLeafCompression(options.codec)), mBackground(background), mHalf(options.half)
{
}

RasterSettings::NodeFn LeafStream::sink()
{
    return [this](Int1& node) { take(node); };
}

void LeafStream::bind(const openvdb::FloatGrid& grid)
{
    std::set<const Int1*> live;
    for (auto top = grid.tree().root().cbeginChildOn(); top; ++top)
        for (auto mid = top->cbeginChildOn(); mid; ++mid) live.insert(&*mid);
    std::lock_guard<std::mutex> lock(mMutex);
    mTree = &grid.baseTree();
    mTaken = mBytes = 0;
    for (auto it = mNodes.begin(); it != mNodes.end();) {
        if (!live.count(it->first)) {
            it = mNodes.erase(it);
            continue;
        }
        mTaken += it->second.sizes.size();
        mBytes += it->second.bytes.size();
        ++it;
    }
}

bool LeafStream::holds(const openvdb::FloatGrid& grid) const
{
    std::lock_guard<std::mutex> lock(mMutex);
    return mTree == &grid.baseTree();
}

void LeafStream::take(Int1& node)
{
    NodeBytes nb;
    std::size_t reserve = 0;
    for (auto it = node.cbeginChildOn(); it; ++it)
        if (!it->isInactive()) reserve += std::size_t(it->onVoxelCount()) * (mHalf ? 2 : 4) + 192;
    detail::ByteVectorBuf buf;
    buf.bytes.reserve(reserve);
    std::ostream os(&buf);
    // The state the archive gives the stream of a level set's leaf buffers (vdb_io.cpp).
    openvdb::io::setDataCompression(os, mFlags);
    openvdb::io::setGridBackgroundValuePtr(os, &mBackground);
    for (auto it = node.beginChildOn(); it; ++it) {
        Leaf& leaf = *it;
        if (leaf.isInactive()) continue; // (pruning reads its values)
        const std::size_t before = buf.bytes.size();
        leaf.writeBuffers(os, mHalf);
        nb.sizes.push_back(std::uint32_t(buf.bytes.size() - before));
        Leaf::Buffer none(openvdb::PartialCreate(), mBackground); // no values
        leaf.swap(none);                                          // (the values freed with `none`)
    }
    if (!os) throw std::bad_alloc();
    nb.bytes = std::move(buf.bytes);
    std::lock_guard<std::mutex> lock(mMutex);
    mNodes[&node] = std::move(nb); // (the totals are the kept nodes', counted by bind())
}

bool LeafStream::matches(const openvdb::FloatGrid& grid, std::uint32_t flags) const
{
    return grid.saveFloatAsHalf() == mHalf && flags == mFlags;
}

void LeafStream::write(const openvdb::FloatTree& tree, std::ostream& os, bool half) const
{
    std::lock_guard<std::mutex> lock(mMutex);
    if (half != mHalf) throw std::logic_error("LeafStream::write: not the precision the leaves were written at");
    // OpenVDB's writeBuffers order: the root's children in its table's order, each node's children
    // in offset order.
    for (auto top = tree.root().cbeginChildOn(); top; ++top)
        for (auto mid = top->cbeginChildOn(); mid; ++mid) {
            const auto found = mNodes.find(&*mid);
            // The taken leaves' records in runs (a whole node's in one write, mostly: large
            // writes go to the file without the stream's buffer).
            std::size_t k = 0, offset = 0, runStart = 0;
            const auto flush = [&] {
                if (offset > runStart) os.write(found->second.bytes.data() + runStart, std::streamsize(offset - runStart));
                runStart = offset;
            };
            for (auto leaf = mid->cbeginChildOn(); leaf; ++leaf) {
                if (!leaf->buffer().empty()) {
                    if (found != mNodes.end()) flush();
                    leaf->writeBuffers(os, half);
                    continue;
                }
                if (found == mNodes.end() || k >= found->second.sizes.size())
                    throw std::logic_error("LeafStream::write: a leaf without values whose bytes this stream does not hold");
                offset += found->second.sizes[k++];
            }
            if (found != mNodes.end()) flush();
            if (found != mNodes.end() && k != found->second.sizes.size())
                throw std::logic_error("LeafStream::write: the tree lacks leaves this stream wrote");
        }
}

namespace {
/// Leaves at most half active, by the estimate.
bool sparseLeaves(const BuildEstimate& e) { return e.leaves > 0 && e.activeVoxels <= 0.5 * Leaf::SIZE * e.leaves; }
} // namespace

bool leafStreamPays(const Scene& scene, double voxelSizeOverride, double halfWidthOverride)
{
    // (The estimate only for a scene that could stream.)
    return buildsInOnePass(scene) && sparseLeaves(estimateScene(scene, voxelSizeOverride, halfWidthOverride));
}

bool leafStreamPays(const Scene& scene, const BuildEstimate& e) { return buildsInOnePass(scene) && sparseLeaves(e); }

std::uint64_t LeafStream::takenLeaves() const
{
    std::lock_guard<std::mutex> lock(mMutex);
    return mTaken;
}

std::uint64_t LeafStream::bytes() const
{
    std::lock_guard<std::mutex> lock(mMutex);
    return mBytes;
}

} // namespace lskit

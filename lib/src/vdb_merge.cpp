// SPDX-License-Identifier: Apache-2.0
#include "lskit/vdb_merge.h"
#include "lskit/leaf_stream.h"

#include "lskit/content_uuid.h"
#include "lskit/error.h"
#include "lskit/shard.h"
#include "lskit/vdb_validate.h"
#include "vdb_archive.h"
#include "writeback_file_buf.h"

#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/Compression.h>
#include <openvdb/io/io.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>
#include <sstream>

namespace lskit {

namespace {

using openvdb::GridBase;
namespace io = openvdb::io;

const char* const kShardMeta = "lskit_shard";
const char* const kShardKeyMeta = "lskit_shard_key";
const char* const kFogMinTileMeta = "lskit_shard_fog_min_tile";
const char* const kFogMinVoxelMeta = "lskit_shard_fog_min_voxel";
const char* const kNodesMeta = "lskit_shard_nodes";           // shard.h: the piece's units
const char* const kRecordsMeta = "lskit_shard_records";       // vdb_io.cpp: first and last root child records' bytes
const char* const kBackgroundMeta = "lskit_shard_background"; // vdb_io.cpp: the background, full precision
const char* const kPieceOnlyMeta[] = {kShardMeta, kShardKeyMeta, kFogMinTileMeta, kFogMinVoxelMeta,
                                      kNodesMeta, kRecordsMeta, kBackgroundMeta};

using Int2T = openvdb::FloatTree::RootNodeType::ChildNodeType; // the 4096³ node
using Mask2 = Int2T::NodeMaskType;
constexpr int kNodes2 = int(Int2T::NUM_VALUES);

/// The 4096³ node record of a slot a piece shares with others (its first or last): the piece's
/// nodes [first, end) of it, and, when the piece has the slot's node, its masks and tile values
/// (decoded) and where the records of its 128³ children lie.
struct SharedRecord {
    openvdb::Coord slot;
    int first = 0, end = 0;
    bool present = false;
    Mask2 childMask, valueMask;
    std::vector<float> values;
    std::int64_t childrenStart = 0, recordEnd = 0; ///< the 128³ records, [childrenStart, recordEnd)
    std::int64_t recordStart = 0;
};

/// The parts of one grid of one piece: the glue (copied or merged) and the byte ranges copied.
struct GridPart {
    io::GridDescriptor gd;
    GridBase::Ptr grid; ///< metadata and transform only
    std::string compression, transform, background, tiles; ///< raw bytes
    std::uint32_t tileCount = 0, childCount = 0;
    std::int64_t childStart = 0; ///< the first child record of the root
    std::string sameAcrossPieces; ///< what every piece must share (descriptor, metadata, transform, ...)
    std::uint64_t voxels = 0, memBytes = 0, emptyTreeBytes = 0;
    openvdb::CoordBBox bbox;
    bool fog = false; ///< a piece's fog volume (makePieceFogVolume)
    float fogMinTile = 0, fogMinVoxel = 0;
    // The piece's units (shard.h): from (firstSlot, firstNode) to (lastSlot, lastEnd).
    bool hasNodes = false;
    openvdb::Coord firstSlot, lastSlot;
    int firstNode = 0, lastEnd = 0;
    float fullBackground = 0;
    std::uint32_t flags = 0; ///< the grid's compression flags
    std::vector<std::pair<openvdb::Coord, std::string>> tileList; ///< the root's tiles (origin, raw entry)
    /// The records of the slots the piece shares (0, 1 or 2: its first and its last; one when both
    /// are the same slot).
    std::vector<SharedRecord> shared;
};

struct Piece {
    std::string path;
    const PieceStream* source = nullptr;
    std::uint64_t size = 0;
    std::string uuid;
    std::size_t headerBytes = 0;
    std::string fileMeta; ///< raw: the file metadata and the grid count
    std::vector<GridPart> grids;
    ShardSpec spec;
    std::string key;
};

std::size_t valueBytes(const std::string& valueType, const std::string& path)
{
    static const std::map<std::string, std::size_t> sizes = {
        {"float", 4}, {"double", 8}, {"int32", 4}, {"int64", 8}, {"vec3s", 12}, {"vec3d", 24}, {"vec3i", 12}};
    const auto it = sizes.find(valueType);
    if (it == sizes.end()) throw BadFileError(path, "holds a grid of " + valueType + " values, which the merge does not handle");
    return it->second;
}

std::string coordText(const openvdb::Coord& c)
{
    return "(" + std::to_string(c[0]) + ", " + std::to_string(c[1]) + ", " + std::to_string(c[2]) + ")";
}

std::string readRaw(std::istream& is, std::size_t n, const std::string& path)
{
    std::string s(n, '\0');
    is.read(s.data(), std::streamsize(n));
    if (std::size_t(is.gcount()) != n) throw BadFileError(path, "truncated (a piece's topology ends early)");
    return s;
}

std::string metaBytes(const openvdb::MetaMap& m)
{
    std::ostringstream os(std::ios::binary);
    m.writeMeta(os);
    return std::move(os).str();
}

template <typename MetaT>
auto metaValue(const GridBase& g, const char* name, const std::string& path)
{
    const auto m = g.getMetadata<MetaT>(name);
    if (!m) throw BadFileError(path, std::string("grid \"") + g.getName() + "\" has no " + name + " metadata: not a piece of lskit build --shard");
    return m->value();
}

openvdb::Coord readCoord(std::istream& is)
{
    std::int32_t c[3] = {0, 0, 0};
    is.read(reinterpret_cast<char*>(c), sizeof c);
    return openvdb::Coord(c[0], c[1], c[2]);
}

/// Reads a piece's units (lskit_shard_nodes), its root tiles, and the 4096³ records of the
/// slots it shares with other pieces (the first and last slot of its units when it holds only
/// some of their nodes): their masks and tile values decoded as InternalNode::readTopology
/// decodes them. `is` is positioned at the first child record; it is left anywhere.
void readSharedRecords(std::istream& is, GridPart& part, std::size_t vb, std::int64_t blockPos, const std::string& path)
{
    const std::string name = part.gd.uniqueName();
    const auto corrupt = [&](const std::string& what) {
        return BadFileError(path, "grid \"" + name + "\": " + what + " (not a piece of this lskit's sharded build?)");
    };
    for (std::size_t t = 0; t < part.tileCount; ++t) {
        const std::string entry = part.tiles.substr(t * (12 + vb + 1), 12 + vb + 1);
        std::int32_t c[3];
        std::memcpy(c, entry.data(), sizeof c);
        part.tileList.emplace_back(openvdb::Coord(c[0], c[1], c[2]), entry);
    }
    const std::string nodes = metaValue<openvdb::StringMetadata>(*part.grid, kNodesMeta, path);
    if (nodes.empty()) return;
    std::istringstream ns(nodes);
    int v[8];
    for (int& x : v) ns >> x;
    if (!ns || v[3] < 0 || v[3] >= kNodes2 || v[7] < 1 || v[7] > kNodes2) throw corrupt("bad lskit_shard_nodes \"" + nodes + "\"");
    part.hasNodes = true;
    part.firstSlot = openvdb::Coord(v[0], v[1], v[2]);
    part.firstNode = v[3];
    part.lastSlot = openvdb::Coord(v[4], v[5], v[6]);
    part.lastEnd = v[7];
    if (part.lastSlot < part.firstSlot || (part.lastSlot == part.firstSlot && part.lastEnd <= part.firstNode))
        throw corrupt("bad lskit_shard_nodes \"" + nodes + "\"");
    const bool sameSlot = part.firstSlot == part.lastSlot;
    const bool firstShared = part.firstNode != 0 || (sameSlot && part.lastEnd != kNodes2);
    const bool lastShared = !sameSlot && part.lastEnd != kNodes2;
    if (!firstShared && !lastShared) return;
    if (part.grid->baseTree().valueType() != "float") throw corrupt("a grid of " + part.grid->baseTree().valueType() + " values cut inside a root node");
    part.fullBackground = metaValue<openvdb::FloatMetadata>(*part.grid, kBackgroundMeta, path);
    std::memcpy(&part.flags, part.compression.data(), 4);
    std::uint64_t bytes[2] = {0, 0};
    {
        std::istringstream rs(metaValue<openvdb::StringMetadata>(*part.grid, kRecordsMeta, path));
        rs >> bytes[0] >> bytes[1];
        if (!rs) throw corrupt("bad lskit_shard_records");
    }
    const bool half = part.gd.saveFloatAsHalf();
    // One shared slot: its record is the first (or the last) child record, if the piece has it.
    const auto read = [&](const openvdb::Coord& slot, int first, int end, bool atStart) {
        SharedRecord r;
        r.slot = slot;
        r.first = first;
        r.end = end;
        for (const auto& [at, entry] : part.tileList)
            if (at == slot) throw corrupt("a root tile in the slot it shares with another piece");
        const std::uint64_t n = atStart ? bytes[0] : bytes[1];
        if (part.childCount > 0 && n > 0) {
            const std::int64_t start = atStart ? part.childStart : blockPos - std::int64_t(n);
            if (start < part.childStart || start + std::int64_t(n) > blockPos) throw corrupt("bad lskit_shard_records");
            is.clear();
            is.seekg(start);
            if (readCoord(is) == slot) {
                r.present = true;
                r.recordStart = start;
                r.recordEnd = start + std::int64_t(n);
                r.childMask.load(is);
                r.valueMask.load(is);
                r.values.assign(kNodes2, 0.f);
                openvdb::io::setDataCompression(is, part.flags);
                openvdb::io::setGridBackgroundValuePtr(is, &part.fullBackground);
                openvdb::io::readCompressedValues(is, r.values.data(), openvdb::Index(kNodes2), r.valueMask, half);
                openvdb::io::setGridBackgroundValuePtr(is, nullptr);
                r.childrenStart = is.tellg();
                if (!is || r.childrenStart > r.recordEnd) throw corrupt("truncated or corrupt 4096³ node record");
                for (auto it = r.childMask.beginOn(); it; ++it)
                    if (int(it.pos()) < first || int(it.pos()) >= end) throw corrupt("a 128³ node outside its own nodes");
            }
        }
        part.shared.push_back(std::move(r));
    };
    if (firstShared) read(part.firstSlot, part.firstNode, sameSlot ? part.lastEnd : kNodes2, true);
    if (lastShared) read(part.lastSlot, 0, part.lastEnd, false);
}

Piece readPiece(const PieceStream& source)
{
    const std::string& path = source.name;
    Piece p;
    p.path = path;
    p.source = &source;
    const std::unique_ptr<std::istream> in = source.open();
    std::istream& is = *in;
    is.seekg(0, std::ios::end);
    const std::streamoff size = is.tellg();
    if (!is || size < 0) throw BadFileError(path, "cannot be read (its stream fails)");
    p.size = std::uint64_t(size);
    is.seekg(0);
    try {
        detail::ArchiveGlue archive;
        archive.read(is);
        io::setVersion(is, archive.libraryVersion(), archive.fileVersion());
        if (!archive.hasGridOffsets())
            throw BadFileError(path, "not a piece of a sharded build (no grid offsets; pieces are written by lskit build --shard)");
        p.uuid = archive.getUniqueTag();
        p.headerBytes = std::size_t(is.tellg());
        openvdb::MetaMap fileMeta;
        fileMeta.readMeta(is);
        std::int32_t count = 0;
        is.read(reinterpret_cast<char*>(&count), sizeof count);
        const std::int64_t metaEnd = is.tellg();
        if (!is || count < 1 || count > 1024) throw BadFileError(path, "truncated or corrupt (grid count)");
        is.seekg(std::streamoff(p.headerBytes));
        p.fileMeta = readRaw(is, std::size_t(metaEnd - std::int64_t(p.headerBytes)), path);
        for (int k = 0; k < count; ++k) {
            GridPart part;
            part.grid = part.gd.read(is);
            if (!part.grid || part.gd.isInstance()) throw BadFileError(path, "holds an instanced grid, which the merge does not handle");
            const std::int64_t gridPos = part.gd.getGridPos(), blockPos = part.gd.getBlockPos(), endPos = part.gd.getEndPos();
            if (!(std::int64_t(p.headerBytes) < gridPos && gridPos <= blockPos && blockPos <= endPos && endPos <= std::int64_t(p.size)))
                throw BadFileError(path, "corrupt grid offsets in the descriptor of grid \"" + part.gd.uniqueName() + "\"");
            part.emptyTreeBytes = part.grid->memUsage();
            is.seekg(gridPos);
            part.compression = readRaw(is, 4, path);
            is.seekg(gridPos);
            detail::ArchiveGlue::readCompression(is);
            part.grid->readMeta(is);
            const std::int64_t transformStart = is.tellg();
            part.grid->readTransform(is);
            const std::int64_t topologyStart = is.tellg();
            is.seekg(transformStart);
            part.transform = readRaw(is, std::size_t(topologyStart - transformStart), path);
            std::int32_t buffers = 0;
            is.read(reinterpret_cast<char*>(&buffers), sizeof buffers);
            if (buffers != 1) throw BadFileError(path, "corrupt topology (buffer count " + std::to_string(buffers) + ")");
            const std::size_t vb = valueBytes(part.grid->baseTree().valueType(), path);
            part.background = readRaw(is, vb, path);
            is.read(reinterpret_cast<char*>(&part.tileCount), 4);
            is.read(reinterpret_cast<char*>(&part.childCount), 4);
            const std::uint64_t tileBytes = std::uint64_t(part.tileCount) * (12 + vb + 1);
            if (!is || tileBytes > std::uint64_t(blockPos - std::int64_t(is.tellg())))
                throw BadFileError(path, "corrupt root record of grid \"" + part.gd.uniqueName() + "\"");
            part.tiles = readRaw(is, std::size_t(tileBytes), path);
            part.childStart = is.tellg();
            // Statistics (written by every lskit write) and the shard's identity.
            part.voxels = std::uint64_t(metaValue<openvdb::Int64Metadata>(*part.grid, GridBase::META_FILE_VOXEL_COUNT, path));
            part.memBytes = std::uint64_t(metaValue<openvdb::Int64Metadata>(*part.grid, GridBase::META_FILE_MEM_BYTES, path));
            const openvdb::Vec3i bmin = metaValue<openvdb::Vec3IMetadata>(*part.grid, GridBase::META_FILE_BBOX_MIN, path);
            const openvdb::Vec3i bmax = metaValue<openvdb::Vec3IMetadata>(*part.grid, GridBase::META_FILE_BBOX_MAX, path);
            part.bbox = openvdb::CoordBBox(openvdb::Coord(bmin), openvdb::Coord(bmax));
            const std::string shard = metaValue<openvdb::StringMetadata>(*part.grid, kShardMeta, path);
            const std::string key = metaValue<openvdb::StringMetadata>(*part.grid, kShardKeyMeta, path);
            try {
                const ShardSpec spec = parseShardSpec(shard);
                if (k == 0) p.spec = spec, p.key = key;
                else if (spec.str() != p.spec.str() || key != p.key) throw InputError("");
            } catch (const InputError&) {
                throw BadFileError(path, "grid \"" + part.gd.uniqueName() + "\" has a bad lskit_shard \"" + shard + "\"");
            }
            if (const auto t = part.grid->getMetadata<openvdb::FloatMetadata>(kFogMinTileMeta)) {
                part.fog = true;
                part.fogMinTile = t->value();
                part.fogMinVoxel = metaValue<openvdb::FloatMetadata>(*part.grid, kFogMinVoxelMeta, path);
            }
            readSharedRecords(is, part, vb, blockPos, path);
            openvdb::MetaMap same(*part.grid);
            for (const char* name : kPieceOnlyMeta) same.removeMeta(name);
            for (const char* name : {GridBase::META_FILE_VOXEL_COUNT, GridBase::META_FILE_MEM_BYTES,
                                     GridBase::META_FILE_BBOX_MIN, GridBase::META_FILE_BBOX_MAX})
                same.removeMeta(name);
            part.sameAcrossPieces = part.gd.uniqueName() + '\0' + part.gd.gridType() + '\0' + char('0' + part.gd.saveFloatAsHalf())
                                    + '\0' + part.compression + part.transform + part.background + metaBytes(same);
            p.grids.push_back(std::move(part));
            is.seekg(endPos);
        }
    } catch (const BadFileError&) {
        throw;
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        throw BadFileError(path, std::string("not a readable piece (truncated or corrupt?): ") + e.what());
    }
    return p;
}

/// Reads one piece front to back, digesting every byte (for the UUID check) and copying the
/// ranges asked for.
class PieceReader {
public:
    PieceReader(const Piece& p, std::vector<char>& buffer, const WriteHooks& hooks)
        : mPiece(p), mStream(p.source->open()), mIs(*mStream), mBuf(buffer), mHooks(hooks)
    {
        std::string header = readRaw(mIs, p.headerBytes, p.path);
        mDigest.update(header.data(), header.size() - detail::kUuidChars);
        mPos = std::int64_t(p.headerBytes);
    }
    /// Reads on to byte `to`, writing what it reads to `out` when given.
    void pass(std::int64_t to, std::ostream* out)
    {
        while (mPos < to) {
            if (mHooks.interrupted && mHooks.interrupted()) throw Interrupted();
            const std::size_t n = std::size_t(std::min<std::int64_t>(std::int64_t(mBuf.size()), to - mPos));
            mIs.read(mBuf.data(), std::streamsize(n));
            if (std::size_t(mIs.gcount()) != n) throw BadFileError(mPiece.path, "truncated (it ends at byte " + std::to_string(mPos + mIs.gcount()) + ")");
            mDigest.update(mBuf.data(), n);
            if (out) out->write(mBuf.data(), std::streamsize(n));
            mPos += std::int64_t(n);
        }
    }
    /// Reads to the end and checks the UUID.
    void finish()
    {
        pass(std::int64_t(mPiece.size), nullptr);
        std::uint8_t d[16];
        mDigest.digest(d);
        if (contentUuid(d) != mPiece.uuid)
            throw BadFileError(mPiece.path, "damaged: its bytes do not match the content UUID in its header (" + mPiece.uuid + ")");
    }

private:
    const Piece& mPiece;
    std::unique_ptr<std::istream> mStream;
    std::istream& mIs;
    std::vector<char>& mBuf;
    const WriteHooks& mHooks;
    ContentDigest mDigest;
    std::int64_t mPos = 0;
};

void checkPieces(std::vector<Piece>& pieces)
{
    if (pieces.empty()) throw InputError("no pieces to merge");
    std::sort(pieces.begin(), pieces.end(), [](const Piece& a, const Piece& b) { return a.spec.index < b.spec.index; });
    const Piece& first = pieces.front();
    for (const Piece& p : pieces) {
        if (p.spec.count != first.spec.count)
            throw BadFileError(p.path, "is piece " + p.spec.str() + " but " + first.path + " is piece " + first.spec.str()
                                           + ": pieces of different splits");
        if (p.key != first.key)
            throw BadFileError(p.path, "is a piece of another build than " + first.path
                                           + " (lskit_shard_key differs: another scene, voxel size, band or write options)");
        if (p.fileMeta != first.fileMeta || p.grids.size() != first.grids.size())
            throw BadFileError(p.path, "does not hold the same grids and file metadata as " + first.path);
        for (std::size_t g = 0; g < p.grids.size(); ++g)
            if (p.grids[g].sameAcrossPieces != first.grids[g].sameAcrossPieces)
                throw BadFileError(p.path, "grid \"" + p.grids[g].gd.uniqueName() + "\" differs from " + first.path
                                               + "'s (name, type, codec, transform or metadata): another build?");
    }
    for (std::size_t i = 1; i < pieces.size(); ++i)
        if (pieces[i].spec.index == pieces[i - 1].spec.index)
            throw BadFileError(pieces[i].path, "is piece " + pieces[i].spec.str() + ", as " + pieces[i - 1].path + " is: a duplicate");
    if (int(pieces.size()) != first.spec.count) {
        std::string missing;
        std::size_t j = 0;
        for (int i = 0; i < first.spec.count && missing.size() < 200; ++i) {
            if (j < pieces.size() && pieces[j].spec.index == i) ++j;
            else missing += (missing.empty() ? "" : ", ") + ShardSpec{i, first.spec.count}.str();
        }
        throw InputError("cannot merge: piece(s) " + missing + " missing (" + std::to_string(pieces.size()) + " of "
                         + std::to_string(first.spec.count) + " given)");
    }
    // Fog volumes: each piece's scale (sdfToFogVolume's minimum) must be the whole grid's.
    for (std::size_t g = 0; g < first.grids.size(); ++g) {
        if (!first.grids[g].fog) continue;
        float minTile = std::numeric_limits<float>::max(), minVoxel = minTile;
        for (const Piece& p : pieces) {
            minTile = std::min(minTile, p.grids[g].fogMinTile);
            minVoxel = std::min(minVoxel, p.grids[g].fogMinVoxel);
        }
        const auto scale = [](float tile, float voxel) { return tile > 0 ? std::min(tile, voxel) : tile; };
        const float whole = scale(minTile, minVoxel);
        for (const Piece& p : pieces) {
            const GridPart& part = p.grids[g];
            if (part.voxels > 0 && scale(part.fogMinTile, part.fogMinVoxel) != whole)
                throw BadFileError(p.path, "its fog volume \"" + part.gd.uniqueName() + "\" cannot be merged: OpenVDB scales a fog "
                                               "volume by the whole level set's minimum value (" + std::to_string(whole)
                                               + "; this piece's is " + std::to_string(scale(part.fogMinTile, part.fogMinVoxel))
                                               + ": a thin shape with no interior tiles here); build the pieces without --fog");
        }
    }
    std::uint64_t voxels = 0;
    for (const Piece& p : pieces) voxels += p.grids.front().voxels;
    if (voxels == 0) throw InputError("cannot merge: the pieces hold no active voxels (the level set would be empty)");
}

/// What the merge writes for grid `g` in place of the pieces' own root records where pieces
/// share a slot.
struct SlotMerge {
    std::vector<std::pair<openvdb::Coord, std::string>> tiles; ///< every root tile, in root-table order
    std::map<openvdb::Coord, std::string> headers; ///< a shared slot's merged record up to its 128³ records ("" when none)
    std::int64_t droppedRecords = 0; ///< the pieces' records of shared slots less the merged ones written
    std::uint64_t extraNodes = 0;    ///< 4096³ nodes the pieces' memory counts hold more than once
};

/// Checks that the pieces' units follow one another (each piece starts where the one before
/// ended) and merges each shared slot's records: each node's child bit, active bit and tile
/// value from the piece that holds the node, encoded as InternalNode::writeTopology encodes them
/// (io::writeCompressedValues with the grid's codec). A slot left with no 128³ node and one value
/// everywhere becomes what pruning makes of it in the whole build: a root tile, or nothing when
/// that value is the inactive background.
SlotMerge mergeSharedSlots(const std::vector<Piece>& pieces, std::size_t g)
{
    SlotMerge m;
    const std::string& where = pieces.front().path;
    const GridPart* previous = nullptr;
    const Piece* previousPiece = nullptr;
    for (const Piece& p : pieces) {
        const GridPart& part = p.grids[g];
        if (!part.hasNodes) continue;
        const bool follows = previous ? (previous->lastEnd == kNodes2 ? part.firstNode == 0 && previous->lastSlot < part.firstSlot
                                                                     : part.firstSlot == previous->lastSlot && part.firstNode == previous->lastEnd)
                                      : part.firstNode == 0;
        if (!follows)
            throw BadFileError(p.path, "grid \"" + part.gd.uniqueName() + "\": its nodes do not follow "
                                           + (previousPiece ? previousPiece->path + "'s" : std::string("the start of the plan"))
                                           + " (lskit_shard_nodes): not pieces of one plan");
        previous = &part;
        previousPiece = &p;
    }
    if (previous && previous->lastEnd != kNodes2)
        throw BadFileError(previousPiece->path, "grid \"" + previous->gd.uniqueName() + "\": the last piece ends inside a root node");
    // The shared slots, each with its pieces' parts in piece order.
    std::map<openvdb::Coord, std::vector<std::pair<const GridPart*, const SharedRecord*>>> shared;
    for (const Piece& p : pieces)
        for (const SharedRecord& r : p.grids[g].shared) shared[r.slot].emplace_back(&p.grids[g], &r);
    std::set<openvdb::Coord> sharedSlots;
    for (const auto& [slot, parts] : shared) sharedSlots.insert(slot);
    for (const Piece& p : pieces)
        for (const auto& t : p.grids[g].tileList)
            if (!sharedSlots.count(t.first)) m.tiles.push_back(t);
    for (const auto& [slot, parts] : shared) {
        const GridPart& any = *parts.front().first;
        const float bg = any.fullBackground;
        Mask2 childMask, valueMask;
        std::vector<float> values(kNodes2, bg);
        int records = 0, covered = 0;
        for (const auto& [part, r] : parts) {
            if (r->first != covered) throw BadFileError(where, "the pieces' nodes of the slot at " + coordText(slot) + " do not follow one another");
            covered = r->end;
            if (!r->present) continue;
            ++records;
            for (int n = r->first; n < r->end; ++n) {
                if (r->childMask.isOn(openvdb::Index(n))) childMask.setOn(openvdb::Index(n));
                if (r->valueMask.isOn(openvdb::Index(n))) valueMask.setOn(openvdb::Index(n));
                values[std::size_t(n)] = r->values[std::size_t(n)];
            }
        }
        if (covered != kNodes2) throw BadFileError(where, "the pieces do not cover the slot at " + coordText(slot));
        m.droppedRecords += records;
        if (records > 0) m.extraNodes += std::uint64_t(records);
        // Pruned in the whole build: no 128³ node and one value (and state) everywhere.
        bool constant = childMask.isOff() && (valueMask.isOn() || valueMask.isOff());
        for (int n = 1; constant && n < kNodes2; ++n) constant = values[std::size_t(n)] == values[0];
        if (constant) {
            const bool on = valueMask.isOn();
            if (on || values[0] != bg) {
                std::string entry(12 + 4 + 1, '\0');
                std::memcpy(entry.data(), slot.asPointer(), 12);
                std::memcpy(entry.data() + 12, &values[0], 4);
                entry[16] = char(on);
                m.tiles.emplace_back(slot, entry);
            }
            m.headers[slot] = "";
            continue;
        }
        --m.droppedRecords;
        --m.extraNodes; // (the merged node itself is counted once)
        for (openvdb::Index n = 0; n < openvdb::Index(kNodes2); ++n)
            if (childMask.isOn(n)) values[n] = 0.f;
        std::ostringstream os(std::ios::binary);
        os.write(reinterpret_cast<const char*>(slot.asPointer()), 12);
        childMask.save(os);
        valueMask.save(os);
        openvdb::io::setDataCompression(os, any.flags);
        openvdb::io::setGridBackgroundValuePtr(os, &bg);
        openvdb::io::writeCompressedValues(os, values.data(), openvdb::Index(kNodes2), valueMask, childMask, any.gd.saveFloatAsHalf());
        openvdb::io::setGridBackgroundValuePtr(os, nullptr);
        m.headers[slot] = std::move(os).str();
    }
    std::sort(m.tiles.begin(), m.tiles.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    return m;
}

} // namespace

openvdb::FloatGrid::Ptr makePieceFogVolume(const openvdb::FloatGrid& piece, const std::string& name)
{
    // The two minima sdfToFogVolume takes (tile values of the 128³ nodes; voxel values of the leaves).
    using Node1 = openvdb::FloatTree::RootNodeType::NodeChainType::Get<1>;
    float minTile = std::numeric_limits<float>::max(), minVoxel = minTile;
    std::vector<const Node1*> nodes;
    piece.tree().getNodes(nodes);
    for (const Node1* n : nodes)
        for (auto it = n->cbeginValueAll(); it; ++it) minTile = std::min(minTile, *it);
    for (auto leaf = piece.tree().cbeginLeaf(); leaf; ++leaf)
        for (openvdb::Index i = 0; i < leaf->SIZE; ++i) minVoxel = std::min(minVoxel, leaf->buffer().data()[i]);
    openvdb::FloatGrid::Ptr fog = makeFogVolume(piece, name);
    fog->insertMeta(kFogMinTileMeta, openvdb::FloatMetadata(minTile));
    fog->insertMeta(kFogMinVoxelMeta, openvdb::FloatMetadata(minVoxel));
    return fog;
}

namespace {

/// writeFloatLeafBuffers(grid) a few thousand leaves at a time, each batch's 128³ nodes taken out
/// of the grid's tree (stealNode) into a tree of their own, written, and freed: the same bytes
/// (the leaves in the same order), and the tree's memory is back in the allocator as the bytes
/// are made, for the buffers they go to. The tree is left without its 128³ nodes.
void writeLeafBuffersConsuming(const openvdb::FloatGrid& grid, std::ostream& os, const openvdb::io::StreamMetadata::Ptr& meta)
{
    using Tree = openvdb::FloatTree;
    using Int2 = Tree::RootNodeType::ChildNodeType;
    using Int1 = Int2::ChildNodeType;
    constexpr std::size_t kBatchLeaves = 16384; // (a wave of the leaf writer)
    auto& tree = const_cast<Tree&>(grid.tree());
    const float bg = tree.background();
    // Each root child's origin and its 128³ nodes' origins, listed before any is taken out.
    std::vector<std::pair<openvdb::Coord, std::vector<openvdb::Coord>>> slots;
    for (auto it = tree.root().cbeginChildOn(); it; ++it) {
        slots.emplace_back(it->origin(), std::vector<openvdb::Coord>());
        for (auto c = it->cbeginChildOn(); c; ++c) slots.back().second.push_back(c->origin());
    }
    for (const auto& [slot, nodes] : slots) {
        std::size_t at = 0;
        while (at < nodes.size()) {
            openvdb::FloatGrid::Ptr batch = openvdb::FloatGrid::create(bg);
            batch->setSaveFloatAsHalf(grid.saveFloatAsHalf());
            auto* parent = new Int2(slot, bg, false);
            batch->tree().root().addChild(parent);
            for (std::size_t leaves = 0; at < nodes.size() && leaves < kBatchLeaves; ++at) {
                Int1* n = tree.root().stealNode<Int1>(nodes[at], bg, false);
                if (!n) continue;
                leaves += n->leafCount();
                parent->addChild(n);
            }
            detail::writeFloatLeafBuffers(*batch, os, meta);
        }
    }
}

} // namespace

SplitPiece writeSplitPiece(const openvdb::GridCPtrVec& grids, const VdbWriteOptions& options, bool consumeTrees)
{
    // What a grid's leaf writer needs of the archive's stream state: the compression flags and
    // the background (RootNode::writeTopology's pointer), and the grid's stream metadata.
    struct LeafState {
        openvdb::FloatGrid::ConstPtr grid; // (a shallow copy: the tree, and the --half flag)
        std::uint32_t compression = 0;
        const void* background = nullptr;
        io::StreamMetadata::Ptr meta;
        const LeafStream* streamed = nullptr; // (VdbWriteOptions::leaves, when they are this grid's)
    };
    std::vector<std::shared_ptr<LeafState>> states;
    SplitPiece piece;
    piece.head = detail::writeVdbBytesWith(grids, openvdb::MetaMap(), options,
                                           [&](const openvdb::FloatGrid& grid, std::ostream& os, const io::StreamMetadata::Ptr& meta) {
                                               auto st = std::make_shared<LeafState>();
                                               st->grid = openvdb::gridConstPtrCast<openvdb::FloatGrid>(grid.copyGrid());
                                               st->compression = io::getDataCompression(os);
                                               st->background = io::getGridBackgroundValuePtr(os);
                                               st->meta = meta;
                                               if (options.leaves && options.leaves->holds(grid)) {
                                                   if (!options.leaves->matches(grid, st->compression))
                                                       throw std::logic_error("writeSplitPiece: the leaves were streamed with other write options");
                                                   st->streamed = options.leaves;
                                               }
                                               states.push_back(std::move(st));
                                           });
    // The hook ran for the float grids, in file order.
    std::size_t next = 0;
    for (const auto& g : grids) {
        if (!g) continue;
        if (!g->isType<openvdb::FloatGrid>()) {
            piece.leaves.emplace_back();
            continue;
        }
        if (next >= states.size()) throw IoError("<memory>", "cannot write: a float grid's leaf buffers were not handed over");
        std::shared_ptr<LeafState> st = states[next++];
        piece.leaves.emplace_back([st, consumeTrees](std::ostream& os) {
            // The stream's compression and background back afterwards, and its stream metadata
            // unset (OpenVDB keeps the address of a pointer: it must not be left at this state's).
            struct Restore {
                std::ostream& os;
                std::uint32_t compression;
                const void* background;
                ~Restore()
                {
                    static io::StreamMetadata::Ptr none;
                    io::setDataCompression(os, compression);
                    io::setGridBackgroundValuePtr(os, background);
                    io::setStreamMetadataPtr(os, none, /*transfer=*/false);
                }
            } restore{os, io::getDataCompression(os), io::getGridBackgroundValuePtr(os)};
            io::setDataCompression(os, st->compression);
            io::setGridBackgroundValuePtr(os, st->background);
            io::setStreamMetadataPtr(os, st->meta, /*transfer=*/false);
            if (st->streamed) st->streamed->write(st->grid->tree(), os, st->grid->saveFloatAsHalf());
            else if (consumeTrees) writeLeafBuffersConsuming(*st->grid, os, st->meta);
            else detail::writeFloatLeafBuffers(*st->grid, os, st->meta);
        });
    }
    return piece;
}

MergeStats mergeVdbPieces(const std::vector<std::string>& paths, const std::string& output, const WriteHooks& hooks)
{
    initializeOpenVdb();
    std::vector<PieceStream> sources;
    for (const std::string& path : paths) {
        validateVdbLayout(path); // truncation and impossible lengths, with the offending offset
        sources.push_back({path, [path] {
                               auto is = std::make_unique<std::ifstream>(path, std::ios::binary);
                               if (!*is) throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
                               return std::unique_ptr<std::istream>(std::move(is));
                           },
                           {}});
    }
    return mergeVdbPieceStreams(sources, output, hooks);
}

MergeStats mergeVdbPieceStreams(const std::vector<PieceStream>& sources, const std::string& output, const WriteHooks& hooks)
{
    initializeOpenVdb();
    std::vector<Piece> pieces;
    for (const PieceStream& source : sources) pieces.push_back(readPiece(source));
    checkPieces(pieces);
    MergeStats stats;
    stats.pieces = pieces.size();
    stats.grids = pieces.front().grids.size();
    for (const Piece& p : pieces) stats.activeVoxels += p.grids.front().voxels;
    writeAtomically(output, [&](const std::string& tmp) {
        if (hooks.tempFile) hooks.tempFile(tmp);
        detail::WritebackFileBuf fb; // the disk writes while the pieces stream in (writeback_file_buf.h)
        if (!fb.open(tmp))
            throw IoError(output, std::string("cannot open a temporary file for writing: ") + std::strerror(errno));
        std::ostream os(&fb);
        std::vector<char> buffer(1 << 20);
        std::vector<std::unique_ptr<PieceReader>> readers;
        for (const Piece& p : pieces) readers.push_back(std::make_unique<PieceReader>(p, buffer, hooks));
        detail::writeWithContentUuid(os, detail::ArchiveGlue().header(false), [&](std::ostream& out) {
            const Piece& first = pieces.front();
            out.write(first.fileMeta.data(), std::streamsize(first.fileMeta.size()));
            for (std::size_t g = 0; g < first.grids.size(); ++g) {
                const GridPart& fp = first.grids[g];
                // The descriptor of a stream (no offsets), as the one-process write makes it.
                io::GridDescriptor gd(fp.gd.uniqueName(), fp.gd.gridType(), fp.gd.saveFloatAsHalf());
                gd.writeHeader(out);
                gd.writeStreamPos(out);
                out.write(fp.compression.data(), 4);
                // The metadata with the whole grid's statistics (as Grid::addStatsMetadata makes them):
                // the union of the boxes, the sums of the counts, and the memory of one tree (each
                // piece's count includes an empty tree's root and tree objects).
                openvdb::MetaMap meta(*fp.grid);
                for (const char* name : kPieceOnlyMeta) meta.removeMeta(name);
                const SlotMerge slots = mergeSharedSlots(pieces, g);
                openvdb::CoordBBox box;
                std::uint64_t voxels = 0, mem = 0;
                std::uint32_t tiles = 0, children = 0;
                for (const Piece& p : pieces) {
                    const GridPart& part = p.grids[g];
                    box.expand(part.bbox);
                    voxels += part.voxels;
                    mem += part.memBytes;
                    tiles += part.tileCount;
                    children += part.childCount;
                }
                mem -= (pieces.size() - 1) * fp.emptyTreeBytes;
                mem -= slots.extraNodes * Int2T(openvdb::Coord(0), 0.f).memUsage(); // a shared 4096³ node counted once
                tiles = std::uint32_t(slots.tiles.size());
                children = std::uint32_t(std::int64_t(children) - slots.droppedRecords);
                meta.insertMeta(GridBase::META_FILE_BBOX_MIN, openvdb::Vec3IMetadata(box.min().asVec3i()));
                meta.insertMeta(GridBase::META_FILE_BBOX_MAX, openvdb::Vec3IMetadata(box.max().asVec3i()));
                meta.insertMeta(GridBase::META_FILE_MEM_BYTES, openvdb::Int64Metadata(openvdb::Int64(mem)));
                meta.insertMeta(GridBase::META_FILE_VOXEL_COUNT, openvdb::Int64Metadata(openvdb::Int64(voxels)));
                meta.writeMeta(out);
                out.write(fp.transform.data(), std::streamsize(fp.transform.size()));
                // The topology: the root record (RootNode::writeTopology's layout), then the
                // pieces' child records; then the pieces' leaf buffers.
                const std::int32_t one = 1;
                out.write(reinterpret_cast<const char*>(&one), sizeof one);
                out.write(fp.background.data(), std::streamsize(fp.background.size()));
                out.write(reinterpret_cast<const char*>(&tiles), 4);
                out.write(reinterpret_cast<const char*>(&children), 4);
                for (const auto& [at, entry] : slots.tiles) out.write(entry.data(), std::streamsize(entry.size()));
                // The child records, piece by piece; a shared slot's 4096³ record (its masks and
                // tile values, rebuilt) before the first of its pieces' 128³ records.
                std::set<openvdb::Coord> written;
                for (std::size_t i = 0; i < pieces.size(); ++i) {
                    const GridPart& part = pieces[i].grids[g];
                    readers[i]->pass(part.childStart, nullptr);
                    const auto sharedPart = [&](const SharedRecord& r) {
                        if (written.insert(r.slot).second) {
                            const std::string& h = slots.headers.at(r.slot);
                            out.write(h.data(), std::streamsize(h.size()));
                        }
                        if (!r.present) return;
                        readers[i]->pass(r.recordStart, &out); // (nothing before a first record)
                        readers[i]->pass(r.childrenStart, nullptr);
                        readers[i]->pass(r.recordEnd, &out);
                    };
                    const SharedRecord* head = nullptr;
                    const SharedRecord* tail = nullptr;
                    for (const SharedRecord& r : part.shared) (r.slot == part.firstSlot ? head : tail) = &r;
                    if (head) sharedPart(*head);
                    const std::int64_t middleEnd = tail && tail->present ? tail->recordStart : part.gd.getBlockPos();
                    readers[i]->pass(middleEnd, &out);
                    if (tail) sharedPart(*tail);
                    readers[i]->pass(part.gd.getBlockPos(), &out);
                }
                for (std::size_t i = 0; i < pieces.size(); ++i) {
                    readers[i]->pass(pieces[i].grids[g].gd.getEndPos(), &out);
                    if (pieces[i].source->leaves) pieces[i].source->leaves(g, out);
                }
            }
        });
        for (auto& r : readers) r->finish();
        os.flush();
        stats.bytes = std::uint64_t(os.tellp());
        const bool closed = fb.close();
        if (!os || !closed)
            throw IoError(output, std::string("cannot write (disk full?): ") + std::strerror(fb.error() ? fb.error() : errno));
    });
    return stats;
}

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
#include "lskit/vdb_io.h"

#include "lskit/content_uuid.h"
#include "lskit/error.h"
#include "lskit/vdb_bytes.h"
#include "lskit/vdb_validate.h"
#include "vdb_archive.h"
#include "lskit/leaf_stream.h"
#include "writeback_file_buf.h"

#include <openvdb/io/Archive.h>
#include <openvdb/io/Compression.h>
#include <openvdb/io/File.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/Stream.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include <fstream>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace lskit {

namespace {

/// A read-only, seekable stream buffer over bytes in memory. OpenVDB's reader asks tellg() for
/// every leaf (for delayed loading) and seeks over blocks; on a file stream each of those is an
/// lseek and a refill read() of the discarded buffer: ~80 k system calls for a 22 MiB file.
class MemoryReadBuf : public std::streambuf {
public:
    MemoryReadBuf(char* data, std::size_t size) { setg(data, data, data + size); }

protected:
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override
    {
        const off_type base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? gptr() - eback() : egptr() - eback();
        return seekpos(pos_type(base + off), which);
    }
    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override
    {
        const off_type p = off_type(pos);
        if (!(which & std::ios_base::in) || p < 0 || p > egptr() - eback()) return pos_type(off_type(-1));
        setg(eback(), eback() + p, egptr());
        return pos;
    }
};

/// Files up to this size are read into memory in one read() and decoded from there (see
/// MemoryReadBuf); larger ones through io::File, so that reading never holds the file's bytes
/// beside the grids they decode to.
constexpr std::uint64_t kReadInMemoryMaxBytes = std::uint64_t(256) << 20;

/// The whole file, or throws InputFileError.
std::unique_ptr<char[]> readAll(const std::string& path, std::uint64_t size)
{
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
    std::unique_ptr<char[]> bytes(new char[std::max<std::uint64_t>(size, 1)]); // not zero-filled: read() fills it
    std::uint64_t got = 0;
    while (got < size) {
        const ssize_t n = ::read(fd, bytes.get() + got, std::size_t(std::min<std::uint64_t>(size - got, 1u << 30)));
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            const int err = n < 0 ? errno : 0;
            ::close(fd);
            throw InputFileError(path, err ? std::string("cannot read: ") + std::strerror(err)
                                           : std::string("the file shrank while it was read"));
        }
        got += std::uint64_t(n);
    }
    ::close(fd);
    return bytes;
}

/// Runs `read` (OpenVDB's reader), its exceptions turned into BadFileError naming the file.
template <typename Reader>
void decodeVdb(const std::string& path, Reader&& read)
{
    try {
        read();
    } catch (const openvdb::Exception& e) {
        std::string what = e.what();
        if (what.find("not a VDB file") != std::string::npos || what.find("magic number") != std::string::npos)
            throw BadFileError(path, "not a VDB file");
        throw BadFileError(path, "cannot read the VDB file (truncated or corrupt?): " + what);
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        throw BadFileError(path, std::string("cannot read the VDB file (truncated or corrupt?): ") + e.what());
    }
}

} // namespace

VdbContents readVdb(const std::string& path)
{
    return detail::readVdb(path, kReadInMemoryMaxBytes);
}

VdbContents detail::readVdb(const std::string& path, std::uint64_t inMemoryMaxBytes)
{
    initializeOpenVdb();
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
        throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw InputFileError(path, "is a directory, not a .vdb file");
    if (::access(path.c_str(), R_OK) != 0)
        throw InputFileError(path, std::string("cannot read: ") + std::strerror(errno));
    VdbContents out;
    const std::uint64_t size = std::uint64_t(st.st_size);
    if (S_ISREG(st.st_mode) && size <= inMemoryMaxBytes) {
        const std::unique_ptr<char[]> bytes = readAll(path, size);
        MemoryReadBuf buf(bytes.get(), std::size_t(size));
        std::istream in(&buf);
        // OpenVDB trusts the file's length fields (a corrupted one makes it allocate gigabytes
        // before it fails): check them against the size first. Throws BadFileError with the offset.
        validateVdbLayout(in, size, path);
        in.clear();
        in.seekg(0);
        decodeVdb(path, [&] {
            openvdb::io::Stream stream(in, /*delayLoad=*/false);
            out.metadata = stream.getMetadata();
            out.grids = *stream.getGrids();
        });
        return out;
    }
    validateVdbLayout(path);
    decodeVdb(path, [&] {
        openvdb::io::File file(path);
        file.setCopyMaxBytes(0);
        file.open(false); // no delayed loading: read everything now and fail here if corrupt
        out.metadata = file.getMetadata();
        out.grids = *file.getGrids();
        file.close();
    });
    return out;
}

openvdb::GridBase::Ptr findGrid(const VdbContents& c, const std::string& name, const std::string& path)
{
    if (c.grids.empty()) throw BadFileError(path, "the file holds no grids");
    if (name.empty()) return c.grids.front();
    std::string names;
    for (const auto& g : c.grids) {
        if (g->getName() == name) return g;
        names += (names.empty() ? "" : ", ") + ("\"" + g->getName() + "\"");
    }
    throw BadFileError(path, "no grid named \"" + name + "\"; the file has: " + names);
}

openvdb::FloatGrid::Ptr requireLevelSet(const openvdb::GridBase::Ptr& grid, const std::string& path)
{
    if (!grid) throw BadFileError(path, "no grid");
    const std::string name = "grid \"" + grid->getName() + "\"";
    auto fg = openvdb::gridPtrCast<openvdb::FloatGrid>(grid);
    if (!fg)
        throw BadFileError(path, name + " holds " + grid->valueType()
                                     + " values; a level set (float grid of class level set) is needed");
    if (grid->getGridClass() != openvdb::GRID_LEVEL_SET)
        throw BadFileError(path, name + " is of class \"" + openvdb::GridBase::gridClassToString(grid->getGridClass())
                                     + "\", not a level set");
    return fg;
}

namespace {

/// A file buffer that counts the bytes written, polls for interruption and reports progress.
/// Interruption is thrown from inside the stream: with badbit exceptions enabled, libstdc++
/// rethrows the buffer's own exception out of the ostream call, so OpenVDB's writer stops at once
/// (instead of compressing the remaining leaves into a failed stream).
class HookedFileBuf : public detail::WritebackFileBuf {
public:
    HookedFileBuf(const WriteHooks& hooks, double expectedBytes) : mHooks(hooks), mExpected(expectedBytes) {}
    std::uint64_t written() const { return mWritten; }

protected:
    std::streamsize xsputn(const char* s, std::streamsize n) override
    {
        check(n);
        return WritebackFileBuf::xsputn(s, n);
    }
    int_type overflow(int_type c) override
    {
        if (!traits_type::eq_int_type(c, traits_type::eof())) check(1);
        return WritebackFileBuf::overflow(c);
    }

private:
    void check(std::streamsize n)
    {
        mWritten += std::uint64_t(n);
        if (mWritten < mNextPoll) return;
        mNextPoll = mWritten + (1u << 20);
        if (mHooks.interrupted && mHooks.interrupted()) throw Interrupted();
        if (mHooks.progress) mHooks.progress(std::min(0.99, double(mWritten) / std::max(mExpected, 1.0)));
    }
    const WriteHooks& mHooks;
    double mExpected;
    std::uint64_t mWritten = 0, mNextPoll = 0;
};

/// About the bytes the writer will produce, for the progress bar. Per leaf: its value mask and
/// header (~80 bytes; ~146 with the selection mask that the active-value codecs add where a leaf
/// has both inside and outside values) and its values: all 512 with codec none, the active ones
/// otherwise, times what blosc saves. Fitted to the r = 1 sphere at 1/256 (4.94 M active voxels
/// in about 28.4 k leaves, float): 60.4 MB none, 23.9 MB active, 22.5 MB blosc; with --half 32.0,
/// 14.0 and 14.3 MB. (OpenVDB never zips level sets or fog volumes, so zip writes them as
/// active; other grids are taken to zip to about blosc's size.)
double expectedFileBytes(const openvdb::GridCPtrVec& grids, VdbCodec codec, bool half)
{
    double b = 1024;
    for (const auto& g : grids) {
        if (!g) continue;
        double valueBytes = 4;
        if (g->isType<openvdb::Vec3fGrid>() || g->isType<openvdb::Vec3SGrid>()) valueBytes = 12;
        else if (g->isType<openvdb::DoubleGrid>()) valueBytes = 8;
        if (half && valueBytes != 8) valueBytes /= 2;
        const double leaves = double(g->baseTree().leafCount()), active = double(g->activeVoxelCount());
        const bool zipSkipped = g->getGridClass() == openvdb::GRID_LEVEL_SET || g->getGridClass() == openvdb::GRID_FOG_VOLUME;
        double values = active * valueBytes, perLeaf = 146;
        if (codec == VdbCodec::None) {
            values = leaves * 512 * valueBytes;
            perLeaf = 80;
        } else if (codec == VdbCodec::Blosc || (codec == VdbCodec::Zip && !zipSkipped)) {
            values *= half ? 1.03 : 0.93;
        }
        b += 1024 + perLeaf * leaves + values;
    }
    return b;
}
} // namespace

VdbCodec parseVdbCodec(const std::string& word)
{
    if (word == "blosc") return VdbCodec::Blosc;
    if (word == "zip") return VdbCodec::Zip;
    if (word == "active") return VdbCodec::Active;
    if (word == "none") return VdbCodec::None;
    throw InputError("unknown codec \"" + word + "\": use blosc, zip, active or none");
}

const char* vdbCodecName(VdbCodec codec)
{
    switch (codec) {
    case VdbCodec::Blosc: return "blosc";
    case VdbCodec::Zip: return "zip";
    case VdbCodec::Active: return "active";
    case VdbCodec::None: return "none";
    }
    return "?";
}

namespace {

std::uint32_t codecFlags(VdbCodec c)
{
    using namespace openvdb::io;
    switch (c) {
    case VdbCodec::Blosc: return COMPRESS_BLOSC | COMPRESS_ACTIVE_MASK;
    case VdbCodec::Zip: return COMPRESS_ZIP | COMPRESS_ACTIVE_MASK;
    case VdbCodec::Active: return COMPRESS_ACTIVE_MASK;
    case VdbCodec::None: return COMPRESS_NONE;
    }
    return COMPRESS_BLOSC | COMPRESS_ACTIVE_MASK;
}

using ChunkBuf = detail::ByteVectorBuf;

/// OpenVDB's non-seekable archive format (what io::Stream writes, less the optional
/// file_delayed_load grid metadata), with one difference in how it is produced: the leaf buffers of float grids, which are independent records written in tree
/// order, are serialised (masks, selection masks, compression) by TBB tasks into memory and then
/// appended in order, instead of one after the other on one thread. Everything else (header, file
/// metadata, grid descriptors, grid metadata with the statistics OpenVDB adds, transform, topology)
/// is written by OpenVDB's own functions in OpenVDB's order. tests/vdb_io_test.cc checks that
/// everything from the transform on (topology and voxel data) is byte for byte io::Stream's.
class ParallelArchive : public openvdb::io::Archive {
public:
    explicit ParallelArchive(std::uint32_t compression) { setCompression(compression); }

    /// The compression flags this archive writes `grid`'s data with.
    std::uint32_t flagsFor(const openvdb::GridBase& grid) const
    {
        std::ostringstream ss(std::ios::binary);
        openvdb::io::setDataCompression(ss, compression());
        setGridCompression(ss, grid);
        return openvdb::io::getDataCompression(ss);
    }

    /// Writes the archive with a content UUID (content_uuid.h) in its header. In the seekable
    /// layout (grid descriptors with offsets, patched as io::Archive does) the bytes are written
    /// as they come and the caller sets the UUID afterwards (detail::setContentUuid).
    void writeAll(std::ostream& os, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta) const
    {
        if (mSeekable) {
            writeHeader(os, /*seekable=*/true);
            writeBody(os, grids, meta);
            return;
        }
        if (os.tellp() == std::streampos(-1)) {
            MappedWriteBuf buf(std::size_t(expectedFileBytes(grids, VdbCodec::None, false)));
            std::ostream buffer(&buf);
            buffer.exceptions(std::ios::badbit);
            writeAll(buffer, grids, meta);
            os.write(buf.data(), std::streamsize(buf.size()));
            return;
        }
        std::ostringstream hs(std::ios::binary);
        writeHeader(hs, /*seekable=*/false);
        detail::writeWithContentUuid(os, std::move(hs).str(), [&](std::ostream& out) { writeBody(out, grids, meta); });
    }

    bool mSeekable = false;
    /// When set, called for each float grid in place of writing its leaf buffers (writeVdbBytesWith).
    detail::LeafBuffersHook mLeafHook;
    /// VdbWriteOptions::leaves.
    const LeafStream* mStreamed = nullptr;

private:
    friend void detail::writeFloatLeafBuffers(const openvdb::FloatGrid&, std::ostream&, const openvdb::io::StreamMetadata::Ptr&);

    /// Everything after the header.
    void writeBody(std::ostream& os, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta) const
    {
        using namespace openvdb;
        // Instanced trees (two grids sharing one tree) are left to OpenVDB.
        std::set<const TreeBase*> trees;
        std::map<std::string, int> names;
        int count = 0;
        for (const auto& g : grids) {
            if (!g) continue;
            ++count;
            ++names[g->getName()];
            if (!trees.insert(&g->baseTree()).second) {
                // OpenVDB's own writer, less the header it writes (ours is already out).
                std::ostringstream whole(std::ios::binary);
                io::Stream s(whole);
                s.setCompression(compression());
                s.write(grids, meta);
                const std::string bytes = std::move(whole).str();
                std::ostringstream hs(std::ios::binary);
                writeHeader(hs, /*seekable=*/false);
                const std::size_t headerBytes = hs.str().size();
                os.write(bytes.data() + headerBytes, std::streamsize(bytes.size() - headerBytes));
                return;
            }
        }
        io::StreamMetadata::Ptr fileMeta = io::getStreamMetadataPtr(os);
        if (!fileMeta) {
            fileMeta.reset(new io::StreamMetadata);
            io::setStreamMetadataPtr(os, fileMeta, /*transfer=*/false);
        }
        io::setDataCompression(os, compression());
        io::setWriteGridStatsMetadata(os, isGridStatsMetadataEnabled());
        meta.writeMeta(os);
        const std::int32_t n = count;
        os.write(reinterpret_cast<const char*>(&n), sizeof n);
        std::set<std::string> used;
        for (const auto& g : grids) {
            if (!g) continue;
            // Unique descriptor names, as OpenVDB makes them.
            std::string name = g->getName();
            if (name.empty() || names[name] > 1) name = io::GridDescriptor::addSuffix(name, 0);
            for (int k = 1; used.count(name); ++k) name = io::GridDescriptor::addSuffix(g->getName(), k);
            used.insert(name);
            io::GridDescriptor gd(name, g->type(), g->saveFloatAsHalf());
            writeOneGrid(gd, *g, os, fileMeta);
            io::setDataCompression(os, compression());
        }
    }

    void writeOneGrid(const openvdb::io::GridDescriptor& descriptor, const openvdb::GridBase& grid, std::ostream& os,
                      openvdb::io::StreamMetadata::Ptr& fileMeta) const
    {
        using namespace openvdb;
        io::StreamMetadata::Ptr gridMeta(new io::StreamMetadata(*fileMeta));
        gridMeta->setHalfFloat(grid.saveFloatAsHalf());
        gridMeta->gridMetadata() = static_cast<const MetaMap&>(grid);
        io::setStreamMetadataPtr(os, gridMeta, /*transfer=*/false);
        // (The stream keeps the address of the shared pointer: restore the file-level one.)
        struct Restore {
            std::ostream& os;
            io::StreamMetadata::Ptr& meta;
            ~Restore() { io::setStreamMetadataPtr(os, meta, /*transfer=*/false); }
        } restore{os, fileMeta};

        io::GridDescriptor gd = descriptor;
        gd.writeHeader(os);
        const std::streampos offsetPos = os.tellp();
        gd.writeStreamPos(os); // (zeros unless seekable: patched below)
        if (mSeekable) gd.setGridPos(os.tellp());
        setGridCompression(os, grid);
        const auto* pieceGrid = dynamic_cast<const FloatGrid*>(&grid);
        if (!mSeekable || !grid.getMetadata<StringMetadata>("lskit_shard_nodes")) pieceGrid = nullptr;
        // A level set written as it was built: its leaves' bytes are the stream's.
        const auto* fgrid = dynamic_cast<const FloatGrid*>(&grid);
        const LeafStream* streamed = fgrid && mStreamed && mStreamed->holds(*fgrid) ? mStreamed : nullptr;
        if (streamed && !streamed->matches(*fgrid, io::getDataCompression(os)))
            throw std::logic_error("writeVdb: the leaves were streamed with other write options");
        if (io::getWriteGridStatsMetadata(os) || pieceGrid) {
            GridBase::Ptr copy = ConstPtrCast<GridBase>(grid.copyGrid()); // shallow
            if (io::getWriteGridStatsMetadata(os)) {
                copy->addStatsMetadata();
                // The memory the grid has with its values (what the file records for a reader).
                if (streamed)
                    copy->insertMeta(GridBase::META_FILE_MEM_BYTES,
                                     Int64Metadata(copy->metaValue<Int64>(GridBase::META_FILE_MEM_BYTES)
                                                   + Int64(streamed->takenLeaves() * FloatTree::LeafNodeType::SIZE * sizeof(float))));
                copy->insertMeta(GridBase::META_FILE_COMPRESSION,
                                 StringMetadata(io::compressionToString(io::getDataCompression(os))));
            }
            if (pieceGrid) addPieceRecordMetadata(*pieceGrid, io::getDataCompression(os), *copy);
            copy->writeMeta(os);
        } else {
            grid.writeMeta(os);
        }
        // (io::Stream would also add "file_delayed_load", per-leaf compressed sizes that let a
        // delayed-loading reader skip some header parsing; it costs a second compression of every
        // leaf. Readers do not need it, so it is not written.)
        grid.writeTransform(os);
        grid.writeTopology(os);
        if (mSeekable) gd.setBlockPos(os.tellp());
        if (const auto* fg = dynamic_cast<const FloatGrid*>(&grid)) {
            if (mLeafHook) mLeafHook(*fg, os, gridMeta); // (vdb_archive.h: writeVdbBytesWith; it takes streamed leaves too)
            else if (streamed) streamed->write(fg->tree(), os, fg->saveFloatAsHalf());
            else writeLeafBuffers(*fg, os, gridMeta);
        } else {
            grid.writeBuffers(os);
        }
        if (mSeekable) {
            gd.setEndPos(os.tellp());
            os.seekp(offsetPos);
            gd.writeStreamPos(os);
            gd.seekToEnd(os);
        }
    }

    /// For a piece of a sharded build (shard.h; vdb_merge.h reads these): the bytes of the
    /// topology records (origin included) of its first and last root children, which the merge
    /// rebuilds when the piece shares their slots (lskit_shard_records = "FIRST LAST", 0 for
    /// none), and the background at full precision (lskit_shard_background: with --half the file
    /// holds it truncated, and the tile values' coding compares with the full one). The records
    /// are written as writeTopology() will write them, to a stream that only counts.
    static void addPieceRecordMetadata(const openvdb::FloatGrid& grid, std::uint32_t compression, openvdb::GridBase& meta)
    {
        using namespace openvdb;
        struct Counter : std::streambuf {
            std::uint64_t n = 0;
            std::streamsize xsputn(const char*, std::streamsize k) override { n += std::uint64_t(k); return k; }
            int_type overflow(int_type c) override { ++n; return traits_type::not_eof(c); }
        };
        const auto& root = grid.tree().root();
        const float bg = root.background();
        const auto recordBytes = [&](const FloatTree::RootNodeType::ChildNodeType& child) {
            Counter counter;
            std::ostream cs(&counter);
            io::setDataCompression(cs, compression);
            io::setGridBackgroundValuePtr(cs, &bg);
            child.writeTopology(cs, grid.saveFloatAsHalf());
            return counter.n + 3 * sizeof(Int32);
        };
        std::uint64_t first = 0, last = 0;
        const FloatTree::RootNodeType::ChildNodeType* lastChild = nullptr;
        for (auto it = root.cbeginChildOn(); it; ++it) {
            if (!lastChild) first = recordBytes(*it);
            lastChild = &*it;
        }
        if (lastChild) last = recordBytes(*lastChild);
        meta.insertMeta("lskit_shard_records", StringMetadata(std::to_string(first) + " " + std::to_string(last)));
        meta.insertMeta("lskit_shard_background", FloatMetadata(bg));
    }

    /// FloatGrid::writeBuffers(os), in parallel: chunks of leaves are serialised into strings by
    /// TBB tasks carrying the stream state the leaves read (compression flags, background,
    /// stream metadata), a wave of chunks at a time so that memory stays bounded. The waves are
    /// pipelined: while this thread appends one wave's bytes to `os` (a copy into the page cache
    /// and the content digest, serial by nature), the next wave is compressed by the other
    /// threads, instead of every thread waiting for the append. With one thread the waves simply
    /// alternate. The bytes are the same either way.
    static void writeLeafBuffers(const openvdb::FloatGrid& grid, std::ostream& os,
                                 const openvdb::io::StreamMetadata::Ptr& meta)
    {
        using namespace openvdb;
        using LeafT = FloatTree::LeafNodeType;
        std::vector<const LeafT*> leaves;
        leaves.reserve(grid.tree().leafCount());
        for (auto it = grid.tree().cbeginLeaf(); it; ++it) leaves.push_back(it.getLeaf()); // writeBuffers' order
        const std::uint32_t flags = io::getDataCompression(os);
        const void* bg = io::getGridBackgroundValuePtr(os);
        const bool half = grid.saveFloatAsHalf();
        // Leaves per task, tasks per wave: a wave is a few MiB (about 0.9 KiB a leaf of a level
        // set with blosc), enough tasks to keep every thread busy. The buffers are memory the
        // process touches for the first time, which costs more than the copy into them (a page
        // fault and the kernel's clearing of the page), so they are kept small and reused.
        constexpr std::size_t kChunk = 256;
        const std::size_t kWave = std::max<std::size_t>(16, 4 * std::size_t(tbb::this_task_arena::max_concurrency()));
        const std::size_t kWaveLeaves = kChunk * kWave;
        // Two sets of buffers (the wave being appended, the wave being compressed), each reused
        // from wave to wave.
        std::vector<ChunkBuf> out[2] = {std::vector<ChunkBuf>(kWave), std::vector<ChunkBuf>(kWave)};
        const auto chunksOf = [&](std::size_t w0) { return std::min(kWave, (leaves.size() - w0 + kChunk - 1) / kChunk); };
        const std::size_t valueBytes = half ? 2 : 4;
        const bool activeMask = (flags & io::COMPRESS_ACTIVE_MASK) != 0;
        const auto compress = [&](std::vector<ChunkBuf>& bufs, std::size_t w0) {
            tbb::parallel_for(std::size_t(0), chunksOf(w0), [&](std::size_t c) {
                const std::size_t b = w0 + c * kChunk, e = std::min(leaves.size(), b + kChunk);
                // Room for the chunk's records at once, so that the buffer is not grown by copying:
                // with the active-mask codec a leaf whose inactive values are ±background (a level
                // set's) writes its active values, two masks and a few headers; else its 512
                // values. (Only a reservation: a leaf that writes more grows the buffer.)
                std::size_t bound = 0;
                for (std::size_t i = b; i < e; ++i)
                    bound += (activeMask ? leaves[i]->onVoxelCount() : LeafT::SIZE) * valueBytes + 192;
                bufs[c].bytes.clear();
                bufs[c].bytes.reserve(bound);
                std::ostream ss(&bufs[c]);
                io::setDataCompression(ss, flags);
                io::setGridBackgroundValuePtr(ss, bg);
                io::StreamMetadata::Ptr m = meta;
                io::setStreamMetadataPtr(ss, m, /*transfer=*/false);
                for (std::size_t i = b; i < e; ++i) leaves[i]->writeBuffers(ss, half);
            });
        };
        const auto append = [&](const std::vector<ChunkBuf>& bufs, std::size_t w0) {
            for (std::size_t c = 0, n = chunksOf(w0); c < n; ++c)
                os.write(bufs[c].bytes.data(), std::streamsize(bufs[c].bytes.size()));
        };
        if (leaves.empty()) return;
        compress(out[0], 0);
        for (std::size_t w0 = 0, k = 0; w0 < leaves.size(); w0 += kWaveLeaves, k ^= 1) {
            const std::size_t next = w0 + kWaveLeaves;
            if (next >= leaves.size()) {
                append(out[k], w0);
                break;
            }
            tbb::task_group compressing;
            compressing.run([&, next, k] { compress(out[k ^ 1], next); });
            try {
                append(out[k], w0);
            } catch (...) {
                compressing.cancel();
                compressing.wait();
                throw;
            }
            compressing.wait();
        }
    }
};

openvdb::GridCPtrVec withOptions(const openvdb::GridCPtrVec& grids, const VdbWriteOptions& o)
{
    if (!o.half) return grids;
    openvdb::GridCPtrVec out;
    for (const auto& g : grids) {
        if (g && g->isType<openvdb::FloatGrid>() && !g->saveFloatAsHalf()) {
            openvdb::GridBase::Ptr c = openvdb::ConstPtrCast<openvdb::GridBase>(g->copyGrid()); // shallow
            c->setSaveFloatAsHalf(true);
            out.push_back(c);
        } else {
            out.push_back(g);
        }
    }
    return out;
}

} // namespace

void writeVdbStream(std::ostream& os, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta,
                    const VdbWriteOptions& options)
{
    initializeOpenVdb();
    try {
        ParallelArchive archive(codecFlags(options.codec));
        archive.mSeekable = options.seekable;
        archive.mStreamed = options.leaves;
        if (options.seekable) {
            // Positions relative to the file's start, and the UUID set from the finished bytes.
            const VdbBytes bytes = writeVdbBytes(grids, meta, options);
            os.write(bytes.data(), std::streamsize(bytes.size()));
            return;
        }
        archive.writeAll(os, withOptions(grids, options), meta);
    } catch (const openvdb::Exception& e) {
        throw IoError("<stream>", std::string("cannot write: ") + e.what());
    }
}

VdbBytes writeVdbBytes(const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta, const VdbWriteOptions& options)
{
    return detail::writeVdbBytesWith(grids, meta, options, {});
}

std::uint32_t detail::levelSetLeafCompression(VdbCodec codec)
{
    initializeOpenVdb();
    openvdb::FloatGrid grid;
    grid.setGridClass(openvdb::GRID_LEVEL_SET);
    return ParallelArchive(codecFlags(codec)).flagsFor(grid);
}

void detail::writeFloatLeafBuffers(const openvdb::FloatGrid& grid, std::ostream& os, const openvdb::io::StreamMetadata::Ptr& gridMeta)
{
    ParallelArchive::writeLeafBuffers(grid, os, gridMeta);
}

VdbBytes detail::writeVdbBytesWith(const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta, const VdbWriteOptions& options,
                                   const LeafBuffersHook& hook)
{
    initializeOpenVdb();
    try {
        ParallelArchive archive(codecFlags(options.codec));
        archive.mLeafHook = hook;
        archive.mStreamed = options.leaves;
        // Both layouts write into memory that can seek back: the seekable one patches its
        // descriptors' offsets, the other writes the UUID after digesting the bytes (writeAll).
        archive.mSeekable = options.seekable;
        MappedWriteBuf buf(std::size_t(expectedFileBytes(grids, options.codec, options.half) * 1.25));
        std::ostream os(&buf);
        os.exceptions(std::ios::badbit);
        archive.writeAll(os, withOptions(grids, options), meta);
        os.flush();
        if (options.seekable) {
            // The UUID from the finished bytes, written in place.
            const std::size_t h = detail::ArchiveGlue().header(true).size();
            if (buf.size() < h) throw IoError("<memory>", "cannot write: shorter than a VDB header");
            ContentDigest d;
            d.update(buf.data(), h - detail::kUuidChars);
            d.update(buf.data() + h, buf.size() - h);
            std::uint8_t b[16];
            d.digest(b);
            const std::string uuid = contentUuid(b);
            std::memcpy(buf.data() + h - detail::kUuidChars, uuid.data(), detail::kUuidChars);
        }
        return VdbBytes::take(buf);
    } catch (const openvdb::Exception& e) {
        throw IoError("<memory>", std::string("cannot write: ") + e.what());
    }
}

void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta,
              const VdbWriteOptions& options, const WriteHooks& hooks)
{
    initializeOpenVdb();
    writeAtomically(path, [&](const std::string& tmp) {
        // Through our own stream: io::File does not check the stream after writing, so a full disk
        // would go unnoticed.
        if (hooks.tempFile) hooks.tempFile(tmp);
        HookedFileBuf buf(hooks, expectedFileBytes(grids, options.codec, options.half));
        if (!buf.open(tmp))
            throw IoError(path, std::string("cannot open a temporary file for writing: ") + std::strerror(errno));
        std::ostream os(&buf);
        os.exceptions(std::ios::badbit);
        if (hooks.progress) hooks.progress(0.0);
        int err = 0;
        try {
            ParallelArchive archive(codecFlags(options.codec));
            archive.mSeekable = options.seekable;
            archive.mStreamed = options.leaves;
            archive.writeAll(os, withOptions(grids, options), meta);
            os.flush();
        } catch (const Interrupted&) {
            throw;
        } catch (const std::ios_base::failure&) {
            err = buf.error() ? buf.error() : errno;
            os.clear();
        } catch (const openvdb::Exception& e) {
            throw IoError(path, std::string("cannot write: ") + e.what());
        }
        if (!buf.close() && err == 0) err = buf.error();
        if (err != 0 || os.fail())
            throw IoError(path, std::string("cannot write (disk full?)") + (err ? std::string(": ") + std::strerror(err) : ""));
        if (options.seekable) detail::setContentUuid(tmp, detail::ArchiveGlue().header(true).size());
        if (hooks.progress) hooks.progress(1.0);
    });
}


openvdb::FloatGrid::Ptr makeFogVolume(const openvdb::FloatGrid& sdf, const std::string& name)
{
    openvdb::FloatGrid::Ptr fog = sdf.deepCopy();
    openvdb::tools::sdfToFogVolume(*fog);
    fog->setName(name);
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    return fog;
}

} // namespace lskit

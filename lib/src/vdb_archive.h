// SPDX-License-Identifier: Apache-2.0
// Private: the parts of OpenVDB's archive format that io::Archive keeps protected (the header,
// the per-grid compression word), and writing a file with a content UUID (content_uuid.h).
#pragma once

#include "lskit/vdb_bytes.h"
#include "lskit/vdb_io.h"

#include <openvdb/io/Archive.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <streambuf>
#include <string>
#include <vector>

namespace lskit::detail {

/// An append-only stream buffer over a byte vector (which keeps its capacity when cleared): the
/// bytes of leaf buffers serialized into memory (the parallel writer's chunks, leaf_stream.h).
struct ByteVectorBuf : std::streambuf {
    std::vector<char> bytes;

protected:
    std::streamsize xsputn(const char* s, std::streamsize n) override
    {
        bytes.insert(bytes.end(), s, s + n);
        return n;
    }
    int_type overflow(int_type c) override
    {
        if (!traits_type::eq_int_type(c, traits_type::eof())) bytes.push_back(traits_type::to_char_type(c));
        return traits_type::not_eof(c);
    }
};

/// io::Archive's protected header functions, opened up.
class ArchiveGlue : public openvdb::io::Archive {
public:
    /// The header OpenVDB writes (magic, file format and library versions, the grid-offsets flag,
    /// a random UUID as its last 36 bytes).
    std::string header(bool seekable) const;
    /// Reads a header (OpenVDB's readHeader: sets the stream's format version); false when the
    /// stream does not start with one (throws openvdb::IoError for a bad magic number).
    bool read(std::istream& is) { return readHeader(is), true; }
    bool hasGridOffsets() const { return inputHasGridOffsets(); }
    /// The per-grid compression word (sets the stream's compression for the grid's data).
    static void readCompression(std::istream& is) { readGridCompression(is); }
};

/// Bytes of the UUID at the end of the header.
constexpr std::size_t kUuidChars = 36;

/// Writes `header` (ArchiveGlue::header) then `body`, and writes over the header's random UUID
/// the content UUID of every other byte. `os` must be able to seek back (the body is written
/// through a digesting stream that copies `os`'s format state, OpenVDB's stream metadata included).
void writeWithContentUuid(std::ostream& os, const std::string& header, const std::function<void(std::ostream&)>& body);

/// Reads the .vdb file at `path` (written with `header` of `headerBytes` bytes) and writes its
/// content UUID over the UUID in its header: for files written with seeks (the seekable layout),
/// which cannot be digested while they are written. Throws IoError.
void setContentUuid(const std::string& path, std::size_t headerBytes);

/// What writeVdbBytesWith() calls for each float grid in place of writing its leaf buffers:
/// `grid` (a shallow copy carrying the write options: --half), `os` positioned where the buffers
/// belong and in the state they are written in (OpenVDB's compression flags and background value
/// pointer, set by the archive), and the grid's stream metadata. Whatever it writes to `os` stands
/// in their place (the seekable layout's offsets count it).
using LeafBuffersHook = std::function<void(const openvdb::FloatGrid& grid, std::ostream& os,
                                           const openvdb::io::StreamMetadata::Ptr& gridMeta)>;

/// writeVdbBytes() with `hook` (when set) standing in for each float grid's leaf buffers: for a
/// writer that puts them somewhere else than after the grid's topology (the MPI build writes or
/// sends them after the pieces' topologies have been exchanged: vdb_merge.h writeSplitPiece).
/// The header UUID is the content UUID of the bytes written. Defined in vdb_io.cpp.
VdbBytes writeVdbBytesWith(const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& fileMetadata,
                           const VdbWriteOptions& options, const LeafBuffersHook& hook);

/// The bytes writeVdb() writes for `grid`'s leaf buffers, written to `os`, whose OpenVDB state
/// (compression flags, background value pointer) must be the one a LeafBuffersHook found;
/// `gridMeta` is the one it was given. Defined in vdb_io.cpp (the archive's parallel leaf writer).
void writeFloatLeafBuffers(const openvdb::FloatGrid& grid, std::ostream& os, const openvdb::io::StreamMetadata::Ptr& gridMeta);

/// readVdb(path), with the size up to which a file is read into memory in one read() and decoded
/// from there; a larger one is decoded through io::File (readVdb(path) uses 256 MiB). Both ways
/// give the same grids and the same errors; tests read small files both ways through this.
VdbContents readVdb(const std::string& path, std::uint64_t inMemoryMaxBytes);
/// The compression flags the archive writes a level set's leaf buffers with for `codec` (OpenVDB
/// never zips level sets: io::Archive::setGridCompression). Defined in vdb_io.cpp.
std::uint32_t levelSetLeafCompression(VdbCodec codec);

} // namespace lskit::detail

// SPDX-License-Identifier: Apache-2.0
#include "lskit/vdb_validate.h"

#include "lskit/error.h"
#include "lskit/openvdb_init.h"

#include <openvdb/Grid.h>
#include <openvdb/Metadata.h>
#include <openvdb/io/DelayedLoadMetadata.h>
#include <openvdb/version.h>

#include <cerrno>
#include <cstring>
#include <algorithm>
#include <fstream>
#include <istream>
#include <limits>

#include <sys/stat.h>

namespace lskit {

namespace {

// Layout facts of the VDB format as OpenVDB 10 reads it (io::Archive::readHeader, io::File::open,
// GridDescriptor::read, MetaMap::readMeta, Metadata::read; see docs/fuzzing.md).
/// Older formats (before OpenVDB 1.0) stored the header, the transforms and the root node
/// differently; OpenVDB 13 no longer reads them either.
constexpr std::uint32_t kOldestVersion = openvdb::OPENVDB_FILE_VERSION_FLOAT_FRUSTUM_BBOX; // 221
constexpr std::uint32_t kVersionGridCompression = openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION; // 222
constexpr std::size_t kAsciiUuidBytes = 36;              // 8-4-4-4-12 hexadecimal digits
constexpr std::size_t kBloscHeaderBytes = 16;
constexpr std::uint64_t kBloscPadBytes = 128; // openvdb::compression::BLOSC_PAD_BYTES
/// The smallest metadata item: three empty length fields (name, type, value size).
constexpr std::uint64_t kMinMetadataItemBytes = 12;

/// A name from the file, made printable and short enough for a message.
std::string printable(const std::string& s)
{
    std::string out;
    for (const char c : s.substr(0, 64)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
    if (s.size() > 64) out += "...";
    return out;
}

/// Reads little fields from the file at tracked offsets, never past `limit` (the end of the file
/// or of the region being checked); every failure names the byte offset of the offending field.
class Reader {
public:
    Reader(std::istream& in, std::uint64_t size, const std::string& path)
        : mIn(in), mSize(size), mLimit(size), mPath(path), mRegion("the file")
    {
    }

    std::uint64_t pos() const { return mPos; }
    std::uint64_t size() const { return mSize; }
    std::uint64_t remaining() const { return mPos < mLimit ? mLimit - mPos : 0; }

    /// Continues at `pos`, reading no further than `limit`, which `region` describes in messages.
    void moveTo(std::uint64_t pos, std::uint64_t limit, std::string region)
    {
        mPos = pos;
        mLimit = limit;
        mRegion = std::move(region);
    }

    /// Continues at `pos` in the same region.
    void seek(std::uint64_t pos) { mPos = pos; }

    [[noreturn]] void fail(std::uint64_t at, const std::string& what) const
    {
        throw BadFileError(mPath, "truncated or corrupt VDB file: at byte " + std::to_string(at) + ": " + what);
    }

    /// Fails unless `n` more bytes are available for `what` (starting at `at`, for the message).
    void need(std::uint64_t at, std::uint64_t n, const std::string& what) const
    {
        if (n > remaining()) fail(at, what + " needs " + std::to_string(n) + " bytes, " + onlyRemain());
    }

    /// "but only N bytes remain in <region>", for messages.
    std::string onlyRemain() const
    {
        return "but only " + std::to_string(remaining()) + " bytes remain in " + mRegion;
    }

    void bytes(void* out, std::size_t n, const std::string& what)
    {
        need(mPos, n, what);
        mIn.clear();
        mIn.seekg(std::streamoff(mPos));
        mIn.read(static_cast<char*>(out), std::streamsize(n));
        if (std::size_t(mIn.gcount()) != n) fail(mPos, "cannot read " + what + " (the file is shorter than it was)");
        mPos += n;
    }

    template <typename T>
    T get(const std::string& what)
    {
        T v{};
        bytes(&v, sizeof(T), what);
        return v;
    }

    void skip(std::uint64_t n, const std::string& what)
    {
        need(mPos, n, what);
        mPos += n;
    }

    /// A length-prefixed string (uint32 length, then the bytes), as openvdb::readString reads it.
    /// Only the first `keep` bytes are returned; the rest are skipped.
    std::string string(const std::string& what, std::size_t keep = 4096)
    {
        const std::uint64_t at = mPos;
        const std::uint32_t len = get<std::uint32_t>("the length of " + what);
        if (len > remaining())
            fail(at, what + " is " + std::to_string(len) + " bytes long, " + onlyRemain());
        std::string s(std::min<std::size_t>(len, keep), '\0');
        if (!s.empty()) bytes(&s[0], s.size(), what);
        mPos = at + 4 + len;
        return s;
    }

private:
    std::istream& mIn;
    std::uint64_t mSize, mLimit, mPos = 0;
    const std::string& mPath;
    std::string mRegion;
};

std::uint32_t le32(const unsigned char* p)
{
    return std::uint32_t(p[0]) | std::uint32_t(p[1]) << 8 | std::uint32_t(p[2]) << 16 | std::uint32_t(p[3]) << 24;
}

/// A blosc-compressed block of `bytes` bytes that must decompress to `expected` bytes: OpenVDB
/// reads the block's 16-byte header to size its buffer and lets blosc read `cbytes` from it.
void checkBloscBlock(Reader& r, std::uint32_t bytes, std::uint64_t expected, const std::string& what)
{
    const std::uint64_t at = r.pos();
    r.need(at, bytes, what);
    if (bytes < kBloscHeaderBytes)
        r.fail(at, what + " is " + std::to_string(bytes) + " bytes, shorter than a blosc header ("
                       + std::to_string(kBloscHeaderBytes) + " bytes)");
    unsigned char header[kBloscHeaderBytes];
    r.bytes(header, sizeof header, what);
    const std::uint32_t nbytes = le32(header + 4), cbytes = le32(header + 12);
    // OpenVDB pads arrays shorter than compression::BLOSC_PAD_BYTES with zeros before compressing.
    const std::uint64_t padded = std::max<std::uint64_t>(expected, kBloscPadBytes);
    if (nbytes != expected && nbytes != padded)
        r.fail(at, what + " decompresses to " + std::to_string(nbytes) + " bytes; " + std::to_string(expected)
                       + (padded != expected ? " (or " + std::to_string(padded) + " padded)" : std::string())
                       + " are expected");
    if (cbytes > bytes)
        r.fail(at, what + " claims " + std::to_string(cbytes) + " compressed bytes in a block of "
                       + std::to_string(bytes));
    r.skip(bytes - kBloscHeaderBytes, what);
}

/// The value of an io::DelayedLoadMetadata item (`numBytes` bytes at the reader's position): a
/// leaf count, a per-leaf mask and optionally per-leaf compressed sizes, each raw or blosc-packed.
/// OpenVDB allocates from the counts and header fields before reading, so they are bounded here;
/// the parts must also fit in `numBytes` (OpenVDB would read past it otherwise).
void checkDelayedLoadValue(Reader& r, std::uint32_t numBytes, const std::string& item)
{
    if (numBytes == 0) return; // nothing is read
    const std::uint64_t start = r.pos();
    const std::uint64_t fileSize = r.size();
    const std::uint64_t countAt = r.pos();
    const std::uint32_t count = r.get<std::uint32_t>(item + ": the leaf count");
    // Every leaf stores at least one byte of topology, so a file holds fewer leaves than bytes.
    if (count > fileSize)
        r.fail(countAt, item + ": a leaf count of " + std::to_string(count) + " in a file of "
                            + std::to_string(fileSize) + " bytes");
    const std::uint32_t maskBytes = r.get<std::uint32_t>(item + ": the size of the mask block");
    if (maskBytes > 0)
        checkBloscBlock(r, maskBytes, count * std::uint64_t(sizeof(openvdb::io::DelayedLoadMetadata::MaskType)),
                        item + ": the compressed mask block");
    else
        r.skip(count * std::uint64_t(sizeof(openvdb::io::DelayedLoadMetadata::MaskType)), item + ": the mask");
    const std::uint32_t sizesBytes = r.get<std::uint32_t>(item + ": the size of the compressed-sizes block");
    if (sizesBytes != std::numeric_limits<std::uint32_t>::max()) {
        const std::uint64_t raw = count * std::uint64_t(sizeof(openvdb::io::DelayedLoadMetadata::CompressedSizeType));
        if (sizesBytes > 0)
            checkBloscBlock(r, sizesBytes, raw, item + ": the compressed block of leaf sizes");
        else
            r.skip(raw, item + ": the leaf sizes");
    }
    if (r.pos() - start > numBytes)
        r.fail(start - 4, item + ": the value declares " + std::to_string(numBytes) + " bytes but its parts take "
                              + std::to_string(r.pos() - start));
}

/// A MetaMap as MetaMap::readMeta reads it: a uint32 count, then per item a name, a type name
/// and the value (uint32 size + bytes; typed values are read with their own fixed size).
void checkMetaMap(Reader& r, const std::string& owner)
{
    const std::uint64_t countAt = r.pos();
    const std::uint32_t count = r.get<std::uint32_t>("the item count of " + owner);
    if (count * kMinMetadataItemBytes > r.remaining())
        r.fail(countAt, owner + " claims " + std::to_string(count) + " items, which need at least "
                            + std::to_string(count * kMinMetadataItemBytes) + " bytes, " + r.onlyRemain());
    for (std::uint32_t i = 0; i < count; ++i) {
        std::string item = "item " + std::to_string(i + 1) + " of " + owner;
        const std::string name = r.string("the name of " + item);
        item = "item \"" + printable(name) + "\" of " + owner;
        const std::string type = r.string("the type name of " + item, 256);
        item += " (type \"" + printable(type) + "\")";
        const std::uint64_t sizeAt = r.pos();
        const std::uint32_t n = r.get<std::uint32_t>("the value size of " + item);
        if (n > r.remaining())
            r.fail(sizeAt, item + " declares a value of " + std::to_string(n) + " bytes, " + r.onlyRemain());
        const std::uint64_t valueAt = r.pos();
        if (type == openvdb::io::DelayedLoadMetadata::staticTypeName()
            && openvdb::Metadata::isRegisteredType(type)) {
            checkDelayedLoadValue(r, n, item);
        } else if (type != openvdb::StringMetadata::staticTypeName() && openvdb::Metadata::isRegisteredType(type)) {
            // TypedMetadata<T>::readValue reads sizeof(T) bytes whatever the size field says.
            const std::uint32_t fixed = openvdb::Metadata::createMetadata(type)->size();
            if (fixed != 0 && n != fixed)
                r.fail(sizeAt, item + " declares a value of " + std::to_string(n) + " bytes; a " + printable(type)
                                   + " value has " + std::to_string(fixed));
        }
        // Strings and unregistered types are read as `n` raw bytes.
        r.seek(valueAt + n);
    }
}

/// The bytes a map of type `type` reads after its type name (math/Maps.h, `read`), or 0 for a
/// type this check does not know (OpenVDB then throws, or the check stops following the grid).
std::uint64_t mapBodyBytes(const std::string& type)
{
    constexpr std::uint64_t vec3d = 3 * sizeof(double), mat4d = 16 * sizeof(double);
    if (type == "AffineMap" || type == "UnitaryMap") return mat4d;
    if (type == "ScaleMap" || type == "UniformScaleMap") return 5 * vec3d;
    if (type == "ScaleTranslateMap" || type == "UniformScaleTranslateMap") return 6 * vec3d;
    if (type == "TranslationMap") return vec3d;
    return 0;
}

/// The size of one value of the grid type `gridType` (e.g. "Tree_float_5_4_3"), as the root node
/// reads its background and tiles; 0 when it cannot be told (an unregistered or exotic type).
std::uint64_t valueBytes(std::string gridType)
{
    const std::string half = "_HalfFloat"; // io::HALF_FLOAT_TYPENAME_SUFFIX: tiles stay full size
    if (gridType.size() > half.size() && gridType.compare(gridType.size() - half.size(), half.size(), half) == 0)
        gridType.resize(gridType.size() - half.size());
    if (!openvdb::GridBase::isRegistered(gridType)) return 0;
    const std::string valueType = openvdb::GridBase::createGrid(gridType)->valueType();
    if (valueType == openvdb::StringMetadata::staticTypeName() || !openvdb::Metadata::isRegisteredType(valueType))
        return 0;
    return openvdb::Metadata::createMetadata(valueType)->size();
}

/// The bytes of the two masks of a root child, from the first node size in the grid type name
/// ("Tree_float_5_4_3": 2 x 32^3 bits); 0 when the name does not say.
std::uint64_t rootChildMaskBytes(const std::string& gridType)
{
    const std::size_t first = gridType.find('_', std::string("Tree_").size());
    if (gridType.rfind("Tree_", 0) != 0 || first == std::string::npos || first + 1 >= gridType.size()) return 0;
    const char c = gridType[first + 1];
    if (c < '1' || c > '9' || (first + 2 < gridType.size() && gridType[first + 2] != '_')) return 0;
    const unsigned log2Dim = unsigned(c - '0');
    return 2 * ((std::uint64_t(1) << (3 * log2Dim)) / 8);
}

/// What io::Archive::readGrid reads before the tree (the compression flags, the grid's
/// metadata, its transform), then the start of the tree: the buffer count and the root node's
/// background and tile and child counts, which OpenVDB loops over (and allocates a node per
/// child) without checking the stream. Each tile takes an origin, a value and an active flag;
/// each child at least an origin and its two node masks.
void checkGrid(Reader& r, std::uint32_t version, const std::string& label, const std::string& gridType,
               bool isInstance)
{
    if (version >= kVersionGridCompression) r.skip(4, "the compression flags of " + label);
    checkMetaMap(r, "the metadata of " + label);
    std::string map = r.string("the transform type name of " + label, 256);
    while (map == "NonlinearFrustumMap") { // a bounding box, taper and depth, then a second map
        r.skip(6 * sizeof(double) + 2 * sizeof(double), "the frustum of " + label);
        map = r.string("the frustum's second map type name of " + label, 256);
    }
    const std::uint64_t mapBytes = mapBodyBytes(map);
    if (mapBytes == 0) return; // OpenVDB refuses an unregistered map; anything else is not followed
    r.skip(mapBytes, "the transform (" + printable(map) + ") of " + label);
    if (isInstance) return; // an instance has no tree of its own
    const std::uint64_t valueSize = valueBytes(gridType);
    if (valueSize == 0) return;
    r.skip(4, "the buffer count of " + label);
    r.skip(valueSize, "the background value of " + label);
    const std::uint64_t countsAt = r.pos();
    const std::uint64_t tiles = r.get<std::uint32_t>("the root tile count of " + label);
    const std::uint64_t children = r.get<std::uint32_t>("the root child count of " + label);
    const std::uint64_t atLeast =
        tiles * (12 + valueSize + 1) + children * (12 + rootChildMaskBytes(gridType));
    if (atLeast > r.remaining())
        r.fail(countsAt, "the root node of " + label + " claims " + std::to_string(tiles) + " tiles and "
                             + std::to_string(children) + " child nodes, which need at least " + std::to_string(atLeast)
                             + " bytes, " + r.onlyRemain());
}

} // namespace

void validateVdbLayout(std::istream& in, std::uint64_t size, const std::string& path)
{
    initializeOpenVdb(); // the metadata type registry
    Reader r(in, size, path);

    // Header (io::Archive::readHeader).
    if (size < 8) throw BadFileError(path, "not a VDB file");
    if (r.get<std::int64_t>("the magic number") != std::int64_t(openvdb::OPENVDB_MAGIC))
        throw BadFileError(path, "not a VDB file");
    const std::uint32_t version = r.get<std::uint32_t>("the file format version");
    if (version < kOldestVersion)
        r.fail(8, "file format version " + std::to_string(version) + " is older than " + std::to_string(kOldestVersion)
                      + ", the oldest lskit reads (OpenVDB 1.0, 2012; OpenVDB itself dropped them in version 13)");
    if (version > openvdb::OPENVDB_FILE_VERSION)
        r.fail(8, "file format version " + std::to_string(version) + " is newer than this OpenVDB reads (up to "
                      + std::to_string(openvdb::OPENVDB_FILE_VERSION) + ")");
    const std::uint32_t v = version;
    r.skip(8, "the library version");
    const bool hasGridOffsets = r.get<char>("the grid offsets flag") != 0;
    if (v < kVersionGridCompression) r.skip(1, "the compression flag");
    {
        // Read by boost's uuid extractor, which skips white space and stops at a bad digit: only
        // the canonical form keeps OpenVDB's reading position where this check expects it.
        const std::uint64_t at = r.pos();
        char uuid[kAsciiUuidBytes];
        r.bytes(uuid, sizeof uuid, "the file's UUID");
        for (std::size_t i = 0; i < kAsciiUuidBytes; ++i) {
            const bool hyphen = i == 8 || i == 13 || i == 18 || i == 23;
            const char c = uuid[i];
            const bool hex = (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
            if (hyphen ? c != '-' : !hex)
                r.fail(at + i, "the file's UUID is not 36 hexadecimal digits and hyphens (8-4-4-4-12)");
        }
    }

    // File metadata, then the grid descriptors (io::File::open).
    checkMetaMap(r, "the file metadata");
    const std::uint64_t countAt = r.pos();
    const std::int32_t gridCount = r.get<std::int32_t>("the grid count");
    // A descriptor has at least its empty name and type (and instance parent) and three offsets.
    const std::uint64_t minDescriptor = 12 + 24;
    if (gridCount < 0) r.fail(countAt, "a negative grid count (" + std::to_string(gridCount) + ")");
    if (std::uint64_t(gridCount) * minDescriptor > r.remaining())
        r.fail(countAt, "the file claims " + std::to_string(gridCount) + " grids, whose descriptors need at least "
                            + std::to_string(std::uint64_t(gridCount) * minDescriptor) + " bytes, " + r.onlyRemain());
    for (std::int32_t i = 0; i < gridCount; ++i) {
        std::string label = "grid " + std::to_string(i + 1);
        const std::string name = r.string("the name of " + label);
        label = "grid \"" + printable(name) + "\"";
        const std::string gridType = r.string("the type name of " + label, 256);
        const bool isInstance = !r.string("the instance parent name of " + label).empty();
        const std::uint64_t offsetsAt = r.pos();
        const std::int64_t gridPos = r.get<std::int64_t>("the start offset of " + label);
        const std::int64_t blockPos = r.get<std::int64_t>("the data offset of " + label);
        const std::int64_t endPos = r.get<std::int64_t>("the end offset of " + label);
        if (!hasGridOffsets) {
            // A stream (io::Stream, which lskit writes): the grid follows its descriptor, and the
            // next descriptor follows the grid's tree, which is not decoded here. So only the
            // first grid is checked; OpenVDB reads the others.
            checkGrid(r, v, label, gridType, isInstance);
            break;
        }
        const std::uint64_t descriptorEnd = r.pos();
        const auto offset = [](std::int64_t p) { return std::to_string(p); };
        if (gridPos < std::int64_t(descriptorEnd) || std::uint64_t(gridPos) > size)
            r.fail(offsetsAt, label + " starts at byte " + offset(gridPos) + ", outside bytes "
                                  + std::to_string(descriptorEnd) + "-" + std::to_string(size)
                                  + " (after its descriptor, within the file)");
        if (endPos < gridPos || std::uint64_t(endPos) > size)
            r.fail(offsetsAt + 16, label + " ends at byte " + offset(endPos) + ", outside bytes " + offset(gridPos)
                                       + "-" + std::to_string(size) + " (after its start, within the file)");
        // An instance (a grid sharing another's tree) has no data block: its data offset is 0.
        if (blockPos != 0 && (blockPos < gridPos || blockPos > endPos))
            r.fail(offsetsAt + 8, label + " has its data at byte " + offset(blockPos) + ", outside the grid (bytes "
                                      + offset(gridPos) + "-" + offset(endPos) + ")");
        const std::uint64_t headerLimit = std::uint64_t(blockPos != 0 ? blockPos : endPos);
        r.moveTo(std::uint64_t(gridPos), headerLimit,
                 label + " (bytes " + offset(gridPos) + "-" + std::to_string(headerLimit) + " before its data)");
        checkGrid(r, v, label, gridType, isInstance);
        r.moveTo(std::uint64_t(endPos), size, "the file"); // the next descriptor (GridDescriptor::seekToEnd)
    }
}

void validateVdbLayout(const std::string& path)
{
    struct stat st {};
    std::ifstream in(path, std::ios::binary);
    if (!in || ::stat(path.c_str(), &st) != 0)
        throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
    validateVdbLayout(in, std::uint64_t(st.st_size), path);
}

} // namespace lskit

#include "lskit/vdb_io.h"

#include "lskit/error.h"
#include "lskit/vdb_validate.h"

#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>

#include <fstream>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <mutex>
#include <sys/stat.h>
#include <unistd.h>

namespace lskit {

void initializeOpenVdb()
{
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

namespace {

std::string directoryOf(const std::string& path)
{
    const auto slash = path.find_last_of('/');
    if (slash == std::string::npos) return ".";
    return slash == 0 ? "/" : path.substr(0, slash);
}

} // namespace

void writeAtomically(const std::string& requested, const std::function<void(const std::string&)>& writer)
{
    struct stat st {};
    // A symbolic link is followed: its target is replaced and the link stays (renaming over the
    // link itself would replace the link with a plain file).
    std::string path = requested;
    if (::lstat(requested.c_str(), &st) == 0 && S_ISLNK(st.st_mode)) {
        char* real = ::realpath(requested.c_str(), nullptr);
        if (!real) throw IoError(requested, std::string("is a symbolic link that cannot be followed: ") + std::strerror(errno));
        path = real;
        std::free(real);
    }
    if (::stat(path.c_str(), &st) == 0) {
        if (S_ISDIR(st.st_mode)) throw IoError(requested, "is a directory");
        // Renaming over a device, FIFO or socket would replace the node itself (-o /dev/null
        // would delete /dev/null): refuse.
        if (!S_ISREG(st.st_mode))
            throw IoError(requested, "exists and is not a regular file (a device, FIFO or socket); "
                                     "lskit writes files atomically by renaming and will not replace it");
    }
    const std::string dir = directoryOf(path);
    if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
        throw IoError(requested, "the directory '" + dir + "' does not exist");

    const auto slash = path.find_last_of('/');
    const std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
    std::string tmpl = (dir == "." && slash == std::string::npos ? std::string() : dir + "/") + "." + base + ".tmp-XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    const int fd = ::mkstemp(buf.data());
    if (fd < 0) throw IoError(requested, std::string("cannot create a file in '") + dir + "': " + std::strerror(errno));
    ::close(fd);
    const std::string tmp(buf.data());
    try {
        writer(tmp);
        const int rfd = ::open(tmp.c_str(), O_RDONLY);
        if (rfd >= 0) {
            const int rc = ::fsync(rfd);
            const int err = errno;
            ::close(rfd);
            if (rc != 0) throw IoError(requested, std::string("cannot flush to disk: ") + std::strerror(err));
        }
        // Keep the permissions a newly created file would get (mkstemp uses 0600).
        const mode_t mask = ::umask(0);
        ::umask(mask);
        ::chmod(tmp.c_str(), 0666 & ~mask);
        if (::rename(tmp.c_str(), path.c_str()) != 0)
            throw IoError(requested, std::string("cannot rename the temporary file into place: ") + std::strerror(errno));
    } catch (...) {
        ::unlink(tmp.c_str());
        throw;
    }
}

VdbContents readVdb(const std::string& path)
{
    initializeOpenVdb();
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
        throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw InputFileError(path, "is a directory, not a .vdb file");
    if (::access(path.c_str(), R_OK) != 0)
        throw InputFileError(path, std::string("cannot read: ") + std::strerror(errno));
    // OpenVDB trusts the file's length fields (a corrupted one makes it allocate gigabytes before
    // it fails): check them against the file size first. Throws BadFileError with the offset.
    validateVdbLayout(path);
    VdbContents out;
    try {
        openvdb::io::File file(path);
        file.setCopyMaxBytes(0);
        file.open(false); // no delayed loading: read everything now and fail here if corrupt
        out.metadata = file.getMetadata();
        out.grids = *file.getGrids();
        file.close();
    } catch (const openvdb::Exception& e) {
        std::string what = e.what();
        if (what.find("not a VDB file") != std::string::npos || what.find("magic number") != std::string::npos)
            throw BadFileError(path, "not a VDB file");
        throw BadFileError(path, "cannot read the VDB file (truncated or corrupt?): " + what);
    } catch (const std::exception& e) {
        throw BadFileError(path, std::string("cannot read the VDB file (truncated or corrupt?): ") + e.what());
    }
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
class HookedFileBuf : public std::filebuf {
public:
    HookedFileBuf(const WriteHooks& hooks, double expectedBytes) : mHooks(hooks), mExpected(expectedBytes) {}
    std::uint64_t written() const { return mWritten; }

protected:
    std::streamsize xsputn(const char* s, std::streamsize n) override
    {
        check(n);
        return std::filebuf::xsputn(s, n);
    }
    int_type overflow(int_type c) override
    {
        if (!traits_type::eq_int_type(c, traits_type::eof())) check(1);
        return std::filebuf::overflow(c);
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

/// About the bytes the writer will produce: per leaf, the value mask and the active values
/// compressed (measured: about 4.5 bytes a voxel for narrow bands with blosc).
double expectedFileBytes(const openvdb::GridCPtrVec& grids)
{
    double b = 1024;
    for (const auto& g : grids) b += 4.5 * double(g->activeVoxelCount()) + 1024;
    return b;
}

} // namespace

void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta,
              const WriteHooks& hooks)
{
    initializeOpenVdb();
    writeAtomically(path, [&](const std::string& tmp) {
        // Through our own stream: io::File does not check the stream after writing, so a full disk
        // would go unnoticed. The bytes are those io::File writes.
        if (hooks.tempFile) hooks.tempFile(tmp);
        HookedFileBuf buf(hooks, expectedFileBytes(grids));
        if (!buf.open(tmp, std::ios::out | std::ios::binary | std::ios::trunc))
            throw IoError(path, std::string("cannot open a temporary file for writing: ") + std::strerror(errno));
        std::ostream os(&buf);
        os.exceptions(std::ios::badbit);
        if (hooks.progress) hooks.progress(0.0);
        int err = 0;
        try {
            openvdb::io::Stream(os).write(grids, meta);
            os.flush();
        } catch (const Interrupted&) {
            throw;
        } catch (const std::ios_base::failure&) {
            err = errno;
            os.clear();
        } catch (const openvdb::Exception& e) {
            throw IoError(path, std::string("cannot write: ") + e.what());
        }
        if (!buf.close() || err != 0 || os.fail())
            throw IoError(path, std::string("cannot write (disk full?)") + (err ? std::string(": ") + std::strerror(err) : ""));
        if (hooks.progress) hooks.progress(1.0);
    });
}

} // namespace lskit

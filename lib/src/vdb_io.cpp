#include "lskit/vdb_io.h"

#include "lskit/error.h"

#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>

#include <fstream>

#include <cerrno>
#include <cstdio>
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

void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& writer)
{
    struct stat st {};
    if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) throw IoError(path, "is a directory");
    const std::string dir = directoryOf(path);
    if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
        throw IoError(path, "the directory '" + dir + "' does not exist");

    const auto slash = path.find_last_of('/');
    const std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
    std::string tmpl = (dir == "." && slash == std::string::npos ? std::string() : dir + "/") + "." + base + ".tmp-XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    const int fd = ::mkstemp(buf.data());
    if (fd < 0) throw IoError(path, std::string("cannot create a file in '") + dir + "': " + std::strerror(errno));
    ::close(fd);
    const std::string tmp(buf.data());
    try {
        writer(tmp);
        const int rfd = ::open(tmp.c_str(), O_RDONLY);
        if (rfd >= 0) {
            const int rc = ::fsync(rfd);
            const int err = errno;
            ::close(rfd);
            if (rc != 0) throw IoError(path, std::string("cannot flush to disk: ") + std::strerror(err));
        }
        // Keep the permissions a newly created file would get (mkstemp uses 0600).
        const mode_t mask = ::umask(0);
        ::umask(mask);
        ::chmod(tmp.c_str(), 0666 & ~mask);
        if (::rename(tmp.c_str(), path.c_str()) != 0)
            throw IoError(path, std::string("cannot rename the temporary file into place: ") + std::strerror(errno));
    } catch (...) {
        ::unlink(tmp.c_str());
        throw;
    }
}

VdbContents readVdb(const std::string& path)
{
    initializeOpenVdb();
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) throw IoError(path, std::string("cannot open: ") + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw IoError(path, "is a directory, not a .vdb file");
    if (::access(path.c_str(), R_OK) != 0) throw IoError(path, std::string("cannot read: ") + std::strerror(errno));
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

void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta)
{
    initializeOpenVdb();
    writeAtomically(path, [&](const std::string& tmp) {
        // Through our own stream: io::File does not check the stream after writing, so a full disk
        // would go unnoticed. The bytes are those io::File writes.
        std::ofstream os(tmp, std::ios::binary | std::ios::trunc);
        if (!os) throw IoError(path, std::string("cannot open a temporary file for writing: ") + std::strerror(errno));
        try {
            openvdb::io::Stream(os).write(grids, meta);
        } catch (const openvdb::Exception& e) {
            throw IoError(path, std::string("cannot write: ") + e.what());
        }
        os.flush();
        os.close();
        if (os.fail()) throw IoError(path, "cannot write (disk full?)");
    });
}

} // namespace lskit

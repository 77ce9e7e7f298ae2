// SPDX-License-Identifier: Apache-2.0
#include "lskit/atomic_file.h"

#include "lskit/error.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

namespace lskit {

std::string directoryOf(const std::string& path)
{
    const auto slash = path.find_last_of('/');
    if (slash == std::string::npos) return ".";
    return slash == 0 ? "/" : path.substr(0, slash);
}

std::string resolveOutputTarget(const std::string& requested)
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
    return path;
}

void writeAtomically(const std::string& requested, const std::function<void(const std::string&)>& writer)
{
    const std::string path = resolveOutputTarget(requested);
    const std::string dir = directoryOf(path);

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


void writeFileAtomically(const std::string& path, const std::string& contents)
{
    writeAtomically(path, [&](const std::string& tmp) {
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        if (!f) throw IoError(path, std::string("cannot open the temporary file: ") + std::strerror(errno));
        const std::size_t n = std::fwrite(contents.data(), 1, contents.size(), f);
        const int werr = errno;
        const bool flushed = std::fflush(f) == 0;
        const int ferr = errno;
        const bool closed = std::fclose(f) == 0;
        if (n != contents.size()) throw IoError(path, std::string("cannot write: ") + std::strerror(werr));
        if (!flushed || !closed) throw IoError(path, std::string("cannot write: ") + std::strerror(ferr));
    });
}

} // namespace lskit

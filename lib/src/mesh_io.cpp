// SPDX-License-Identifier: Apache-2.0
// Mesh files (lskit/mesh_io.h): the format chosen by extension, atomic writing, whole-file
// reading. The formats themselves are mesh_ply.cpp, mesh_obj.cpp and mesh_stl.cpp, each a reader
// and a writer behind mesh_detail::MeshFormatIo (mesh_format.h).
#include "lskit/mesh_io.h"

#include "lskit/atomic_file.h"
#include "lskit/error.h"

#include "mesh_format.h"

#include <array>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace lskit {

using mesh_detail::MeshFormatIo;

MeshFileError::MeshFileError(const std::string& path, std::size_t line, std::size_t offset, bool binary,
                             const std::string& detail)
    : BadFileError(path, detail), mDetail(detail), mLine(binary ? 0 : line), mOffset(offset), mBinary(binary)
{
    if (binary) mMessage = path + ": byte " + std::to_string(offset) + ": " + detail;
    else if (line > 0) mMessage = path + ":" + std::to_string(line) + ": " + detail;
    else mMessage = path + ": " + detail;
}

namespace {

/// Every supported format, in the order the error message lists them.
const std::array<const MeshFormatIo*, 3>& formats()
{
    static const std::array<const MeshFormatIo*, 3> all = {&mesh_detail::plyFormat(), &mesh_detail::objFormat(),
                                                           &mesh_detail::stlFormat()};
    return all;
}

const MeshFormatIo& formatIo(MeshFormat f)
{
    for (const MeshFormatIo* io : formats())
        if (io->format == f) return *io;
    throw std::logic_error("mesh_io: unknown MeshFormat");
}

std::string lower(std::string s)
{
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

} // namespace

MeshFormat meshFormatFromPath(const std::string& path)
{
    const auto slash = path.find_last_of('/');
    const auto dot = path.find_last_of('.');
    const std::string ext = dot == std::string::npos || (slash != std::string::npos && dot < slash) ? std::string()
                                                                                                     : lower(path.substr(dot));
    for (const MeshFormatIo* io : formats())
        if (ext == io->extension) return io->format;
    throw InputError(path + ": unknown mesh format " + (ext.empty() ? std::string("(no extension)") : "'" + ext + "'")
                     + "; use .ply, .obj or .stl");
}

const char* meshFormatName(MeshFormat f)
{
    for (const MeshFormatIo* io : formats())
        if (io->format == f) return io->name;
    return "?";
}

void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, const MeshWriteOptions& o)
{
    const MeshFormatIo& io = formatIo(format);
    mesh.validate();
    if (mesh.points.size() > 0x7fffffffu)
        throw InputError(path + ": " + std::to_string(mesh.points.size()) + " vertices exceed the 2^31 a mesh file can index");
    writeAtomically(path, [&](const std::string& tmp) {
        mesh_detail::Sink out(tmp, path);
        io.write(out, mesh, o);
        out.close();
    });
}

void writeMesh(const std::string& path, const Mesh& mesh, const MeshWriteOptions& o)
{
    writeMesh(path, meshFormatFromPath(path), mesh, o);
}

namespace {

/// The whole file. A file that cannot be opened or read is an InputFileError (error.h: the user
/// names another file; exit 2).
std::string slurp(const std::string& path)
{
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw InputFileError(path, "is a directory, not a mesh file");
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw InputFileError(path, std::string("cannot open: ") + std::strerror(errno));
    std::string data;
    data.resize(std::size_t(st.st_size));
    std::size_t got = 0;
    for (;;) {
        if (got == data.size()) data.resize(std::max<std::size_t>(4096, 2 * data.size()));
        const ssize_t r = ::read(fd, &data[got], data.size() - got);
        if (r < 0) {
            if (errno == EINTR) continue;
            const int err = errno;
            ::close(fd);
            throw InputFileError(path, std::string("cannot read: ") + std::strerror(err));
        }
        if (r == 0) break;
        got += std::size_t(r);
    }
    ::close(fd);
    data.resize(got);
    return data;
}

} // namespace

Mesh readMesh(const std::string& path, MeshFormat format)
{
    const MeshFormatIo& io = formatIo(format);
    return io.read(path, slurp(path));
}

Mesh readMesh(const std::string& path) { return readMesh(path, meshFormatFromPath(path)); }

} // namespace lskit

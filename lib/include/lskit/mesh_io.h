// SPDX-License-Identifier: Apache-2.0
// lskit/mesh_io.h — reading and writing meshes as PLY, OBJ and STL.
//
// Writing. The format comes from the file extension (.ply, .obj, .stl, any case). Every file is
// written through writeAtomically() (atomic_file.h): a temporary file beside the target, flushed to
// disk and renamed, so an existing file is untouched when writing fails (disk full, no
// permission). Buffers are formatted in parallel blocks and written in bulk; ASCII numbers use
// std::to_chars (shortest representation that reads back to the same float).
//   * PLY: binary little-endian by default, ASCII on request. Vertex properties, in this order:
//     float x, y, z; float nx, ny, nz (when the mesh has normals); one float property per
//     attribute, named as the attribute; uchar red, green, blue (when the mesh has colours).
//     Faces: `property list uchar int vertex_indices`, triangles then quads.
//   * OBJ: `v x y z` (with `r g b` in [0, 1] appended when the mesh has colours, the extension
//     MeshLab and Blender read), `vn` per vertex when the mesh has normals, faces `f a//a b//b c//c`
//     (1-based; `f a b c` without normals), triangles then quads. Attributes are not written (OBJ
//     has no place for them).
//   * STL: binary by default (80-byte header that does not begin with "solid", uint32 triangle
//     count, 50 bytes per triangle: facet normal, three vertices, uint16 0), ASCII on request.
//     Quads are split with splitQuad(); facet normals are the unit right-hand normals of the
//     triangles (outward for an outward-wound mesh). Colours and attributes are not written.
//
// Reading (readMesh). OBJ: `v`, `vn`, `f` (v, v/t, v//n, v/t/n; negative indices count back from
// the last vertex), other statements ignored; quads stay quads, larger polygons are split into a
// fan of triangles. PLY: ASCII, binary little- and big-endian; element `vertex` (x, y, z of any
// numeric type; nx, ny, nz; red, green, blue; every other scalar property becomes a float
// attribute), element `face` with a list property `vertex_indices` or `vertex_index`; other
// elements are skipped. STL: binary or ASCII (detected from the content and size), vertices
// welded where their coordinates are bit-identical (−0 and +0 are the same), no normals.
// A file that cannot be opened or read (missing, unreadable, a directory) is an InputFileError
// (error.h: an IoError that the CLI reports as bad input, exit 2); malformed content is a BadFileError whose message
// names the file and the line (text: `part.obj:12: ...`) or byte offset (binary:
// `part.stl: byte 684: ...`) and says what was expected.
#pragma once

#include "lskit/error.h"
#include "lskit/mesh.h"

#include <cstddef>
#include <string>

namespace lskit {

/// Malformed content of a mesh file, with its location: a 1-based line for text formats, a byte
/// offset for binary ones. what() is `path:LINE: detail`, `path: byte OFFSET: detail` or, for
/// problems of the file as a whole, `path: detail`.
class MeshFileError : public BadFileError {
public:
    MeshFileError(const std::string& path, std::size_t line, std::size_t byteOffset, bool binary,
                  const std::string& detail);
    const char* what() const noexcept override { return mMessage.c_str(); }
    std::size_t line() const noexcept { return mLine; }             ///< 0 when not a text location
    std::size_t byteOffset() const noexcept { return mOffset; }     ///< meaningful when isBinary()
    bool isBinary() const noexcept { return mBinary; }
    const std::string& detail() const noexcept { return mDetail; }

private:
    std::string mMessage, mDetail;
    std::size_t mLine = 0, mOffset = 0;
    bool mBinary = false;
};

enum class MeshFormat { Ply, Obj, Stl };

/// The format of a mesh file from its extension (case-insensitive). Throws InputError naming the
/// path and the supported extensions otherwise.
MeshFormat meshFormatFromPath(const std::string& path);
const char* meshFormatName(MeshFormat format); ///< "PLY", "OBJ", "STL"

struct MeshWriteOptions {
    /// PLY and STL: text instead of binary. OBJ is always text.
    bool ascii = false;
    /// Write the mesh's vertex normals (PLY, OBJ) when it has them.
    bool normals = true;
    /// A comment line for the header (PLY `comment`, OBJ `#`, STL header/solid name); one line.
    std::string comment = "created by lskit";
};

/// Writes `mesh` to `path` in the format of its extension (meshFormatFromPath). Throws InputError
/// for an unknown extension or an inconsistent mesh (Mesh::validate), attribute names that are not
/// single tokens (PLY), more than 2³¹ vertices; IoError when the file cannot be written.
void writeMesh(const std::string& path, const Mesh& mesh, const MeshWriteOptions& options = {});
/// Same with an explicit format (the extension is not checked).
void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, const MeshWriteOptions& options = {});

/// Reads a mesh file (format from the extension, see above). Throws InputFileError when the file
/// cannot be opened or read, BadFileError (file, line or byte offset, what was expected) for malformed content,
/// InputError for an unknown extension.
Mesh readMesh(const std::string& path);
/// Same with an explicit format.
Mesh readMesh(const std::string& path, MeshFormat format);

} // namespace lskit

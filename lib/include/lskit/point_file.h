// SPDX-License-Identifier: Apache-2.0
// lskit/point_file.h — point files: particle positions with optional per-point radii.
//
// Formats (chosen by the file's extension, case-insensitive):
// - PLY (`.ply`), ASCII or binary (little or big endian): the `vertex` element's `x`, `y`, `z`
//   properties (any numeric type) and an optional per-vertex radius named `radius` or `pscale`
//   (Houdini's attribute name); other elements and properties are skipped.
// - XYZ (`.xyz`, `.txt`) and CSV (`.csv`): one point a line, 3 columns (x y z) or 4 (x y z r),
//   separated by white space or commas; empty lines and lines starting with `#` are skipped, and
//   a CSV may start with one header line of names (x,y,z[,radius]).
// Coordinates are world units as stored (the scene node's transform applies on top). Every
// coordinate and radius must be finite; radii must be > 0 (checked here, with the location).
#pragma once

#include "lskit/error.h"

#include <glm/glm.hpp>

#include <cstddef>
#include <string>
#include <vector>

namespace lskit {

/// A malformed point file: what() is `path:LINE: detail` for text, `path: byte N: detail` for
/// the binary body of a PLY, `path: detail` when no place applies (an empty file).
class PointFileError : public BadFileError {
public:
    /// `line` (text, 1-based) or `byteOffset` (binary): the one that applies, the other 0.
    PointFileError(const std::string& path, std::size_t line, std::size_t byteOffset, bool binary,
                   const std::string& detail);
    const char* what() const noexcept override { return mMessage.c_str(); }
    std::size_t line() const noexcept { return mLine; }
    std::size_t byteOffset() const noexcept { return mOffset; }
    bool isBinary() const noexcept { return mBinary; }

private:
    std::string mMessage;
    std::size_t mLine = 0, mOffset = 0;
    bool mBinary = false;
};

struct PointSet {
    std::vector<glm::dvec3> positions;
    /// Per-point radii (same length as positions), or empty when the file has none.
    std::vector<double> radii;
};

/// Reads a point file. Throws InputFileError when it cannot be opened, BadFileError (whose
/// message names the path and the line, for text, or the byte offset, for binary PLY) when its
/// content is malformed: a PLY without x, y or z, a line without 3 or 4 numbers, a truncated
/// binary body, a non-finite coordinate, a radius ≤ 0 or not finite, no points at all.
PointSet readPointFile(const std::string& path);

} // namespace lskit

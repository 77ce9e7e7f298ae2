// SPDX-License-Identifier: Apache-2.0
// lskit/atomic_file.h — writing an output file atomically: a reader never sees a partial file.
//
// The content goes to a temporary file beside the target (same directory, so the final rename is
// atomic: `.NAME.tmp-XXXXXX`), is flushed to disk (fsync) and is then renamed over the target with
// the permissions a newly created file would get (0666 & ~umask). On any failure the temporary file
// is removed and an existing target is left untouched. A symbolic link is followed (its target is
// replaced, the link stays); a directory, device, FIFO or socket is refused. Every lskit output
// (.vdb, meshes, pictures, reports) is written this way. Needs nothing but POSIX.
#pragma once

#include <functional>
#include <string>

namespace lskit {

/// The directory a file named `path` is in, as the path spells it: "." when `path` has no '/',
/// "/" for a file at the root (a temporary file beside the target goes there).
std::string directoryOf(const std::string& path);

/// The file an output named `path` really replaces: a symbolic link's target (followed), else
/// `path`. Throws IoError naming `path` when the link cannot be followed, the file is a directory
/// or not a regular file (a device, FIFO or socket), or its directory does not exist. The checks
/// every atomic writer (writeAtomically, OutputSet) makes before it writes anything.
std::string resolveOutputTarget(const std::string& path);

/// Runs `writer(tempPath)` and renames the temporary file to `path` when it returns normally;
/// removes the temporary file when it throws (and rethrows). Throws IoError naming `path` when the
/// directory does not exist, the target is a directory or not a regular file, the temporary file
/// cannot be created, flushed or renamed.
void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& writer);

/// Writes `contents` to `path` atomically (as writeAtomically). Throws IoError as above, and when
/// the bytes cannot be written (disk full).
void writeFileAtomically(const std::string& path, const std::string& contents);

} // namespace lskit

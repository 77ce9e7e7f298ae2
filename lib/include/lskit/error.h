// SPDX-License-Identifier: Apache-2.0
// lskit/error.h — the exception types thrown by the lskit library.
//
// The library never prints and never exits: every failure is reported by throwing one of the
// types below. The command line turns them into messages and exit codes (bad input → 2, anything
// else → 1). All derive from lskit::Error, itself a std::runtime_error, so `catch (const
// lskit::Error&)` catches everything lskit throws on purpose.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace lskit {

/// Base of every exception lskit throws.
class Error : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// Input that is invalid for a reason the user can fix (a bad parameter, a bad file, a bad option).
/// The CLI maps it to exit code 2.
class InputError : public Error {
public:
    using Error::Error;
};

/// A geometric parameter is out of range: a negative radius, a non-symmetric or non-finite
/// quadric matrix, a singular transform. Thrown by shape constructors; the scene parser catches it
/// and rethrows it as a SceneError that names the offending node.
class InvalidShape : public InputError {
public:
    using InputError::InputError;
};

/// One error of a scene file: a syntax error (no pointer) or a semantic error at a JSON pointer,
/// with the 1-based line and column where the offending value (or its key) starts; line 0 when
/// the position is not known.
struct SceneIssue {
    bool semantic = true;
    std::string pointer; ///< RFC 6901; "" is the document root (or none, for syntax errors)
    std::size_t line = 0, column = 0;
    std::string detail;  ///< the message without the location prefix
};

/// A problem in a scene file. Carries the file name and either the line:column of a JSON syntax
/// error or the JSON pointer (RFC 6901) of the offending value, or both. what() is the full
/// message, e.g. `scene.json:5:7: /shape/children/1/radius: must be > 0, got -1`,
/// `scene.json: /shape: ...` (a pointer without a known position) or
/// `scene.json:3:14: syntax error: ...`. A scene with several errors gives one SceneError listing
/// them all (issues(), one line each in what()); its accessors describe the first.
class SceneError : public InputError {
public:
    /// A semantic error at JSON pointer `pointer` ("" is the document root), position unknown.
    SceneError(std::string file, std::string pointer, std::string detail);
    /// A syntax error at a 1-based line and column.
    SceneError(std::string file, std::size_t line, std::size_t column, std::string detail);
    /// Every error of a file (at least one), in file order; `total` ≥ issues.size() counts those
    /// left out beyond a cap (what() says how many).
    SceneError(std::string file, std::vector<SceneIssue> issues, std::size_t total);

    /// All the errors (one for the first two constructors).
    const std::vector<SceneIssue>& issues() const noexcept { return mIssues; }
    /// How many errors the file has, including any left out of issues().
    std::size_t total() const noexcept { return mTotal; }

    const std::string& file() const noexcept { return mFile; }
    /// JSON pointer of the offending value; empty for syntax errors and for the root.
    const std::string& pointer() const noexcept { return mPointer; }
    /// 1-based line and column of a syntax error, 0 when the error is semantic.
    std::size_t line() const noexcept { return mLine; }
    std::size_t column() const noexcept { return mColumn; }
    /// The message without the location prefix.
    const std::string& detail() const noexcept { return mDetail; }

private:
    std::string mFile, mPointer, mDetail;
    std::size_t mLine = 0, mColumn = 0;
    std::vector<SceneIssue> mIssues;
    std::size_t mTotal = 1;
};

/// A file that cannot be read or written (missing, unreadable, a directory, disk full).
/// `path()` names the file. Content problems are BadFileError.
class IoError : public Error {
public:
    IoError(std::string path, const std::string& detail);
    const std::string& path() const noexcept { return mPath; }

private:
    std::string mPath;
};

/// An input file that cannot be opened or read: missing, unreadable, a directory. Something the
/// user fixes by naming another file, so the CLI maps it to exit code 2 like other bad input;
/// other IoErrors (an output that cannot be written, a full disk) give 1. Still an IoError.
class InputFileError : public IoError {
public:
    using IoError::IoError;
};

/// A file that exists and was read but whose content is not what the operation needs (not a VDB,
/// no grid of that name, a fog volume given where a level set is needed). Exit code 2.
class BadFileError : public InputError {
public:
    BadFileError(std::string path, const std::string& detail);
    const std::string& path() const noexcept { return mPath; }

private:
    std::string mPath;
};

/// No font for the text of pictures and plots: fontconfig matched no font file that FreeType can
/// load. Something to install on the machine (Debian: fonts-dejavu-core), not bad input: exit 1.
class FontError : public Error {
public:
    using Error::Error;
};

/// The operation was interrupted (Ctrl-C, SIGTERM) through the interrupt hook.
class Interrupted : public Error {
public:
    Interrupted() : Error("interrupted") {}
};

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/vdb_validate.h — a cheap structural check of a .vdb file before OpenVDB reads it.
//
// OpenVDB's reader trusts the length fields in a file: a corrupted string or metadata length
// makes it allocate and copy gigabytes before it notices that the file is too short (a 10 KB
// file found by the fuzzer took 30 s and 5 GB). readVdb therefore walks the parts of the layout
// that can be checked without decoding a tree — the header, the file metadata, the grid
// descriptors with their offsets, and each grid's compression flags, metadata, transform and the
// root node's tile and child counts — and checks every count, length and offset against the file
// size. See docs/fuzzing.md for the rules and for what is left to OpenVDB.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>

namespace lskit {

/// Checks the structure of the .vdb file at `path` as described above. Returns normally when
/// nothing impossible was found (the file may still be corrupt further in: OpenVDB's reader
/// reports that). Throws BadFileError naming the file — "not a VDB file" for a wrong magic
/// number, otherwise "truncated or corrupt VDB file: at byte N: ..." with the offset of the
/// offending field — and InputFileError when the file cannot be opened.
void validateVdbLayout(const std::string& path);

/// The same check on `size` bytes readable from `in` (positioned at the start of the file);
/// `path` only names the file in messages.
void validateVdbLayout(std::istream& in, std::uint64_t size, const std::string& path);

} // namespace lskit

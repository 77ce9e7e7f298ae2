// SPDX-License-Identifier: Apache-2.0
// lskit/edit_distance.h — the Levenshtein distance behind every "did you mean" in lskit's messages
// (scene keys and types, level-set filter names, command-line words).
#pragma once

#include <cstddef>
#include <string>

namespace lskit {

/// The number of single-character insertions, deletions and substitutions that turn `a` into `b`
/// (bytes, not Unicode characters). O(|a|·|b|) time, O(|b|) memory.
std::size_t editDistance(const std::string& a, const std::string& b);

} // namespace lskit

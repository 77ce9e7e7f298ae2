// SPDX-License-Identifier: Apache-2.0
// The CLI's one parsing layer (issue 13, item 4): every option that takes a list or a vector is
// parsed here, once, into the typed value the library takes, and every verb registers such options
// through these helpers. Shared by all verbs (not one verb's file).
//
// The one rule of list options: items are separated by commas; blanks (spaces, tabs) around an
// item are ignored; an empty item, or an item with a blank inside ("1 2"), is an error. A bad item
// is a CLI::ValidationError naming the option and the item ("--camera: item 1 \"1 2\" is not a
// number ..."), which the CLI reports as `lskit: error: ...` with exit 2, before any work.
#pragma once

#include "lskit/colormap.h"
#include "lskit/operators.h"
#include "lskit/render.h"

#include <CLI/CLI.hpp>

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace lskit::cli {

/// The items of the list `text` given to `option`, by the rule above. Throws CLI::ValidationError.
std::vector<std::string> splitListOption(const std::string& option, const std::string& text);

/// A comma-separated list of finite numbers, with between minCount and maxCount items.
CLI::Option* addNumberList(CLI::App* sub, const std::string& name, std::vector<double>& out, std::size_t minCount,
                           std::size_t maxCount, const std::string& description);
/// A comma-separated list of words (duplicates dropped, order kept), each one of `allowed` when
/// that is not empty.
CLI::Option* addWordList(CLI::App* sub, const std::string& name, std::vector<std::string>& out,
                         const std::vector<std::string>& allowed, const std::string& description);
/// A list of derived-grid names (lskit::Operator), or "all".
CLI::Option* addOperatorList(CLI::App* sub, const std::string& name, std::vector<Operator>& out,
                             const std::string& description);
/// "eye_x,eye_y,eye_z,target_x,target_y,target_z[,fov_degrees]" → lskit::makeCamera.
CLI::Option* addCamera(CLI::App* sub, const std::string& name, std::optional<Camera>& out,
                       const std::string& description);
/// "WIDTHxHEIGHT" in pixels, each 1..16384 ("x" or "X"; blanks around each number ignored).
CLI::Option* addImageSize(CLI::App* sub, const std::string& name, std::array<int, 2>& out,
                          const std::string& description);
/// "LO,HI" with LO < HI, both finite.
CLI::Option* addRange(CLI::App* sub, const std::string& name, std::optional<std::array<double, 2>>& out,
                      const std::string& description);
/// One of hsv, viridis, coolwarm.
CLI::Option* addColormap(CLI::App* sub, const std::string& name, Colormap& out, const std::string& description);
/// One of iso, front, side, top.
CLI::Option* addView(CLI::App* sub, const std::string& name, View& out, const std::string& description);

/// Output types (issue 12, item 6): throws InputError (exit 2) when `path`, given to `option`,
/// does not end in one of `extensions` (".vdb", ...; compared case-insensitively), saying which
/// extensions the verb writes.
void requireExtension(const std::string& option, const std::string& path, const std::vector<std::string>& extensions);

/// The message for a command line with arguments CLI11 could not place (issue 12, item 7):
/// names the first unknown option of `verb` in `args` with a did-you-mean from the verb's option
/// names; "" when every argument is a known option or a value.
std::string unknownOptionMessage(const CLI::App& verb, const std::vector<std::string>& args);

} // namespace lskit::cli

// SPDX-License-Identifier: Apache-2.0
// The lskit command line: one file per verb, each registering a CLI11 subcommand.
// The CLI is a thin layer: parse options, call the library, report. Only this layer prints.
#pragma once

#include <CLI/CLI.hpp>

#include <atomic>
#include <exception>
#include <functional>
#include <memory>
#include <string>

#include <openvdb/openvdb.h>

namespace lskit {
struct VdbContents;
enum class Scheme;
}

namespace lskit::cli {

/// Options shared by every verb.
struct Common {
    int threads = 0;    ///< 0: all cores
    bool quiet = false;
};

/// A registered verb: the callback runs after parsing and returns the exit code.
using Action = std::function<int()>;

Action addBuild(CLI::App& app, Common& common);
Action addInfo(CLI::App& app, Common& common);
Action addAnalyze(CLI::App& app, Common& common);
Action addAccuracy(CLI::App& app, Common& common);
Action addMesh(CLI::App& app, Common& common);
Action addGlyphs(CLI::App& app, Common& common);
Action addRender(CLI::App& app, Common& common);
Action addFilter(CLI::App& app, Common& common);
Action addConvert(CLI::App& app, Common& common);
Action addMerge(CLI::App& app, Common& common);

/// The exit code and message of a failure (what main() prints): 2 bad input (InputError,
/// InputFileError), 130/143 interrupted (message "interrupted"), 1 anything else.
int failureExitCode(const std::exception_ptr& failure, std::string& message);

/// Set by SIGINT / SIGTERM; the library polls it through interruptRequested().
extern std::atomic<int> gSignal;
bool interruptRequested();
/// The temporary output file being written, if any ("" for none): when a signal's grace period
/// (1 s) runs out before the library has unwound — one OpenVDB step is not interruptible — the
/// CLI removes it and exits with 130/143 at once.
void setPendingTempFile(const std::string& path);
/// A staging file of an lskit::OutputSet (exists: created; false: gone), removed like the pending
/// temporary file when a signal's grace period runs out.
void trackStagingFile(const std::string& path, bool exists);

/// Keeps `p` alive until the process exits: a verb's finished grids, whose memory goes back to
/// the kernel with the rest of the process's at exit. Destroying them first costs a free per node
/// and the allocator handing the pages back (about 45 ms for a 200 MiB grid) for nothing. Only
/// for what a verb holds when it has succeeded or failed; the kept objects are never destroyed.
void keepUntilExit(std::shared_ptr<const void> p);

/// The grid `name` of a file as a FloatGrid (BadFileError listing the grids when there is none, or
/// naming its type when it is not float). An empty name picks the first float level set (or, when
/// there is none, the first grid). Defined in grids.cpp.
openvdb::FloatGrid::Ptr levelSetGrid(const VdbContents& c, const std::string& name, const std::string& path);
/// The float grid `name` (required) of a file; errors as levelSetGrid.
openvdb::FloatGrid::Ptr floatGrid(const VdbContents& c, const std::string& name, const std::string& path);

/// Human-readable byte count ("12.3 MiB"). Defined in format.cpp, with the two below.
std::string formatBytes(double bytes);
/// A duration rounded for people: "0.075 s" (ms below 0.1 s), "3.8 s" (2 significant digits), "42 s".
std::string formatSeconds(double seconds);
/// A number with at most 6 significant digits ("3", "2.5").
std::string formatNumber(double v);

/// Which malloc this executable runs on and how, for --version: "jemalloc 5.3.0-0-g… (thp: always;
/// arenas: each started on one 32 MiB mapping)" or "the system's malloc" (defined in allocator.cpp).
std::string allocatorDescription();
/// With jemalloc: gives each arena one large first mapping, so that what it allocates first is
/// backed by whole huge pages, not 4 KiB pages at the edges of small mappings (allocator.cpp).
/// Call first in main().
void primeArenas();
/// Returns the memory freed so far to the system (jemalloc keeps freed pages for reuse for a few
/// seconds, glibc at the top of its heaps): between the pieces of an out-of-core build, so that
/// the next piece's peak does not sit on the last one's leftovers. Defined in allocator.cpp.
void releaseFreedMemory();

} // namespace lskit::cli

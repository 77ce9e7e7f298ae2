// The lskit command line: one file per verb, each registering a CLI11 subcommand.
// The CLI is a thin layer: parse options, call the library, report. Only this layer prints.
#pragma once

#include <CLI/CLI.hpp>

#include <atomic>
#include <functional>
#include <string>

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
Action addRender(CLI::App& app, Common& common);

/// Set by SIGINT / SIGTERM; the library polls it through interruptRequested().
extern std::atomic<int> gSignal;
bool interruptRequested();

/// Human-readable byte count ("12.3 MiB").
std::string formatBytes(double bytes);

} // namespace lskit::cli

// SPDX-License-Identifier: Apache-2.0
// lskit — command line entry point: a try/catch around the verbs, mapping errors to exit codes
// (0 success, 2 bad input, usage or an input file that cannot be opened, 1 anything else, 130/143 interrupted by SIGINT/SIGTERM).
#include "cli.h"
#include "options.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/operators.h"

#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <csignal>
#include <functional>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#include <chrono>
#include <cstdlib>

#include <unistd.h>

namespace lskit::cli {

std::atomic<int> gSignal{0};
bool interruptRequested() { return gSignal.load(std::memory_order_relaxed) != 0; }

namespace {
std::mutex gTempMutex;
std::string gTempFile;
std::set<std::string> gStagingFiles;
} // namespace

void setPendingTempFile(const std::string& path)
{
    std::lock_guard<std::mutex> lock(gTempMutex);
    gTempFile = path;
}

void trackStagingFile(const std::string& path, bool exists)
{
    std::lock_guard<std::mutex> lock(gTempMutex);
    if (exists) gStagingFiles.insert(path);
    else gStagingFiles.erase(path);
}

void keepUntilExit(std::shared_ptr<const void> p)
{
    // Never destroyed (nor reported as a leak: reachable from this pointer until the end).
    static auto* kept = new std::vector<std::shared_ptr<const void>>;
    static std::mutex keptMutex;
    std::lock_guard<std::mutex> lock(keptMutex);
    kept->push_back(std::move(p));
}

int failureExitCode(const std::exception_ptr& failure, std::string& message)
{
    const auto interrupted = [&] {
        message = "interrupted";
        return gSignal.load() == SIGTERM ? 143 : 130;
    };
    try {
        std::rethrow_exception(failure);
    } catch (const lskit::Interrupted&) {
        return interrupted();
    } catch (const lskit::InputFileError& e) {
        // An input that cannot be opened (missing, unreadable, a directory) is bad input: 2.
        if (interruptRequested()) return interrupted();
        message = e.what();
        return 2;
    } catch (const lskit::InputError& e) {
        if (interruptRequested()) return interrupted();
        message = e.what();
        return 2;
    } catch (const std::bad_alloc&) {
        if (interruptRequested()) return interrupted();
        message = "out of memory (use a larger voxel_size, a smaller domain, or --max-memory to build out of core)";
        return 1;
    } catch (const std::exception& e) {
        if (interruptRequested()) return interrupted();
        message = e.what();
        return 1;
    } catch (...) {
        message = "unknown failure";
        return 1;
    }
}

} // namespace lskit::cli

namespace {

void onSignal(int sig) { lskit::cli::gSignal.store(sig); }

/// After a signal, gives the library one second to unwind by itself (it polls the flag in every
/// long step); past that — inside a step that cannot be interrupted, such as OpenVDB's size pass
/// before writing — removes the pending temporary file and exits at once.
void startWatchdog()
{
    std::thread([] {
        while (lskit::cli::gSignal.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
        std::this_thread::sleep_for(std::chrono::milliseconds(1000));
        const int sig = lskit::cli::gSignal.load();
        {
            std::lock_guard<std::mutex> lock(lskit::cli::gTempMutex);
            if (!lskit::cli::gTempFile.empty()) ::unlink(lskit::cli::gTempFile.c_str());
            for (const std::string& f : lskit::cli::gStagingFiles) ::unlink(f.c_str());
        }
        const char msg[] = "lskit: interrupted\n";
        (void)!::write(STDERR_FILENO, msg, sizeof msg - 1);
        std::_Exit(sig == SIGTERM ? 143 : 130);
    }).detach();
}

/// `lskit: error: ` before every line of a message (a scene file reports all its errors at once).
void printError(const std::string& what)
{
    std::size_t start = 0;
    for (;;) {
        const std::size_t nl = what.find('\n', start);
        std::cerr << "lskit: error: " << what.substr(start, nl == std::string::npos ? std::string::npos : nl - start)
                  << "\n";
        if (nl == std::string::npos) break;
        start = nl + 1;
    }
}

int interruptedExit()
{
    const int sig = lskit::cli::gSignal.load();
    std::cerr << "lskit: interrupted\n";
    return sig == SIGTERM ? 143 : 130;
}

} // namespace

int main(int argc, char** argv)
{
    using namespace lskit::cli;
    primeArenas();
    CLI::App app{"lskit — exact sparse narrow-band level sets from JSON scenes of implicit shapes, on OpenVDB"};
    app.require_subcommand(1);
    // (A callback: the allocator is asked only when --version is given, not at every start.)
    app.set_version_flag("--version", std::function<std::string()>([] {
        return std::string(lskit::versionString()) + "\nallocator: " + allocatorDescription();
    }));
    Common common;
    std::map<CLI::App*, Action> actions;
    auto add = [&](Action (*adder)(CLI::App&, Common&)) {
        const std::size_t before = app.get_subcommands({}).size();
        Action a = adder(app, common);
        auto subs = app.get_subcommands({});
        if (subs.size() > before) actions[subs.back()] = std::move(a);
    };
    add(addBuild);
    add(addInfo);
    add(addAnalyze);
    add(addAccuracy);
    add(addMesh);
    add(addGlyphs);
    add(addRender);
    add(addFilter);
    add(addConvert);
    add(addMerge);

    // An unknown verb gets a clear message (CLI11 alone says "A subcommand is required", and
    // `lskit typo --help` would print the top-level help and exit 0).
    if (argc > 1 && argv[1][0] != '-') {
        bool known = false;
        for (const CLI::App* sub : app.get_subcommands({})) known = known || sub->check_name(argv[1]);
        if (!known) {
            std::cerr << "lskit: error: unknown verb \"" << argv[1] << "\"; run 'lskit --help' for the list\n";
            return 2;
        }
    }
    // Handlers first, so a signal that comes while the options are parsed is seen by the first poll.
    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    startWatchdog();
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        // Every usage error: `lskit: error: ...`, naming the option (and, for an unknown option,
        // the closest known one), exit 2.
        const CLI::App* verb = nullptr;
        for (const CLI::App* sub : app.get_subcommands()) verb = sub;
        std::string msg;
        if (verb && argc > 2 && dynamic_cast<const CLI::ExtrasError*>(&e)) {
            msg = unknownOptionMessage(*verb, std::vector<std::string>(argv + 2, argv + argc));
            if (msg.empty()) msg = e.what();
        } else {
            msg = e.what();
        }
        std::cerr << "lskit: error: " << msg << "\n";
        if (verb && msg.find("--help") == std::string::npos)
            std::cerr << "run 'lskit " << verb->get_name() << " --help' for the options\n";
        return 2;
    }

    std::unique_ptr<tbb::global_control> threads;
    if (common.threads > 0)
        threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                        std::size_t(common.threads));
    try {
        openvdb::initialize();
        for (auto& [sub, action] : actions)
            if (sub->parsed()) return action();
        return 2;
    } catch (...) {
        std::string message;
        const int code = failureExitCode(std::current_exception(), message);
        if (code == 130 || code == 143) return interruptedExit();
        printError(message);
        return code;
    }
}

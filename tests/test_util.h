// SPDX-License-Identifier: Apache-2.0
// Shared helpers for the lskit tests: temporary directories, reading and writing files, running
// the built command line and capturing its output.
#pragma once

#include <thread>

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <functional>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#ifndef LSKIT_SOURCE_DIR
#error "LSKIT_SOURCE_DIR must be defined (tests/CMakeLists.txt does)"
#endif

namespace lskit_test {

namespace fs = std::filesystem;

/// Path of a file of the source tree, e.g. sourcePath("data/scenes/spheres_union.json").
inline fs::path sourcePath(const std::string& relative) { return fs::path(LSKIT_SOURCE_DIR) / relative; }

/// The whole content of a file, byte for byte. Throws std::runtime_error when it cannot be read.
inline std::string readFile(const fs::path& path)
{
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("test: cannot open " + path.string());
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

/// Writes `content` to `path` (replacing it). Throws std::runtime_error on failure.
inline void writeFile(const fs::path& path, const std::string& content)
{
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("test: cannot create " + path.string());
    out << content;
    out.close();
    if (!out) throw std::runtime_error("test: cannot write " + path.string());
}

/// Sorted names of the entries of a directory (not recursive).
inline std::vector<std::string> listDir(const fs::path& dir)
{
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
}

/// A fresh, uniquely named directory under the system temp directory, removed (with everything
/// in it) when the object goes out of scope.
class TempDir {
public:
    TempDir()
    {
        static std::atomic<unsigned> counter{0};
        std::random_device rd;
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        std::string test = info ? std::string(info->test_suite_name()) + "." + info->name() : "lskit";
        for (char& c : test)
            if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.') c = '_';
        for (int attempt = 0; attempt < 100; ++attempt) {
            const fs::path p = fs::temp_directory_path()
                               / ("lskit-test-" + test + "-" + std::to_string(::getpid()) + "-"
                                  + std::to_string(counter++) + "-" + std::to_string(rd() % 1000000));
            std::error_code ec;
            if (fs::create_directory(p, ec)) {
                mPath = p;
                return;
            }
        }
        throw std::runtime_error("test: cannot create a temporary directory");
    }
    ~TempDir()
    {
        std::error_code ec;
        // Make everything writable again (a test may have made a directory read-only).
        fs::permissions(mPath, fs::perms::owner_all, fs::perm_options::add, ec);
        for (auto it = fs::recursive_directory_iterator(mPath, ec); !ec && it != fs::recursive_directory_iterator();
             it.increment(ec)) {
            std::error_code ec2;
            if (it->is_directory(ec2)) fs::permissions(it->path(), fs::perms::owner_all, fs::perm_options::add, ec2);
        }
        fs::remove_all(mPath, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;

    const fs::path& path() const { return mPath; }
    fs::path operator/(const std::string& name) const { return mPath / name; }
    /// Names of the entries of the directory, sorted.
    std::vector<std::string> list() const { return listDir(mPath); }

private:
    fs::path mPath;
};

/// Single-quotes `s` for /bin/sh.
inline std::string shellQuote(const std::string& s)
{
    std::string out = "'";
    for (char c : s) {
        if (c == '\'') out += "'\\''";
        else out += c;
    }
    return out + "'";
}

struct RunResult {
    int exitCode = -1; ///< the process's exit status, or 128 + signal when killed by a signal
    std::string out, err;
    std::string command;
};

/// Runs `program args...` through /bin/sh with stdout and stderr captured to files in a scratch
/// directory of its own (removed afterwards), stdin from /dev/null.
inline RunResult run(const std::string& program, const std::vector<std::string>& args)
{
    TempDir scratch;
    const fs::path outPath = scratch / "stdout.txt", errPath = scratch / "stderr.txt";
    RunResult r;
    r.command = shellQuote(program);
    for (const auto& a : args) r.command += " " + shellQuote(a);
    const std::string full =
        r.command + " </dev/null >" + shellQuote(outPath.string()) + " 2>" + shellQuote(errPath.string());
    const int status = std::system(full.c_str());
    if (status == -1) throw std::runtime_error("test: std::system failed for " + r.command);
    if (WIFEXITED(status)) r.exitCode = WEXITSTATUS(status);
    else if (WIFSIGNALED(status)) r.exitCode = 128 + WTERMSIG(status);
    r.out = readFile(outPath);
    r.err = readFile(errPath);
    return r;
}

#ifdef LSKIT_CLI
/// Runs the built `lskit` executable.
inline RunResult runCli(const std::vector<std::string>& args) { return run(LSKIT_CLI, args); }
#endif

/// Pretty-prints a RunResult for failure messages.
inline std::string describe(const RunResult& r)
{
    return "command: " + r.command + "\nexit code: " + std::to_string(r.exitCode) + "\n--- stdout ---\n" + r.out
           + "\n--- stderr ---\n" + r.err;
}

/// True when `s` contains `part`.
inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

/// A number as scene JSON text with every digit a double needs (17 significant digits), so that
/// a value written into a scene reads back as the same double.
inline std::string num17(double v)
{
    std::ostringstream o;
    o.precision(17);
    o << v;
    return o.str();
}

/// The text of a scene file (format version 1) with voxel size `vs` and `shape` (JSON text).
inline std::string sceneText(const std::string& shape, double vs)
{
    return R"({"lskit": 1, "voxel_size": )" + num17(vs) + R"(, "shape": )" + shape + "}";
}


/// Waits (up to 5 s) until process `pid` has installed a handler for signal `sig` (bit sig−1 of
/// SigCgt in /proc/PID/status). On a loaded machine, loading the shared libraries alone can take
/// longer than a test's delay, and a signal before the handler exists kills the process instead
/// of testing lskit's handling of it. Returns false when the handler never appeared.
inline bool waitForSignalHandler(int pid, int sig)
{
    for (int i = 0; i < 1000; ++i) {
        std::ifstream st("/proc/" + std::to_string(pid) + "/status");
        std::string line;
        while (std::getline(st, line))
            if (line.rfind("SigCgt:", 0) == 0 && ((std::stoull(line.substr(7), nullptr, 16) >> (sig - 1)) & 1u))
                return true;
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
}

struct Interrupted {
    int code = -1;          ///< exit code, or −signal when killed by the signal
    double afterSignal = 0; ///< seconds from the signal to the exit
};

/// Runs `lskit args...` (stdin, stdout and stderr on /dev/null) once its signal handlers are
/// installed, waits until `ready()` is true (or `delayMs` has passed when it is null),
/// sends `sig`, and times the exit.
inline Interrupted interrupt(const std::vector<std::string>& args, int sig, int delayMs,
                             const std::function<bool()>& ready = nullptr)
{
    const pid_t pid = fork();
    if (pid == 0) {
        const int devnull = ::open("/dev/null", O_RDWR);
        ::dup2(devnull, 0);
        ::dup2(devnull, 1);
        ::dup2(devnull, 2);
        std::vector<char*> argv{const_cast<char*>(LSKIT_CLI)};
        for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
        argv.push_back(nullptr);
        ::execv(LSKIT_CLI, argv.data());
        ::_exit(127);
    }
    lskit_test::waitForSignalHandler(pid, sig);
    const auto start = std::chrono::steady_clock::now();
    if (ready) {
        while (!ready() && std::chrono::steady_clock::now() - start < std::chrono::seconds(120))
            std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(delayMs));
    ::kill(pid, sig);
    const auto sent = std::chrono::steady_clock::now();
    int status = 0;
    ::waitpid(pid, &status, 0);
    Interrupted r;
    r.afterSignal = std::chrono::duration<double>(std::chrono::steady_clock::now() - sent).count();
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
    return r;
}

} // namespace lskit_test

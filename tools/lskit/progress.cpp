// SPDX-License-Identifier: Apache-2.0
#include "progress.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <unistd.h>

namespace lskit::cli {

namespace {

/// Writes all of `s` to stderr with write(2): no stdio buffering to interleave with.
void writeErr(const std::string& s)
{
    std::size_t off = 0;
    while (off < s.size()) {
        const ssize_t n = ::write(STDERR_FILENO, s.data() + off, s.size() - off);
        if (n <= 0) return; // a failing terminal is not worth failing the job for
        off += std::size_t(n);
    }
}

constexpr auto kInterval = std::chrono::milliseconds(100);

} // namespace

ProgressBar::ProgressBar(bool enabled)
    : mEnabled(enabled), mStart(std::chrono::steady_clock::now()), mLast(mStart - kInterval)
{
}

ProgressBar::~ProgressBar() { clear(); }

bool ProgressBar::shouldShow(bool quiet) { return !quiet && ::isatty(STDERR_FILENO) == 1; }

void ProgressBar::update(double fraction, const char* step)
{
    if (!mEnabled) return;
    try {
        std::lock_guard<std::mutex> lock(mMutex);
        const auto now = std::chrono::steady_clock::now();
        if (now - mLast < kInterval) return;
        mLast = now;
        draw(std::isfinite(fraction) ? std::clamp(fraction, 0.0, 1.0) : 0.0, step ? step : "");
    } catch (...) {
        // Never let a display problem escape into the library's worker threads.
    }
}

void ProgressBar::draw(double fraction, const std::string& step)
{
    constexpr int kWidth = 30;
    const int filled = int(std::floor(fraction * kWidth));
    std::string bar(std::size_t(filled), '#');
    bar.append(std::size_t(kWidth - filled), '.');
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - mStart).count();
    char line[160];
    std::snprintf(line, sizeof line, "\r%-10.10s [%s] %3d%%  %.1f s\x1b[K", step.c_str(), bar.c_str(),
                  int(std::floor(fraction * 100)), seconds);
    writeErr(line);
    mDrawn = true;
}

void ProgressBar::clear()
{
    if (!mEnabled) return;
    std::lock_guard<std::mutex> lock(mMutex);
    if (!mDrawn) return;
    writeErr("\r\x1b[K");
    mDrawn = false;
    // The next update after a clear draws at once.
    mLast = std::chrono::steady_clock::now() - kInterval;
}

} // namespace lskit::cli

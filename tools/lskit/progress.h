// SPDX-License-Identifier: Apache-2.0
// A progress bar on stderr for the long steps of a verb (rasterize, CSG, redistance, write; mesh
// and render use it too). It draws only when stderr is a terminal and the verb is not --quiet,
// so pipes, files and the tests see nothing extra. Updates are throttled to at most 10 a second
// and the line is cleared when the bar is finished or destroyed. update() is thread-safe (the
// library calls it from worker threads) and never throws.
#pragma once

#include <chrono>
#include <mutex>
#include <string>

namespace lskit::cli {

class ProgressBar {
public:
    /// A bar that draws when `enabled` (see shouldShow()).
    explicit ProgressBar(bool enabled);
    ~ProgressBar();
    ProgressBar(const ProgressBar&) = delete;
    ProgressBar& operator=(const ProgressBar&) = delete;

    /// True when a verb should show a bar: stderr is a terminal and `quiet` is false.
    static bool shouldShow(bool quiet);

    bool enabled() const { return mEnabled; }
    /// Reports `fraction` (clamped to [0, 1]) of the work done in step `step`. Draws at most every
    /// 100 ms.
    void update(double fraction, const char* step);
    /// Clears the bar's line (nothing is left on the terminal). Later updates draw again.
    void clear();

private:
    void draw(double fraction, const std::string& step);

    bool mEnabled;
    bool mDrawn = false;
    std::mutex mMutex;
    std::chrono::steady_clock::time_point mStart, mLast;
};

} // namespace lskit::cli

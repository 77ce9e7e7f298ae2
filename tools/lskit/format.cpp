// SPDX-License-Identifier: Apache-2.0
// Messages and numbers formatted the same way by several verbs: see cli.h.
#include "cli.h"

#include <cstdio>
#include <iomanip>
#include <sstream>
#include <string>

namespace lskit::cli {

std::string formatBytes(double b)
{
    const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
    int u = 0;
    while (b >= 1024 && u < 4) { b /= 1024; ++u; }
    char buf[32];
    std::snprintf(buf, sizeof buf, u ? "%.1f %s" : "%.0f %s", b, units[u]);
    return buf;
}

std::string formatSeconds(double s)
{
    char buf[32];
    if (!(s >= 0)) s = 0;
    if (s < 0.0995) std::snprintf(buf, sizeof buf, "%.3f s", s);
    else if (s < 9.95) std::snprintf(buf, sizeof buf, "%.2g s", s);
    else std::snprintf(buf, sizeof buf, "%.0f s", s);
    return buf;
}

std::string formatNumber(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}

} // namespace lskit::cli

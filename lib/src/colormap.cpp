// SPDX-License-Identifier: Apache-2.0
// Colormaps: piecewise-linear interpolation between published anchor colours.
#include "lskit/colormap.h"

#include "lskit/error.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace lskit {
namespace {

// matplotlib's viridis sampled at t = 0, 0.1, ..., 1.
constexpr Rgb8 kViridis[] = {{68, 1, 84},    {72, 36, 117},  {65, 68, 135},  {53, 95, 141},
                             {42, 120, 142}, {33, 145, 140}, {34, 168, 132}, {68, 191, 112},
                             {122, 209, 81}, {189, 223, 38}, {253, 231, 37}};
// Moreland's cool-warm diverging map sampled at t = 0, 0.25, 0.5, 0.75, 1.
constexpr Rgb8 kCoolwarm[] = {{59, 76, 192}, {141, 176, 254}, {221, 221, 221}, {244, 154, 123}, {180, 4, 38}};

template <std::size_t N>
Rgb8 interpolate(const Rgb8 (&table)[N], double t)
{
    const double x = t * double(N - 1);
    const std::size_t i = std::min<std::size_t>(std::size_t(x), N - 2);
    const double f = x - double(i);
    Rgb8 c;
    for (int k = 0; k < 3; ++k)
        c[k] = std::uint8_t(std::lround((1 - f) * table[i][k] + f * table[i + 1][k]));
    return c;
}

Rgb8 hsv(double t)
{
    // Hue 0° (red) → 300° (magenta) at full saturation and value.
    const double h = 5.0 * t; // in sextants
    const int s = std::min(4, int(h));
    const double f = h - s;
    double r = 0, g = 0, b = 0;
    switch (s) {
    case 0: r = 1; g = f; break;
    case 1: r = 1 - f; g = 1; break;
    case 2: g = 1; b = f; break;
    case 3: g = 1 - f; b = 1; break;
    default: r = f; b = 1; break;
    }
    return {std::uint8_t(std::lround(255 * r)), std::uint8_t(std::lround(255 * g)), std::uint8_t(std::lround(255 * b))};
}

} // namespace

Colormap parseColormap(const std::string& name)
{
    if (name == "hsv") return Colormap::Hsv;
    if (name == "viridis") return Colormap::Viridis;
    if (name == "coolwarm") return Colormap::Coolwarm;
    throw InputError("unknown colormap \"" + name + "\" (expected hsv, viridis or coolwarm)");
}

const char* colormapName(Colormap map)
{
    switch (map) {
    case Colormap::Hsv: return "hsv";
    case Colormap::Viridis: return "viridis";
    case Colormap::Coolwarm: return "coolwarm";
    }
    return "?";
}

Rgb8 sampleColormap(Colormap map, double t)
{
    if (std::isnan(t)) return {128, 128, 128};
    t = std::clamp(t, 0.0, 1.0);
    switch (map) {
    case Colormap::Hsv: return hsv(t);
    case Colormap::Viridis: return interpolate(kViridis, t);
    case Colormap::Coolwarm: return interpolate(kCoolwarm, t);
    }
    return {128, 128, 128};
}

Rgb8 mapValue(Colormap map, double value, double lo, double hi)
{
    if (std::isnan(value)) return {128, 128, 128};
    if (!(hi > lo)) return sampleColormap(map, 0.5);
    return sampleColormap(map, (value - lo) / (hi - lo));
}

std::array<double, 2> robustRange(std::vector<double> values, double lowPercent, double highPercent)
{
    values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
                 values.end());
    if (values.empty()) throw InputError("no finite values to choose a colour range from");
    auto at = [&](double percent) {
        const double pos = std::clamp(percent, 0.0, 100.0) / 100.0 * double(values.size() - 1);
        const std::size_t k = std::size_t(std::lround(pos));
        std::nth_element(values.begin(), values.begin() + std::ptrdiff_t(k), values.end());
        return values[k];
    };
    double lo = at(lowPercent), hi = at(highPercent);
    if (!(hi > lo)) {
        const double mid = 0.5 * (lo + hi);
        const double w = mid != 0 ? 0.01 * std::abs(mid) : 1.0;
        lo = mid - w;
        hi = mid + w;
    }
    return {lo, hi};
}

} // namespace lskit

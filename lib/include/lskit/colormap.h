// SPDX-License-Identifier: Apache-2.0
// lskit/colormap.h — mapping scalar values (curvatures, ...) to colours for meshes and pictures.
//
// Colours are 8-bit sRGB triples. A colormap is sampled at t ∈ [0, 1]; values outside the range
// [lo, hi] are clamped to its ends, NaN maps to mid grey. "hsv" is the lab's map (hue from red
// through yellow, green, cyan, blue to magenta, as matplotlib's hsv over the used part of the
// wheel); "viridis" is perceptually uniform; "coolwarm" is diverging (blue–white–red) for signed
// quantities such as mean curvature of a saddle.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace lskit {

using Rgb8 = std::array<std::uint8_t, 3>;

enum class Colormap { Hsv, Viridis, Coolwarm };

/// Parses "hsv" | "viridis" | "coolwarm"; throws InputError naming the word and the valid ones.
Colormap parseColormap(const std::string& name);
const char* colormapName(Colormap map);

/// The colour of t ∈ [0, 1] (clamped; NaN → grey 128).
Rgb8 sampleColormap(Colormap map, double t);

/// The colour of `value` on the range [lo, hi] (lo < hi; otherwise everything maps to t = 0.5).
Rgb8 mapValue(Colormap map, double value, double lo, double hi);

/// A robust default range: the `lowPercent` and `highPercent` percentiles of the finite values
/// (defaults 2 % and 98 %), so a few stencil outliers at sharp CSG edges do not wash the map out.
/// When the range would be empty (constant data, e.g. a sphere's curvature) it is widened
/// symmetrically by 1 % of |value| (or by 1 when the value is 0). Throws InputError when `values`
/// has no finite entry.
std::array<double, 2> robustRange(std::vector<double> values, double lowPercent = 2,
                                  double highPercent = 98);

} // namespace lskit

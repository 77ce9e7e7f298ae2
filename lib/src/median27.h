// SPDX-License-Identifier: Apache-2.0
// The median of 27 values (a 3×3×3 window) by a fixed selection network of min/max steps, as
// constants (private to level_set_ops.cpp's median filter).
//
// The network is Batcher's odd-even merge sort on 32 wires with the 27 values on wires 0–26, two
// −∞ on wires 27–28 and three +∞ on wires 29–31, so that the median (rank 13 of 27, from 0) ends
// on wire 15. The steps whose operands are known constants were folded away (they are no-ops or
// fixed swaps), and every min or max that the wire holding the median does not depend on was
// dropped: 129 steps (103 compare-exchanges, 13 lone mins, 13 lone maxes) instead of 191
// compare-exchanges. A min/max network selects rank k for every input iff it does for every 0/1
// input (the 0-1 principle); tests/median27_test.cc checks all 2^27 of them, and random values
// against std::nth_element. Min and max are exact, so the result is the same value (bit for bit)
// as sorting the 27 values, whatever their order. Why a network: it has no data-dependent branch,
// and the same steps run on eight voxels (a row of a leaf) at once, which compilers vectorize.
#pragma once

#include <cstddef>
#include <utility>

#if defined(__SSE__) || defined(_M_X64)
#include <xmmintrin.h>
#endif

namespace lskit::median27 {

/// What one step writes: kBoth puts min(v[a], v[b]) in v[a] and max(v[a], v[b]) in v[b]; kMin
/// only the min (v[b] is not read again), kMax only the max.
enum StepKind : unsigned char { kBoth, kMin, kMax };
struct Step {
    unsigned char a, b;
    StepKind kind;
};

inline constexpr int kStepCount = 129;
/// The wire (index into the 27 values) that holds the median after the steps.
inline constexpr int kMedianWire = 15;
inline constexpr Step kSteps[kStepCount] = {
    {0, 1, kBoth}, {2, 3, kBoth}, {4, 5, kBoth}, {6, 7, kBoth}, {8, 9, kBoth}, {10, 11, kBoth},
    {12, 13, kBoth}, {14, 15, kBoth}, {16, 17, kBoth}, {18, 19, kBoth}, {20, 21, kBoth}, {22, 23, kBoth},
    {24, 25, kBoth}, {0, 2, kBoth}, {1, 3, kBoth}, {4, 6, kBoth}, {5, 7, kBoth}, {8, 10, kBoth},
    {9, 11, kBoth}, {12, 14, kBoth}, {13, 15, kBoth}, {16, 18, kBoth}, {17, 19, kBoth}, {20, 22, kBoth},
    {21, 23, kBoth}, {25, 26, kBoth}, {1, 2, kBoth}, {5, 6, kBoth}, {9, 10, kBoth}, {13, 14, kBoth},
    {17, 18, kBoth}, {21, 22, kBoth}, {25, 24, kBoth}, {0, 4, kBoth}, {1, 5, kBoth}, {2, 6, kBoth},
    {3, 7, kBoth}, {8, 12, kBoth}, {9, 13, kBoth}, {10, 14, kBoth}, {11, 15, kBoth}, {16, 20, kBoth},
    {17, 21, kBoth}, {18, 22, kBoth}, {19, 23, kBoth}, {2, 4, kBoth}, {3, 5, kBoth}, {10, 12, kBoth},
    {11, 13, kBoth}, {18, 20, kBoth}, {19, 21, kBoth}, {1, 2, kBoth}, {3, 4, kBoth}, {5, 6, kBoth},
    {9, 10, kBoth}, {11, 12, kBoth}, {13, 14, kBoth}, {17, 18, kBoth}, {19, 20, kBoth}, {21, 22, kBoth},
    {26, 24, kBoth}, {0, 8, kBoth}, {1, 9, kBoth}, {2, 10, kBoth}, {3, 11, kBoth}, {4, 12, kBoth},
    {5, 13, kBoth}, {6, 14, kBoth}, {7, 15, kBoth}, {18, 25, kBoth}, {19, 26, kBoth}, {20, 24, kBoth},
    {4, 8, kBoth}, {5, 9, kBoth}, {6, 10, kBoth}, {7, 11, kBoth}, {20, 16, kBoth}, {21, 17, kBoth},
    {22, 25, kBoth}, {23, 26, kBoth}, {2, 4, kBoth}, {3, 5, kBoth}, {6, 8, kBoth}, {7, 9, kBoth},
    {10, 12, kBoth}, {11, 13, kBoth}, {18, 20, kBoth}, {19, 21, kBoth}, {22, 16, kBoth}, {23, 17, kBoth},
    {25, 24, kBoth}, {1, 2, kBoth}, {3, 4, kBoth}, {5, 6, kBoth}, {7, 8, kBoth}, {9, 10, kBoth},
    {11, 12, kBoth}, {13, 14, kBoth}, {19, 20, kBoth}, {21, 22, kBoth}, {23, 16, kBoth}, {17, 25, kBoth},
    {26, 24, kBoth}, {2, 18, kMax}, {3, 19, kMax}, {4, 20, kMax}, {5, 21, kMax}, {6, 22, kMax},
    {7, 23, kMax}, {8, 16, kMin}, {9, 17, kMin}, {10, 25, kMin}, {11, 26, kMin}, {12, 24, kMin},
    {8, 0, kMax}, {9, 1, kMax}, {10, 18, kMax}, {11, 19, kMax}, {12, 20, kMin}, {13, 21, kMin},
    {14, 22, kMin}, {15, 23, kMin}, {12, 0, kMax}, {13, 1, kMax}, {14, 18, kMin}, {15, 19, kMin},
    {14, 0, kMax}, {15, 1, kMin}, {15, 0, kMin},
};

namespace detail {
#if defined(__SSE__) || defined(_M_X64)
using Lanes = __m128; // four windows at once
inline Lanes lo(Lanes x, Lanes y) { return _mm_min_ps(x, y); }
inline Lanes hi(Lanes x, Lanes y) { return _mm_max_ps(x, y); }
#else
using Lanes = float;
inline Lanes lo(Lanes x, Lanes y) { return y < x ? y : x; }
inline Lanes hi(Lanes x, Lanes y) { return y < x ? x : y; }
#endif
inline constexpr int kWidth = sizeof(Lanes) / sizeof(float);

template <std::size_t I> inline void step(Lanes* v)
{
    constexpr Step s = kSteps[I];
    const Lanes x = v[s.a], y = v[s.b];
    if constexpr (s.kind != kMax) v[s.a] = lo(x, y);
    if constexpr (s.kind != kMin) v[s.b] = hi(x, y);
}
template <std::size_t... I> inline void steps(Lanes* v, std::index_sequence<I...>)
{
    (step<I>(v), ...);
}
} // namespace detail

/// The medians of 8 windows at once: window l's values are in[k·stride + l] for k = 0..26 (so a
/// row of eight voxels reads eight consecutive floats per offset), its median goes to out[l].
/// The values must not be NaN.
inline void select8(const float* const in[27], float out[8])
{
    using detail::Lanes;
    constexpr int W = detail::kWidth;
    for (int g = 0; g < 8; g += W) {
        Lanes v[27];
        for (int k = 0; k < 27; ++k) {
#if defined(__SSE__) || defined(_M_X64)
            v[k] = _mm_loadu_ps(in[k] + g);
#else
            v[k] = in[k][g];
#endif
        }
        detail::steps(v, std::make_index_sequence<kStepCount>());
#if defined(__SSE__) || defined(_M_X64)
        _mm_storeu_ps(out + g, v[kMedianWire]);
#else
        out[g] = v[kMedianWire];
#endif
    }
}

} // namespace lskit::median27

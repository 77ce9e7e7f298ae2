// SPDX-License-Identifier: Apache-2.0
// The median-of-27 selection network (lib/src/median27.h): correct for every input by the 0-1
// principle, checked on all 2^27 inputs of zeros and ones (64 at once, one per bit: min is AND and
// max is OR on bits), and the same value as std::nth_element on random windows with ties.
#include "../lib/src/median27.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <random>

namespace {

namespace m27 = lskit::median27;

TEST(Median27, SelectsTheMedianOfEveryZeroOneInput)
{
    // Values 0-5 take bit l of the lane number l (so the 64 lanes hold all their 64 patterns),
    // values 6-26 the bits of c: together every pattern of 27 bits once.
    uint64_t lane[6];
    for (int k = 0; k < 6; ++k) {
        lane[k] = 0;
        for (int l = 0; l < 64; ++l)
            if ((l >> k) & 1) lane[k] |= uint64_t(1) << l;
    }
    // The lanes whose first six values hold at least t ones.
    uint64_t atLeast[8] = {};
    for (int t = 0; t < 8; ++t)
        for (int l = 0; l < 64; ++l)
            if (__builtin_popcount(l) >= t) atLeast[t] |= uint64_t(1) << l;
    uint64_t wrong = 0;
    for (uint32_t c = 0; c < (1u << 21); ++c) {
        uint64_t v[27];
        for (int k = 0; k < 6; ++k) v[k] = lane[k];
        for (int k = 6; k < 27; ++k) v[k] = ((c >> (k - 6)) & 1) ? ~uint64_t(0) : 0;
        for (const m27::Step& s : m27::kSteps) {
            const uint64_t x = v[s.a], y = v[s.b];
            if (s.kind != m27::kMax) v[s.a] = x & y;
            if (s.kind != m27::kMin) v[s.b] = x | y;
        }
        // The median of 27 zeros and ones is 1 when at least 14 are ones.
        const int need = 14 - __builtin_popcount(c);
        const uint64_t expect = need <= 0 ? ~uint64_t(0) : need > 6 ? 0 : atLeast[need];
        wrong += __builtin_popcountll(v[m27::kMedianWire] ^ expect);
    }
    EXPECT_EQ(wrong, 0u);
}

TEST(Median27, MatchesNthElementBitForBit)
{
    std::mt19937 rng(14);
    std::uniform_real_distribution<float> u(-1, 1);
    std::uniform_int_distribution<int> small(-2, 2);
    for (int trial = 0; trial < 2000; ++trial) {
        float rows[27][8];
        for (auto& r : rows)
            for (float& x : r) x = trial % 2 ? u(rng) : float(small(rng)) * 0.25f; // odd: distinct, even: ties
        const float* in[27];
        for (int k = 0; k < 27; ++k) in[k] = rows[k];
        float med[8];
        m27::select8(in, med);
        for (int l = 0; l < 8; ++l) {
            float w[27];
            for (int k = 0; k < 27; ++k) w[k] = rows[k][l];
            std::nth_element(w, w + 13, w + 27);
            ASSERT_EQ(med[l], w[13]) << "trial " << trial << ", lane " << l;
        }
    }
}

} // namespace

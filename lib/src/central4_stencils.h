// SPDX-License-Identifier: Apache-2.0
// Central4's stencil weights as constants (private to operators.cpp; see docs/operators.md).
//
// Index units (multiply by 1/h or 1/h² for world units). The compact formulas are exact
// rationals, written as integer numerators over a common denominator so that operators.cpp
// evaluates them as (Σ numerator·φ) / denominator, the same operations as the written-out formula:
//   first derivative    (φ₋₂ − 8φ₋₁ + 8φ₁ − φ₂) / 12
//   second derivative   (−φ₋₂ + 16φ₋₁ − 30φ₀ + 16φ₁ − φ₂) / 12
//   mixed derivative    (10·S(1,1) − S(2,1) − S(1,2)) / 24,  S(p,q) = φ(p,q) − φ(p,−q) − φ(−p,q) + φ(−p,−q)
// The wide Hessian stencils of the rounding filter (operators.cpp, "Central4's rounding filter")
// are the solution of a constrained least-squares problem over the 93 voxels with |offset|² ≤ 8:
// exact for every polynomial of degree ≤ 5, minimising Σw² + λ·(distance of the degree-6 moments
// to the compact formula's), λ = 0.005. They were solved in long double and rounded to double;
// tests/central4_stencils_test.cc derives all of these weights again and compares them bit for bit.
#pragma once

namespace lskit::central4 {

/// Weights of φ(−2), φ(−1), φ(0), φ(1), φ(2) along one axis, over kAxisDenominator.
inline constexpr double kFirstNumerators[5] = {1, -8, 0, 8, -1};
inline constexpr double kSecondNumerators[5] = {-1, 16, -30, 16, -1};
inline constexpr double kAxisDenominator = 12;
/// Weights of S(1,1), S(2,1), S(1,2) for the mixed derivative φ_uv, over kMixedDenominator.
inline constexpr double kMixedNumerators[3] = {10, -1, -1};
inline constexpr double kMixedDenominator = 24;

/// The wide neighbourhood as pairs ±o: the offsets 0 < |o|² ≤ 8 (max coordinate 2) that are
/// lexicographically positive, in (x, y, z) loop order.
inline constexpr int kWidePairCount = 46;
inline constexpr int kWidePairs[kWidePairCount][3] = {
    {0, 0, 1},
    {0, 0, 2},
    {0, 1, -2},
    {0, 1, -1},
    {0, 1, 0},
    {0, 1, 1},
    {0, 1, 2},
    {0, 2, -2},
    {0, 2, -1},
    {0, 2, 0},
    {0, 2, 1},
    {0, 2, 2},
    {1, -2, -1},
    {1, -2, 0},
    {1, -2, 1},
    {1, -1, -2},
    {1, -1, -1},
    {1, -1, 0},
    {1, -1, 1},
    {1, -1, 2},
    {1, 0, -2},
    {1, 0, -1},
    {1, 0, 0},
    {1, 0, 1},
    {1, 0, 2},
    {1, 1, -2},
    {1, 1, -1},
    {1, 1, 0},
    {1, 1, 1},
    {1, 1, 2},
    {1, 2, -1},
    {1, 2, 0},
    {1, 2, 1},
    {2, -2, 0},
    {2, -1, -1},
    {2, -1, 0},
    {2, -1, 1},
    {2, 0, -2},
    {2, 0, -1},
    {2, 0, 0},
    {2, 0, 1},
    {2, 0, 2},
    {2, 1, -1},
    {2, 1, 0},
    {2, 1, 1},
    {2, 2, 0},
};
/// Hessian components in the order xx, yy, zz, xy, xz, yz: the wide stencil's centre weight and its
/// weight per pair (applied to φ(o) + φ(−o)).
inline constexpr double kWideCentre[6] = {-0x1.caa16894d1155p-2, -0x1.caa16894d1155p-2, -0x1.caa16894d1155p-2, -0x1.be710feabaaadp-63, -0x1.8bfc37ad1d057p-64, 0x1.a8956d8712784p-62};
inline constexpr double kWidePair[6][kWidePairCount] = {
    {-0x1.37f5458fd7926p-2, -0x1.def9abadb307ap-5, 0x1.9da078a47d4c6p-7, -0x1.6a4f1a87312b3p-3,
     -0x1.37f5458fd7926p-2, -0x1.6a4f1a87312b3p-3, 0x1.9da078a47d4c6p-7, 0x1.ca5ae412f973p-10,
     0x1.9da078a47d4c6p-7, -0x1.def9abadb307ap-5, 0x1.9da078a47d4c6p-7, 0x1.ca5ae412f973p-10,
     -0x1.07a0b45280903p-7, 0x1.74830786c0cap-5, -0x1.07a0b45280903p-7, -0x1.07a0b45280903p-7,
     0x1.0ad6eac40579cp-3, 0x1.1d79351c9e59dp-3, 0x1.0ad6eac40579cp-3, -0x1.07a0b45280903p-7,
     0x1.74830786c0cap-5, 0x1.1d79351c9e59dp-3, 0x1.18b77dca9ada9p-3, 0x1.1d79351c9e59dp-3,
     0x1.74830786c0cap-5, -0x1.07a0b45280904p-7, 0x1.0ad6eac40579cp-3, 0x1.1d79351c9e59dp-3,
     0x1.0ad6eac40579cp-3, -0x1.07a0b45280903p-7, -0x1.07a0b45280903p-7, 0x1.74830786c0cap-5,
     -0x1.07a0b45280903p-7, -0x1.dbc3334178731p-7, -0x1.57b33f05ee197p-5, 0x1.10881faaf5d17p-6,
     -0x1.57b33f05ee197p-5, -0x1.dbc3334178731p-7, 0x1.10881faaf5d17p-6, 0x1.376aa2ac4d45ap-4,
     0x1.10881faaf5d17p-6, -0x1.dbc3334178731p-7, -0x1.57b33f05ee197p-5, 0x1.10881faaf5d17p-6,
     -0x1.57b33f05ee197p-5, -0x1.dbc3334178731p-7},
    {-0x1.37f5458fd7926p-2, -0x1.def9abadb307ap-5, 0x1.74830786c0cap-5, 0x1.1d79351c9e59dp-3,
     0x1.18b77dca9ada9p-3, 0x1.1d79351c9e59dp-3, 0x1.74830786c0cap-5, -0x1.dbc3334178731p-7,
     0x1.10881faaf5d17p-6, 0x1.376aa2ac4d45ap-4, 0x1.10881faaf5d17p-6, -0x1.dbc3334178731p-7,
     -0x1.57b33f05ee197p-5, 0x1.10881faaf5d17p-6, -0x1.57b33f05ee197p-5, -0x1.07a0b45280904p-7,
     0x1.0ad6eac40579cp-3, 0x1.1d79351c9e59dp-3, 0x1.0ad6eac40579cp-3, -0x1.07a0b45280904p-7,
     0x1.9da078a47d4c6p-7, -0x1.6a4f1a87312b3p-3, -0x1.37f5458fd7926p-2, -0x1.6a4f1a87312b3p-3,
     0x1.9da078a47d4c6p-7, -0x1.07a0b45280904p-7, 0x1.0ad6eac40579cp-3, 0x1.1d79351c9e59dp-3,
     0x1.0ad6eac40579cp-3, -0x1.07a0b45280903p-7, -0x1.57b33f05ee196p-5, 0x1.10881faaf5d17p-6,
     -0x1.57b33f05ee196p-5, -0x1.dbc3334178731p-7, -0x1.07a0b45280904p-7, 0x1.74830786c0cap-5,
     -0x1.07a0b45280904p-7, 0x1.ca5ae412f9731p-10, 0x1.9da078a47d4c6p-7, -0x1.def9abadb307ap-5,
     0x1.9da078a47d4c6p-7, 0x1.ca5ae412f9731p-10, -0x1.07a0b45280904p-7, 0x1.74830786c0cap-5,
     -0x1.07a0b45280904p-7, -0x1.dbc3334178731p-7},
    {0x1.18b77dca9ada9p-3, 0x1.376aa2ac4d45ap-4, 0x1.10881faaf5d17p-6, 0x1.1d79351c9e59dp-3,
     -0x1.37f5458fd7926p-2, 0x1.1d79351c9e59dp-3, 0x1.10881faaf5d17p-6, -0x1.dbc3334178731p-7,
     0x1.74830786c0cap-5, -0x1.def9abadb307ap-5, 0x1.74830786c0cap-5, -0x1.dbc3334178731p-7,
     -0x1.07a0b45280903p-7, 0x1.9da078a47d4c6p-7, -0x1.07a0b45280903p-7, -0x1.57b33f05ee197p-5,
     0x1.0ad6eac40579cp-3, -0x1.6a4f1a87312b3p-3, 0x1.0ad6eac40579cp-3, -0x1.57b33f05ee197p-5,
     0x1.10881faaf5d17p-6, 0x1.1d79351c9e59dp-3, -0x1.37f5458fd7926p-2, 0x1.1d79351c9e59dp-3,
     0x1.10881faaf5d17p-6, -0x1.57b33f05ee197p-5, 0x1.0ad6eac40579cp-3, -0x1.6a4f1a87312b3p-3,
     0x1.0ad6eac40579cp-3, -0x1.57b33f05ee197p-5, -0x1.07a0b45280903p-7, 0x1.9da078a47d4c6p-7,
     -0x1.07a0b45280903p-7, 0x1.ca5ae412f973p-10, -0x1.07a0b45280904p-7, 0x1.9da078a47d4c6p-7,
     -0x1.07a0b45280904p-7, -0x1.dbc3334178731p-7, 0x1.74830786c0cap-5, -0x1.def9abadb307ap-5,
     0x1.74830786c0cap-5, -0x1.dbc3334178731p-7, -0x1.07a0b45280904p-7, 0x1.9da078a47d4c7p-7,
     -0x1.07a0b45280904p-7, 0x1.ca5ae412f973p-10},
    {-0x1.d6e335ff02ba6p-65, -0x1.8bb0b545710bfp-66, -0x1.79cfe37ea7b4p-66, 0x1.437d2a625673ep-61,
     -0x1.d42a13c89ca05p-64, 0x1.6a9a1f5fc6fafp-63, -0x1.480b9e4385d51p-65, 0x1.5a5556c73e3f5p-68,
     -0x1.ac2d4704a7418p-65, -0x1.118e04896e4c2p-65, -0x1.f36be54320543p-67, 0x1.3a17d382d887ep-66,
     0x1.65c4219445346p-6, -0x1.24364cd19eb0bp-5, 0x1.65c4219445346p-6, 0x1.18aae7caaa226p-8,
     -0x1.abeedb86efbdp-4, -0x1.310d6801b8d1bp-3, -0x1.abeedb86efbdp-4, 0x1.18aae7caaa226p-8,
     0x1.5b1f2e24fe639p-65, 0x1.c24d9e188d413p-64, -0x1.2b99e102150fep-64, -0x1.0f5549313e3a1p-66,
     0x1.242938eb2b303p-63, -0x1.18aae7caaa226p-8, 0x1.abeedb86efbdp-4, 0x1.310d6801b8d1bp-3,
     0x1.abeedb86efbdp-4, -0x1.18aae7caaa226p-8, -0x1.65c4219445346p-6, 0x1.24364cd19eb0bp-5,
     -0x1.65c4219445346p-6, 0x1.13c78092aed1ap-6, 0x1.65c4219445346p-6, -0x1.24364cd19eb0bp-5,
     0x1.65c4219445346p-6, 0x1.16e8f4c436f9p-69, -0x1.16956c723c5ep-64, 0x1.9b92abc8ffbe8p-64,
     -0x1.d8f902e3f50c5p-67, -0x1.45188230b42a1p-67, -0x1.65c4219445346p-6, 0x1.24364cd19eb0bp-5,
     -0x1.65c4219445346p-6, -0x1.13c78092aed1ap-6},
    {-0x1.2ea5870857434p-64, -0x1.501b231c9742p-64, 0x1.f4c7a38de69cep-66, 0x1.34397b219db89p-65,
     -0x1.3c86444e5021p-64, 0x1.3566f933b6617p-61, -0x1.5654378727d0dp-66, 0x1.331707ec67ad9p-65,
     0x1.2a0bb223c22ffp-67, -0x1.2359c0b36cf1dp-66, -0x1.bed912b804fd7p-65, 0x1.0e819614418fcp-66,
     0x1.18aae7caaa226p-8, 0x1.d12dfb4dd3942p-75, -0x1.18aae7caaa226p-8, 0x1.65c4219445346p-6,
     -0x1.abeedb86efbdp-4, -0x1.586277836075bp-63, 0x1.abeedb86efbdp-4, -0x1.65c4219445346p-6,
     -0x1.24364cd19eb0bp-5, -0x1.310d6801b8d1bp-3, -0x1.af4df33c9ae4p-69, 0x1.310d6801b8d1bp-3,
     0x1.24364cd19eb0bp-5, 0x1.65c4219445346p-6, -0x1.abeedb86efbdp-4, 0x1.4d0c11385ab7bp-63,
     0x1.abeedb86efbdp-4, -0x1.65c4219445346p-6, 0x1.18aae7caaa226p-8, 0x1.dfb2518bccd9p-64,
     -0x1.18aae7caaa226p-8, -0x1.94696fef6656ap-67, 0x1.65c4219445346p-6, 0x1.31a569097b30fp-66,
     -0x1.65c4219445346p-6, 0x1.13c78092aed1ap-6, -0x1.24364cd19eb0bp-5, -0x1.38e47d64fec1fp-63,
     0x1.24364cd19eb0bp-5, -0x1.13c78092aed1ap-6, 0x1.65c4219445346p-6, 0x1.15f374da16b8dp-62,
     -0x1.65c4219445346p-6, -0x1.f74a00b640abcp-67},
    {0x1.d4ef76936dd08p-66, -0x1.a66f98c32c4d7p-64, -0x1.24364cd19eb0bp-5, -0x1.310d6801b8d1bp-3,
     0x1.9b4b6f05f9077p-65, 0x1.310d6801b8d1bp-3, 0x1.24364cd19eb0bp-5, 0x1.13c78092aed1ap-6,
     -0x1.24364cd19eb0bp-5, -0x1.b671cd491b3c1p-64, 0x1.24364cd19eb0bp-5, -0x1.13c78092aed1ap-6,
     -0x1.65c4219445346p-6, 0x1.18c54fe31ddcfp-64, 0x1.65c4219445346p-6, -0x1.65c4219445346p-6,
     0x1.abeedb86efbdp-4, 0x1.a752e6a0e8ddep-65, -0x1.abeedb86efbdp-4, 0x1.65c4219445346p-6,
     0x1.a7de9e571e9a1p-68, 0x1.5d3946538c684p-66, 0x1.263bab83810c6p-62, -0x1.84ed19df730edp-68,
     -0x1.3661d0a2d7a21p-65, 0x1.65c4219445346p-6, -0x1.abeedb86efbdp-4, 0x1.70616a1d10de3p-64,
     0x1.abeedb86efbdp-4, -0x1.65c4219445346p-6, 0x1.65c4219445346p-6, 0x1.001ba2eefd5dfp-64,
     -0x1.65c4219445346p-6, 0x1.1c7d464b1cb72p-67, -0x1.18aae7caaa226p-8, -0x1.8603af2241637p-69,
     0x1.18aae7caaa226p-8, 0x1.915f383b95463p-67, -0x1.a719a859c69a1p-65, 0x1.33782b5774bf4p-65,
     -0x1.56a61c6b63032p-67, 0x1.53979af7d7348p-66, 0x1.18aae7caaa226p-8, -0x1.5249863d11bdp-66,
     -0x1.18aae7caaa226p-8, 0x1.40eba0f85032cp-67},
};

} // namespace lskit::central4

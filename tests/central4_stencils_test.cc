// SPDX-License-Identifier: Apache-2.0
// Central4's stencil weights (lib/src/central4_stencils.h) derived again and compared.
//
// The compact formulas from the Taylor (Vandermonde) conditions, solved here in double: the
// weights must match the integer numerators to 1e-12. The wide Hessian stencils of the rounding
// filter by the same constrained least-squares solve in long double that operators.cpp ran at
// start-up before they became constants (central4_derivation.h): bit for bit. And independently
// of that solve: the wide stencils are exact for every polynomial of degree ≤ 5.
#include "../lib/src/central4_stencils.h"

#include "central4_derivation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace {

namespace c4 = lskit::central4;

/// Solves A x = b (n × n, row-major) by Gaussian elimination with partial pivoting.
std::vector<double> solve(std::vector<double> A, std::vector<double> b)
{
    const std::size_t n = b.size();
    for (std::size_t c = 0; c < n; ++c) {
        std::size_t piv = c;
        for (std::size_t r = c + 1; r < n; ++r)
            if (std::abs(A[r * n + c]) > std::abs(A[piv * n + c])) piv = r;
        for (std::size_t k = 0; k < n; ++k) std::swap(A[c * n + k], A[piv * n + k]);
        std::swap(b[c], b[piv]);
        for (std::size_t r = c + 1; r < n; ++r) {
            const double f = A[r * n + c] / A[c * n + c];
            for (std::size_t k = c; k < n; ++k) A[r * n + k] -= f * A[c * n + k];
            b[r] -= f * b[c];
        }
    }
    std::vector<double> x(n);
    for (std::size_t c = n; c-- > 0;) {
        double s = b[c];
        for (std::size_t k = c + 1; k < n; ++k) s -= A[c * n + k] * x[k];
        x[c] = s / A[c * n + c];
    }
    return x;
}

/// Weights w_j of φ(j), j = −2 … 2, with Σ w_j j^k = k!·[k = order] for k = 0 … 4: the 5-point
/// difference of that order, exact for polynomials of degree ≤ 4 (4th-order accurate for the first
/// derivative, and for the second by symmetry).
std::vector<double> axisWeights(int order)
{
    std::vector<double> A(25), b(5, 0.0);
    for (int k = 0; k < 5; ++k)
        for (int j = -2; j <= 2; ++j) A[std::size_t(k * 5 + j + 2)] = std::pow(double(j), k);
    b[std::size_t(order)] = order == 1 ? 1.0 : 2.0;
    return solve(A, b);
}

} // namespace

TEST(Central4Stencils, AxisWeightsSolveTheTaylorConditions)
{
    const std::vector<double> first = axisWeights(1), second = axisWeights(2);
    for (int j = 0; j < 5; ++j) {
        EXPECT_NEAR(first[std::size_t(j)] * c4::kAxisDenominator, c4::kFirstNumerators[j], 1e-12) << "offset " << j - 2;
        EXPECT_NEAR(second[std::size_t(j)] * c4::kAxisDenominator, c4::kSecondNumerators[j], 1e-12) << "offset " << j - 2;
    }
}

TEST(Central4Stencils, MixedWeightsCancelTheSecondOrderTerms)
{
    // S(p,q) of the monomial u^i v^j is (1 − (−1)^i)(1 − (−1)^j) p^i q^j: 4 p^i q^j for odd i, j.
    // φ_uv from c₁S(1,1) + c₂S(2,1) + c₃S(1,2): uv gives 1, u³v and uv³ (the h² error) give 0.
    const int pq[3][2] = {{1, 1}, {2, 1}, {1, 2}};
    const int ij[3][2] = {{1, 1}, {3, 1}, {1, 3}};
    std::vector<double> A(9), b = {1, 0, 0};
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            A[std::size_t(r * 3 + c)] = 4 * std::pow(double(pq[c][0]), ij[r][0]) * std::pow(double(pq[c][1]), ij[r][1]);
    const std::vector<double> w = solve(A, b);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(w[std::size_t(c)] * c4::kMixedDenominator, c4::kMixedNumerators[c], 1e-12);
}

TEST(Central4Stencils, WidePairsAreTheNeighbourhood)
{
    const auto pairs = central4_derivation::widePairs();
    ASSERT_EQ(pairs.size(), std::size_t(c4::kWidePairCount));
    for (std::size_t q = 0; q < pairs.size(); ++q)
        for (int a = 0; a < 3; ++a) EXPECT_EQ(c4::kWidePairs[q][a], pairs[q].v[a]) << "pair " << q;
}

TEST(Central4Stencils, WideStencilsAreTheLeastSquaresSolution)
{
    using namespace central4_derivation;
    for (int c = 0; c < 6; ++c) {
        const PairStencil cs = compactStencil(kCompA[c], kCompB[c]);
        const PairStencil ws = wideStencil(kCompA[c], kCompB[c], cs);
        EXPECT_EQ(ws.centre, c4::kWideCentre[c]) << "component " << c;
        ASSERT_EQ(ws.pair.size(), std::size_t(c4::kWidePairCount));
        for (std::size_t q = 0; q < ws.pair.size(); ++q)
            EXPECT_EQ(ws.pair[q], c4::kWidePair[c][q]) << "component " << c << ", pair " << q;
    }
}

TEST(Central4Stencils, WideStencilsAreExactToDegreeFive)
{
    // Σ w m(o) over the centre and both members of every pair, for every monomial m = x^i y^j z^k
    // of degree ≤ 5, equals ∂²m/∂x_a∂x_b at 0 (2 for x_a², 1 for x_a x_b, else 0).
    const int compA[6] = {0, 1, 2, 0, 0, 1}, compB[6] = {0, 1, 2, 1, 2, 2};
    for (int c = 0; c < 6; ++c)
        for (int d = 0; d <= 5; ++d)
            for (int i = 0; i <= d; ++i)
                for (int j = 0; j <= d - i; ++j) {
                    const int k = d - i - j;
                    const int e[3] = {i, j, k};
                    double s = c4::kWideCentre[c] * (d == 0 ? 1 : 0);
                    for (int q = 0; q < c4::kWidePairCount; ++q)
                        for (int sg : {1, -1}) {
                            double m = c4::kWidePair[c][q];
                            for (int a = 0; a < 3; ++a) m *= std::pow(double(sg * c4::kWidePairs[q][a]), e[a]);
                            s += m;
                        }
                    int want[3] = {0, 0, 0};
                    ++want[compA[c]];
                    ++want[compB[c]];
                    const bool target = e[0] == want[0] && e[1] == want[1] && e[2] == want[2];
                    const double exact = target ? (compA[c] == compB[c] ? 2.0 : 1.0) : 0.0;
                    EXPECT_NEAR(s, exact, 1e-12) << "component " << c << ", x^" << i << " y^" << j << " z^" << k;
                }
}

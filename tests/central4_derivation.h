// SPDX-License-Identifier: Apache-2.0
// The derivation of Central4's Hessian stencils (lib/src/central4_stencils.h), for the tests:
// the compact formulas written on the wide neighbourhood's pairs, and the wide estimate solved as
// the constrained least-squares (KKT) problem that operators.cpp solved at start-up before the
// weights became constants. Same algorithm, same long double arithmetic.
#pragma once

#include <cmath>
#include <stdexcept>
#include <utility>
#include <vector>

namespace central4_derivation {

/// An integer offset in index space.
struct Off {
    int v[3];
    int x() const { return v[0]; }
    int y() const { return v[1]; }
    int z() const { return v[2]; }
    int& operator[](int i) { return v[i]; }
    bool operator==(const Off& o) const { return v[0] == o.v[0] && v[1] == o.v[1] && v[2] == o.v[2]; }
    Off operator+(const Off& o) const { return Off{v[0] + o.v[0], v[1] + o.v[1], v[2] + o.v[2]}; }
};

/// A centrally symmetric stencil for one Hessian component, in index units: the centre weight
/// and one weight per offset pair ±o (applied to φ(o) + φ(−o)).
struct PairStencil {
    double centre = 0;
    std::vector<double> pair;
};

/// The offsets o of the wide neighbourhood, one of each pair ±o: 0 < |o|² ≤ 8 and o
/// lexicographically positive (46 pairs).
const std::vector<Off>& widePairs()
{
    static const std::vector<Off> pairs = [] {
        std::vector<Off> out;
        for (int x = -2; x <= 2; ++x)
            for (int y = -2; y <= 2; ++y)
                for (int z = -2; z <= 2; ++z) {
                    const int r2 = x * x + y * y + z * z;
                    const bool positive = x > 0 || (x == 0 && (y > 0 || (y == 0 && z > 0)));
                    if (r2 > 0 && r2 <= 8 && positive) out.push_back(Off{x, y, z});
                }
        return out;
    }();
    return pairs;
}

using LD = long double;

LD power(LD x, int k)
{
    LD r = 1;
    while (k-- > 0) r *= x;
    return r;
}

/// Solves A x = b (n×n, row-major) by Gaussian elimination with partial pivoting, in place.
void solveDense(std::vector<LD>& A, std::vector<LD>& b, int n)
{
    for (int c = 0; c < n; ++c) {
        int piv = c;
        for (int r = c + 1; r < n; ++r)
            if (std::fabs(A[std::size_t(r) * n + c]) > std::fabs(A[std::size_t(piv) * n + c])) piv = r;
        if (!(std::fabs(A[std::size_t(piv) * n + c]) > 1e-30L)) throw std::logic_error("operators: singular stencil system");
        if (piv != c) {
            for (int k = 0; k < n; ++k) std::swap(A[std::size_t(c) * n + k], A[std::size_t(piv) * n + k]);
            std::swap(b[c], b[piv]);
        }
        for (int r = c + 1; r < n; ++r) {
            const LD f = A[std::size_t(r) * n + c] / A[std::size_t(c) * n + c];
            if (f == 0) continue;
            for (int k = c; k < n; ++k) A[std::size_t(r) * n + k] -= f * A[std::size_t(c) * n + k];
            b[r] -= f * b[c];
        }
    }
    for (int c = n - 1; c >= 0; --c) {
        LD s = b[c];
        for (int k = c + 1; k < n; ++k) s -= A[std::size_t(c) * n + k] * b[k];
        b[c] = s / A[std::size_t(c) * n + c];
    }
}

/// The wide estimate of ∂²φ/∂x_a∂x_b: among the centrally symmetric stencils on the centre and
/// the 46 pairs that are exact for every polynomial of degree ≤ 5 (so 4th-order accurate), the
/// one minimising  Σⱼ wⱼ² + λ Σ_m (Σⱼ wⱼ m(oⱼ) − Σⱼ cⱼ m(oⱼ))²  over the degree-6 monomials m,
/// where c is the compact formula (its h⁴ truncation term is the sum over m): the first term is
/// the rounding noise (variance ∝ Σw²), the second keeps the truncation error near the compact
/// formula's. λ = 0.005 (the sphere's noise and the ellipsoid's truncation both measured in
/// tests/operators_test.cc and docs/operators.md). Computed once, in long double.
PairStencil wideStencil(int a, int b, const PairStencil& compact)
{
    constexpr LD lambda = 0.005L;
    const std::vector<Off>& pairs = widePairs();
    const int n = 1 + int(pairs.size()); // unknowns: centre, then pairs
    // Point values of a monomial x^i y^j z^k summed over a pair (even monomials only: odd ones
    // vanish on a symmetric stencil, and so does the derivative functional for a, b).
    struct Mono { int i, j, k; };
    std::vector<Mono> hard, soft;
    for (int d = 0; d <= 6; d += 2)
        for (int i = 0; i <= d; ++i)
            for (int j = 0; j <= d - i; ++j) {
                const int k = d - i - j;
                // Every monomial of even degree (x², x y, x³ y z², ...); of odd degree both the
                // moments of a symmetric stencil and the derivative functional vanish.
                (d <= 4 ? hard : soft).push_back({i, j, k});
            }
    auto row = [&](const Mono& m) {
        std::vector<LD> r(std::size_t(n), 0);
        r[0] = (m.i == 0 && m.j == 0 && m.k == 0) ? 1 : 0;
        for (std::size_t q = 0; q < pairs.size(); ++q)
            r[q + 1] = 2 * power(pairs[q].x(), m.i) * power(pairs[q].y(), m.j) * power(pairs[q].z(), m.k);
        return r;
    };
    int alpha[3] = {0, 0, 0};
    ++alpha[a];
    ++alpha[b];
    auto target = [&](const Mono& m) -> LD {
        if (m.i != alpha[0] || m.j != alpha[1] || m.k != alpha[2]) return 0;
        return a == b ? 2 : 1; // ∂²/∂x² x² = 2, ∂²/∂x∂y xy = 1
    };
    // Keep independent hard rows (modified Gram–Schmidt, twice).
    std::vector<std::vector<LD>> Q, keptRows;
    std::vector<LD> keptTargets;
    for (const Mono& m : hard) {
        std::vector<LD> r = row(m), v = r;
        LD n0 = 0;
        for (LD x : v) n0 += x * x;
        for (int pass = 0; pass < 2; ++pass)
            for (const auto& q : Q) {
                LD d = 0;
                for (int j = 0; j < n; ++j) d += q[std::size_t(j)] * v[std::size_t(j)];
                for (int j = 0; j < n; ++j) v[std::size_t(j)] -= d * q[std::size_t(j)];
            }
        LD nv = 0;
        for (LD x : v) nv += x * x;
        if (!(nv > 1e-18L * n0)) continue;
        nv = std::sqrt(nv);
        for (LD& x : v) x /= nv;
        Q.push_back(v);
        keptRows.push_back(r);
        keptTargets.push_back(target(m));
    }
    // KKT system: [G  Rᵀ; R  0] [w; μ] = [λ Sᵀ t; ℓ], G = diag(metric) + λ SᵀS, where the metric
    // counts each pair's weight twice (two voxels).
    const int mh = int(keptRows.size()), N = n + mh;
    std::vector<LD> A(std::size_t(N) * N, 0), rhs(std::size_t(N), 0);
    A[0] = 1;
    for (int j = 1; j < n; ++j) A[std::size_t(j) * N + j] = 2;
    std::vector<LD> cw(static_cast<std::size_t>(n), 0.0L);
    cw[0] = compact.centre;
    for (std::size_t q = 0; q < pairs.size(); ++q) cw[q + 1] = compact.pair[q];
    for (const Mono& m : soft) {
        const std::vector<LD> r = row(m);
        LD t = 0;
        for (int j = 0; j < n; ++j) t += r[std::size_t(j)] * cw[std::size_t(j)];
        for (int i = 0; i < n; ++i) {
            if (r[std::size_t(i)] == 0) continue;
            for (int j = 0; j < n; ++j) A[std::size_t(i) * N + j] += lambda * r[std::size_t(i)] * r[std::size_t(j)];
            rhs[std::size_t(i)] += lambda * r[std::size_t(i)] * t;
        }
    }
    for (int c = 0; c < mh; ++c) {
        for (int j = 0; j < n; ++j) {
            A[std::size_t(n + c) * N + j] = keptRows[std::size_t(c)][std::size_t(j)];
            A[std::size_t(j) * N + n + c] = keptRows[std::size_t(c)][std::size_t(j)];
        }
        rhs[std::size_t(n + c)] = keptTargets[std::size_t(c)];
    }
    solveDense(A, rhs, N);
    PairStencil w;
    w.centre = double(rhs[0]);
    w.pair.resize(pairs.size());
    for (std::size_t q = 0; q < pairs.size(); ++q) w.pair[q] = double(rhs[q + 1]);
    return w;
}

/// Component order of the Hessian stencils: xx, yy, zz, xy, xz, yz.
constexpr int kCompA[6] = {0, 1, 2, 0, 0, 1};
constexpr int kCompB[6] = {0, 1, 2, 1, 2, 2};

/// The compact 4th-order Hessian formulas (docs/operators.md) written on the wide pairs.
PairStencil compactStencil(int a, int b)
{
    const std::vector<Off>& pairs = widePairs();
    PairStencil w;
    w.pair.assign(pairs.size(), 0.0);
    auto add = [&](Off o, double v) {
        // Fold o into its pair representative; a symmetric formula gives both members the same weight.
        const bool positive = o.x() > 0 || (o.x() == 0 && (o.y() > 0 || (o.y() == 0 && o.z() > 0)));
        if (!positive) o = Off{-o.x(), -o.y(), -o.z()};
        for (std::size_t q = 0; q < pairs.size(); ++q)
            if (pairs[q] == o) {
                w.pair[q] += v;
                return;
            }
        throw std::logic_error("operators: compact offset outside the wide neighbourhood");
    };
    auto unit = [](int axis, int t) {
        Off c{0, 0, 0};
        c[axis] = t;
        return c;
    };
    if (a == b) {
        // (−φ₋₂ + 16φ₋₁ − 30φ₀ + 16φ₁ − φ₂) / 12: each pair weight applies to φ(o) + φ(−o).
        w.centre = -30.0 / 12.0;
        add(unit(a, 1), 16.0 / 12.0);
        add(unit(a, 2), -1.0 / 12.0);
    } else {
        // (10·S(1,1) − S(2,1) − S(1,2)) / 24; S(p,q) = φ(p,q) − φ(p,−q) − φ(−p,q) + φ(−p,−q).
        auto S = [&](int p, int q, double v) {
            Off pp = unit(a, p) + unit(b, q), pm = unit(a, p) + unit(b, -q);
            add(pp, v);  // φ(p,q) and φ(−p,−q)
            add(pm, -v); // φ(p,−q) and φ(−p,q)
        };
        S(1, 1, 10.0 / 24.0);
        S(2, 1, -1.0 / 24.0);
        S(1, 2, -1.0 / 24.0);
    }
    return w;
}

} // namespace central4_derivation

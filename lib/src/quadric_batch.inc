// SPDX-License-Identifier: Apache-2.0
// quadric_batch.inc — the batched (SIMD) distance kernels of Quadric::bandDistances() and
// Quadric::bandDistancesBlock(), written once on GCC vector types of W doubles.
//
// Included by quadric.cpp once per instruction set, each time inside its own namespace and under
// `#pragma GCC target` (AVX-512 with W = 8, AVX2 with W = 4, and the baseline with W = 2); the
// namespace defines `constexpr int W` and the file-level types BatchFrame, kEps, kNaN, kInf and
// kStopOrder3 are visible. quadric.cpp picks one namespace when the program loads. Wider GCC
// vectors than the target's registers get their comparisons and selects lowered lane by lane, so
// each instruction set gets its own register width.
//
// The arithmetic is that of Quadric::solve() operation by operation (the library is built with
// -ffp-contract=off: no fused multiply-adds anywhere), so a lane that the fast path accepts gives
// the same double as the scalar call, on every instruction set. Lanes the scalar fast path would
// not accept are handed back to Quadric::signedDistance().

using V = double __attribute__((vector_size(8 * W)));

/// v in every lane, of a V or (splat<Pack<U>>) a Pack.
template<class T = V>
inline T splat(double v)
{
    return T{} + v;
}
inline V vabs(V v) { return v < 0.0 ? -v : v; }
inline V vmax(V a, V b) { return a < b ? b : a; } // std::max's rule
inline V load(const double* p)
{
    V v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
inline void store(double* p, V v) { std::memcpy(p, &v, sizeof v); }
inline V select(decltype(V{} < V{}) m, V a, V b) { return m ? a : b; }

/// U registers of W lanes each, processed as one: U independent chains of the same operations,
/// so that the processor overlaps their latencies (the solve is a long chain of dependent
/// divisions). GCC would lower a single vector type wider than the registers lane by lane for
/// comparisons and selects, hence the explicit array. Element-wise operators only.
template<int U>
struct Pack {
    V v[U];
};
template<int U>
struct PackMask {
    decltype(V{} < V{}) m[U];
};
#define LSKIT_PACK_BINARY(OP)                                                                      \
    template<int U>                                                                                \
    inline Pack<U> operator OP(const Pack<U>& a, const Pack<U>& b)                                 \
    {                                                                                              \
        Pack<U> r;                                                                                 \
        for (int u = 0; u < U; ++u) r.v[u] = a.v[u] OP b.v[u];                                     \
        return r;                                                                                  \
    }                                                                                              \
    template<int U>                                                                                \
    inline Pack<U> operator OP(const Pack<U>& a, double b)                                         \
    {                                                                                              \
        Pack<U> r;                                                                                 \
        for (int u = 0; u < U; ++u) r.v[u] = a.v[u] OP b;                                          \
        return r;                                                                                  \
    }                                                                                              \
    template<int U>                                                                                \
    inline Pack<U> operator OP(double a, const Pack<U>& b)                                         \
    {                                                                                              \
        Pack<U> r;                                                                                 \
        for (int u = 0; u < U; ++u) r.v[u] = a OP b.v[u];                                          \
        return r;                                                                                  \
    }                                                                                              \
    template<int U>                                                                                \
    inline Pack<U>& operator OP##=(Pack<U>& a, const Pack<U>& b) { return a = a OP b; }            \
    template<int U>                                                                                \
    inline Pack<U>& operator OP##=(Pack<U>& a, double b) { return a = a OP b; }
LSKIT_PACK_BINARY(+)
LSKIT_PACK_BINARY(-)
LSKIT_PACK_BINARY(*)
LSKIT_PACK_BINARY(/)
#undef LSKIT_PACK_BINARY
#define LSKIT_PACK_COMPARE(OP)                                                                     \
    template<int U>                                                                                \
    inline PackMask<U> operator OP(const Pack<U>& a, const Pack<U>& b)                             \
    {                                                                                              \
        PackMask<U> r;                                                                             \
        for (int u = 0; u < U; ++u) r.m[u] = a.v[u] OP b.v[u];                                     \
        return r;                                                                                  \
    }                                                                                              \
    template<int U>                                                                                \
    inline PackMask<U> operator OP(const Pack<U>& a, double b)                                     \
    {                                                                                              \
        PackMask<U> r;                                                                             \
        for (int u = 0; u < U; ++u) r.m[u] = a.v[u] OP b;                                          \
        return r;                                                                                  \
    }
LSKIT_PACK_COMPARE(<)
LSKIT_PACK_COMPARE(<=)
LSKIT_PACK_COMPARE(>)
LSKIT_PACK_COMPARE(>=)
#undef LSKIT_PACK_COMPARE
template<int U>
inline Pack<U> operator-(const Pack<U>& a)
{
    Pack<U> r;
    for (int u = 0; u < U; ++u) r.v[u] = -a.v[u];
    return r;
}
template<int U>
inline PackMask<U> operator&(const PackMask<U>& a, const PackMask<U>& b)
{
    PackMask<U> r;
    for (int u = 0; u < U; ++u) r.m[u] = a.m[u] & b.m[u];
    return r;
}
template<int U>
inline PackMask<U>& operator&=(PackMask<U>& a, const PackMask<U>& b) { return a = a & b; }
template<int U>
inline PackMask<U> operator~(const PackMask<U>& a)
{
    PackMask<U> r;
    for (int u = 0; u < U; ++u) r.m[u] = ~a.m[u];
    return r;
}
template<int U>
inline Pack<U> select(const PackMask<U>& m, const Pack<U>& a, const Pack<U>& b)
{
    Pack<U> r;
    for (int u = 0; u < U; ++u) r.v[u] = m.m[u] ? a.v[u] : b.v[u];
    return r;
}
template<int U>
inline Pack<U> vabs(const Pack<U>& a) { return select(a < 0.0, -a, a); }
template<int U>
inline Pack<U> vmax(const Pack<U>& a, const Pack<U>& b) { return select(a < b, b, a); }
template<int U>
inline void store(double* p, const Pack<U>& a)
{
    for (int u = 0; u < U; ++u) store(p + u * W, a.v[u]);
}

/// The points' coordinates d = p − o in the canonical frame, q = R d, as solve()'s callers
/// compute them: qᵢ = (eᵢ₀d₀ + eᵢ₁d₁) + eᵢ₂d₂ (glm::dot's order).
inline void toFrame(const BatchFrame& F, V d0, V d1, V d2, V q[3])
{
    for (int i = 0; i < 3; ++i) q[i] = (splat(F.e[i][0]) * d0 + splat(F.e[i][1]) * d1) + splat(F.e[i][2]) * d2;
}

/// f at the points, as solve() computes it.
template<class T>
inline T fValue(const BatchFrame& F, const T q[3])
{
    T g0 = splat<T>(F.gam);
    for (int i = 0; i < 3; ++i) g0 += (F.lam[i] * q[i] + 2.0 * F.b[i]) * q[i];
    return g0;
}

/// The band test: ±2·band (the sign of f) where no surface point is within `band` of the point,
/// else NaN. band > 0 (may be +∞). The bound: within distance r of p, f changes by at most
/// r|∇f(p)| + r²·lmax (|f(p + δ) − f(p) − ∇f(p)·δ| = |δᵀQ₃ₓ₃δ| ≤ lmax|δ|²), so the point is
/// skipped when |f(p)| minus its rounding error exceeds that for r = band (with a relative margin
/// of 1e-9), tested squared so that no square root is needed.
inline V bandTest(const BatchFrame& F, const V q[3], double band)
{
    const V g0 = fValue(F, q);
    V gh2 = V{}, qq = V{}, bq = V{};
    for (int i = 0; i < 3; ++i) {
        const V gh = splat(F.lam[i]) * q[i] + F.b[i]; // ½∇f in the frame
        gh2 += gh * gh;
        qq += q[i] * q[i];
        bq += F.b[i] * q[i];
    }
    // The rounding error of f is below 4ε·mag0 (see solve()); mag0 ≤ |γ| + lmax|q|² + 2Σ|bᵢqᵢ|,
    // and b has at most one non-zero component, so 8ε(|γ| + lmax|q|² + 2|b·q|) bounds it with room
    // to spare for the rounding of the bound itself.
    const V err = 8.0 * kEps * ((std::abs(F.gam) + F.lmax * qq) + 2.0 * vabs(bq));
    // Skip when |f| − rounding > (r|∇f| + r²·lmax)(1 + 1e-9), squared (no root):
    // Y = |f| − rounding − r²·lmax(1 + 1e-9) > 0 and Y² > r²(1 + 1e-9)²|∇f|², |∇f|² = 4·gh2.
    const double m = 1.0 + 1e-9;
    const V Y = (vabs(g0) - err) - band * band * F.lmax * m;
    const auto far = (Y > 0.0) & (Y * Y > (4.0 * band * band * m * m) * gh2);
    return far ? (g0 > 0.0 ? splat(2.0 * band) : splat(-2.0 * band)) : splat(kNaN);
}

/// signedDistance() of the points with frame coordinates q, or NaN for a lane that the caller
/// must recompute with signedDistance() (the scalar fast path would not accept it either: on the
/// surface, not finite, far away, near a medial axis). The fast path of solve(): two Householder
/// steps from t = 0 with its acceptance tests. Linear = false is for quadrics without a linear
/// term (b = 0: ellipsoids, hyperboloids, cones, cylinders), where every term in b is an exact zero
/// and is left out: the same doubles, fewer operations.
template<bool Linear, class T>
inline void solveLanes(const BatchFrame& F, const T q[3], double* out)
{
    const T g0 = fValue(F, q), G0 = vabs(g0);
    T mag0 = splat<T>(std::abs(F.gam));
    for (int i = 0; i < 3; ++i) {
        mag0 += std::abs(F.lam[i]) * q[i] * q[i];
        if constexpr (Linear) mag0 += 2.0 * vabs(F.b[i] * q[i]);
    }
    const auto redo = ~(G0 > 4.0 * kEps * mag0); // on the surface or not finite: the scalar path decides
    const T sigma = select(g0 > 0.0, splat<T>(1.0), splat<T>(-1.0));
    T Sl[3], Sb[3];
    for (int i = 0; i < 3; ++i) {
        Sl[i] = sigma * F.lam[i];
        Sb[i] = sigma * F.b[i];
    }
    const T Sgam = sigma * F.gam;
    T gt = T{}, gtt = T{}, gttt = T{};
    for (int i = 0; i < 3; ++i) {
        T w = Sl[i] * q[i];
        if constexpr (Linear) w += Sb[i];
        const T w2 = w * w;
        gt += w2;
        gtt += Sl[i] * w2;
        gttt += Sl[i] * Sl[i] * w2;
    }
    gt *= -2.0;
    gtt *= 6.0;
    gttt *= -24.0;
    const T gt2 = gt * gt, gt3 = gt2 * gt, a2 = G0 * gtt, a3 = G0 * G0 * gttt;
    const T Dn = -6.0 * gt3 + 6.0 * a2 * gt - a3, N = 3.0 * G0 * (2.0 * gt2 - a2);
    auto ok = (vabs(a2) <= gt2) & (vabs(a3) <= -gt3) & (-Dn * gt > 0.5 * gt2 * gt2);
    T id[3], z[3], u[3];
    for (int i = 0; i < 3; ++i) {
        const T dD = Dn + N * Sl[i];
        ok &= dD >= 0.25 * Dn;
        id[i] = Dn / dD;
    }
    const T t1 = N / Dn;
    T g = Sgam, nl = T{};
    gt = gtt = gttt = T{};
    for (int i = 0; i < 3; ++i) {
        z[i] = Linear ? (q[i] - t1 * Sb[i]) * id[i] : q[i] * id[i];
        const T lz = Sl[i] * z[i], w = Linear ? lz + Sb[i] : lz, w2 = w * w * id[i];
        u[i] = Sl[i] * id[i];
        g += (Linear ? lz + 2.0 * Sb[i] : lz) * z[i];
        gt += w2;
        gtt += u[i] * w2;
        gttt += u[i] * u[i] * w2;
        nl = vmax(nl, vabs(u[i]));
    }
    gt *= -2.0;
    gtt *= 6.0;
    gttt *= -24.0;
    const T h2 = gt * gt, h3 = h2 * gt, b2 = g * gtt, b3 = g * g * gttt;
    const T D2 = -6.0 * h3 + 6.0 * b2 * gt - b3, N2 = 3.0 * g * (2.0 * h2 - b2);
    ok &= (vabs(b2) <= h2) & (vabs(b3) <= -h3) & (-D2 * gt > 0.5 * h2 * h2) & (vabs(N2) * nl <= kStopOrder3 * D2);
    const T dt = N2 / D2;
    T s2 = T{};
    for (int i = 0; i < 3; ++i) {
        const T v = dt * u[i];
        z[i] = z[i] * (1.0 - v * (1.0 - v * (1.0 - v)));
        if constexpr (Linear) z[i] -= dt * Sb[i];
        const T dq = q[i] - z[i];
        s2 = i == 0 ? dq * dq : s2 + dq * dq;
    }
    const T res = select(ok & ~redo, s2, splat<T>(kNaN));
    constexpr int L = int(sizeof(T) / sizeof(double));
    double r[L], sg[L];
    store(r, res);
    store(sg, sigma);
    for (int k = 0; k < L; ++k) out[k] = sg[k] * std::sqrt(r[k]); // (vectorised: vsqrtpd)
}

/// Registers of W lanes that one call of the solve processes together (see Pack).
constexpr int kSolveRegisters = 2;

/// Lanes still to solve, in the frame: coordinates and the output slot of each.
struct Survivors {
    static constexpr int kCap = 512 + kSolveRegisters * W; // a block, plus padding to a whole call
    alignas(64) double q[3][kCap];
    alignas(64) std::int32_t slot[kCap];
    int n = 0;

    /// Appends the first `count` lanes of q whose band-test result `res` is NaN, and writes res to
    /// out[slot0 + k] for those lanes (the survivors' entries are overwritten by solve()).
    void add(const V qv[3], V res, double* out, int slot0, int count = W)
    {
#ifdef LSKIT_BATCH_AVX512
        // Compress the surviving lanes into place, a vector at a time.
        const __mmask8 first = __mmask8((1u << count) - 1);
        const __mmask8 m = _mm512_cmp_pd_mask(res, res, _CMP_UNORD_Q) & first;
        _mm512_mask_storeu_pd(out + slot0, first, res);
        for (int i = 0; i < 3; ++i) _mm512_storeu_pd(q[i] + n, _mm512_maskz_compress_pd(m, qv[i]));
        const __m256i lanes = _mm256_add_epi32(_mm256_set1_epi32(slot0), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(slot + n), _mm256_maskz_compress_epi32(m, lanes));
        n += __builtin_popcount(m);
#else
        double a[3][W], r[W];
        for (int i = 0; i < 3; ++i) store(a[i], qv[i]);
        store(r, res);
        for (int k = 0; k < count; ++k) { // branch-free
            out[slot0 + k] = r[k];
            for (int i = 0; i < 3; ++i) q[i][n] = a[i][k];
            slot[n] = slot0 + k;
            n += std::isnan(r[k]) ? 1 : 0;
        }
#endif
    }

    /// Solves every survivor into out[slot]; `point(slot)` gives the world point of a slot for the
    /// lanes that the fast path hands back to Quadric::signedDistance().
    template<class PointOf>
    void solve(const Quadric& Q, const BatchFrame& F, double* out, const PointOf& point)
    {
        if (n == 0) return;
        constexpr int B = kSolveRegisters * W; // lanes per call
        for (int l = n; l < ((n + B - 1) / B) * B; ++l) // pad with a live lane
            for (int i = 0; i < 3; ++i) q[i][l] = q[i][0];
        for (int l = 0; l < n; l += B) {
            Pack<kSolveRegisters> qv[3];
            for (int i = 0; i < 3; ++i)
                for (int u = 0; u < kSolveRegisters; ++u) qv[i].v[u] = load(q[i] + l + u * W);
            double d[B];
            if (F.linear) solveLanes<true>(F, qv, d);
            else solveLanes<false>(F, qv, d);
            const int m = std::min(B, n - l);
            for (int k = 0; k < m; ++k) {
                const int s = slot[l + k];
                out[s] = std::isnan(d[k]) ? Q.signedDistance(point(s)) : d[k];
            }
        }
        n = 0;
    }
};

/// Quadric::bandDistances() on this instruction set: chunks of 64 points, the band test on all
/// of them, then the exact solve on the survivors only, packed W to a batch.
inline void pointsKernel(const Quadric& Q, const BatchFrame& frame, const glm::dvec3* p, std::size_t n, double band,
                         double* out)
{
    const BatchFrame F = frame; // (see blockKernel)
    const bool cull = band > 0.0 && band < kInf; // (NaN or ≤ 0: no culling rather than wrong culling)
    constexpr std::size_t C = 64;
    Survivors live;
    for (std::size_t k0 = 0; k0 < n; k0 += C) {
        const std::size_t m = std::min(C, n - k0);
        double* o = out + k0;
        const glm::dvec3* pc = p + k0;
        for (std::size_t l = 0; l < m; l += W) {
            double x[W], y[W], z[W];
            for (int k = 0; k < W; ++k) { // a short tail is padded with its last point
                const glm::dvec3& v = pc[std::min(l + k, m - 1)];
                x[k] = v.x - F.o[0];
                y[k] = v.y - F.o[1];
                z[k] = v.z - F.o[2];
            }
            V qv[3];
            toFrame(F, load(x), load(y), load(z), qv);
            const V res = cull ? bandTest(F, qv, band) : splat(kNaN);
            live.add(qv, res, o, int(l), int(std::min<std::size_t>(W, m - l)));
        }
        live.solve(Q, F, o, [&](int s) { return pc[s]; });
    }
}

/// Quadric::bandDistancesBlock() on this instruction set. Rows of 8 points along z are culled
/// whole first (the band test at the row's midpoint with the band grown by the half-length of the
/// row, 3.5·h, and a margin for the rounding of the points' coordinates); the points of the rows
/// that remain get their own band test, and the survivors are solved W at a time.
inline void blockKernel(const Quadric& Q, const BatchFrame& frame, const int o[3], double h, double band,
                        double* out)
{
    // A local copy: stores to out cannot alias it, so its constants stay in registers.
    const BatchFrame F = frame;
    const bool cull = band > 0.0 && band < kInf;
    double dz[8];
    for (int k = 0; k < 8; ++k) dz[k] = double(o[2] + k) * h - F.o[2];
    const auto point = [&](int s) {
        return glm::dvec3(double(o[0] + (s >> 6)) * h, double(o[1] + ((s >> 3) & 7)) * h, double(o[2] + (s & 7)) * h);
    };
    // Row culling: the rows (i, j) for j = j0 … j0 + W − 1 at once (W divides 8).
    const double rowBand = band + 3.5 * h + 1e-6 * h;
    const double zMid = (double(o[2]) + 3.5) * h - F.o[2];
    Survivors live;
    for (int i = 0; i < 8; ++i) {
        const double dx = double(o[0] + i) * h - F.o[0];
        // rowTest[j]: NaN when row (i, j) may reach into the band, else ±2·rowBand with f's sign.
        alignas(64) double rowTest[8];
        if (cull) {
            for (int j0 = 0; j0 < 8; j0 += W) {
                double y[W];
                for (int k = 0; k < W; ++k) y[k] = double(o[1] + j0 + k) * h - F.o[1];
                V qv[3];
                toFrame(F, splat(dx), load(y), splat(zMid), qv);
                store(rowTest + j0, bandTest(F, qv, rowBand));
            }
        } else {
            for (int j = 0; j < 8; ++j) rowTest[j] = kNaN;
        }
        for (int j = 0; j < 8; ++j) {
            const int row = (i << 6) | (j << 3);
            if (!std::isnan(rowTest[j])) {
                // No surface point within band + 3.5h of the midpoint: every point of the row is
                // farther than band from the surface, and f has one sign on the row.
                const V v = splat(std::copysign(2.0 * band, rowTest[j]));
                for (int k0 = 0; k0 < 8; k0 += W) store(out + row + k0, v);
                continue;
            }
            const double dy = double(o[1] + j) * h - F.o[1];
            for (int k0 = 0; k0 < 8; k0 += W) {
                // qᵢ = (eᵢ₀dx + eᵢ₁dy) + eᵢ₂dz: the first sum is the same double in every lane.
                V qv[3];
                toFrame(F, splat(dx), splat(dy), load(dz + k0), qv);
                live.add(qv, cull ? bandTest(F, qv, band) : splat(kNaN), out, row + k0);
            }
        }
    }
    live.solve(Q, F, out, point);
}

// SPDX-License-Identifier: Apache-2.0
#include "lskit/union_raster.h"

#include "build_piece.h"
#include "distance_functors.h"
#include "rasterize_kernel.h"
#include "simd_level.h"

#include "lskit/error.h"

#include <openvdb/tools/Prune.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace lskit {

namespace {

using detail::Coord;
using detail::CoordBBox;
using detail::Int1T;
using detail::Int2T;
using detail::LeafT;
using detail::RootT;

struct SphereKernels;

/// The band geometry every evaluation shares.
struct Geometry {
    double vs = 0, band = 0;
    float bg = 0;
    bool floatBand = false;                 ///< bg == band (see sphereLeafBlocks())
    const SphereKernels* kernels = nullptr; ///< the sphere kernels for this processor
};

/// The centre value of the node of `dim` voxels at `o` for one distance function, and whether
/// the node may hold band voxels — the same expressions as SparseRasterizer::centre(), so that
/// every item is culled exactly as its own rasterization culls it.
template<class Fn>
double centreValue(const Fn& fn, const Coord& o, int dim, const Geometry& g, bool& near)
{
    const double h = 0.5 * (dim - 1);
    const glm::dvec3 c((o.x() + h) * g.vs, (o.y() + h) * g.vs, (o.z() + h) * g.vs);
    const double reach = g.band + std::sqrt(3.0) * h * g.vs;
    const double d = detail::voxelValue(fn, c, reach * (1 + 2e-9) + 2e-9 * g.vs, 0);
    near = !(std::abs(d) >= reach * (1 + 1e-9) + 1e-9 * g.vs);
    return d;
}

/// Octant n (0..7) of a leaf covers voxels x ∈ [sx, sx+4) etc. with sx = (n >> 2 & 1) · 4.
inline int octantOf(int x, int y, int z) { return ((x >> 2) << 2) | ((y >> 2) << 1) | (z >> 2); }

/// v = min(v, −background) on the 4³ octant of the leaf values v at (sx, sy, sz): an item that
/// holds the whole octant deeper inside than the band.
inline void markOctantInside(float* v, int sx, int sy, int sz, float bg)
{
    for (int x = sx; x < sx + 4; ++x)
        for (int y = sy; y < sy + 4; ++y)
            for (int z = sz; z < sz + 4; ++z) {
                float& t = v[(x << 6) | (y << 3) | z];
                t = std::min(t, -bg);
            }
}

/// v = min(v, −background) on the whole leaf: an item that holds it deeper inside than the band.
inline void markLeafInside(float* v, float bg)
{
    for (int n = 0; n < int(LeafT::SIZE); ++n) v[n] = std::min(v[n], -bg);
}

/// One item's contribution to the values `v` (leaf order, float, initialised to +background) of
/// the leaf at `o`: v[n] = min(v[n], item value), where the item value is what the item's own
/// rasterization stores there before clamping (its exact float distance in its band, ±background
/// in the leaves, octants and nodes its culling skips). `done` has bit k set for octants already
/// entirely at or below −background, which no further item can change.
template<class Fn>
void leafContribution(const Fn& fn, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    bool near = false;
    const double dl = centreValue(fn, o, 8, g, near);
    if (!near) {
        if (dl < 0) {
            markLeafInside(v, g.bg);
            done = 0xff;
        }
        return;
    }
    if constexpr (detail::HasBandBlock<Fn>::value) {
        alignas(64) double out[LeafT::SIZE];
        fn.bandDistancesBlock(o, g.vs, g.band, out);
        for (int n = 0; n < int(LeafT::SIZE); ++n) v[n] = std::min(v[n], float(out[n]));
    } else {
        for (int k = 0; k < 8; ++k) {
            if (done & (1u << k)) continue;
            const int sx = (k >> 2) * 4, sy = ((k >> 1) & 1) * 4, sz = (k & 1) * 4;
            bool nearOct = false;
            const double dc = centreValue(fn, o.offsetBy(sx, sy, sz), 4, g, nearOct);
            if (!nearOct) {
                if (std::signbit(dc)) {
                    markOctantInside(v, sx, sy, sz, g.bg);
                    done |= std::uint8_t(1u << k);
                }
                continue;
            }
            bool allInside = true;
            for (int x = sx; x < sx + 4; ++x) {
                const double px = double(o.x() + x) * g.vs;
                for (int y = sy; y < sy + 4; ++y) {
                    const double py = double(o.y() + y) * g.vs;
                    float* row = v + ((x << 6) | (y << 3));
                    for (int z = sz; z < sz + 4; ++z) {
                        const float f =
                            float(detail::voxelValue(fn, glm::dvec3(px, py, double(o.z() + z) * g.vs), g.band, 0));
                        row[z] = std::min(row[z], f);
                        allInside = allInside && row[z] <= -g.bg;
                    }
                }
            }
            if (allInside) done |= std::uint8_t(1u << k);
        }
    }
}

/// centreValue() for a sphere at the identity placement, deciding the clear cases from the
/// squared distance without a square root: when |c − centre|² is well beyond (r + limit)² or
/// well within (r − limit)², the exact test would say "not near" with that sign; it returns then
/// ±2·limit (only the sign and "not near" are used). Otherwise it is centreValue() itself.
inline double sphereCentre(const Sphere& s, const Coord& o, int dim, const Geometry& g, bool& near)
{
    const double h = 0.5 * (dim - 1);
    const glm::dvec3 c((o.x() + h) * g.vs, (o.y() + h) * g.vs, (o.z() + h) * g.vs);
    const double reach = g.band + std::sqrt(3.0) * h * g.vs;
    const double lim = reach * (1 + 1e-9) + 1e-9 * g.vs;
    const glm::dvec3 d = c - s.center;
    const double q = (d.x * d.x + d.y * d.y) + d.z * d.z;
    const double hi = s.radius + lim, lo = s.radius - lim;
    if (q > hi * hi * (1 + 1e-12)) {
        near = false;
        return 2 * lim;
    }
    if (lo > 0 && q < lo * lo * (1 - 1e-12)) {
        near = false;
        return -2 * lim;
    }
    return centreValue(detail::LocalDistance<Sphere>{s}, o, dim, g, near);
}

/// The 4 voxels of a block along z: row[k] = min(row[k], float(sqrt(s2 + dz[k]) − r)), as
/// Sphere::distance() computes it, sqrt((dx·dx + dy·dy) + dz·dz) − r.
struct BlockBase {
    static void apply(float* row, double s2, const double* dz, double r)
    {
        for (int k = 0; k < 4; ++k) row[k] = std::min(row[k], float(std::sqrt(s2 + dz[k]) - r));
    }
    /// apply() on the 8 voxels of a leaf's row (dz: their 8 dz²).
    static void apply8(float* row, double s2, const double* dz, double r)
    {
        apply(row, s2, dz, r);
        apply(row + 4, s2, dz + 4, r);
    }
    /// v[k] = min(v[k], f) for k < n (n a multiple of 4).
    static void fillMin(float* v, int n, float f)
    {
        for (int k = 0; k < n; ++k) v[k] = std::min(v[k], f);
    }
};
#if defined(__GNUC__) && defined(__x86_64__)
#define LSKIT_UNION_SIMD 1
/// BlockBase with the 4 lanes in one AVX2 register: the same IEEE operations lane by lane (add,
/// correctly rounded square root, subtract, round to float; min(f, row) is f < row ? f : row,
/// as std::min(row, f)), so the same bits.
struct BlockAvx2 {
    __attribute__((target("avx2"))) static void apply(float* row, double s2, const double* dz, double r)
    {
        const __m256d d = _mm256_sub_pd(_mm256_sqrt_pd(_mm256_add_pd(_mm256_set1_pd(s2), _mm256_loadu_pd(dz))),
                                        _mm256_set1_pd(r));
        _mm_storeu_ps(row, _mm_min_ps(_mm256_cvtpd_ps(d), _mm_loadu_ps(row)));
    }
    __attribute__((target("avx2"))) static void apply8(float* row, double s2, const double* dz, double r)
    {
        apply(row, s2, dz, r);
        apply(row + 4, s2, dz + 4, r);
    }
    __attribute__((target("avx2"))) static void fillMin(float* v, int n, float f)
    {
        const __m128 fv = _mm_set1_ps(f);
        for (int k = 0; k < n; k += 4) _mm_storeu_ps(v + k, _mm_min_ps(fv, _mm_loadu_ps(v + k)));
    }
};
/// BlockAvx2 with a whole row of 8 voxels in one AVX-512 register (the same operations).
struct BlockAvx512 : BlockAvx2 {
    __attribute__((target("avx512f,avx512dq,avx512vl"))) static void apply8(float* row, double s2, const double* dz,
                                                                            double r)
    {
        // (The maskz forms with every lane selected: GCC 12 warns about the undefined source
        // operand of the plain _mm512_sqrt_pd and _mm512_cvtpd_ps.)
        const __m512d d = _mm512_sub_pd(
            _mm512_maskz_sqrt_pd(0xff, _mm512_add_pd(_mm512_set1_pd(s2), _mm512_loadu_pd(dz))), _mm512_set1_pd(r));
        _mm256_storeu_ps(row, _mm256_min_ps(_mm512_maskz_cvtpd_ps(0xff, d), _mm256_loadu_ps(row)));
    }
};
#endif

/// The rows of one near octant (origin o + (sx, sy, sz)) for a sphere: v = min(v, float(d)) on
/// every row within the reach (rows beyond it would hold values ≥ background, which change
/// nothing), d computed as Sphere::distance() does, 4 voxels along z at a time (Block::apply).
template<class Block>
void sphereOctantRows(float* v, const Coord& o, int sx, int sy, int sz, const glm::dvec3& c, double r, double lim2,
                      double vs)
{
    alignas(32) double dz[4];
    for (int z = 0; z < 4; ++z) {
        const double t = double(o.z() + sz + z) * vs - c.z;
        dz[z] = t * t;
    }
    for (int x = sx; x < sx + 4; ++x) {
        const double dx = double(o.x() + x) * vs - c.x;
        const double dxx = dx * dx;
        for (int y = sy; y < sy + 4; ++y) {
            const double dy = double(o.y() + y) * vs - c.y;
            const double s2 = dxx + dy * dy;
            if (s2 > lim2) continue; // the whole row is beyond the reach
            Block::apply(v + ((x << 6) | (y << 3) | sz), s2, dz, r);
        }
    }
}

/// leafContribution() for a sphere at the identity placement, with the same values, skipping
/// the voxels whose value cannot change the leaf: within an octant that is near (evaluated in
/// full by the sphere's own rasterization), a voxel at distance ≥ radius + background from the
/// centre holds a value ≥ background, which min() with the initial +background leaves as it is.
/// The distance is computed as Sphere::distance() does, glm::length(p − c) − r =
/// sqrt((dx·dx + dy·dy) + dz·dz) − r, operation for operation, so the bits are the same.
template<class Block>
void sphereLeafOctants(const Sphere& s, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    bool near = false;
    const double dl = sphereCentre(s, o, 8, g, near);
    if (!near) {
        if (dl < 0) {
            markLeafInside(v, g.bg);
            done = 0xff;
        }
        return;
    }
    const double reach = s.radius + double(g.bg);
    const double lim2 = reach * reach * (1 + 1e-9);
    const glm::dvec3 c = s.center;
    const double r = s.radius;
    for (int k = 0; k < 8; ++k) {
        if (done & (1u << k)) continue;
        const int sx = (k >> 2) * 4, sy = ((k >> 1) & 1) * 4, sz = (k & 1) * 4;
        bool nearOct = false;
        const double dc = sphereCentre(s, o.offsetBy(sx, sy, sz), 4, g, nearOct);
        if (!nearOct) {
            if (std::signbit(dc)) {
                markOctantInside(v, sx, sy, sz, g.bg);
                done |= std::uint8_t(1u << k);
            }
            continue;
        }
        sphereOctantRows<Block>(v, o, sx, sy, sz, c, r, lim2, g.vs);
        // Only a sphere larger than the band and an octant can hold a whole octant inside.
        if (!(r > double(g.bg) + 3 * g.vs)) continue;
        bool allInside = true;
        for (int x = sx; x < sx + 4 && allInside; ++x)
            for (int y = sy; y < sy + 4; ++y)
                for (int z = sz; z < sz + 4; ++z) allInside = allInside && v[(x << 6) | (y << 3) | z] <= -g.bg;
        if (allInside) done |= std::uint8_t(1u << k);
    }
}

/// sphereLeafOctants() where the background is the band (g.bg == g.band: a float, e.g. a voxel
/// size that is a power of two), without the per-octant culling tests: the leaf's 4-voxel blocks
/// along z are visited row by row, and a block
///   - beyond the reach (every voxel at |p − c|² > (r + bg)²·(1 + 1e-9)) is left as it is: its
///     values would be ≥ background;
///   - deep inside (every voxel at |p − c|² < (r − bg)²·(1 − 1e-9), r − bg > r/1000) gets
///     min(v, −background) without a square root: its values would be < −background;
///   - else gets v = min(v, float(d)), d as Sphere::distance() computes it (Block::apply).
/// The grid is the same as sphereLeafOctants()'s: with background == band, what a voxel becomes
/// depends only on which of the classes (−∞, −bg], (−bg, bg), [bg, ∞) the value min_i v_i falls
/// in and, in the middle one, on its value; an octant the culling skips holds values of the
/// outer classes (its voxels are farther than the band from the surface, with the centre's
/// sign), which are what this function leaves or writes there, and the middle class gets the
/// same float(d) from both. (With background > band a voxel between band and background from the
/// surface would be active where its octant is evaluated and not where it is culled: then
/// sphereLeafOctants() is used.)
template<class Block>
void sphereLeafBlocks(const Sphere& s, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    bool near = false;
    const double dl = sphereCentre(s, o, 8, g, near);
    if (!near) {
        if (dl < 0) {
            Block::fillMin(v, LeafT::SIZE, -g.bg);
            done = 0xff;
        }
        return;
    }
    const double r = s.radius, bg = double(g.bg);
    const double reach = r + bg, lim2 = reach * reach * (1 + 1e-9);
    const double inner = r - bg;
    const double in2 = inner > 1e-3 * r ? inner * inner * (1 - 1e-9) : -1.0;
    const glm::dvec3 c = s.center;
    alignas(32) double dz2[8];
    for (int z = 0; z < 8; ++z) {
        const double t = double(o.z() + z) * g.vs - c.z;
        dz2[z] = t * t;
    }
    // The smallest and largest dz² of each block: the block is beyond the reach when even its
    // smallest exceeds the room left by the row, deep inside when even its largest fits.
    const double lo[2] = {std::min(std::min(dz2[0], dz2[1]), std::min(dz2[2], dz2[3])),
                          std::min(std::min(dz2[4], dz2[5]), std::min(dz2[6], dz2[7]))};
    const double hi[2] = {std::max(std::max(dz2[0], dz2[1]), std::max(dz2[2], dz2[3])),
                          std::max(std::max(dz2[4], dz2[5]), std::max(dz2[6], dz2[7]))};
    const float inside = -g.bg;
    for (int x = 0; x < 8; ++x) {
        const double dx = double(o.x() + x) * g.vs - c.x;
        const double dxx = dx * dx;
        if (dxx > lim2) continue;
        for (int y = 0; y < 8; ++y) {
            const double dy = double(o.y() + y) * g.vs - c.y;
            const double s2 = dxx + dy * dy;
            const double room = lim2 - s2; // a voxel is within the reach when dz² ≤ room
            if (room < 0) continue;        // the whole row is beyond the reach
            float* row = v + ((x << 6) | (y << 3));
            // Per block: 0 beyond the reach, 1 deep inside, 2 evaluated.
            int kind[2];
            for (int b = 0; b < 2; ++b) kind[b] = lo[b] > room ? 0 : s2 + hi[b] < in2 ? 1 : 2;
            if (kind[0] == 2 && kind[1] == 2) {
                Block::apply8(row, s2, dz2, r);
                continue;
            }
            for (int b = 0; b < 2; ++b) {
                if (kind[b] == 1) Block::fillMin(row + 4 * b, 4, inside);
                else if (kind[b] == 2) Block::apply(row + 4 * b, s2, dz2 + 4 * b, r);
            }
        }
    }
}

/// The per-(leaf, sphere) kernels for one instruction set.
struct SphereKernels {
    void (*octants)(const Sphere&, const Coord&, const Geometry&, float*, std::uint8_t&);
    void (*blocks)(const Sphere&, const Coord&, const Geometry&, float*, std::uint8_t&);
};

void sphereLeafOctantsBase(const Sphere& s, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    sphereLeafOctants<BlockBase>(s, o, g, v, done);
}
void sphereLeafBlocksBase(const Sphere& s, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    sphereLeafBlocks<BlockBase>(s, o, g, v, done);
}
#if LSKIT_UNION_SIMD
// flatten: the blocks inlined, in AVX2 code (see particleScatterAvx2).
__attribute__((target("avx2"), flatten)) void sphereLeafOctantsAvx2(const Sphere& s, const Coord& o,
                                                                    const Geometry& g, float* v, std::uint8_t& done)
{
    sphereLeafOctants<BlockAvx2>(s, o, g, v, done);
}
__attribute__((target("avx2"), flatten)) void sphereLeafBlocksAvx2(const Sphere& s, const Coord& o,
                                                                   const Geometry& g, float* v, std::uint8_t& done)
{
    sphereLeafBlocks<BlockAvx2>(s, o, g, v, done);
}
__attribute__((target("avx512f,avx512dq,avx512vl"), flatten)) void
sphereLeafBlocksAvx512(const Sphere& s, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    sphereLeafBlocks<BlockAvx512>(s, o, g, v, done);
}
#endif

/// The widest instruction set the sphere kernels may use: 2 = AVX-512, 1 = AVX2, 0 = baseline
/// (detail::simdLevel(), as the quadric kernels: LSKIT_SIMD lowers it).
int sphereIsa()
{
#if LSKIT_UNION_SIMD
    return detail::simdLevel();
#else
    return 0;
#endif
}

bool useAvx2() { return sphereIsa() >= 1; }

const SphereKernels& sphereKernels()
{
    static const SphereKernels base{&sphereLeafOctantsBase, &sphereLeafBlocksBase};
#if LSKIT_UNION_SIMD
    static const SphereKernels avx2{&sphereLeafOctantsAvx2, &sphereLeafBlocksAvx2};
    static const SphereKernels avx512{&sphereLeafOctantsAvx2, &sphereLeafBlocksAvx512};
    if (sphereIsa() == 2) return avx512;
    if (sphereIsa() == 1) return avx2;
#endif
    return base;
}

/// A sphere at the identity placement into the leaf at `o`: sphereLeafBlocks() where the
/// background is the band, else sphereLeafOctants() (the same grid; see there).
void sphereLeafContribution(const Sphere& s, const Coord& o, const Geometry& g, float* v, std::uint8_t& done)
{
    (g.floatBand ? g.kernels->blocks : g.kernels->octants)(s, o, g, v, done);
}

/// The most voxels a particle's reach box may span along an axis (particleScatterWith()'s arrays).
constexpr int kParticleSpan = 80;

/// Scatters one sphere at the identity placement into the leaves of the internal node of 128³
/// voxels at `node` (leaves[n] for the node's child n, allocated on first touch and filled with
/// +background; data[n] its value buffer, kept beside it so that a block's store needs no call
/// into the leaf): v = min(v, float(d)) on every voxel within its reach, |p − c|² ≤ (r + bg)²·(1 +
/// 1e-9), in 4-voxel blocks along z (Block::apply). A block is visited when one of its voxels may
/// be within the reach (the smallest dz² of its 4 voxels, tabulated once per sphere, against the
/// row's lim² − s²); the others hold values ≥ background there, which min() with the initial
/// +background leaves as they are, so skipping them (and not allocating a leaf that only they
/// would touch) changes no value and no active state. The caller guarantees that the reach box
/// spans at most kParticleSpan − 8 voxels.
template<class Block>
void particleScatterWith(const Sphere& s, const Coord& node, double vs, float bg, LeafT** leaves, float** data)
{
    const glm::dvec3 c = s.center;
    const double r = s.radius, reach = r + double(bg), lim2 = reach * reach * (1 + 1e-9);
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::max(int(std::floor((c[a] - reach) / vs)) - 1, node[a]);
        hi[a] = std::min(int(std::ceil((c[a] + reach) / vs)) + 1, node[a] + int(Int1T::DIM) - 1);
        if (lo[a] > hi[a]) return;
    }
    // dz² on the 4-aligned z range around the box (a block never leaves the node: it is
    // 128-aligned), and the smallest of each block's four.
    const int za = lo[2] & ~3, zb = hi[2] | 3, nb = (zb - za + 1) >> 2;
    alignas(32) double dz2[kParticleSpan];
    double bmin[kParticleSpan / 4];
    for (int z = za; z <= zb; ++z) {
        const double t = double(z) * vs - c.z;
        dz2[z - za] = t * t;
    }
    for (int b = 0; b < nb; ++b)
        bmin[b] = std::min(std::min(dz2[4 * b], dz2[4 * b + 1]), std::min(dz2[4 * b + 2], dz2[4 * b + 3]));
    for (int x = lo[0]; x <= hi[0]; ++x) {
        const double dx = double(x) * vs - c.x;
        const double dxx = dx * dx;
        if (dxx > lim2) continue;
        const int sx = ((x - node[0]) >> 3) << 8, vx = (x & 7) << 6;
        for (int y = lo[1]; y <= hi[1]; ++y) {
            const double dy = double(y) * vs - c.y;
            const double s2 = dxx + dy * dy;
            const double room = lim2 - s2; // a voxel is within the reach when dz² ≤ room
            if (room < 0) continue;        // the whole row is beyond the reach
            const int sxy = sx | (((y - node[1]) >> 3) << 4), vxy = vx | ((y & 7) << 3);
            for (int b = 0; b < nb; ++b) {
                if (bmin[b] > room) continue;
                const int z = za + 4 * b;
                const int slot = sxy | ((z - node[2]) >> 3);
                float* v = data[slot];
                if (!v) {
                    auto* leaf = new LeafT(openvdb::PartialCreate(), Coord(x & ~7, y & ~7, z & ~7), bg, false);
                    leaf->buffer().allocate(); // filled here, once: no fill by the constructor
                    v = leaf->buffer().data();
                    std::fill(v, v + LeafT::SIZE, bg);
                    leaves[slot] = leaf;
                    data[slot] = v;
                }
                Block::apply(v + (vxy | (z & 7)), s2, dz2 + 4 * b, r);
            }
        }
    }
}

void particleScatterBase(const Sphere& s, const Coord& node, double vs, float bg, LeafT** leaves, float** data)
{
    particleScatterWith<BlockBase>(s, node, vs, bg, leaves, data);
}
#if LSKIT_UNION_SIMD
// flatten: everything inlined here, in AVX2 code (BlockAvx2::apply cannot be inlined into a
// function compiled for the baseline).
__attribute__((target("avx2"), flatten)) void particleScatterAvx2(const Sphere& s, const Coord& node, double vs,
                                                                  float bg, LeafT** leaves, float** data)
{
    particleScatterWith<BlockAvx2>(s, node, vs, bg, leaves, data);
}
#endif

using ParticleScatterFn = void (*)(const Sphere&, const Coord&, double, float, LeafT**, float**);

/// particleScatterAvx2 where sphereIsa() allows AVX2, else particleScatterBase.
ParticleScatterFn particleScatterFn()
{
#if LSKIT_UNION_SIMD
    if (useAvx2()) return &particleScatterAvx2;
#endif
    return &particleScatterBase;
}

/// The values of a leaf as stored: out[n] = v[n] where bit n of `words` is set (an active voxel),
/// else ±bg with the sign of v[n] (copysign(bg, v[n]), bg > 0); 4 values at a time. `out` may
/// be `v`.
inline void clampToBand(const float* v, const std::uint64_t* words, float bg, float* out)
{
#if defined(__SSE2__)
    const __m128 sign = _mm_castsi128_ps(_mm_set1_epi32(std::int32_t(0x80000000u)));
    const __m128 bgv = _mm_set1_ps(bg);
    const __m128i lane = _mm_setr_epi32(1, 2, 4, 8);
    for (int n = 0; n < int(LeafT::SIZE); n += 4) {
        const __m128 x = _mm_loadu_ps(v + n);
        const auto bits = std::int32_t((words[n >> 6] >> (n & 63)) & 15);
        const __m128 on = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32(bits), lane), lane));
        const __m128 off = _mm_or_ps(_mm_and_ps(x, sign), bgv);
        _mm_storeu_ps(out + n, _mm_or_ps(_mm_and_ps(on, x), _mm_andnot_ps(on, off)));
    }
#else
    for (int n = 0; n < int(LeafT::SIZE); ++n)
        out[n] = (words[n >> 6] >> (n & 63)) & 1 ? v[n] : std::copysign(bg, v[n]);
#endif
}

/// The items of one leaf shape of the union: one (a primitive or a quadric) or many (a SphereSet).
class Group {
public:
    virtual ~Group() = default;
    virtual std::size_t size() const = 0;
    /// World bounds of item `i`, the same as PlacedPrimitive::bounds() of the item alone.
    virtual Bounds bounds(std::size_t i) const = 0;
    virtual double centre(std::size_t i, const Coord& o, int dim, const Geometry& g, bool& near) const = 0;
    virtual void leaf(std::size_t i, const Coord& o, const Geometry& g, float* v, std::uint8_t& done) const = 0;
    /// Item `i` as a sphere at the identity placement (its field Sphere::distance()), or null.
    virtual const Sphere* sphereAt(std::size_t) const { return nullptr; }
};

/// A single item with distance functor Fn.
template<class Fn>
class FnGroup final : public Group {
public:
    FnGroup(Fn fn, const Bounds& b) : mFn(std::move(fn)), mBounds(b) {}
    std::size_t size() const override { return 1; }
    Bounds bounds(std::size_t) const override { return mBounds; }
    double centre(std::size_t, const Coord& o, int dim, const Geometry& g, bool& near) const override
    {
        if constexpr (std::is_same_v<Fn, detail::LocalDistance<Sphere>>) return sphereCentre(mFn.prim, o, dim, g, near);
        else return centreValue(mFn, o, dim, g, near);
    }
    void leaf(std::size_t, const Coord& o, const Geometry& g, float* v, std::uint8_t& done) const override
    {
        if constexpr (std::is_same_v<Fn, detail::LocalDistance<Sphere>>) sphereLeafContribution(mFn.prim, o, g, v, done);
        else leafContribution(mFn, o, g, v, done);
    }
    const Sphere* sphereAt(std::size_t) const override
    {
        if constexpr (std::is_same_v<Fn, detail::LocalDistance<Sphere>>) return &mFn.prim;
        else return nullptr;
    }

private:
    Fn mFn;
    Bounds mBounds;
};

/// The spheres of a SphereSet, each evaluated as the same sphere alone under the set's placement
/// (identity: Sphere::distance; a similarity: scale · distance(M⁻¹p)).
class SphereGroup final : public Group {
public:
    explicit SphereGroup(const PlacedPrimitive& p)
        : mSet(std::get<SphereSet>(p.primitive)), mPlace(p.toWorld), mIdentity(p.toWorld.isIdentity())
        , mLin(glm::dmat3(p.toWorld.inverse())), mShift(glm::dvec3(p.toWorld.inverse()[3])), mScale(p.toWorld.scale())
    {
    }
    std::size_t size() const override { return mSet.size(); }
    Bounds bounds(std::size_t i) const override
    {
        const Sphere& s = (*mSet.spheres)[i];
        return mIdentity ? s.bounds() : mPlace.apply(s.bounds()); // the same numbers at the identity
    }
    double centre(std::size_t i, const Coord& o, int dim, const Geometry& g, bool& near) const override
    {
        const Sphere& s = (*mSet.spheres)[i];
        if (mIdentity) return sphereCentre(s, o, dim, g, near);
        return centreValue(detail::PlacedDistance<Sphere>{s, mLin, mShift, mScale}, o, dim, g, near);
    }
    void leaf(std::size_t i, const Coord& o, const Geometry& g, float* v, std::uint8_t& done) const override
    {
        const Sphere& s = (*mSet.spheres)[i];
        if (mIdentity) sphereLeafContribution(s, o, g, v, done);
        else leafContribution(detail::PlacedDistance<Sphere>{s, mLin, mShift, mScale}, o, g, v, done);
    }
    const Sphere* sphereAt(std::size_t i) const override { return mIdentity ? &(*mSet.spheres)[i] : nullptr; }

private:
    const SphereSet& mSet;
    const Affine& mPlace;
    bool mIdentity;
    glm::dmat3 mLin;
    glm::dvec3 mShift;
    double mScale;
};

/// The same functor choice as rasterize(const PlacedPrimitive&).
std::unique_ptr<Group> makeGroup(const PlacedPrimitive& p)
{
    if (std::holds_alternative<SphereSet>(p.primitive)) return std::make_unique<SphereGroup>(p);
    const Bounds b = p.bounds();
    if (const auto* q = std::get_if<Quadric>(&p.primitive))
        return std::make_unique<FnGroup<detail::QuadricDistance>>(detail::QuadricDistance(*q), b);
    return std::visit(
        [&](const auto& prim) -> std::unique_ptr<Group> {
            using P = std::decay_t<decltype(prim)>;
            if constexpr (std::is_same_v<P, Quadric> || std::is_same_v<P, MeshSolid> ||
                          std::is_same_v<P, SphereSet>) {
                throw InputError(std::string("rasterizeUnion: a ") + p.typeName() + " cannot be rasterized in one pass");
            } else {
                if (p.toWorld.isIdentity())
                    return std::make_unique<FnGroup<detail::LocalDistance<P>>>(detail::LocalDistance<P>{prim}, b);
                const glm::dmat4& inv = p.toWorld.inverse();
                return std::make_unique<FnGroup<detail::PlacedDistance<P>>>(
                    detail::PlacedDistance<P>{prim, glm::dmat3(inv), glm::dvec3(inv[3]), p.toWorld.scale()}, b);
            }
        },
        p.primitive);
}

class UnionRasterizer {
public:
    /// `whole`: the domain of the whole build that `s.domain` is a piece's cut of (s.domain itself
    /// outside a sharded build); the particle path is taken as the whole build takes it.
    UnionRasterizer(const std::vector<const PlacedPrimitive*>& leaves, const RasterSettings& s, const Bounds& whole)
        : mS(s), mWhole(whole)
    {
        mG.vs = s.voxelSize;
        mG.band = s.halfWidth * s.voxelSize;
        mG.bg = bandBackground(s.voxelSize, s.halfWidth);
        mG.floatBand = double(mG.bg) == mG.band;
        mG.kernels = &sphereKernels();
        for (const PlacedPrimitive* p : leaves) {
            mGroups.push_back(makeGroup(*p));
            mAll = mAll.united(p->bounds());
        }
    }

    openvdb::FloatGrid::Ptr run()
    {
        auto grid = openvdb::FloatGrid::create(mG.bg);
        grid->setTransform(voxelTransform(mG.vs));
        grid->setGridClass(openvdb::GRID_LEVEL_SET);
        mBox = detail::activeIndexBox(mAll, mS); // throws for an unbounded leaf without a domain

        // Items, their groups and index boxes: `clip` is the box an item alone would rasterize
        // (its band-grown bounds ∩ the domain), `outer` the box outside of which it is outside
        // the shape and the band (bounds grown by the band and a voxel, as the single rasterizer).
        std::vector<std::uint32_t> itemGroup;
        std::vector<std::uint32_t> itemSub;
        std::map<Coord, std::vector<std::uint32_t>> tops; // root child origin → items
        // The particle path (buildInt1Particles()) when every item is a small sphere at the
        // identity placement, the band is a float (background == band) and the domain clips
        // nothing (see there why the grid is then the same).
        // Particles go in the Morton order of their leaves, so that a job reads its spheres and
        // writes its leaves in nearby memory; the other items in the leaves' order.
        std::vector<const Sphere*> visit; // the particles in order
        mParticles = particlePath(visit);
        // An item: its bounds (world), the groups and items it came from (none for particles,
        // whose field is mPart[id]'s).
        auto addTops = [&](const CoordBBox& clip, std::uint32_t id) {
            const Coord lo = clip.min() & ~(Int2T::DIM - 1), hi = clip.max();
            for (int x = lo.x(); x <= hi.x(); x += Int2T::DIM)
                for (int y = lo.y(); y <= hi.y(); y += Int2T::DIM)
                    for (int z = lo.z(); z <= hi.z(); z += Int2T::DIM) tops[Coord(x, y, z)].push_back(id);
        };
        if (mParticles) {
            addParticles(visit, addTops);
        } else {
            for (std::size_t gi = 0; gi < mGroups.size(); ++gi)
                for (std::size_t i = 0; i < mGroups[gi]->size(); ++i) {
                    const Bounds b = mGroups[gi]->bounds(i);
                    const CoordBBox clip = detail::activeIndexBox(b, mS);
                    if (clip.empty()) continue;
                    const auto id = std::uint32_t(mOuter.size());
                    itemGroup.push_back(std::uint32_t(gi));
                    itemSub.push_back(std::uint32_t(i));
                    mOuter.push_back(outerBox(b));
                    addTops(clip, id);
                }
        }
        mItemGroup = std::move(itemGroup);
        mItemSub = std::move(itemSub);
        if (mBox.empty() || tops.empty()) return grid;
        poll();

        RootT& root = grid->tree().root();
        struct Job {
            Int2T* parent;
            Coord origin;
            std::size_t list, offset, count; // the items: lists[list][offset, offset + count)
            Int1T* result;
            float tile;
        };
        std::vector<Job> jobs;
        std::vector<Int2T*> nodes;
        std::vector<std::vector<std::uint32_t>> lists; // per root child: its slots' items
        for (auto& [origin, items] : tops) {
            bool near = false;
            const double d = minCentre(items.data(), items.size(), origin, Int2T::DIM, near);
            if (!near) {
                if (d < 0) root.addTile(origin, -mG.bg, false);
                continue;
            }
            auto* node = new Int2T(origin, mG.bg, false);
            nodes.push_back(node);
            // Bin the items into the 32³ slots of 128³ voxels they can reach (counting sort).
            std::vector<std::uint32_t> start, flat;
            binItems(items.data(), items.size(), origin, int(Int2T::DIM), int(Int1T::DIM), start, flat);
            std::vector<std::uint32_t>().swap(items);
            std::vector<signed char> kind(Int2T::NUM_VALUES, 0);
            tbb::parallel_for(tbb::blocked_range<openvdb::Index>(0, Int2T::NUM_VALUES, 512),
                [&](const tbb::blocked_range<openvdb::Index>& r) {
                    for (openvdb::Index n = r.begin(); n != r.end(); ++n) {
                        const std::size_t cnt = start[n + 1] - start[n];
                        if (cnt == 0) continue;
                        const Coord c = node->offsetToGlobalCoord(n);
                        bool nr = false;
                        const double dc = minCentre(flat.data() + start[n], cnt, c, Int1T::DIM, nr);
                        kind[n] = (nr && overlaps(c, Int1T::DIM)) ? 1 : (dc < 0 ? -1 : 0);
                    }
                });
            for (openvdb::Index n = 0; n < Int2T::NUM_VALUES; ++n) {
                if (kind[n] == 1)
                    jobs.push_back({node, node->offsetToGlobalCoord(n), lists.size(), start[n],
                                    std::size_t(start[n + 1] - start[n]), nullptr, 0.f});
                else if (kind[n] == -1)
                    node->addTile(n, -mG.bg, false);
            }
            lists.push_back(std::move(flat));
        }

        detail::buildNodeJobs(jobs, nodes, root, mG.bg, mS, [&](Job& j) {
            const std::uint32_t* items = lists[j.list].data() + j.offset;
            return mParticles ? buildInt1Particles(j.origin, items, j.count, j.tile)
                              : buildInt1(j.origin, items, j.count, j.tile);
        });
        openvdb::tools::pruneLevelSet(grid->tree());
        return grid;
    }

private:
    void poll() const
    {
        if (mS.interrupted && mS.interrupted()) throw Interrupted();
    }

    CoordBBox outerBox(const Bounds& b) const
    {
        CoordBBox box;
        const double lim = double(1 << 30);
        if (!b.isFinite()) return CoordBBox(Coord(-(1 << 30)), Coord(1 << 30));
        const Bounds g = b.expanded(mG.band + mG.vs);
        for (int a = 0; a < 3; ++a) {
            box.min()[a] = int(std::max(std::floor(g.min[a] / mG.vs), -lim));
            box.max()[a] = int(std::min(std::ceil(g.max[a] / mG.vs), lim));
        }
        return box;
    }

    /// Whether the particle path applies (see buildInt1Particles()): the background is the band
    /// (a float), the domain clips nothing, and every item is a small sphere at the identity
    /// placement. If so, `visit` gets every sphere in the Morton order of the leaves their
    /// centres are in (ties in the order of the groups and items).
    bool particlePath(std::vector<const Sphere*>& visit) const
    {
        if (!mG.floatBand || !unclippedBox() || mBox.empty()) return false;
        std::size_t n = 0;
        for (const auto& g : mGroups) n += g->size();
        if (n >= std::size_t(1) << 32) return false;
        std::vector<const Sphere*> all(n);
        std::atomic<bool> ok{true};
        for (std::size_t gi = 0, at = 0; gi < mGroups.size(); at += mGroups[gi]->size(), ++gi) {
            const Group& grp = *mGroups[gi];
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, grp.size(), 1 << 14),
                [&](const tbb::blocked_range<std::size_t>& r) {
                    for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        const Sphere* sp = grp.sphereAt(i);
                        if (!sp || !isParticle(*sp)) ok = false;
                        all[at + i] = sp;
                    }
                });
            if (!ok) return false;
        }
        // Key: the Morton code of the leaf (x, y, z bits interleaved, x highest), then the
        // running index of the item over the groups (the order of the groups and items).
        struct Key {
            std::uint64_t morton;
            std::uint32_t seq;
        };
        std::vector<Key> keys(n);
        const Coord base = mBox.min() >> 3;
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                std::uint64_t m = 0;
                for (int a = 0; a < 3; ++a) {
                    const double v = std::floor(all[i]->center[a] / mG.vs) / 8;
                    const auto cell = std::uint64_t(std::clamp(std::floor(v) - base[a], 0.0, double((1 << 21) - 1)));
                    m |= spreadBits3(cell) << (2 - a);
                }
                keys[i] = {m, std::uint32_t(i)};
            }
        });
        tbb::parallel_sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) {
            return a.morton != b.morton ? a.morton < b.morton : a.seq < b.seq;
        });
        visit.resize(n);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) visit[i] = all[keys[i].seq];
        });
        return true;
    }

    /// The bits 0..20 of `v` moved to bits 0, 3, 6, …, 60 (one axis of a 3-D Morton code).
    static std::uint64_t spreadBits3(std::uint64_t v)
    {
        v &= 0x1fffff;
        v = (v | v << 32) & 0x1f00000000ffffull;
        v = (v | v << 16) & 0x1f0000ff0000ffull;
        v = (v | v << 8) & 0x100f00f00f00f00full;
        v = (v | v << 4) & 0x10c30c30c30c30c3ull;
        v = (v | v << 2) & 0x1249249249249249ull;
        return v;
    }

    /// The particles `visit` (particlePath()'s order) as items: mPart, mOuter and their root
    /// children (addTops), the same items and ids as adding them one by one: an item is kept
    /// when its clipped box is not empty (Sphere::bounds(), the same numbers as the groups'
    /// bounds at the identity placement), ids in order. The boxes are computed in parallel.
    template<class AddTops>
    void addParticles(const std::vector<const Sphere*>& visit, AddTops&& addTops)
    {
        const std::size_t n = visit.size();
        std::vector<CoordBBox> clip(n);
        std::vector<CoordBBox> outer(n);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const Bounds b = visit[i]->bounds();
                clip[i] = detail::activeIndexBox(b, mS);
                outer[i] = outerBox(b);
            }
        });
        mPart.reserve(n);
        mOuter.reserve(n);
        for (std::size_t i = 0; i < n; ++i) {
            if (clip[i].empty()) continue;
            const auto id = std::uint32_t(mOuter.size());
            mPart.push_back(*visit[i]);
            mOuter.push_back(outer[i]);
            addTops(clip[i], id);
        }
    }

    /// True when the domain does not clip the active box of the whole union.
    /// True when the whole build's domain does not clip the active box of the whole union. In a
    /// piece (mS.domain = mWhole cut by the piece's box) the particle path is then taken too:
    /// inside the piece's nodes, which the cut keeps with a margin, it computes what the whole
    /// build's particle path computes (the same spheres reach those nodes, in the same order, and
    /// the nodes' overlap with mBox is the whole build's), and what differs beyond the cut (tile
    /// signs of leaves outside mBox) lies outside the nodes the piece keeps.
    bool unclippedBox() const
    {
        RasterSettings open = mS, whole = mS;
        open.domain = Bounds::infinite();
        whole.domain = mWhole;
        return mAll.isFinite() && detail::activeIndexBox(mAll, open) == detail::activeIndexBox(mAll, whole);
    }

    /// A sphere small enough for particleScatterWith(): its reach box fits its arrays, and its
    /// inside deeper than the band is at most 8 voxels deep (the particle path evaluates the
    /// whole ball, where the general path culls octants deep inside).
    bool isParticle(const Sphere& sp) const
    {
        const double reach = sp.radius + double(mG.bg);
        return 2 * reach / mG.vs + 4 <= kParticleSpan - 8 && sp.radius <= double(mG.bg) + 8 * mG.vs;
    }

    bool overlaps(const Coord& o, int dim) const { return mBox.hasOverlap(CoordBBox(o, o.offsetBy(dim - 1))); }

    /// min over `items` of their centre values on the node of `dim` voxels at `o`; `near` is
    /// true when some item may have band voxels in the node and none holds all of it inside.
    double minCentre(const std::uint32_t* items, std::size_t count, const Coord& o, int dim, bool& near) const
    {
        double best = std::numeric_limits<double>::infinity();
        bool anyNear = false;
        for (std::size_t k = 0; k < count; ++k) {
            const std::uint32_t id = items[k];
            bool nr = false;
            const double d = mParticles ? sphereCentre(mPart[id], o, dim, mG, nr)
                                        : mGroups[mItemGroup[id]]->centre(mItemSub[id], o, dim, mG, nr);
            if (!nr && d < 0) { // the whole node is inside this item: nothing else matters
                near = false;
                return d;
            }
            anyNear = anyNear || nr;
            best = std::min(best, d);
        }
        near = anyNear;
        return best;
    }

    /// Counting sort of `items` into the (size/dim)³ child slots of the node of `size` voxels at
    /// `origin` whose boxes their outer boxes overlap: slot n's items are flat[start[n], start[n+1]),
    /// n in the node's own child order (x major).
    void binItems(const std::uint32_t* items, std::size_t count, const Coord& origin, int size, int dim,
                  std::vector<std::uint32_t>& start, std::vector<std::uint32_t>& flat) const
    {
        const int n = size / dim, log2n = n == 32 ? 5 : 4;
        start.assign(std::size_t(n) * n * n + 1, 0);
        auto range = [&](std::uint32_t id, int lo[3], int hi[3]) {
            const CoordBBox& b = mOuter[id];
            for (int a = 0; a < 3; ++a) {
                lo[a] = std::max(0, (std::max(b.min()[a], origin[a]) - origin[a]) / dim);
                hi[a] = std::min(n - 1, (std::min(b.max()[a], origin[a] + size - 1) - origin[a]) / dim);
                if (b.max()[a] < origin[a] || b.min()[a] > origin[a] + size - 1) return false;
            }
            return true;
        };
        for (std::size_t k = 0; k < count; ++k) {
            int lo[3], hi[3];
            if (!range(items[k], lo, hi)) continue;
            for (int x = lo[0]; x <= hi[0]; ++x)
                for (int y = lo[1]; y <= hi[1]; ++y)
                    for (int z = lo[2]; z <= hi[2]; ++z) ++start[((x << log2n | y) << log2n | z) + 1];
        }
        for (std::size_t i = 1; i < start.size(); ++i) start[i] += start[i - 1];
        flat.resize(start.back());
        std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
        for (std::size_t k = 0; k < count; ++k) {
            int lo[3], hi[3];
            if (!range(items[k], lo, hi)) continue;
            for (int x = lo[0]; x <= hi[0]; ++x)
                for (int y = lo[1]; y <= hi[1]; ++y)
                    for (int z = lo[2]; z <= hi[2]; ++z) flat[fill[(x << log2n | y) << log2n | z]++] = items[k];
        }
    }

    Int1T* buildInt1(const Coord& origin, const std::uint32_t* items, std::size_t count, float& tile) const
    {
        std::vector<std::uint32_t> start, flat;
        binItems(items, count, origin, int(Int1T::DIM), 8, start, flat);
        auto* node = new Int1T(origin, mG.bg, false);
        bool anyChild = false, anyNeg = false, anyPos = false;
        for (openvdb::Index n = 0; n < Int1T::NUM_VALUES; ++n) {
            const std::size_t cnt = start[n + 1] - start[n];
            if (cnt == 0) {
                anyPos = true;
                continue;
            }
            const Coord lo = node->offsetToGlobalCoord(n);
            bool nl = false;
            double dl = minCentre(flat.data() + start[n], cnt, lo, 8, nl);
            LeafT* leaf = nullptr;
            if (nl && overlaps(lo, 8)) {
                float first = 0;
                leaf = buildLeaf(lo, flat.data() + start[n], cnt, first);
                if (!leaf) dl = first; // no band voxel: the leaf's sign is that of its voxels
            }
            if (leaf) {
                node->addChild(leaf);
                anyChild = true;
            } else {
                (dl < 0 ? anyNeg : anyPos) = true;
                if (dl < 0) node->addTile(n, -mG.bg, false);
            }
        }
        if (!anyChild && !(anyNeg && anyPos)) {
            tile = anyNeg ? -mG.bg : mG.bg;
            delete node;
            return nullptr;
        }
        return node;
    }

    /// buildInt1() for particles (mParticles): each sphere of the node is scattered into the
    /// leaves within its reach (particleScatterWith()), in the items' order (the Morton order of
    /// the leaves their centres are in, for the cache), with no culling test per sphere and leaf.
    ///
    /// The same grid as buildInt1(): with background == band (a float), a voxel's value in
    /// buildInt1() is decided by u = min over the spheres of float(d) alone — active with value
    /// u when |u| < bg, else inactive ±bg with u's sign. A sphere culled there (a leaf or octant
    /// beyond its band) has |d| > band = bg on those voxels, so float(d) is ≥ bg (no change to
    /// the min) or ≤ −bg (as the −bg it writes); a row beyond its reach has d ≥ bg. Here u is
    /// computed on every voxel within some sphere's reach (and is ≥ bg elsewhere), so the active
    /// voxels, their values and the signs of the inactive ones are the same. A leaf is kept when
    /// it has an active voxel in mBox; buildInt1() keeps the same leaves, and its tiles have the
    /// sign of u on their voxels: the sign of voxel 0 of a touched leaf slot, + for an untouched
    /// one (no sphere reaches it; one holding it inside would reach it). With the domain not
    /// clipping mBox, the leaf slots outside mBox are outside every sphere's band (+) as there.
    Int1T* buildInt1Particles(const Coord& origin, const std::uint32_t* items, std::size_t count, float& tile) const
    {
        const float bg = mG.bg;
        std::vector<LeafT*> leaves(Int1T::NUM_VALUES, nullptr);
        std::vector<float*> data(Int1T::NUM_VALUES, nullptr);
        const ParticleScatterFn scatter = particleScatterFn();
        for (std::size_t k = 0; k < count; ++k) scatter(mPart[items[k]], origin, mG.vs, bg, leaves.data(), data.data());

        auto* node = new Int1T(origin, bg, false);
        bool anyChild = false, anyNeg = false, anyPos = false;
        for (openvdb::Index n = 0; n < Int1T::NUM_VALUES; ++n) {
            LeafT* leaf = leaves[n];
            if (!leaf) {
                anyPos = true;
                continue;
            }
            if (finishLeaf(*leaf)) {
                node->addChild(leaf);
                anyChild = true;
                continue;
            }
            const bool neg = leaf->buffer().data()[0] < 0;
            delete leaf;
            (neg ? anyNeg : anyPos) = true;
            if (neg) node->addTile(n, -bg, false);
        }
        if (!anyChild && !(anyNeg && anyPos)) {
            tile = anyNeg ? -bg : bg;
            delete node;
            return nullptr;
        }
        return node;
    }

    /// The active mask of the values v of the leaf at `o` (|v| < bg, inside mBox), as words.
    bool bandMask(const float* v, const Coord& o, std::uint64_t words[LeafT::SIZE / 64]) const
    {
        const float bg = mG.bg;
        const bool whole = mBox.isInside(CoordBBox(o, o.offsetBy(7)));
        std::uint64_t any = 0;
        for (int w = 0; w < int(LeafT::SIZE / 64); ++w) {
            std::uint64_t bits = 0;
#if defined(__SSE2__)
            const __m128 bgv = _mm_set1_ps(bg), absMask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
            for (int i = 0; i < 64; i += 4) {
                const __m128 a = _mm_and_ps(_mm_loadu_ps(v + w * 64 + i), absMask);
                bits |= std::uint64_t(_mm_movemask_ps(_mm_cmplt_ps(a, bgv))) << i;
            }
#else
            for (int i = 0; i < 64; ++i) bits |= std::uint64_t(std::abs(v[w * 64 + i]) < bg) << i;
#endif
            if (!whole && bits) {
                for (int i = 0; i < 64; ++i)
                    if (!mBox.isInside(o.offsetBy(w, i >> 3, i & 7))) bits &= ~(std::uint64_t(1) << i);
            }
            words[w] = bits;
            any |= bits;
        }
        return any != 0;
    }

    /// Masks and clamps a leaf holding its values (as buildLeaf() does); false, leaving the
    /// values as they are, when no voxel is active.
    bool finishLeaf(LeafT& leaf) const
    {
        float* data = leaf.buffer().data();
        std::uint64_t words[LeafT::SIZE / 64];
        if (!bandMask(data, leaf.origin(), words)) return false;
        auto& mask = leaf.getValueMask();
        for (int w = 0; w < int(LeafT::SIZE / 64); ++w) mask.template getWord<std::uint64_t>(w) = words[w];
        clampToBand(data, words, mG.bg, data);
        return true;
    }

    /// The leaf at `o` from its items, clamped and masked as SparseRasterizer::buildLeaf(); null
    /// when no voxel is in the band (then `first` is the value of voxel 0).
    LeafT* buildLeaf(const Coord& o, const std::uint32_t* items, std::size_t count, float& first) const
    {
        alignas(64) float v[LeafT::SIZE];
        std::fill(v, v + LeafT::SIZE, mG.bg);
        std::uint8_t done = 0;
        for (std::size_t k = 0; k < count && done != 0xff; ++k) {
            const std::uint32_t id = items[k];
            mGroups[mItemGroup[id]]->leaf(mItemSub[id], o, mG, v, done);
        }
        const float bg = mG.bg;
        std::uint64_t words[LeafT::SIZE / 64];
        if (!bandMask(v, o, words)) {
            first = v[0];
            return nullptr;
        }
        auto* leaf = new LeafT(openvdb::PartialCreate(), o, bg, false);
        leaf->buffer().allocate(); // every value is written below: no fill
        float* data = leaf->buffer().data();
        auto& mask = leaf->getValueMask();
        for (int w = 0; w < int(LeafT::SIZE / 64); ++w) mask.template getWord<std::uint64_t>(w) = words[w];
        clampToBand(v, words, bg, data);
        return leaf;
    }

    const RasterSettings& mS;
    Bounds mWhole;
    Geometry mG;
    std::vector<std::unique_ptr<Group>> mGroups;
    Bounds mAll;
    CoordBBox mBox;
    std::vector<CoordBBox> mOuter;
    std::vector<std::uint32_t> mItemGroup, mItemSub;
    bool mParticles = false;
    std::vector<Sphere> mPart; ///< item → its sphere, on the particle path
};

} // namespace

bool unionRasterizable(const PlacedPrimitive& p)
{
    return p.exact() && !std::holds_alternative<MeshSolid>(p.primitive);
}

bool unclippedByDomain(const PlacedPrimitive& p, const RasterSettings& settings)
{
    const Bounds b = p.bounds();
    if (!b.isFinite()) return false;
    RasterSettings open = settings;
    open.domain = Bounds::infinite();
    const CoordBBox a = detail::activeIndexBox(b, settings), c = detail::activeIndexBox(b, open);
    return a == c;
}

openvdb::FloatGrid::Ptr rasterizeUnion(const std::vector<const PlacedPrimitive*>& leaves,
                                       const RasterSettings& settings)
{
    return detail::rasterizeUnionOfPiece(leaves, settings, settings.domain);
}

namespace detail {

openvdb::FloatGrid::Ptr rasterizeUnionOfPiece(const std::vector<const PlacedPrimitive*>& leaves,
                                              const RasterSettings& settings, const Bounds& wholeDomain)
{
    if (!(settings.voxelSize > 0) || !std::isfinite(settings.voxelSize))
        throw InputError("voxel size must be a finite number > 0");
    if (!(settings.halfWidth >= 1) || !std::isfinite(settings.halfWidth))
        throw InputError("half width must be a finite number >= 1 (voxels)");
    for (const PlacedPrimitive* p : leaves)
        if (!std::holds_alternative<SphereSet>(p->primitive) && !unionRasterizable(*p))
            throw InputError(std::string("rasterizeUnion: a ") + p->typeName() + " leaf needs its own grid");
    return UnionRasterizer(leaves, settings, wholeDomain).run();
}

} // namespace detail

} // namespace lskit

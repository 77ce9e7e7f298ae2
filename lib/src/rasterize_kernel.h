// SPDX-License-Identifier: Apache-2.0
// Private: the top-down sparse rasterizer, templated on the distance function so that the
// per-voxel call is inlined. See lskit/rasterize.h for the method.
#pragma once

#include "lskit/error.h"
#include "lskit/rasterize.h"

#include <openvdb/openvdb.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <mutex>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <cstdint>
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

namespace lskit::detail {

using FloatTree = openvdb::FloatTree;
using RootT = FloatTree::RootNodeType;
using Int2T = RootT::ChildNodeType;  // 32³ children, 4096³ voxels
using Int1T = Int2T::ChildNodeType;  // 16³ children, 128³ voxels
using LeafT = Int1T::ChildNodeType;  // 8³ voxels
using openvdb::Coord;
using openvdb::CoordBBox;

/// Index-space box of the voxels that may be active: the shape's bounds grown by the band,
/// intersected with the domain. Voxel i has its centre at world i·voxelSize.
inline CoordBBox activeIndexBox(const Bounds& shapeBounds, const RasterSettings& s)
{
    const double vs = s.voxelSize, band = s.halfWidth * vs;
    const Bounds grown = shapeBounds.expanded(band);
    const double limit = double(1 << 29);
    CoordBBox box;
    for (int a = 0; a < 3; ++a) {
        double lo = std::floor(grown.min[a] / vs), hi = std::ceil(grown.max[a] / vs);
        if (std::isfinite(s.domain.min[a])) lo = std::max(lo, std::ceil(s.domain.min[a] / vs - 1e-9));
        if (std::isfinite(s.domain.max[a])) hi = std::min(hi, std::floor(s.domain.max[a] / vs + 1e-9));
        if (!(std::isfinite(lo) && std::isfinite(hi)))
            throw InputError("the shape is unbounded: the scene needs a finite \"domain\"");
        if (lo > hi) return CoordBBox(); // empty
        if (lo < -limit || hi > limit)
            throw InputError("the grid would span more than 2^29 voxels along an axis; "
                             "use a larger voxel_size or a smaller domain");
        box.min()[a] = int(lo);
        box.max()[a] = int(hi);
    }
    return box;
}

/// The second stage of both rasterizers (SparseRasterizer below, union_raster.cpp's): `build(job)`
/// makes each job's 128³ node, or null where it holds no band and sets job.tile to its sign (an
/// inside tile, −bg, when < 0), in parallel over the jobs with the interrupter polled and
/// "rasterize" progress reported; then the nodes go to their parents and the 4096³ `tops` to the
/// root. Interrupted: everything built, `tops` included, is freed and Interrupted thrown. A Job has
/// `parent` (Int2T*), `origin`, `result` (Int1T*) and `tile`.
template<class Job, class Build>
void buildNodeJobs(std::vector<Job>& jobs, std::vector<Int2T*>& tops, RootT& root, float bg, const RasterSettings& s,
                   Build&& build)
{
    std::atomic<bool> stop{false};
    std::size_t done = 0; // guarded by progressMutex
    std::mutex progressMutex;
    if (s.progress) s.progress(0.0, "rasterize");
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, jobs.size(), 1), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            if (stop.load(std::memory_order_relaxed)) return;
            if (s.interrupted && s.interrupted()) {
                stop = true;
                return;
            }
            jobs[i].result = build(jobs[i]);
            if (jobs[i].result && s.nodeDone) s.nodeDone(*jobs[i].result);
            if (s.progress) {
                std::lock_guard<std::mutex> lock(progressMutex);
                s.progress(double(++done) / double(jobs.size()), "rasterize");
            }
        }
    });
    if (stop) {
        for (Job& j : jobs) delete j.result;
        for (Int2T* t : tops) delete t;
        throw Interrupted();
    }
    for (Job& j : jobs) {
        if (j.result) j.parent->addChild(j.result);
        else if (j.tile < 0) j.parent->addTile(Int2T::coordToOffset(j.origin), -bg, false);
    }
    for (Int2T* t : tops) root.addChild(t);
}

/// The value of a voxel: `fn.bandDistance(p, band)` when the function has it (exact where
/// |d| < band, and any value with |v| ≥ band elsewhere, with the right sign), else fn(p).
template<class F>
auto voxelValue(const F& f, const glm::dvec3& p, double band, int) -> decltype(f.bandDistance(p, band))
{
    return f.bandDistance(p, band);
}
template<class F>
double voxelValue(const F& f, const glm::dvec3& p, double, long)
{
    return f(p);
}

/// True when the function has `bandDistancesBlock(const Coord& origin, double h, double band,
/// double* out)`: voxelValue()'s contract for the 512 voxels of the leaf at `origin`, in the
/// leaf's order; the rasterizer then hands it whole leaves and does no culling of its own below
/// the leaf.
template<class F, class = void>
struct HasBandBlock : std::false_type {};
template<class F>
struct HasBandBlock<F, std::void_t<decltype(std::declval<const F&>().bandDistancesBlock(
                           std::declval<const Coord&>(), 0.0, 0.0, static_cast<double*>(nullptr)))>>
    : std::true_type {};

template<class Fn>
class SparseRasterizer {
public:
    SparseRasterizer(const Fn& fn, const Bounds& shapeBounds, const RasterSettings& s)
        : mFn(fn), mS(s), mVs(s.voxelSize), mBand(s.halfWidth * s.voxelSize)
        , mBg(bandBackground(s.voxelSize, s.halfWidth)), mBox(activeIndexBox(shapeBounds, s))
    {
        // Index box outside of which every voxel is outside the shape and outside the band: its
        // bounds grown by the band and a voxel for rounding. Nodes there become outside tiles
        // without evaluating anything, which matters for small shapes in large nodes (a CSG of
        // many small primitives).
        mBounded = shapeBounds.isFinite();
        if (mBounded) {
            const Bounds g = shapeBounds.expanded(mBand + mVs);
            for (int a = 0; a < 3; ++a) {
                mOuter.min()[a] = int(std::max(std::floor(g.min[a] / mVs), -double(1 << 30)));
                mOuter.max()[a] = int(std::min(std::ceil(g.max[a] / mVs), double(1 << 30)));
            }
        }
    }

    openvdb::FloatGrid::Ptr run()
    {
        auto grid = openvdb::FloatGrid::create(mBg);
        grid->setTransform(voxelTransform(mVs));
        grid->setGridClass(openvdb::GRID_LEVEL_SET);
        if (mBox.empty()) return grid;
        RootT& root = grid->tree().root();

        std::vector<Int2T*> tops;
        struct Job { Int2T* parent; Coord origin; Int1T* result; float tile; };
        std::vector<Job> jobs;

        const Coord lo = mBox.min() & ~(Int2T::DIM - 1), hi = mBox.max();
        for (int x = lo.x(); x <= hi.x(); x += Int2T::DIM)
            for (int y = lo.y(); y <= hi.y(); y += Int2T::DIM)
                for (int z = lo.z(); z <= hi.z(); z += Int2T::DIM) {
                    const Coord o(x, y, z);
                    bool near = false;
                    const double d = centre(o, Int2T::DIM, near);
                    if (!near) {
                        if (d < 0) root.addTile(o, -mBg, false);
                        continue;
                    }
                    auto* node = new Int2T(o, mBg, false);
                    tops.push_back(node);
                    // Classify the 32³ slots of 128³ voxels.
                    std::vector<signed char> kind(Int2T::NUM_VALUES, 0);
                    tbb::parallel_for(tbb::blocked_range<openvdb::Index>(0, Int2T::NUM_VALUES, 512),
                        [&](const tbb::blocked_range<openvdb::Index>& r) {
                            for (openvdb::Index n = r.begin(); n != r.end(); ++n) {
                                const Coord c = node->offsetToGlobalCoord(n);
                                if (certainlyOutside(c, Int1T::DIM)) {
                                    kind[n] = 0;
                                    continue;
                                }
                                bool nr = false;
                                const double dc = centre(c, Int1T::DIM, nr);
                                kind[n] = (nr && overlaps(c, Int1T::DIM)) ? 1 : (dc < 0 ? -1 : 0);
                            }
                        });
                    for (openvdb::Index n = 0; n < Int2T::NUM_VALUES; ++n) {
                        if (kind[n] == 1) jobs.push_back({node, node->offsetToGlobalCoord(n), nullptr, 0.f});
                        else if (kind[n] == -1) node->addTile(n, -mBg, false);
                    }
                }

        buildNodeJobs(jobs, tops, root, mBg, mS, [&](Job& j) { return buildInt1(j.origin, j.tile); });
        return grid;
    }

private:
    /// Signed distance at the centre of the node of `dim` voxels at `origin`; `near` tells whether
    /// any voxel of the node may lie in the band (|φ| < band), by the Lipschitz bound.
    double centre(const Coord& origin, int dim, bool& near) const
    {
        const double h = 0.5 * (dim - 1);
        const glm::dvec3 c((origin.x() + h) * mVs, (origin.y() + h) * mVs, (origin.z() + h) * mVs);
        const double reach = mBand + std::sqrt(3.0) * h * mVs;
        // Only the sign and whether |d| < reach matter here, so a function with a cheap band test
        // (bandDistance) may skip its exact evaluation beyond the reach.
        const double d = voxelValue(mFn, c, reach * (1 + 2e-9) + 2e-9 * mVs, 0);
        near = !(std::abs(d) >= reach * (1 + 1e-9) + 1e-9 * mVs); // NaN counts as near
        return d;
    }

    /// True when the node lies outside the shape's bounds grown by the band: all of it is outside
    /// the shape and none of it is in the band.
    bool certainlyOutside(const Coord& origin, int dim) const
    {
        return mBounded && !mOuter.hasOverlap(CoordBBox(origin, origin.offsetBy(dim - 1)));
    }

    bool overlaps(const Coord& origin, int dim) const
    {
        return mBox.hasOverlap(CoordBBox(origin, origin.offsetBy(dim - 1)));
    }

    /// Builds the internal node of 128³ voxels at `origin`, or returns null when no voxel in it
    /// is active (then `tile` gets the sign to use for it).
    Int1T* buildInt1(const Coord& origin, float& tile) const
    {
        auto* node = new Int1T(origin, mBg, false);
        bool anyChild = false, anyNeg = false, anyPos = false;
        constexpr int B = 32; // blocks of 4³ leaves
        for (int bx = 0; bx < int(Int1T::DIM); bx += B)
            for (int by = 0; by < int(Int1T::DIM); by += B)
                for (int bz = 0; bz < int(Int1T::DIM); bz += B) {
                    const Coord bo = origin.offsetBy(bx, by, bz);
                    if (certainlyOutside(bo, B)) {
                        anyPos = true;
                        continue;
                    }
                    bool near = false;
                    const double d = centre(bo, B, near);
                    if (!near || !overlaps(bo, B)) {
                        (d < 0 ? anyNeg : anyPos) = true;
                        if (d < 0)
                            for (int x = 0; x < B; x += 8)
                                for (int y = 0; y < B; y += 8)
                                    for (int z = 0; z < B; z += 8)
                                        node->addTile(Int1T::coordToOffset(bo.offsetBy(x, y, z)), -mBg, false);
                        continue;
                    }
                    for (int x = 0; x < B; x += 8)
                        for (int y = 0; y < B; y += 8)
                            for (int z = 0; z < B; z += 8) {
                                const Coord lo = bo.offsetBy(x, y, z);
                                bool nl = false;
                                const double dl = centre(lo, 8, nl);
                                LeafT* leaf = (nl && overlaps(lo, 8)) ? buildLeaf(lo) : nullptr;
                                if (leaf) {
                                    node->addChild(leaf);
                                    anyChild = true;
                                } else {
                                    (dl < 0 ? anyNeg : anyPos) = true;
                                    if (dl < 0) node->addTile(Int1T::coordToOffset(lo), -mBg, false);
                                }
                            }
                }
        if (!anyChild && !(anyNeg && anyPos)) {
            tile = anyNeg ? -mBg : mBg;
            delete node;
            return nullptr;
        }
        return node;
    }

    /// Bit i set when |v[i]| < background, for 64 values (one yz slab of a leaf).
    std::uint64_t bandBits(const float* v) const
    {
        std::uint64_t bits = 0;
#if defined(__SSE2__)
        const __m128 bg = _mm_set1_ps(mBg), absMask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
        for (int i = 0; i < 64; i += 4) {
            const __m128 a = _mm_and_ps(_mm_loadu_ps(v + i), absMask);
            bits |= std::uint64_t(_mm_movemask_ps(_mm_cmplt_ps(a, bg))) << i;
        }
#else
        for (int i = 0; i < 64; ++i) bits |= std::uint64_t(std::abs(v[i]) < mBg) << i;
#endif
        return bits;
    }

    /// The values of the leaf at `o` into v, octant by octant: a 4³ octant whose centre is
    /// farther from the surface than its half-diagonal plus the band is filled with ±background
    /// without evaluating its voxels (about a third of the evaluations near a surface). Returns
    /// false when every octant was skipped that way.
    bool fillOctants(const Coord& o, float* v) const
    {
        bool anyNear = false;
        for (int sx = 0; sx < 8; sx += 4)
            for (int sy = 0; sy < 8; sy += 4)
                for (int sz = 0; sz < 8; sz += 4) {
                    bool near = false;
                    const double dc = centre(o.offsetBy(sx, sy, sz), 4, near);
                    if (!near) {
                        const float fill = std::signbit(dc) ? -mBg : mBg;
                        for (int x = sx; x < sx + 4; ++x)
                            for (int y = sy; y < sy + 4; ++y)
                                for (int z = sz; z < sz + 4; ++z) v[(x << 6) | (y << 3) | z] = fill;
                        continue;
                    }
                    anyNear = true;
                    for (int x = sx; x < sx + 4; ++x) {
                        const double px = double(o.x() + x) * mVs;
                        for (int y = sy; y < sy + 4; ++y) {
                            const double py = double(o.y() + y) * mVs;
                            float* row = v + ((x << 6) | (y << 3));
                            for (int z = sz; z < sz + 4; ++z)
                                row[z] = float(voxelValue(mFn, glm::dvec3(px, py, double(o.z() + z) * mVs), mBand, 0));
                        }
                    }
                }
        return anyNear;
    }

    /// Fills the leaf at `origin`; returns null when none of its voxels is active. The values come
    /// from the function's whole-leaf evaluator when it has one (HasBandBlock), else from
    /// fillOctants(); then the band test writes the value mask a 64-bit word at a time.
    LeafT* buildLeaf(const Coord& o) const
    {
        alignas(64) float v[LeafT::SIZE]; // hot in cache; copied into a leaf only if one is needed
        bool anyNear = false;
        if constexpr (HasBandBlock<Fn>::value) {
            alignas(64) double out[LeafT::SIZE];
            mFn.bandDistancesBlock(o, mVs, mBand, out);
            for (int n = 0; n < int(LeafT::SIZE); ++n) v[n] = float(out[n]);
            anyNear = true;
        } else {
            anyNear = fillOctants(o, v);
        }
        if (!anyNear) return nullptr;
        const bool whole = mBox.isInside(CoordBBox(o, o.offsetBy(7)));
        std::uint64_t words[LeafT::SIZE / 64];
        std::uint64_t any = 0;
        for (int w = 0; w < int(LeafT::SIZE / 64); ++w) { // w = x: one word per yz slab
            std::uint64_t bits = bandBits(v + w * 64);
            if (!whole && bits) {
                for (int i = 0; i < 64; ++i)
                    if (!mBox.isInside(o.offsetBy(w, i >> 3, i & 7))) bits &= ~(std::uint64_t(1) << i);
            }
            words[w] = bits;
            any |= bits;
        }
        if (!any) return nullptr;
        // (Not LeafNode's PartialCreate constructor: its buffer misbehaves once
        // openvdb::initialize() has run; the fill by the ordinary constructor is cheap.)
        auto* leaf = new LeafT(o, mBg, false);
        float* data = leaf->buffer().data();
        auto& mask = leaf->getValueMask();
        for (int w = 0; w < int(LeafT::SIZE / 64); ++w) mask.template getWord<std::uint64_t>(w) = words[w];
        if (whole) {
            // Branch-free: inside the band keep the value, outside clamp to ±background.
            for (int n = 0; n < int(LeafT::SIZE); ++n) {
                const float a = std::abs(v[n]);
                data[n] = a < mBg ? v[n] : std::copysign(mBg, v[n]);
            }
        } else {
            for (int n = 0; n < int(LeafT::SIZE); ++n)
                data[n] = (words[n >> 6] >> (n & 63)) & 1 ? v[n] : std::copysign(mBg, v[n]);
        }
        return leaf;
    }

    const Fn& mFn;
    const RasterSettings& mS;
    double mVs, mBand;
    float mBg;
    CoordBBox mBox, mOuter;
    bool mBounded = false;
};

template<class Fn>
openvdb::FloatGrid::Ptr rasterizeFunction(const Fn& fn, const Bounds& bounds, const RasterSettings& s)
{
    return SparseRasterizer<Fn>(fn, bounds, s).run();
}

} // namespace lskit::detail

// SPDX-License-Identifier: Apache-2.0
#include "redistance_search.h"

#include "lskit/error.h"
#include "lskit/rasterize.h"

#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

namespace lskit {

namespace {

glm::dvec3 gradient(const Field& f, const glm::dvec3& x, double h)
{
    return glm::dvec3(f(x + glm::dvec3(h, 0, 0)) - f(x - glm::dvec3(h, 0, 0)),
                      f(x + glm::dvec3(0, h, 0)) - f(x - glm::dvec3(0, h, 0)),
                      f(x + glm::dvec3(0, 0, h)) - f(x - glm::dvec3(0, 0, h))) / (2 * h);
}

} // namespace

void detail::redistanceWithSearch(openvdb::FloatGrid& grid, const Field& field, const FootSearch& search,
                                  double halfWidth, const std::function<bool()>& interrupted,
                                  const std::function<void(double)>& progress)
{
    using TreeT = openvdb::FloatTree;
    using LeafT = TreeT::LeafNodeType;
    using MaskT = LeafT::NodeMaskType;
    const double vs = grid.voxelSize()[0];
    const openvdb::math::Transform& xform = grid.transform();
    const float bg = bandBackground(vs, halfWidth);
    const double bandWidth = double(bg);
    auto worldOf = [&](const openvdb::Coord& c) {
        const openvdb::Vec3d w = xform.indexToWorld(c);
        return glm::dvec3(w.x(), w.y(), w.z());
    };

    // Pass 1: the foot point of every voxel that may be in the band, stored as the offset
    // x − p (float keeps it to ~1e-7 of its length). A voxel whose foot point is not found keeps
    // the first-order estimate f/|∇f| and stores no foot point (its bit in `hasFoot` is off).
    // The feet are kept in one flat array, 3 floats for each active voxel, leaf by leaf in the
    // leaf manager's order and in a leaf in the order of its voxels, not in a Vec3f tree of the
    // grid's topology (a node allocation per leaf, zero-filled: a quarter of the first pass's
    // time on a twisted box) nor 512 slots per leaf (a band fills ~40 % of its leaves: the
    // writes to fresh memory were two thirds of the first pass's own time). An active voxel's
    // slot is wordBase[8 · leaf + word] + the active voxels before it in its 64-bit mask word
    // (the active set does not change in either pass).
    openvdb::tree::LeafManager<TreeT> leaves(grid.tree());
    const std::size_t leafCount = leaves.leafCount();
    constexpr int kWords = int(LeafT::SIZE / 64);
    std::vector<std::size_t> wordBase(leafCount * kWords + 1);
    {
        std::size_t n = 0;
        for (std::size_t i = 0; i < leafCount; ++i) {
            const MaskT& m = leaves.leaf(i).getValueMask();
            for (int w = 0; w < kWords; ++w) {
                wordBase[i * kWords + w] = n;
                n += std::size_t(__builtin_popcountll(m.template getWord<std::uint64_t>(w)));
            }
        }
        wordBase[leafCount * kWords] = n;
    }
    std::unique_ptr<float[]> feet(new float[wordBase[leafCount * kWords] * 3 + 1]); // written before read
    std::vector<MaskT> hasFoot(leafCount);
    // A leaf's index from its address (for the neighbours of pass 2).
    std::vector<std::pair<const LeafT*, std::size_t>> leafIndex(leafCount);
    for (std::size_t i = 0; i < leafCount; ++i) leafIndex[i] = {&leaves.leaf(i), i};
    std::sort(leafIndex.begin(), leafIndex.end());
    auto indexOf = [&](const LeafT* l) -> std::ptrdiff_t {
        if (!l) return -1;
        const auto it = std::lower_bound(leafIndex.begin(), leafIndex.end(), std::make_pair(l, std::size_t(0)));
        return it != leafIndex.end() && it->first == l ? std::ptrdiff_t(it->second) : -1;
    };
    // Interruption and progress, per leaf: pass 1 (the foot points) is nearly all the work.
    std::atomic<bool> stop{false};
    std::size_t done = 0; // guarded by progressMutex
    std::mutex progressMutex;
    auto poll = [&]() {
        if (stop.load(std::memory_order_relaxed)) return true;
        if (interrupted && interrupted()) {
            stop = true;
            return true;
        }
        return false;
    };
    {
        const std::size_t step = std::max<std::size_t>(1, leafCount / 1000);
        if (progress) progress(0.0);
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t leafIdx) {
            if (poll()) return;
            if (progress) {
                std::lock_guard<std::mutex> lock(progressMutex);
                if (++done % step == 0) progress(0.95 * double(done) / double(leafCount));
            }
            float* data = leaf.buffer().data();
            float* fl = feet.get() + wordBase[leafIdx * kWords] * 3; // the leaf's first active voxel
            MaskT& has = hasFoot[leafIdx];
            std::size_t rank = 0; // of the voxel among the leaf's active ones (the iterator's order)
            for (auto it = leaf.beginValueOn(); it; ++it, ++rank) {
                const glm::dvec3 p = worldOf(it.getCoord());
                const double f = search.gridIsBound ? double(data[it.pos()]) : field(p);
                // The field is 1-Lipschitz: |f| ≥ band means the distance is too.
                if (std::abs(f) >= bandWidth) {
                    data[it.pos()] = std::signbit(f) ? -bg : bg;
                    continue;
                }
                glm::dvec3 x;
                if (search.fromCentre(p, x)) {
                    data[it.pos()] = float(std::copysign(glm::length(p - x), f));
                    const glm::dvec3 off = x - p;
                    float* o = fl + 3 * rank;
                    o[0] = float(off.x);
                    o[1] = float(off.y);
                    o[2] = float(off.z);
                    has.setOn(it.pos());
                } else {
                    const glm::dvec3 g = gradient(field, p, 1e-4 * vs);
                    const double gl = glm::length(g), fp = search.gridIsBound ? field(p) : f;
                    data[it.pos()] = float(gl > 1e-12 ? fp / gl : fp);
                }
            }
        });
    }
    // Pass 2: the iteration can find a closest point that is only locally nearest (near creases
    // and the medial axis there are several candidate feet), or none. A neighbour's foot point is
    // also on the surface, so the distance is at most |p − x_q| for each of the 26 neighbours q;
    // when one is nearer than the voxel's own foot (or the voxel has none), the iteration is run
    // again from it, which finds the foot on that neighbour's sheet or crease.
    // This holds for the voxels whose own foot is beyond the band too: a local foot there would
    // otherwise drop a band voxel.
    //   That test alone misses a nearer sheet next to the medial axis: a neighbour's foot on the
    // sheet at distance s from p is |p − x_q| = √(s² + e_T²) away (e_T: the neighbour step's part
    // along the sheet, up to a voxel), so a voxel that kept the foot on a sheet up to
    // √(s² + e_T²) − s farther (0.1 voxel at s = 1 voxel, e_T = ½ voxel) kept it. So the search
    // also runs again from the nearest neighbour foot that lies on another sheet than the
    // voxel's own: its normal (the direction foot → voxel) more than 30° off the own one and the
    // foot off the own foot's tangent plane by more than 0.01 voxel (feet along one crease, seen
    // from different sides, are in that plane; feet on another sheet at distance s are about s
    // off it). Where that sheet could be nearer: |p − x_q| < own distance + 2|e| (its distance
    // from p is at least |p − x_q| − 2|e|, by the triangle inequality twice).
    //   The pass writes the grid in place: a voxel reads only its own pass-1 value (before it
    // writes it) and its neighbours' feet, never their values.
    if (stop) throw Interrupted();
    {
        const float invVs = float(1 / vs);
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t leafIdx) {
            if (poll()) return;
            // The feet of the leaf's voxels and of its one-voxel halo, x_q − q, copied into a
            // dense 10³ block (NaN where a voxel has none): the 26 neighbours of a voxel are then
            // fixed strides away, not 26 tree look-ups.
            constexpr int N = 10;
            float block[N * N * N][3];
            // The same offsets in voxel units, one array per axis, for the prefilter below.
            alignas(16) float sx[N * N * N], sy[N * N * N], sz[N * N * N], sq[N * N * N]; // sq: squared length
            const openvdb::Coord origin = leaf.origin();
            {
                std::ptrdiff_t near[27]; // the leaf index of each of the 27 leaves around (−1: none)
                for (int i = 0; i < 27; ++i)
                    near[i] = indexOf(grid.tree().probeConstLeaf(
                        origin.offsetBy(8 * (i / 9 - 1), 8 * (i / 3 % 3 - 1), 8 * (i % 3 - 1))));
                const float nan = std::numeric_limits<float>::quiet_NaN();
                for (int i = 0; i < N; ++i)
                    for (int j = 0; j < N; ++j) {
                        // Local coordinates −1..8 → the leaf (0..2 per axis) and the offset in it; a
                        // row of the block is three runs along z, in the leaves nk = 0, 1, 2.
                        const int li = i - 1, lj = j - 1;
                        const int ni = li < 0 ? 0 : li > 7 ? 2 : 1, nj = lj < 0 ? 0 : lj > 7 ? 2 : 1;
                        const int x = li & 7, y = lj & 7;
                        for (int nk = 0; nk < 3; ++nk) {
                            const int k0 = nk == 0 ? 0 : nk == 1 ? 1 : 9, k1 = nk == 0 ? 1 : nk == 1 ? 9 : 10;
                            const int bit0 = (y << 3) | (nk == 0 ? 7 : 0); // in mask word x
                            const std::ptrdiff_t n = near[9 * ni + 3 * nj + nk];
                            const int b0 = (i * N + j) * N;
                            if (n < 0) {
                                for (int k = k0; k < k1; ++k) {
                                    block[b0 + k][0] = block[b0 + k][1] = block[b0 + k][2] = nan;
                                    sx[b0 + k] = sy[b0 + k] = sz[b0 + k] = sq[b0 + k] = nan;
                                }
                                continue;
                            }
                            const std::uint64_t act = leaves.leaf(std::size_t(n)).getValueMask().template getWord<std::uint64_t>(x);
                            const std::uint64_t has = hasFoot[std::size_t(n)].template getWord<std::uint64_t>(x);
                            std::size_t slot = wordBase[std::size_t(n) * kWords + x] +
                                               std::size_t(__builtin_popcountll(act & ((std::uint64_t(1) << bit0) - 1)));
                            for (int k = k0; k < k1; ++k) {
                                const int bit = bit0 + (k - k0), b = b0 + k;
                                float* out = block[b];
                                if ((has >> bit) & 1) {
                                    const float* f = feet.get() + 3 * slot;
                                    out[0] = f[0];
                                    out[1] = f[1];
                                    out[2] = f[2];
                                    sx[b] = f[0] * invVs;
                                    sy[b] = f[1] * invVs;
                                    sz[b] = f[2] * invVs;
                                    sq[b] = sx[b] * sx[b] + sy[b] * sy[b] + sz[b] * sz[b];
                                } else {
                                    out[0] = out[1] = out[2] = nan;
                                    sx[b] = sy[b] = sz[b] = sq[b] = nan;
                                }
                                slot += (act >> bit) & 1;
                            }
                        }
                    }
            }
            auto footOf = [&](int index, openvdb::Vec3f& off) {
                const float* f = block[index];
                if (std::isnan(f[0])) return false;
                off = openvdb::Vec3f(f[0], f[1], f[2]);
                return true;
            };
            float* data = leaf.buffer().data();
            // Squared lengths throughout the neighbour loop (26 square roots a voxel were most
            // of this pass's time): cos²30° = 3/4; the feet within 1e-3 voxel of their voxel have
            // no normal to compare; the tangent-plane test at 0.01 voxel.
            const double tiny2 = 1e-6 * vs * vs, offPlane2 = 1e-4 * vs * vs;
            const double stepLen[4] = {0, vs, std::sqrt(2.0) * vs, std::sqrt(3.0) * vs};
            const double inf = std::numeric_limits<double>::infinity();
            // Which voxels with a foot of their own the neighbour loop can change at all: those
            // with a neighbour foot nearer than their own, or one that passes the other-sheet
            // test. The same tests for the 8 voxels of a z row at once, in float and voxel units
            // (vectorized), each with a margin towards "may change" far above float rounding
            // (1e-5 of a squared length, 1e-4 of the 30° test's cos², 1-2 % of the thresholds):
            // a voxel it passes over would keep its pass-1 value in the loop too, so the result
            // is the same, bit for bit.
            // (Bit per voxel, a 64-bit word per x as in the value mask: the loop below visits the
            // active voxels that have no foot of their own or that the prefilter marks.)
            std::uint64_t check[kWords] = {};
            for (int x = 0; x < 8; ++x)
                for (int y = 0; y < 8; ++y) {
                    if (!((leaf.getValueMask().template getWord<std::uint64_t>(x) >> (y << 3)) & 0xff)) continue;
                    const int row = ((x + 1) * N + (y + 1)) * N + 1; // block index of voxel (x, y, 0)
                    const float* vr = data + ((x << 6) | (y << 3));
                    alignas(16) float ox[8], oy[8], oz[8], own2[8], near2[8], c30[8], cpl[8], reach2[4][8];
                    alignas(16) int flag[8], ownNormal[8];
                    for (int k = 0; k < 8; ++k) {
                        ox[k] = sx[row + k];
                        oy[k] = sy[row + k];
                        oz[k] = sz[row + k];
                        own2[k] = sq[row + k];
                        const float d = std::abs(vr[k]) * invVs;
                        near2[k] = d * d * (1 + 1e-5f);
                        c30[k] = 0.7501f * own2[k];
                        cpl[k] = 0.98e-4f * own2[k];
                        for (int l = 1; l < 4; ++l) {
                            const float re = d + 2 * float(stepLen[l] * invVs);
                            reach2[l][k] = re * re * 1.001f;
                        }
                        ownNormal[k] = own2[k] > 0.99e-6f;
                        flag[k] = 0;
                    }
                    for (int dx = -1; dx <= 1; ++dx)
                        for (int dy = -1; dy <= 1; ++dy)
                            for (int dz = -1; dz <= 1; ++dz) {
                                if (!(dx | dy | dz)) continue;
                                const int at = row + (dx * N + dy) * N + dz;
                                const float fx = float(dx), fy = float(dy), fz = float(dz);
                                const float* re2 = reach2[std::abs(dx) + std::abs(dy) + std::abs(dz)];
                                for (int k = 0; k < 8; ++k) {
                                    // NaN where the neighbour has no foot: every test below is then false.
                                    const float qx = sx[at + k], qy = sy[at + k], qz = sz[at + k], q2 = sq[at + k];
                                    const float rx = fx + qx, ry = fy + qy, rz = fz + qz;
                                    const float d2 = rx * rx + ry * ry + rz * rz;
                                    const float dq = ox[k] * qx + oy[k] * qy + oz[k] * qz;
                                    const float pl = ox[k] * rx + oy[k] * ry + oz[k] * rz - own2[k];
                                    const int within30 = int(dq > 0) & int(dq * dq > c30[k] * q2);
                                    const int other = ownNormal[k] & int(d2 < re2[k]) & int(q2 > 0.99e-6f) &
                                                      (within30 ^ 1) & int(pl * pl > cpl[k]);
                                    flag[k] |= int(d2 < near2[k]) | other;
                                }
                            }
                    std::uint64_t bits = 0;
                    for (int k = 0; k < 8; ++k) bits |= std::uint64_t(flag[k] != 0) << k;
                    check[x] |= bits << (y << 3);
                }
            for (int w = 0; w < kWords; ++w) {
                std::uint64_t todo = leaf.getValueMask().template getWord<std::uint64_t>(w) &
                                     (check[w] | ~hasFoot[leafIdx].template getWord<std::uint64_t>(w));
                for (; todo; todo &= todo - 1) {
                    const openvdb::Index pos = openvdb::Index(w * 64 + __builtin_ctzll(todo));
                    const float v = data[pos];
                    const openvdb::Coord c = origin.offsetBy(int(pos >> 6), int((pos >> 3) & 7), int(pos & 7));
                    const int centre = ((c.x() - origin.x() + 1) * N + (c.y() - origin.y() + 1)) * N + (c.z() - origin.z() + 1);
                    openvdb::Vec3f ownF(0.f);
                    const bool hasOwn = footOf(centre, ownF);
                    // Beyond the band: no foot (|f| ≥ band in pass 1), or one at least as far, which
                    // may be a local one (a neighbour's may bring the voxel into the band).
                    if (!(std::abs(v) < bg) && !hasOwn) continue;
                    const double ownD = hasOwn ? std::abs(double(v)) : inf;
                    const glm::dvec3 own(ownF.x(), ownF.y(), ownF.z()); // x_p − p
                    const double own2 = glm::dot(own, own);
                    const bool ownNormal = hasOwn && own2 > tiny2;
                    double best2 = ownD * ownD, jump2 = inf;
                    glm::dvec3 bestOff(0.0), jumpOff(0.0);
                    for (int dx = -1; dx <= 1; ++dx)
                        for (int dy = -1; dy <= 1; ++dy)
                            for (int dz = -1; dz <= 1; ++dz) {
                                if (!(dx | dy | dz)) continue;
                                openvdb::Vec3f off;
                                if (!footOf(centre + (dx * N + dy) * N + dz, off)) continue;
                                const glm::dvec3 oq(off.x(), off.y(), off.z()); // x_q − q
                                const glm::dvec3 r = glm::dvec3(dx, dy, dz) * vs + oq; // x_q − p
                                const double d2 = glm::dot(r, r);
                                if (d2 < best2) {
                                    best2 = d2;
                                    bestOff = r;
                                }
                                if (!ownNormal || !(d2 < jump2)) continue;
                                const double reach = ownD + 2 * stepLen[std::abs(dx) + std::abs(dy) + std::abs(dz)];
                                if (!(d2 < reach * reach)) continue;
                                const double q2 = glm::dot(oq, oq), dq = glm::dot(own, oq);
                                if (!(q2 > tiny2) || (dq > 0 && dq * dq > 0.75 * own2 * q2)) continue; // within 30°
                                const double pl = glm::dot(own, r - own);
                                if (!(pl * pl > offPlane2 * own2)) continue; // in the own tangent plane
                                jump2 = d2;
                                jumpOff = r;
                            }
                    double best = std::sqrt(best2);
                    if (!std::isfinite(best)) continue; // no foot near: keep the first-order estimate
                    const glm::dvec3 p = worldOf(c);
                    // Re-run from the nearer neighbour's foot when it beats the own one by more
                    // than float noise (1e-4 voxel), or when the voxel has none.
                    bool searched = false;
                    if (!hasOwn || best < ownD - 1e-4 * vs) {
                        glm::dvec3 x;
                        searched = true;
                        if (search.fromSeed(p, p + bestOff, x)) best = std::min(best, glm::length(p - x));
                        // Without a converged foot of its own or from the neighbour's, the voxel keeps
                        // its first-order estimate f/|∇f| (exact where the field is a distance, e.g.
                        // off a box's corner, where three sheets meet); a neighbour's foot alone is
                        // only an upper bound.
                        else if (!hasOwn) continue;
                    }
                    // And from the nearest foot on another sheet (above), unless that was the one.
                    if (std::isfinite(jump2) && !(searched && jumpOff == bestOff)) {
                        glm::dvec3 x;
                        if (search.fromSeed(p, p + jumpOff, x)) best = std::min(best, glm::length(p - x));
                    }
                    data[pos] = float(std::copysign(best, double(v)));
                }
            }
        });
    }
    if (stop) throw Interrupted();
    trimToBand(grid, bg);
    if (progress) progress(1.0);
}

} // namespace lskit

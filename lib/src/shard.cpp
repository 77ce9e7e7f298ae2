// SPDX-License-Identifier: Apache-2.0
#include "lskit/shard.h"
#include "lskit/shard_grids.h"

#include "build_piece.h"
#include "lskit/content_uuid.h"
#include "lskit/error.h"
#include "lskit/estimate.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <map>

#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/Prune.h>
#include <memory>
#include <stdexcept>
#include <variant>

namespace lskit {

ShardSpec parseShardSpec(const std::string& text)
{
    const auto bad = [&](const std::string& why) {
        return InputError("--shard \"" + text + "\": " + why + " (expected I/N, piece I of N counted from 0, e.g. 0/4)");
    };
    const std::size_t slash = text.find('/');
    if (slash == std::string::npos || slash == 0 || slash + 1 == text.size()) throw bad("no I/N");
    const auto number = [&](const std::string& s) {
        if (s.size() > 6 || s.find_first_not_of("0123456789") != std::string::npos) throw bad("\"" + s + "\" is not a whole number");
        return std::atoi(s.c_str());
    };
    ShardSpec sp;
    sp.index = number(text.substr(0, slash));
    sp.count = number(text.substr(slash + 1));
    if (sp.count < 1 || sp.count > 65536) throw bad("N must be 1 to 65536");
    if (sp.index >= sp.count) throw bad("I must be less than N");
    return sp;
}

openvdb::Coord shardNodeOrigin(const openvdb::Coord& slot, int offset)
{
    const int k = kShardNodeVoxels;
    return slot + openvdb::Coord((offset >> 10) * k, ((offset >> 5) & 31) * k, (offset & 31) * k);
}

bool ShardPlan::nodesOf(int index, std::size_t slot, int& first, int& end) const
{
    if (index < 0 || index >= count || begin.size() != std::size_t(count) + 1) return false;
    const std::int64_t s0 = std::int64_t(slot) * kShardNodesPerSlot, s1 = s0 + kShardNodesPerSlot;
    const std::int64_t a = std::max(begin[std::size_t(index)], s0), b = std::min(begin[std::size_t(index) + 1], s1);
    if (a >= b) return false;
    first = int(a - s0);
    end = int(b - s0);
    return true;
}

std::vector<openvdb::Coord> ShardPlan::slotsOf(int index) const
{
    std::vector<openvdb::Coord> out;
    int a = 0, b = 0;
    for (std::size_t i = 0; i < slots.size(); ++i)
        if (nodesOf(index, i, a, b)) out.push_back(slots[i]);
    return out;
}

namespace {

/// The share of slot `i`'s cost in its nodes [a, b).
double nodesShare(const ShardPlan& plan, std::size_t i, int a, int b)
{
    if (plan.nodeShare[i].empty()) return double(b - a) / kShardNodesPerSlot;
    double s = 0;
    for (int n = a; n < b; ++n) s += plan.nodeShare[i][std::size_t(n)];
    return s;
}

/// Cuts the units of `plan` (its slots, costs and node shares) into `count` runs: unit u goes to
/// the piece whose share of the total holds the middle of its cost, so each piece gets about
/// total/N (the split depends only on the costs).
void cutPlan(ShardPlan& plan, int count)
{
    plan.count = std::max(1, count);
    plan.begin.assign(std::size_t(plan.count) + 1, std::int64_t(plan.slots.size()) * kShardNodesPerSlot);
    plan.begin[0] = 0;
    if (plan.count == 1) return;
    double total = 0;
    for (double c : plan.cost) total += c;
    const std::int64_t units = std::int64_t(plan.slots.size()) * kShardNodesPerSlot;
    int piece = 0;
    // Sets the start of every piece after `piece` up to `to` at unit `u`.
    const auto advance = [&](int to, std::int64_t u) {
        to = std::min(to, plan.count - 1);
        for (; piece < to; ++piece) plan.begin[std::size_t(piece) + 1] = u;
    };
    if (!(total > 0)) {
        for (int i = 1; i < plan.count; ++i) plan.begin[std::size_t(i)] = units * i / plan.count;
        return;
    }
    double before = 0;
    for (std::size_t i = 0; i < plan.slots.size(); ++i) {
        const std::int64_t u0 = std::int64_t(i) * kShardNodesPerSlot;
        const double c = plan.cost[i];
        if (!(c > 0)) { // no cost: every node goes where the running total is
            advance(int(std::floor(before / total * plan.count)), u0);
            continue;
        }
        for (int n = 0; n < kShardNodesPerSlot; ++n) {
            const double cn = c * (plan.nodeShare[i].empty() ? 1.0 / kShardNodesPerSlot : plan.nodeShare[i][std::size_t(n)]);
            advance(int(std::floor((before + 0.5 * cn) / total * plan.count)), u0 + n);
            before += cn;
        }
    }
    // A piece is built in the boxes of its nodes (buildGroups()): a cut inside an x layer of
    // a slot's nodes makes both pieces around it build the whole layer. Move each cut to the
    // slot's or the layer's boundary (or, for a piece inside one layer, a row's) when that keeps
    // the pieces within a tenth of a piece's share of where the cut was.
    std::vector<double> slotBefore(plan.slots.size() + 1, 0);
    for (std::size_t i = 0; i < plan.slots.size(); ++i) slotBefore[i + 1] = slotBefore[i] + plan.cost[i];
    const auto costBefore = [&](std::int64_t u) {
        const std::size_t i = std::size_t(u / kShardNodesPerSlot);
        if (i >= plan.slots.size()) return total;
        const int o = int(u % kShardNodesPerSlot);
        double share = 0;
        if (plan.nodeShare[i].empty()) share = double(o) / kShardNodesPerSlot;
        else for (int n = 0; n < o; ++n) share += plan.nodeShare[i][std::size_t(n)];
        return slotBefore[i] + plan.cost[i] * share;
    };
    const double tolerance = 0.1 * total / plan.count;
    for (int k = 1; k < plan.count; ++k) {
        const std::int64_t u = plan.begin[std::size_t(k)];
        if (u % kShardNodesPerSlot == 0) continue;
        const double at = costBefore(u);
        const std::int64_t lo = plan.begin[std::size_t(k) - 1], hi = plan.begin[std::size_t(k) + 1];
        for (const std::int64_t grain : {std::int64_t(kShardNodesPerSlot), std::int64_t(1024), std::int64_t(32)}) {
            std::int64_t best = -1;
            double bestError = tolerance;
            for (const std::int64_t cand : {u / grain * grain, (u / grain + 1) * grain}) {
                if (cand < lo || cand > hi) continue;
                const double error = std::fabs(costBefore(cand) - at);
                if (error <= bestError) best = cand, bestError = error;
            }
            if (best >= 0) {
                plan.begin[std::size_t(k)] = best;
                break;
            }
        }
    }
}

} // namespace

double ShardPlan::costOf(int index) const
{
    double c = 0;
    int a = 0, b = 0;
    for (std::size_t i = 0; i < slots.size(); ++i)
        if (nodesOf(index, i, a, b)) c += cost[i] * nodesShare(*this, i, a, b);
    return c;
}

ShardPlan ShardPlan::withCount(int n) const
{
    ShardPlan p = *this;
    cutPlan(p, n);
    return p;
}

namespace {

double resolved(double override, double fromScene) { return override > 0 ? override : fromScene; }

/// The world box of the index box [lo, hi] (voxels) grown by `margin` voxels (voxel centres at i·vs).
Bounds indexBounds(const openvdb::Coord& lo, const openvdb::Coord& hi, double vs, double margin)
{
    Bounds b;
    for (int a = 0; a < 3; ++a) {
        b.min[a] = (double(lo[a]) - margin - 0.5) * vs;
        b.max[a] = (double(hi[a]) + margin + 0.5) * vs;
    }
    return b;
}

/// The world box of the slot at `origin` grown by `margin` voxels.
Bounds slotBounds(const openvdb::Coord& origin, double vs, double margin)
{
    return indexBounds(origin, origin.offsetBy(kShardSlotVoxels - 1), vs, margin);
}

/// The index box of the nodes [first, end) of the slot at `origin` (end > first): the nodes of
/// one z row, of whole rows of one x layer, or of whole x layers.
openvdb::CoordBBox nodesBox(const openvdb::Coord& origin, int first, int end)
{
    const int last = end - 1;
    int lo[3] = {first >> 10, (first >> 5) & 31, first & 31}, hi[3] = {last >> 10, (last >> 5) & 31, last & 31};
    if (lo[0] != hi[0]) lo[1] = 0, hi[1] = 31, lo[2] = 0, hi[2] = 31;
    else if (lo[1] != hi[1]) lo[2] = 0, hi[2] = 31;
    const int k = kShardNodeVoxels;
    return openvdb::CoordBBox(origin + openvdb::Coord(lo[0] * k, lo[1] * k, lo[2] * k),
                              origin + openvdb::Coord(hi[0] * k + k - 1, hi[1] * k + k - 1, hi[2] * k + k - 1));
}

/// What the plan asks of the scene's shape for every node near its surface, made cheap for a
/// union of many leaves (10,000 spheres cost ~0.15 s of CPU per plan, on every MPI rank): the
/// world bounds of every leaf are computed once instead of once per node and leaf, and for a
/// sharp union the children a box test shows to be out of reach are neither evaluated nor
/// measured, the list of those in reach of a box being handed down to the boxes inside it. The
/// answers are exactly those of the direct computation (Shape::evaluate() at the box's centre,
/// estimatedArea() summed in tree order), so the plan is unchanged.
class PlanField {
public:
    /// Indices of the union's children still in reach (ascending).
    using Candidates = std::vector<std::uint32_t>;

    explicit PlanField(const Shape& shape) : mShape(shape) { collect(shape); }

    /// Every child of the union (empty when the shape is not a sharp union).
    Candidates all() const
    {
        Candidates c(mChildBox.size());
        for (std::size_t i = 0; i < c.size(); ++i) c[i] = std::uint32_t(i);
        return c;
    }

    /// True when the shape's field at `p` is finite and farther from 0 than `t` (world units):
    /// std::isfinite(f) && |f| > t for f = Shape::evaluate(p). For a sharp union only the
    /// children in `in` are looked at (the caller's guarantee: the others' fields exceed t at
    /// `p`), and `out` receives those of them within t + slack of `p` by their boxes — outside
    /// its box an exact distance is at least the distance to the box, so the others neither hold
    /// the minimum when the minimum is ≤ t nor bring it to ≤ t. `slack` (world units, ≥ 2·1e-9 of
    /// the coordinates' magnitude: the rounding of the distances) may be larger, to keep in `out`
    /// the children a caller needs for more than the field (areaIn()). A box inside the box of
    /// centre `p` and half diagonal h, of half diagonal h', has its children in `out` for any
    /// t' = t − (h − h') and the same slack.
    bool beyond(const glm::dvec3& p, double t, double slack, const Candidates& in, Candidates& out) const
    {
        out.clear();
        if (!mUnion) {
            const double f = mShape.evaluate(p);
            return std::isfinite(f) && std::fabs(f) > t;
        }
        const double skip = t + slack, skip2 = skip * skip;
        double m = std::numeric_limits<double>::infinity();
        const std::vector<Shape>& children = mShape.children;
        for (const std::uint32_t i : in) {
            if (mSkippable[i] && boxDistance2(mChildBox[i], p) > skip2) continue;
            const double d = children[i].evaluate(p);
            m = out.empty() ? d : std::min(m, d); // (combine()'s sharp union, in child order)
            out.push_back(i);
        }
        if (out.empty()) return true; // every child is farther than t: so is their minimum
        if (!std::isfinite(m)) {
            const double f = mShape.evaluate(p); // (an infinite or NaN field: decided as before)
            return std::isfinite(f) && std::fabs(f) > t;
        }
        return std::fabs(m) > t; // m ≤ t: m is the minimum; m > t: the minimum is > t too
    }

    /// The surface area (world units²) the estimate gives the shape inside `clip` (estimatedArea()
    /// of its leaves, summed in tree order): a cheap measure of the work in one node for the plan
    /// (no grid estimate, no settings copied per node). For a sharp union of leaves only the
    /// children in `near` are measured: `near` must hold every child whose box meets `clip`.
    double areaIn(const Bounds& clip, const Candidates& near) const
    {
        if (mUnion && mAllLeaves) {
            double a = 0;
            for (const std::uint32_t i : near) a += leafArea(i, clip);
            return a;
        }
        std::size_t next = 0;
        return areaIn(mShape, clip, next);
    }

private:
    /// The squared distance from `p` to the box `b` (0 inside).
    static double boxDistance2(const Bounds& b, const glm::dvec3& p)
    {
        const glm::dvec3 d = glm::max(glm::max(b.min - p, p - b.max), glm::dvec3(0.0));
        return glm::dot(d, d);
    }
    void collect(const Shape& shape)
    {
        if (shape.isLeaf()) {
            mLeaves.push_back(&shape.leaf());
            mLeafBox.push_back(shape.leaf().bounds());
            return;
        }
        const bool top = &shape == &mShape && shape.isCsg() && shape.op() == CsgOp::Union && shape.blend <= 0;
        mAllLeaves = top;
        for (const Shape& c : shape.children) {
            collect(c);
            if (!top) continue;
            mAllLeaves = mAllLeaves && c.isLeaf();
            const bool leaf = c.isLeaf() && c.leaf().exact();
            mChildBox.push_back(leaf ? mLeafBox.back() : Bounds::infinite());
            mSkippable.push_back(leaf && mChildBox.back().isFinite());
        }
        mUnion = mUnion || top;
    }
    /// Leaf `i`'s (tree order) estimated area in `clip`; estimatedArea() is 0 where the leaf's
    /// bounds miss the clip box: tested here on the bounds computed once.
    double leafArea(std::size_t i, const Bounds& clip) const
    {
        if (mLeafBox[i].intersected(clip).isEmpty()) return 0;
        const double a = estimatedArea(*mLeaves[i], clip);
        return std::isfinite(a) && a > 0 ? a : 0;
    }
    /// `next`: the index of the shape's first leaf (tree order), advanced past its leaves.
    double areaIn(const Shape& shape, const Bounds& clip, std::size_t& next) const
    {
        if (shape.isLeaf()) return leafArea(next++, clip);
        double a = 0;
        for (const Shape& c : shape.children) a += areaIn(c, clip, next);
        return a;
    }
    const Shape& mShape;
    std::vector<const PlacedPrimitive*> mLeaves; ///< every leaf, in tree order
    std::vector<Bounds> mLeafBox;                ///< their world bounds
    bool mUnion = false;                         ///< the shape is a sharp union
    bool mAllLeaves = false;                     ///< ... of leaves only
    std::vector<Bounds> mChildBox;               ///< its children's bounds (exact leaves; else infinite)
    std::vector<char> mSkippable;                ///< the child is an exact leaf with finite bounds
};

/// Each node's share of the cost of the slot at `origin` (32768 values summing to 1, or empty
/// when no node is found to hold any): nodes the band cannot reach (the scene's field, a
/// distance bound, farther from the node's centre than its half diagonal and the band) hold
/// none; the others the estimate's surface area in the node (its band's voxels, areaIn()), plus
/// a leaf's worth for the node itself. Boxes of 2ᵏ nodes are tested first, so that a slot the
/// surface crosses in a few places costs a few hundred field evaluations, not 32768.
std::vector<float> nodeShares(const Scene& scene, const PlanField& field, const openvdb::Coord& origin, double vs, double hw)
{
    std::vector<float> share(kShardNodesPerSlot, 0.f);
    double sum = 0;
    const double reach = (hw + 8) * vs;
    // PlanField::beyond()'s slack: the rounding margin (1e-9 of the largest coordinate in the
    // slot), and enough to keep the children areaIn() measures: a node's clip box (grown by
    // hw·vs on each side) reaches √3·hw·vs past its half diagonal, the field test only reach.
    const Bounds slot = slotBounds(origin, vs, 0);
    const double eps = 1e-9 * (1 + glm::length(glm::max(glm::abs(slot.min), glm::abs(slot.max))));
    const double slack = 2 * eps + std::max(0.0, std::sqrt(3.0) * hw * vs - reach) * (1 + 1e-9);
    // (x, y, z, size) in nodes within the slot; `near`: the union's children in reach of the box.
    const std::function<void(int, int, int, int, const PlanField::Candidates&)> visit =
        [&](int x, int y, int z, int size, const PlanField::Candidates& near) {
        const openvdb::Coord lo = origin + openvdb::Coord(x * kShardNodeVoxels, y * kShardNodeVoxels, z * kShardNodeVoxels);
        const Bounds box = indexBounds(lo, lo.offsetBy(size * kShardNodeVoxels - 1), vs, 0);
        const Bounds clipped = scene.domain ? scene.domain->intersected(box) : box;
        if (clipped.isEmpty()) return;
        const glm::dvec3 c = 0.5 * (box.min + box.max);
        const double half = 0.5 * glm::length(box.max - box.min);
        PlanField::Candidates inReach;
        if (field.beyond(c, half + reach, slack, near, inReach)) return;
        if (size > 1) {
            const int h = size / 2;
            for (int i = 0; i < 8; ++i) visit(x + (i & 4 ? h : 0), y + (i & 2 ? h : 0), z + (i & 1 ? h : 0), h, inReach);
            return;
        }
        // (The children whose boxes meet the clip box are within half + √3·hw·vs of c: in inReach.)
        double e = field.areaIn(clipped.expanded(hw * vs), inReach) * 2 * hw / (vs * vs);
        e = std::min(e, double(kShardNodeVoxels) * kShardNodeVoxels * kShardNodeVoxels) + 512;
        share[std::size_t((x << 10) | (y << 5) | z)] = float(e);
        sum += e;
    };
    visit(0, 0, 0, kShardSlotVoxels / kShardNodeVoxels, field.all());
    if (!(sum > 0)) return {};
    for (float& v : share) v = float(v / sum);
    return share;
}

Bounds sceneRegion(const Scene& scene)
{
    Bounds b = scene.shape.bounds();
    if (scene.domain) b = b.intersected(*scene.domain);
    return b;
}

} // namespace

namespace {

/// The first and last candidate slot origins of `scene`; false when there is none.
bool slotRange(const Scene& scene, double vs, double hw, openvdb::Coord& lo, openvdb::Coord& hi)
{
    const Bounds region = sceneRegion(scene);
    if (region.isEmpty()) return false;
    if (!region.isFinite())
        throw SceneError(scene.fileName, "/shape", "the shape is unbounded: a sharded build needs a \"domain\"");
    // Every slot the band can touch: the region grown by the band and a generous margin (smooth
    // blends and offsets widen their children's bands; a leaf reaches 7 voxels past its voxels).
    const double grow = (hw + 2.0 * kShardMarginVoxels) * vs;
    for (int a = 0; a < 3; ++a) {
        const double l = std::floor((region.min[a] - grow) / vs), h = std::ceil((region.max[a] + grow) / vs);
        if (!(std::fabs(l) < 2e9 && std::fabs(h) < 2e9))
            throw SceneError(scene.fileName, "", "the grid would reach beyond OpenVDB's 32-bit index space");
        lo[a] = int(std::floor(l / kShardSlotVoxels)) * kShardSlotVoxels;
        hi[a] = int(std::floor(h / kShardSlotVoxels)) * kShardSlotVoxels;
    }
    return true;
}

} // namespace

std::size_t shardSlotCount(const Scene& scene, double vsOverride, double hwOverride)
{
    openvdb::Coord lo, hi;
    if (!slotRange(scene, resolved(vsOverride, scene.voxelSize), resolved(hwOverride, scene.halfWidth), lo, hi)) return 0;
    double n = 1;
    for (int a = 0; a < 3; ++a) n *= double(hi[a] - lo[a]) / kShardSlotVoxels + 1;
    return n > 1e15 ? std::size_t(1e15) : std::size_t(n);
}

ShardPlan planShards(const Scene& scene, int count, double vsOverride, double hwOverride)
{
    const double vs = resolved(vsOverride, scene.voxelSize), hw = resolved(hwOverride, scene.halfWidth);
    ShardPlan plan;
    plan.count = std::max(1, count);
    openvdb::Coord lo, hi;
    if (!slotRange(scene, vs, hw, lo, hi)) {
        cutPlan(plan, plan.count);
        return plan;
    }
    const double slotsTotal = double(hi[0] - lo[0] + kShardSlotVoxels) * double(hi[1] - lo[1] + kShardSlotVoxels)
                              * double(hi[2] - lo[2] + kShardSlotVoxels) / std::pow(double(kShardSlotVoxels), 3);
    if (slotsTotal > 1e6)
        throw SceneError(scene.fileName, "", "the grid spans more than a million 4096³ root slots: too large to shard");
    // (Root-table order: x, then y, then z, as openvdb::Coord's operator<.)
    for (int x = lo[0]; x <= hi[0]; x += kShardSlotVoxels)
        for (int y = lo[1]; y <= hi[1]; y += kShardSlotVoxels)
            for (int z = lo[2]; z <= hi[2]; z += kShardSlotVoxels) {
                const openvdb::Coord o(x, y, z);
                const Bounds box = slotBounds(o, vs, 0);
                RasterSettings st; // (the scene clipped to the slot, without copying the scene)
                st.voxelSize = vs;
                st.halfWidth = hw;
                st.domain = scene.domain ? scene.domain->intersected(box) : box;
                double c = 0;
                if (!st.domain.isEmpty()) c = estimateBuild(scene.shape, st).gridBytes;
                if (!std::isfinite(c) || c < 0) c = 0;
                plan.slots.push_back(o);
                plan.cost.push_back(c);
            }
    plan.nodeShare.resize(plan.slots.size());
    if (plan.count > 1) {
        const PlanField field(scene.shape);
        for (std::size_t i = 0; i < plan.slots.size(); ++i)
            if (plan.cost[i] > 0) plan.nodeShare[i] = nodeShares(scene, field, plan.slots[i], vs, hw);
    }
    cutPlan(plan, plan.count);
    return plan;
}

int shardMarginVoxels(const Shape& shape)
{
    const std::function<bool(const Shape&)> sharp = [&](const Shape& n) {
        if (n.isLeaf()) return n.leaf().exact() && !std::holds_alternative<MeshSolid>(n.leaf().primitive);
        if (n.isLevelSetOp() || n.isWarp() || n.blend > 0) return false;
        for (const Shape& c : n.children)
            if (!sharp(c)) return false;
        return true;
    };
    return sharp(shape) && !shape.needsRedistance() ? kShardSharpMarginVoxels : kShardMarginVoxels;
}

openvdb::FloatGrid::Ptr buildShard(const Scene& scene, const ShardSpec& spec, const std::string& settingsKey,
                                   BuildStats* stats, double vsOverride, double hwOverride,
                                   std::function<bool()> interrupted, RasterSettings::ProgressFn progress)
{
    const double vs = resolved(vsOverride, scene.voxelSize), hw = resolved(hwOverride, scene.halfWidth);
    return buildShard(scene, planShards(scene, spec.count, vs, hw), spec, settingsKey, stats, vsOverride, hwOverride,
                      std::move(interrupted), std::move(progress));
}

namespace {

/// One build of a piece: a domain and the slots (indices into the plan's) whose nodes it makes.
struct BuildGroup {
    Bounds domain;
    std::vector<std::size_t> slots;
};

/// The builds that make piece `index`: its slots' node boxes (grown by the margin), grouped so
/// that no build covers much more of the scene than its slots do. One box around all of them
/// would not do: a piece holding the slots of one x of the root table before a slot it shares
/// (root-table order is x, then y, then z) gets a box over every slot in between, and would
/// build most of the scene to keep a tenth of it (the 10,000 spheres of the harness's task 11b
/// in a unit cube, whose band reaches the slots at y < 0 and z < 0: piece 0 of 2 built them
/// all). A box joins a group when the group's box grown to take it covers, within the shape's
/// bounds grown by the band and the margin, at most 10 % more than the two did apart; a box
/// outside the scene's reach (those bounds grown by the band and twice kShardMarginVoxels, as the
/// plan's slots are) is not built (nothing there but the background). Each node's values are the same in any build whose domain holds
/// the node and its margin (buildShard()'s premise), so the builds give the whole build's bytes.
std::vector<BuildGroup> buildGroups(const Scene& scene, const ShardPlan& plan, int index, double vs, double hw)
{
    const double margin = shardMarginVoxels(scene.shape);
    const Bounds region = sceneRegion(scene);
    const Bounds reach = region.expanded((hw + 2.0 * kShardMarginVoxels) * vs);
    // (The volumes compared: within the shape's bounds grown by the band and the margin, where
    // a build's work is; the reach above only decides what need not be built at all.)
    const Bounds work = region.expanded((hw + margin) * vs);
    const auto volume = [&](const Bounds& b) {
        const Bounds c = b.intersected(work);
        if (c.isEmpty()) return 0.0;
        const glm::dvec3 e = c.extent();
        return e.x * e.y * e.z;
    };
    std::vector<BuildGroup> groups;
    std::vector<double> volumes;
    int a = 0, b = 0;
    for (std::size_t i = 0; i < plan.slots.size(); ++i) {
        if (!plan.nodesOf(index, i, a, b)) continue;
        const openvdb::CoordBBox nb = nodesBox(plan.slots[i], a, b);
        Bounds box = indexBounds(nb.min(), nb.max(), vs, margin);
        if (scene.domain) box = scene.domain->intersected(box);
        if (box.intersected(reach).isEmpty()) continue;
        const double v = volume(box);
        bool joined = false;
        for (std::size_t k = 0; k < groups.size() && !joined; ++k) {
            const Bounds grown = groups[k].domain.united(box);
            const double vg = volume(grown);
            if (vg <= 1.1 * (volumes[k] + v)) {
                groups[k].domain = grown;
                groups[k].slots.push_back(i);
                volumes[k] = vg;
                joined = true;
            }
        }
        if (!joined) {
            groups.push_back({box, {i}});
            volumes.push_back(v);
        }
    }
    // Groups that together make a box (the two halves of a slab of slots) become one build.
    for (bool merged = true; merged;) {
        merged = false;
        for (std::size_t k = 0; k < groups.size() && !merged; ++k)
            for (std::size_t j = k + 1; j < groups.size() && !merged; ++j) {
                const Bounds grown = groups[k].domain.united(groups[j].domain);
                const double vg = volume(grown);
                if (vg <= 1.1 * (volumes[k] + volumes[j])) {
                    groups[k].domain = grown;
                    groups[k].slots.insert(groups[k].slots.end(), groups[j].slots.begin(), groups[j].slots.end());
                    volumes[k] = vg;
                    groups.erase(groups.begin() + std::ptrdiff_t(j));
                    volumes.erase(volumes.begin() + std::ptrdiff_t(j));
                    merged = true;
                }
            }
    }
    return groups;
}

/// Moves from `src` (a build of piece `index`) into `dst` the root entries (children and tiles)
/// of the piece's slots among `slots`, and in a slot it shares the 128³ nodes and tiles of its
/// own offsets; the rest stays behind.
void keepPieceNodes(openvdb::FloatGrid& srcGrid, openvdb::FloatTree::RootNodeType& dst, const ShardPlan& plan, int index,
                    const std::vector<std::size_t>& slots)
{
    const float bg = srcGrid.background();
    auto& src = srcGrid.tree().root();
    using ChildT = openvdb::FloatTree::RootNodeType::ChildNodeType;
    using Int1T = ChildT::ChildNodeType;
    // The root's tiles (table entries without a child), by origin.
    std::map<openvdb::Coord, std::pair<float, bool>> tiles;
    for (auto it = src.cbeginValueAll(); it; ++it) tiles[it.getCoord()] = {*it, it.isValueOn()};
    int first = 0, end = 0;
    for (const std::size_t i : slots) {
        if (!plan.nodesOf(index, i, first, end)) continue;
        const openvdb::Coord& o = plan.slots[i];
        ChildT* child = src.template probeNode<ChildT>(o);
        const auto t = tiles.find(o);
        if (first == 0 && end == kShardNodesPerSlot) {
            if (child) {
                src.template stealNode<ChildT>(o, bg, false); // (returns `child`, now the piece's)
                dst.addChild(child);
            } else if (t != tiles.end()) {
                dst.addTile(o, t->second.first, t->second.second);
            }
            continue;
        }
        auto node = std::make_unique<ChildT>(o, bg, false);
        bool kept = false;
        for (int n = first; n < end; ++n) {
            const openvdb::Coord at = shardNodeOrigin(o, n);
            float value = bg;
            bool on = false;
            if (child && child->isChildMaskOn(openvdb::Index(n))) {
                node->addChild(child->template stealNode<Int1T>(at, bg, false));
                kept = true;
                continue;
            }
            if (child) value = child->getValue(at), on = child->isValueOn(at);
            else if (t != tiles.end()) value = t->second.first, on = t->second.second;
            if (on || value != bg) {
                node->addTile(openvdb::Index(n), value, on);
                kept = true;
            }
        }
        if (kept) dst.addChild(node.release());
    }
}

/// InputError unless `plan` is a plan of `spec.count` pieces.
void requirePlanFor(const ShardPlan& plan, const ShardSpec& spec)
{
    if (plan.count != spec.count || plan.begin.size() != std::size_t(plan.count) + 1)
        throw InputError("piece " + spec.str() + ": the plan given is for " + std::to_string(plan.count) + " pieces");
}

/// The scene built in `group`'s box at voxel size `vs` and band `hw` voxels, as the whole build
/// builds it (unions in one pass even where a leaf crosses the box's faces: build_piece.h); a
/// SceneError without a location is given the scene file's.
openvdb::FloatGrid::Ptr buildGroup(const Scene& scene, const BuildGroup& group, double vs, double hw,
                                   std::function<bool()> interrupted, RasterSettings::ProgressFn progress, BuildStats* stats,
                                   RasterSettings::NodeFn nodeDone)
{
    RasterSettings s;
    s.voxelSize = vs;
    s.halfWidth = hw;
    s.domain = group.domain;
    s.interrupted = std::move(interrupted);
    s.progress = std::move(progress);
    s.nodeDone = std::move(nodeDone);
    try {
        return detail::buildLevelSetPiece(scene.shape, s, scene.domain ? *scene.domain : Bounds::infinite(), stats);
    } catch (const SceneError& e) {
        if (!e.file().empty() || e.line() != 0) throw;
        throw SceneError(scene.fileName, e.pointer(), e.detail());
    }
}

} // namespace

openvdb::FloatGrid::Ptr buildShard(const Scene& scene, const ShardPlan& plan, const ShardSpec& spec, const std::string& settingsKey,
                                   BuildStats* stats, double vsOverride, double hwOverride,
                                   std::function<bool()> interrupted, RasterSettings::ProgressFn progress,
                                   RasterSettings::NodeFn nodeDone)
{
    const double vs = resolved(vsOverride, scene.voxelSize), hw = resolved(hwOverride, scene.halfWidth);
    requirePlanFor(plan, spec);
    if (nodeDone && !buildsInOnePass(scene)) throw std::invalid_argument("buildShard: nodeDone for a scene not built in one pass");
    const std::vector<BuildGroup> groups = buildGroups(scene, plan, spec.index, vs, hw);
    openvdb::FloatGrid::Ptr out;
    BuildStats local;
    if (!groups.empty()) {
        const float bg = float(hw * vs); // (the background every build of the scene has)
        for (const BuildGroup& group : groups) {
            BuildStats part;
            const openvdb::FloatGrid::Ptr g = buildGroup(scene, group, vs, hw, interrupted, progress, &part, nodeDone);
            if (interrupted && interrupted()) break;
            local.leafShapes = part.leafShapes;
            local.csgOperations = part.csgOperations;
            local.redistanced = local.redistanced || part.redistanced;
            local.seconds += part.seconds;
            if (!out) {
                out = openvdb::FloatGrid::create(g->background());
                out->setTransform(g->transform().copy());
            }
            keepPieceNodes(*g, out->tree().root(), plan, spec.index, group.slots);
        }
        if (!out) { // interrupted before the first build ended
            out = openvdb::FloatGrid::create(bg);
            out->setTransform(openvdb::math::Transform::createLinearTransform(vs));
        }
    } else {
        out = openvdb::FloatGrid::create(float(hw * vs));
        out->setTransform(openvdb::math::Transform::createLinearTransform(vs));
        local.leafShapes = scene.shape.leafCount();
        local.redistanced = scene.shape.needsRedistance();
    }
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    out->setName(scene.name);
    out->setCreator(versionString());
    out->insertMeta("lskit_scene", openvdb::StringMetadata(scene.text));
    out->insertMeta("lskit_redistanced", openvdb::BoolMetadata(local.redistanced));
    out->insertMeta("lskit_shard", openvdb::StringMetadata(spec.str()));
    // The piece's units: the first one's slot and offset, the last one's slot and end offset.
    std::string nodes;
    const std::int64_t u0 = plan.begin[std::size_t(spec.index)], u1 = plan.begin[std::size_t(spec.index) + 1];
    if (u0 < u1) {
        const openvdb::Coord& a = plan.slots[std::size_t(u0 / kShardNodesPerSlot)];
        const openvdb::Coord& b = plan.slots[std::size_t((u1 - 1) / kShardNodesPerSlot)];
        nodes = std::to_string(a[0]) + " " + std::to_string(a[1]) + " " + std::to_string(a[2]) + " "
                + std::to_string(u0 % kShardNodesPerSlot) + " " + std::to_string(b[0]) + " " + std::to_string(b[1]) + " "
                + std::to_string(b[2]) + " " + std::to_string((u1 - 1) % kShardNodesPerSlot + 1);
    }
    out->insertMeta("lskit_shard_nodes", openvdb::StringMetadata(nodes));
    out->insertMeta("lskit_shard_key", openvdb::StringMetadata(settingsKey));
    if (stats) *stats = local;
    return out;
}

openvdb::GridPtrVec deriveShardGrids(const Scene& scene, const ShardPlan& plan, const ShardSpec& spec,
                                     const openvdb::FloatGrid& piece, const std::vector<Operator>& ops,
                                     const OperatorSettings& settings, double vsOverride, double hwOverride,
                                     std::function<bool()> interrupted)
{
    for (Operator op : ops)
        if (op == Operator::Gradient || op == Operator::Normal)
            throw InputError(std::string("--grids ") + operatorName(op) + ": vector grids are not available for pieces or MPI "
                             "builds (the scalar ones are: laplacian, mean_curvature, gaussian_curvature, k1, k2); "
                             "make them from the merged file (lskit filter)");
    if (ops.empty()) return {};
    const double vs = resolved(vsOverride, scene.voxelSize), hw = resolved(hwOverride, scene.halfWidth);
    requirePlanFor(plan, spec);
    // As deriveSceneGrids(): the stencils' band when the level set's is narrower (the band is a
    // float background: 3 voxels may read 2.9999999).
    const double band = piece.background() / piece.voxelSize()[0];
    const int need = fullCoverageHalfWidth(settings.scheme, ops);
    const bool widen = band + 1e-3 < need;
    const double sourceBand = widen ? double(need) : hw;
    std::vector<openvdb::FloatGrid::Ptr> out(ops.size());
    const auto adopt = [&](const openvdb::GridPtrVec& derived) {
        for (std::size_t k = 0; k < ops.size(); ++k)
            if (!out[k]) {
                const auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(derived[k]);
                if (!f) throw std::logic_error("deriveShardGrids: a scalar operator gave a vector grid");
                out[k] = f->copyWithNewTree(); // (name, class, transform and metadata; no voxels)
            }
    };
    for (const BuildGroup& group : buildGroups(scene, plan, spec.index, vs, sourceBand)) {
        const openvdb::FloatGrid::Ptr g = buildGroup(scene, group, vs, sourceBand, interrupted, {}, nullptr, {});
        if (interrupted && interrupted()) throw Interrupted();
        if (g->activeVoxelCount() == 0) continue; // (computeOperators refuses an empty level set)
        g->setName(piece.getName()); // (the derived grids' lskit_source_grid)
        g->setGridClass(openvdb::GRID_LEVEL_SET);
        const openvdb::GridPtrVec derived = computeOperators(*g, ops, settings);
        adopt(derived);
        for (std::size_t k = 0; k < ops.size(); ++k)
            keepPieceNodes(*openvdb::gridPtrCast<openvdb::FloatGrid>(derived[k]), out[k]->tree().root(), plan, spec.index,
                           group.slots);
    }
    if (!out.empty() && !out.front()) {
        // No surface in the piece: empty grids with the derived grids' names and metadata, taken
        // from the operators on a small sphere (the metadata do not depend on the level set).
        openvdb::FloatGrid::Ptr probe = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(4.f, openvdb::Vec3f(0.f), 1.f, 3.f);
        probe->setTransform(piece.transform().copy());
        probe->setName(piece.getName());
        probe->setGridClass(openvdb::GRID_LEVEL_SET);
        adopt(computeOperators(*probe, ops, settings));
    }
    openvdb::GridPtrVec grids;
    for (const openvdb::FloatGrid::Ptr& f : out) {
        if (widen) { // as deriveSceneGrids' restrictTo(): the level set's active voxels only
            f->tree().topologyIntersection(piece.tree());
            for (auto leaf = f->tree().beginLeaf(); leaf; ++leaf)
                for (auto it = leaf->beginValueOff(); it; ++it) leaf->setValueOnly(it.pos(), 0.f);
            openvdb::tools::pruneInactive(f->tree());
        }
        for (const char* name : {"lskit_shard", "lskit_shard_key", "lskit_shard_nodes"})
            if (const auto m = piece.getMetadata<openvdb::StringMetadata>(name)) f->insertMeta(name, *m);
        grids.push_back(f);
    }
    return grids;
}

std::string shardKey(const Scene& scene, double voxelSize, double halfWidth, const std::string& options)
{
    ContentDigest d;
    const auto add = [&](const std::string& s) {
        const std::uint64_t n = s.size();
        d.update(&n, sizeof n);
        d.update(s.data(), s.size());
    };
    char num[64];
    add(scene.text);
    std::snprintf(num, sizeof num, "%.17g %.17g", resolved(voxelSize, scene.voxelSize), resolved(halfWidth, scene.halfWidth));
    add(num);
    add(versionString());
    add(options);
    std::uint8_t b[16];
    d.digest(b);
    std::string hex;
    for (std::uint8_t v : b) {
        std::snprintf(num, sizeof num, "%02x", v);
        hex += num;
    }
    return hex;
}

} // namespace lskit

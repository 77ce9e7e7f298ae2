// SPDX-License-Identifier: Apache-2.0
#include "lskit/shard.h"

#include "build_piece.h"
#include "lskit/content_uuid.h"
#include "lskit/error.h"
#include "lskit/estimate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>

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

std::vector<openvdb::Coord> ShardPlan::slotsOf(int index) const
{
    std::vector<openvdb::Coord> out;
    for (std::size_t i = 0; i < slots.size(); ++i)
        if (owner[i] == index) out.push_back(slots[i]);
    return out;
}

double ShardPlan::costOf(int index) const
{
    double c = 0;
    for (std::size_t i = 0; i < slots.size(); ++i)
        if (owner[i] == index) c += cost[i];
    return c;
}

namespace {

double resolved(double override, double fromScene) { return override > 0 ? override : fromScene; }

/// The world box of the slot at `origin` grown by `margin` voxels (voxel centres at i·vs).
Bounds slotBounds(const openvdb::Coord& origin, double vs, double margin)
{
    Bounds b;
    for (int a = 0; a < 3; ++a) {
        b.min[a] = (double(origin[a]) - margin - 0.5) * vs;
        b.max[a] = (double(origin[a]) + kShardSlotVoxels - 1 + margin + 0.5) * vs;
    }
    return b;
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
    if (!slotRange(scene, vs, hw, lo, hi)) return plan;
    const double slotsTotal = double(hi[0] - lo[0] + kShardSlotVoxels) * double(hi[1] - lo[1] + kShardSlotVoxels)
                              * double(hi[2] - lo[2] + kShardSlotVoxels) / std::pow(double(kShardSlotVoxels), 3);
    if (slotsTotal > 1e6)
        throw SceneError(scene.fileName, "", "the grid spans more than a million 4096³ root slots: too large to shard");
    // (Root-table order: x, then y, then z, as openvdb::Coord's operator<.)
    for (int x = lo[0]; x <= hi[0]; x += kShardSlotVoxels)
        for (int y = lo[1]; y <= hi[1]; y += kShardSlotVoxels)
            for (int z = lo[2]; z <= hi[2]; z += kShardSlotVoxels) {
                const openvdb::Coord o(x, y, z);
                Scene clipped = scene;
                const Bounds box = slotBounds(o, vs, 0);
                clipped.domain = scene.domain ? scene.domain->intersected(box) : box;
                double c = 0;
                if (!clipped.domain->isEmpty()) c = estimateScene(clipped, vs, hw).gridBytes;
                if (!std::isfinite(c) || c < 0) c = 0;
                plan.slots.push_back(o);
                plan.cost.push_back(c);
            }
    // Consecutive runs: slot i goes to the piece whose share of the total holds the middle of its
    // cost, so each piece gets about total/N (the split depends only on the costs).
    double total = 0;
    for (double c : plan.cost) total += c;
    double before = 0;
    plan.owner.resize(plan.slots.size());
    for (std::size_t i = 0; i < plan.slots.size(); ++i) {
        const double mid = before + 0.5 * plan.cost[i];
        int piece = total > 0 ? int(std::floor(mid / total * plan.count)) : int(i * plan.count / plan.slots.size());
        piece = std::clamp(piece, i > 0 ? plan.owner[i - 1] : 0, plan.count - 1);
        plan.owner[i] = piece;
        before += plan.cost[i];
    }
    return plan;
}

Bounds shardBuildDomain(const Scene& scene, const ShardPlan& plan, int index, double vsOverride)
{
    const double vs = resolved(vsOverride, scene.voxelSize);
    Bounds box;
    for (const openvdb::Coord& o : plan.slotsOf(index)) box = box.united(slotBounds(o, vs, kShardMarginVoxels));
    if (box.isEmpty()) return box;
    return scene.domain ? scene.domain->intersected(box) : box;
}

openvdb::FloatGrid::Ptr buildShard(const Scene& scene, const ShardSpec& spec, const std::string& settingsKey,
                                   BuildStats* stats, double vsOverride, double hwOverride,
                                   std::function<bool()> interrupted, RasterSettings::ProgressFn progress)
{
    const double vs = resolved(vsOverride, scene.voxelSize), hw = resolved(hwOverride, scene.halfWidth);
    const ShardPlan plan = planShards(scene, spec.count, vs, hw);
    const std::vector<openvdb::Coord> mine = plan.slotsOf(spec.index);
    openvdb::FloatGrid::Ptr out;
    BuildStats local;
    if (!mine.empty()) {
        RasterSettings s;
        s.voxelSize = vs;
        s.halfWidth = hw;
        s.domain = shardBuildDomain(scene, plan, spec.index, vs);
        s.interrupted = std::move(interrupted);
        s.progress = std::move(progress);
        openvdb::FloatGrid::Ptr g;
        try {
            // (Unions are built as the whole build builds them: one pass even where a leaf crosses
            // the piece's cut; see build_piece.h.)
            g = detail::buildLevelSetPiece(scene.shape, s, scene.domain ? *scene.domain : Bounds::infinite(), &local);
        } catch (const SceneError& e) {
            if (!e.file().empty() || e.line() != 0) throw;
            throw SceneError(scene.fileName, e.pointer(), e.detail());
        }
        // Keep the root entries (children and tiles) of the piece's slots, drop the rest.
        out = openvdb::FloatGrid::create(g->background());
        out->setTransform(g->transform().copy());
        auto& dst = out->tree().root();
        auto& src = g->tree().root();
        // The root's tiles (table entries without a child), by origin.
        std::map<openvdb::Coord, std::pair<float, bool>> tiles;
        for (auto it = src.cbeginValueAll(); it; ++it) tiles[it.getCoord()] = {*it, it.isValueOn()};
        for (const openvdb::Coord& o : mine) {
            using ChildT = openvdb::FloatTree::RootNodeType::ChildNodeType;
            if (ChildT* child = src.template probeNode<ChildT>(o)) {
                src.template stealNode<ChildT>(o, g->background(), false); // (returns `child`, now the piece's)
                dst.addChild(child);
            } else if (auto t = tiles.find(o); t != tiles.end()) {
                dst.addTile(o, t->second.first, t->second.second);
            }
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
    out->insertMeta("lskit_shard_key", openvdb::StringMetadata(settingsKey));
    if (stats) *stats = local;
    return out;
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

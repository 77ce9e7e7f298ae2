// SPDX-License-Identifier: Apache-2.0
#include "lskit/estimate.h"

#include "level_set_ops_build.h"

#include "lskit/csg.h"
#include "lskit/error.h"

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

namespace lskit {

namespace {

constexpr double kPi = 3.14159265358979323846;

using LeafT = openvdb::FloatTree::LeafNodeType;
using Int1T = openvdb::FloatTree::RootNodeType::ChildNodeType::ChildNodeType;
using Int2T = openvdb::FloatTree::RootNodeType::ChildNodeType;

// Measured constants (docs/errors.md, "Limits"; release build, OpenVDB 10, glibc malloc):
//  * a leaf costs sizeof(LeafNode) + its 512-float buffer + allocator overhead;
//  * the leaves a band of t voxels meets: area/(8·vs)² · (t + kLeafSlack)/8 — the slack is the
//    mean width of a leaf across the surface (the band clips leaves it only grazes);
//  * internal 128³ nodes: area/(128·vs)² · kInt1PerArea (about 1.5: the mean projected width of a
//    cube over random orientations), plus the same for 4096³ nodes.
//  * kRssPerGridByte: resident bytes per byte of memUsage() (allocator and TBB arenas).
constexpr double kLeafSlack = 10.0;
constexpr double kInt1PerArea = 1.6;
constexpr double kRssPerGridByte = 1.05;
const double kLeafBytes = double(sizeof(LeafT)) + double(LeafT::SIZE * sizeof(float)) + 32.0;
const double kInt1Bytes = double(sizeof(Int1T)) + 16.0;
const double kInt2Bytes = double(sizeof(Int2T)) + 16.0;

double boxVolume(const Bounds& b)
{
    if (b.isEmpty()) return 0;
    const glm::dvec3 e = b.extent();
    return e.x * e.y * e.z;
}

/// Half the surface of a box: the area of a closed convex surface that just fits in it is about
/// this (a sphere: 12 r² against 4π r²).
double halfBoxSurface(const Bounds& b)
{
    if (b.isEmpty()) return 0;
    const glm::dvec3 e = b.extent();
    return e.x * e.y + e.y * e.z + e.z * e.x;
}

/// Largest area a plane with unit normal n can have inside box b: its polygon projects along
/// axis k into the face of the box normal to k with the factor |n_k|.
double planeAreaInBox(const glm::dvec3& n, const Bounds& b)
{
    if (b.isEmpty()) return 0;
    if (!b.isFinite()) return std::numeric_limits<double>::infinity();
    const glm::dvec3 e = b.extent();
    const double face[3] = {e.y * e.z, e.z * e.x, e.x * e.y};
    const double len = glm::length(n);
    double best = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
        const double c = std::abs(n[k]) / len;
        if (c > 1e-12) best = std::min(best, face[k] / c);
    }
    return best;
}

/// Knud Thomsen's approximation of an ellipsoid's area (relative error ≤ 1.06 %).
double ellipsoidArea(double a, double b, double c)
{
    const double p = 1.6075;
    const double ap = std::pow(a, p), bp = std::pow(b, p), cp = std::pow(c, p);
    return 4 * kPi * std::pow((ap * bp + ap * cp + bp * cp) / 3.0, 1.0 / p);
}

/// Local-space area of the primitives with a closed form.
struct LocalArea {
    double operator()(const Sphere& s) const { return 4 * kPi * s.radius * s.radius; }
    double operator()(const Box& b) const
    {
        // Rounded box: the flat faces shrunk by the rounding, quarter cylinders along the edges,
        // and one sphere of the rounding radius from the eight corners.
        const glm::dvec3 f = 2.0 * (b.halfSize - b.rounding);
        const double r = b.rounding;
        return 2 * (f.x * f.y + f.y * f.z + f.z * f.x) + kPi * r * (f.x + f.y + f.z) * 2 + 4 * kPi * r * r;
    }
    double operator()(const Torus& t) const { return 4 * kPi * kPi * t.majorRadius * t.minorRadius; }
    double operator()(const Cylinder& c) const { return 2 * kPi * c.radius * (c.height + c.radius); }
    double operator()(const Capsule& c) const
    {
        return 4 * kPi * c.radius * c.radius + 2 * kPi * c.radius * glm::length(c.b - c.a);
    }
    double operator()(const Cone& c) const
    {
        return kPi * c.radius * (c.radius + std::hypot(c.radius, c.height));
    }
    double operator()(const HalfSpace&) const { return std::numeric_limits<double>::infinity(); }
    /// Profile solids: the surface of their bounding box (an upper bound for a convex profile).
    double operator()(const Extrusion& e) const { return boxArea(e.bounds()); }
    double operator()(const Revolution& r) const { return boxArea(r.bounds()); }
    static double boxArea(const Bounds& b)
    {
        const glm::dvec3 x = b.extent();
        return 2 * (x.x * x.y + x.y * x.z + x.z * x.x);
    }
    double operator()(const Quadric&) const { return std::numeric_limits<double>::infinity(); }
    double operator()(const MeshSolid& m) const { return m.surfaceArea(); }
    /// Every sphere in full: overlapping spheres are over-counted (an upper bound).
    double operator()(const SphereSet& set) const
    {
        double a = 0;
        for (const Sphere& s : *set.spheres) a += 4 * kPi * s.radius * s.radius;
        return a;
    }
};

/// How a linear map L changes a surface: the mean over unit normals n (a fixed, even spread of
/// directions) of the area factor |det L|·|L⁻ᵀn| — exact for a sphere, whose normals are spread
/// evenly — and of the thickness factor 1/(σmin·|L⁻ᵀn|) by which the band of the distance bound
/// σmin·d(L⁻¹p) (what rasterize() evaluates for such placements, before redistancing) is wider
/// than the true band.
struct MapFactors {
    double area = 1, thickness = 1;
};

MapFactors mapFactors(const Affine& toWorld)
{
    const glm::dmat3 lin(toWorld.matrix());
    const glm::dmat3 invT = glm::transpose(glm::inverse(lin));
    const double det = std::abs(glm::determinant(lin));
    constexpr int kDirections = 256;
    const double golden = kPi * (3.0 - std::sqrt(5.0));
    double area = 0, thick = 0;
    for (int i = 0; i < kDirections; ++i) {
        const double z = 1.0 - (2.0 * i + 1.0) / kDirections;
        const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
        const glm::dvec3 n(r * std::cos(golden * i), r * std::sin(golden * i), z);
        const double g = glm::length(invT * n);
        area += det * g;
        thick += det * g / (toWorld.sigmaMin() * g);
    }
    MapFactors f;
    f.area = area / kDirections;
    f.thickness = std::max(1.0, thick / area); // area-weighted mean
    return f;
}

/// Per-node result: the summed (clipped) surface area, the bytes of the node's grid and the peak
/// bytes while it is built (both without the process baseline).
struct NodeEstimate {
    double area = 0;
    double gridBytes = 0;
    double peakBytes = 0;
    /// An upper bound of the node's leaves where one is known (a sphere set, and the CSG nodes
    /// over such sets): leavesFor(area) assumes a thin band, which many overlapping spheres fill
    /// solid. Infinite when unknown.
    double leafCap = std::numeric_limits<double>::infinity();
};

double leavesFor(double area, double vs, double hw)
{
    return area / (64 * vs * vs) * (2 * hw + kLeafSlack) / 8.0;
}

/// Number of aligned cubes of `dim` voxels that the box `b` (world units, grown by the band)
/// overlaps: every one of them holding part of the band is a node. Infinite boxes count as many.
double nodesOverlapping(const Bounds& b, double vs, double dim)
{
    if (b.isEmpty()) return 0;
    if (!b.isFinite()) return std::numeric_limits<double>::infinity();
    double n = 1;
    for (int a = 0; a < 3; ++a) n *= std::floor(b.max[a] / vs / dim) - std::floor(b.min[a] / vs / dim) + 1;
    return n;
}

double bytesFor(double area, double vs, double hw, const Bounds& where,
                double leafCap = std::numeric_limits<double>::infinity())
{
    const double leaves = std::min(leavesFor(area, vs, hw), leafCap);
    const Bounds grown = where.expanded(hw * vs);
    // Internal nodes: those the surface needs by its area, but at least one for every node-sized
    // cube the shape's box straddles (a small shape around the origin touches eight of each), and
    // never more than the box holds or than there are leaves.
    const double int1 = std::min({std::max(area / std::pow(128 * vs, 2) * kInt1PerArea, 1.0)
                                      + std::min(nodesOverlapping(grown, vs, 128), 8.0),
                                  nodesOverlapping(grown, vs, 128), std::max(leaves, 1.0)});
    const double int2 = std::min({std::max(area / std::pow(4096 * vs, 2) * kInt1PerArea, 1.0)
                                      + std::min(nodesOverlapping(grown, vs, 4096), 8.0),
                                  nodesOverlapping(grown, vs, 4096), int1});
    return leaves * kLeafBytes + int1 * kInt1Bytes + int2 * kInt2Bytes;
}

/// Leaves (8³ voxels) a sphere set's band can reach, counted on a bitmap of cells over `where`
/// (the set's bounds ∩ the domain, grown by the band): every cell that some sphere's box grown by
/// the band overlaps. The cells are leaves, or blocks of 2ᵏ leaves a side when the box would
/// need more than 2²⁶ of them (each then counts as its 8ᵏ leaves): an upper bound of the leaves
/// of the union that does not count a voxel twice where spheres overlap. Linear in the spheres.
double sphereSetLeaves(const SphereSet& set, const Affine& toWorld, const Bounds& where, double vs, double hw)
{
    if (where.isEmpty() || !where.isFinite()) return std::numeric_limits<double>::infinity();
    double cell = 8 * vs, perCell = 1;
    std::int64_t lo[3], n[3];
    for (;;) {
        double cells = 1;
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::int64_t(std::floor(where.min[a] / cell));
            n[a] = std::int64_t(std::floor(where.max[a] / cell)) - lo[a] + 1;
            cells *= double(n[a]);
        }
        if (cells <= double(1 << 26)) break;
        cell *= 2;
        perCell *= 8;
    }
    std::vector<std::uint64_t> bits(std::size_t((n[0] * n[1] * n[2] + 63) / 64), 0);
    const double grow = hw * vs;
    for (const Sphere& sp : *set.spheres) {
        const Bounds b = toWorld.apply(sp.bounds()).expanded(grow).intersected(where);
        if (b.isEmpty()) continue;
        std::int64_t c0[3], c1[3];
        for (int a = 0; a < 3; ++a) {
            c0[a] = std::clamp<std::int64_t>(std::int64_t(std::floor(b.min[a] / cell)) - lo[a], 0, n[a] - 1);
            c1[a] = std::clamp<std::int64_t>(std::int64_t(std::floor(b.max[a] / cell)) - lo[a], 0, n[a] - 1);
        }
        for (std::int64_t x = c0[0]; x <= c1[0]; ++x)
            for (std::int64_t y = c0[1]; y <= c1[1]; ++y)
                for (std::int64_t z = c0[2]; z <= c1[2]; ++z) {
                    const std::uint64_t i = std::uint64_t((x * n[1] + y) * n[2] + z);
                    bits[i >> 6] |= std::uint64_t(1) << (i & 63);
                }
    }
    double count = 0;
    for (std::uint64_t w : bits) count += double(__builtin_popcountll(w));
    return count * perCell;
}

NodeEstimate estimateNode(const Shape& s, const RasterSettings& st)
{
    NodeEstimate out;
    const double vs = st.voxelSize, hw = st.halfWidth;
    if (s.isLeaf()) {
        const PlacedPrimitive& p = s.leaf();
        out.area = estimatedArea(p, st.domain.expanded(hw * vs));
        const Bounds where = p.bounds().intersected(st.domain);
        if (const auto* set = std::get_if<SphereSet>(&p.primitive); set && where.isFinite()) {
            // Overlapping spheres: the band holds no more voxels than the leaves it reaches
            // (each counted once), nor than the box of the set.
            out.leafCap = sphereSetLeaves(*set, p.toWorld, where.expanded(hw * vs), vs, hw);
            out.area = std::min({out.area, boxVolume(where.expanded(hw * vs)) / (2 * hw * vs),
                                 out.leafCap * double(LeafT::SIZE) * vs * vs / (2 * hw)});
        }
        out.gridBytes = bytesFor(out.area, vs, hw, where, out.leafCap);
        out.peakBytes = out.gridBytes;
        if (!p.exact()) {
            // Redistancing a non-exact leaf: the rasterized bound (a band wider by the thickness
            // factor), a Vec3f tree of foot points over the same topology (three floats a voxel)
            // and a copy of the grid.
            const double wide = bytesFor(out.area, vs, hw * mapFactors(p.toWorld).thickness, where);
            out.peakBytes = 5 * wide;
        }
        return out;
    }
    if (s.isLevelSetOp()) {
        // The child is built with a band widened by the operation's reach; the operation holds
        // that grid, a copy, a Vec3f tree of foot points over it and the result at once.
        RasterSettings child = st;
        child.halfWidth = detail::levelSetOpChildHalfWidth(s, st);
        const NodeEstimate e = estimateNode(s.children.front(), child);
        const LevelSetOp& op = s.levelSetOp();
        out.area = e.area;
        const Bounds cb = s.children.front().bounds();
        if (op.kind == LevelSetOp::Kind::Offset && cb.isFinite() && !cb.isEmpty()) {
            // A solid of mean extent L offset by d has about ((L + 2d)/L)² times the area.
            const glm::dvec3 ext = cb.extent();
            const double L = (ext.x + ext.y + ext.z) / 3;
            out.area *= std::pow(std::max(L + 2 * op.amount, 0.0) / std::max(L, 1e-300), 2);
        } else if (op.kind == LevelSetOp::Kind::Shell) {
            out.area *= 2; // the two sides of the wall
        }
        out.gridBytes = bytesFor(out.area, vs, hw, s.bounds().intersected(st.domain));
        out.peakBytes = std::max(e.peakBytes, 5 * e.gridBytes) + out.gridBytes;
        return out;
    }
    if (s.isWarp()) {
        // The child's area (warps here stretch it by at most their Lipschitz bound), rasterized
        // with a band wider by that bound and redistanced (the grid, foot points and a copy).
        RasterSettings child = st;
        child.domain = Bounds::infinite();
        const Warp& w = s.warp();
        const NodeEstimate e = estimateNode(s.children.front(), child);
        const double scale = w.toWorld.sigmaMax();
        out.area = e.area * scale * scale * (w.kind == Warp::Kind::Elongate ? 1.5 : w.lipschitz());
        const Bounds where = s.bounds().intersected(st.domain);
        out.gridBytes = bytesFor(out.area, vs, hw, where);
        out.peakBytes = std::max(e.peakBytes, w.needsRedistance() ? 5 * bytesFor(out.area, vs, hw * w.lipschitz(), where)
                                                                  : out.gridBytes);
        return out;
    }
    RasterSettings child = st;
    if (s.blend > 0) child.halfWidth = hw + std::ceil(smoothBlendMargin(s.blend) / vs) + 1;
    const Bounds roi = s.bounds().expanded((child.halfWidth + 2) * vs);
    child.domain = st.domain.intersected(roi);
    double sumBytes = 0, maxExtra = 0;
    out.leafCap = 0;
    for (const Shape& c : s.children) {
        const NodeEstimate e = estimateNode(c, child);
        out.area += e.area;
        out.leafCap += e.leafCap; // a sharp or smooth CSG result has no more leaves than its children
        sumBytes += e.gridBytes;
        maxExtra = std::max(maxExtra, e.peakBytes - e.gridBytes);
    }
    if (s.blend > 0) out.leafCap = std::numeric_limits<double>::infinity(); // a blend widens the band
    out.gridBytes = bytesFor(out.area, vs, hw, s.bounds().intersected(st.domain), out.leafCap);
    // Every child's grid may be alive at once (the parallel reduction, or the running
    // accumulator of a smooth chain), plus the largest transient of one child.
    out.peakBytes = sumBytes + maxExtra;
    if (s.blend > 0) out.peakBytes = std::max(out.peakBytes, 5 * sumBytes);
    out.peakBytes = std::max(out.peakBytes, out.gridBytes);
    return out;
}

void checkSettings(const RasterSettings& s)
{
    if (!(s.voxelSize > 0) || !std::isfinite(s.voxelSize))
        throw InputError("voxel size must be a finite number > 0");
    if (!(s.halfWidth >= 1) || !std::isfinite(s.halfWidth))
        throw InputError("half width must be a finite number >= 1 (voxels)");
}

} // namespace

double estimatedArea(const PlacedPrimitive& p, const Bounds& clip)
{
    const Bounds world = p.bounds();
    const Bounds kept = world.intersected(clip);
    if (kept.isEmpty()) return 0;
    if (const auto* h = std::get_if<HalfSpace>(&p.primitive)) return planeAreaInBox(h->normal, kept);
    if (const auto* q = std::get_if<Quadric>(&p.primitive)) {
        if (q->bounded()) {
            const glm::dvec3 e = 0.5 * world.extent();
            const double fraction = boxVolume(kept) / std::max(boxVolume(world), 1e-300);
            return ellipsoidArea(e.x, e.y, e.z) * std::min(1.0, fraction);
        }
        const glm::dmat4& m = q->matrix();
        bool linear = true;
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 3; ++r) linear = linear && m[c][r] == 0.0;
        if (linear) return planeAreaInBox(glm::dvec3(m[3][0], m[3][1], m[3][2]), kept);
        if (!kept.isFinite()) return std::numeric_limits<double>::infinity();
        return halfBoxSurface(kept);
    }
    double area = std::visit(LocalArea{}, p.primitive);
    if (p.exact()) {
        const double s = p.toWorld.scale();
        area *= s * s;
    } else {
        area *= mapFactors(p.toWorld).area;
    }
    const double fraction = boxVolume(kept) / std::max(boxVolume(world), 1e-300);
    return area * std::min(1.0, fraction);
}

BuildEstimate estimateBuild(const Shape& shape, const RasterSettings& settings)
{
    checkSettings(settings);
    const NodeEstimate n = estimateNode(shape, settings);
    BuildEstimate e;
    const double vs = settings.voxelSize, hw = settings.halfWidth;
    e.activeVoxels = n.area * 2 * hw / (vs * vs);
    e.leaves = std::min(leavesFor(n.area, vs, hw), n.leafCap);
    e.gridBytes = n.gridBytes;
    e.peakBytes = kProcessBaselineBytes + kRssPerGridByte * n.peakBytes;
    return e;
}

BuildEstimate estimateScene(const Scene& scene, double vsOverride, double hwOverride)
{
    RasterSettings s;
    s.voxelSize = vsOverride > 0 ? vsOverride : scene.voxelSize;
    s.halfWidth = hwOverride > 0 ? hwOverride : scene.halfWidth;
    if (scene.domain) s.domain = *scene.domain;
    return estimateBuild(scene.shape, s);
}

std::vector<PointSetSummary> pointSetSummaries(const Shape& shape)
{
    std::vector<PointSetSummary> out;
    if (shape.isLeaf()) {
        if (const auto* set = std::get_if<SphereSet>(&shape.leaf().primitive))
            out.push_back({set->source, set->size(), shape.leaf().bounds()});
        return out;
    }
    for (const Shape& c : shape.children) {
        auto more = pointSetSummaries(c);
        out.insert(out.end(), more.begin(), more.end());
    }
    return out;
}

std::uint64_t availableMemoryBytes()
{
    std::ifstream in("/proc/meminfo");
    std::string key;
    std::uint64_t kb = 0;
    std::string unit;
    while (in >> key >> kb >> unit) {
        if (key == "MemAvailable:") return kb * 1024;
    }
    return 0;
}

std::uint64_t parseMemorySize(const std::string& text)
{
    const auto bad = [&]() {
        return InputError("invalid memory size \"" + text + "\"; expected a number with an optional unit "
                          "K, M, G or T (binary multiples), e.g. 500M or 8G");
    };
    std::size_t i = 0;
    while (i < text.size() && (std::isdigit(static_cast<unsigned char>(text[i])) || text[i] == '.')) ++i;
    if (i == 0) throw bad();
    double value = 0;
    try {
        std::size_t used = 0;
        value = std::stod(text.substr(0, i), &used);
        if (used != i) throw bad();
    } catch (const std::logic_error&) {
        throw bad();
    }
    std::string unit = text.substr(i);
    for (char& c : unit) c = char(std::toupper(static_cast<unsigned char>(c)));
    double mult = 1;
    if (unit.empty() || unit == "B") mult = 1;
    else if (unit == "K" || unit == "KB" || unit == "KIB") mult = 1024.0;
    else if (unit == "M" || unit == "MB" || unit == "MIB") mult = 1024.0 * 1024;
    else if (unit == "G" || unit == "GB" || unit == "GIB") mult = 1024.0 * 1024 * 1024;
    else if (unit == "T" || unit == "TB" || unit == "TIB") mult = 1024.0 * 1024 * 1024 * 1024;
    else throw bad();
    const double bytes = value * mult;
    if (!std::isfinite(bytes) || bytes < 1 || bytes > 1.8e19) throw bad();
    return std::uint64_t(bytes);
}

} // namespace lskit

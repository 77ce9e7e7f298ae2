// SPDX-License-Identifier: Apache-2.0
#include "lskit/level_set_ops.h"
#include "lskit/edit_distance.h"

#include "lskit/rasterize.h"
#include "lskit/redistance.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/LevelSetFilter.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <vector>

namespace lskit {

namespace {

using TreeT = openvdb::FloatTree;
using VecTreeT = openvdb::Vec3fTree;
using openvdb::Coord;

std::string show(double v)
{
    std::ostringstream s;
    s.precision(12);
    s << v;
    return s.str();
}

/// The C¹ tricubic Catmull-Rom interpolant of a grid's values (inactive values are the clamped
/// ±background), with its analytic gradient; world coordinates, one accessor per instance (so one
/// per thread).
class Interpolant {
public:
    Interpolant(const TreeT& tree, double voxelSize) : mAcc(tree), mVs(voxelSize), mInv(1.0 / voxelSize) {}

    double value(const glm::dvec3& world, glm::dvec3& grad)
    {
        int i0[3];
        double w[3][4], dw[3][4];
        for (int a = 0; a < 3; ++a) {
            const double u = world[a] * mInv, f = std::floor(u), t = u - f, t2 = t * t, t3 = t2 * t;
            i0[a] = int(f) - 1;
            w[a][0] = 0.5 * (-t3 + 2 * t2 - t);
            w[a][1] = 0.5 * (3 * t3 - 5 * t2 + 2);
            w[a][2] = 0.5 * (-3 * t3 + 4 * t2 + t);
            w[a][3] = 0.5 * (t3 - t2);
            dw[a][0] = 0.5 * (-3 * t2 + 4 * t - 1);
            dw[a][1] = 0.5 * (9 * t2 - 10 * t);
            dw[a][2] = 0.5 * (-9 * t2 + 8 * t + 1);
            dw[a][3] = 0.5 * (3 * t2 - 2 * t);
        }
        // The 4×4×4 taps lie in at most 2×2×2 leaves: look each up once (s[a] taps along axis a
        // are in the first leaf), then read the buffers directly; a missing leaf is a tile or the
        // background, read through the accessor.
        int s[3];
        for (int a = 0; a < 3; ++a) s[a] = 8 - (i0[a] & 7);
        const float* leafData[2][2][2] = {};
        for (int a = 0; a < (s[0] < 4 ? 2 : 1); ++a)
            for (int b = 0; b < (s[1] < 4 ? 2 : 1); ++b)
                for (int c = 0; c < (s[2] < 4 ? 2 : 1); ++c) {
                    const Coord o(i0[0] + a * s[0], i0[1] + b * s[1], i0[2] + c * s[2]);
                    if (const TreeT::LeafNodeType* leaf = mAcc.probeConstLeaf(o)) leafData[a][b][c] = leaf->buffer().data();
                }
        double v = 0, gx = 0, gy = 0, gz = 0;
        for (int i = 0; i < 4; ++i) {
            const int x = i0[0] + i, lx = (x & 7) << 6, a = i >= s[0];
            double vi = 0, gyi = 0, gzi = 0;
            for (int j = 0; j < 4; ++j) {
                const int y = i0[1] + j, lxy = lx | ((y & 7) << 3), b = j >= s[1];
                double row[4];
                for (int k = 0; k < 4; ++k) {
                    const int z = i0[2] + k;
                    const float* d = leafData[a][b][k >= s[2]];
                    row[k] = d ? d[lxy | (z & 7)] : mAcc.getValue(Coord(x, y, z));
                }
                double vj = 0, gzj = 0;
                for (int k = 0; k < 4; ++k) {
                    vj += w[2][k] * row[k];
                    gzj += dw[2][k] * row[k];
                }
                vi += w[1][j] * vj;
                gyi += dw[1][j] * vj;
                gzi += w[1][j] * gzj;
            }
            v += w[0][i] * vi;
            gx += dw[0][i] * vi;
            gy += w[0][i] * gyi;
            gz += w[0][i] * gzi;
        }
        grad = glm::dvec3(gx, gy, gz) * mInv;
        return v;
    }
    double voxelSize() const { return mVs; }

private:
    openvdb::tree::ValueAccessor<const TreeT> mAcc;
    double mVs, mInv;
};

/// The closest point to `p` of the level set {φ̃ = c}, starting from `seed`: Newton steps onto the
/// level alternated with tangential steps toward p (as redistance.h's footPoint, with the
/// interpolant's analytic gradient). False when it does not converge or wanders off.
bool projectToLevel(Interpolant& f, const glm::dvec3& p, double c, const glm::dvec3& seed, glm::dvec3& x)
{
    // One interpolant evaluation per step: the Newton correction onto the level and the
    // tangential step toward p together. Done when x is on the level to 1e-6 voxel and p − x is
    // normal to it to 1e-4 voxel, or so nearly that the distance is off by less than 1e-5 voxel
    // (a tangential error t changes the distance by about t²/(2·distance)).
    const double vs = f.voxelSize(), tol = 1e-6 * vs, ttol = 1e-4 * vs;
    x = seed;
    const double reach2 = glm::dot(p - seed, p - seed) + 16 * vs * vs;
    glm::dvec3 g;
    for (int it = 0; it < 60; ++it) {
        const double v = f.value(x, g) - c;
        const double g2 = glm::dot(g, g);
        if (!(g2 > 1e-4)) return false;
        const glm::dvec3 n = g / std::sqrt(g2), r = p - x;
        const glm::dvec3 t = r - glm::dot(r, n) * n;
        const bool onLevel = std::abs(v) < tol;
        // Done when the tangential error t is below ttol, or when the distance error it makes,
        // about t²/(2|p − x|), is below 1e-5 voxel (far from the surface a looser t suffices).
        const double t2 = glm::dot(t, t);
        if (onLevel && (t2 < ttol * ttol || t2 < 2e-5 * vs * std::sqrt(glm::dot(r, r)))) return true;
        x -= (v / g2) * g;
        // Tangential steps only once near the level (far from it the normal is not yet right).
        if (std::abs(v) < 0.5 * vs) x += t;
        if (glm::dot(x - seed, x - seed) > 4 * reach2) return false;
    }
    return false;
}

glm::dvec3 worldOf(const openvdb::math::Transform& xf, const Coord& c)
{
    const openvdb::Vec3d w = xf.indexToWorld(c);
    return glm::dvec3(w.x(), w.y(), w.z());
}

void checkLevelSetGrid(const openvdb::FloatGrid& grid)
{
    if (!grid.hasUniformVoxels()) throw InputError("the level set must have uniform (cubic) voxels");
    if (!(grid.background() > 0)) throw InputError("the level set's background must be > 0");
}

void checkHalfWidth(double hw)
{
    if (!(hw >= 1) || !std::isfinite(hw)) throw InputError("half width must be a finite number >= 1 (voxels)");
}

/// Polls the interrupter from many threads.
struct Poller {
    const std::function<bool()>& fn;
    std::atomic<bool> stop{false};
    bool operator()()
    {
        if (stop.load(std::memory_order_relaxed)) return true;
        if (fn && fn()) stop = true;
        return stop.load(std::memory_order_relaxed);
    }
    void check()
    {
        if (stop) throw Interrupted();
    }
};

/// True when the lower bound |c − v| of the distance from p (exact input distance v) to the level
/// set {D = c} of the input's exact distance D is attained: the point x = p + (c − v)·∇D(p), on
/// the ray through p's foot point on the input surface (the zero set of `field`), has D(x) = c to
/// 1e-4 voxel. Then x is on the level set at distance |c − v|, which no point of it can beat.
bool lowerBoundAttained(const Field& field, const glm::dvec3& p, double v, double c, double vs)
{
    glm::dvec3 y;
    if (!footPoint(field, p, vs, y)) return false;
    const double dp = glm::length(p - y);
    // p's own foot must give the input's value (else it is not the nearest one) and a direction.
    if (!(dp > 1e-3 * vs) || std::abs(dp - std::abs(v)) > 1e-3 * vs) return false;
    const glm::dvec3 n = (v < 0 ? -1.0 : 1.0) * (p - y) / dp; // ∇D(p), outward
    const glm::dvec3 x = p + (c - v) * n;
    glm::dvec3 yx;
    if (!footPoint(field, x, vs, yx)) return false;
    const double fx = field(x);
    const double dx = (fx < 0 ? -1.0 : 1.0) * glm::length(x - yx);
    return std::abs(dx - c) < 1e-4 * vs;
}

/// lowerBoundAttained() on the grid itself, for an exact input without an analytic field: the
/// direction of ∇D at p from the interpolant, x = p + (c − v)·∇D/|∇D|, attained when φ̃(x) = c to
/// 1e-3 voxel (then the distance to {φ̃ = c} is |c − v| within that: the lower bound is met). Two
/// interpolant evaluations instead of a projection; false (project) near creases, where φ̃ falls
/// below c along the ray.
bool lowerBoundAttainedOnGrid(Interpolant& f, const glm::dvec3& p, double v, double c, double vs)
{
    glm::dvec3 g;
    f.value(p, g);
    const double gl = glm::length(g);
    if (!(gl > 0.5)) return false;
    const glm::dvec3 x = p + ((c - v) / gl) * g;
    return std::abs(f.value(x, g) - c) < 1e-3 * vs;
}

/// The distance of every active voxel of `grid` (band covering the levels) to the boundary of
/// {φ̃ ≤ c} (shell = false, c = level) or of the wall {|φ̃| ≤ c} (shell = true, c = t/2 > 0).
/// With `only`, just the voxels active in it are projected; the others take φ − c as it is
/// (the smoothing filters: only where the filtered field is not yet a distance, badGradient()).
openvdb::FloatGrid::Ptr distanceToLevels(const openvdb::FloatGrid& grid, double level, bool shell,
                                         const LevelSetOpSettings& settings, const openvdb::MaskTree* only = nullptr)
{
    checkHalfWidth(settings.halfWidth);
    const double vs = grid.voxelSize()[0];
    const float bg = bandBackground(vs, settings.halfWidth);
    const openvdb::math::Transform& xf = grid.transform();
    openvdb::FloatGrid::Ptr out = grid.deepCopy();
    Poller poll{settings.interrupted};
    const bool exactInput = settings.exactInput;
    // The feet of the projected voxels, per leaf (most voxels are not projected: a sparse list,
    // gathered into a tree afterwards, costs far less than a foot tree over the whole band).
    openvdb::tree::LeafManager<TreeT> leaves(out->tree());
    std::vector<std::vector<std::pair<openvdb::Index, openvdb::Vec3f>>> leafFeet(leaves.leafCount());
    {
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t n) {
            if (poll()) return;
            Interpolant f(grid.tree(), vs);
            float* data = leaf.buffer().data();
            const openvdb::MaskTree::LeafNodeType* onlyLeaf = only ? only->probeConstLeaf(leaf.origin()) : nullptr;
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const double v = data[it.pos()];
                const double c = shell ? std::copysign(level, v) : level;
                const double s = shell ? (c < 0 ? -1.0 : 1.0) : 1.0;
                const double e = (v - c) * s; // the distance where it is exact, a lower bound elsewhere
                if (std::abs(e) >= bg) {
                    data[it.pos()] = e < 0 ? -bg : bg;
                    continue;
                }
                if (only && !(onlyLeaf && onlyLeaf->isValueOn(it.pos()))) {
                    data[it.pos()] = float(e);
                    continue;
                }
                if (exactInput && (v - c) * c > 0) {
                    data[it.pos()] = float(e);
                    continue;
                }
                const glm::dvec3 p = worldOf(xf, it.getCoord());
                if (exactInput && settings.inputField && lowerBoundAttained(settings.inputField, p, v, c, vs)) {
                    data[it.pos()] = float(e);
                    continue;
                }
                if (exactInput && !settings.inputField && lowerBoundAttainedOnGrid(f, p, v, c, vs)) {
                    data[it.pos()] = float(e);
                    continue;
                }
                glm::dvec3 x;
                if (projectToLevel(f, p, c, p, x)) {
                    data[it.pos()] = float(std::copysign(glm::length(p - x), e));
                    const glm::dvec3 off = x - p;
                    leafFeet[n].emplace_back(it.pos(), openvdb::Vec3f(float(off.x), float(off.y), float(off.z)));
                } else {
                    data[it.pos()] = float(e);
                }
            }
        });
    }
    poll.check();
    VecTreeT feet(openvdb::Vec3f(0.f));
    {
        openvdb::tree::ValueAccessor<VecTreeT> facc(feet);
        for (std::size_t n = 0; n < leafFeet.size(); ++n) {
            const Coord o = leaves.leaf(n).origin();
            for (const auto& [pos, off] : leafFeet[n]) facc.setValueOn(o + TreeT::LeafNodeType::offsetToLocalCoord(pos), off);
        }
    }
    leafFeet.clear();
    // Near edges and creases the projection can find a foot that is only locally nearest; any
    // neighbour's foot is also on the boundary, so the distance is at most |p − x_q|. (Only the
    // projected voxels: reads the feet, writes each voxel's own value.)
    if (!feet.empty()) {
        openvdb::tree::LeafManager<VecTreeT> footLeaves(feet);
        footLeaves.foreach([&](VecTreeT::LeafNodeType& own, size_t) {
            if (poll()) return;
            openvdb::tree::ValueAccessor<const VecTreeT> facc(feet);
            TreeT::LeafNodeType* leaf = out->tree().probeLeaf(own.origin());
            if (!leaf) return;
            float* data = leaf->buffer().data();
            for (auto it = own.cbeginValueOn(); it; ++it) {
                const float v = data[it.pos()];
                const Coord c = it.getCoord();
                double best = std::abs(double(v));
                for (int dx = -1; dx <= 1; ++dx)
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dz = -1; dz <= 1; ++dz) {
                            if (!(dx | dy | dz)) continue;
                            openvdb::Vec3f off;
                            if (!facc.probeValue(c.offsetBy(dx, dy, dz), off)) continue;
                            const glm::dvec3 r(dx * vs + off.x(), dy * vs + off.y(), dz * vs + off.z());
                            best = std::min(best, glm::length(r));
                        }
                data[it.pos()] = float(std::copysign(best, double(v)));
            }
        });
    }
    poll.check();
    if (shell) {
        // Deeper inside than the input's band is the cavity of the wall: outside.
        for (auto it = out->tree().beginValueOff(); it; ++it)
            if (*it < 0) it.setValue(bg);
    }
    trimToBand(*out, bg);
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    return out;
}

/// The input extended to cover the levels [lo, hi] widened by the result's band plus the
/// interpolant's reach (3 voxels) on the sides where voxels are projected; `exactAbove`
/// (`exactBelow`): beyond hi (below lo) values are taken as they are, the result's band suffices.
openvdb::FloatGrid::Ptr covered(const openvdb::FloatGrid& grid, double lo, double hi, const LevelSetOpSettings& s,
                                bool exactBelow = false, bool exactAbove = false)
{
    const double vs = grid.voxelSize()[0], w = s.halfWidth * vs, reach = 3.5 * vs;
    const bool exact = s.exactInput;
    return extendBand(grid, lo - w - (exact && exactBelow ? vs : reach), hi + w + (exact && exactAbove ? vs : reach),
                      s.interrupted);
}

} // namespace

bool hasInside(const openvdb::FloatGrid& g)
{
    for (auto it = g.cbeginValueOn(); it; ++it)
        if (*it < 0) return true;
    for (auto it = g.tree().cbeginValueOff(); it; ++it)
        if (it.isTileValue() && *it < 0) return true;
    return false;
}

namespace {

void requireSurface(const openvdb::FloatGrid& g, const std::string& what)
{
    if (g.activeVoxelCount() == 0 || !hasInside(g)) throw EmptyResult(what);
}

} // namespace

const char* smoothFilterName(SmoothFilter f)
{
    switch (f) {
    case SmoothFilter::Mean: return "mean";
    case SmoothFilter::Gaussian: return "gaussian";
    case SmoothFilter::Median: return "median";
    case SmoothFilter::MeanCurvature: return "mean_curvature";
    case SmoothFilter::Laplacian: return "laplacian";
    }
    return "?";
}

const std::vector<std::string>& smoothFilterNames()
{
    static const std::vector<std::string> names = {"mean", "gaussian", "median", "mean_curvature", "laplacian"};
    return names;
}

SmoothFilter parseSmoothFilter(const std::string& name)
{
    const auto& names = smoothFilterNames();
    for (std::size_t i = 0; i < names.size(); ++i)
        if (names[i] == name) return SmoothFilter(i);
    std::string best, list;
    std::size_t bestD = 3;
    for (const auto& n : names) {
        const std::size_t d = editDistance(name, n);
        if (d < bestD) { bestD = d; best = n; }
        list += (list.empty() ? "\"" : ", \"") + n + "\"";
    }
    throw InputError("unknown filter \"" + name + "\"" + (best.empty() ? "" : " (did you mean \"" + best + "\"?)")
                     + "; known filters: " + list);
}

double LevelSetOp::reach(double voxelSize) const
{
    switch (kind) {
    case Kind::Offset: return std::abs(amount);
    case Kind::Shell: return 0.5 * amount;
    case Kind::Open:
    case Kind::Close: return 2 * amount;
    case Kind::Smooth: return double(iterations) * double(width) * voxelSize;
    }
    return 0;
}

std::string LevelSetOp::describe() const
{
    switch (kind) {
    case Kind::Offset: return "offset " + show(amount);
    case Kind::Shell: return "shell " + show(amount);
    case Kind::Open: return "open " + show(amount);
    case Kind::Close: return "close " + show(amount);
    case Kind::Smooth:
        return std::string("smooth ") + smoothFilterName(filter) + ":" + std::to_string(iterations) + ":" +
               std::to_string(width);
    }
    return "?";
}

void LevelSetOp::validate() const
{
    if (!std::isfinite(amount)) throw InputError("must be a finite number, got " + show(amount));
    if (kind == Kind::Shell && !(amount > 0)) throw InputError("thickness must be > 0, got " + show(amount));
    if ((kind == Kind::Open || kind == Kind::Close) && amount < 0)
        throw InputError("radius must be >= 0, got " + show(amount));
    if (kind == Kind::Smooth) {
        if (iterations < 1) throw InputError("iterations must be >= 1, got " + std::to_string(iterations));
        if (width < 1) throw InputError("width must be >= 1 (voxels), got " + std::to_string(width));
    }
}

openvdb::FloatGrid::Ptr extendBand(const openvdb::FloatGrid& grid, double lo, double hi,
                                   const std::function<bool()>& interrupted)
{
    checkLevelSetGrid(grid);
    const double vs = grid.voxelSize()[0];
    const float bgIn = grid.background();
    // Half a voxel of slack: the callers ask for three voxels more than the interpolant needs.
    if (lo > -double(bgIn) - 0.5 * vs && hi < double(bgIn) + 0.5 * vs) return grid.deepCopy();
    const float bgNew = std::max(bgIn, float(std::max(std::abs(lo), std::abs(hi)) + vs));
    const openvdb::math::Transform& xf = grid.transform();
    Poller poll{interrupted};

    // Seed foot points of the known voxels well inside the band: one Newton step onto φ̃ = 0.
    VecTreeT feet(grid.tree(), openvdb::Vec3f(0.f), openvdb::TopologyCopy());
    {
        openvdb::tree::LeafManager<VecTreeT> leaves(feet);
        leaves.foreach([&](VecTreeT::LeafNodeType& leaf, size_t) {
            if (poll()) return;
            Interpolant f(grid.tree(), vs);
            openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const double v = acc.getValue(it.getCoord());
                if (!(std::abs(v) < double(bgIn) - 1.5 * vs)) {
                    it.setValueOff();
                    continue;
                }
                const glm::dvec3 p = worldOf(xf, it.getCoord());
                glm::dvec3 g;
                const double fv = f.value(p, g);
                const double g2 = glm::dot(g, g);
                const glm::dvec3 off = g2 > 1e-4 ? -(fv / g2) * g : glm::dvec3(0.0);
                it.setValue(openvdb::Vec3f(float(off.x), float(off.y), float(off.z)));
            }
        });
    }
    poll.check();
    if (feet.activeVoxelCount() == 0) throw EmptyResult("the level set has no surface to extend the band from");

    // Carry the feet outward one layer at a time: each new voxel takes the nearest of its 26
    // neighbours' feet. Only the frontier (the voxels accepted in the last layer) is dilated and
    // visited per layer, so the cost is the number of voxels reached, not layers × the whole band.
    // The layers are ordered by distance, not by neighbour steps: layer k accepts only voxels
    // whose estimate is within seedDepth + (k + 1) voxels, and a voxel reached with a farther
    // estimate waits (is visited again next layer). Without that a 26-neighbour front is a cube:
    // along the diagonals it moves √3 voxels a layer, so where fronts from different parts of
    // the surface meet (inward from a convex surface, outward from a concave one) it reaches the
    // voxels near the axes first, from the wrong side, and they kept a foot far from their
    // nearest (the erosion of a sphere by 10 voxels had holes in its extended band near the axes
    // and an error of 0.15 voxel). Accepted voxels beyond the range wanted (plus two voxels) are
    // dropped.
    const double keepLo = std::min(lo, 0.0) - 2 * vs, keepHi = std::max(hi, 0.0) + 2 * vs;
    const double seedDepth = double(bgIn) - 1.5 * vs;
    const int layers =
        int(std::ceil((std::max(std::abs(lo), std::abs(hi)) + 2 * vs - seedDepth) / vs)) + 2;
    openvdb::MaskTree known(feet, false, openvdb::TopologyCopy());
    auto frontier = std::make_unique<openvdb::MaskTree>(known);
    openvdb::MaskTree everNew(false);
    auto waiting = std::make_unique<openvdb::MaskTree>(false);
    for (int layer = 0; layer < layers; ++layer) {
        const double limit = seedDepth + (layer + 1) * vs;
        auto nextPtr = std::make_unique<openvdb::MaskTree>(*frontier);
        openvdb::MaskTree& next = *nextPtr;
        openvdb::tools::dilateActiveValues(next, 1, openvdb::tools::NN_FACE_EDGE_VERTEX, openvdb::tools::IGNORE_TILES);
        next.topologyUnion(*waiting);
        next.topologyDifference(known);
        openvdb::tools::pruneInactive(next);
        if (next.empty()) break;
        // Allocate the new voxels' leaves first: the parallel pass below writes only into them
        // (each leaf of `next` and `wait` by one task) and reads only voxels already known.
        feet.topologyUnion(next);
        auto waitPtr = std::make_unique<openvdb::MaskTree>(next);
        openvdb::MaskTree& wait = *waitPtr;
        openvdb::tree::LeafManager<openvdb::MaskTree> leaves(next);
        leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, size_t) {
            if (poll()) return;
            openvdb::tree::ValueAccessor<const openvdb::MaskTree> kacc(known);
            openvdb::tree::ValueAccessor<const VecTreeT> facc(feet);
            openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
            VecTreeT::LeafNodeType* fl = feet.probeLeaf(leaf.origin());
            openvdb::MaskTree::LeafNodeType* wl = wait.probeLeaf(leaf.origin());
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const Coord c = it.getCoord();
                double best = std::numeric_limits<double>::infinity();
                openvdb::Vec3f bestOff(0.f);
                for (int dx = -1; dx <= 1; ++dx)
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dz = -1; dz <= 1; ++dz) {
                            const Coord q = c.offsetBy(dx, dy, dz);
                            if (!(dx | dy | dz) || !kacc.isValueOn(q)) continue;
                            const openvdb::Vec3f o = facc.getValue(q);
                            const openvdb::Vec3f r(float(dx * vs) + o.x(), float(dy * vs) + o.y(),
                                                   float(dz * vs) + o.z());
                            const double d = r.length();
                            if (d < best) { best = d; bestOff = r; }
                        }
                if (std::isfinite(best) && best > limit) { // not yet: visited again next layer
                    fl->setValueOff(it.pos());
                    leaf.setValueOff(it.pos());
                    continue;
                }
                wl->setValueOff(it.pos());
                const double sgn = acc.getValue(c) < 0 ? -1.0 : 1.0;
                const double est = sgn * best;
                // A voxel of the input band that was not seeded (near its edge) keeps its value
                // but carries a foot for its neighbours; others only within the range wanted.
                const bool inBand = acc.isValueOn(c);
                if (!std::isfinite(best) || (!inBand && (est < keepLo || est > keepHi))) {
                    fl->setValueOff(it.pos());
                    leaf.setValueOff(it.pos());
                    continue;
                }
                fl->setValueOnly(it.pos(), bestOff);
            }
        });
        poll.check();
        openvdb::tools::pruneInactive(wait);
        waiting = std::move(waitPtr);
        known.topologyUnion(next);
        everNew.topologyUnion(next);
        frontier = std::move(nextPtr);
    }

    // Refine every new voxel's foot on φ̃'s zero set and take its distance.
    TreeT values(feet, bgNew, openvdb::TopologyCopy());
    values.topologyIntersection(everNew);
    {
        openvdb::tree::LeafManager<TreeT> leaves(values);
        leaves.foreach([&](TreeT::LeafNodeType& leaf, size_t) {
            if (poll()) return;
            Interpolant f(grid.tree(), vs);
            openvdb::tree::ValueAccessor<const VecTreeT> facc(feet);
            openvdb::tree::ValueAccessor<const TreeT> acc(grid.tree());
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const Coord c = it.getCoord();
                if (acc.isValueOn(c)) { it.setValueOff(); continue; }
                const glm::dvec3 p = worldOf(xf, c);
                const openvdb::Vec3f o = facc.getValue(c);
                const glm::dvec3 seed = p + glm::dvec3(o.x(), o.y(), o.z());
                const double sgn = acc.getValue(c) < 0 ? -1.0 : 1.0;
                const double est = sgn * double(o.length());
                if (est < lo - vs || est > hi + vs) { it.setValue(float(sgn) * bgNew); it.setValueOff(); continue; }
                glm::dvec3 x;
                const double d = projectToLevel(f, p, 0.0, seed, x) ? glm::length(p - x) : glm::length(p - seed);
                const double v = std::min(sgn * d, double(bgNew) * 0.999999);
                if (std::abs(sgn * d) >= double(bgNew)) { it.setValue(float(sgn) * bgNew); it.setValueOff(); continue; }
                it.setValue(float(v));
            }
        });
    }
    poll.check();
    openvdb::FloatGrid::Ptr out = grid.deepCopy();
    openvdb::tools::changeLevelSetBackground(out->tree(), bgNew);
    {
        openvdb::tree::ValueAccessor<TreeT> oacc(out->tree());
        for (auto it = values.cbeginValueOn(); it; ++it) oacc.setValueOn(it.getCoord(), *it);
    }
    return out;
}

openvdb::FloatGrid::Ptr levelSetAt(const openvdb::FloatGrid& grid, double level, const LevelSetOpSettings& settings)
{
    checkLevelSetGrid(grid);
    return distanceToLevels(grid, level, false, settings);
}

openvdb::FloatGrid::Ptr offsetLevelSet(const openvdb::FloatGrid& grid, double d, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(d)) throw InputError("offset distance must be a finite number, got " + show(d));
    openvdb::FloatGrid::Ptr wide = covered(grid, d, d, s, d < 0, d > 0);
    openvdb::FloatGrid::Ptr out = distanceToLevels(*wide, d, false, s);
    if (out->activeVoxelCount() == 0 || !hasInside(*out))
        throw EmptyResult(d < 0 ? "the erosion by " + show(-d) + " removes the whole shape (nothing is thicker than "
                                      + show(-2 * d) + ")"
                                : "the offset leaves no surface in the grid");
    return out;
}

openvdb::FloatGrid::Ptr shellLevelSet(const openvdb::FloatGrid& grid, double t, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(t) || !(t > 0)) throw InputError("shell thickness must be a finite number > 0, got " + show(t));
    openvdb::FloatGrid::Ptr wide = covered(grid, -0.5 * t, 0.5 * t, s, true, true);
    openvdb::FloatGrid::Ptr out = distanceToLevels(*wide, 0.5 * t, true, s);
    requireSurface(*out, "the shell leaves no surface in the grid");
    return out;
}

namespace {
openvdb::FloatGrid::Ptr twoStage(const openvdb::FloatGrid& grid, double first, const LevelSetOpSettings& s)
{
    const double vs = grid.voxelSize()[0];
    LevelSetOpSettings wide = s;
    wide.halfWidth = s.halfWidth + std::abs(first) / vs + 1.5;
    openvdb::FloatGrid::Ptr a = offsetLevelSet(grid, first, wide);
    LevelSetOpSettings second = s;
    second.exactInput = true;
    second.inputField = nullptr; // the second stage's input is the first stage's grid
    return offsetLevelSet(*a, -first, second);
}
} // namespace

openvdb::FloatGrid::Ptr openLevelSet(const openvdb::FloatGrid& grid, double r, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(r) || r < 0) throw InputError("open radius must be a finite number >= 0, got " + show(r));
    return twoStage(grid, -r, s);
}

openvdb::FloatGrid::Ptr closeLevelSet(const openvdb::FloatGrid& grid, double r, const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    if (!std::isfinite(r) || r < 0) throw InputError("close radius must be a finite number >= 0, got " + show(r));
    return twoStage(grid, r, s);
}

namespace {

using LeafT = TreeT::LeafNodeType;

/// Grows the band of a level set outward by up to `layers` face-neighbour layers with first-order
/// upwind (Godunov) Eikonal values from the voxels already known, and sets its background to `bg`.
/// Exact for a plane (a linear distance); elsewhere off by about the curvature times the square
/// of the distance grown. Only the smoothing filters' input beyond the result's band is grown
/// this way, so that the filters read distances there and not the clamped background. Voxels
/// whose value would reach `bg` stay inactive. Cost: a few neighbour reads per new voxel.
void growBandUpwind(openvdb::FloatGrid& g, int layers, float bg, Poller& poll)
{
    const double h = g.voxelSize()[0];
    openvdb::tools::changeLevelSetBackground(g.tree(), bg);
    // The Godunov update at c from the face neighbours known in `g` and, when `layer` is given,
    // those of the layer being grown (an upwind neighbour can be in the same layer).
    auto update = [h](const Coord& c, openvdb::tree::ValueAccessor<const TreeT>& known,
                      openvdb::tree::ValueAccessor<const TreeT>* layer) {
        double m[3];
        for (int a = 0; a < 3; ++a) {
            m[a] = std::numeric_limits<double>::infinity();
            for (int sgn : {-1, 1}) {
                Coord q = c;
                q[a] += sgn;
                float v;
                if (known.probeValue(q, v) || (layer && layer->probeValue(q, v)))
                    m[a] = std::min(m[a], double(std::abs(v)));
            }
        }
        std::sort(m, m + 3);
        // The largest u with Σ max(u − m_a, 0)² = h².
        double u = m[0] + h;
        if (u > m[1]) {
            const double d = m[0] - m[1];
            u = 0.5 * (m[0] + m[1] + std::sqrt(std::max(0.0, 2 * h * h - d * d)));
            if (u > m[2]) {
                const double sum = m[0] + m[1] + m[2], sq = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
                u = (sum + std::sqrt(std::max(0.0, sum * sum - 3 * (sq - h * h)))) / 3;
            }
        }
        return u;
    };
    auto frontier = std::make_unique<openvdb::MaskTree>(g.tree(), false, openvdb::TopologyCopy());
    for (int layer = 0; layer < layers; ++layer) {
        auto next = std::make_unique<openvdb::MaskTree>(*frontier);
        openvdb::tools::dilateActiveValues(*next, 1, openvdb::tools::NN_FACE, openvdb::tools::IGNORE_TILES);
        next->topologyDifference(g.tree());
        openvdb::tools::pruneInactive(*next);
        if (next->empty()) break;
        TreeT vals(*next, bg, openvdb::TopologyCopy());
        // Pass 0 from the known voxels only; passes 1 and 2 also from the layer's own values of
        // the pass before (a voxel whose upwind neighbour is in the same layer got too large a
        // value from the others alone: 0.1 voxel for a normal of (0.9, 0.3, 0.3)).
        for (int pass = 0; pass < 3; ++pass) {
            std::unique_ptr<TreeT> before = pass > 0 ? std::make_unique<TreeT>(vals) : nullptr;
            openvdb::tree::LeafManager<TreeT> leaves(vals);
            const TreeT& known = g.tree();
            leaves.foreach([&](LeafT& leaf, size_t) {
                if (poll()) return;
                openvdb::tree::ValueAccessor<const TreeT> acc(known);
                std::unique_ptr<openvdb::tree::ValueAccessor<const TreeT>> lacc;
                if (before) lacc = std::make_unique<openvdb::tree::ValueAccessor<const TreeT>>(*before);
                float* data = leaf.buffer().data();
                for (auto it = leaf.beginValueOn(); it; ++it) {
                    const Coord c = it.getCoord();
                    const double u = update(c, acc, lacc.get());
                    if (pass > 0 && !(u < std::abs(double(data[it.pos()])))) continue;
                    data[it.pos()] = float(acc.getValue(c) < 0 ? -u : u);
                }
            });
            poll.check();
        }
        {
            openvdb::tree::LeafManager<TreeT> leaves(vals);
            leaves.foreach([&](LeafT& leaf, size_t) {
                for (auto it = leaf.beginValueOn(); it; ++it)
                    if (!(std::abs(*it) < bg)) leaf.setValueOff(it.pos());
            });
        }
        openvdb::tools::pruneInactive(vals);
        if (vals.empty()) break;
        g.tree().topologyUnion(vals);
        {
            openvdb::tree::LeafManager<TreeT> leaves(vals);
            leaves.foreach([&](LeafT& leaf, size_t) {
                LeafT* dst = g.tree().probeLeaf(leaf.origin());
                for (auto it = leaf.cbeginValueOn(); it; ++it) dst->setValueOnly(it.pos(), *it);
            });
        }
        frontier = std::make_unique<openvdb::MaskTree>(vals, false, openvdb::TopologyCopy());
    }
}

/// The data of the leaf-sized block at `origin`: the leaf's buffer, or null and its one value
/// (a tile or the background) when the tree has no leaf there.
const float* blockAt(openvdb::tree::ValueAccessor<const TreeT>& acc, const Coord& origin, float& constant)
{
    if (const LeafT* l = acc.probeConstLeaf(origin)) return l->buffer().data();
    constant = acc.getValue(origin);
    return nullptr;
}

/// One pass of OpenVDB's box filter along `axis`: every active voxel gets the mean of the 2w + 1
/// values on its line (w voxels to either side, inactive ones with their ±background value);
/// inactive voxels keep theirs. Leaf-parallel on the buffers: each leaf reads its own and its
/// neighbours' along the axis and writes its auxiliary buffer, then the buffers swap.
void boxPass(openvdb::tree::LeafManager<TreeT>& leaves, int axis, int w, Poller& poll)
{
    const int nb = (w + 7) / 8, stride = axis == 0 ? 64 : axis == 1 ? 8 : 1;
    const int s1 = axis == 0 ? 8 : 64, s2 = axis == 2 ? 8 : 1; // strides of the other two axes
    const TreeT& tree = leaves.tree();
    const double inv = 1.0 / double(2 * w + 1);
    leaves.foreach([&](LeafT& leaf, size_t n) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(tree);
        std::vector<const float*> blk(2 * nb + 1);
        std::vector<float> cst(2 * nb + 1, 0.f);
        std::vector<double> line(8 + 2 * w);
        for (int b = -nb; b <= nb; ++b) {
            Coord o = leaf.origin();
            o[axis] += 8 * b;
            blk[b + nb] = b == 0 ? leaf.buffer().data() : blockAt(acc, o, cst[b + nb]);
        }
        const float* src = leaf.buffer().data();
        float* dst = leaves.getBuffer(n, 1).data();
        for (int u = 0; u < 8; ++u)
            for (int v = 0; v < 8; ++v) {
                const int base = u * s1 + v * s2;
                for (int i = -w; i < 8 + w; ++i) {
                    const int b = (i >> 3) + nb; // floor(i / 8): arithmetic shift
                    const float* d = blk[b];
                    line[i + w] = d ? d[base + (i & 7) * stride] : cst[b];
                }
                double sum = 0;
                for (int j = 0; j <= 2 * w; ++j) sum += line[j];
                for (int i = 0; i < 8; ++i) {
                    dst[base + i * stride] = float(sum * inv);
                    if (i < 7) sum += line[i + 2 * w + 1] - line[i];
                }
            }
        for (auto it = leaf.cbeginValueOff(); it; ++it) dst[it.pos()] = src[it.pos()];
    });
    poll.check();
    leaves.swapLeafBuffer(1);
}

/// One pass of OpenVDB's median filter: every active voxel gets the median of the (2w + 1)³
/// values around it; inactive voxels keep theirs. Per leaf, the (8 + 2w)³ values around it are
/// gathered once from the leaf and its neighbours' buffers.
void medianPass(openvdb::tree::LeafManager<TreeT>& leaves, int w, Poller& poll)
{
    const int nb = (w + 7) / 8, nbk = 2 * nb + 1, P = 8 + 2 * w, K = 2 * w + 1, mid = (K * K * K - 1) / 2;
    const TreeT& tree = leaves.tree();
    leaves.foreach([&](LeafT& leaf, size_t n) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(tree);
        std::vector<const float*> blk(nbk * nbk * nbk);
        std::vector<float> cst(nbk * nbk * nbk, 0.f), pad(std::size_t(P) * P * P), win(std::size_t(K) * K * K);
        for (int a = -nb; a <= nb; ++a)
            for (int b = -nb; b <= nb; ++b)
                for (int c = -nb; c <= nb; ++c) {
                    const int k = ((a + nb) * nbk + b + nb) * nbk + c + nb;
                    blk[k] = blockAt(acc, leaf.origin().offsetBy(8 * a, 8 * b, 8 * c), cst[k]);
                }
        for (int i = -w; i < 8 + w; ++i)
            for (int j = -w; j < 8 + w; ++j)
                for (int l = -w; l < 8 + w; ++l) {
                    const int k = (((i >> 3) + nb) * nbk + (j >> 3) + nb) * nbk + (l >> 3) + nb;
                    const float* d = blk[k];
                    pad[(std::size_t(i + w) * P + (j + w)) * P + (l + w)] =
                        d ? d[((i & 7) << 6) | ((j & 7) << 3) | (l & 7)] : cst[k];
                }
        const float* src = leaf.buffer().data();
        float* dst = leaves.getBuffer(n, 1).data();
        for (openvdb::Index p = 0; p < LeafT::SIZE; ++p) dst[p] = src[p];
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const int x = int(it.pos() >> 6), y = int((it.pos() >> 3) & 7), z = int(it.pos() & 7);
            std::size_t m = 0;
            for (int i = 0; i < K; ++i)
                for (int j = 0; j < K; ++j) {
                    const float* row = &pad[(std::size_t(x + i) * P + (y + j)) * P + z];
                    for (int l = 0; l < K; ++l) win[m++] = row[l];
                }
            std::nth_element(win.begin(), win.begin() + mid, win.end());
            dst[it.pos()] = win[mid];
        }
    });
    poll.check();
    leaves.swapLeafBuffer(1);
}

/// The active voxels with |φ| < limit (world units) where the central-difference gradient's length
/// is off 1 by more than `tol`: where the filtered field is not (yet) a signed distance.
std::unique_ptr<openvdb::MaskTree> badGradient(const openvdb::FloatGrid& g, double limit, double tol, Poller& poll)
{
    auto mask = std::make_unique<openvdb::MaskTree>(g.tree(), false, openvdb::TopologyCopy());
    const double inv2h = 0.5 / g.voxelSize()[0];
    openvdb::tree::LeafManager<openvdb::MaskTree> leaves(*mask);
    leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, size_t) {
        if (poll()) return;
        openvdb::tree::ValueAccessor<const TreeT> acc(g.tree());
        const LeafT* gl = acc.probeConstLeaf(leaf.origin());
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const float v = gl ? gl->getValue(it.pos()) : acc.getValue(it.getCoord());
            if (!(std::abs(v) < limit)) {
                leaf.setValueOff(it.pos());
                continue;
            }
            const Coord c = it.getCoord();
            const double gx = acc.getValue(c.offsetBy(1, 0, 0)) - acc.getValue(c.offsetBy(-1, 0, 0));
            const double gy = acc.getValue(c.offsetBy(0, 1, 0)) - acc.getValue(c.offsetBy(0, -1, 0));
            const double gz = acc.getValue(c.offsetBy(0, 0, 1)) - acc.getValue(c.offsetBy(0, 0, -1));
            if (std::abs(std::sqrt(gx * gx + gy * gy + gz * gz) * inv2h - 1) <= tol) leaf.setValueOff(it.pos());
        }
    });
    poll.check();
    openvdb::tools::pruneInactive(*mask);
    return mask;
}

/// OpenVDB's LevelSetFilter (its tracker renormalizes after every pass), then every band voxel
/// projected onto the filtered zero set: mean curvature and Laplacian flow.
openvdb::FloatGrid::Ptr flowLevelSet(const openvdb::FloatGrid& grid, SmoothFilter filter, int iterations,
                                     const LevelSetOpSettings& s)
{
    openvdb::FloatGrid::Ptr g = grid.deepCopy();
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    {
        openvdb::tools::LevelSetFilter<openvdb::FloatGrid> f(*g);
        for (int i = 0; i < iterations; ++i) {
            if (s.interrupted && s.interrupted()) throw Interrupted();
            if (filter == SmoothFilter::MeanCurvature) f.meanCurvature();
            else f.laplacian();
        }
    }
    requireSurface(*g, "the smoothing leaves no surface in the grid");
    LevelSetOpSettings renorm = s;
    renorm.exactInput = false;
    renorm.inputField = nullptr;
    // The band only needs one voxel beyond the result's: every voxel is projected onto the zero
    // set from where it is, and only the first step reads the interpolant that far out; the
    // extension makes the band whole where the filter's band edge falls short of the result's.
    const double w = s.halfWidth * g->voxelSize()[0] + g->voxelSize()[0];
    openvdb::FloatGrid::Ptr wide = extendBand(*g, -w, w, s.interrupted);
    return distanceToLevels(*wide, 0.0, false, renorm);
}

} // namespace

openvdb::FloatGrid::Ptr smoothLevelSet(const openvdb::FloatGrid& grid, SmoothFilter filter, int iterations, int width,
                                       const LevelSetOpSettings& s)
{
    checkLevelSetGrid(grid);
    checkHalfWidth(s.halfWidth);
    if (iterations < 1) throw InputError("iterations must be >= 1, got " + std::to_string(iterations));
    if (width < 1) throw InputError("width must be >= 1 (voxels), got " + std::to_string(width));
    if (filter == SmoothFilter::MeanCurvature || filter == SmoothFilter::Laplacian) {
        openvdb::FloatGrid::Ptr out = flowLevelSet(grid, filter, iterations, s);
        requireSurface(*out, "the smoothing leaves no surface in the grid");
        return out;
    }
    const double vs = grid.voxelSize()[0];
    Poller poll{s.interrupted};
    // Each pass moves the band edge's clamping (the filter reads ±background beyond it) one
    // width inward: filter a band `reach` voxels wider than the result's (plus one for the
    // gradient check's stencil), grown by upwind distances, so that the result's band only ever
    // reads distances.
    const int boxes = filter == SmoothFilter::Gaussian ? 4 : 1; // OpenVDB's Gaussian: 4 box filters
    const double reach = double(iterations) * boxes * width;
    const double hwWork = s.halfWidth + reach + 1, hwIn = double(grid.background()) / vs;
    const float bgWork = bandBackground(vs, hwWork);
    openvdb::FloatGrid::Ptr g = grid.deepCopy();
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    if (hwIn >= hwWork) trimToBand(*g, bgWork);
    // Face-neighbour layers grow the distance by at least 1/√3 voxel each.
    else growBandUpwind(*g, int(std::ceil((hwWork - hwIn) * std::sqrt(3.0))) + 1, bgWork, poll);
    {
        openvdb::tree::LeafManager<TreeT> leaves(g->tree(), 1);
        for (int i = 0; i < iterations; ++i) {
            if (filter == SmoothFilter::Median) medianPass(leaves, width, poll);
            else
                for (int b = 0; b < boxes; ++b)
                    for (int axis = 0; axis < 3; ++axis) boxPass(leaves, axis, width, poll);
        }
    }
    requireSurface(*g, "the smoothing leaves no surface in the grid");
    // Renormalize only where needed: a filtered distance is a distance again up to the
    // curvature's share; voxels whose |∇φ| is off 1 by more than half the 2 % a level set
    // allows are projected onto the filtered zero set (for the r = 0.5 sphere at 1/100: 0 to 700
    // voxels of 0.3–0.8 M in the widened band).
    const double bgOut = bandBackground(vs, s.halfWidth);
    // A projected voxel changes the central differences of its neighbours: the mask is widened by
    // one voxel (26 neighbours), and the check repeated (inside the trimmed band) until it passes.
    std::unique_ptr<openvdb::MaskTree> bad = badGradient(*g, bgOut, 0.01, poll);
    openvdb::FloatGrid::Ptr out = g;
    LevelSetOpSettings renorm = s;
    renorm.exactInput = false;
    renorm.inputField = nullptr;
    for (int round = 0; round < 4 && !bad->empty(); ++round) {
        openvdb::tools::dilateActiveValues(*bad, 1, openvdb::tools::NN_FACE_EDGE_VERTEX, openvdb::tools::IGNORE_TILES);
        out = distanceToLevels(*out, 0.0, false, renorm, bad.get());
        bad = badGradient(*out, bgOut - 1.5 * vs, 0.01, poll);
    }
    if (out == g) trimToBand(*out, float(bgOut));
    requireSurface(*out, "the smoothing leaves no surface in the grid");
    return out;
}

openvdb::FloatGrid::Ptr applyLevelSetOp(const openvdb::FloatGrid& grid, const LevelSetOp& op,
                                        const LevelSetOpSettings& s)
{
    op.validate();
    switch (op.kind) {
    case LevelSetOp::Kind::Offset: return offsetLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Shell: return shellLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Open: return openLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Close: return closeLevelSet(grid, op.amount, s);
    case LevelSetOp::Kind::Smooth: return smoothLevelSet(grid, op.filter, op.iterations, op.width, s);
    }
    return grid.deepCopy();
}

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
#include "level_set_ops_build.h"

#include "rasterize_kernel.h"

#include "lskit/error.h"
#include "lskit/redistance.h"

#include <cmath>
#include <sstream>

namespace lskit::detail {

namespace {

/// Calls k(distanceFunctor) with the world-space exact distance of an exactly placed primitive
/// (one functor type per primitive type, so the rasterizer's inner loop inlines it).
template<class K>
openvdb::FloatGrid::Ptr withDistance(const PlacedPrimitive& p, K&& k)
{
    if (const auto* q = std::get_if<Quadric>(&p.primitive))
        return k([q](const glm::dvec3& x) { return q->signedDistance(x); });
    return std::visit(
        [&](const auto& prim) -> openvdb::FloatGrid::Ptr {
            using P = std::decay_t<decltype(prim)>;
            if constexpr (std::is_same_v<P, Quadric> || std::is_same_v<P, MeshSolid>) {
                return nullptr;
            } else {
                if (p.toWorld.isIdentity()) return k([&prim](const glm::dvec3& x) { return prim.distance(x); });
                const glm::dmat4& inv = p.toWorld.inverse();
                const glm::dmat3 lin(inv);
                const glm::dvec3 shift(inv[3]);
                const double scale = p.toWorld.scale();
                return k([&prim, lin, shift, scale](const glm::dvec3& x) { return scale * prim.distance(lin * x + shift); });
            }
        },
        p.primitive);
}

template<class D>
struct OffsetField {
    D dist;
    double d;
    double operator()(const glm::dvec3& x) const { return dist(x) - d; }
};
template<class D>
struct ShellField {
    D dist;
    double half;
    double operator()(const glm::dvec3& x) const { return std::abs(dist(x)) - half; }
};

/// True when φ − d (offset) or |φ| − t/2 (shell) of this primitive is its exact distance, so no
/// redistancing is needed: dilations of convex primitives; erosions and shells of the primitives
/// that are a constant radius around a point, segment or circle.
bool analyticExact(const PlacedPrimitive& p, const LevelSetOp& op)
{
    const double a = op.kind == LevelSetOp::Kind::Offset ? op.amount : -0.5 * op.amount;
    const bool tube = std::holds_alternative<Sphere>(p.primitive) || std::holds_alternative<Capsule>(p.primitive);
    if (const auto* t = std::get_if<Torus>(&p.primitive)) {
        const double s = p.toWorld.scale();
        if ((t->minorRadius + std::max(a, 0.0) / s) > t->majorRadius) return false;
        return true;
    }
    if (tube) return true;
    if (op.kind == LevelSetOp::Kind::Offset && a > 0)
        return std::holds_alternative<Box>(p.primitive) || std::holds_alternative<Cylinder>(p.primitive) ||
               std::holds_alternative<Cone>(p.primitive) || std::holds_alternative<HalfSpace>(p.primitive);
    return false;
}

/// Grids from these children hold exact distances: leaves (inexact placements are redistanced by
/// compose), operations, smooth blends (redistanced). Sharp CSG holds the min/max field.
bool exactGrid(const Shape& c) { return c.isLeaf() || c.isLevelSetOp() || c.isWarp() || c.blend > 0; }

/// True when the operation only reads the side of a sharp-CSG child where its min/max field is
/// already the exact distance: outside a union (dilations, closings), inside an intersection or
/// difference (erosions, openings). Then the child is not redistanced: the projection onto the
/// new level set only needs that side (and skipping the redistancing saves its cost).
bool exactSideSuffices(const Shape& c, const LevelSetOp& op)
{
    if (c.isLeaf() || c.isLevelSetOp() || c.isWarp() || c.blend > 0) return false;
    const bool grows = (op.kind == LevelSetOp::Kind::Offset && op.amount > 0) || op.kind == LevelSetOp::Kind::Close;
    const bool shrinks = (op.kind == LevelSetOp::Kind::Offset && op.amount < 0) || op.kind == LevelSetOp::Kind::Open;
    return c.op() == CsgOp::Union ? grows : shrinks;
}

/// True when the zero set of `c.evaluate()` is the child's surface, so that foot points on it are
/// the child's: no level-set operation below (their fields only approximate their results) and
/// no mesh (its distance is a grid lookup), no warp (its field is 1-Lipschitz only in the
/// culling's per-ball sense, warp.h).
bool fieldIsSurface(const Shape& c)
{
    if (c.isLevelSetOp() || c.isWarp()) return false;
    if (c.isLeaf()) return !std::holds_alternative<MeshSolid>(c.leaf().primitive);
    for (const Shape& k : c.children)
        if (!fieldIsSurface(k)) return false;
    return true;
}

[[noreturn]] void rethrow(const Shape& s, const std::exception& e)
{
    throw SceneError("", s.pointer, std::string(s.levelSetOp().describe().substr(0, s.levelSetOp().describe().find(' ')))
                                        + ": " + e.what());
}

} // namespace

double levelSetOpChildHalfWidth(const Shape& s, const RasterSettings& settings)
{
    return settings.halfWidth + std::ceil(s.levelSetOp().reach(settings.voxelSize) / settings.voxelSize - 1e-9) + 4;
}

openvdb::FloatGrid::Ptr buildLevelSetOp(const Shape& s, const RasterSettings& settings,
                                        const std::function<openvdb::FloatGrid::Ptr(const RasterSettings&)>& buildChild,
                                        const std::function<void(double)>& progress)
{
    const LevelSetOp& op = s.levelSetOp();
    const Shape& child = s.children.front();
    LevelSetOpSettings os;
    os.halfWidth = settings.halfWidth;
    os.interrupted = settings.interrupted;
    // A smoothed child is a distance only within 1 % (smoothLevelSet): project every voxel.
    os.exactInput = !(child.isLevelSetOp() && child.levelSetOp().kind == LevelSetOp::Kind::Smooth);
    // The erosion of a (rounded) box by e under a similarity is the box e smaller on every side
    // with rounding max(ρ − e, 0): rasterize that exact primitive (the foot-point redistancing of
    // φ + e does not converge at the sharp edges of the eroded box).
    if (op.kind == LevelSetOp::Kind::Offset && op.amount < 0 && child.isLeaf() && child.leaf().exact()) {
        const PlacedPrimitive& p = child.leaf();
        if (const auto* box = std::get_if<Box>(&p.primitive)) {
            const double e = -op.amount / p.toWorld.scale();
            const glm::dvec3 half = box->halfSize - e;
            if (!(half.x > 0 && half.y > 0 && half.z > 0)) {
                std::ostringstream m;
                m << "offset: the erosion by " << -op.amount << " removes the whole shape";
                throw SceneError("", s.pointer, m.str());
            }
            RasterSettings rs = settings;
            rs.progress = nullptr;
            openvdb::FloatGrid::Ptr g =
                rasterize(PlacedPrimitive{Box(2.0 * half, box->center, std::max(box->rounding - e, 0.0)), p.toWorld}, rs);
            if (progress) progress(1.0);
            return g;
        }
    }
    const bool analytic = (op.kind == LevelSetOp::Kind::Offset || op.kind == LevelSetOp::Kind::Shell) &&
                          child.isLeaf() && child.leaf().exact() &&
                          !std::holds_alternative<MeshSolid>(child.leaf().primitive);
    if (analytic) {
        const PlacedPrimitive& p = child.leaf();
        const Bounds b = s.bounds();
        RasterSettings rs = settings;
        rs.progress = nullptr;
        const bool exact = analyticExact(p, op);
        openvdb::FloatGrid::Ptr g = withDistance(p, [&](auto dist) {
            using D = decltype(dist);
            openvdb::FloatGrid::Ptr out;
            if (op.kind == LevelSetOp::Kind::Offset) {
                const OffsetField<D> f{dist, op.amount};
                out = rasterizeFunction(f, b, rs);
                if (!exact) redistanceToField(*out, f, settings.halfWidth, settings.interrupted);
            } else {
                const ShellField<D> f{dist, 0.5 * op.amount};
                out = rasterizeFunction(f, b, rs);
                if (!exact) redistanceToField(*out, f, settings.halfWidth, settings.interrupted);
            }
            return out;
        });
        if (progress) progress(1.0);
        if (op.kind == LevelSetOp::Kind::Offset && op.amount < 0 && !hasInside(*g)) {
            std::ostringstream m;
            m << "offset: the erosion by " << -op.amount << " removes the whole shape";
            throw SceneError("", s.pointer, m.str());
        }
        return g;
    }
    RasterSettings cs = settings;
    cs.halfWidth = levelSetOpChildHalfWidth(s, settings);
    openvdb::FloatGrid::Ptr g = buildChild(cs);
    if (progress) progress(0.3);
    if (!exactGrid(child) && !exactSideSuffices(child, op))
        redistanceToField(*g, [&child](const glm::dvec3& x) { return child.evaluate(x); }, cs.halfWidth,
                          settings.interrupted);
    if (progress) progress(0.6);
    if ((op.kind == LevelSetOp::Kind::Offset || op.kind == LevelSetOp::Kind::Shell || op.kind == LevelSetOp::Kind::Open ||
         op.kind == LevelSetOp::Kind::Close) && fieldIsSurface(child))
        os.inputField = [&child](const glm::dvec3& x) { return child.evaluate(x); };
    try {
        openvdb::FloatGrid::Ptr out = applyLevelSetOp(*g, op, os);
        if (progress) progress(1.0);
        return out;
    } catch (const EmptyResult& e) {
        rethrow(s, e);
    } catch (const Interrupted&) {
        throw;
    } catch (const SceneError&) {
        throw;
    } catch (const InputError& e) {
        rethrow(s, e);
    }
}

} // namespace lskit::detail

// SPDX-License-Identifier: Apache-2.0
#include "lskit/shape.h"

namespace lskit {

namespace {
template<class... Ts> struct Overloaded : Ts... { using Ts::operator()...; };
template<class... Ts> Overloaded(Ts...) -> Overloaded<Ts...>;
} // namespace

bool PlacedPrimitive::exact() const
{
    if (const auto* e = std::get_if<Extrusion>(&primitive)) return e->exact() && toWorld.isSimilarity();
    if (const auto* r = std::get_if<Revolution>(&primitive)) return r->exact() && toWorld.isSimilarity();
    return std::holds_alternative<Quadric>(primitive) || std::holds_alternative<MeshSolid>(primitive) ||
           toWorld.isSimilarity();
}

double PlacedPrimitive::distance(const glm::dvec3& world) const
{
    return std::visit(Overloaded{
        [&](const Quadric& q) { return q.signedDistance(world); },
        [&](const auto& p) { return toWorld.scale() * p.distance(toWorld.applyInverse(world)); }},
        primitive);
}

Bounds PlacedPrimitive::bounds() const
{
    return std::visit(Overloaded{
        [&](const Quadric& q) {
            if (!q.bounded()) return Bounds::infinite();
            Bounds b;
            q.bounds(b.min, b.max);
            return b;
        },
        [&](const auto& p) { return toWorld.apply(p.bounds()); }},
        primitive);
}

const char* PlacedPrimitive::typeName() const
{
    return std::visit(Overloaded{
        [](const Sphere&) { return "sphere"; }, [](const Box&) { return "box"; },
        [](const Torus&) { return "torus"; }, [](const Cylinder&) { return "cylinder"; },
        [](const Capsule&) { return "capsule"; }, [](const Cone&) { return "cone"; },
        [](const HalfSpace&) { return "halfspace"; }, [](const Quadric&) { return "quadric"; },
        [](const MeshSolid&) { return "mesh"; }, [](const SphereSet&) { return "spheres"; },
        [](const Extrusion&) { return "extrude"; }, [](const Revolution&) { return "revolve"; }},
        primitive);
}

double Shape::evaluate(const glm::dvec3& p) const
{
    if (isLeaf()) return leaf().distance(p);
    if (isWarp()) {
        const Shape& c = children.front();
        return warp().evaluate(p, [&c](const glm::dvec3& q) { return c.evaluate(q); });
    }
    if (isLevelSetOp()) {
        const LevelSetOp& o = levelSetOp();
        const double v = children.front().evaluate(p);
        if (o.kind == LevelSetOp::Kind::Offset) return v - o.amount;
        if (o.kind == LevelSetOp::Kind::Shell) return std::abs(v) - 0.5 * o.amount;
        return v;
    }
    double v = children.front().evaluate(p);
    for (std::size_t i = 1; i < children.size(); ++i) v = combine(op(), v, children[i].evaluate(p), blend);
    return v;
}

Bounds Shape::bounds() const
{
    if (isLeaf()) return leaf().bounds();
    if (isWarp()) return warp().bounds();
    if (isLevelSetOp()) {
        // Offsets and shells grow by d and t/2; opening and closing stay inside the child's
        // box (a closing stays inside the convex hull); smoothing moves the surface by a few
        // voxels at most, left to the band margin of the caller.
        const LevelSetOp& o = levelSetOp();
        const Bounds b = children.front().bounds();
        if (o.kind == LevelSetOp::Kind::Offset) return o.amount > 0 ? b.expanded(o.amount) : b;
        if (o.kind == LevelSetOp::Kind::Shell) return b.expanded(0.5 * o.amount);
        return b;
    }
    Bounds b = children.front().bounds();
    for (std::size_t i = 1; i < children.size(); ++i) {
        if (op() == CsgOp::Union) b = b.united(children[i].bounds());
        else if (op() == CsgOp::Intersection) b = b.intersected(children[i].bounds());
    }
    // A smooth union can add material up to k/4 beyond the sharp union; smooth intersection
    // and difference only remove material.
    return op() == CsgOp::Union ? b.expanded(0.25 * blend) : b;
}

bool Shape::needsRedistance() const
{
    if (isLeaf()) return !leaf().exact();
    if (isLevelSetOp()) return false;
    if (isWarp()) return warp().needsRedistance();
    if (blend > 0) return true;
    for (const Shape& c : children)
        if (c.needsRedistance()) return true;
    return false;
}

std::size_t Shape::leafCount() const
{
    if (isLeaf()) return 1;
    std::size_t n = 0;
    for (const Shape& c : children) n += c.leafCount();
    return n;
}

} // namespace lskit

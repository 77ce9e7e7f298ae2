// SPDX-License-Identifier: Apache-2.0
#include "lskit/profile.h"

#include "lskit/error.h"
#include "lskit/shape.h"

#include <cmath>
#include <sstream>
#include <string>

namespace lskit {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string show(double v)
{
    std::ostringstream s;
    s.precision(12);
    s << v;
    return s.str();
}

bool finite2(const glm::dvec2& v) { return std::isfinite(v.x) && std::isfinite(v.y); }

/// Orientation of c against the line a → b: > 0 left, < 0 right, 0 on it.
double orient(const glm::dvec2& a, const glm::dvec2& b, const glm::dvec2& c)
{
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}

bool onSegment(const glm::dvec2& a, const glm::dvec2& b, const glm::dvec2& c)
{
    return std::min(a.x, b.x) <= c.x && c.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= c.y &&
           c.y <= std::max(a.y, b.y);
}

/// True when the closed segments ab and cd have a point in common.
bool segmentsMeet(const glm::dvec2& a, const glm::dvec2& b, const glm::dvec2& c, const glm::dvec2& d)
{
    const double o1 = orient(a, b, c), o2 = orient(a, b, d), o3 = orient(c, d, a), o4 = orient(c, d, b);
    if (((o1 > 0 && o2 < 0) || (o1 < 0 && o2 > 0)) && ((o3 > 0 && o4 < 0) || (o3 < 0 && o4 > 0))) return true;
    return (o1 == 0 && onSegment(a, b, c)) || (o2 == 0 && onSegment(a, b, d)) || (o3 == 0 && onSegment(c, d, a)) ||
           (o4 == 0 && onSegment(c, d, b));
}

Bounds2 unite(const Bounds2& a, const Bounds2& b) { return {glm::min(a.min, b.min), glm::max(a.max, b.max)}; }
Bounds2 intersect(const Bounds2& a, const Bounds2& b) { return {glm::max(a.min, b.min), glm::min(a.max, b.max)}; }

} // namespace

Profile Profile::circle(double radius, const glm::dvec2& center)
{
    if (!(radius > 0) || !std::isfinite(radius)) throw InvalidShape("radius must be a finite number > 0, got " + show(radius));
    if (!finite2(center)) throw InvalidShape("center must be finite");
    Profile p;
    p.mKind = Kind::Circle;
    p.mRadius = radius;
    p.mCenter = center;
    return p;
}

Profile Profile::rectangle(const glm::dvec2& size, const glm::dvec2& center, double rounding)
{
    if (!(size.x > 0 && size.y > 0) || !finite2(size)) throw InvalidShape("size must be 2 finite numbers > 0");
    if (!finite2(center)) throw InvalidShape("center must be finite");
    const double maxRounding = 0.5 * std::min(size.x, size.y);
    if (!(rounding >= 0 && rounding <= maxRounding))
        throw InvalidShape("rounding must be between 0 and half the smaller size (" + show(maxRounding) + "), got " +
                           show(rounding));
    Profile p;
    p.mKind = Kind::Rectangle;
    p.mHalf = 0.5 * size;
    p.mCenter = center;
    p.mRounding = rounding;
    return p;
}

Profile Profile::ellipse(const glm::dvec2& radii, const glm::dvec2& center)
{
    if (!(radii.x > 0 && radii.y > 0) || !finite2(radii)) throw InvalidShape("radii must be 2 finite numbers > 0");
    if (!finite2(center)) throw InvalidShape("center must be finite");
    Profile p;
    p.mKind = Kind::Ellipse;
    p.mHalf = radii;
    p.mCenter = center;
    // The 2-D ellipse is the section z = 0 of the elliptic cylinder, whose exact distance does
    // not depend on z: the quadrics' closest-point solver gives it.
    p.mEllipse = std::make_shared<const Quadric>(Quadric::ellipticCylinder(radii.x, radii.y));
    return p;
}

Profile Profile::polygon(std::vector<glm::dvec2> pts)
{
    const std::size_t n = pts.size();
    if (n < 3) throw InvalidShape("a polygon needs at least 3 points, got " + std::to_string(n));
    for (std::size_t i = 0; i < n; ++i)
        if (!finite2(pts[i])) throw InvalidShape("point " + std::to_string(i) + " is not finite");
    for (std::size_t i = 0; i < n; ++i)
        if (pts[i] == pts[(i + 1) % n])
            throw InvalidShape("points " + std::to_string(i) + " and " + std::to_string((i + 1) % n) +
                               " are the same: the edge between them has no length");
    // Simple: no two edges meet except neighbours at their shared vertex (and neighbours must not
    // fold back onto each other). O(n²): profiles are hand-written outlines.
    for (std::size_t i = 0; i < n; ++i) {
        const glm::dvec2 a = pts[i], b = pts[(i + 1) % n];
        for (std::size_t j = i + 1; j < n; ++j) {
            const glm::dvec2 c = pts[j], d = pts[(j + 1) % n];
            const bool next = j == i + 1, prev = (j + 1) % n == i;
            bool bad;
            if (next || prev) {
                // Neighbours share one vertex; they are bad when collinear and overlapping.
                const glm::dvec2 shared = next ? b : a, far1 = next ? a : b, far2 = next ? d : c;
                bad = orient(far1, shared, far2) == 0 && glm::dot(far1 - shared, far2 - shared) > 0;
            } else {
                bad = segmentsMeet(a, b, c, d);
            }
            if (bad)
                throw InvalidShape("the polygon intersects itself: edge " + std::to_string(i) + " (points " +
                                   std::to_string(i) + "–" + std::to_string((i + 1) % n) + ") meets edge " +
                                   std::to_string(j) + " (points " + std::to_string(j) + "–" +
                                   std::to_string((j + 1) % n) + ")");
        }
    }
    Profile p;
    p.mKind = Kind::Polygon;
    p.mPoints = std::make_shared<const std::vector<glm::dvec2>>(std::move(pts));
    return p;
}

Profile Profile::combined(Kind op, std::vector<Profile> children, double blend)
{
    if (op != Kind::Union && op != Kind::Intersection && op != Kind::Difference)
        throw InvalidShape("combined() takes union, intersection or difference");
    if (children.size() < 2) throw InvalidShape("a 2-D CSG node needs at least 2 children");
    if (!(blend >= 0) || !std::isfinite(blend)) throw InvalidShape("blend must be a finite number >= 0, got " + show(blend));
    Profile p;
    p.mKind = op;
    p.mChildren = std::move(children);
    p.mBlend = blend;
    return p;
}

Profile Profile::placed(const Similarity2& t) const
{
    if (!(t.scale > 0) || !std::isfinite(t.scale)) throw InvalidShape("scale must be a finite number > 0, got " + show(t.scale));
    if (!finite2(t.translate) || !std::isfinite(t.rotateDegrees)) throw InvalidShape("transform must be finite");
    const double a = t.rotateDegrees * kPi / 180.0, c = std::cos(a), s = std::sin(a);
    const glm::dmat2 r(c, s, -s, c); // columns: GLM is column-major
    Profile p = *this;
    // New map: parent = T + S·R·(old map) = (T + S·R·oldT) + (S·oldS)·(R·oldR)·local.
    p.mTranslate = t.translate + t.scale * (r * mTranslate);
    p.mRot = r * mRot;
    p.mInvRot = glm::transpose(p.mRot);
    p.mScale = t.scale * mScale;
    p.mPlaced = true;
    return p;
}

double Profile::distance(const glm::dvec2& p) const
{
    if (!mPlaced) return localDistance(p);
    return mScale * localDistance(mInvRot * (p - mTranslate) / mScale);
}

double Profile::localDistance(const glm::dvec2& p) const
{
    switch (mKind) {
    case Kind::Circle: return glm::length(p - mCenter) - mRadius;
    case Kind::Rectangle: {
        const glm::dvec2 q = glm::abs(p - mCenter) - (mHalf - mRounding);
        return glm::length(glm::max(q, 0.0)) + std::min(std::max(q.x, q.y), 0.0) - mRounding;
    }
    case Kind::Ellipse: {
        const glm::dvec2 q = p - mCenter;
        return mEllipse->signedDistance(glm::dvec3(q.x, q.y, 0.0));
    }
    case Kind::Polygon: {
        const std::vector<glm::dvec2>& v = *mPoints;
        const std::size_t n = v.size();
        double d2 = std::numeric_limits<double>::infinity();
        bool inside = false;
        for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
            const glm::dvec2 e = v[j] - v[i], w = p - v[i];
            const double t = std::clamp(glm::dot(w, e) / glm::dot(e, e), 0.0, 1.0);
            const glm::dvec2 b = w - e * t;
            d2 = std::min(d2, glm::dot(b, b));
            // Crossing parity of the ray from p towards +x.
            if ((v[i].y > p.y) != (v[j].y > p.y)) {
                const double x = v[i].x + (p.y - v[i].y) * (v[j].x - v[i].x) / (v[j].y - v[i].y);
                if (p.x < x) inside = !inside;
            }
        }
        const double d = std::sqrt(d2);
        return inside ? -d : d;
    }
    default: break;
    }
    const CsgOp op = mKind == Kind::Union ? CsgOp::Union : mKind == Kind::Intersection ? CsgOp::Intersection
                                                                                       : CsgOp::Difference;
    double v = mChildren.front().distance(p);
    for (std::size_t i = 1; i < mChildren.size(); ++i) v = combine(op, v, mChildren[i].distance(p), mBlend);
    return v;
}

Bounds2 Profile::localBounds() const
{
    switch (mKind) {
    case Kind::Circle: return {mCenter - mRadius, mCenter + mRadius};
    case Kind::Rectangle:
    case Kind::Ellipse: return {mCenter - mHalf, mCenter + mHalf};
    case Kind::Polygon: {
        Bounds2 b;
        for (const glm::dvec2& q : *mPoints) b = unite(b, {q, q});
        return b;
    }
    default: break;
    }
    Bounds2 b = mChildren.front().bounds();
    for (std::size_t i = 1; i < mChildren.size(); ++i) {
        if (mKind == Kind::Union) b = unite(b, mChildren[i].bounds());
        else if (mKind == Kind::Intersection) b = intersect(b, mChildren[i].bounds());
    }
    if (mKind == Kind::Union && !b.isEmpty()) {
        b.min -= 0.25 * mBlend;
        b.max += 0.25 * mBlend;
    }
    return b;
}

Bounds2 Profile::bounds() const
{
    const Bounds2 l = localBounds();
    if (!mPlaced || l.isEmpty()) return l;
    Bounds2 b;
    for (int k = 0; k < 4; ++k) {
        const glm::dvec2 c((k & 1) ? l.max.x : l.min.x, (k & 2) ? l.max.y : l.min.y);
        const glm::dvec2 w = mTranslate + mScale * (mRot * c);
        b = unite(b, {w, w});
    }
    return b;
}

bool Profile::exact() const
{
    if (mBlend > 0) return false;
    for (const Profile& c : mChildren)
        if (!c.exact()) return false;
    return true;
}

Extrusion::Extrusion(Profile p, double h) : profile(std::make_shared<const Profile>(std::move(p))), height(h)
{
    if (!(h > 0) || !std::isfinite(h)) throw InvalidShape("height must be a finite number > 0, got " + show(h));
    const Bounds2 b = profile->bounds();
    if (b.isEmpty()) throw InvalidShape("the profile is empty");
    mBounds = {glm::dvec3(b.min, -0.5 * h), glm::dvec3(b.max, 0.5 * h)};
}

Revolution::Revolution(Profile p, double o) : profile(std::make_shared<const Profile>(std::move(p))), offset(o)
{
    if (!std::isfinite(o)) throw InvalidShape("offset must be a finite number, got " + show(o));
    const Bounds2 b = profile->bounds();
    if (b.isEmpty()) throw InvalidShape("the profile is empty");
    const double size = std::max({b.max.x - b.min.x, b.max.y - b.min.y, std::abs(b.min.x), std::abs(b.max.x), std::abs(o)});
    if (b.max.x + o <= 1e-9 * size)
        throw InvalidShape("the profile lies wholly across the axis (its largest u, " + show(b.max.x) +
                           ", is not above -offset = " + show(-o) + "): nothing to revolve");
    if (std::abs(b.min.x + o) <= 1e-9 * size)
        throw InvalidShape("the profile's edge lies on the revolution axis (its least u is -offset = " + show(-o) +
                           "): that leaves a spurious surface on the axis; let the profile cross the axis "
                           "(it is revolved with its mirror image) or keep it off");
    crossesAxis = b.min.x + o < 0;
    const double r = crossesAxis ? std::max(b.max.x + o, -(b.min.x + o)) : b.max.x + o;
    mBounds = {glm::dvec3(-r, -r, b.min.y), glm::dvec3(r, r, b.max.y)};
}

} // namespace lskit

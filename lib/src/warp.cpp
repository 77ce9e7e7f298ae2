// SPDX-License-Identifier: Apache-2.0
#include "lskit/warp.h"

#include "lskit/error.h"

#include <cmath>
#include <limits>
#include <sstream>

namespace lskit {

namespace {

constexpr double kPi = 3.14159265358979323846;

/// The operator norm of a unit shear [[I, u], [0, 1]] with |u| = t.
double shearNorm(double t) { return 0.5 * (t + std::sqrt(t * t + 4.0)); }

/// Largest distance from the z axis over a box.
double maxRadius(const Bounds& b)
{
    const double x = std::max(std::abs(b.min.x), std::abs(b.max.x));
    const double y = std::max(std::abs(b.min.y), std::abs(b.max.y));
    return std::sqrt(x * x + y * y);
}

std::string num(double v)
{
    std::ostringstream o;
    o.precision(6);
    o << v;
    return o.str();
}

} // namespace

const char* Warp::typeName() const
{
    switch (kind) {
    case Kind::Twist: return "twist";
    case Kind::Bend: return "bend";
    case Kind::Taper: return "taper";
    case Kind::Elongate: return "elongate";
    }
    return "warp";
}

Warp Warp::make(Kind kind, double amount, const glm::dvec3& length, const Affine& toWorld, const Bounds& child)
{
    Warp w;
    w.kind = kind;
    w.amount = amount;
    w.length = length;
    w.toWorld = toWorld;
    if (!std::isfinite(amount) || !std::isfinite(length.x) || !std::isfinite(length.y) || !std::isfinite(length.z))
        throw InvalidShape(std::string(w.typeName()) + ": the numbers must be finite");
    if (child.isEmpty()) throw InvalidShape(std::string(w.typeName()) + ": the child is empty");
    if (!child.isFinite())
        throw InvalidShape(std::string(w.typeName()) + ": the child is unbounded; a warp needs a bounded child");
    const glm::dvec3 lo = child.min, hi = child.max;
    switch (kind) {
    case Kind::Twist: {
        const double r = maxRadius(child);
        w.mLocalBounds = Bounds{glm::dvec3(-r, -r, lo.z), glm::dvec3(r, r, hi.z)};
        break;
    }
    case Kind::Bend: {
        const double R = amount;
        if (!(R > 0)) throw InvalidShape("bend: the radius must be > 0, got " + num(R));
        const double t0 = lo.x / R, t1 = hi.x / R;
        if (std::max(std::abs(t0), std::abs(t1)) >= kPi)
            throw InvalidShape("bend: the child's x extent [" + num(lo.x) + ", " + num(hi.x) + "] bends by up to " +
                               num(std::max(std::abs(t0), std::abs(t1)) * 180 / kPi) +
                               " degrees; |x|/radius must stay below 180 degrees (|x| < " + num(kPi * R) + ")");
        if (hi.y >= R)
            throw InvalidShape("bend: the child reaches y = " + num(hi.y) + ", at or beyond the centre line y = radius = " +
                               num(R) + " (the bend would fold it)");
        const double r0 = R - hi.y, r1 = R - lo.y;
        w.mThetaCentre = 0.5 * (t0 + t1);
        // x = ρ sin θ, y = R − ρ cos θ: for fixed θ linear in ρ, for fixed ρ extreme at the ends
        // or where sin or cos is extreme.
        Bounds b;
        const double cand[] = {t0, t1, -kPi / 2, 0.0, kPi / 2};
        for (double t : cand) {
            if (t < t0 || t > t1) continue;
            for (double r : {r0, r1}) {
                const glm::dvec3 p(r * std::sin(t), R - r * std::cos(t), 0.0);
                b.min = glm::min(b.min, p);
                b.max = glm::max(b.max, p);
            }
        }
        b.min.z = lo.z;
        b.max.z = hi.z;
        w.mLocalBounds = b;
        break;
    }
    case Kind::Taper: {
        const double k0 = 1 + amount * lo.z, k1 = 1 + amount * hi.z;
        if (!(std::min(k0, k1) > 0))
            throw InvalidShape("taper: 1 + rate·z = " + num(std::min(k0, k1)) + " at z = " + num(k0 < k1 ? lo.z : hi.z) +
                               " in the child's height range [" + num(lo.z) + ", " + num(hi.z) +
                               "]: the taper would flip the child (it must stay > 0)");
        w.mKeps = 0.5 * std::min(k0, k1);
        w.mZeps = amount != 0 ? (w.mKeps - 1) / amount : -std::numeric_limits<double>::infinity();
        const double kmax = std::max(k0, k1);
        const double x = std::max(std::abs(lo.x), std::abs(hi.x)) * kmax, y = std::max(std::abs(lo.y), std::abs(hi.y)) * kmax;
        w.mLocalBounds = Bounds{glm::dvec3(-x, -y, lo.z), glm::dvec3(x, y, hi.z)};
        // Tighter where the child is off-centre: the corners (x·k is bilinear in x and z).
        Bounds c;
        for (double z : {lo.z, hi.z})
            for (double xx : {lo.x, hi.x})
                for (double yy : {lo.y, hi.y}) {
                    const glm::dvec3 p = w.fromChild(glm::dvec3(xx, yy, z));
                    c.min = glm::min(c.min, p);
                    c.max = glm::max(c.max, p);
                }
        w.mLocalBounds = c;
        break;
    }
    case Kind::Elongate:
        if (length.x < 0 || length.y < 0 || length.z < 0)
            throw InvalidShape("elongate: the lengths must be >= 0");
        w.mLocalBounds = Bounds{lo - 0.5 * length, hi + 0.5 * length};
        break;
    }
    // The scale of evaluate(): the bound over the warped bounds (the ball around the centre that
    // holds them).
    const Bounds& b = w.mLocalBounds;
    const glm::dvec3 c = 0.5 * (b.min + b.max);
    w.mLipschitz = kind == Kind::Elongate ? 1.0 : w.lipschitzNear(c, 0.5 * glm::length(b.extent()));
    if (!std::isfinite(w.mLipschitz)) {
        // A bend whose bounds' ball reaches the centre line: the child's own ρ range is the bound.
        w.mLipschitz = kind == Kind::Bend ? std::max(1.0, amount / (amount - hi.y)) : 1.0;
    }
    return w;
}

glm::dvec3 Warp::toChild(const glm::dvec3& p) const
{
    switch (kind) {
    case Kind::Twist: {
        const double t = -amount * kPi / 180 * p.z, c = std::cos(t), s = std::sin(t);
        return {c * p.x - s * p.y, s * p.x + c * p.y, p.z};
    }
    case Kind::Bend: {
        const double R = amount;
        const double dx = p.x, dy = R - p.y;
        const double rho = std::sqrt(dx * dx + dy * dy);
        // θ relative to the child's angular centre, so the seam lies opposite the child.
        const double cc = std::cos(mThetaCentre), sc = std::sin(mThetaCentre);
        const double rx = cc * dx - sc * dy, ry = sc * dx + cc * dy;
        const double theta = mThetaCentre + std::atan2(rx, ry);
        return {R * theta, R - rho, p.z};
    }
    case Kind::Taper: {
        const double k = 1 + amount * p.z;
        return {p.x / k, p.y / k, p.z};
    }
    case Kind::Elongate: return p - glm::clamp(p, -0.5 * length, 0.5 * length);
    }
    return p;
}

glm::dvec3 Warp::fromChild(const glm::dvec3& c) const
{
    switch (kind) {
    case Kind::Twist: {
        const double t = amount * kPi / 180 * c.z, cs = std::cos(t), s = std::sin(t);
        return {cs * c.x - s * c.y, s * c.x + cs * c.y, c.z};
    }
    case Kind::Bend: {
        const double R = amount, theta = c.x / R, rho = R - c.y;
        return {rho * std::sin(theta), R - rho * std::cos(theta), c.z};
    }
    case Kind::Taper: {
        const double k = 1 + amount * c.z;
        return {k * c.x, k * c.y, c.z};
    }
    case Kind::Elongate: {
        glm::dvec3 p = c;
        for (int a = 0; a < 3; ++a) {
            if (c[a] > 0) p[a] += 0.5 * length[a];
            else if (c[a] < 0) p[a] -= 0.5 * length[a];
        }
        return p;
    }
    }
    return c;
}

double Warp::lipschitzNear(const glm::dvec3& x, double r) const
{
    const double inf = std::numeric_limits<double>::infinity();
    switch (kind) {
    case Kind::Twist: {
        const double r0 = std::sqrt(x.x * x.x + x.y * x.y);
        return shearNorm(std::abs(amount) * kPi / 180 * (r0 + r));
    }
    case Kind::Bend: {
        const double R = amount;
        const double rho = std::sqrt(x.x * x.x + (R - x.y) * (R - x.y)) - r;
        return rho > 0 ? std::max(1.0, R / rho) : inf;
    }
    case Kind::Taper: {
        // k over the ball's height range, clamped at k_eps where the field is continued.
        const double ka = 1 + amount * (x.z - r), kb = 1 + amount * (x.z + r);
        const double kmin = std::min(ka, kb);
        const bool continued = kmin < mKeps;
        const double k = std::max(kmin, mKeps);
        const double r0 = std::sqrt(x.x * x.x + x.y * x.y) + r;
        return std::max(1.0, 1.0 / k) + std::abs(amount) * r0 / (k * k) + (continued ? 1.0 : 0.0);
    }
    case Kind::Elongate: return 1.0;
    }
    return inf;
}

} // namespace lskit

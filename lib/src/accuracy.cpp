// SPDX-License-Identifier: Apache-2.0
#include "lskit/accuracy.h"

#include "lskit/error.h"
#include "lskit/function_operators.h"
#include "lskit/operators.h"
#include "lskit/primitives.h"
#include "lskit/quadric.h"
#include "lskit/rasterize.h"
#include "lskit/shape.h"

#include <openvdb/openvdb.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <sstream>

namespace lskit {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Half width of the bands built for the sweep, in voxels: a sample voxel (|d| ≤ h) needs its
/// neighbours up to 3 voxels away along an axis (WENO5) and (2, 2, 0) away on a diagonal
/// (Central4 mixed derivatives, |offset| = 2.83) inside the band: |φ| ≤ 4h < 4.5h.
constexpr double kHalfWidth = 4.5;
/// The compare region is clipped out of the domain with this many voxels to spare, so every
/// stencil of a sample voxel lies inside the built domain (radius 3 + 1 for safety).
constexpr double kDomainMargin = 4.0;

const char* const kSurfaceNames[] = {"sphere",        "ellipsoid",           "elliptic_cylinder", "elliptic_cone",
                                     "elliptic_paraboloid", "hyperboloid", "torus"};
const char* const kMethodNames[] = {"central2", "weno5", "central4", "fd_distance", "fd_algebraic"};
const char* const kQuantityNames[] = {"normal_angle",       "gradient_norm", "mean_curvature",
                                      "gaussian_curvature", "principal",     "laplacian_h"};
const char* const kQuantityUnits[] = {"rad", "1", "1/length", "1/length^2", "1/length", "1/length"};

template<class E>
void pushUnique(std::vector<E>& v, E e)
{
    if (std::find(v.begin(), v.end(), e) == v.end()) v.push_back(e);
}

// -------------------------------------------------------------------------------------------------
// Test surfaces with their exact answers.

/// The analytic answer at a point: closest surface point, signed distance, normal and the
/// principal curvatures of the surface at the closest point (k1 ≥ k2).
struct Exact {
    glm::dvec3 closest{0.0};
    double d = kNaN;
    glm::dvec3 n{0.0};
    double k1 = kNaN, k2 = kNaN;
};

class SurfaceModel {
public:
    explicit SurfaceModel(TestSurface s) : mKind(s)
    {
        const double inf = std::numeric_limits<double>::infinity();
        mRegion = Bounds::infinite();
        switch (s) {
        case TestSurface::Sphere: mQuadric = Quadric::sphere(1.0); break;
        case TestSurface::Ellipsoid: mQuadric = Quadric::ellipsoid(1.2, 1.0, 0.8); break;
        case TestSurface::EllipticCylinder:
            mQuadric = Quadric::ellipticCylinder(1.0, 0.8);
            mRegion = {glm::dvec3(-2, -2, -0.75), glm::dvec3(2, 2, 0.75)};
            break;
        case TestSurface::EllipticCone:
            mQuadric = Quadric::ellipticCone(1.0, 0.8, 1.0);
            mRegion = {glm::dvec3(-3, -3, 1.0), glm::dvec3(3, 3, 2.0)};
            break;
        case TestSurface::EllipticParaboloid:
            mQuadric = Quadric::ellipticParaboloid(1.4, 1.2);
            mRegion = {glm::dvec3(-2, -2, -1.0), glm::dvec3(2, 2, 1.0)};
            break;
        case TestSurface::Hyperboloid:
            mQuadric = Quadric::hyperboloid(1.0, 0.8, 1.0, 1);
            mRegion = {glm::dvec3(-3, -3, -0.8), glm::dvec3(3, 3, 0.8)};
            break;
        case TestSurface::Torus: break;
        }
        (void)inf;
    }

    /// The compare region (infinite for bounded surfaces).
    const Bounds& region() const { return mRegion; }
    bool inRegion(const glm::dvec3& p) const
    {
        return p.x >= mRegion.min.x && p.y >= mRegion.min.y && p.z >= mRegion.min.z && p.x <= mRegion.max.x
               && p.y <= mRegion.max.y && p.z <= mRegion.max.z;
    }
    /// The build domain for voxel size h: the region grown by the stencil margin.
    Bounds domain(double h) const
    {
        return mRegion.isFinite() ? mRegion.expanded(kDomainMargin * h) : Bounds::infinite();
    }
    PlacedPrimitive primitive() const
    {
        if (mQuadric) return PlacedPrimitive{*mQuadric, Affine()};
        return PlacedPrimitive{Torus(kTorusR, kTorusr), Affine()};
    }
    double distance(const glm::dvec3& p) const
    {
        if (mQuadric) return mQuadric->signedDistance(p);
        const double rho = std::sqrt(p.x * p.x + p.y * p.y) - kTorusR;
        return std::sqrt(rho * rho + p.z * p.z) - kTorusr;
    }
    double algebraic(const glm::dvec3& p) const
    {
        if (mQuadric) return mQuadric->value(p);
        const double s = glm::dot(p, p) + kTorusR * kTorusR - kTorusr * kTorusr;
        return s * s - 4 * kTorusR * kTorusR * (p.x * p.x + p.y * p.y);
    }
    Exact exact(const glm::dvec3& p) const
    {
        Exact e;
        if (mQuadric) {
            const Quadric::ClosestPoint cp = mQuadric->closestPoint(p);
            const Quadric::SurfaceCurvature c = mQuadric->curvature(cp.point);
            e.closest = cp.point;
            e.d = cp.distance;
            e.n = c.normal;
            e.k1 = c.k1;
            e.k2 = c.k2;
            return e;
        }
        // Torus: the nearest point of the core circle, then out along the tube's radius.
        const double rho = std::sqrt(p.x * p.x + p.y * p.y);
        if (!(rho > 0)) return e; // on the axis: every point of the inner equator is nearest
        const glm::dvec3 radial(p.x / rho, p.y / rho, 0.0);
        const glm::dvec3 core = kTorusR * radial;
        const glm::dvec3 v = p - core;
        const double s = glm::length(v);
        if (!(s > 0)) return e; // on the core circle
        e.n = v / s;
        e.closest = core + kTorusr * e.n;
        e.d = s - kTorusr;
        const double cosTheta = glm::dot(e.n, radial);
        const double kTube = 1 / kTorusr, kRing = cosTheta / (kTorusR + kTorusr * cosTheta);
        e.k1 = std::max(kTube, kRing);
        e.k2 = std::min(kTube, kRing);
        return e;
    }

    static constexpr double kTorusR = 1.2, kTorusr = 0.5;

private:
    TestSurface mKind;
    std::optional<Quadric> mQuadric;
    Bounds mRegion;
};

// -------------------------------------------------------------------------------------------------
// Error bookkeeping.

using Errors = std::array<double, kQuantityCount>; // per-sample errors, NaN = not measured

Errors nanErrors()
{
    Errors e;
    e.fill(kNaN);
    return e;
}

double angleBetween(const glm::dvec3& a, const glm::dvec3& b)
{
    return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}

/// Offset-surface curvatures at signed distance d: kᵢ / (1 + d kᵢ).
void offsetCurvatures(const Exact& e, double d, double& k1, double& k2, double& H, double& K)
{
    k1 = e.k1 / (1 + d * e.k1);
    k2 = e.k2 / (1 + d * e.k2);
    H = 0.5 * (k1 + k2);
    K = k1 * k2;
}

/// L∞ and RMS over per-sample errors (NaN entries are not measured: the norm is NaN when no
/// sample has a value).
std::array<ErrorNorms, kQuantityCount> reduce(const std::vector<Errors>& errs)
{
    std::array<ErrorNorms, kQuantityCount> out;
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
        double mx = 0, sum = 0;
        std::size_t n = 0;
        for (const Errors& e : errs)
            if (!std::isnan(e[q])) {
                mx = std::max(mx, e[q]);
                sum += e[q] * e[q];
                ++n;
            }
        out[q] = n ? ErrorNorms{mx, std::sqrt(sum / double(n))} : ErrorNorms{kNaN, kNaN};
    }
    return out;
}

double order(double ePrev, double e, double stepPrev, double step)
{
    if (!(ePrev > 0) || !(e > 0) || !std::isfinite(ePrev) || !std::isfinite(e) || !(stepPrev != step)) return kNaN;
    return std::log(ePrev / e) / std::log(stepPrev / step);
}

void fillOrders(AccuracySeries& s)
{
    for (std::size_t i = 0; i < s.levels.size(); ++i)
        for (std::size_t q = 0; q < kQuantityCount; ++q) {
            if (i == 0) {
                s.levels[i].order[q] = {kNaN, kNaN};
                continue;
            }
            const AccuracyLevel &a = s.levels[i - 1], &b = s.levels[i];
            s.levels[i].order[q] = {order(a.error[q].max, b.error[q].max, a.step, b.step),
                                    order(a.error[q].rms, b.error[q].rms, a.step, b.step)};
        }
}

// -------------------------------------------------------------------------------------------------
// One grid level.

struct Sample {
    openvdb::Coord ijk;
    glm::dvec3 p;
    Exact exact;
};

std::vector<Sample> collectSamples(const openvdb::FloatGrid& phi, const SurfaceModel& model, double h)
{
    std::vector<const openvdb::FloatTree::LeafNodeType*> leaves;
    leaves.reserve(phi.tree().leafCount());
    for (auto it = phi.tree().cbeginLeaf(); it; ++it) leaves.push_back(it.getLeaf());
    std::vector<std::vector<Sample>> perLeaf(leaves.size());
    const openvdb::math::Transform& xf = phi.transform();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i)
            for (auto v = leaves[i]->cbeginValueOn(); v; ++v) {
                // float prefilter (the stored φ is the exact distance rounded to float)
                if (std::abs(double(*v)) > 1.0001 * h) continue;
                const openvdb::Vec3d w = xf.indexToWorld(v.getCoord());
                const glm::dvec3 p(w.x(), w.y(), w.z());
                if (!model.inRegion(p)) continue;
                Exact e = model.exact(p);
                if (!(std::abs(e.d) <= h) || std::isnan(e.k1)) continue;
                perLeaf[i].push_back({v.getCoord(), p, e});
            }
    });
    std::vector<Sample> out;
    for (auto& v : perLeaf) out.insert(out.end(), v.begin(), v.end());
    return out;
}

Scheme schemeOf(AccuracyMethod m)
{
    switch (m) {
    case AccuracyMethod::Weno5: return Scheme::Weno5;
    case AccuracyMethod::Central4: return Scheme::Central4;
    default: return Scheme::Central2;
    }
}

AccuracyLevel gridLevel(const openvdb::FloatGrid& phi, const std::vector<Sample>& samples, AccuracyMethod method,
                        double h, const std::function<bool()>& interrupted)
{
    const auto t0 = std::chrono::steady_clock::now();
    const bool curvatures = method != AccuracyMethod::Weno5;
    std::vector<Operator> ops = {Operator::Gradient, Operator::Normal};
    if (curvatures)
        for (Operator op : {Operator::Laplacian, Operator::MeanCurvature, Operator::GaussianCurvature, Operator::K1,
                            Operator::K2})
            ops.push_back(op);
    OperatorSettings os;
    os.scheme = schemeOf(method);
    os.interrupted = interrupted;
    const openvdb::GridPtrVec grids = computeOperators(phi, ops, os);
    auto vec = [&](std::size_t i) {
        auto g = openvdb::GridBase::grid<openvdb::Vec3fGrid>(grids.at(i));
        if (!g) throw Error("accuracy: operator " + std::string(operatorName(ops[i])) + " did not return a Vec3f grid");
        return g;
    };
    auto flt = [&](std::size_t i) {
        auto g = openvdb::GridBase::grid<openvdb::FloatGrid>(grids.at(i));
        if (!g) throw Error("accuracy: operator " + std::string(operatorName(ops[i])) + " did not return a float grid");
        return g;
    };
    const openvdb::Vec3fGrid::Ptr grad = vec(0), normal = vec(1);
    openvdb::FloatGrid::Ptr lap, mean, gauss, k1g, k2g;
    if (curvatures) {
        lap = flt(2);
        mean = flt(3);
        gauss = flt(4);
        k1g = flt(5);
        k2g = flt(6);
    }

    std::vector<Errors> errs(samples.size(), nanErrors());
    std::vector<char> missing(samples.size(), 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size(), 1024), [&](const tbb::blocked_range<std::size_t>& r) {
        auto ga = grad->getConstAccessor();
        auto na = normal->getConstAccessor();
        std::optional<openvdb::FloatGrid::ConstAccessor> la, ma, ka, k1a, k2a;
        if (curvatures) {
            la.emplace(lap->getConstAccessor());
            ma.emplace(mean->getConstAccessor());
            ka.emplace(gauss->getConstAccessor());
            k1a.emplace(k1g->getConstAccessor());
            k2a.emplace(k2g->getConstAccessor());
        }
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const Sample& s = samples[i];
            openvdb::Vec3f g, n;
            float lv = 0, mv = 0, kv = 0, k1v = 0, k2v = 0;
            bool ok = ga.probeValue(s.ijk, g) && na.probeValue(s.ijk, n);
            if (curvatures)
                ok = ok && la->probeValue(s.ijk, lv) && ma->probeValue(s.ijk, mv) && ka->probeValue(s.ijk, kv)
                     && k1a->probeValue(s.ijk, k1v) && k2a->probeValue(s.ijk, k2v);
            if (!ok) {
                missing[i] = 1;
                continue;
            }
            Errors& e = errs[i];
            const glm::dvec3 gd(g.x(), g.y(), g.z()), nd(n.x(), n.y(), n.z());
            e[std::size_t(Quantity::NormalAngle)] = angleBetween(nd, s.exact.n);
            e[std::size_t(Quantity::GradientNorm)] = std::abs(glm::length(gd) - 1.0);
            if (curvatures) {
                double k1, k2, H, K;
                offsetCurvatures(s.exact, s.exact.d, k1, k2, H, K);
                e[std::size_t(Quantity::MeanCurvature)] = std::abs(double(mv) - H);
                e[std::size_t(Quantity::GaussianCurvature)] = std::abs(double(kv) - K);
                e[std::size_t(Quantity::Principal)] = std::max(std::abs(double(k1v) - k1), std::abs(double(k2v) - k2));
                e[std::size_t(Quantity::LaplacianH)] = std::abs(0.5 * double(lv) - H);
            }
        }
    });
    AccuracyLevel L;
    L.step = h;
    std::vector<Errors> kept;
    kept.reserve(samples.size());
    for (std::size_t i = 0; i < samples.size(); ++i) {
        if (missing[i]) ++L.missing;
        else kept.push_back(errs[i]);
    }
    L.samples = kept.size();
    L.error = reduce(kept);
    L.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return L;
}

// -------------------------------------------------------------------------------------------------
// The function operators at surface points.

AccuracyLevel functionLevel(const SurfaceModel& model, const std::vector<Exact>& points, bool algebraic, double eps)
{
    const auto t0 = std::chrono::steady_clock::now();
    const Field f = algebraic ? Field([&](const glm::dvec3& p) { return model.algebraic(p); })
                              : Field([&](const glm::dvec3& p) { return model.distance(p); });
    std::vector<Errors> errs(points.size(), nanErrors());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 16), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const Exact& x = points[i];
            const FdCurvature c = fdCurvature(f, x.closest, eps);
            Errors& e = errs[i];
            const double H = 0.5 * (x.k1 + x.k2), K = x.k1 * x.k2;
            e[std::size_t(Quantity::NormalAngle)] = angleBetween(c.normal, x.n);
            if (!algebraic) e[std::size_t(Quantity::GradientNorm)] = std::abs(glm::length(c.gradient) - 1.0);
            e[std::size_t(Quantity::MeanCurvature)] = std::abs(c.H - H);
            e[std::size_t(Quantity::GaussianCurvature)] = std::abs(c.K - K);
            e[std::size_t(Quantity::Principal)] = std::max(std::abs(c.k1 - x.k1), std::abs(c.k2 - x.k2));
            e[std::size_t(Quantity::LaplacianH)] = std::abs(c.laplacianH - H);
        }
    });
    AccuracyLevel L;
    L.step = eps;
    L.samples = points.size();
    L.error = reduce(errs);
    L.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return L;
}

void validate(const AccuracySettings& s)
{
    if (s.levels < 1 || s.levels > 8)
        throw InputError("accuracy: the number of levels must be between 1 and 8, got " + std::to_string(s.levels));
    if (!(s.coarsest > 0) || !(s.coarsest <= 0.25))
        throw InputError("accuracy: the coarsest voxel size must be > 0 and <= 0.25 (world units), got "
                         + std::to_string(s.coarsest));
    const double finest = std::ldexp(s.coarsest, -(s.levels - 1));
    if (finest < 1.0 / 1024)
        throw InputError("accuracy: the finest voxel size " + std::to_string(finest)
                         + " is below 1/1024 (fewer levels or a larger --coarsest)");
    if (s.surfaces.empty()) throw InputError("accuracy: no test surface selected");
    if (s.methods.empty()) throw InputError("accuracy: no operator selected");
    if (s.epsilons.empty()) throw InputError("accuracy: no finite-difference step given");
    if (s.levelSetOps && !(s.levelSetOpVoxelSize > 0 && s.levelSetOpVoxelSize <= 0.1))
        throw InputError("accuracy: the level-set operations' voxel size must be > 0 and <= 0.1 (world units), got "
                         + std::to_string(s.levelSetOpVoxelSize));
    if (s.warps && !(s.warpVoxelSize > 0 && s.warpVoxelSize <= 0.05))
        throw InputError("accuracy: the warped shapes' voxel size must be > 0 and <= 0.05 (world units), got "
                         + std::to_string(s.warpVoxelSize));
    for (double e : s.epsilons)
        if (!(e > 0) || !std::isfinite(e))
            throw InputError("accuracy: finite-difference steps must be finite and > 0, got " + std::to_string(e));
    if (s.functionSamples < 1) throw InputError("accuracy: at least one function-operator sample is needed");
}

} // namespace

// -------------------------------------------------------------------------------------------------
// Names.

const char* testSurfaceName(TestSurface s) { return kSurfaceNames[int(s)]; }

std::string describeTestSurface(TestSurface s)
{
    switch (s) {
    case TestSurface::Sphere: return "sphere, radius 1";
    case TestSurface::Ellipsoid: return "ellipsoid, semi-axes 1.2 x 1 x 0.8";
    case TestSurface::EllipticCylinder: return "elliptic cylinder x^2 + y^2/0.8^2 = 1, |z| <= 0.75";
    case TestSurface::EllipticCone: return "elliptic cone x^2 + y^2/0.8^2 = z^2, 1 <= z <= 2";
    case TestSurface::EllipticParaboloid: return "elliptic paraboloid x^2/1.4^2 + y^2/1.2^2 = z, z <= 1";
    case TestSurface::Hyperboloid: return "hyperboloid of one sheet x^2 + y^2/0.8^2 - z^2 = 1, |z| <= 0.8";
    case TestSurface::Torus: return "torus, radii 1.2 and 0.5";
    }
    return "";
}

std::vector<TestSurface> allTestSurfaces()
{
    return {TestSurface::Sphere,      TestSurface::Ellipsoid, TestSurface::EllipticCylinder, TestSurface::EllipticCone,
            TestSurface::EllipticParaboloid, TestSurface::Hyperboloid, TestSurface::Torus};
}

TestSurface parseTestSurface(const std::string& name)
{
    for (TestSurface s : allTestSurfaces())
        if (name == testSurfaceName(s)) return s;
    std::string valid;
    for (TestSurface s : allTestSurfaces()) valid += std::string(valid.empty() ? "" : ", ") + testSurfaceName(s);
    throw InputError("unknown test surface \"" + name + "\" (valid: " + valid + ")");
}

const char* accuracyMethodName(AccuracyMethod m) { return kMethodNames[int(m)]; }

bool isGridMethod(AccuracyMethod m)
{
    return m == AccuracyMethod::Central2 || m == AccuracyMethod::Weno5 || m == AccuracyMethod::Central4;
}

std::vector<AccuracyMethod> allAccuracyMethods()
{
    return {AccuracyMethod::Central2, AccuracyMethod::Weno5, AccuracyMethod::Central4, AccuracyMethod::FdDistance,
            AccuracyMethod::FdAlgebraic};
}

const char* quantityName(Quantity q) { return kQuantityNames[int(q)]; }
const char* quantityUnit(Quantity q) { return kQuantityUnits[int(q)]; }

std::vector<Quantity> allQuantities()
{
    return {Quantity::NormalAngle, Quantity::GradientNorm, Quantity::MeanCurvature, Quantity::GaussianCurvature,
            Quantity::Principal,   Quantity::LaplacianH};
}

const AccuracySeries* AccuracyReport::find(TestSurface s, AccuracyMethod m) const
{
    for (const AccuracySeries& x : series)
        if (x.surface == s && x.method == m) return &x;
    return nullptr;
}

// -------------------------------------------------------------------------------------------------
// The sweep.

AccuracyReport runAccuracy(const AccuracySettings& in)
{
    validate(in);
    const auto t0 = std::chrono::steady_clock::now();
    AccuracyReport report;
    report.settings = in;
    report.settings.interrupted = nullptr;
    // de-duplicate, keeping the first occurrence
    report.settings.surfaces.clear();
    for (TestSurface s : in.surfaces) pushUnique(report.settings.surfaces, s);
    report.settings.methods.clear();
    for (AccuracyMethod m : in.methods) pushUnique(report.settings.methods, m);
    const AccuracySettings& S = report.settings;
    auto poll = [&] {
        if (in.interrupted && in.interrupted()) throw Interrupted();
    };
    for (int l = 0; l < S.levels; ++l) report.voxelSizes.push_back(std::ldexp(S.coarsest, -l));

    bool anyGrid = false;
    for (AccuracyMethod m : S.methods) anyGrid = anyGrid || isGridMethod(m);

    for (TestSurface surface : S.surfaces) {
        const SurfaceModel model(surface);
        std::vector<AccuracySeries> local;
        for (AccuracyMethod m : S.methods) local.push_back({surface, m, {}});
        std::vector<Exact> surfacePoints;
        const int gridLevels = anyGrid ? S.levels : 1; // the coarsest grid also seeds the fd points
        for (int l = 0; l < gridLevels; ++l) {
            poll();
            const double h = report.voxelSizes[std::size_t(l)];
            RasterSettings rs;
            rs.voxelSize = h;
            rs.halfWidth = kHalfWidth;
            rs.domain = model.domain(h);
            rs.interrupted = in.interrupted;
            const openvdb::FloatGrid::Ptr phi = rasterize(model.primitive(), rs);
            const std::vector<Sample> samples = collectSamples(*phi, model, h);
            if (samples.empty())
                throw Error(std::string("accuracy: no sample voxels on ") + testSurfaceName(surface) + " at h = "
                            + std::to_string(h));
            if (l == 0) {
                const std::size_t stride = (samples.size() + S.functionSamples - 1) / S.functionSamples;
                for (std::size_t i = 0; i < samples.size(); i += stride) {
                    // the exact answer at the closest point itself (d = 0 up to rounding)
                    Exact e = samples[i].exact;
                    e.d = 0;
                    surfacePoints.push_back(e);
                }
            }
            for (std::size_t mi = 0; mi < S.methods.size(); ++mi)
                if (isGridMethod(S.methods[mi])) {
                    poll();
                    local[mi].levels.push_back(gridLevel(*phi, samples, S.methods[mi], h, in.interrupted));
                }
        }
        for (std::size_t mi = 0; mi < S.methods.size(); ++mi) {
            const AccuracyMethod m = S.methods[mi];
            if (isGridMethod(m)) continue;
            for (double eps : S.epsilons) {
                poll();
                local[mi].levels.push_back(functionLevel(model, surfacePoints, m == AccuracyMethod::FdAlgebraic, eps));
            }
        }
        for (AccuracySeries& s : local) {
            fillOrders(s);
            report.series.push_back(std::move(s));
        }
    }
    if (S.levelSetOps) {
        poll();
        report.levelSetOps = measureLevelSetOpAccuracy(S.levelSetOpVoxelSize);
    }
    if (S.warps) {
        poll();
        report.warps = measureWarpAccuracy(S.warpVoxelSize);
    }
    report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return report;
}

} // namespace lskit

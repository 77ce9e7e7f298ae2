// Differential operators on narrow-band level sets (see lskit/operators.h).
//
// One pass over φ's leaves, in parallel, computes every asked operator at once. Per leaf:
//  1. gather φ's values and active states on the leaf padded by the stencil radius into a dense
//     block (one probe per neighbouring leaf, no per-voxel tree traversal);
//  2. for each active voxel, test that every offset of the scheme's support is active (the
//     topology rule of operators.h), else leave the voxel inactive with value 0;
//  3. evaluate the derivatives: OpenVDB's stencils for Central2 / Weno5, lskit's own 4th-order
//     differences of the dense block (in double) for Central4.
// Each voxel's value depends only on φ, never on the order of work, so results are bitwise the
// same for every thread count.
#include "lskit/operators.h"

#include "lskit/error.h"

#include <openvdb/math/Stencils.h>
#include <openvdb/tools/Prune.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <sstream>
#include <stdexcept>

namespace lskit {

namespace {

using openvdb::Coord;
using openvdb::FloatGrid;
using openvdb::FloatTree;
using openvdb::Vec3d;
using openvdb::Vec3f;
using openvdb::Vec3fGrid;
using openvdb::Vec3fTree;
using FloatLeaf = FloatTree::LeafNodeType;
using Vec3fLeaf = Vec3fTree::LeafNodeType;

struct OpInfo {
    Operator op;
    const char* name;
};
constexpr OpInfo kOps[] = {
    {Operator::Gradient, "gradient"},
    {Operator::Normal, "normal"},
    {Operator::Laplacian, "laplacian"},
    {Operator::MeanCurvature, "mean_curvature"},
    {Operator::GaussianCurvature, "gaussian_curvature"},
    {Operator::K1, "k1"},
    {Operator::K2, "k2"},
};

std::string validNames()
{
    std::string s;
    for (const auto& o : kOps) s += std::string(s.empty() ? "" : ", ") + o.name;
    return s;
}

std::string trim(const std::string& s)
{
    const auto b = s.find_first_not_of(" \t");
    if (b == std::string::npos) return {};
    const auto e = s.find_last_not_of(" \t");
    return s.substr(b, e - b + 1);
}

const char* schemeName(Scheme s)
{
    switch (s) {
    case Scheme::Central2: return "central2";
    case Scheme::Weno5: return "weno5";
    case Scheme::Central4: return "central4";
    }
    return "?";
}

/// The support of a scheme: offsets (besides the centre) every operator of that scheme may read.
/// Central2: the 18 face and edge neighbours (CurvatureStencil's 19-point stencil).
/// Weno5: the axes up to ±3 (WenoStencil) plus the edge neighbours (its curvatures and Laplacian
/// are Central2's). Central4: the axes up to ±2 and, in each coordinate plane, the offsets
/// (±1,±1), (±2,±1), (±1,±2) of the mixed derivatives.
std::vector<Coord> supportOffsets(Scheme scheme)
{
    std::vector<Coord> out;
    auto axes = [&](int r) {
        for (int a = 1; a <= r; ++a)
            for (int axis = 0; axis < 3; ++axis)
                for (int sg : {-1, 1}) {
                    Coord c(0, 0, 0);
                    c[axis] = sg * a;
                    out.push_back(c);
                }
    };
    auto planes = [&](int a, int b) {
        const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
        for (const auto& pq : pairs)
            for (int sa : {-1, 1})
                for (int sb : {-1, 1}) {
                    Coord c(0, 0, 0);
                    c[pq[0]] = sa * a;
                    c[pq[1]] = sb * b;
                    out.push_back(c);
                }
    };
    switch (scheme) {
    case Scheme::Central2:
        axes(1);
        planes(1, 1);
        break;
    case Scheme::Weno5:
        axes(3);
        planes(1, 1);
        break;
    case Scheme::Central4:
        axes(2);
        planes(1, 1);
        planes(2, 1);
        planes(1, 2);
        break;
    }
    return out;
}

/// φ's values and active states on one leaf padded by `pad` voxels on every side, as dense
/// arrays indexed ((x + pad)·N + (y + pad))·N + (z + pad), N = 8 + 2·pad, x, y, z ∈ [−pad, 8 + pad).
class Block {
public:
    explicit Block(int pad) : mPad(pad), mN(FloatLeaf::DIM + 2 * pad), mV(std::size_t(mN) * mN * mN), mOn(mV.size())
    {
    }
    int n() const { return mN; }
    int index(int x, int y, int z) const { return ((x + mPad) * mN + (y + mPad)) * mN + (z + mPad); }
    int delta(const Coord& d) const { return (d.x() * mN + d.y()) * mN + d.z(); }
    float value(int i) const { return mV[std::size_t(i)]; }
    bool on(int i) const { return mOn[std::size_t(i)] != 0; }

    template<class Accessor>
    void gather(Accessor& acc, const Coord& origin)
    {
        const int D = int(FloatLeaf::DIM);
        for (int nx = -1; nx <= 1; ++nx)
            for (int ny = -1; ny <= 1; ++ny)
                for (int nz = -1; nz <= 1; ++nz) {
                    if (mPad == 0 && (nx || ny || nz)) continue;
                    int lo[3], hi[3];
                    const int nn[3] = {nx, ny, nz};
                    for (int a = 0; a < 3; ++a) {
                        lo[a] = nn[a] < 0 ? -mPad : nn[a] == 0 ? 0 : D;
                        hi[a] = nn[a] < 0 ? 0 : nn[a] == 0 ? D : D + mPad;
                    }
                    const Coord nOrigin = origin.offsetBy(D * nx, D * ny, D * nz);
                    if (const FloatLeaf* leaf = acc.probeConstLeaf(nOrigin)) {
                        const auto& mask = leaf->valueMask();
                        for (int x = lo[0]; x < hi[0]; ++x)
                            for (int y = lo[1]; y < hi[1]; ++y) {
                                int i = index(x, y, lo[2]);
                                for (int z = lo[2]; z < hi[2]; ++z, ++i) {
                                    const openvdb::Index off =
                                        FloatLeaf::coordToOffset(origin.offsetBy(x, y, z));
                                    mV[std::size_t(i)] = leaf->getValue(off);
                                    mOn[std::size_t(i)] = mask.isOn(off) ? 1 : 0;
                                }
                            }
                    } else {
                        // A tile (or background) covers the whole neighbouring leaf's extent.
                        const float v = acc.getValue(nOrigin);
                        const std::uint8_t o = acc.isValueOn(nOrigin) ? 1 : 0;
                        for (int x = lo[0]; x < hi[0]; ++x)
                            for (int y = lo[1]; y < hi[1]; ++y) {
                                int i = index(x, y, lo[2]);
                                for (int z = lo[2]; z < hi[2]; ++z, ++i) {
                                    mV[std::size_t(i)] = v;
                                    mOn[std::size_t(i)] = o;
                                }
                            }
                    }
                }
    }

private:
    int mPad, mN;
    std::vector<float> mV;
    std::vector<std::uint8_t> mOn;
};

/// What a voxel's derivatives give, in world units.
struct Values {
    Vec3d grad{0.0}; ///< ∇φ
    double lap = 0;  ///< ∇²φ
    double H = 0, K = 0;
};

/// Mean and Gaussian curvature from the gradient g and Hessian h of φ (any consistent units;
/// Goldman 2005 with H = ½∇·n): H = (|g|² tr h − gᵀhg) / (2|g|³), K = gᵀ adj(h) g / |g|⁴.
/// Returns false (and leaves H, K at 0) where |g| vanishes.
bool curvaturesFromDerivatives(const double g[3], const double h[3][3], double& H, double& K)
{
    const double gx = g[0], gy = g[1], gz = g[2];
    const double n2 = gx * gx + gy * gy + gz * gz;
    if (!(n2 > 1e-12)) return false;
    const double hxx = h[0][0], hyy = h[1][1], hzz = h[2][2], hxy = h[0][1], hxz = h[0][2], hyz = h[1][2];
    const double gHg = gx * gx * hxx + gy * gy * hyy + gz * gz * hzz + 2 * (gx * gy * hxy + gx * gz * hxz + gy * gz * hyz);
    const double n = std::sqrt(n2);
    H = (n2 * (hxx + hyy + hzz) - gHg) / (2 * n2 * n);
    const double axx = hyy * hzz - hyz * hyz, ayy = hxx * hzz - hxz * hxz, azz = hxx * hyy - hxy * hxy;
    const double axy = hxz * hyz - hxy * hzz, axz = hxy * hyz - hxz * hyy, ayz = hxy * hxz - hyz * hxx;
    const double gAg =
        gx * gx * axx + gy * gy * ayy + gz * gz * azz + 2 * (gx * gy * axy + gx * gz * axz + gy * gz * ayz);
    K = gAg / (n2 * n2);
    return true;
}

/// An output grid being filled: its tree and its leaves in φ's leaf order.
struct Slot {
    Operator op;
    FloatTree::Ptr ftree;
    Vec3fTree::Ptr vtree;
    std::vector<FloatLeaf*> fleaves;
    std::vector<Vec3fLeaf*> vleaves;
};

bool isVector(Operator op) { return op == Operator::Gradient || op == Operator::Normal; }

void checkInput(const FloatGrid& phi)
{
    const std::string name = phi.getName().empty() ? std::string("(unnamed)") : "\"" + phi.getName() + "\"";
    if (phi.getGridClass() != openvdb::GRID_LEVEL_SET)
        throw InputError("grid " + name + " is not a level set (grid class "
                         + openvdb::GridBase::gridClassToString(phi.getGridClass())
                         + "); differential operators need a signed-distance level set");
    if (phi.activeVoxelCount() == 0) throw InputError("level set " + name + " is empty (no active voxels)");
    if (!phi.transform().isLinear() || !phi.transform().baseMap()->hasUniformScale())
        throw InputError("level set " + name + " has a non-uniform or non-linear transform ("
                         + phi.transform().mapType() + "); operators need cubic voxels");
}

openvdb::GridPtrVec run(const FloatGrid& phiIn, const std::vector<Operator>& ops, const OperatorSettings& settings)
{
    checkInput(phiIn);
    if (ops.empty()) return {};
    // Narrow-band level sets have no active tiles; if one does, work on a voxelized copy so that
    // every active value lives in a leaf.
    FloatGrid::ConstPtr holder;
    const FloatGrid* phiPtr = &phiIn;
    if (phiIn.tree().hasActiveTiles()) {
        FloatGrid::Ptr copy = phiIn.deepCopy();
        copy->tree().voxelizeActiveTiles();
        holder = copy;
        phiPtr = copy.get();
    }
    const FloatGrid& phi = *phiPtr;
    const Scheme scheme = settings.scheme;
    const double h = phi.voxelSize()[0];
    const openvdb::math::MapBase::ConstPtr map = phi.transform().baseMap();

    bool wantGrad = false, wantLap = false, wantCurv = false;
    for (Operator op : ops) {
        wantGrad = wantGrad || isVector(op);
        wantLap = wantLap || op == Operator::Laplacian;
        wantCurv = wantCurv || (!isVector(op) && op != Operator::Laplacian);
    }

    // Output trees: φ's topology with value 0; voxels are switched off where the stencil does
    // not fit.
    std::vector<const FloatLeaf*> phiLeaves;
    phiLeaves.reserve(phi.tree().leafCount());
    phi.tree().getNodes(phiLeaves);
    std::vector<Slot> slots(ops.size());
    for (std::size_t s = 0; s < ops.size(); ++s) {
        Slot& slot = slots[s];
        slot.op = ops[s];
        if (isVector(ops[s])) {
            slot.vtree = std::make_shared<Vec3fTree>(phi.tree(), Vec3f(0.0f), openvdb::TopologyCopy());
            slot.vleaves.reserve(phiLeaves.size());
            slot.vtree->getNodes(slot.vleaves);
            if (slot.vleaves.size() != phiLeaves.size()) throw std::logic_error("operators: leaf count mismatch");
        } else {
            slot.ftree = std::make_shared<FloatTree>(phi.tree(), 0.0f, openvdb::TopologyCopy());
            slot.fleaves.reserve(phiLeaves.size());
            slot.ftree->getNodes(slot.fleaves);
            if (slot.fleaves.size() != phiLeaves.size()) throw std::logic_error("operators: leaf count mismatch");
        }
    }

    const int pad = stencilRadius(scheme);
    const std::vector<Coord> support = supportOffsets(scheme);

    auto body = [&](const tbb::blocked_range<std::size_t>& range) {
        Block block(pad);
        std::vector<int> deltas;
        for (const Coord& c : support) deltas.push_back(block.delta(c));
        FloatGrid::ConstAccessor acc = phi.getConstAccessor();
        // OpenVDB stencils (each holds its own accessor); created only when used.
        std::unique_ptr<openvdb::math::CurvatureStencil<FloatGrid>> curv;
        std::unique_ptr<openvdb::math::GradStencil<FloatGrid>> grad;
        std::unique_ptr<openvdb::math::WenoStencil<FloatGrid>> weno;
        if (scheme == Scheme::Central2) {
            if (wantCurv) curv = std::make_unique<openvdb::math::CurvatureStencil<FloatGrid>>(phi);
            else grad = std::make_unique<openvdb::math::GradStencil<FloatGrid>>(phi);
        } else if (scheme == Scheme::Weno5) {
            if (wantCurv || wantLap) curv = std::make_unique<openvdb::math::CurvatureStencil<FloatGrid>>(phi);
            if (wantGrad) weno = std::make_unique<openvdb::math::WenoStencil<FloatGrid>>(phi);
        }
        const int N = block.n();
        const int dx1 = N * N, dy1 = N, dz1 = 1;

        for (std::size_t li = range.begin(); li != range.end(); ++li) {
            const FloatLeaf& leaf = *phiLeaves[li];
            const Coord origin = leaf.origin();
            for (const Slot& s : slots) {
                const Coord o = s.ftree ? s.fleaves[li]->origin() : s.vleaves[li]->origin();
                if (o != origin) throw std::logic_error("operators: leaf order mismatch");
            }
            block.gather(acc, origin);
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const openvdb::Index off = it.pos();
                const Coord ijk = it.getCoord();
                const int p = block.index(ijk.x() - origin.x(), ijk.y() - origin.y(), ijk.z() - origin.z());
                bool fits = true;
                for (int d : deltas)
                    if (!block.on(p + d)) {
                        fits = false;
                        break;
                    }
                if (!fits) {
                    for (Slot& s : slots) {
                        if (s.ftree) s.fleaves[li]->setValueOff(off, 0.0f);
                        else s.vleaves[li]->setValueOff(off, Vec3f(0.0f));
                    }
                    continue;
                }

                Values v;
                if (scheme == Scheme::Central4) {
                    auto at = [&](int d) { return double(block.value(p + d)); };
                    const double c0 = at(0);
                    const int step[3] = {dx1, dy1, dz1};
                    double g[3], hs[3][3];
                    for (int a = 0; a < 3; ++a) {
                        const int s = step[a];
                        const double m2 = at(-2 * s), m1 = at(-s), p1 = at(s), p2 = at(2 * s);
                        g[a] = (m2 - 8 * m1 + 8 * p1 - p2) / 12.0;
                        hs[a][a] = (-m2 + 16 * m1 - 30 * c0 + 16 * p1 - p2) / 12.0;
                    }
                    // Mixed derivatives: with S(a,b) = φ(a,b) − φ(a,−b) − φ(−a,b) + φ(−a,−b) in
                    // the plane of two axes, (10·S(1,1) − S(2,1) − S(1,2)) / 24 = φ_uv + O(h⁴):
                    // the h² terms (∝ a³b φ_uuuv + ab³ φ_uvvv) cancel.
                    const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
                    for (const auto& pq : pairs) {
                        const int su = step[pq[0]], sv = step[pq[1]];
                        auto S = [&](int a, int b) {
                            return at(a * su + b * sv) - at(a * su - b * sv) - at(-a * su + b * sv)
                                   + at(-a * su - b * sv);
                        };
                        const double m = (10 * S(1, 1) - S(2, 1) - S(1, 2)) / 24.0;
                        hs[pq[0]][pq[1]] = hs[pq[1]][pq[0]] = m;
                    }
                    if (wantGrad) v.grad = map->applyIJT(Vec3d(g[0], g[1], g[2]));
                    v.lap = (hs[0][0] + hs[1][1] + hs[2][2]) / (h * h);
                    double Hi = 0, Ki = 0;
                    if (curvaturesFromDerivatives(g, hs, Hi, Ki)) {
                        v.H = Hi / h;
                        v.K = Ki / (h * h);
                    }
                } else {
                    if (curv) {
                        curv->moveTo(ijk);
                        if (wantCurv) {
                            float Hf = 0, Kf = 0;
                            curv->curvatures(Hf, Kf);
                            v.H = Hf;
                            v.K = Kf;
                        }
                        v.lap = curv->laplacian();
                        if (wantGrad && scheme == Scheme::Central2) v.grad = map->applyIJT(Vec3d(curv->gradient()) * h);
                    } else if (grad) {
                        grad->moveTo(ijk);
                        v.lap = grad->laplacian();
                        v.grad = map->applyIJT(Vec3d(grad->gradient()) * h);
                    }
                    if (weno) {
                        weno->moveTo(ijk);
                        // Upwind along the characteristics of the distance field, which leave
                        // the surface: along +∇φ outside (φ > 0), along −∇φ inside.
                        const Vec3f c = weno->gradient();
                        const Vec3f dir = weno->getValue(0) > 0.0f ? c : -c;
                        v.grad = map->applyIJT(Vec3d(weno->gradient(dir)) * h);
                    }
                }

                const double disc = std::sqrt(std::max(v.H * v.H - v.K, 0.0));
                for (Slot& s : slots) {
                    switch (s.op) {
                    case Operator::Gradient: s.vleaves[li]->setValueOnly(off, Vec3f(v.grad)); break;
                    case Operator::Normal: {
                        const double len = v.grad.length();
                        s.vleaves[li]->setValueOnly(off, len > 0 ? Vec3f(v.grad / len) : Vec3f(0.0f));
                        break;
                    }
                    case Operator::Laplacian: s.fleaves[li]->setValueOnly(off, float(v.lap)); break;
                    case Operator::MeanCurvature: s.fleaves[li]->setValueOnly(off, float(v.H)); break;
                    case Operator::GaussianCurvature: s.fleaves[li]->setValueOnly(off, float(v.K)); break;
                    case Operator::K1: s.fleaves[li]->setValueOnly(off, float(v.H + disc)); break;
                    case Operator::K2: s.fleaves[li]->setValueOnly(off, float(v.H - disc)); break;
                    }
                }
            }
        }
    };

    // Batches of leaves, so the interrupt hook is polled on the calling thread only.
    const std::size_t batch = 2048;
    for (std::size_t b = 0; b < phiLeaves.size(); b += batch) {
        if (settings.interrupted && settings.interrupted()) throw Interrupted();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(b, std::min(b + batch, phiLeaves.size()), 8), body);
    }
    if (settings.interrupted && settings.interrupted()) throw Interrupted();

    openvdb::GridPtrVec out;
    for (Slot& s : slots) {
        openvdb::GridBase::Ptr g;
        if (s.vtree) {
            openvdb::tools::pruneInactive(*s.vtree);
            auto vg = Vec3fGrid::create(s.vtree);
            vg->setVectorType(s.op == Operator::Gradient ? openvdb::VEC_COVARIANT : openvdb::VEC_COVARIANT_NORMALIZE);
            g = vg;
        } else {
            openvdb::tools::pruneInactive(*s.ftree);
            g = FloatGrid::create(s.ftree);
        }
        g->setName(operatorName(s.op));
        g->setGridClass(openvdb::GRID_UNKNOWN);
        g->setTransform(phi.transform().copy());
        g->insertMeta("lskit_operator_scheme", openvdb::StringMetadata(schemeName(scheme)));
        g->insertMeta("lskit_source_grid", openvdb::StringMetadata(phiIn.getName()));
        out.push_back(g);
    }
    return out;
}

} // namespace

const char* operatorName(Operator op)
{
    for (const auto& o : kOps)
        if (o.op == op) return o.name;
    return "?";
}

Operator parseOperator(const std::string& name)
{
    const std::string t = trim(name);
    for (const auto& o : kOps)
        if (t == o.name) return o.op;
    throw InputError("unknown grid \"" + name + "\"; known: " + validNames() + " (or all)");
}

std::vector<Operator> parseOperatorList(const std::string& list)
{
    if (trim(list) == "all") return allOperators();
    std::vector<Operator> out;
    std::stringstream ss(list);
    std::string word;
    bool any = false;
    while (std::getline(ss, word, ',')) {
        any = true;
        if (trim(word).empty())
            throw InputError("empty name in the grid list \"" + list + "\"; known: " + validNames() + " (or all)");
        const Operator op = parseOperator(word);
        if (std::find(out.begin(), out.end(), op) == out.end()) out.push_back(op);
    }
    if (!any || list.back() == ',')
        throw InputError("empty name in the grid list \"" + list + "\"; known: " + validNames() + " (or all)");
    return out;
}

std::vector<Operator> allOperators()
{
    std::vector<Operator> out;
    for (const auto& o : kOps) out.push_back(o.op);
    return out;
}

int stencilRadius(Scheme scheme)
{
    switch (scheme) {
    case Scheme::Central2: return 1;
    case Scheme::Weno5: return 3;
    case Scheme::Central4: return 2;
    }
    return 1;
}

openvdb::GridBase::Ptr computeOperator(const openvdb::FloatGrid& phi, Operator op, const OperatorSettings& settings)
{
    return run(phi, {op}, settings).at(0);
}

openvdb::GridPtrVec computeOperators(const openvdb::FloatGrid& phi, const std::vector<Operator>& ops,
                                     const OperatorSettings& settings)
{
    return run(phi, ops, settings);
}

} // namespace lskit

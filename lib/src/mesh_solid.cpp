// SPDX-License-Identifier: Apache-2.0
// Polygon meshes as scene shapes, through openvdb::tools::meshToLevelSet.
#include "lskit/mesh_solid.h"

#include "lskit/error.h"
#include "lskit/rasterize.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/util/NullInterrupter.h>

#include <cmath>
#include <mutex>
#include <sstream>

namespace lskit {

struct MeshSolid::Data {
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    std::vector<openvdb::Vec4I> quads;
    bool unsignedField = false;
    double sampleVoxelSize = 0;
    std::string source;
    Bounds bounds;
    // The sampled level set behind distance(), built on first use.
    mutable std::once_flag sampleOnce;
    mutable openvdb::FloatGrid::Ptr sample;
};

namespace {

/// OpenVDB's interrupter interface over lskit's polling callback.
struct PollInterrupter : openvdb::util::NullInterrupter {
    const std::function<bool()>* poll;
    explicit PollInterrupter(const std::function<bool()>* p) : poll(p) {}
    bool wasInterrupted(int = -1) override { return *poll && (*poll)(); }
};

openvdb::FloatGrid::Ptr meshGrid(const MeshSolid::Data& d, double voxelSize, double halfWidth,
                                 const std::function<bool()>& interrupted)
{
    const openvdb::math::Transform::Ptr xform = voxelTransform(voxelSize);
    // meshToVolume takes index-space points.
    std::vector<openvdb::Vec3s> index(d.points.size());
    for (std::size_t i = 0; i < d.points.size(); ++i)
        index[i] = openvdb::Vec3s(xform->worldToIndex(openvdb::Vec3d(d.points[i])));
    // One adapter type for every mesh: triangles become quads whose last index is INVALID_IDX,
    // which meshToVolume treats as triangles. A second adapter type (Vec3I for triangle-only
    // meshes) would be a second meshToVolume for the same voxels.
    std::vector<openvdb::Vec4I> polys;
    polys.reserve(d.triangles.size() + d.quads.size());
    for (const auto& t : d.triangles) polys.emplace_back(t[0], t[1], t[2], openvdb::util::INVALID_IDX);
    polys.insert(polys.end(), d.quads.begin(), d.quads.end());
    openvdb::tools::QuadAndTriangleDataAdapter<openvdb::Vec3s, openvdb::Vec4I> mesh(index, polys);
    PollInterrupter poll(&interrupted);
    // Called through the base class (its methods are virtual), so that this is the
    // meshToVolume<FloatGrid, QuadAndTriangleDataAdapter<Vec3s, Vec4I>, NullInterrupter> that
    // libopenvdb instantiates (MeshToVolume.h declares it extern): this file does not compile
    // OpenVDB's mesher again, about a minute of build time.
    openvdb::util::NullInterrupter& interrupter = poll;
    const float w = float(halfWidth);
    const int flags = d.unsignedField ? openvdb::tools::UNSIGNED_DISTANCE_FIELD : 0;
    openvdb::FloatGrid::Ptr g = openvdb::tools::meshToVolume<openvdb::FloatGrid>(interrupter, mesh, *xform, w, w, flags);
    if (interrupted && interrupted()) throw Interrupted();
    // The same background as every other lskit grid of this band (CSG needs equal bands).
    if (!d.unsignedField) openvdb::tools::changeLevelSetBackground(g->tree(), bandBackground(voxelSize, halfWidth));
    g->setTransform(xform);
    g->setGridClass(d.unsignedField ? openvdb::GRID_UNKNOWN : openvdb::GRID_LEVEL_SET);
    return g;
}

} // namespace

MeshSolid::MeshSolid(const Mesh& mesh, bool unsignedField, double sampleVoxelSize, std::string source)
{
    auto d = std::make_shared<Data>();
    d->unsignedField = unsignedField;
    d->sampleVoxelSize = sampleVoxelSize;
    d->source = std::move(source);
    if (mesh.points.empty() || mesh.faceCount() == 0)
        throw InvalidShape("mesh " + d->source + " has no faces");
    if (!(sampleVoxelSize > 0)) throw InvalidShape("mesh voxel size must be > 0");
    for (const auto& p : mesh.points) {
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
            throw InvalidShape("mesh " + d->source + " has a non-finite vertex coordinate");
        d->bounds.min = glm::min(d->bounds.min, glm::dvec3(p[0], p[1], p[2]));
        d->bounds.max = glm::max(d->bounds.max, glm::dvec3(p[0], p[1], p[2]));
    }
    mesh.validate();
    if (!unsignedField) {
        const ManifoldReport r = checkClosedManifold(mesh);
        if (r.boundaryEdges || r.nonManifoldEdges || r.degenerateFaces) {
            std::ostringstream os;
            os << "mesh " << d->source << " is not closed: " << r.boundaryEdges << " boundary edge(s), "
               << r.nonManifoldEdges << " edge(s) shared by more than two faces, " << r.degenerateFaces
               << " degenerate face(s); a level set needs an inside (use \"unsigned\": true for an open surface)";
            throw InvalidShape(os.str());
        }
    }
    // OpenVDB's mesher adapters take its own vector types: convert once, here.
    d->points.reserve(mesh.points.size());
    for (const glm::vec3& p : mesh.points) d->points.push_back(toVdb(p));
    d->triangles.reserve(mesh.triangles.size());
    for (const glm::uvec3& t : mesh.triangles) d->triangles.emplace_back(t.x, t.y, t.z);
    d->quads.reserve(mesh.quads.size());
    for (const glm::uvec4& q : mesh.quads) d->quads.emplace_back(q.x, q.y, q.z, q.w);
    mData = std::move(d);
}

bool MeshSolid::isUnsigned() const { return mData->unsignedField; }
const std::string& MeshSolid::source() const { return mData->source; }
std::size_t MeshSolid::pointCount() const { return mData->points.size(); }
std::size_t MeshSolid::faceCount() const { return mData->triangles.size() + mData->quads.size(); }
Bounds MeshSolid::bounds() const { return mData->bounds; }

double MeshSolid::surfaceArea() const
{
    const Data& d = *mData;
    auto tri = [&](unsigned a, unsigned b, unsigned c) {
        const openvdb::Vec3d pa(d.points[a]), pb(d.points[b]), pc(d.points[c]);
        return 0.5 * (pb - pa).cross(pc - pa).length();
    };
    double area = 0;
    for (const auto& t : d.triangles) area += tri(t[0], t[1], t[2]);
    for (const auto& q : d.quads) area += tri(q[0], q[1], q[2]) + tri(q[0], q[2], q[3]);
    return area;
}

double MeshSolid::distance(const glm::dvec3& world) const
{
    const Data& d = *mData;
    std::call_once(d.sampleOnce, [&d]() { d.sample = meshGrid(d, d.sampleVoxelSize, kSampleBand, {}); });
    const openvdb::Vec3d ijk = d.sample->transform().worldToIndex(openvdb::Vec3d(world.x, world.y, world.z));
    const openvdb::FloatGrid::ConstAccessor acc = d.sample->getConstAccessor();
    const double v = openvdb::tools::BoxSampler::sample(acc, ijk);
    const double band = kSampleBand * d.sampleVoxelSize;
    if (std::abs(v) < band * 0.999) return v;
    // Outside the sampled band: at least the band, and at least the distance to the vertex box.
    const glm::dvec3 q = glm::max(d.bounds.min - world, glm::max(world - d.bounds.max, glm::dvec3(0.0)));
    return std::copysign(std::max(band, glm::length(q)), v);
}

openvdb::FloatGrid::Ptr MeshSolid::rasterize(const RasterSettings& settings) const
{
    openvdb::FloatGrid::Ptr g = meshGrid(*mData, settings.voxelSize, settings.halfWidth, settings.interrupted);
    const Bounds& dom = settings.domain;
    const Bounds& b = mData->bounds;
    const bool inside = dom.min.x <= b.min.x && dom.min.y <= b.min.y && dom.min.z <= b.min.z &&
                        dom.max.x >= b.max.x && dom.max.y >= b.max.y && dom.max.z >= b.max.z;
    if (!inside && !dom.isEmpty()) {
        // Keep the band inside the domain only (as the analytic rasterizer does). Voxels are
        // deactivated rather than cut away so that the sign of interior tiles survives.
        const openvdb::math::Transform& xf = g->transform();
        const float bg = g->background();
        for (auto it = g->tree().beginValueOn(); it; ++it) {
            const openvdb::Vec3d w = xf.indexToWorld(it.getCoord());
            if (w.x() < dom.min.x || w.y() < dom.min.y || w.z() < dom.min.z || w.x() > dom.max.x ||
                w.y() > dom.max.y || w.z() > dom.max.z)
            {
                it.setValue(*it < 0 ? -bg : bg);
                it.setActiveState(false);
            }
        }
        openvdb::tools::pruneLevelSet(g->tree());
    }
    return g;
}

} // namespace lskit

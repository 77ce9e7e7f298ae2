// SPDX-License-Identifier: Apache-2.0
#include "lskit/glyphs.h"

#include "lskit/error.h"

#include <openvdb/tools/Interpolation.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <tuple>

namespace lskit {

namespace {

struct Candidate {
    openvdb::Coord cube, voxel;
    float score; // |φ|
    bool operator<(const Candidate& o) const
    {
        if (cube != o.cube) return cube < o.cube;
        if (score != o.score) return score < o.score;
        return voxel < o.voxel;
    }
};

int cubeOf(int i, double spacing) { return int(std::floor(double(i) / spacing)); }

} // namespace

std::vector<GlyphSample> surfaceSamples(const openvdb::FloatGrid& phi, double spacing,
                                        const std::function<bool()>& interrupted)
{
    if (!(spacing >= 1)) throw InputError("glyph spacing must be >= 1 voxel, got " + std::to_string(spacing));
    const double h = phi.voxelSize()[0];
    // Every surface point is within half a voxel diagonal of some voxel centre.
    const float near = float(0.5 * std::sqrt(3.0) * h);
    std::vector<const openvdb::FloatTree::LeafNodeType*> leaves;
    phi.tree().getNodes(leaves);
    tbb::enumerable_thread_specific<std::vector<Candidate>> local;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 16), [&](const tbb::blocked_range<std::size_t>& r) {
        auto& out = local.local();
        std::vector<Candidate> inLeaf;
        for (std::size_t li = r.begin(); li != r.end(); ++li) {
            inLeaf.clear();
            for (auto it = leaves[li]->cbeginValueOn(); it; ++it) {
                const float a = std::abs(*it);
                if (!(a <= near)) continue;
                const openvdb::Coord c = it.getCoord();
                const openvdb::Coord cube(cubeOf(c[0], spacing), cubeOf(c[1], spacing), cubeOf(c[2], spacing));
                inLeaf.push_back({cube, c, a});
            }
            std::sort(inLeaf.begin(), inLeaf.end());
            for (std::size_t i = 0; i < inLeaf.size(); ++i)
                if (i == 0 || inLeaf[i].cube != inLeaf[i - 1].cube) out.push_back(inLeaf[i]);
        }
    });
    if (interrupted && interrupted()) throw Interrupted();
    std::vector<Candidate> all;
    for (auto& v : local) all.insert(all.end(), v.begin(), v.end());
    std::sort(all.begin(), all.end());
    all.erase(std::unique(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) { return a.cube == b.cube; }),
              all.end());

    std::vector<GlyphSample> samples(all.size());
    const openvdb::math::Transform& xf = phi.transform();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, all.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
        auto acc = phi.getConstAccessor();
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            openvdb::Vec3d p = xf.indexToWorld(all[i].voxel);
            for (int step = 0; step < 2; ++step) {
                const double d = openvdb::tools::BoxSampler::sample(acc, xf.worldToIndex(p));
                const openvdb::Vec3d g(toVdb(glm::dvec3(levelSetGradient(phi, toGlm(p)))));
                const double g2 = g.lengthSqr();
                if (!(g2 > 0)) break;
                p -= (d / g2) * g;
            }
            samples[i].position = toGlm(p);
            samples[i].vector = glm::dvec3(0.0);
        }
    });
    return samples;
}

void sampleVectors(std::vector<GlyphSample>& samples, const openvdb::Vec3fGrid& field)
{
    const openvdb::math::Transform& xf = field.transform();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
        auto acc = field.getConstAccessor();
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const openvdb::Vec3f v = openvdb::tools::BoxSampler::sample(acc, xf.worldToIndex(toVdb(samples[i].position)));
            samples[i].vector = glm::dvec3(toGlm(v));
        }
    });
}

void sampleGradient(std::vector<GlyphSample>& samples, const openvdb::FloatGrid& phi, bool normalise)
{
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i)
            samples[i].vector = glm::dvec3(normalise ? levelSetNormal(phi, samples[i].position)
                                                      : levelSetGradient(phi, samples[i].position));
    });
}

Mesh arrowMesh(const std::vector<GlyphSample>& samples, const GlyphSettings& s)
{
    if (!(s.length > 0) || !std::isfinite(s.length))
        throw InputError("glyph length must be > 0, got " + std::to_string(s.length));
    if (!(s.shaftRadius > 0 && s.headRadius > s.shaftRadius && s.headLength > 0 && s.headLength < 1))
        throw InputError("glyph proportions need 0 < shaft radius < head radius and 0 < head length < 1");
    constexpr int kSides = 6, kVerts = 3 * kSides + 1;
    std::vector<std::size_t> kept;
    for (std::size_t i = 0; i < samples.size(); ++i) {
        const double len = toVdb(samples[i].vector).length();
        if (len > 0 && std::isfinite(len)) kept.push_back(i);
    }
    Mesh m;
    const std::size_t n = kept.size();
    m.points.resize(n * kVerts);
    m.triangles.resize(n * (kSides - 2 + kSides));
    m.quads.resize(n * 2 * kSides);
    m.colors.assign(m.points.size(), s.color);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t a = r.begin(); a != r.end(); ++a) {
            const GlyphSample& sample = samples[kept[a]];
            const struct {
                openvdb::Vec3d position, vector;
            } g{toVdb(sample.position), toVdb(sample.vector)};
            const double L = s.length * g.vector.length();
            const openvdb::Vec3d d = g.vector.unitSafe();
            // u, w ⟂ d with u × w = d.
            const openvdb::Vec3d ref = std::abs(d[0]) < 0.9 ? openvdb::Vec3d(1, 0, 0) : openvdb::Vec3d(0, 1, 0);
            const openvdb::Vec3d u = ref.cross(d).unitSafe();
            const openvdb::Vec3d w = d.cross(u);
            const double rs = s.shaftRadius * L, rh = s.headRadius * L, zt = (1 - s.headLength) * L;
            const unsigned v0 = unsigned(a * kVerts);
            for (int k = 0; k < kSides; ++k) {
                const double t = 2 * M_PI * k / kSides;
                const openvdb::Vec3d radial = std::cos(t) * u + std::sin(t) * w;
                m.points[v0 + k] = toGlm(openvdb::Vec3f(g.position + rs * radial));                   // base ring
                m.points[v0 + kSides + k] = toGlm(openvdb::Vec3f(g.position + zt * d + rs * radial));   // shaft top
                m.points[v0 + 2 * kSides + k] = toGlm(openvdb::Vec3f(g.position + zt * d + rh * radial)); // head base
            }
            const unsigned apex = v0 + 3 * kSides;
            m.points[apex] = toGlm(openvdb::Vec3f(g.position + L * d));
            auto B = [&](int k) { return v0 + unsigned(k % kSides); };
            auto T = [&](int k) { return v0 + kSides + unsigned(k % kSides); };
            auto H = [&](int k) { return v0 + 2 * kSides + unsigned(k % kSides); };
            std::size_t ti = a * (2 * kSides - 2), qi = a * 2 * kSides;
            for (int k = 1; k + 1 < kSides; ++k) m.triangles[ti++] = glm::uvec3(B(0), B(k + 1), B(k)); // cap, faces −d
            for (int k = 0; k < kSides; ++k) {
                m.quads[qi++] = glm::uvec4(B(k), B(k + 1), T(k + 1), T(k)); // shaft side
                m.quads[qi++] = glm::uvec4(T(k), T(k + 1), H(k + 1), H(k)); // annulus under the head, faces −d
                m.triangles[ti++] = glm::uvec3(H(k), H(k + 1), apex); // head
            }
        }
    });
    return m;
}

Mesh makeGlyphs(const openvdb::FloatGrid& phi, const openvdb::Vec3fGrid* field, const GlyphSettings& settings,
                bool normalise)
{
    std::vector<GlyphSample> samples = surfaceSamples(phi, settings.spacing, settings.interrupted);
    if (field) {
        sampleVectors(samples, *field);
        if (normalise)
            for (auto& g : samples) g.vector = toGlm(toVdb(g.vector).unitSafe());
    } else
        sampleGradient(samples, phi, normalise);
    if (settings.interrupted && settings.interrupted()) throw Interrupted();
    GlyphSettings s = settings;
    if (s.length == 0) s.length = 0.8 * settings.spacing * phi.voxelSize()[0];
    return arrowMesh(samples, s);
}

} // namespace lskit

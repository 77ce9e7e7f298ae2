// SPDX-License-Identifier: Apache-2.0
// bench_particles: spheres from a point file, in-process — lskit's one-pass union of a SphereSet
// against OpenVDB's tools::ParticlesToLevelSet on the same particles, voxel size and band.
//
//   bench_particles POINTS.ply --voxel V [--half-width W] [--radius R] [--repeats N] [--skip-openvdb]
//
// Prints one JSON object: read time, the medians of N timed runs after a warm-up for each side
// (each side's previous grid is freed before its clock starts, so the timed runs reuse freed
// memory and do not time a destruction), the warm-up times (*_cold_s: fresh memory from the
// system, with its page faults, as in a one-shot process), active voxels and grid memory of
// each, and the largest value difference on the voxels active in both. ParticlesToLevelSet skips particles smaller than its minimum radius (1.5 voxels by
// default); the count it skipped is reported, so make the radii ≥ 1.5 voxels for a fair run.
#include "lskit/point_file.h"
#include "lskit/rasterize.h"
#include "lskit/sphere_set.h"
#include "lskit/union_raster.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/ParticlesToLevelSet.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

namespace {

struct Particles {
    using PosType = openvdb::Vec3R;
    const std::vector<lskit::Sphere>* s;
    size_t size() const { return s->size(); }
    void getPos(size_t n, openvdb::Vec3R& p) const
    {
        const auto& c = (*s)[n].center;
        p = openvdb::Vec3R(c.x, c.y, c.z);
    }
    void getPosRad(size_t n, openvdb::Vec3R& p, openvdb::Real& r) const
    {
        getPos(n, p);
        r = (*s)[n].radius;
    }
};

double now()
{
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : (v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]));
}

} // namespace

int main(int argc, char** argv)
{
    std::string path;
    double vs = 0, hw = 3, radius = 0;
    int repeats = 3;
    bool skipVdb = false;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> double {
            if (i + 1 >= argc) {
                std::cerr << "bench_particles: " << a << " needs a value\n";
                std::exit(2);
            }
            return std::atof(argv[++i]);
        };
        if (a == "--voxel") vs = next();
        else if (a == "--half-width") hw = next();
        else if (a == "--radius") radius = next();
        else if (a == "--repeats") repeats = int(next());
        else if (a == "--skip-openvdb") skipVdb = true;
        else if (path.empty()) path = a;
        else {
            std::cerr << "bench_particles: unexpected argument " << a << "\n";
            return 2;
        }
    }
    if (path.empty() || !(vs > 0)) {
        std::cerr << "usage: bench_particles POINTS.ply --voxel V [--half-width W] [--radius R] [--repeats N] "
                     "[--skip-openvdb]\n";
        return 2;
    }
    openvdb::initialize();
    try {
        const double t0 = now();
        const lskit::PointSet pts = lskit::readPointFile(path);
        std::vector<lskit::Sphere> spheres;
        spheres.reserve(pts.positions.size());
        for (std::size_t i = 0; i < pts.positions.size(); ++i)
            spheres.emplace_back(pts.radii.empty() ? radius : pts.radii[i], pts.positions[i]);
        const lskit::PlacedPrimitive set{lskit::SphereSet(std::move(spheres), path), lskit::Affine()};
        const double tRead = now() - t0;
        lskit::RasterSettings rs;
        rs.voxelSize = vs;
        rs.halfWidth = hw;

        openvdb::FloatGrid::Ptr ours, theirs;
        std::vector<double> tl, tv;
        double coldL = 0, coldV = 0; // run 0: fresh memory from the system (page faults), as a one-shot process
        std::size_t skipped = 0;
        const auto& list = *std::get<lskit::SphereSet>(set.primitive).spheres;
        for (int k = 0; k <= repeats; ++k) { // run 0 is the warm-up
            // The previous run's grid is freed before the clock starts, on both sides: the time
            // is that of making a grid, not of destroying one.
            ours.reset();
            double t = now();
            ours = lskit::rasterizeUnion({&set}, rs);
            if (k) tl.push_back(now() - t);
            else coldL = now() - t;
            if (skipVdb) continue;
            theirs.reset();
            t = now();
            theirs = openvdb::createLevelSet<openvdb::FloatGrid>(vs, hw);
            openvdb::tools::ParticlesToLevelSet<openvdb::FloatGrid> raster(*theirs);
            raster.rasterizeSpheres(Particles{&list});
            raster.finalize(true);
            if (k) tv.push_back(now() - t);
            else coldV = now() - t;
            skipped = raster.getMinCount();
        }
        double maxDiff = 0;
        std::size_t common = 0;
        if (theirs) {
            auto acc = theirs->getConstAccessor();
            for (auto it = ours->cbeginValueOn(); it; ++it) {
                if (!acc.isValueOn(it.getCoord())) continue;
                ++common;
                maxDiff = std::max(maxDiff, double(std::abs(*it - acc.getValue(it.getCoord()))));
            }
        }
        std::printf("{\"points\": %zu, \"voxel\": %.9g, \"half_width\": %g, \"read_s\": %.4f, \"repeats\": %d,\n"
                    " \"lskit_s\": %.4f, \"lskit_active\": %llu, \"lskit_mem_bytes\": %llu,\n"
                    " \"openvdb_s\": %.4f, \"openvdb_active\": %llu, \"openvdb_mem_bytes\": %llu, \"openvdb_skipped_small\": %zu,\n"
                    " \"ratio\": %.4f, \"common_active\": %zu, \"max_abs_diff_voxels\": %.4g,\n"
                    " \"lskit_cold_s\": %.4f, \"openvdb_cold_s\": %.4f}\n",
                    list.size(), vs, hw, tRead, repeats, median(tl), (unsigned long long)ours->activeVoxelCount(),
                    (unsigned long long)ours->memUsage(), median(tv),
                    (unsigned long long)(theirs ? theirs->activeVoxelCount() : 0),
                    (unsigned long long)(theirs ? theirs->memUsage() : 0), skipped,
                    tv.empty() ? 0.0 : median(tl) / median(tv), common, maxDiff / vs, coldL, coldV);
    } catch (const std::exception& e) {
        std::cerr << "bench_particles: " << e.what() << "\n";
        return 2;
    }
    return 0;
}

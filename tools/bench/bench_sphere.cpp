// SPDX-License-Identifier: Apache-2.0
// bench_sphere — in-process: lskit's rasterizer vs openvdb::tools::createLevelSetSphere.
//
// Builds a sphere of radius 1 at voxel size 1/N (default N = 512, band ±3 voxels) with both, in
// the same process, alternating the two, and prints the median times, the active voxel counts,
// the largest value difference (in voxels) and the ratio lskit / OpenVDB. Also times the
// ellipsoid (1, 0.7, 0.4) with lskit's exact quadric distance, per active voxel.
//
// Usage: bench_sphere [N=512] [repeats=5] [--json]
#include "lskit/quadric.h"
#include "lskit/rasterize.h"
#include "lskit/vdb_io.h"

#include <openvdb/tools/LevelSetSphere.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <vector>

namespace {

double seconds(const std::function<void()>& f)
{
    const auto t0 = std::chrono::steady_clock::now();
    f();
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
}

} // namespace

int main(int argc, char** argv)
{
    int n = 512, repeats = 5;
    bool json = false;
    std::vector<int> positional;
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--json")) json = true;
        else positional.push_back(std::atoi(argv[i]));
    }
    if (positional.size() > 0) n = positional[0];
    if (positional.size() > 1) repeats = positional[1];
    lskit::initializeOpenVdb();
    const double vs = 1.0 / n;
    lskit::RasterSettings s;
    s.voxelSize = vs;
    s.halfWidth = 3;
    const lskit::PlacedPrimitive sphere{lskit::Sphere(1.0), lskit::Affine()};
    const lskit::PlacedPrimitive ellipsoid{lskit::Quadric::ellipsoid(1.0, 0.7, 0.4), lskit::Affine()};

    openvdb::FloatGrid::Ptr ours, ref, ell;
    // Warm-up (page faults, TBB thread start).
    ours = lskit::rasterize(sphere, s);
    ref = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.f, openvdb::Vec3f(0), float(vs), 3.f);
    std::vector<double> tOurs, tRef, tEll;
    for (int r = 0; r < repeats; ++r) {
        ours.reset();
        tOurs.push_back(seconds([&] { ours = lskit::rasterize(sphere, s); }));
        ref.reset();
        tRef.push_back(seconds([&] {
            ref = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.f, openvdb::Vec3f(0), float(vs), 3.f);
        }));
        ell.reset();
        tEll.push_back(seconds([&] { ell = lskit::rasterize(ellipsoid, s); }));
    }
    const double a = median(tOurs), b = median(tRef), e = median(tEll);
    const double na = double(ours->activeVoxelCount()), nb = double(ref->activeVoxelCount());
    const double ne = double(ell->activeVoxelCount());
    double maxDiff = 0;
    {
        auto acc = ref->getConstAccessor();
        for (auto it = ours->cbeginValueOn(); it; ++it)
            if (acc.isValueOn(it.getCoord()))
                maxDiff = std::max(maxDiff, double(std::abs(*it - acc.getValue(it.getCoord()))));
    }
    const double nsOurs = a / na * 1e9, nsRef = b / nb * 1e9, nsEll = e / ne * 1e9;
    if (json) {
        std::printf("{\"voxel_size\": \"1/%d\", \"repeats\": %d, \"lskit_s\": %.4f, \"openvdb_s\": %.4f, "
                    "\"ratio\": %.3f, \"lskit_voxels\": %.0f, \"openvdb_voxels\": %.0f, \"max_diff_voxels\": %.2e, "
                    "\"ellipsoid_s\": %.4f, \"ellipsoid_voxels\": %.0f, \"ns_per_voxel\": {\"lskit_sphere\": %.2f, "
                    "\"openvdb_sphere\": %.2f, \"lskit_ellipsoid\": %.2f}, \"quadric_simd\": \"%s\"}\n",
                    n, repeats, a, b, a / b, na, nb, maxDiff / vs, e, ne, nsOurs, nsRef, nsEll,
                    lskit::Quadric::batchInstructionSet());
        return 0;
    }
    std::printf("sphere r=1, voxel size 1/%d, band ±3 voxels, median of %d runs\n", n, repeats);
    std::printf("  lskit::rasterize              %8.3f s  %10.0f active voxels  %6.2f ns/voxel\n", a, na, nsOurs);
    std::printf("  tools::createLevelSetSphere   %8.3f s  %10.0f active voxels  %6.2f ns/voxel\n", b, nb, nsRef);
    std::printf("  ratio lskit/OpenVDB %.3f (%.1fx faster); voxel counts differ by %.4f %%; max |diff| %.2e voxel\n",
                a / b, b / a, 100.0 * (na - nb) / nb, maxDiff / vs);
    std::printf("ellipsoid (1, 0.7, 0.4), exact quadric distance (SIMD: %s)\n", lskit::Quadric::batchInstructionSet());
    std::printf("  lskit::rasterize              %8.3f s  %10.0f active voxels  %6.2f ns/voxel (%.2fx the sphere's)\n",
                e, ne, nsEll, nsEll / nsOurs);
    return 0;
}

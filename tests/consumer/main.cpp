// SPDX-License-Identifier: Apache-2.0
// An installed-lskit consumer that links lskit::core only: builds the level set of a sphere
// through the public API and checks it against OpenVDB's createLevelSetSphere (same active voxel
// count within 0.1 %, the tolerance of the Rasterize.MatchesOpenVdbSphere unit test). Exit 0 on
// success, 1 with a message on failure.
#include <lskit/build.h>
#include <lskit/error.h>
#include <lskit/scene.h>

#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>
#include <cstdio>
#include <cstring>

int main()
{
    try {
        openvdb::initialize();
        const double voxel = 1.0 / 64, radius = 1.0;
        const lskit::Scene scene = lskit::parseScene(
            R"({"lskit": 1, "voxel_size": 0.015625, "half_width": 3, "name": "ball",
                "shape": {"type": "sphere", "radius": 1}})",
            "consumer.json");
        const openvdb::FloatGrid::Ptr grid = lskit::buildScene(scene);
        const auto ref = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
            float(radius), openvdb::Vec3f(0), float(voxel), 3.f);
        const double n = double(grid->activeVoxelCount()), n0 = double(ref->activeVoxelCount());
        std::printf("%s: sphere R=1 at h=1/64: %.0f active voxels (createLevelSetSphere: %.0f)\n",
                    lskit::versionString(), n, n0);
        if (!(std::abs(n / n0 - 1) < 1e-3)) {
            std::fprintf(stderr, "consumer: active voxel count %.0f is not within 0.1 %% of %.0f\n", n, n0);
            return 1;
        }
        if (grid->getName() != "ball" || std::strcmp(lskit::versionString(), LSKIT_EXPECTED_VERSION) != 0) {
            std::fprintf(stderr, "consumer: grid '%s', version '%s' (expected 'ball', '%s')\n", grid->getName().c_str(),
                         lskit::versionString(), LSKIT_EXPECTED_VERSION);
            return 1;
        }
        return 0;
    } catch (const lskit::Error& e) {
        std::fprintf(stderr, "consumer: lskit error: %s\n", e.what());
        return 1;
    }
}

// SPDX-License-Identifier: Apache-2.0
// `lskit build` with derived outputs: --grids (operators.h), --mesh (mesh.h) and --preview
// (render.h) in one run, and their bad-input paths (checked before anything is built or written).
#include "test_util.h"

#include "lskit/image.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <cmath>
#include <filesystem>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;
using lskit_test::writeFile;

const char* kSphere = R"({"lskit": 1, "voxel_size": 0.025, "name": "ball", "shape": {"type": "sphere", "radius": 0.5}})";

} // namespace

TEST(BuildOutputs, GridsMeshAndPreviewInOneRun)
{
    TempDir dir;
    writeFile(dir / "s.json", kSphere);
    const std::string vdb = (dir / "s.vdb").string(), ply = (dir / "s.ply").string(), png = (dir / "s.png").string();
    const auto r = runCli({"build", (dir / "s.json").string(), "-o", vdb, "--grids", "mean_curvature,normal",
                           "--mesh", ply, "--preview", png, "--preview-color", "mean_curvature", "--preview-size",
                           "160x120"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "derived grid \"mean_curvature\"")) << r.out;

    // The .vdb holds the surface first, then the derived grids, sharing its transform.
    const lskit::VdbContents c = lskit::readVdb(vdb);
    ASSERT_EQ(c.grids.size(), 3u);
    EXPECT_EQ(c.grids[0]->getName(), "ball");
    EXPECT_EQ(c.grids[1]->getName(), "mean_curvature");
    EXPECT_EQ(c.grids[2]->getName(), "normal");
    EXPECT_EQ(c.grids[2]->getVectorType(), openvdb::VEC_COVARIANT_NORMALIZE);
    EXPECT_EQ(c.grids[1]->transform(), c.grids[0]->transform());
    // Mean curvature of the sphere at surface voxels: 1/R = 2 within the 2nd-order error (1 %).
    const auto phi = openvdb::gridPtrCast<openvdb::FloatGrid>(c.grids[0]);
    const auto H = openvdb::gridPtrCast<openvdb::FloatGrid>(c.grids[1]);
    ASSERT_TRUE(phi && H);
    const auto pa = phi->getConstAccessor();
    int checked = 0;
    for (auto it = H->cbeginValueOn(); it; ++it) {
        const float d = pa.getValue(it.getCoord());
        if (std::abs(d) > 0.5f * 0.025f) continue;
        EXPECT_NEAR(*it, 1.0 / (0.5 + d), 0.01 * 2) << it.getCoord();
        ++checked;
    }
    EXPECT_GT(checked, 500);

    // The mesh is closed, outward, and encloses the ball's volume (4/3 π R³) within 0.5 %.
    const lskit::Mesh m = lskit::readMesh(ply);
    EXPECT_TRUE(lskit::checkClosedManifold(m).ok());
    EXPECT_NEAR(lskit::enclosedVolume(m), 4.0 / 3.0 * M_PI * 0.125, 0.005 * 4.0 / 3.0 * M_PI * 0.125);

    // The preview has the asked size and is not blank.
    const lskit::Image img = lskit::readPng(png);
    EXPECT_EQ(img.width(), 160);
    EXPECT_EQ(img.height(), 120);
    EXPECT_NE(img.pixel(60, 60), img.pixel(2, 2));
}

TEST(BuildOutputs, BadOutputOptionsFailBeforeBuilding)
{
    TempDir dir;
    writeFile(dir / "s.json", kSphere);
    const std::string vdb = (dir / "s.vdb").string();
    struct Case {
        std::vector<std::string> extra;
        std::string words;
    };
    const std::vector<Case> cases = {
        {{"--grids", "mean_curvature,curl"}, "unknown grid \"curl\""},
        {{"--mesh", (dir / "s.dae").string()}, "unknown mesh format"},
        {{"--preview", (dir / "s.png").string(), "--preview-size", "big"}, "big"},
        {{"--preview", (dir / "s.png").string(), "--preview-view", "under"}, "under"},
        {{"--preview", (dir / "s.png").string(), "--preview-color", "density"}, "density"},
        {{"--order", "3"}, "--order"},
    };
    for (const Case& c : cases) {
        std::vector<std::string> args{"build", (dir / "s.json").string(), "-o", vdb};
        args.insert(args.end(), c.extra.begin(), c.extra.end());
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_TRUE(contains(r.err, c.words)) << c.words << "\n" << describe(r);
        EXPECT_FALSE(fs::exists(vdb)) << c.words;
    }
    EXPECT_EQ(lskit_test::listDir(dir.path()), std::vector<std::string>{"s.json"});
}

// Issue 12: order 4 on the default band of 3 used to leave holes next to the surface (with a note).
// The derived grids are now computed on a band wide enough for their stencils, the level set keeps
// the band asked for, and every voxel within one voxel of the surface has its value.
TEST(BuildOutputs, OrderFourOnANarrowBandComputesOnAWideEnoughBand)
{
    TempDir dir;
    writeFile(dir / "s.json", kSphere);
    const std::string vdb = (dir / "s.vdb").string();
    const auto r = runCli({"build", (dir / "s.json").string(), "-o", vdb, "--grids", "mean_curvature,normal",
                           "--order", "4"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "derived grids computed on a band of ±4 voxels")) << r.out;
    EXPECT_TRUE(contains(r.out, "keeps its band of ±3")) << r.out;
    const auto c = lskit::readVdb(vdb);
    ASSERT_EQ(c.grids.size(), 3u);
    const auto phi = openvdb::gridPtrCast<openvdb::FloatGrid>(c.grids[0]);
    const auto h = openvdb::gridPtrCast<openvdb::FloatGrid>(c.grids[1]);
    const auto n = openvdb::gridPtrCast<openvdb::Vec3fGrid>(c.grids[2]);
    ASSERT_TRUE(phi && h && n);
    const double vs = phi->voxelSize()[0];
    EXPECT_NEAR(phi->background(), 3 * vs, 1e-6); // the band asked for
    auto ha = h->getConstAccessor();
    auto na = n->getConstAccessor();
    std::size_t near = 0;
    for (auto it = phi->cbeginValueOn(); it; ++it) {
        if (std::abs(*it) >= vs) continue;
        ++near;
        float H = 0;
        ASSERT_TRUE(ha.probeValue(it.getCoord(), H)) << "no mean curvature at " << it.getCoord();
        // A sphere of radius 0.5: the distance field's level sets are spheres, H = 1/(R + φ) (≈ 2
        // here; 4th order at 20 voxels per radius: well within 1 %).
        ASSERT_NEAR(H, 1.0 / (0.5 + *it), 0.02) << it.getCoord();
        ASSERT_TRUE(na.isValueOn(it.getCoord())) << "no normal at " << it.getCoord();
    }
    EXPECT_GT(near, 1000u);
    // Derived values only where the level set has voxels; inactive ones hold 0.
    for (auto it = h->cbeginValueOn(); it; ++it) ASSERT_TRUE(phi->tree().isValueOn(it.getCoord())) << it.getCoord();
    for (auto it = h->cbeginValueOff(); it; ++it) ASSERT_EQ(*it, 0.0f) << it.getCoord();
    // Order 2 and a band of 4 need no wider band.
    for (const std::vector<std::string>& extra :
         {std::vector<std::string>{"--order", "4", "--half-width", "4"}, std::vector<std::string>{}}) {
        std::vector<std::string> args{"build", (dir / "s.json").string(), "-o", vdb, "--grids", "mean_curvature"};
        args.insert(args.end(), extra.begin(), extra.end());
        const auto r2 = runCli(args);
        ASSERT_EQ(r2.exitCode, 0) << describe(r2);
        EXPECT_FALSE(contains(r2.out, "computed on a band")) << r2.out;
    }
}

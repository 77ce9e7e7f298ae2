// SPDX-License-Identifier: Apache-2.0
// Tests of lskit/analyze.h (picking the level set, merging derived grids) and of the
// `lskit analyze` verb: runs the built executable and checks exit codes, output and files.
#include "test_util.h"

#include "lskit/analyze.h"
#include "lskit/error.h"
#include "lskit/operators.h"
#include "lskit/vdb_io.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <filesystem>
#include <string>
#include <vector>

#ifndef LSKIT_CLI
#error "LSKIT_CLI must be defined (tests/CMakeLists.txt does)"
#endif

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;
using lskit_test::describe;
using lskit_test::runCli;
using lskit_test::TempDir;

openvdb::FloatGrid::Ptr sphereGrid(const std::string& name, float voxel = 0.05f)
{
    auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(0.5f, openvdb::Vec3f(0.01f, 0.02f, 0.0f), voxel);
    g->setName(name);
    return g;
}

openvdb::FloatGrid::Ptr fogGrid(const std::string& name)
{
    auto g = openvdb::FloatGrid::create(0.0f);
    g->tree().setValue(openvdb::Coord(1, 2, 3), 1.0f);
    g->setGridClass(openvdb::GRID_FOG_VOLUME);
    g->setName(name);
    return g;
}

std::vector<std::string> names(const openvdb::GridPtrVec& grids)
{
    std::vector<std::string> out;
    for (const auto& g : grids) out.push_back(g->getName());
    return out;
}

// ------------------------------------------------------------------------------------------------
// Library helpers.

TEST(Analyze, FindLevelSetPicksTheFirstLevelSetOrTheNamedOne)
{
    lskit::initializeOpenVdb();
    const openvdb::GridPtrVec grids = {fogGrid("density"), sphereGrid("a"), sphereGrid("b")};
    EXPECT_EQ(lskit::findLevelSet(grids, "", "f.vdb")->getName(), "a");
    EXPECT_EQ(lskit::findLevelSet(grids, "b", "f.vdb")->getName(), "b");
}

TEST(Analyze, FindLevelSetErrorsListTheGrids)
{
    const openvdb::GridPtrVec grids = {fogGrid("density")};
    try {
        lskit::findLevelSet(grids, "", "f.vdb");
        FAIL() << "no throw";
    } catch (const lskit::BadFileError& e) {
        EXPECT_EQ(e.path(), "f.vdb");
        EXPECT_TRUE(contains(e.what(), "\"density\" (float, fog volume)")) << e.what();
    }
    try {
        lskit::findLevelSet(grids, "density", "f.vdb");
        FAIL() << "no throw";
    } catch (const lskit::BadFileError& e) {
        EXPECT_TRUE(contains(e.what(), "\"density\" is not a float level set")) << e.what();
    }
    try {
        lskit::findLevelSet(grids, "surface", "f.vdb");
        FAIL() << "no throw";
    } catch (const lskit::BadFileError& e) {
        EXPECT_TRUE(contains(e.what(), "no grid named \"surface\"")) << e.what();
        EXPECT_TRUE(contains(e.what(), "\"density\"")) << e.what();
    }
}

TEST(Analyze, AddDerivedGridsReplacesInPlaceAndAppendsTheRest)
{
    openvdb::GridPtrVec grids = {sphereGrid("surface"), fogGrid("normal"), fogGrid("density"), fogGrid("normal")};
    const auto phi = openvdb::gridPtrCast<openvdb::FloatGrid>(grids[0]);
    const openvdb::GridPtrVec derived =
        lskit::computeOperators(*phi, {lskit::Operator::MeanCurvature, lskit::Operator::Normal});
    const auto replaced = lskit::addDerivedGrids(grids, derived, "surface");
    EXPECT_EQ(replaced, std::vector<std::string>{"normal"});
    EXPECT_EQ(names(grids), (std::vector<std::string>{"surface", "normal", "density", "mean_curvature"}));
    EXPECT_EQ(grids[1], derived[1]);
    EXPECT_EQ(grids[3], derived[0]);
}

TEST(Analyze, AddDerivedGridsRefusesToReplaceTheSurface)
{
    openvdb::GridPtrVec grids = {sphereGrid("normal")};
    const auto phi = openvdb::gridPtrCast<openvdb::FloatGrid>(grids[0]);
    const auto derived = lskit::computeOperators(*phi, {lskit::Operator::Normal});
    EXPECT_THROW(lskit::addDerivedGrids(grids, derived, "normal"), lskit::InputError);
    EXPECT_EQ(grids.size(), 1u);
    EXPECT_EQ(grids[0], phi);
}

// ------------------------------------------------------------------------------------------------
// The verb.

class CliAnalyze : public ::testing::Test {
protected:
    void SetUp() override
    {
        lskit::initializeOpenVdb();
        in = (dir / "in.vdb").string();
        out = (dir / "out.vdb").string();
        openvdb::MetaMap meta;
        meta.insertMeta("project", openvdb::StringMetadata("analyze-test"));
        lskit::writeVdb(in, {fogGrid("density"), sphereGrid("surface")}, meta);
    }
    TempDir dir;
    std::string in, out;
};

TEST_F(CliAnalyze, HelpListsItsOptions)
{
    const auto r = runCli({"analyze", "--help"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    for (const char* opt : {"--output", "--grids", "--order", "--scheme", "--grid", "--threads", "--quiet"})
        EXPECT_TRUE(contains(r.out, opt)) << opt << "\n" << describe(r);
    const auto top = runCli({"--help"});
    EXPECT_TRUE(contains(top.out, "analyze")) << describe(top);
}

TEST_F(CliAnalyze, DefaultAddsMeanCurvatureKeepingGridsAndMetadata)
{
    const auto r = runCli({"analyze", in, "-o", out});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "added \"mean_curvature\"")) << describe(r);
    EXPECT_TRUE(r.err.empty()) << describe(r);
    const auto c = lskit::readVdb(out);
    EXPECT_EQ(names(c.grids), (std::vector<std::string>{"density", "surface", "mean_curvature"}));
    ASSERT_TRUE(c.metadata);
    ASSERT_TRUE(c.metadata->getMetadata<openvdb::StringMetadata>("project"));
    EXPECT_EQ(c.metadata->metaValue<std::string>("project"), "analyze-test");
    // The same values as the library gives.
    const auto phi = openvdb::gridPtrCast<openvdb::FloatGrid>(c.grids[1]);
    const auto ref = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::computeOperator(*phi, lskit::Operator::MeanCurvature));
    const auto got = openvdb::gridPtrCast<openvdb::FloatGrid>(c.grids[2]);
    ASSERT_TRUE(got);
    EXPECT_EQ(got->activeVoxelCount(), ref->activeVoxelCount());
    auto acc = got->getConstAccessor();
    for (auto it = ref->cbeginValueOn(); it; ++it) ASSERT_EQ(acc.getValue(it.getCoord()), *it) << it.getCoord();
}

TEST_F(CliAnalyze, AllGridsInPlaceThenReplacedAndSaidSo)
{
    auto r = runCli({"analyze", in, "-o", in, "--grids", "all", "--order", "4", "--allow-holes"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    auto c = lskit::readVdb(in);
    EXPECT_EQ(names(c.grids), (std::vector<std::string>{"density", "surface", "gradient", "normal", "laplacian",
                                                         "mean_curvature", "gaussian_curvature", "k1", "k2"}));
    EXPECT_EQ(c.grids[2]->getVectorType(), openvdb::VEC_COVARIANT);
    EXPECT_EQ(c.grids[3]->getVectorType(), openvdb::VEC_COVARIANT_NORMALIZE);
    const auto count4 = c.grids[5]->activeVoxelCount();

    r = runCli({"analyze", in, "-o", in, "--grids", "mean_curvature,normal"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "replaced \"mean_curvature\"")) << describe(r);
    EXPECT_TRUE(contains(r.out, "replaced \"normal\"")) << describe(r);
    c = lskit::readVdb(in);
    ASSERT_EQ(c.grids.size(), 9u);
    EXPECT_EQ(c.grids[5]->getName(), "mean_curvature");
    // Order 2 has a smaller stencil, so more voxels get a value.
    EXPECT_GT(c.grids[5]->activeVoxelCount(), count4);
}

TEST_F(CliAnalyze, QuietPrintsNothing)
{
    const auto r = runCli({"analyze", in, "-o", out, "-q", "--grids", "k1,k2", "--scheme", "weno"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
    EXPECT_TRUE(r.err.empty()) << describe(r);
    EXPECT_TRUE(fs::exists(out));
}

TEST_F(CliAnalyze, GridOptionPicksTheLevelSet)
{
    lskit::writeVdb(in, {sphereGrid("first"), sphereGrid("second", 0.04f)});
    const auto r = runCli({"analyze", in, "-o", out, "--grid", "second", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const auto c = lskit::readVdb(out);
    ASSERT_EQ(c.grids.size(), 3u);
    EXPECT_NEAR(c.grids[2]->voxelSize()[0], 0.04, 1e-7);
}

TEST_F(CliAnalyze, BadInputExitsTwoAndWritesNothing)
{
    const std::vector<std::vector<std::string>> cases = {
        {"--grids", "curvature"},   // unknown operator
        {"--grids", "normal,"},     // empty name
        {"--grid", "missing"},      // no such grid
        {"--grid", "density"},      // not a level set
        {"--order", "3"},           // usage
        {"--scheme", "upwind"},     // usage
        {"--scheme", "weno", "--order", "4"},
    };
    for (const auto& extra : cases) {
        std::vector<std::string> args = {"analyze", in, "-o", out};
        args.insert(args.end(), extra.begin(), extra.end());
        const auto r = runCli(args);
        EXPECT_EQ(r.exitCode, 2) << describe(r);
        EXPECT_FALSE(r.err.empty()) << describe(r);
        EXPECT_FALSE(fs::exists(out)) << describe(r);
    }
    const auto r = runCli({"analyze", in, "-o", out, "--grid", "density"});
    EXPECT_TRUE(contains(r.err, "\"density\" is not a float level set")) << describe(r);
    const auto m = runCli({"analyze", in, "-o", out, "--grid", "missing"});
    EXPECT_TRUE(contains(m.err, "no grid named \"missing\"")) << describe(m);
    EXPECT_TRUE(contains(m.err, "\"surface\"")) << describe(m);
}

TEST_F(CliAnalyze, NoLevelSetInTheFileExitsTwoListingGrids)
{
    lskit::writeVdb(in, {fogGrid("density")});
    const auto r = runCli({"analyze", in, "-o", out});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "no float level-set grid")) << describe(r);
    EXPECT_TRUE(contains(r.err, "\"density\" (float, fog volume)")) << describe(r);
}

TEST_F(CliAnalyze, MissingInputFileExitsTwo)
{
    // A missing input is bad input (InputFileError), exit 2 as for every verb (docs/errors.md).
    const std::string missing = (dir / "missing.vdb").string();
    const auto r = runCli({"analyze", missing, "-o", out});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, missing)) << describe(r);
    EXPECT_FALSE(fs::exists(out));
}

TEST_F(CliAnalyze, WithoutOutputIsUsageError)
{
    const auto r = runCli({"analyze", in});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
}

} // namespace

// Issue 12: a band too narrow for the stencils is refused (exit 2, the input untouched), unless
// --allow-holes; WENO's curvatures are Central2's, with as many values and a message that says so.
TEST_F(CliAnalyze, NarrowBandForTheStencilsIsRefusedUnlessHolesAreAllowed)
{
    auto r = runCli({"analyze", in, "-o", out, "--grids", "mean_curvature", "--order", "4"});
    EXPECT_EQ(r.exitCode, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "band of ±3 voxels")) << describe(r);
    EXPECT_TRUE(contains(r.err, "--half-width 4")) << describe(r);
    EXPECT_TRUE(contains(r.err, "--allow-holes")) << describe(r);
    EXPECT_FALSE(fs::exists(out));
    r = runCli({"analyze", in, "-o", out, "--grids", "mean_curvature", "--order", "4", "--allow-holes"});
    EXPECT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "note: the band is 3 voxels and these grids need 4")) << describe(r);
    r = runCli({"analyze", in, "-o", out, "--grids", "normal", "--scheme", "weno"});
    EXPECT_EQ(r.exitCode, 2) << describe(r); // WENO's gradient reaches 3 voxels: a band of 4
}

TEST_F(CliAnalyze, WenoCurvatureIsCentralWithAsManyValuesAndSaysSo)
{
    const std::string central = (dir / "c.vdb").string();
    auto r = runCli({"analyze", in, "-o", out, "--grids", "mean_curvature", "--scheme", "weno"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "Laplacian and curvatures: 2nd-order central")) << r.out;
    r = runCli({"analyze", in, "-o", central, "--grids", "mean_curvature", "-q"});
    ASSERT_EQ(r.exitCode, 0) << describe(r);
    const auto w = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::readVdb(out).grids.back());
    const auto c = openvdb::gridPtrCast<openvdb::FloatGrid>(lskit::readVdb(central).grids.back());
    ASSERT_TRUE(w && c);
    EXPECT_EQ(w->activeVoxelCount(), c->activeVoxelCount());
    auto ca = c->getConstAccessor();
    for (auto it = w->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, ca.getValue(it.getCoord())) << it.getCoord();
}

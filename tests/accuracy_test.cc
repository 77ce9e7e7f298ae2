// SPDX-License-Identifier: Apache-2.0
// Tests for the accuracy report (lskit/accuracy.h) and `lskit accuracy`.
//
// Convergence orders are measured on the levels where the truncation error dominates. The grids
// store φ as float: rounding φ (|φ| ≤ 4h in a stencil) to float adds ~6e-8·|φ| per value, i.e. a
// floor of ~1e-7/h on second-derivative quantities (≈ 1e-5 at h = 1/64 on these unit-size
// surfaces). Central4's truncation error falls below that floor at h ≈ 1/32 on the sphere and
// h ≈ 1/64 on the ellipsoid, so its 4th-order checks use h = 1/8 → 1/16 (sphere) and
// 1/8 → 1/16 → 1/32 (ellipsoid); Central2 stays above the floor down to 1/64.
#include "lskit/accuracy.h"

#include "lskit/error.h"
#include "lskit/image.h"

#include "test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {

using lskit::AccuracyMethod;
using lskit::Quantity;
using lskit::TestSurface;
using lskit_test::runCli;

std::size_t qi(Quantity q) { return std::size_t(q); }

const lskit::AccuracyReport& defaultLevelsReport()
{
    // The default voxel sizes (0.125 … 1/128), sphere and ellipsoid, the two central schemes.
    static const lskit::AccuracyReport r = [] {
        lskit::AccuracySettings s;
        s.levelSetOps = false; // measured by AccuracyCli.LevelSetOpsSection
        s.warps = false;       // measured by AccuracyCli.WarpsSection
        s.surfaces = {TestSurface::Sphere, TestSurface::Ellipsoid};
        s.methods = {AccuracyMethod::Central2, AccuracyMethod::Central4};
        return lskit::runAccuracy(s);
    }();
    return r;
}

} // namespace

TEST(Accuracy, ConvergenceOrdersOnSphereAndEllipsoid)
{
    const auto& r = defaultLevelsReport();
    ASSERT_EQ(r.voxelSizes.size(), 5u);
    EXPECT_DOUBLE_EQ(r.voxelSizes.front(), 0.125);
    EXPECT_DOUBLE_EQ(r.voxelSizes.back(), 0.125 / 16);
    const Quantity qs[] = {Quantity::MeanCurvature, Quantity::GaussianCurvature, Quantity::NormalAngle};
    for (TestSurface surf : {TestSurface::Sphere, TestSurface::Ellipsoid}) {
        const auto* c2 = r.find(surf, AccuracyMethod::Central2);
        const auto* c4 = r.find(surf, AccuracyMethod::Central4);
        ASSERT_TRUE(c2 && c4);
        ASSERT_EQ(c2->levels.size(), 5u);
        // Central2: order ≥ 1.8 (L∞ and RMS) for H, K and the normal on levels 1/8 … 1/64.
        for (std::size_t l = 1; l <= 3; ++l)
            for (Quantity q : qs) {
                EXPECT_GE(c2->levels[l].order[qi(q)].max, 1.8) << lskit::testSurfaceName(surf) << " " << lskit::quantityName(q) << " level " << l;
                EXPECT_GE(c2->levels[l].order[qi(q)].rms, 1.8) << lskit::testSurfaceName(surf) << " " << lskit::quantityName(q) << " level " << l;
            }
        // Central4: order ≥ 3.5 above the float round-off floor (see the top of this file).
        const std::size_t last = surf == TestSurface::Sphere ? 1 : 2;
        for (std::size_t l = 1; l <= last; ++l)
            for (Quantity q : qs) {
                EXPECT_GE(c4->levels[l].order[qi(q)].max, 3.5) << lskit::testSurfaceName(surf) << " " << lskit::quantityName(q) << " level " << l;
                EXPECT_GE(c4->levels[l].order[qi(q)].rms, 3.5) << lskit::testSurfaceName(surf) << " " << lskit::quantityName(q) << " level " << l;
            }
        // The normal (first derivatives: floor ~1e-7, far lower) keeps order 4 one level further.
        EXPECT_GE(c4->levels[last + 1].order[qi(Quantity::NormalAngle)].rms, 3.0) << lskit::testSurfaceName(surf);
        for (const auto& l : c2->levels) EXPECT_EQ(l.missing, 0u);
        for (const auto& l : c4->levels) EXPECT_EQ(l.missing, 0u);
    }
}

TEST(Accuracy, AbsoluteErrorBoundsAtTheFinestDefaultLevel)
{
    // h = 1/128. Bounds: Central2 from its h² terms (H, K ≲ 0.02·(1/ρ³)h² on ρ ≥ 0.53; normal
    // ≲ 0.6·h²/ρ²); Central4 H, K at the float floor ~3e-3·h⁻¹·u_f·… ≈ 2–5e-5, normal ≲ 3e-7.
    const auto& r = defaultLevelsReport();
    for (TestSurface surf : {TestSurface::Sphere, TestSurface::Ellipsoid}) {
        const auto& c2 = r.find(surf, AccuracyMethod::Central2)->levels.back();
        const auto& c4 = r.find(surf, AccuracyMethod::Central4)->levels.back();
        const char* n = lskit::testSurfaceName(surf);
        EXPECT_LT(c2.error[qi(Quantity::MeanCurvature)].max, 2e-4) << n;
        EXPECT_LT(c2.error[qi(Quantity::GaussianCurvature)].max, 5e-4) << n;
        EXPECT_LT(c2.error[qi(Quantity::NormalAngle)].max, 6e-5) << n;
        EXPECT_LT(c2.error[qi(Quantity::GradientNorm)].max, 6e-5) << n;
        EXPECT_LT(c4.error[qi(Quantity::MeanCurvature)].max, 5e-5) << n;
        EXPECT_LT(c4.error[qi(Quantity::GaussianCurvature)].max, 1e-4) << n;
        EXPECT_LT(c4.error[qi(Quantity::NormalAngle)].max, 3e-7) << n;
        EXPECT_LT(c4.error[qi(Quantity::GradientNorm)].max, 3e-7) << n;
        EXPECT_GT(c2.samples, 300000u) << n; // ~4πR²/h² · 2 layers
    }
    // The offset correction has the right sign: without it the sphere's H error would be ~|d|
    // ≤ h at the band voxels; with the wrong sign ~2|d|. The measured error is far below h.
    for (const auto& l : r.find(TestSurface::Sphere, AccuracyMethod::Central2)->levels)
        EXPECT_LT(l.error[qi(Quantity::MeanCurvature)].max, 0.05 * l.step);
}

TEST(Accuracy, FunctionOperatorsLaplacianFormOnlyForADistance)
{
    lskit::AccuracySettings s;
    s.levelSetOps = false; // measured by AccuracyCli.LevelSetOpsSection
    s.warps = false;       // measured by AccuracyCli.WarpsSection
    s.levels = 1;
    s.coarsest = 0.25;
    s.surfaces = {TestSurface::Sphere, TestSurface::Ellipsoid, TestSurface::Torus};
    s.methods = {AccuracyMethod::FdDistance, AccuracyMethod::FdAlgebraic}; // "fd" (the CLI's --operators fd)
    s.epsilons = {0.02, 0.01, 0.005};
    const auto r = lskit::runAccuracy(s);
    ASSERT_EQ(r.series.size(), 6u);
    for (TestSurface surf : s.surfaces) {
        const auto* d = r.find(surf, AccuracyMethod::FdDistance);
        const auto* a = r.find(surf, AccuracyMethod::FdAlgebraic);
        ASSERT_TRUE(d && a);
        ASSERT_EQ(d->levels.size(), 3u);
        const char* n = lskit::testSurfaceName(surf);
        for (std::size_t l = 1; l < 3; ++l) {
            // on the distance everything converges at order 2 (ε ≫ round-off here)
            for (Quantity q : {Quantity::MeanCurvature, Quantity::LaplacianH, Quantity::NormalAngle, Quantity::GradientNorm})
                EXPECT_NEAR(d->levels[l].order[qi(q)].max, 2.0, 0.15) << n << " " << lskit::quantityName(q);
            // on the algebraic value the divergence form converges too …
            EXPECT_NEAR(a->levels[l].order[qi(Quantity::MeanCurvature)].max, 2.0, 0.15) << n;
            // … the Laplacian form does not: its error stays put, far from zero
            EXPECT_LT(std::abs(a->levels[l].order[qi(Quantity::LaplacianH)].max), 0.05) << n;
            EXPECT_GT(a->levels[l].error[qi(Quantity::LaplacianH)].max, 0.5) << n;
            EXPECT_TRUE(std::isnan(a->levels[l].error[qi(Quantity::GradientNorm)].max)) << n;
        }
        EXPECT_LT(d->levels.back().error[qi(Quantity::LaplacianH)].max, 1e-4) << n;
        EXPECT_GT(d->levels.front().samples, 50u) << n;
    }
}

TEST(Accuracy, ReportStructure)
{
    lskit::AccuracySettings s;
    s.levelSetOps = false; // measured by AccuracyCli.LevelSetOpsSection
    s.warps = false;       // measured by AccuracyCli.WarpsSection
    s.levels = 2;
    s.coarsest = 0.25;
    s.surfaces = {TestSurface::Torus, TestSurface::EllipticCone, TestSurface::Torus};
    s.methods = {AccuracyMethod::Weno5, AccuracyMethod::Central2, AccuracyMethod::FdAlgebraic};
    s.epsilons = {1e-2, 1e-3};
    const auto r = lskit::runAccuracy(s);
    ASSERT_EQ(r.settings.surfaces.size(), 2u); // duplicates dropped
    EXPECT_EQ(r.settings.surfaces[0], TestSurface::Torus);
    ASSERT_EQ(r.series.size(), 6u);
    // surface-major, methods in the order asked
    EXPECT_EQ(r.series[0].surface, TestSurface::Torus);
    EXPECT_EQ(r.series[0].method, AccuracyMethod::Weno5);
    EXPECT_EQ(r.series[1].method, AccuracyMethod::Central2);
    EXPECT_EQ(r.series[2].method, AccuracyMethod::FdAlgebraic);
    EXPECT_EQ(r.series[3].surface, TestSurface::EllipticCone);
    EXPECT_EQ(r.find(TestSurface::Sphere, AccuracyMethod::Weno5), nullptr);
    for (const auto& se : r.series) {
        ASSERT_EQ(se.levels.size(), 2u);
        const bool grid = lskit::isGridMethod(se.method);
        EXPECT_DOUBLE_EQ(se.levels[0].step, grid ? 0.25 : 1e-2);
        EXPECT_DOUBLE_EQ(se.levels[1].step, grid ? 0.125 : 1e-3);
        for (std::size_t q = 0; q < lskit::kQuantityCount; ++q) {
            EXPECT_TRUE(std::isnan(se.levels[0].order[q].max));
            EXPECT_TRUE(std::isnan(se.levels[0].order[q].rms));
        }
        const bool curv = se.method != AccuracyMethod::Weno5;
        EXPECT_EQ(std::isnan(se.levels[1].error[qi(Quantity::MeanCurvature)].max), !curv);
        EXPECT_EQ(std::isnan(se.levels[1].error[qi(Quantity::GaussianCurvature)].max), !curv);
        EXPECT_FALSE(std::isnan(se.levels[1].error[qi(Quantity::NormalAngle)].max));
        EXPECT_FALSE(std::isnan(se.levels[1].order[qi(Quantity::NormalAngle)].max));
        EXPECT_GT(se.levels[1].samples, 0u);
        for (const auto& l : se.levels) {
            EXPECT_EQ(l.missing, 0u);
            for (std::size_t q = 0; q < lskit::kQuantityCount; ++q)
                if (!std::isnan(l.error[q].max)) {
                    EXPECT_LE(l.error[q].rms, l.error[q].max);
                }
        }
    }
    // names round-trip
    for (TestSurface t : lskit::allTestSurfaces()) EXPECT_EQ(lskit::parseTestSurface(lskit::testSurfaceName(t)), t);
    // (method names are parsed by the CLI: Cli.ListOptions* in cli_options_test.cc)
}

TEST(Accuracy, BadSettingsAreInputErrors)
{
    auto run = [](auto edit) {
        lskit::AccuracySettings s;
        s.levelSetOps = false; // measured by AccuracyCli.LevelSetOpsSection
        s.warps = false;       // measured by AccuracyCli.WarpsSection
        s.levels = 1;
        s.coarsest = 0.25;
        s.surfaces = {TestSurface::Sphere};
        edit(s);
        return lskit::runAccuracy(s);
    };
    EXPECT_THROW(run([](auto& s) { s.levels = 0; }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.levels = 9; }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.coarsest = 0; }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.coarsest = 0.5; }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.coarsest = std::nan(""); }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.levels = 8, s.coarsest = 0.1; }), lskit::InputError); // finest < 1/1024
    EXPECT_THROW(run([](auto& s) { s.surfaces.clear(); }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.methods.clear(); }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.epsilons = {1e-3, -1}; }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.epsilons.clear(); }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.levelSetOps = true, s.levelSetOpVoxelSize = 0; }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.levelSetOps = true, s.levelSetOpVoxelSize = std::nan(""); }), lskit::InputError);
    EXPECT_THROW(run([](auto& s) { s.interrupted = [] { return true; }; }), lskit::Interrupted);
    EXPECT_THROW(lskit::parseTestSurface("cube"), lskit::InputError);
    try {
        lskit::parseTestSurface("cube");
    } catch (const lskit::InputError& e) {
        EXPECT_TRUE(lskit_test::contains(e.what(), "\"cube\""));
        EXPECT_TRUE(lskit_test::contains(e.what(), "hyperboloid"));
    }
}

// -------------------------------------------------------------------------------------------------
// The command line.

namespace {
const std::vector<std::string> kSmall = {"accuracy", "--levels", "2", "--coarsest", "0.25", "--surfaces", "sphere,torus",
                                         "--eps", "0.01,0.001", "--no-level-set-ops",
                                         "--no-warps"};
std::vector<std::string> small(std::vector<std::string> extra)
{
    std::vector<std::string> a = kSmall;
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
}
} // namespace

TEST(AccuracyCli, MarkdownByDefault)
{
    const auto r = runCli(small({}));
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    EXPECT_TRUE(lskit_test::contains(r.out, "# lskit accuracy report"));
    EXPECT_TRUE(lskit_test::contains(r.out, "| sphere | central2 |"));
    EXPECT_TRUE(lskit_test::contains(r.out, "| torus | fd_algebraic |"));
    EXPECT_TRUE(lskit_test::contains(r.out, "| surface | operator | h=0.25 | h=0.125 |"));
    EXPECT_TRUE(lskit_test::contains(r.out, "## Summary: max mean-curvature error, central2 / central4 (ratio)"));
}

TEST(AccuracyCli, CsvParses)
{
    const auto r = runCli(small({"--csv"}));
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    std::istringstream in(r.out);
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line, "surface,operator,kind,step,samples,missing,quantity,unit,max,rms,order_max,order_rms");
    std::size_t rows = 0;
    std::set<std::string> ops;
    while (std::getline(in, line)) {
        std::vector<std::string> f;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, ',')) f.push_back(cell);
        if (!line.empty() && line.back() == ',') f.push_back("");
        ASSERT_EQ(f.size(), 12u) << line;
        ops.insert(f[1]);
        EXPECT_GT(std::stod(f[3]), 0.0);
        if (!f[8].empty()) {
            EXPECT_GE(std::stod(f[8]), std::stod(f[9])) << line; // max ≥ rms
        }
        ++rows;
    }
    // 2 surfaces × 5 operators × 2 steps × 6 quantities
    EXPECT_EQ(rows, 2u * 5 * 2 * 6);
    EXPECT_EQ(ops.size(), 5u);
}

TEST(AccuracyCli, JsonParsesAndWritesOutputFile)
{
    lskit_test::TempDir dir;
    const std::string out = (dir / "report.json").string();
    const auto r = runCli(small({"--json", "-o", out, "--operators", "central4,fd_distance"}));
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    EXPECT_TRUE(r.out.empty());
    const auto j = nlohmann::json::parse(lskit_test::readFile(out));
    EXPECT_EQ(j["settings"]["levels"], 2);
    EXPECT_EQ(j["settings"]["voxel_sizes"].size(), 2u);
    ASSERT_EQ(j["series"].size(), 4u);
    for (const auto& s : j["series"]) {
        ASSERT_EQ(s["levels"].size(), 2u);
        const auto& e = s["levels"][1]["errors"];
        EXPECT_TRUE(e["mean_curvature"]["max"].is_number());
        EXPECT_TRUE(e["normal_angle"]["order_rms"].is_number());
        EXPECT_TRUE(s["levels"][0]["errors"]["normal_angle"]["order_max"].is_null());
        EXPECT_GT(s["levels"][0]["samples"].get<int>(), 0);
    }
    EXPECT_EQ(j["series"][0]["operator"], "central4");
    EXPECT_EQ(j["series"][1]["kind"], "function");
}

TEST(AccuracyCli, PlotIsWrittenAndNotBlank)
{
    lskit_test::TempDir dir;
    const std::string png = (dir / "plot.png").string();
    const auto r = runCli(small({"--plot", png, "-q"}));
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    const lskit::Image img = lskit::readPng(png);
    EXPECT_GE(img.width(), 800);
    EXPECT_GE(img.height(), 600);
    std::size_t nonWhite = 0;
    std::set<int> colours;
    for (int y = 0; y < img.height(); ++y)
        for (int x = 0; x < img.width(); ++x) {
            const auto p = img.pixel(x, y);
            if (p[0] != 255 || p[1] != 255 || p[2] != 255) ++nonWhite;
            colours.insert(p[0] << 16 | p[1] << 8 | p[2]);
        }
    EXPECT_GT(nonWhite, std::size_t(img.width()) * img.height() / 100);
    EXPECT_GT(colours.size(), 20u); // curves in several colours, anti-aliased text and lines
    EXPECT_EQ(dir.list(), std::vector<std::string>{"plot.png"}); // no temporary left behind
}

// The level-set operations' section of a real run (coarse voxels, for speed: the accuracy itself
// is checked at 1/40 by LevelSetOpAccuracy.EveryOperationIsNearItsExactAnswer).
TEST(AccuracyCli, LevelSetOpsSection)
{
    const auto r = runCli({"accuracy", "--levels", "1", "--coarsest", "0.25", "--surfaces", "sphere", "--operators",
                           "central2", "--eps", "0.01", "--level-set-op-voxel", "0.05", "--no-warps", "--json"});
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    const auto j = nlohmann::json::parse(r.out);
    ASSERT_GE(j["level_set_ops"].size(), 14u);
    std::set<std::string> paths, ops;
    for (const auto& o : j["level_set_ops"]) {
        paths.insert(o["path"].get<std::string>());
        ops.insert(o["operation"].get<std::string>().substr(0, 5));
        EXPECT_DOUBLE_EQ(o["voxel_size"].get<double>(), 0.05);
        EXPECT_GT(o["voxels"].get<int>(), 10) << o.dump();
        EXPECT_GE(o["max"].get<double>(), o["mean"].get<double>()) << o.dump();
        EXPECT_GE(o["max"].get<double>(), o["rms"].get<double>()) << o.dump();
        EXPECT_LT(o["max"].get<double>(), 0.5) << o.dump(); // within half a voxel even at 1/20
    }
    EXPECT_EQ(paths, (std::set<std::string>{"grid", "scene"}));
    EXPECT_EQ(ops, (std::set<std::string>{"close", "offse", "open ", "shell"}));
}

// The warped shapes' section of a real run (coarse voxels, for speed: the accuracy itself is
// checked at 1/50 by WarpAccuracy.* in warp_test.cc).
TEST(AccuracyCli, WarpsSection)
{
    const auto r = runCli({"accuracy", "--levels", "1", "--coarsest", "0.25", "--surfaces", "sphere", "--operators",
                           "central2", "--eps", "0.01", "--no-level-set-ops", "--warp-voxel", "0.05", "--json"});
    ASSERT_EQ(r.exitCode, 0) << lskit_test::describe(r);
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_TRUE(j["level_set_ops"].empty());
    ASSERT_EQ(j["warps"].size(), 3u);
    std::set<std::string> warps;
    for (const auto& w : j["warps"]) {
        warps.insert(w["warp"].get<std::string>().substr(0, 4));
        EXPECT_DOUBLE_EQ(w["voxel_size"].get<double>(), 0.05);
        EXPECT_GT(w["distance"]["voxels"].get<int>(), 100) << w.dump();
        EXPECT_GT(w["mean_curvature"]["voxels"].get<int>(), 10) << w.dump();
        EXPECT_GE(w["distance"]["max"].get<double>(), w["distance"]["rms"].get<double>()) << w.dump();
        EXPECT_LT(w["distance"]["max"].get<double>(), 0.05) << w.dump(); // redistanced: exact to well below a voxel
    }
    EXPECT_EQ(warps, (std::set<std::string>{"bend", "twis"}));
}

TEST(AccuracyCli, UsageErrors)
{
    struct Case {
        std::vector<std::string> args;
        std::string word;
    };
    const std::vector<Case> cases = {
        {{"accuracy", "--surfaces", "sphere,cube"}, "cube"},
        {{"accuracy", "--operators", "central3"}, "central3"},
        {{"accuracy", "--levels", "0"}, "levels"},
        {{"accuracy", "--levels", "12"}, "levels"},
        {{"accuracy", "--coarsest", "1"}, "coarsest"},
        {{"accuracy", "--eps", "0.1,x"}, "x"},
        {{"accuracy", "--csv", "--json"}, "json"},
        {{"accuracy", "--level-set-op-voxel", "0"}, "level-set operations' voxel size"},
        {{"accuracy", "--level-set-op-voxel", "0.5"}, "level-set operations' voxel size"},
        {{"accuracy", "--warp-voxel", "0"}, "warped shapes' voxel size"},
        {{"accuracy", "--warp-voxel", "0.1"}, "warped shapes' voxel size"},
    };
    for (const Case& c : cases) {
        const auto r = runCli(c.args);
        EXPECT_EQ(r.exitCode, 2) << lskit_test::describe(r);
        EXPECT_TRUE(lskit_test::contains(r.err, c.word)) << lskit_test::describe(r);
        EXPECT_TRUE(r.out.empty()) << lskit_test::describe(r);
    }
    const auto h = runCli({"accuracy", "--help"});
    EXPECT_EQ(h.exitCode, 0);
    for (const char* opt : {"--levels", "--coarsest", "--surfaces", "--operators", "--csv", "--json", "--plot", "--output",
                            "--no-level-set-ops", "--level-set-op-voxel", "--no-warps", "--warp-voxel"})
        EXPECT_TRUE(lskit_test::contains(h.out, opt)) << opt;
}

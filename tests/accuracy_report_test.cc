// SPDX-License-Identifier: Apache-2.0
// Tests for the accuracy report's text (lskit/accuracy_report.h) and plot (lskit/accuracy_plot.h).
//
// The text tests use a hand-made AccuracyReport with chosen errors, so every table cell, summary
// value, CSV field and JSON number is known exactly. The plot tests draw a real small sweep.
#include "lskit/accuracy_plot.h"
#include "lskit/accuracy_report.h"

#include "lskit/build.h"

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

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The error of quantity q at level i of series (surface s, method m): distinct, exactly known
// values; order 2 for central2, 4 for central4 (errors fall by 4 and 16 per halving).
double errorOf(int s, AccuracyMethod m, std::size_t q, std::size_t i)
{
    const double base = (1 + s) * (1 + double(q)) * 1e-3;
    switch (m) {
    case AccuracyMethod::Central2: return 40 * base / std::pow(4.0, double(i));
    case AccuracyMethod::Central4: return 2 * base / std::pow(16.0, double(i));
    default: return q == std::size_t(Quantity::GaussianCurvature) ? kNaN : 3 * base / std::pow(10.0, double(i));
    }
}

lskit::AccuracyReport handMadeReport()
{
    lskit::AccuracyReport r;
    r.settings.levels = 2;
    r.settings.coarsest = 0.25;
    r.settings.surfaces = {TestSurface::Sphere, TestSurface::Torus};
    r.settings.methods = {AccuracyMethod::Central2, AccuracyMethod::Central4, AccuracyMethod::FdDistance};
    r.settings.epsilons = {1e-2, 1e-3};
    r.voxelSizes = {0.25, 0.125};
    r.seconds = 1.25;
    int si = 0;
    for (TestSurface s : r.settings.surfaces) {
        for (AccuracyMethod m : r.settings.methods) {
            lskit::AccuracySeries se{s, m, {}};
            for (std::size_t i = 0; i < 2; ++i) {
                lskit::AccuracyLevel l;
                l.step = lskit::isGridMethod(m) ? r.voxelSizes[i] : r.settings.epsilons[i];
                l.samples = 100 * (i + 1) + std::size_t(si);
                l.missing = i;
                for (std::size_t q = 0; q < lskit::kQuantityCount; ++q) {
                    const double e = errorOf(si, m, q, i);
                    l.error[q] = {e, e / 2};
                    l.order[q] = {kNaN, kNaN};
                    if (i > 0) {
                        const double o = std::log(errorOf(si, m, q, 0) / e) / std::log(se.levels[0].step / l.step);
                        l.order[q] = {o, o};
                    }
                }
                se.levels.push_back(l);
            }
            r.series.push_back(se);
        }
        ++si;
    }
    return r;
}

std::vector<std::string> splitCsv(const std::string& line)
{
    std::vector<std::string> f;
    std::string cell;
    std::stringstream ss(line);
    while (std::getline(ss, cell, ',')) f.push_back(cell);
    if (!line.empty() && line.back() == ',') f.push_back("");
    return f;
}

} // namespace

TEST(AccuracyReport, SummaryValuesAreCentral2OverCentral4)
{
    const auto rows = lskit::accuracySummary(handMadeReport());
    ASSERT_EQ(rows.size(), 2u);
    EXPECT_EQ(rows[0].surface, TestSurface::Sphere);
    EXPECT_EQ(rows[1].surface, TestSurface::Torus);
    const std::size_t qh = std::size_t(Quantity::MeanCurvature);
    for (std::size_t s = 0; s < 2; ++s) {
        ASSERT_EQ(rows[s].cells.size(), 2u);
        for (std::size_t i = 0; i < 2; ++i) {
            const auto& c = rows[s].cells[i];
            EXPECT_EQ(c.voxelSize, i ? 0.125 : 0.25);
            EXPECT_EQ(c.central2, errorOf(int(s), AccuracyMethod::Central2, qh, i));
            EXPECT_EQ(c.central4, errorOf(int(s), AccuracyMethod::Central4, qh, i));
            // 40/2 at h = 0.25, then ×16/4 at h = 0.125
            EXPECT_NEAR(c.ratio, i ? 80.0 : 20.0, 1e-12);
        }
    }
    // no summary without both central schemes
    auto r = handMadeReport();
    r.settings.methods = {AccuracyMethod::Central2, AccuracyMethod::FdDistance};
    std::vector<lskit::AccuracySeries> kept;
    for (const auto& s : r.series)
        if (s.method != AccuracyMethod::Central4) kept.push_back(s);
    r.series = kept;
    EXPECT_TRUE(lskit::accuracySummary(r).empty());
    EXPECT_EQ(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Markdown).find("## Summary"), std::string::npos);
}

TEST(AccuracyReport, MarkdownTablesAndHeadingAgree)
{
    const std::string md = lskit::formatAccuracyReport(handMadeReport(), lskit::AccuracyReportFormat::Markdown);
    using lskit_test::contains;
    EXPECT_EQ(md.rfind("# lskit accuracy report\n\n", 0), 0u);
    EXPECT_TRUE(contains(md, std::string(lskit::versionString()) + "; 2 voxel sizes 0.25 … 0.125 (halving); "
                                                                    "function-operator steps ε = 0.01, 0.001; 1.2 s.")) << md;
    EXPECT_TRUE(contains(md, "- `torus`: " + lskit::describeTestSurface(TestSurface::Torus) + "\n"));
    // The heading names the order of the cells: central2 first, then central4, then the ratio.
    EXPECT_TRUE(contains(md, "## Summary: max mean-curvature error, central2 / central4 (ratio)\n\n"
                             "| surface | h=0.25 | h=0.125 |\n|---|---|---|\n"
                             "| sphere | 1.20e-01 / 6.00e-03 (20×) | 3.00e-02 / 3.75e-04 (80×) |\n"
                             "| torus | 2.40e-01 / 1.20e-02 (20×) | 6.00e-02 / 7.50e-04 (80×) |\n"))
        << md;
    EXPECT_TRUE(contains(md, "Each cell: the central2 error / the central4 error (the ratio central2 ÷ central4"));
    // Sample counts, with the missing ones.
    EXPECT_TRUE(contains(md, "| sphere | 100 | 200 (1 missing) |\n| torus | 101 | 201 (1 missing) |\n")) << md;
    // L∞ and RMS tables with the observed orders (2.00 and 4.00) in parentheses.
    EXPECT_TRUE(contains(md, "### Mean curvature H error (1/length), L∞\n\n| surface | operator | h=0.25 | h=0.125 |\n"
                             "|---|---|---|---|\n| sphere | central2 | 1.20e-01 | 3.00e-02 (2.00) |\n"
                             "| sphere | central4 | 6.00e-03 | 3.75e-04 (4.00) |\n"))
        << md;
    EXPECT_TRUE(contains(md, "### Mean curvature H error (1/length), RMS\n\n| surface | operator | h=0.25 | h=0.125 |\n"
                             "|---|---|---|---|\n| sphere | central2 | 6.00e-02 | 1.50e-02 (2.00) |\n"));
    // Function operators against ε (order 1 here: errors fall by 10 per decade of ε).
    EXPECT_TRUE(contains(md, "| surface | field | ε=0.01 | ε=0.001 |"));
    EXPECT_TRUE(contains(md, "| torus | fd_distance | 1.80e-02 | 1.80e-03 (1.00) |")) << md;
    // fd_distance has no Gaussian curvature here: its table has central rows only.
    const auto k = md.find("## Function operators");
    ASSERT_NE(k, std::string::npos);
    EXPECT_EQ(md.find("Gaussian curvature K error", k), std::string::npos);
}

TEST(AccuracyReport, CsvParsesBack)
{
    const auto r = handMadeReport();
    std::istringstream in(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Csv));
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line, "surface,operator,kind,step,samples,missing,quantity,unit,max,rms,order_max,order_rms");
    std::size_t rows = 0;
    for (const auto& s : r.series)
        for (const auto& l : s.levels)
            for (Quantity q : lskit::allQuantities()) {
                ASSERT_TRUE(std::getline(in, line));
                const auto f = splitCsv(line);
                ASSERT_EQ(f.size(), 12u) << line;
                EXPECT_EQ(f[0], lskit::testSurfaceName(s.surface));
                EXPECT_EQ(f[1], lskit::accuracyMethodName(s.method));
                EXPECT_EQ(f[2], lskit::isGridMethod(s.method) ? "grid" : "function");
                EXPECT_EQ(std::stod(f[3]), l.step);
                EXPECT_EQ(std::stoul(f[4]), l.samples);
                EXPECT_EQ(std::stoul(f[5]), l.missing);
                EXPECT_EQ(f[6], lskit::quantityName(q));
                EXPECT_EQ(f[7], lskit::quantityUnit(q));
                const auto& e = l.error[std::size_t(q)];
                const auto& o = l.order[std::size_t(q)];
                auto same = [&](const std::string& cell, double v) {
                    if (std::isnan(v)) {
                        EXPECT_EQ(cell, "") << line;
                    } else {
                        ASSERT_FALSE(cell.empty()) << line;
                        EXPECT_NEAR(std::stod(cell), v, 1e-8 * std::abs(v)) << line; // %.9g
                    }
                };
                same(f[8], e.max);
                same(f[9], e.rms);
                same(f[10], o.max);
                same(f[11], o.rms);
                ++rows;
            }
    EXPECT_FALSE(std::getline(in, line)) << line;
    EXPECT_EQ(rows, 2u * 3 * 2 * 6);
}

TEST(AccuracyReport, JsonParsesBack)
{
    const auto r = handMadeReport();
    const auto j = nlohmann::json::parse(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Json));
    EXPECT_EQ(j["creator"], lskit::versionString());
    EXPECT_EQ(j["seconds"].get<double>(), 1.25);
    EXPECT_EQ(j["settings"]["levels"], 2);
    EXPECT_EQ(j["settings"]["voxel_sizes"], nlohmann::json({0.25, 0.125}));
    EXPECT_EQ(j["settings"]["epsilons"], nlohmann::json({1e-2, 1e-3}));
    EXPECT_EQ(j["settings"]["surfaces"], nlohmann::json({"sphere", "torus"}));
    EXPECT_EQ(j["settings"]["operators"], nlohmann::json({"central2", "central4", "fd_distance"}));
    ASSERT_EQ(j["series"].size(), r.series.size());
    for (std::size_t k = 0; k < r.series.size(); ++k) {
        const auto& s = r.series[k];
        const auto& js = j["series"][k];
        EXPECT_EQ(js["surface"], lskit::testSurfaceName(s.surface));
        EXPECT_EQ(js["description"], lskit::describeTestSurface(s.surface));
        EXPECT_EQ(js["operator"], lskit::accuracyMethodName(s.method));
        ASSERT_EQ(js["levels"].size(), s.levels.size());
        for (std::size_t i = 0; i < s.levels.size(); ++i) {
            const auto& jl = js["levels"][i];
            EXPECT_EQ(jl["step"].get<double>(), s.levels[i].step);
            EXPECT_EQ(jl["samples"].get<std::size_t>(), s.levels[i].samples);
            for (Quantity q : lskit::allQuantities()) {
                const auto& e = s.levels[i].error[std::size_t(q)];
                const auto& je = jl["errors"][lskit::quantityName(q)];
                if (std::isnan(e.max)) {
                    EXPECT_TRUE(je["max"].is_null());
                    EXPECT_TRUE(je["rms"].is_null());
                } else {
                    EXPECT_EQ(je["max"].get<double>(), e.max); // round-trip precision
                    EXPECT_EQ(je["rms"].get<double>(), e.rms);
                }
                EXPECT_EQ(je["order_max"].is_null(), i == 0 || std::isnan(e.max));
            }
        }
    }
}

// The level-set operations' section in all three formats, from hand-made rows (the measurement
// itself is LevelSetOpAccuracy.EveryOperationIsNearItsExactAnswer in level_set_ops_test.cc).
TEST(AccuracyReport, LevelSetOpsInEveryFormat)
{
    lskit::AccuracyReport r = handMadeReport();
    lskit::LevelSetOpAccuracy a;
    a.operation = "offset +0.1";
    a.shape = "sphere r=0.5";
    a.path = "scene";
    a.exact = "|p| − 0.6";
    a.voxelSize = 0.025;
    a.voxels = 1234;
    a.maxError = 3.5e-4;
    a.meanError = 1.25e-4;
    a.rmsError = 2.5e-4;
    r.levelSetOps.push_back(a);
    a.path = "grid";
    a.maxError = 7e-3;
    r.levelSetOps.push_back(a);

    const std::string md = lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Markdown);
    EXPECT_TRUE(lskit_test::contains(md, "## Level-set operations against their exact answers")) << md;
    EXPECT_TRUE(lskit_test::contains(md, "at voxel size 0.025"));
    EXPECT_TRUE(lskit_test::contains(md, R"(| offset +0.1 | sphere r=0.5 | scene | \|p\| − 0.6 | 1234 | 3.50e-04 | 1.25e-04 | 2.50e-04 |)"))
        << md;
    EXPECT_TRUE(lskit_test::contains(md, R"(| offset +0.1 | sphere r=0.5 | grid | \|p\| − 0.6 | 1234 | 7.00e-03 |)"));

    std::istringstream csv(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Csv));
    std::string line;
    std::vector<std::vector<std::string>> ops;
    while (std::getline(csv, line))
        if (line.find("level_set_op_") != std::string::npos) ops.push_back(splitCsv(line));
    ASSERT_EQ(ops.size(), 2u);
    for (const auto& f : ops) ASSERT_EQ(f.size(), 12u);
    EXPECT_EQ(ops[0][0], "sphere r=0.5");
    EXPECT_EQ(ops[0][1], "offset +0.1");
    EXPECT_EQ(ops[0][2], "level_set_op_scene");
    EXPECT_EQ(ops[1][2], "level_set_op_grid");
    EXPECT_DOUBLE_EQ(std::stod(ops[0][3]), 0.025);
    EXPECT_EQ(ops[0][4], "1234");
    EXPECT_EQ(ops[0][6], "distance");
    EXPECT_EQ(ops[0][7], "voxel");
    EXPECT_DOUBLE_EQ(std::stod(ops[0][8]), 3.5e-4);
    EXPECT_DOUBLE_EQ(std::stod(ops[0][9]), 2.5e-4);
    EXPECT_TRUE(ops[0][10].empty() && ops[0][11].empty());

    const auto j = nlohmann::json::parse(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Json));
    ASSERT_EQ(j["level_set_ops"].size(), 2u);
    const auto& o = j["level_set_ops"][0];
    EXPECT_EQ(o["operation"], "offset +0.1");
    EXPECT_EQ(o["shape"], "sphere r=0.5");
    EXPECT_EQ(o["path"], "scene");
    EXPECT_EQ(o["exact"], "|p| − 0.6");
    EXPECT_EQ(o["voxels"], 1234);
    EXPECT_DOUBLE_EQ(o["voxel_size"].get<double>(), 0.025);
    EXPECT_DOUBLE_EQ(o["max"].get<double>(), 3.5e-4);
    EXPECT_DOUBLE_EQ(o["mean"].get<double>(), 1.25e-4);
    EXPECT_DOUBLE_EQ(o["rms"].get<double>(), 2.5e-4);

    // Without rows, no section (and an empty JSON array).
    r.levelSetOps.clear();
    EXPECT_FALSE(lskit_test::contains(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Markdown), "Level-set operations"));
    EXPECT_TRUE(nlohmann::json::parse(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Json))["level_set_ops"].empty());
}

// The warped shapes' section in all three formats, from a hand-made row (the measurement itself
// is WarpAccuracy.* in warp_test.cc).
TEST(AccuracyReport, WarpsInEveryFormat)
{
    lskit::AccuracyReport r = handMadeReport();
    lskit::WarpAccuracy a;
    a.warp = "bend radius 0.6";
    a.shape = "box 1.2×0.3×0.4";
    a.reference = "closed form";
    a.voxelSize = 0.025;
    a.distanceVoxels = 4321;
    a.distanceMax = 3.5e-4;
    a.distanceRms = 1.5e-4;
    a.curvatureVoxels = 321;
    a.curvatureMax = 0.125;
    a.curvatureRms = 0.0625;
    a.curvatureScale = 1.1;
    r.warps.push_back(a);

    const std::string md = lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Markdown);
    EXPECT_TRUE(lskit_test::contains(md, "## Warped shapes: distances and curvature against a reference")) << md;
    EXPECT_TRUE(lskit_test::contains(md, "at voxel size 0.025")) << md;
    // Ten columns: the bars of |H_ref| in the header are escaped.
    EXPECT_TRUE(lskit_test::contains(md, R"(| H voxels | H max | H RMS | max \|H_ref\| |)")) << md;
    EXPECT_TRUE(lskit_test::contains(
        md, "| bend radius 0.6 | box 1.2×0.3×0.4 | closed form | 4321 | 3.50e-04 | 1.50e-04 | 321 | 1.25e-01 | 6.25e-02 | 1.10e+00 |"))
        << md;

    std::istringstream csv(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Csv));
    std::string line;
    std::vector<std::vector<std::string>> rows;
    while (std::getline(csv, line))
        if (line.find(",warp,") != std::string::npos) rows.push_back(splitCsv(line));
    ASSERT_EQ(rows.size(), 2u);
    for (const auto& f : rows) ASSERT_EQ(f.size(), 12u);
    EXPECT_EQ(rows[0][0], "box 1.2×0.3×0.4");
    EXPECT_EQ(rows[0][1], "bend radius 0.6");
    EXPECT_DOUBLE_EQ(std::stod(rows[0][3]), 0.025);
    EXPECT_EQ(rows[0][4], "4321");
    EXPECT_EQ(rows[0][6], "distance");
    EXPECT_EQ(rows[0][7], "voxel");
    EXPECT_DOUBLE_EQ(std::stod(rows[0][8]), 3.5e-4);
    EXPECT_EQ(rows[1][4], "321");
    EXPECT_EQ(rows[1][6], "mean_curvature");
    EXPECT_EQ(rows[1][7], "1/length");
    EXPECT_DOUBLE_EQ(std::stod(rows[1][8]), 0.125);
    EXPECT_DOUBLE_EQ(std::stod(rows[1][9]), 0.0625);

    const auto j = nlohmann::json::parse(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Json));
    ASSERT_EQ(j["warps"].size(), 1u);
    const auto& o = j["warps"][0];
    EXPECT_EQ(o["warp"], "bend radius 0.6");
    EXPECT_EQ(o["reference"], "closed form");
    EXPECT_EQ(o["distance"]["voxels"], 4321);
    EXPECT_DOUBLE_EQ(o["distance"]["rms"].get<double>(), 1.5e-4);
    EXPECT_DOUBLE_EQ(o["mean_curvature"]["max"].get<double>(), 0.125);
    EXPECT_DOUBLE_EQ(o["mean_curvature"]["reference_max"].get<double>(), 1.1);

    r.warps.clear();
    EXPECT_FALSE(lskit_test::contains(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Markdown), "Warped shapes"));
    EXPECT_TRUE(nlohmann::json::parse(lskit::formatAccuracyReport(r, lskit::AccuracyReportFormat::Json))["warps"].empty());
}

TEST(AccuracyPlot, OneMarkerPerOperatorAndForm)
{
    std::set<lskit::PlotMarker> seen;
    std::size_t pairs = 0;
    for (AccuracyMethod m : lskit::allAccuracyMethods())
        for (bool lap : {false, true}) {
            if (lskit::isGridMethod(m) && lap) {
                // grid curves have no Laplacian form: the flag changes nothing
                EXPECT_EQ(lskit::accuracyPlotMarker(m, true), lskit::accuracyPlotMarker(m, false));
                continue;
            }
            seen.insert(lskit::accuracyPlotMarker(m, lap));
            ++pairs;
        }
    EXPECT_EQ(pairs, 7u);
    EXPECT_EQ(seen.size(), pairs); // no marker means two things
}

TEST(AccuracyPlot, SlopeLabelsCoverNoData)
{
    lskit::AccuracySettings s;
    s.levels = 3;
    s.coarsest = 0.125;
    s.surfaces = {TestSurface::Sphere, TestSurface::Ellipsoid, TestSurface::Torus};
    s.epsilons = {1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6};
    s.functionSamples = 40;
    s.levelSetOps = false;
    s.warps = false;
    const auto plot = lskit::drawAccuracyPlot(lskit::runAccuracy(s));
    const lskit::Image& img = plot.image;
    EXPECT_EQ(img.width(), 1580);
    EXPECT_EQ(img.height(), 920);
    if (img.textWidth("slope 2", 12) == 0) GTEST_SKIP() << "no font: no labels to place";
    // panels (a)-(c): slopes 2 and 4, (d): 2, 4 and -2, each drawn where its anchor (half a
    // decade below the lowest curve) lies inside the panel: (a) and (b) have both
    EXPECT_GE(plot.slopeLabels.size(), 4u);
    EXPECT_LE(plot.slopeLabels.size(), 9u);
    for (std::size_t i = 0; i < plot.slopeLabels.size(); ++i) {
        const auto& b = plot.slopeLabels[i];
        for (std::size_t k = 0; k < i; ++k) {
            const auto& o = plot.slopeLabels[k];
            EXPECT_FALSE(b.x0 <= o.x1 && o.x0 <= b.x1 && b.y0 <= o.y1 && o.y0 <= b.y1) << "labels " << k << " and " << i;
        }
        // The curves are drawn in the surface colours, over the labels: a coloured pixel inside a
        // label's box is data covered by (or covering) the label. Text, grid and slopes are grey.
        std::size_t coloured = 0;
        for (int y = b.y0; y <= b.y1; ++y)
            for (int x = b.x0; x <= b.x1; ++x) {
                const auto p = img.pixel(x, y);
                const int hi = std::max({p[0], p[1], p[2]}), lo = std::min({p[0], p[1], p[2]});
                if (hi - lo > 24) ++coloured;
            }
        EXPECT_EQ(coloured, 0u) << "label " << i << " at " << b.x0 << "," << b.y0;
    }
}

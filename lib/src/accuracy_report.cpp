// SPDX-License-Identifier: Apache-2.0
#include "lskit/accuracy_report.h"

#include "lskit/build.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <ostream>
#include <sstream>

namespace lskit {

namespace {

/// Text for a Markdown table cell: a '|' inside it would end the cell (the exact answers read
/// "|p| − 0.6"), so it is escaped as "\\|".
std::string cell(const std::string& text)
{
    std::string out;
    for (char ch : text) {
        if (ch == '|') out += '\\';
        out += ch;
    }
    return out;
}

std::string sci(double v)
{
    if (std::isnan(v)) return "—";
    char b[32];
    std::snprintf(b, sizeof b, "%.2e", v);
    return b;
}

std::string fixed2(double v)
{
    if (std::isnan(v)) return "—";
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", v);
    return b;
}

std::string stepLabel(double s)
{
    char b[32];
    std::snprintf(b, sizeof b, "%g", s);
    return b;
}

std::vector<const AccuracySeries*> seriesOf(const AccuracyReport& r, bool grid)
{
    std::vector<const AccuracySeries*> v;
    for (const auto& s : r.series)
        if (isGridMethod(s.method) == grid) v.push_back(&s);
    return v;
}

bool measured(const std::vector<const AccuracySeries*>& ss, Quantity q)
{
    for (const auto* s : ss)
        for (const auto& l : s->levels)
            if (!std::isnan(l.error[std::size_t(q)].max)) return true;
    return false;
}

const char* quantityTitle(Quantity q)
{
    switch (q) {
    case Quantity::NormalAngle: return "Normal angle error";
    case Quantity::GradientNorm: return "| |∇φ| − 1 |";
    case Quantity::MeanCurvature: return "Mean curvature H error";
    case Quantity::GaussianCurvature: return "Gaussian curvature K error";
    case Quantity::Principal: return "Principal curvatures max(|Δk1|, |Δk2|)";
    case Quantity::LaplacianH: return "Laplacian form ½∇²φ − H";
    }
    return "";
}

void markdownTable(std::ostream& o, const std::vector<const AccuracySeries*>& ss, const std::vector<double>& steps,
                   Quantity q, bool rms, bool grid)
{
    const std::size_t qi = std::size_t(q);
    o << "| surface | " << (grid ? "operator" : "field") << " |";
    for (double s : steps) o << " " << (grid ? "h=" : "ε=") << stepLabel(s) << " |";
    o << "\n|---|---|";
    for (std::size_t i = 0; i < steps.size(); ++i) o << "---|";
    o << "\n";
    for (const auto* s : ss) {
        if (std::isnan(s->levels.front().error[qi].max) && (s->levels.size() < 2 || std::isnan(s->levels[1].error[qi].max)))
            continue; // the method does not provide this quantity
        o << "| " << testSurfaceName(s->surface) << " | " << accuracyMethodName(s->method) << " |";
        for (const auto& l : s->levels) {
            const ErrorNorms& e = l.error[qi];
            const ErrorNorms& p = l.order[qi];
            o << " " << sci(rms ? e.rms : e.max);
            const double ord = rms ? p.rms : p.max;
            if (!std::isnan(ord)) o << " (" << fixed2(ord) << ")";
            o << " |";
        }
        o << "\n";
    }
    o << "\n";
}

} // namespace

void writeAccuracyMarkdown(std::ostream& o, const AccuracyReport& r)
{
    const AccuracySettings& S = r.settings;
    o << "# lskit accuracy report\n\n";
    o << versionString() << "; " << r.voxelSizes.size() << " voxel sizes " << stepLabel(r.voxelSizes.front()) << " … "
      << stepLabel(r.voxelSizes.back()) << " (halving); function-operator steps ε = ";
    for (std::size_t i = 0; i < S.epsilons.size(); ++i) o << (i ? ", " : "") << stepLabel(S.epsilons[i]);
    char t[64];
    std::snprintf(t, sizeof t, "%.1f", r.seconds);
    o << "; " << t << " s.\n\n";
    o << "Errors are absolute (radians, 1, 1/length, 1/length²) at voxel centres within one voxel of the surface,"
         " against the exact closest point's normal and curvatures corrected to the level set through the voxel"
         " (kᵢ/(1 + d·kᵢ)). In parentheses: the observed order log(e_prev/e)/log(step_prev/step).\n\n";
    o << "Surfaces:\n";
    for (TestSurface s : S.surfaces) o << "- `" << testSurfaceName(s) << "`: " << describeTestSurface(s) << "\n";
    o << "\n";

    const auto grid = seriesOf(r, true), fn = seriesOf(r, false);
    // Headline: the max H error of central2 and central4 side by side.
    const std::vector<AccuracySummaryRow> summary = accuracySummary(r);
    if (!summary.empty()) {
        o << "## Summary: max mean-curvature error, central2 / central4 (ratio)\n\n| surface |";
        for (double h : r.voxelSizes) o << " h=" << stepLabel(h) << " |";
        o << "\n|---|";
        for (std::size_t i = 0; i < r.voxelSizes.size(); ++i) o << "---|";
        o << "\n";
        for (const AccuracySummaryRow& row : summary) {
            o << "| " << testSurfaceName(row.surface) << " |";
            for (const AccuracySummaryCell& c : row.cells) {
                char cell[96];
                std::snprintf(cell, sizeof cell, " %s / %s (%.0f×) |", sci(c.central2).c_str(), sci(c.central4).c_str(),
                              c.ratio);
                o << cell;
            }
            o << "\n";
        }
        o << "\nEach cell: the central2 error / the central4 error (the ratio central2 ÷ central4: how many times "
             "smaller central4's error is).\n\n";
    }
    if (!grid.empty()) {
        o << "## Grid operators (exact level sets, float grids)\n\n";
        o << "Sample voxels per level:\n\n| surface |";
        for (double h : r.voxelSizes) o << " h=" << stepLabel(h) << " |";
        o << "\n|---|";
        for (std::size_t i = 0; i < r.voxelSizes.size(); ++i) o << "---|";
        o << "\n";
        for (TestSurface s : S.surfaces) {
            const AccuracySeries* first = nullptr;
            for (const auto* g : grid)
                if (g->surface == s) {
                    first = g;
                    break;
                }
            if (!first) continue;
            o << "| " << testSurfaceName(s) << " |";
            for (const auto& l : first->levels) o << " " << l.samples << (l.missing ? " (" + std::to_string(l.missing) + " missing)" : "") << " |";
            o << "\n";
        }
        o << "\n";
        for (Quantity q : allQuantities()) {
            if (!measured(grid, q)) continue;
            for (bool rms : {false, true}) {
                o << "### " << quantityTitle(q) << " (" << quantityUnit(q) << "), " << (rms ? "RMS" : "L∞") << "\n\n";
                markdownTable(o, grid, r.voxelSizes, q, rms, true);
            }
        }
    }
    if (!r.levelSetOps.empty()) {
        o << "## Level-set operations against their exact answers\n\n";
        o << "Each operation on a shape with a closed-form result, at voxel size " << stepLabel(r.levelSetOps.front().voxelSize)
          << ", compared at every active voxel of the result (|φ − exact|, in voxels). Path `scene`: the scene node"
             " (`lskit build`); `grid`: the grid operation on a rasterized level set (`lskit filter`).\n\n";
        o << "| operation | shape | path | exact answer | voxels | max (voxels) | mean (voxels) | RMS (voxels) |\n"
             "|---|---|---|---|---|---|---|---|\n";
        for (const LevelSetOpAccuracy& a : r.levelSetOps)
            o << "| " << cell(a.operation) << " | " << cell(a.shape) << " | " << cell(a.path) << " | " << cell(a.exact) << " | " << a.voxels
              << " | " << sci(a.maxError) << " | " << sci(a.meanError) << " | " << sci(a.rmsError) << " |\n";
        o << "\n";
    }
    if (!r.warps.empty()) {
        o << "## Warped shapes: distances and curvature against a reference\n\n";
        o << "Each warp built at voxel size " << stepLabel(r.warps.front().voxelSize)
          << " (band ±3 voxels) and compared with a closed form or the same scene built at a quarter of the voxel: "
             "φ at the band voxels (in voxels), and the mean curvature H of `lskit analyze` (central2) at the voxels "
             "within one voxel of the surface, away from edges and rims (in 1/length). A redistancing error of e voxels "
             "at one voxel is a spike of about 3e/h in H: the largest |H − H_ref| bounds them. |H_ref| is the largest "
             "reference curvature compared (0: flat faces only).\n\n";
        o << "| warp | shape | reference | φ voxels | φ max (voxels) | φ RMS (voxels) | H voxels | H max | H RMS | max \\|H_ref\\| |\n"
             "|---|---|---|---|---|---|---|---|---|---|\n";
        for (const WarpAccuracy& a : r.warps)
            o << "| " << cell(a.warp) << " | " << cell(a.shape) << " | " << cell(a.reference) << " | " << a.distanceVoxels
              << " | " << sci(a.distanceMax) << " | " << sci(a.distanceRms) << " | " << a.curvatureVoxels << " | "
              << sci(a.curvatureMax) << " | " << sci(a.curvatureRms) << " | " << sci(a.curvatureScale) << " |\n";
        o << "\n";
    }
    if (!fn.empty()) {
        o << "## Function operators (step ε, double precision, at " << fn.front()->levels.front().samples
          << " surface points or fewer per surface)\n\n";
        o << "`fd_distance`: on the exact signed distance; `fd_algebraic`: on the algebraic value (f = pᵀQp; the "
             "torus's quartic). H is the nested-divergence form ½∇·(∇f/|∇f|); `laplacian_h` is the lab's ½Δf, "
             "right only for a distance.\n\n";
        for (Quantity q : allQuantities()) {
            if (!measured(fn, q)) continue;
            o << "### " << quantityTitle(q) << " (" << quantityUnit(q) << "), L∞\n\n";
            markdownTable(o, fn, S.epsilons, q, false, false);
        }
    }
}

void writeAccuracyCsv(std::ostream& o, const AccuracyReport& r)
{
    o << "surface,operator,kind,step,samples,missing,quantity,unit,max,rms,order_max,order_rms\n";
    auto num = [](double v) {
        if (std::isnan(v)) return std::string();
        char b[40];
        std::snprintf(b, sizeof b, "%.9g", v);
        return std::string(b);
    };
    for (const auto& s : r.series)
        for (const auto& l : s.levels)
            for (Quantity q : allQuantities()) {
                const std::size_t qi = std::size_t(q);
                o << testSurfaceName(s.surface) << "," << accuracyMethodName(s.method) << ","
                  << (isGridMethod(s.method) ? "grid" : "function") << "," << num(l.step) << "," << l.samples << ","
                  << l.missing << "," << quantityName(q) << "," << quantityUnit(q) << "," << num(l.error[qi].max) << ","
                  << num(l.error[qi].rms) << "," << num(l.order[qi].max) << "," << num(l.order[qi].rms) << "\n";
            }
    // The level-set operations: surface = the shape, operator = the operation, kind =
    // level_set_op_scene / level_set_op_grid, step = the voxel size, quantity distance in voxels.
    for (const LevelSetOpAccuracy& a : r.levelSetOps)
        o << a.shape << "," << a.operation << ",level_set_op_" << a.path << "," << num(a.voxelSize) << "," << a.voxels
          << ",0,distance,voxel," << num(a.maxError) << "," << num(a.rmsError) << ",,\n";
    // The warped shapes: surface = the shape, operator = the warp, kind warp, step = the voxel
    // size; two rows, quantity distance (voxel) and mean_curvature (1/length).
    for (const WarpAccuracy& a : r.warps) {
        o << a.shape << "," << a.warp << ",warp," << num(a.voxelSize) << "," << a.distanceVoxels << ",0,distance,voxel,"
          << num(a.distanceMax) << "," << num(a.distanceRms) << ",,\n";
        o << a.shape << "," << a.warp << ",warp," << num(a.voxelSize) << "," << a.curvatureVoxels
          << ",0,mean_curvature,1/length," << num(a.curvatureMax) << "," << num(a.curvatureRms) << ",,\n";
    }
}

namespace {
nlohmann::json jnum(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }
} // namespace

void writeAccuracyJson(std::ostream& o, const AccuracyReport& r)
{
    using nlohmann::json;
    const AccuracySettings& S = r.settings;
    json j;
    j["creator"] = versionString();
    j["seconds"] = r.seconds;
    json st;
    st["levels"] = S.levels;
    st["coarsest"] = S.coarsest;
    st["voxel_sizes"] = r.voxelSizes;
    st["epsilons"] = S.epsilons;
    st["function_samples"] = S.functionSamples;
    st["surfaces"] = json::array();
    for (TestSurface s : S.surfaces) st["surfaces"].push_back(testSurfaceName(s));
    st["operators"] = json::array();
    for (AccuracyMethod m : S.methods) st["operators"].push_back(accuracyMethodName(m));
    j["settings"] = st;
    j["series"] = json::array();
    for (const auto& s : r.series) {
        json js;
        js["surface"] = testSurfaceName(s.surface);
        js["description"] = describeTestSurface(s.surface);
        js["operator"] = accuracyMethodName(s.method);
        js["kind"] = isGridMethod(s.method) ? "grid" : "function";
        js["levels"] = json::array();
        for (const auto& l : s.levels) {
            json jl;
            jl["step"] = l.step;
            jl["samples"] = l.samples;
            jl["missing"] = l.missing;
            jl["seconds"] = l.seconds;
            json errs = json::object();
            for (Quantity q : allQuantities()) {
                const std::size_t qi = std::size_t(q);
                errs[quantityName(q)] = {{"max", jnum(l.error[qi].max)},
                                         {"rms", jnum(l.error[qi].rms)},
                                         {"order_max", jnum(l.order[qi].max)},
                                         {"order_rms", jnum(l.order[qi].rms)}};
            }
            jl["errors"] = errs;
            js["levels"].push_back(jl);
        }
        j["series"].push_back(js);
    }
    j["level_set_ops"] = json::array();
    for (const LevelSetOpAccuracy& a : r.levelSetOps)
        j["level_set_ops"].push_back({{"operation", a.operation},
                                      {"shape", a.shape},
                                      {"path", a.path},
                                      {"exact", a.exact},
                                      {"voxel_size", a.voxelSize},
                                      {"voxels", a.voxels},
                                      {"max", a.maxError},
                                      {"mean", a.meanError},
                                      {"rms", a.rmsError}});
    j["warps"] = json::array();
    for (const WarpAccuracy& a : r.warps)
        j["warps"].push_back({{"warp", a.warp},
                              {"shape", a.shape},
                              {"reference", a.reference},
                              {"voxel_size", a.voxelSize},
                              {"distance", {{"voxels", a.distanceVoxels}, {"max", a.distanceMax}, {"rms", a.distanceRms}}},
                              {"mean_curvature",
                               {{"voxels", a.curvatureVoxels},
                                {"max", a.curvatureMax},
                                {"rms", a.curvatureRms},
                                {"reference_max", a.curvatureScale}}}});
    o << j.dump(2) << "\n";
}

std::vector<AccuracySummaryRow> accuracySummary(const AccuracyReport& r)
{
    std::vector<AccuracySummaryRow> rows;
    const std::size_t qh = std::size_t(Quantity::MeanCurvature);
    for (TestSurface s : r.settings.surfaces) {
        const AccuracySeries *c2 = r.find(s, AccuracyMethod::Central2), *c4 = r.find(s, AccuracyMethod::Central4);
        if (!c2 || !c4) continue;
        AccuracySummaryRow row{s, {}};
        for (std::size_t i = 0; i < c2->levels.size() && i < c4->levels.size(); ++i) {
            const double a = c2->levels[i].error[qh].max, b = c4->levels[i].error[qh].max;
            row.cells.push_back({c2->levels[i].step, a, b, a / b});
        }
        rows.push_back(std::move(row));
    }
    return rows;
}

std::string formatAccuracyReport(const AccuracyReport& r, AccuracyReportFormat format)
{
    std::ostringstream out;
    switch (format) {
    case AccuracyReportFormat::Markdown: writeAccuracyMarkdown(out, r); break;
    case AccuracyReportFormat::Csv: writeAccuracyCsv(out, r); break;
    case AccuracyReportFormat::Json: writeAccuracyJson(out, r); break;
    }
    return out.str();
}

} // namespace lskit

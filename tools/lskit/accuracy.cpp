// lskit accuracy [--levels N] [--coarsest H] [--surfaces ...] [--operators ...] [--eps ...]
//                [--csv | --json] [--plot FILE.png] [-o FILE] — the stencil accuracy report.
// The sweep is lskit::runAccuracy (accuracy.h); this file only formats and plots it.
#include "cli.h"
#include "options.h"

#include "lskit/accuracy.h"
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/image.h"
#include "lskit/output_set.h"
#include "lskit/vdb_io.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

namespace lskit::cli {

namespace {

struct AccuracyOptions {
    int levels = 5;
    double coarsest = 0.125;
    std::vector<std::string> surfaces, operators; ///< words checked by the CLI's parsing layer
    std::vector<double> eps;
    bool csv = false, json = false;
    std::string plot, output;
};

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

void writeMarkdown(std::ostream& o, const AccuracyReport& r)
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
    // Headline: Central4 vs Central2 max H error.
    bool haveBoth = false;
    for (TestSurface s : S.surfaces)
        haveBoth = haveBoth || (r.find(s, AccuracyMethod::Central2) && r.find(s, AccuracyMethod::Central4));
    if (haveBoth) {
        o << "## Summary: max mean-curvature error, central4 vs central2\n\n| surface |";
        for (double h : r.voxelSizes) o << " h=" << stepLabel(h) << " |";
        o << "\n|---|";
        for (std::size_t i = 0; i < r.voxelSizes.size(); ++i) o << "---|";
        o << "\n";
        for (TestSurface s : S.surfaces) {
            const auto *c2 = r.find(s, AccuracyMethod::Central2), *c4 = r.find(s, AccuracyMethod::Central4);
            if (!c2 || !c4) continue;
            o << "| " << testSurfaceName(s) << " |";
            for (std::size_t i = 0; i < c2->levels.size(); ++i) {
                const double a = c2->levels[i].error[std::size_t(Quantity::MeanCurvature)].max;
                const double b = c4->levels[i].error[std::size_t(Quantity::MeanCurvature)].max;
                char cell[96];
                std::snprintf(cell, sizeof cell, " %s / %s (%.0f×) |", sci(a).c_str(), sci(b).c_str(), a / b);
                o << cell;
            }
            o << "\n";
        }
        o << "\nEach cell: central2 / central4 (ratio).\n\n";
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

void writeCsv(std::ostream& o, const AccuracyReport& r)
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
}

nlohmann::json jnum(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }

void writeJson(std::ostream& o, const AccuracyReport& r)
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
    o << j.dump(2) << "\n";
}

// -------------------------------------------------------------------------------------------------
// The plot: four log-log panels.

const Rgb8 kSurfaceColors[] = {{31, 119, 180}, {255, 127, 14}, {44, 160, 44}, {214, 39, 40},
                               {148, 103, 189}, {140, 86, 75}, {227, 119, 194}};

enum class Marker { Circle, Square, Triangle, Diamond, Cross };

void drawMarker(Image& img, double x, double y, Marker m, Rgb8 c)
{
    const double s = 4.5;
    switch (m) {
    case Marker::Circle:
        for (int i = 0; i < 12; ++i) {
            const double a0 = i * 2 * M_PI / 12, a1 = (i + 1) * 2 * M_PI / 12;
            img.drawLine(x + s * std::cos(a0), y + s * std::sin(a0), x + s * std::cos(a1), y + s * std::sin(a1), c, 1.5);
        }
        break;
    case Marker::Square:
        img.drawLine(x - s, y - s, x + s, y - s, c, 1.5);
        img.drawLine(x + s, y - s, x + s, y + s, c, 1.5);
        img.drawLine(x + s, y + s, x - s, y + s, c, 1.5);
        img.drawLine(x - s, y + s, x - s, y - s, c, 1.5);
        break;
    case Marker::Triangle:
        img.drawLine(x, y - s, x + s, y + s, c, 1.5);
        img.drawLine(x + s, y + s, x - s, y + s, c, 1.5);
        img.drawLine(x - s, y + s, x, y - s, c, 1.5);
        break;
    case Marker::Diamond:
        img.drawLine(x, y - s, x + s, y, c, 1.5);
        img.drawLine(x + s, y, x, y + s, c, 1.5);
        img.drawLine(x, y + s, x - s, y, c, 1.5);
        img.drawLine(x - s, y, x, y - s, c, 1.5);
        break;
    case Marker::Cross:
        img.drawLine(x - s, y - s, x + s, y + s, c, 1.5);
        img.drawLine(x - s, y + s, x + s, y - s, c, 1.5);
        break;
    }
}

struct Curve {
    std::vector<double> x, y;
    Rgb8 color;
    Marker marker;
    double width;
};

struct Panel {
    std::string title, xlabel;
    std::vector<Curve> curves;
    std::vector<double> slopes; // reference slopes
};

std::string decadeLabel(int e)
{
    if (e == 0) return "1";
    return "1e" + std::to_string(e);
}

void drawPanel(Image& img, int x0, int y0, int w, int h, const Panel& p)
{
    const Rgb8 black{0, 0, 0}, grey{200, 200, 200}, dark{90, 90, 90};
    const int left = x0 + 70, right = x0 + w - 15, top = y0 + 34, bottom = y0 + h - 48;
    img.drawText(x0 + 10, y0 + 20, p.title, black, 15);
    double xmin = HUGE_VAL, xmax = -HUGE_VAL, ymin = HUGE_VAL, ymax = -HUGE_VAL;
    for (const Curve& c : p.curves)
        for (std::size_t i = 0; i < c.x.size(); ++i)
            if (c.x[i] > 0 && c.y[i] > 0 && std::isfinite(c.y[i])) {
                xmin = std::min(xmin, c.x[i]);
                xmax = std::max(xmax, c.x[i]);
                ymin = std::min(ymin, c.y[i]);
                ymax = std::max(ymax, c.y[i]);
            }
    // errors at double round-off (e.g. K of a cylinder, exactly 0 up to 1e-16) would squash the
    // axis: the range spans at most 9 decades below the largest error; lower points are not drawn
    ymin = std::max(ymin, ymax * 1e-9);
    img.drawLine(left, bottom, right, bottom, black, 1.2);
    img.drawLine(left, top, left, bottom, black, 1.2);
    if (!(xmin <= xmax)) {
        img.drawText(left + 20, (top + bottom) / 2, "no data", dark, 14);
        return;
    }
    // x: the data range padded by 0.12 decade; ticks at the data steps (decades when many)
    const double lx0 = std::log10(xmin) - 0.12, lx1 = std::log10(xmax) + 0.12;
    int ey0 = int(std::floor(std::log10(ymin) + 1e-9)), ey1 = int(std::ceil(std::log10(ymax) - 1e-9));
    if (ey0 == ey1) ++ey1;
    auto X = [&](double v) { return left + (std::log10(v) - lx0) / (lx1 - lx0) * (right - left); };
    auto Y = [&](double v) { return bottom - (std::log10(v) - ey0) / double(ey1 - ey0) * (bottom - top); };
    std::vector<double> ticks;
    for (const Curve& c : p.curves)
        for (double x : c.x)
            if (x > 0 && std::find(ticks.begin(), ticks.end(), x) == ticks.end()) ticks.push_back(x);
    if (ticks.size() > 10) {
        ticks.clear();
        for (int e = int(std::ceil(lx0)); e <= int(std::floor(lx1)); ++e) ticks.push_back(std::pow(10.0, e));
    }
    for (double t : ticks) {
        const double xx = X(t);
        img.drawLine(xx, top, xx, bottom, grey, 1.0);
        char l[32];
        std::snprintf(l, sizeof l, "%g", t);
        img.drawText(int(xx) - img.textWidth(l, 12) / 2, bottom + 16, l, black, 12);
    }
    const int ystep = std::max(1, (ey1 - ey0 + 7) / 8);
    for (int e = ey0; e <= ey1; e += ystep) {
        const double yy = Y(std::pow(10.0, e));
        img.drawLine(left, yy, right, yy, grey, 1.0);
        const std::string l = decadeLabel(e);
        img.drawText(left - 6 - img.textWidth(l, 12), int(yy) + 4, l, black, 12);
    }
    img.drawText((left + right) / 2 - img.textWidth(p.xlabel, 13) / 2, bottom + 36, p.xlabel, black, 13);
    // Reference slopes (error ∝ step^s), dashed, anchored half a decade below the lowest curve at
    // the largest step (s > 0) or at the smallest step (s < 0), clipped to the panel.
    for (double s : p.slopes) {
        const double ax = s > 0 ? xmax : xmin;
        double ay = HUGE_VAL;
        for (const Curve& c : p.curves)
            for (std::size_t i = 0; i < c.x.size(); ++i)
                if (c.x[i] == ax && c.y[i] > 0 && std::isfinite(c.y[i])) ay = std::min(ay, c.y[i]);
        if (!std::isfinite(ay)) continue;
        const double la = std::log10(ax), lya = std::log10(ay) - 0.5;
        const double lb = s > 0 ? std::log10(xmin) : std::log10(xmax);
        double lyb = lya + s * (lb - la), lbx = lb;
        if (lyb < ey0) {
            lbx = la + (ey0 - lya) / s;
            lyb = ey0;
        }
        if (lyb > ey1) {
            lbx = la + (ey1 - lya) / s;
            lyb = ey1;
        }
        if (lya < ey0 || lya > ey1) continue;
        const double px0 = X(std::pow(10.0, la)), py0 = Y(std::pow(10.0, lya));
        const double px1 = X(std::pow(10.0, lbx)), py1 = Y(std::pow(10.0, lyb));
        const int dashes = 24;
        for (int i = 0; i < dashes; i += 2)
            img.drawLine(px0 + (px1 - px0) * i / dashes, py0 + (py1 - py0) * i / dashes,
                         px0 + (px1 - px0) * (i + 1) / dashes, py0 + (py1 - py0) * (i + 1) / dashes, dark, 1.4);
        char lab[32];
        std::snprintf(lab, sizeof lab, "slope %g", s);
        const int tw = img.textWidth(lab, 12);
        // label at the far end of the line, where the slopes have separated
        const int tx = s > 0 ? int(px1) + 6 : int(px1) - tw - 6;
        img.drawText(std::max(left + 2, std::min(tx, right - tw)), std::max(top + 12, int(py1) - 4), lab, dark, 12);
    }
    for (const Curve& c : p.curves) {
        double px = NAN, py = NAN;
        for (std::size_t i = 0; i < c.x.size(); ++i) {
            if (!(c.x[i] > 0 && c.y[i] >= ymin && std::isfinite(c.y[i]))) {
                px = py = NAN;
                continue;
            }
            const double xx = X(c.x[i]), yy = Y(c.y[i]);
            if (!std::isnan(px)) img.drawLine(px, py, xx, yy, c.color, c.width);
            drawMarker(img, xx, yy, c.marker, c.color);
            px = xx;
            py = yy;
        }
    }
}

Marker markerOf(AccuracyMethod m, bool laplacian)
{
    switch (m) {
    case AccuracyMethod::Central2: return Marker::Circle;
    case AccuracyMethod::Weno5: return Marker::Triangle;
    case AccuracyMethod::Central4: return Marker::Square;
    case AccuracyMethod::FdDistance: return laplacian ? Marker::Diamond : Marker::Circle;
    case AccuracyMethod::FdAlgebraic: return laplacian ? Marker::Cross : Marker::Square;
    }
    return Marker::Circle;
}

Image drawPlot(const AccuracyReport& r)
{
    const int pw = 640, ph = 440, legendW = 300;
    Image img(2 * pw + legendW, 2 * ph + 40);
    img.drawText(12, 26, "lskit accuracy: L-infinity error near the surface vs step (log-log)", {0, 0, 0}, 18);
    auto surfaceIndex = [&](TestSurface s) { return int(s); };
    auto gridPanel = [&](Quantity q, const std::string& title) {
        Panel p{title, "voxel size h (world units)", {}, {2.0, 4.0}};
        for (const auto& s : r.series) {
            if (!isGridMethod(s.method)) continue;
            Curve c{{}, {}, kSurfaceColors[surfaceIndex(s.surface)], markerOf(s.method, false),
                    s.method == AccuracyMethod::Central4 ? 2.2 : 1.2};
            for (const auto& l : s.levels) {
                c.x.push_back(l.step);
                c.y.push_back(l.error[std::size_t(q)].max);
            }
            p.curves.push_back(c);
        }
        return p;
    };
    const Panel a = gridPanel(Quantity::MeanCurvature, "(a) grid: mean curvature H, max error (1/length)");
    const Panel b = gridPanel(Quantity::NormalAngle, "(b) grid: normal angle, max error (rad)");
    const Panel c = gridPanel(Quantity::GaussianCurvature, "(c) grid: Gaussian curvature K, max error (1/length^2)");
    Panel d{"(d) function operators: H, max error (1/length)", "finite-difference step eps (world units)", {}, {2.0, 4.0, -2.0}};
    for (const auto& s : r.series) {
        if (isGridMethod(s.method)) continue;
        for (bool lap : {false, true}) {
            Curve cv{{}, {}, kSurfaceColors[surfaceIndex(s.surface)], markerOf(s.method, lap), lap ? 1.0 : 1.8};
            for (const auto& l : s.levels) {
                cv.x.push_back(l.step);
                cv.y.push_back(l.error[std::size_t(lap ? Quantity::LaplacianH : Quantity::MeanCurvature)].max);
            }
            d.curves.push_back(cv);
        }
    }
    drawPanel(img, 0, 40, pw, ph, a);
    drawPanel(img, pw, 40, pw, ph, b);
    drawPanel(img, 0, 40 + ph, pw, ph, c);
    drawPanel(img, pw, 40 + ph, pw, ph, d);
    // legend
    const int lx = 2 * pw + 10;
    int ly = 90;
    const Rgb8 black{0, 0, 0};
    img.drawText(lx, ly, "surfaces (colour)", black, 14);
    ly += 22;
    for (TestSurface s : r.settings.surfaces) {
        const Rgb8 col = kSurfaceColors[surfaceIndex(s)];
        img.drawLine(lx, ly - 5, lx + 30, ly - 5, col, 2.5);
        img.drawText(lx + 40, ly, testSurfaceName(s), black, 13);
        ly += 20;
    }
    ly += 16;
    img.drawText(lx, ly, "operators (marker)", black, 14);
    ly += 22;
    struct Entry {
        Marker m;
        const char* text;
    };
    const Entry entries[] = {{Marker::Circle, "central2 (a-c) / fd_distance div (d)"},
                             {Marker::Triangle, "weno5 (b)"},
                             {Marker::Square, "central4 (a-c) / fd_algebraic div (d)"},
                             {Marker::Diamond, "fd_distance Laplacian (d)"},
                             {Marker::Cross, "fd_algebraic Laplacian (d)"}};
    for (const Entry& e : entries) {
        drawMarker(img, lx + 15, ly - 5, e.m, {60, 60, 60});
        img.drawText(lx + 32, ly, e.text, black, 12);
        ly += 20;
    }
    ly += 16;
    img.drawText(lx, ly, "thick line: central4", black, 12);
    ly += 18;
    img.drawText(lx, ly, "dashed: reference slopes", black, 12);
    ly += 18;
    img.drawText(lx, ly, "(d) slope -2: round-off ~ u/eps^2", black, 12);
    return img;
}

int runAccuracyVerb(const AccuracyOptions& o, const Common& c)
{
    AccuracySettings s;
    s.levels = o.levels;
    s.coarsest = o.coarsest;
    if (!o.surfaces.empty()) {
        s.surfaces.clear();
        for (const std::string& w : o.surfaces) s.surfaces.push_back(parseTestSurface(w));
    }
    if (!o.operators.empty()) {
        s.methods.clear();
        for (const std::string& w : o.operators)
            for (AccuracyMethod m : allAccuracyMethods())
                if (w == accuracyMethodName(m) || (w == "fd" && !isGridMethod(m))) s.methods.push_back(m);
    }
    if (!o.eps.empty()) {
        for (double e : o.eps)
            if (!(e > 0)) throw InputError("--eps: " + formatNumber(e) + " is not > 0");
        s.epsilons = o.eps;
    }
    s.interrupted = interruptRequested;
    // Both outputs are checked before the (long) run and committed together: all or none.
    OutputSet outputs;
    if (!o.plot.empty()) {
        requireExtension("--plot", o.plot, {".png"});
        outputs.add(o.plot);
    }
    if (!o.output.empty()) outputs.add(o.output);
    const AccuracyReport r = runAccuracy(s);

    std::ostringstream out;
    if (o.json) writeJson(out, r);
    else if (o.csv) writeCsv(out, r);
    else writeMarkdown(out, r);
    if (!o.plot.empty()) outputs.write(o.plot, [&](const std::string& path) { writePng(path, drawPlot(r)); });
    if (!o.output.empty())
        outputs.write(o.output, [&](const std::string& path) {
            writeAtomically(path, [&](const std::string& tmp) {
                std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
                f << out.str();
                f.close();
                if (!f) throw IoError(o.output, "cannot write");
            });
        });
    outputs.commit();
    if (o.output.empty()) std::cout << out.str();
    else if (!c.quiet) std::cerr << "lskit: wrote " << o.output << "\n";
    if (!o.plot.empty() && !c.quiet) std::cerr << "lskit: wrote " << o.plot << "\n";
    return 0;
}

} // namespace

Action addAccuracy(CLI::App& app, Common& common)
{
    auto o = std::make_shared<AccuracyOptions>();
    CLI::App* sub = app.add_subcommand(
        "accuracy", "Stencil accuracy report: grid and function operators against analytic curvature on test surfaces");
    sub->add_option("--levels", o->levels, "Number of voxel sizes, halving from --coarsest (1-8; default 5)");
    sub->add_option("--coarsest", o->coarsest, "Coarsest voxel size, world units (0 < H <= 0.25; default 0.125)");
    std::vector<std::string> surfaceNames, methodNames;
    for (TestSurface t : allTestSurfaces()) surfaceNames.push_back(testSurfaceName(t));
    for (AccuracyMethod m : allAccuracyMethods()) methodNames.push_back(accuracyMethodName(m));
    methodNames.push_back("fd");
    addWordList(sub, "--surfaces", o->surfaces, surfaceNames,
                "Comma-separated test surfaces (default all: sphere, ellipsoid, elliptic_cylinder, elliptic_cone, "
                "elliptic_paraboloid, hyperboloid, torus)");
    addWordList(sub, "--operators", o->operators, methodNames,
                "Comma-separated operators (default all: central2, weno5, central4, fd_distance, fd_algebraic; "
                "fd = both fd_*)");
    addNumberList(sub, "--eps", o->eps, 1, 64,
                  "Comma-separated finite-difference steps of the function operators "
                  "(default 1e-1,1e-2,1e-3,1e-4,1e-5,1e-6)");
    auto* csv = sub->add_flag("--csv", o->csv, "Print CSV (one row per surface, operator, step and quantity)");
    auto* json = sub->add_flag("--json", o->json, "Print JSON");
    csv->excludes(json);
    sub->add_option("--plot", o->plot, "Also draw a log-log convergence plot to this PNG file (written atomically)");
    sub->add_option("-o,--output", o->output, "Write the report to this file (atomically) instead of stdout");
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing but the report");
    return [o, &common] { return runAccuracyVerb(*o, common); };
}

} // namespace lskit::cli

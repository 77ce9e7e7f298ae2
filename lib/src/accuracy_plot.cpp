// SPDX-License-Identifier: Apache-2.0
#include "lskit/accuracy_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace lskit {

namespace {

const Rgb8 kSurfaceColors[] = {{31, 119, 180}, {255, 127, 14}, {44, 160, 44}, {214, 39, 40},
                               {148, 103, 189}, {140, 86, 75}, {227, 119, 194}};

constexpr double kMarkerRadius = 4.5; // pixels

void drawMarker(Image& img, double x, double y, PlotMarker m, Rgb8 c)
{
    const double s = kMarkerRadius;
    switch (m) {
    case PlotMarker::Circle:
        for (int i = 0; i < 12; ++i) {
            const double a0 = i * 2 * M_PI / 12, a1 = (i + 1) * 2 * M_PI / 12;
            img.drawLine(x + s * std::cos(a0), y + s * std::sin(a0), x + s * std::cos(a1), y + s * std::sin(a1), c, 1.5);
        }
        break;
    case PlotMarker::Square:
        img.drawLine(x - s, y - s, x + s, y - s, c, 1.5);
        img.drawLine(x + s, y - s, x + s, y + s, c, 1.5);
        img.drawLine(x + s, y + s, x - s, y + s, c, 1.5);
        img.drawLine(x - s, y + s, x - s, y - s, c, 1.5);
        break;
    case PlotMarker::Triangle:
        img.drawLine(x, y - s, x + s, y + s, c, 1.5);
        img.drawLine(x + s, y + s, x - s, y + s, c, 1.5);
        img.drawLine(x - s, y + s, x, y - s, c, 1.5);
        break;
    case PlotMarker::InvertedTriangle:
        img.drawLine(x, y + s, x + s, y - s, c, 1.5);
        img.drawLine(x + s, y - s, x - s, y - s, c, 1.5);
        img.drawLine(x - s, y - s, x, y + s, c, 1.5);
        break;
    case PlotMarker::Diamond:
        img.drawLine(x, y - s, x + s, y, c, 1.5);
        img.drawLine(x + s, y, x, y + s, c, 1.5);
        img.drawLine(x, y + s, x - s, y, c, 1.5);
        img.drawLine(x - s, y, x, y - s, c, 1.5);
        break;
    case PlotMarker::Cross:
        img.drawLine(x - s, y - s, x + s, y + s, c, 1.5);
        img.drawLine(x - s, y + s, x + s, y - s, c, 1.5);
        break;
    case PlotMarker::Plus:
        img.drawLine(x - s - 1, y, x + s + 1, y, c, 1.5);
        img.drawLine(x, y - s - 1, x, y + s + 1, c, 1.5);
        break;
    }
}

struct Curve {
    std::vector<double> x, y;
    Rgb8 color;
    PlotMarker marker;
    double width;
};

struct Panel {
    std::string title, xlabel;
    std::vector<Curve> curves;
    std::vector<double> slopes; // reference slopes
};

struct Point {
    double x, y;
};

struct Segment {
    Point a, b;
    double margin; // pixels kept free around it
};

std::string decadeLabel(int e)
{
    if (e == 0) return "1";
    return "1e" + std::to_string(e);
}

/// Distance from point p to the rectangle b (0 inside).
double distanceToBox(Point p, const PlotBox& b)
{
    const double dx = std::max({double(b.x0) - p.x, 0.0, p.x - double(b.x1)});
    const double dy = std::max({double(b.y0) - p.y, 0.0, p.y - double(b.y1)});
    return std::hypot(dx, dy);
}

bool segmentNearBox(const Segment& s, const PlotBox& b)
{
    const double len = std::hypot(s.b.x - s.a.x, s.b.y - s.a.y);
    const int n = std::max(1, int(std::ceil(len)));
    for (int i = 0; i <= n; ++i) {
        const double t = double(i) / n;
        if (distanceToBox({s.a.x + (s.b.x - s.a.x) * t, s.a.y + (s.b.y - s.a.y) * t}, b) < s.margin) return true;
    }
    return false;
}

bool boxesOverlap(const PlotBox& a, const PlotBox& b, int gap)
{
    return a.x0 - gap <= b.x1 && b.x0 - gap <= a.x1 && a.y0 - gap <= b.y1 && b.y0 - gap <= a.y1;
}

void drawPanel(Image& img, int x0, int y0, int w, int h, const Panel& p, std::vector<PlotBox>& labelBoxes)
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

    // The data in pixels: the polylines (broken at points not drawn) and the markers, which the
    // slope labels must not cover.
    std::vector<Segment> data;
    for (const Curve& c : p.curves) {
        Point prev{NAN, NAN};
        for (std::size_t i = 0; i < c.x.size(); ++i) {
            if (!(c.x[i] > 0 && c.y[i] >= ymin && std::isfinite(c.y[i]))) {
                prev = {NAN, NAN};
                continue;
            }
            const Point q{X(c.x[i]), Y(c.y[i])};
            data.push_back({q, q, kMarkerRadius * std::sqrt(2.0) + 4}); // a square's corner, its line and anti-aliasing
            if (!std::isnan(prev.x)) data.push_back({prev, q, c.width / 2 + 3});
            prev = q;
        }
    }

    // Reference slopes (error ∝ step^s), dashed, anchored half a decade below the lowest curve at
    // the largest step (s > 0) or at the smallest step (s < 0), clipped to the panel.
    struct Slope {
        double s;
        Point a, b; // pixels, from the anchor to the far end
    };
    std::vector<Slope> lines;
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
        lines.push_back({s, {X(std::pow(10.0, la)), Y(std::pow(10.0, lya))}, {X(std::pow(10.0, lbx)), Y(std::pow(10.0, lyb))}});
    }
    std::vector<Segment> avoid = data;
    for (const Slope& l : lines) avoid.push_back({l.a, l.b, 2.5});
    for (const Slope& l : lines) {
        const int dashes = 24;
        for (int i = 0; i < dashes; i += 2)
            img.drawLine(l.a.x + (l.b.x - l.a.x) * i / dashes, l.a.y + (l.b.y - l.a.y) * i / dashes,
                         l.a.x + (l.b.x - l.a.x) * (i + 1) / dashes, l.a.y + (l.b.y - l.a.y) * (i + 1) / dashes, dark, 1.4);
        char lab[32];
        std::snprintf(lab, sizeof lab, "slope %g", l.s);
        const int tw = img.textWidth(lab, 12);
        if (tw <= 0) continue; // no font: nothing to place
        // Candidates along the line, from the far end (where the slopes have separated) towards
        // the anchor, right or left of it, above or below: the first that covers no data point,
        // curve, reference line or earlier label; else the one covering the fewest.
        PlotBox best{};
        int bestHits = -1;
        for (int k = 0; k <= 20 && bestHits != 0; ++k) {
            const double t = 1.0 - 0.05 * k;
            const Point q{l.a.x + (l.b.x - l.a.x) * t, l.a.y + (l.b.y - l.a.y) * t};
            const int xs[2] = {l.s > 0 ? int(q.x) + 6 : int(q.x) - tw - 6, l.s > 0 ? int(q.x) - tw - 6 : int(q.x) + 6};
            const int ys[2] = {int(q.y) - 6, int(q.y) + 16};
            for (int xi = 0; xi < 2 && bestHits != 0; ++xi)
                for (int yi = 0; yi < 2 && bestHits != 0; ++yi) {
                    const int tx = std::max(left + 4, std::min(xs[xi], right - tw - 2));
                    const int ty = std::max(top + 12, std::min(ys[yi], bottom - 5));
                    const PlotBox box{tx, ty - 10, tx + tw, ty + 3};
                    int hits = 0;
                    for (const Segment& s : avoid) hits += segmentNearBox(s, box) ? 1 : 0;
                    for (const PlotBox& other : labelBoxes) hits += boxesOverlap(box, other, 3) ? 1 : 0;
                    if (bestHits < 0 || hits < bestHits) {
                        bestHits = hits;
                        best = box;
                    }
                }
        }
        img.drawText(best.x0, best.y1 - 3, lab, dark, 12);
        labelBoxes.push_back(best);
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

} // namespace

PlotMarker accuracyPlotMarker(AccuracyMethod m, bool laplacian)
{
    switch (m) {
    case AccuracyMethod::Central2: return PlotMarker::Circle;
    case AccuracyMethod::Weno5: return PlotMarker::Triangle;
    case AccuracyMethod::Central4: return PlotMarker::Square;
    case AccuracyMethod::FdDistance: return laplacian ? PlotMarker::Plus : PlotMarker::Diamond;
    case AccuracyMethod::FdAlgebraic: return laplacian ? PlotMarker::InvertedTriangle : PlotMarker::Cross;
    }
    return PlotMarker::Circle;
}

AccuracyPlot drawAccuracyPlot(const AccuracyReport& r)
{
    const int pw = 640, ph = 440, legendW = 300;
    AccuracyPlot out{Image(2 * pw + legendW, 2 * ph + 40), {}};
    Image& img = out.image;
    img.drawText(12, 26, "lskit accuracy: L-infinity error near the surface vs step (log-log)", {0, 0, 0}, 18);
    auto surfaceIndex = [&](TestSurface s) { return int(s); };
    auto gridPanel = [&](Quantity q, const std::string& title) {
        Panel p{title, "voxel size h (world units)", {}, {2.0, 4.0}};
        for (const auto& s : r.series) {
            if (!isGridMethod(s.method)) continue;
            Curve c{{}, {}, kSurfaceColors[surfaceIndex(s.surface)], accuracyPlotMarker(s.method, false),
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
            Curve cv{{}, {}, kSurfaceColors[surfaceIndex(s.surface)], accuracyPlotMarker(s.method, lap), lap ? 1.0 : 1.8};
            for (const auto& l : s.levels) {
                cv.x.push_back(l.step);
                cv.y.push_back(l.error[std::size_t(lap ? Quantity::LaplacianH : Quantity::MeanCurvature)].max);
            }
            d.curves.push_back(cv);
        }
    }
    drawPanel(img, 0, 40, pw, ph, a, out.slopeLabels);
    drawPanel(img, pw, 40, pw, ph, b, out.slopeLabels);
    drawPanel(img, 0, 40 + ph, pw, ph, c, out.slopeLabels);
    drawPanel(img, pw, 40 + ph, pw, ph, d, out.slopeLabels);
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
        AccuracyMethod method;
        bool laplacian;
        const char* text;
    };
    const Entry entries[] = {{AccuracyMethod::Central2, false, "central2 (a-c)"},
                             {AccuracyMethod::Weno5, false, "weno5 (b)"},
                             {AccuracyMethod::Central4, false, "central4 (a-c)"},
                             {AccuracyMethod::FdDistance, false, "fd_distance, divergence (d)"},
                             {AccuracyMethod::FdAlgebraic, false, "fd_algebraic, divergence (d)"},
                             {AccuracyMethod::FdDistance, true, "fd_distance, Laplacian (d)"},
                             {AccuracyMethod::FdAlgebraic, true, "fd_algebraic, Laplacian (d)"}};
    for (const Entry& e : entries) {
        bool present = false;
        for (AccuracyMethod m : r.settings.methods) present = present || m == e.method;
        if (!present) continue;
        drawMarker(img, lx + 15, ly - 5, accuracyPlotMarker(e.method, e.laplacian), {60, 60, 60});
        img.drawText(lx + 32, ly, e.text, black, 12);
        ly += 20;
    }
    ly += 16;
    img.drawText(lx, ly, "thick line: central4; (d) thin: Laplacian", black, 12);
    ly += 18;
    img.drawText(lx, ly, "dashed: reference slopes", black, 12);
    ly += 18;
    img.drawText(lx, ly, "(d) slope -2: round-off ~ u/eps^2", black, 12);
    return out;
}

} // namespace lskit

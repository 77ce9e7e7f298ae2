// lskit accuracy [--levels N] [--coarsest H] [--surfaces ...] [--operators ...] [--eps ...]
//                [--csv | --json] [--plot FILE.png] [-o FILE] — the stencil accuracy report.
// The sweep is lskit::runAccuracy (accuracy.h), the text accuracy_report.h, the plot
// accuracy_plot.h: this file parses the options, calls them and writes the outputs.
#include "cli.h"

#include "lskit/accuracy.h"
#include "lskit/accuracy_plot.h"
#include "lskit/accuracy_report.h"
#include "lskit/atomic_file.h"
#include "lskit/error.h"
#include "lskit/image.h"

#include <cmath>
#include <iostream>
#include <memory>
#include <sstream>

namespace lskit::cli {

namespace {

struct AccuracyOptions {
    int levels = 5;
    double coarsest = 0.125;
    std::string surfaces, operators, eps;
    bool csv = false, json = false;
    std::string plot, output;
};

std::vector<double> parseNumberList(const std::string& text)
{
    std::vector<double> v;
    std::stringstream ss(text);
    std::string w;
    while (std::getline(ss, w, ',')) {
        std::size_t used = 0;
        double x = 0;
        try {
            x = std::stod(w, &used);
        } catch (const std::exception&) {
            used = 0;
        }
        if (used == 0 || used != w.size() || !(x > 0) || !std::isfinite(x))
            throw InputError("--eps: \"" + w + "\" is not a finite number > 0");
        v.push_back(x);
    }
    if (v.empty()) throw InputError("--eps: empty list");
    return v;
}

int runAccuracyVerb(const AccuracyOptions& o, const Common& c)
{
    AccuracySettings s;
    s.levels = o.levels;
    s.coarsest = o.coarsest;
    if (!o.surfaces.empty()) s.surfaces = parseTestSurfaceList(o.surfaces);
    if (!o.operators.empty()) s.methods = parseAccuracyMethodList(o.operators);
    if (!o.eps.empty()) s.epsilons = parseNumberList(o.eps);
    s.interrupted = interruptRequested;
    const AccuracyReport r = runAccuracy(s);

    const std::string text = formatAccuracyReport(
        r, o.json ? AccuracyReportFormat::Json : o.csv ? AccuracyReportFormat::Csv : AccuracyReportFormat::Markdown);
    if (!o.plot.empty()) writePng(o.plot, drawAccuracyPlot(r).image);
    if (o.output.empty()) {
        std::cout << text;
    } else {
        writeFileAtomically(o.output, text);
        if (!c.quiet) std::cerr << "lskit: wrote " << o.output << "\n";
    }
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
    sub->add_option("--surfaces", o->surfaces,
                    "Comma-separated test surfaces (default all: sphere, ellipsoid, elliptic_cylinder, elliptic_cone, "
                    "elliptic_paraboloid, hyperboloid, torus)");
    sub->add_option("--operators", o->operators,
                    "Comma-separated operators (default all: central2, weno5, central4, fd_distance, fd_algebraic; "
                    "fd = both fd_*)");
    sub->add_option("--eps", o->eps, "Comma-separated finite-difference steps of the function operators "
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

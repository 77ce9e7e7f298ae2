// SPDX-License-Identifier: Apache-2.0
// lskit accuracy [--levels N] [--coarsest H] [--surfaces ...] [--operators ...] [--eps ...]
//                [--no-level-set-ops] [--level-set-op-voxel H] [--no-warps] [--warp-voxel H]
//                [--csv | --json] [--plot FILE.png] [-o FILE] — the stencil accuracy report, the
//                level-set operations against their exact answers and the warped shapes against theirs.
// The sweep is lskit::runAccuracy (accuracy.h), the text accuracy_report.h, the plot
// accuracy_plot.h: this file parses the options, calls them and writes the outputs.
#include "cli.h"
#include "options.h"

#include "lskit/accuracy.h"
#include "lskit/accuracy_plot.h"
#include "lskit/accuracy_report.h"
#include "lskit/atomic_file.h"
#include "lskit/error.h"
#include "lskit/image.h"
#include "lskit/output_set.h"

#include <cmath>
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
    bool noLevelSetOps = false;
    double levelSetOpVoxel = 0.025;
    bool noWarps = false;
    double warpVoxel = 0.025;
    std::string plot, output;
};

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
    s.levelSetOps = !o.noLevelSetOps;
    s.levelSetOpVoxelSize = o.levelSetOpVoxel;
    s.warps = !o.noWarps;
    s.warpVoxelSize = o.warpVoxel;
    // Both outputs are checked before the (long) run and committed together: all or none.
    OutputSet outputs;
    if (!o.plot.empty()) {
        requireExtension("--plot", o.plot, {".png"});
        outputs.add(o.plot);
    }
    if (!o.output.empty()) outputs.add(o.output);
    s.interrupted = interruptRequested;
    const AccuracyReport r = runAccuracy(s);

    const std::string text = formatAccuracyReport(
        r, o.json ? AccuracyReportFormat::Json : o.csv ? AccuracyReportFormat::Csv : AccuracyReportFormat::Markdown);
    if (!o.plot.empty())
        outputs.write(o.plot, [&](const std::string& path) { writePng(path, drawAccuracyPlot(r).image); });
    if (!o.output.empty())
        outputs.write(o.output, [&](const std::string& path) { writeFileAtomically(path, text); });
    outputs.commit();
    if (o.output.empty()) std::cout << text;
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
    sub->add_flag("--no-level-set-ops", o->noLevelSetOps,
                  "Skip the section measuring the level-set operations (offset, shell, open, close) against their "
                  "exact answers (a few seconds)");
    sub->add_option("--level-set-op-voxel", o->levelSetOpVoxel,
                    "Voxel size of the level-set operations' section, world units (0 < H <= 0.1; default 0.025)");
    sub->add_flag("--no-warps", o->noWarps,
                  "Skip the section measuring the warped shapes (twist, bend) and their mean curvature against closed "
                  "forms and a fine build (about a second)");
    sub->add_option("--warp-voxel", o->warpVoxel,
                    "Voxel size of the warped shapes' section, world units (0 < H <= 0.05; default 0.025)");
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

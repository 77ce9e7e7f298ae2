// SPDX-License-Identifier: Apache-2.0
// lskit analyze IN.vdb -o OUT.vdb --grids mean_curvature,... — derived grids of a level set.
#include "cli.h"
#include "options.h"

#include "lskit/analyze.h"
#include "lskit/error.h"
#include "lskit/operators.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct AnalyzeOptions {
    std::string input, output, gridName, scheme = "central";
    std::vector<Operator> grids{Operator::MeanCurvature};
    int order = 2;
    bool allowHoles = false;
};

Scheme pickScheme(const AnalyzeOptions& o)
{
    if (o.scheme == "weno") {
        if (o.order != 2)
            throw InputError("--scheme weno is the 5th-order WENO upwind gradient; it does not combine with --order "
                             + std::to_string(o.order) + " (use --scheme central --order 4)");
        return Scheme::Weno5;
    }
    return o.order == 4 ? Scheme::Central4 : Scheme::Central2;
}

const char* schemeLabel(Scheme s)
{
    switch (s) {
    case Scheme::Central2: return "2nd-order central differences (OpenVDB stencils)";
    case Scheme::Weno5:
        return "5th-order WENO upwind gradient and normal (radius 3); Laplacian and curvatures: 2nd-order central "
               "differences (OpenVDB stencils, radius 1), as with --scheme central";
    case Scheme::Central4: return "4th-order central differences";
    }
    return "";
}

int runAnalyze(const AnalyzeOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    requireExtension("--output", o.output, {".vdb"});
    const std::vector<Operator>& ops = o.grids;
    const Scheme scheme = pickScheme(o);
    VdbContents contents = readVdb(o.input);
    const openvdb::FloatGrid::Ptr phi = findLevelSet(contents.grids, o.gridName, o.input);
    // A band too narrow for the stencils leaves holes next to the surface (issue 12): refused
    // unless asked for, since the file's band cannot be widened here without the scene.
    const double band = phi->background() / phi->voxelSize()[0];
    const int need = fullCoverageHalfWidth(scheme, ops);
    const bool narrow = band + 1e-3 < need; // a float background: 3 voxels may read 2.9999999
    if (narrow && !o.allowHoles)
        throw InputError(o.input + ": the level set \"" + phi->getName() + "\" has a band of ±" + formatNumber(band)
                         + " voxels, but these grids need ±" + std::to_string(need)
                         + " for a value at every voxel next to the surface; rebuild it with --half-width "
                         + std::to_string(need) + " (or let 'lskit build --grids' compute them), or pass "
                           "--allow-holes to accept voxels without a value");
    OperatorSettings settings;
    settings.scheme = scheme;
    settings.interrupted = interruptRequested;
    const openvdb::GridPtrVec derived = computeOperators(*phi, ops, settings);
    const std::vector<std::string> replaced = addDerivedGrids(contents.grids, derived, phi->getName());
    if (interruptRequested()) throw Interrupted();
    openvdb::GridCPtrVec out(contents.grids.begin(), contents.grids.end());
    writeVdb(o.output, out, contents.metadata ? *contents.metadata : openvdb::MetaMap());
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    int radius = 0; // of the stencils these grids use (WENO's curvatures are Central2's)
    for (Operator op : ops) radius = std::max(radius, stencilRadius(operatorScheme(scheme, op)));
    if (!c.quiet) {
        std::cout << "lskit analyze: wrote " << o.output << "\n"
                  << "  level set \"" << phi->getName() << "\": " << phi->activeVoxelCount() << " active voxels, voxel size "
                  << phi->voxelSize()[0] << "\n"
                  << "  scheme: " << schemeLabel(scheme) << "; values only where the stencil (radius "
                  << radius << ") fits in the band\n";
        for (const auto& g : derived) {
            const bool rep = std::find(replaced.begin(), replaced.end(), g->getName()) != replaced.end();
            std::cout << "  " << (rep ? "replaced" : "added") << " \"" << g->getName() << "\" (" << g->valueType()
                      << "): " << g->activeVoxelCount() << " active voxels\n";
        }
        if (narrow)
            std::cout << "  note: the band is " << formatNumber(band) << " voxels and these grids need " << need
                      << ", so some voxels within one voxel of the surface have no value (--allow-holes)\n";
        std::cout << "  " << contents.grids.size() << " grid(s) in the file; " << formatSeconds(total) << "\n";
    }
    return 0;
}

} // namespace

Action addAnalyze(CLI::App& app, Common& common)
{
    auto o = std::make_shared<AnalyzeOptions>();
    CLI::App* sub = app.add_subcommand(
        "analyze", "Add derived grids (gradient, normal, Laplacian, curvatures) of a level set to a .vdb file");
    sub->add_option("input", o->input, "Input .vdb file with a level set")->required();
    sub->add_option("-o,--output", o->output,
                    "Output .vdb file (written atomically; may be the input): the input's grids plus the derived ones")
        ->required();
    addOperatorList(sub, "--grids", o->grids,
                    "Comma-separated derived grids: gradient, normal, laplacian, mean_curvature (default), "
                    "gaussian_curvature, k1, k2, or all; a grid of the same name in the file is replaced");
    sub->add_option("--order", o->order, "Accuracy order of the central differences: 2 (OpenVDB's stencils) or 4")
        ->check(CLI::IsMember({2, 4}))
        ->capture_default_str();
    sub->add_option("--scheme", o->scheme, "central, or weno (5th-order WENO upwind gradient and normal)")
        ->check(CLI::IsMember({"central", "weno"}))
        ->capture_default_str();
    sub->add_flag("--allow-holes", o->allowHoles,
                  "Accept a band too narrow for the stencils (some voxels next to the surface get no value)");
    sub->add_option("--grid", o->gridName, "Name of the level set to analyze (default: the first float level set)");
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runAnalyze(*o, common); };
}

} // namespace lskit::cli

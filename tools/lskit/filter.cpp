// SPDX-License-Identifier: Apache-2.0
// lskit filter IN.vdb -o OUT.vdb [--grid NAME] OP... — level-set operations on any level set:
// --offset D, --shell T, --open R, --close R (world units), --smooth FILTER[:ITERATIONS[:WIDTH]],
// applied in the order given (lskit/level_set_ops.h).
#include "cli.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/level_set_ops.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <chrono>
#include <cmath>
#include <iostream>
#include <map>
#include <memory>

namespace lskit::cli {

namespace {

struct FilterOptions {
    std::string input, output, grid;
    double halfWidth = 0;
    std::vector<std::string> offset, shell, open, close, smooth;
    std::vector<LevelSetOp> ops; // in the order given, filled after parsing
};

double parseLength(const std::string& opt, const std::string& text)
{
    std::size_t used = 0;
    double v = 0;
    try {
        v = std::stod(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used != text.size() || text.empty())
        throw InputError(opt + ": expected a number (world units), got \"" + text + "\"");
    if (!std::isfinite(v)) throw InputError(opt + ": must be a finite number, got \"" + text + "\"");
    return v;
}

int parseCount(const std::string& what, const std::string& text)
{
    std::size_t used = 0;
    long v = 0;
    try {
        v = std::stol(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used != text.size() || text.empty() || v < 1 || v > 1000)
        throw InputError("--smooth: " + what + " must be an integer from 1 to 1000, got \"" + text + "\"");
    return int(v);
}

/// FILTER[:ITERATIONS[:WIDTH]]
LevelSetOp parseSmooth(const std::string& spec)
{
    LevelSetOp op;
    op.kind = LevelSetOp::Kind::Smooth;
    std::vector<std::string> parts;
    std::size_t start = 0;
    for (;;) {
        const std::size_t colon = spec.find(':', start);
        parts.push_back(spec.substr(start, colon - start));
        if (colon == std::string::npos) break;
        start = colon + 1;
    }
    if (parts.size() > 3)
        throw InputError("--smooth: expected FILTER[:ITERATIONS[:WIDTH]], got \"" + spec + "\"");
    try {
        op.filter = parseSmoothFilter(parts[0]);
    } catch (const InputError& e) {
        throw InputError(std::string("--smooth: ") + e.what());
    }
    if (parts.size() > 1) op.iterations = parseCount("ITERATIONS", parts[1]);
    if (parts.size() > 2) op.width = parseCount("WIDTH (voxels)", parts[2]);
    return op;
}

int runFilter(FilterOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    if (o.ops.empty())
        throw InputError("no operation given: use one or more of --offset D, --shell T, --open R, --close R, "
                         "--smooth FILTER[:ITERATIONS[:WIDTH]]");
    VdbContents contents = readVdb(o.input);
    const openvdb::FloatGrid::Ptr in = levelSetGrid(contents, o.grid, o.input);
    if (in->getGridClass() != openvdb::GRID_LEVEL_SET)
        throw BadFileError(o.input, "grid \"" + in->getName() + "\" is not a level set (its class is " +
                                        openvdb::GridBase::gridClassToString(in->getGridClass()) + ")");
    if (!in->hasUniformVoxels()) throw BadFileError(o.input, "grid \"" + in->getName() + "\" has non-uniform voxels");
    const double vs = in->voxelSize()[0];
    const double inBand = double(in->background()) / vs;
    if (inBand < 2) throw BadFileError(o.input, "the level set's band is narrower than 2 voxels");

    LevelSetOpSettings s;
    s.halfWidth = o.halfWidth > 0 ? o.halfWidth : std::max(1.0, std::round(inBand * 1e6) / 1e6);
    s.interrupted = interruptRequested;
    openvdb::FloatGrid::Ptr g = in;
    std::string applied;
    std::vector<std::pair<std::string, double>> timings;
    for (const LevelSetOp& op : o.ops) {
        const auto ts = std::chrono::steady_clock::now();
        try {
            g = applyLevelSetOp(*g, op, s);
        } catch (const EmptyResult& e) {
            throw InputError(o.input + ": --" + op.describe().substr(0, op.describe().find(' ')) + ": " + e.what());
        }
        // A smoothed band is a distance only within 1 % (smoothLevelSet): the next operation
        // projects every voxel rather than taking φ − d as exact.
        s.exactInput = op.kind != LevelSetOp::Kind::Smooth;
        applied += (applied.empty() ? "" : "; ") + op.describe();
        timings.emplace_back(op.describe(), std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count());
    }
    if (interruptRequested()) throw Interrupted();
    g->setName(in->getName());
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    std::string previous;
    if (auto m = in->getMetadata<openvdb::StringMetadata>("lskit_filter")) previous = m->value();
    g->removeMeta("lskit_filter");
    g->insertMeta("lskit_filter", openvdb::StringMetadata(previous.empty() ? applied : previous + "; " + applied));
    g->insertMeta("lskit_filter_by", openvdb::StringMetadata(versionString()));
    for (auto& x : contents.grids)
        if (x == in) x = g;
    openvdb::GridCPtrVec out(contents.grids.begin(), contents.grids.end());
    writeVdb(o.output, out, contents.metadata ? *contents.metadata : openvdb::MetaMap());
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!c.quiet) {
        std::cout << "lskit filter: wrote " << o.output << "\n"
                  << "  level set \"" << g->getName() << "\": " << in->activeVoxelCount() << " → "
                  << g->activeVoxelCount() << " active voxels, voxel size " << vs << ", band ±" << s.halfWidth
                  << " voxels\n";
        for (const auto& [what, sec] : timings) std::cout << "  " << what << ": " << sec << " s\n";
        std::cout << "  " << contents.grids.size() << " grid(s) in the file; " << total << " s with I/O\n";
    }
    for (const auto& x : contents.grids) keepUntilExit(x);
    keepUntilExit(in);
    return 0;
}

} // namespace

Action addFilter(CLI::App& app, Common& common)
{
    auto o = std::make_shared<FilterOptions>();
    CLI::App* sub = app.add_subcommand(
        "filter", "Offset, shell, open, close or smooth a level set from any .vdb file, exactly (operations in the order given)");
    sub->add_option("input", o->input, "Input .vdb file with a level set")->required();
    sub->add_option("-o,--output", o->output,
                    "Output .vdb file (written atomically; may be the input): the input's grids with the level set replaced")
        ->required();
    sub->add_option("--grid", o->grid, "Name of the level set (default: the first float level set)");
    auto each = [&](const char* name, std::vector<std::string>& v, const char* help) {
        sub->add_option(name, v, help)->expected(1)->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    };
    each("--offset", o->offset, "Offset by D (world units): > 0 grows (dilation), < 0 shrinks (erosion); exact distances");
    each("--shell", o->shell, "The wall of thickness T > 0 (world units) centred on the surface");
    each("--open", o->open, "Opening by R >= 0 (world units): erosion then dilation, removes parts thinner than 2R");
    each("--close", o->close, "Closing by R >= 0 (world units): dilation then erosion, fills gaps and creases");
    each("--smooth", o->smooth,
         "FILTER[:ITERATIONS[:WIDTH]]: mean, gaussian, median, mean_curvature or laplacian (OpenVDB's "
         "LevelSetFilter), ITERATIONS >= 1 (default 1), WIDTH in voxels (default 1); then renormalized exactly");
    sub->add_option("--half-width", o->halfWidth, "Band half width of the result, voxels (default: the input's)")
        ->check(CLI::Range(1.0, 1000.0));
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, sub, &common] {
        // The operations in command-line order: CLI11 records which option came when.
        std::map<std::string, std::size_t> used;
        for (const CLI::Option* opt : sub->parse_order()) {
            const std::string n = opt->get_name();
            std::vector<std::string>* v = n == "--offset" ? &o->offset : n == "--shell" ? &o->shell
                                        : n == "--open"   ? &o->open   : n == "--close" ? &o->close
                                        : n == "--smooth" ? &o->smooth : nullptr;
            if (!v) continue;
            const std::size_t k = used[n]++;
            if (k >= v->size()) continue;
            const std::string& text = (*v)[k];
            LevelSetOp op;
            if (n == "--smooth") op = parseSmooth(text);
            else {
                op.amount = parseLength(n, text);
                op.kind = n == "--offset" ? LevelSetOp::Kind::Offset : n == "--shell" ? LevelSetOp::Kind::Shell
                        : n == "--open"   ? LevelSetOp::Kind::Open   : LevelSetOp::Kind::Close;
                try {
                    op.validate();
                } catch (const InputError& e) {
                    throw InputError(n + ": " + e.what());
                }
            }
            o->ops.push_back(op);
        }
        return runFilter(*o, common);
    };
}

} // namespace lskit::cli

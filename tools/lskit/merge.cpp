// SPDX-License-Identifier: Apache-2.0
// lskit merge PIECE.vdb... -o OUT.vdb — one file from the pieces of lskit build --shard.
#include "cli.h"

#include "options.h"

#include "lskit/error.h"
#include "lskit/vdb_merge.h"

#include <chrono>
#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct MergeOptions {
    std::vector<std::string> pieces;
    std::string output;
};

int runMerge(const MergeOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    requireExtension("--output", o.output, {".vdb"});
    for (const std::string& p : o.pieces)
        if (p == o.output) throw InputError("--output " + o.output + " is also one of the pieces");
    WriteHooks hooks;
    hooks.interrupted = interruptRequested;
    hooks.tempFile = [](const std::string& tmp) { setPendingTempFile(tmp); };
    MergeStats s;
    try {
        s = mergeVdbPieces(o.pieces, o.output, hooks);
    } catch (...) {
        setPendingTempFile("");
        throw;
    }
    setPendingTempFile("");
    if (!c.quiet)
        std::cout << "lskit merge: wrote " << o.output << " from " << s.pieces << " pieces: " << s.grids << " grid(s), "
                  << s.activeVoxels << " active voxels in the level set, " << formatBytes(double(s.bytes)) << " in "
                  << formatSeconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()) << "\n";
    return 0;
}

} // namespace

Action addMerge(CLI::App& app, Common& common)
{
    auto o = std::make_shared<MergeOptions>();
    CLI::App* sub = app.add_subcommand(
        "merge", "Merge the pieces of `lskit build --shard I/N` into one .vdb, byte for byte the one-process build's");
    sub->add_option("pieces", o->pieces, "The N piece files (any order), from the same build")->required();
    sub->add_option("-o,--output", o->output, "Output .vdb file (written atomically)")->required();
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runMerge(*o, common); };
}

} // namespace lskit::cli

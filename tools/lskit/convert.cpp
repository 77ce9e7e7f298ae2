// SPDX-License-Identifier: Apache-2.0
// lskit convert IN.vdb -o OUT.nvdb — a .vdb file's grids as a NanoVDB file.
#include "cli.h"
#include "options.h"

#include "lskit/error.h"
#include "lskit/nanovdb_io.h"
#include "lskit/output_set.h"
#include "lskit/vdb_io.h"

#include <cmath>
#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct ConvertOptions {
    std::string input, output, grid;
    bool fp16 = false, fp8 = false, fp4 = false;
    double fpn = 0; ///< FpN with this tolerance, when --fpn is given
    CLI::Option* fpnOption = nullptr;
};

int runConvert(const ConvertOptions& o, const Common& c)
{
    requireExtension("--output", o.output, {".nvdb"});
    NanoVdbWriteOptions no;
    if (o.fp16) no.codec = NanoVdbCodec::Fp16;
    if (o.fp8) no.codec = NanoVdbCodec::Fp8;
    if (o.fp4) no.codec = NanoVdbCodec::Fp4;
    if (o.fpnOption && o.fpnOption->count() > 0) {
        if (!(o.fpn > 0) || !std::isfinite(o.fpn))
            throw InputError("--fpn: the tolerance must be a number > 0 (world units for a level set), got "
                             + formatNumber(o.fpn));
        no.codec = NanoVdbCodec::FpN;
        no.tolerance = o.fpn;
    }
    OutputSet outputs;
    outputs.add(o.output);
    const VdbContents contents = readVdb(o.input);
    openvdb::GridCPtrVec grids;
    if (o.grid.empty()) grids.assign(contents.grids.begin(), contents.grids.end());
    else grids.push_back(findGrid(contents, o.grid, o.input));
    if (grids.empty()) throw BadFileError(o.input, "the file has no grids");
    outputs.write(o.output, [&](const std::string& path) { writeNanoVdb(path, grids, no); });
    if (interruptRequested()) throw Interrupted();
    outputs.commit();
    if (!c.quiet) {
        std::cout << "lskit convert: wrote " << o.output << " (NanoVDB, " << nanoVdbCodecName(no.codec);
        if (no.codec == NanoVdbCodec::FpN) std::cout << " within " << formatNumber(no.tolerance);
        std::cout << ")\n";
        for (const auto& g : grids)
            std::cout << "  grid \"" << g->getName() << "\" (" << g->valueType() << "): " << g->activeVoxelCount()
                      << " active voxels\n";
    }
    return 0;
}

} // namespace

Action addConvert(CLI::App& app, Common& common)
{
    auto o = std::make_shared<ConvertOptions>();
    CLI::App* sub = app.add_subcommand("convert", "Convert the grids of a .vdb file to a NanoVDB file (.nvdb)");
    sub->add_option("input", o->input, "Input .vdb file")->required();
    sub->add_option("-o,--output", o->output, "Output .nvdb file (written atomically)")->required();
    sub->add_option("--grid", o->grid, "Convert only this grid (default: every grid of the file)");
    auto* fp16 = sub->add_flag("--fp16", o->fp16, "Quantize float grids to 16 bits per leaf (error <= half a level of the leaf's range)");
    auto* fp8 = sub->add_flag("--fp8", o->fp8, "Quantize float grids to 8 bits per leaf");
    auto* fp4 = sub->add_flag("--fp4", o->fp4, "Quantize float grids to 4 bits per leaf");
    auto* fpn = sub->add_option("--fpn", o->fpn,
                                "Quantize float grids with a variable bit rate, every value within TOLERANCE "
                                "(world units for a level set, > 0)");
    o->fpnOption = fpn;
    fp16->excludes(fp8, fp4, fpn);
    fp8->excludes(fp4, fpn);
    fp4->excludes(fpn);
    sub->footer("Float grids are stored as 32-bit floats (bit-exact) unless quantized; other grids (vec3s) as they are.");
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runConvert(*o, common); };
}

} // namespace lskit::cli

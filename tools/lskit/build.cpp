// lskit build SCENE.json -o OUT.vdb — the main job.
#include "cli.h"

#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <chrono>
#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct BuildOptions {
    std::string scene, output;
    double voxelSize = 0, halfWidth = 0;
    // --- output options (file conventions, issue 5; write speed, issue 7) ---
    std::string codec = "blosc";
    bool half = false, fog = false;
    // --- end of output options ---
};

int runBuild(const BuildOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    const Scene scene = loadScene(o.scene);
    BuildStats stats;
    openvdb::FloatGrid::Ptr grid = buildScene(scene, &stats, o.voxelSize, o.halfWidth, interruptRequested);
    if (interruptRequested()) throw Interrupted();
    // --- output options (file conventions, issue 5; write speed, issue 7) ---
    VdbWriteOptions wo;
    wo.codec = parseVdbCodec(o.codec);
    wo.half = o.half;
    openvdb::GridCPtrVec grids{grid};
    if (o.fog) grids.push_back(makeFogVolume(*grid, "density"));
    writeVdb(o.output, grids, openvdb::MetaMap(), wo);
    // --- end of output options ---
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!c.quiet) {
        const openvdb::CoordBBox ib = grid->evalActiveVoxelBoundingBox();
        const openvdb::BBoxd wb = grid->transform().indexToWorld(ib);
        const double vs = grid->voxelSize()[0];
        std::cout << "lskit build: wrote " << o.output << "\n"
                  << "  level set \"" << grid->getName() << "\": " << grid->activeVoxelCount() << " active voxels in "
                  << grid->tree().leafCount() << " leaves, " << formatBytes(double(grid->memUsage())) << " in memory\n"
                  << "  voxel size " << vs << ", band ±" << grid->background() / vs << " voxels, world bbox "
                  << wb.min() << " – " << wb.max() << " (index " << ib.min() << " – " << ib.max() << ")\n"
                  << "  " << stats.leafShapes << " shape(s), " << stats.csgOperations << " CSG operation(s)"
                  << (stats.redistanced ? ", redistanced (smooth blend or non-uniform transform)" : "")
                  << "; built in " << stats.seconds << " s, " << total << " s with I/O\n";
    }
    return 0;
}

} // namespace

Action addBuild(CLI::App& app, Common& common)
{
    auto o = std::make_shared<BuildOptions>();
    CLI::App* sub = app.add_subcommand("build", "Build the narrow-band level set of a JSON scene and write it as .vdb");
    sub->add_option("scene", o->scene, "Scene file (JSON, format version 1; see docs/scene-format.md)")->required();
    sub->add_option("-o,--output", o->output, "Output .vdb file (written atomically)")->required();
    sub->add_option("--voxel-size", o->voxelSize, "Override the scene's voxel_size (world units, > 0)")
        ->check(CLI::PositiveNumber);
    sub->add_option("--half-width", o->halfWidth, "Override the scene's half_width (voxels, >= 1)")
        ->check(CLI::Range(1.0, 1e6));
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    // --- output options (file conventions, issue 5; write speed, issue 7) ---
    sub->add_option("--codec", o->codec,
                    "File codec: blosc (default, OpenVDB's), zip, active (active values only, uncompressed: "
                    "fastest to write) or none")
        ->check(CLI::IsMember({"blosc", "zip", "active", "none"}));
    sub->add_flag("--half", o->half, "Store voxel values as 16-bit half floats (about 2^-11 relative error)");
    sub->add_flag("--fog", o->fog,
                  "Also write a fog volume grid named \"density\" (0 outside, ramp to 1 inside; for renderers)");
    // --- end of output options ---
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runBuild(*o, common); };
}

} // namespace lskit::cli

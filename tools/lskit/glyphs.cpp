// SPDX-License-Identifier: Apache-2.0
// lskit glyphs IN.vdb -o OUT.{obj,ply} --grid gradient|normal — arrows of a vector grid on the
// surface of a level set, as mesh geometry.
#include "cli.h"
#include "options.h"

#include "lskit/error.h"
#include "lskit/glyphs.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <chrono>
#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct GlyphOptions {
    std::string input, output, grid = "gradient", levelSet;
    double spacing = 8, length = 0;
};

int runGlyphs(const GlyphOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    const MeshFormat format = meshFormatFromPath(o.output);
    const VdbContents contents = readVdb(o.input);
    const openvdb::FloatGrid::Ptr phi = levelSetGrid(contents, o.levelSet, o.input);
    openvdb::Vec3fGrid::Ptr field;
    for (const auto& g : contents.grids)
        if (g->getName() == o.grid) {
            field = openvdb::gridPtrCast<openvdb::Vec3fGrid>(g);
            if (!field)
                throw BadFileError(o.input, "grid \"" + o.grid + "\" is a " + g->valueType() + " grid; a vec3s grid is needed");
        }
    const bool derived = !field;
    if (derived && o.grid != "gradient" && o.grid != "normal") findGrid(contents, o.grid, o.input); // throws, listing grids

    GlyphSettings s;
    s.spacing = o.spacing;
    s.length = o.length;
    s.interrupted = interruptRequested;
    const Mesh mesh = makeGlyphs(*phi, field.get(), s, o.grid == "normal" && derived);
    if (interruptRequested()) throw Interrupted();
    writeMesh(o.output, format, mesh);
    if (c.quiet) return 0;
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double length = o.length > 0 ? o.length : 0.8 * o.spacing * phi->voxelSize()[0];
    std::cout << "lskit glyphs: wrote " << o.output << ": " << mesh.points.size() / 19 << " arrows of \"" << o.grid << "\""
              << (derived ? " (not in the file: computed from level set \"" + phi->getName() + "\" by central differences)" : "")
              << " on \"" << phi->getName() << "\", every " << o.spacing << " voxels, length " << length
              << " per unit vector; " << mesh.points.size() << " vertices, " << mesh.faceCount() << " faces, " << formatSeconds(seconds) << "\n";
    return 0;
}

} // namespace

Action addGlyphs(CLI::App& app, Common& common)
{
    auto o = std::make_shared<GlyphOptions>();
    CLI::App* sub = app.add_subcommand("glyphs", "Write arrows of a vector grid on a level set's surface as a mesh");
    sub->add_option("input", o->input, "Input .vdb file")->required();
    sub->add_option("-o,--output", o->output, "Output mesh (.obj, .ply or .stl)")->required();
    sub->add_option("--grid", o->grid,
                    "Vector grid drawn (default gradient); gradient or normal are computed from the level set when "
                    "the file has no such grid");
    sub->add_option("--level-set", o->levelSet, "Level set whose surface carries the arrows (default: the first float level set)");
    sub->add_option("--spacing", o->spacing, "Distance between arrows, voxels (default 8)")->check(CLI::Range(1.0, 1e6));
    sub->add_option("--length", o->length, "Arrow length of a unit vector, world units (default 0.8 x spacing x voxel size)")
        ->check(CLI::PositiveNumber);
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runGlyphs(*o, common); };
}

} // namespace lskit::cli

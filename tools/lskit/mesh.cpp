// SPDX-License-Identifier: Apache-2.0
// lskit mesh IN.vdb -o OUT.{ply,obj,stl} — polygon mesh of a level set, with optional per-vertex
// attributes and colours sampled from other grids of the same file.
#include "cli.h"
#include "options.h"
#include "progress.h"

#include "lskit/build.h"
#include "lskit/colormap.h"
#include "lskit/error.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/output_set.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <sstream>

namespace lskit::cli {

namespace {

struct MeshOptions {
    std::string input, output, grid, color;
    Colormap colormap = Colormap::Hsv;
    std::optional<std::array<double, 2>> range;
    std::vector<std::string> attributes;
    double isovalue = 0, adaptivity = 0;
    bool triangles = false, ascii = false, noNormals = false;
};

int runMesh(const MeshOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    const MeshFormat format = meshFormatFromPath(o.output);
    if (format != MeshFormat::Ply && !o.attributes.empty())
        throw InputError("--attributes are written to PLY files only (" + o.output + " is " + meshFormatName(format) + ")");
    if (format == MeshFormat::Stl && !o.color.empty())
        throw InputError("--color needs a PLY or OBJ output; STL has no vertex colours");
    const Colormap map = o.colormap;
    std::array<double, 2> range = o.range.value_or(std::array<double, 2>{0, 0});
    if (o.color.empty() && o.range) throw InputError("--range needs --color");
    OutputSet outputs;
    outputs.add(o.output);

    const VdbContents contents = readVdb(o.input);
    const openvdb::FloatGrid::Ptr grid = levelSetGrid(contents, o.grid, o.input);
    // Look every grid up before the (long) meshing, so a typo fails fast.
    std::vector<std::pair<std::string, openvdb::FloatGrid::Ptr>> attrGrids;
    for (const auto& name : o.attributes) attrGrids.emplace_back(name, floatGrid(contents, name, o.input));
    openvdb::FloatGrid::Ptr colorGrid = o.color.empty() ? nullptr : floatGrid(contents, o.color, o.input);

    MeshSettings s;
    s.isovalue = o.isovalue;
    s.adaptivity = o.adaptivity;
    s.triangles = o.triangles;
    s.normals = !o.noNormals;
    s.interrupted = interruptRequested;
    // volumeToMesh reports no progress of its own: the bar names the step and its elapsed time.
    ProgressBar bar(ProgressBar::shouldShow(c.quiet));
    bar.update(0.0, "mesh");
    Mesh mesh = meshLevelSet(*grid, s);
    if (interruptRequested()) throw Interrupted();
    if (mesh.points.empty())
        throw BadFileError(o.input, "grid \"" + grid->getName() + "\" has no surface at isovalue " + std::to_string(o.isovalue));
    for (const auto& [name, g] : attrGrids) sampleAttribute(mesh, *g, name);
    if (colorGrid) {
        const MeshAttribute* a = mesh.attribute(o.color);
        std::vector<float> values = a ? a->values : sampleAtVertices(mesh, *colorGrid);
        if (!o.range) range = robustRange(std::vector<double>(values.begin(), values.end()));
        colorize(mesh, values, map, range);
    }
    MeshWriteOptions w;
    w.ascii = o.ascii;
    w.normals = !o.noNormals;
    w.comment = std::string("created by ") + versionString() + " from " + o.input + " grid " + grid->getName();
    bar.update(0.9, "write");
    outputs.write(o.output, [&](const std::string& path) { writeMesh(path, format, mesh, w); });
    outputs.commit();
    bar.clear();
    if (c.quiet) return 0;

    const ManifoldReport rep = checkClosedManifold(mesh);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::ostringstream line;
    // What the file holds: STL has triangles only, its writer splits every quad (splitQuad).
    std::size_t fileQuads = mesh.quads.size(), fileTriangles = mesh.triangles.size();
    if (format == MeshFormat::Stl) {
        glm::uvec3 t[2];
        for (const auto& q : mesh.quads) fileTriangles += std::size_t(splitQuad(mesh.points, q, t));
        fileQuads = 0;
    }
    line << "lskit mesh: wrote " << o.output << " (" << meshFormatName(format)
         << (format == MeshFormat::Obj || o.ascii ? " text" : " binary") << "): " << mesh.points.size() << " vertices, "
         << fileQuads + fileTriangles << " faces (" << fileQuads << " quads, " << fileTriangles
         << " triangles), closed manifold: ";
    if (rep.ok()) line << "yes";
    else
        line << "no (" << rep.boundaryEdges << " boundary, " << rep.nonManifoldEdges << " non-manifold, "
             << rep.misorientedEdges << " misoriented edges, " << rep.degenerateFaces << " degenerate faces)";
    line << ", volume " << enclosedVolume(mesh);
    if (colorGrid) line << ", colour " << o.color << " (" << colormapName(map) << " on [" << range[0] << ", " << range[1] << "])";
    line << ", " << formatSeconds(seconds);
    std::cout << line.str() << "\n";
    return 0;
}

} // namespace

Action addMesh(CLI::App& app, Common& common)
{
    auto o = std::make_shared<MeshOptions>();
    CLI::App* sub = app.add_subcommand("mesh", "Write the polygon mesh of a level set as PLY, OBJ or STL");
    sub->add_option("input", o->input, "Input .vdb file")->required();
    sub->add_option("-o,--output", o->output, "Output mesh: .ply (binary unless --ascii), .obj or .stl (binary unless --ascii)")
        ->required();
    sub->add_option("--grid", o->grid, "Level set grid to mesh (default: the first float level set in the file)");
    sub->add_option("--isovalue", o->isovalue, "Mesh the surface phi = V (world units for a level set; default 0)");
    sub->add_option("--adaptivity", o->adaptivity, "0 (uniform quads) to 1 (fewest polygons); default 0")
        ->check(CLI::Range(0.0, 1.0));
    sub->add_flag("--triangles", o->triangles, "Split quads into triangles (STL always has triangles)");
    sub->add_flag("--ascii", o->ascii, "Write PLY or STL as text instead of binary");
    sub->add_flag("--no-normals", o->noNormals, "Do not compute or write vertex normals");
    addWordList(sub, "--attributes", o->attributes, {},
                "Float grids of the same file to sample at the vertices as PLY properties, e.g. mean_curvature,gaussian_curvature");
    sub->add_option("--color", o->color, "Float grid of the same file that colours the vertices through --colormap");
    addColormap(sub, "--colormap", o->colormap, "hsv (default), viridis or coolwarm");
    addRange(sub, "--range", o->range, "LO,HI: value range of the colormap (default: 2nd-98th percentile of the vertex values)");
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runMesh(*o, common); };
}

} // namespace lskit::cli

// SPDX-License-Identifier: Apache-2.0
// lskit render IN.vdb -o OUT.png — a ray-traced preview picture of a level set.
#include "cli.h"
#include "options.h"
#include "progress.h"

#include "lskit/colormap.h"
#include "lskit/error.h"
#include "lskit/image.h"
#include "lskit/render.h"
#include "lskit/output_set.h"
#include "lskit/vdb_io.h"

#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct RenderOptions {
    std::string input, output;
    std::string grid, color = "normal", arrows;
    // Typed by the CLI's parsing layer (options.h) while the command line is parsed.
    Colormap colormap = Colormap::Hsv;
    std::optional<std::array<double, 2>> range;
    std::array<int, 2> size{800, 600};
    View view = View::Iso;
    std::optional<Camera> camera;
    int samples = 2;
    bool flat = false;
};

int runRender(const RenderOptions& o, const Common& c)
{
    // Every option was parsed with the command line, so typos fail before the (possibly long) read.
    requireExtension("--output", o.output, {".png"});
    OutputSet outputs;
    outputs.add(o.output);
    RenderSettings s;
    s.width = o.size[0];
    s.height = o.size[1];
    s.view = o.view;
    s.camera = o.camera;
    s.colormap = o.colormap;
    s.range = o.range;
    s.samples = o.samples;
    if (o.flat) s.background = Background::Flat;
    s.interrupted = interruptRequested;
    ProgressBar bar(ProgressBar::shouldShow(c.quiet));
    if (bar.enabled()) s.progress = [&bar](double f) { bar.update(f, "render"); };
    PreviewRequest req;
    req.surface = o.grid;
    req.color = o.color;
    req.arrows = o.arrows;

    const VdbContents contents = readVdb(o.input);
    RenderStats stats;
    std::vector<std::string> computed;
    const Image img = renderPreview(contents.grids, req, s, o.input, &stats, &computed);
    if (interruptRequested()) throw Interrupted();
    outputs.write(o.output, [&](const std::string& path) { writePng(path, img); });
    outputs.commit();
    bar.clear();
    if (!c.quiet) {
        for (const auto& name : computed)
            std::cout << "lskit render: \"" << name << "\" is not in " << o.input << "; computed it from the level set\n";
        std::cout << "lskit render: wrote " << o.output << " (" << img.width() << "x" << img.height() << ", "
                  << (!o.camera ? std::string("view ") + viewName(s.view) : std::string("camera")) << ", colour "
                  << o.color;
        if (o.color != "normal" && o.color != "none")
            std::cout << " " << colormapName(s.colormap) << " [" << stats.range[0] << ", " << stats.range[1] << "]";
        if (!o.arrows.empty()) std::cout << ", " << stats.arrows << " arrows of " << o.arrows;
        std::cout << ", " << s.samples << "x" << s.samples << " rays per pixel, " << formatSeconds(stats.seconds) << ")\n";
    }
    return 0;
}

} // namespace

Action addRender(CLI::App& app, Common& common)
{
    auto o = std::make_shared<RenderOptions>();
    CLI::App* sub = app.add_subcommand("render", "Ray-trace a preview picture (PNG) of a level set in a .vdb file");
    sub->add_option("input", o->input, "Input .vdb file")->required();
    sub->add_option("-o,--output", o->output, "Output .png file (written atomically)")->required();
    sub->add_option("--grid", o->grid, "Level-set grid to render (default: the first level set in the file)");
    sub->add_option("--color", o->color,
                    "Colour by: normal, none, mean_curvature, gaussian_curvature or any float grid of the file "
                    "(curvatures are computed when the file lacks them)")
        ->capture_default_str();
    addColormap(sub, "--colormap", o->colormap, "Colormap for grid colours: hsv (default), viridis, coolwarm");
    addRange(sub, "--range", o->range, "Colour range LO,HI (default: 2-98 % percentiles of the values at the surface)");
    addImageSize(sub, "--size", o->size, "Picture size WIDTHxHEIGHT in pixels (default 800x600)");
    addView(sub, "--view", o->view, "View: iso (default), front (from -y), side (from +x), top (from +z); z is up");
    addCamera(sub, "--camera", o->camera,
              "Explicit camera eye_x,eye_y,eye_z,target_x,target_y,target_z[,fov_degrees] (overrides --view)");
    sub->add_option("--arrows", o->arrows, "Overlay arrows of a vector grid (gradient, normal or a vec3s grid)");
    sub->add_option("--samples", o->samples, "Rays per pixel along each axis (1-4; 2 = 2x2 supersampling)")
        ->capture_default_str()
        ->check(CLI::Range(1, 4));
    sub->add_flag("--flat", o->flat, "Flat background instead of a gradient");
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success");
    return [o, &common] { return runRender(*o, common); };
}

} // namespace lskit::cli

// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: lskit::parseScene on arbitrary bytes. Every input must either parse or throw
// lskit::SceneError (an InputError with the file name and a location); anything else — another
// exception type, a crash, a sanitizer report, a hang — is a bug. See docs/fuzzing.md.
#include "lskit/error.h"
#include "lskit/estimate.h"
#include "lskit/mesh_io.h"
#include "lskit/scene.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    const std::string text(reinterpret_cast<const char*>(data), size);
    lskit::Scene scene;
    try {
        scene = lskit::parseScene(text, "fuzz.json", [](const std::string& p) { return lskit::readMesh(p); });
    } catch (const lskit::SceneError& e) {
        if (e.file() != "fuzz.json") {
            std::fprintf(stderr, "SceneError without the file name: %s\n", e.what());
            std::abort();
        }
        return 0;
    } catch (const std::exception& e) {
        // Any other type (even another InputError, e.g. an InvalidShape that escaped without the
        // file and JSON pointer) is a bug.
        std::fprintf(stderr, "parseScene threw something else than a SceneError: %s\n", e.what());
        std::abort();
    }
    try {
        // What `lskit build` does next, short of allocating grids: bounds, the analytic field at
        // a few points, and the cost estimate.
        (void)scene.shape.bounds();
        (void)scene.shape.evaluate(glm::dvec3(0.0));
        (void)scene.shape.evaluate(glm::dvec3(0.25, -0.5, 1.0));
        (void)lskit::estimateScene(scene);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "unexpected exception after a successful parse: %s\n", e.what());
        std::abort();
    }
    return 0;
}

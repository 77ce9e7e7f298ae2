// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: reading a .vdb file through lskit's own code path, the one `lskit info` uses
// (lskit::readVdb, then per grid the properties info prints). The bytes go to a temporary file
// because readVdb takes a path, as the CLI does. Every input must either read or throw an
// lskit::Error (BadFileError for content problems); anything else is a bug. See docs/fuzzing.md.
#include "lskit/error.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Statistics.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <fcntl.h>
#include <unistd.h>

namespace {

std::string tempPath()
{
    static const std::string path = [] {
        const char* dir = std::getenv("TMPDIR");
        return std::string(dir && *dir ? dir : "/tmp") + "/lskit-vdb-fuzz-" + std::to_string(::getpid()) + ".vdb";
    }();
    return path;
}

void describe(const openvdb::GridBase& g)
{
    (void)g.getName();
    (void)g.valueType();
    (void)openvdb::GridBase::gridClassToString(g.getGridClass());
    (void)g.voxelSize();
    (void)g.activeVoxelCount();
    (void)g.memUsage();
    const openvdb::CoordBBox ib = g.evalActiveVoxelBoundingBox();
    if (!ib.empty()) (void)g.transform().indexToWorld(ib);
    if (const auto* fg = dynamic_cast<const openvdb::FloatGrid*>(&g)) {
        (void)fg->background();
        if (g.activeVoxelCount() > 0) (void)openvdb::tools::extrema(fg->cbeginValueOn());
    }
    for (auto it = g.beginMeta(); it != g.endMeta(); ++it) (void)it->second->str();
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    const std::string path = tempPath();
    {
        const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
        if (fd < 0) std::abort();
        std::size_t off = 0;
        while (off < size) {
            const ssize_t n = ::write(fd, data + off, size - off);
            if (n <= 0) std::abort();
            off += std::size_t(n);
        }
        ::close(fd);
    }
    try {
        const lskit::VdbContents c = lskit::readVdb(path);
        for (const auto& g : c.grids)
            if (g) describe(*g);
        if (!c.grids.empty()) {
            const auto g = lskit::findGrid(c, "", path);
            try {
                (void)lskit::requireLevelSet(g, path);
            } catch (const lskit::BadFileError&) {
            }
        }
    } catch (const lskit::Error&) {
        // The expected outcome for nearly every mutated input.
    } catch (const std::exception& e) {
        std::fprintf(stderr, "unexpected exception from readVdb: %s\n", e.what());
        std::abort();
    }
    return 0;
}

// SPDX-License-Identifier: Apache-2.0
// The lskit executable's allocator settings.
//
// A level set is millions of small heap blocks (OpenVDB allocates every leaf node and its
// 2 KiB value buffer separately), and a build touches almost all of its memory once, fresh from
// the system. With glibc's malloc and 4 KiB pages that is one page fault per 4 KiB: 65 k faults
// and ~0.45 s of system time for the 1/512 sphere (20 M voxels, 290 MiB) on the benchmark
// machine, where a fault costs ~7 µs — more than the rasterization itself. When CMake finds
// jemalloc (LSKIT_JEMALLOC, Debian's libjemalloc-dev), the executable links it as its malloc
// (for OpenVDB's allocations too) and asks it, through jemalloc's documented `malloc_conf`
// symbol, to back its extents with transparent huge pages (2 MiB) also where the system only
// grants them on request (/sys/kernel/mm/transparent_hugepage/enabled = madvise, Debian's
// default): ~4.8 k faults for that build. The library and the Python module keep the host's
// allocator; MALLOC_CONF in the environment still overrides these settings (jemalloc(3)).
#include "cli.h"

#include <string>

#ifdef LSKIT_HAVE_JEMALLOC
#include <jemalloc/jemalloc.h>

extern "C" {
/// Read by jemalloc at its first allocation (before main). thp:always — madvise(MADV_HUGEPAGE)
/// on every extent; metadata_thp:auto — huge pages for its own metadata once it is large.
const char* malloc_conf = "thp:always,metadata_thp:auto";
}
#else
#include <malloc.h>
#endif

namespace lskit::cli {

std::string allocatorDescription()
{
#ifdef LSKIT_HAVE_JEMALLOC
    // What jemalloc itself says it runs with (MALLOC_CONF may have overridden malloc_conf).
    const char* version = nullptr;
    const char* thp = nullptr;
    std::size_t size = sizeof(const char*);
    if (mallctl("version", &version, &size, nullptr, 0) != 0) version = "?";
    size = sizeof(const char*);
    if (mallctl("opt.thp", &thp, &size, nullptr, 0) != 0) thp = "?";
    return std::string("jemalloc ") + version + " (thp: " + thp + ")";
#else
    return "the system's malloc";
#endif
}

void releaseFreedMemory()
{
#ifdef LSKIT_HAVE_JEMALLOC
    // Every arena's dirty and muzzy pages back to the system now, not after their decay time.
    const std::string purge = "arena." + std::to_string(MALLCTL_ARENAS_ALL) + ".purge";
    mallctl(purge.c_str(), nullptr, nullptr, nullptr, 0);
#else
    malloc_trim(0);
#endif
}

} // namespace lskit::cli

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
// default): ~4.8 k faults for that build. Each arena is also given one large mapping to start from
// (primeArenas(), below), so that its first tens of MiB are not faulted 4 KiB at a time.
// The library and the Python module keep the host's allocator; MALLOC_CONF in the environment
// still overrides the settings (jemalloc(3)), and LSKIT_NO_HUGE_EXTENTS=1 skips the arenas' first
// mapping (for comparisons).
#include "cli.h"

#include <string>

#ifdef LSKIT_HAVE_JEMALLOC
#include <jemalloc/jemalloc.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <thread>

namespace {
// A huge page needs a 2 MiB block of address space that lies whole inside one mapping when it is
// first touched. An arena grows by mappings of 2, 2.5, 3, 3.5, 5 MiB… wherever the kernel puts
// them, so most of its first mappings start or end inside a block, and every block cut by a
// mapping's edge is faulted 4 KiB at a time: ~2.6 k such faults in `lskit filter --offset 0.1` of
// the 1/100 sphere, ~5–7 µs each here, a tenth of the run. One allocation of kPrimeBytes in each
// arena, freed at once, makes the arena's first mapping that large (40 MiB: a multiple of 2 MiB,
// which the kernel aligns to 2 MiB, and marked MADV_HUGEPAGE by thp:always); what the arena then
// allocates is carved from it, and each of its blocks is faulted as one huge page. Only address
// space: nothing is touched. (jemalloc's extent hooks could place every extent so, but custom hooks
// deadlock jemalloc 5.3.0, Debian 12's, in decay during reentrancy: fixed in 5.3.1, PR #2409.)
constexpr std::size_t kPrimeBytes = std::size_t(32) << 20;
bool gPrimed = false; // every arena primeArenas() chose got its first mapping
} // namespace

extern "C" {
/// Read by jemalloc at its first allocation (before main). thp:always — madvise(MADV_HUGEPAGE)
/// on every extent; metadata_thp:auto — huge pages for its own metadata once it is large.
const char* malloc_conf = "thp:always,metadata_thp:auto";
}
#else
#include <malloc.h>
#endif

namespace lskit::cli {

void primeArenas()
{
#ifdef LSKIT_HAVE_JEMALLOC
    if (const char* off = std::getenv("LSKIT_NO_HUGE_EXTENTS"); off && *off && std::string(off) != "0") return;
    // Where the kernel commits memory strictly (vm.overcommit_memory = 2), the mappings would be
    // charged in full: leave the arenas to grow as they need.
    if (std::FILE* f = std::fopen("/proc/sys/vm/overcommit_memory", "r")) {
        const int mode = std::fgetc(f);
        std::fclose(f);
        if (mode == '2') return;
    }
    // The automatic arenas (jemalloc gives each new thread an arena of its own while there are
    // some: 4 per CPU), as many as the process has threads at most: the workers, main and a few
    // helpers (a 128-core machine would otherwise start 512 arenas). An explicit arena also takes
    // the large allocation itself, which would otherwise go to the arena for those above 8 MiB.
    unsigned narenas = 0;
    std::size_t sz = sizeof(narenas);
    if (mallctl("opt.narenas", &narenas, &sz, nullptr, 0) != 0) return;
    narenas = std::min(narenas, std::max(8u, std::thread::hardware_concurrency() + 4));
    bool all = true;
    for (unsigned i = 0; i < narenas; ++i) {
        void* p = mallocx(kPrimeBytes, MALLOCX_ARENA(i) | MALLOCX_TCACHE_NONE);
        if (!p) {
            all = false;
            continue;
        }
        dallocx(p, MALLOCX_TCACHE_NONE);
    }
    gPrimed = all;
#endif
}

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
    return std::string("jemalloc ") + version + " (thp: " + thp + "; arenas: "
           + (gPrimed ? "each started on one 32 MiB mapping" : "jemalloc's own growth") + ")";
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

// Messages and numbers formatted the same way by several verbs: see cli.h.
#include "cli.h"

#include "lskit/operators.h"

#include <cstdio>
#include <iomanip>
#include <sstream>
#include <string>

namespace lskit::cli {

std::string bandCoverageNote(Scheme scheme, double bandVoxels)
{
    const int need = fullCoverageHalfWidth(scheme);
    if (bandVoxels >= need) return "";
    std::ostringstream o;
    o << "note: the band is " << bandVoxels << " voxels and the stencil reaches " << std::setprecision(3)
      << stencilReach(scheme) << ", so some voxels within one voxel of the surface get no derived value "
      << "(build with --half-width " << need << ")";
    return o.str();
}

std::string formatBytes(double b)
{
    const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
    int u = 0;
    while (b >= 1024 && u < 4) { b /= 1024; ++u; }
    char buf[32];
    std::snprintf(buf, sizeof buf, u ? "%.1f %s" : "%.0f %s", b, units[u]);
    return buf;
}

} // namespace lskit::cli

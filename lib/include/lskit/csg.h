// SPDX-License-Identifier: Apache-2.0
// lskit/csg.h — CSG on level-set grids.
//
// Sharp CSG uses OpenVDB's composites (tools::csgUnion, csgIntersection, csgDifference), which
// are exact within the narrow band for the lab's min/max field. Smooth CSG (blend k > 0) applies
// the scene format's quadratic smooth minimum voxel by voxel; its result is close to, but not
// exactly, a signed distance and must be redistanced (see redistance.h). Both inputs must share
// one transform and one background; a smooth blend needs input bands at least
// smoothBlendMargin(k) wider than the band wanted for the result.
#pragma once

#include "lskit/shape.h"

#include <openvdb/openvdb.h>

#include <functional>

namespace lskit {

/// In place a ← a op b, like OpenVDB's composites: `b` is consumed (left empty). `blend` is the
/// smooth radius k in world units (0: sharp). `prune` collapses uniform nodes of the result into
/// tiles (tools::pruneLevelSet); a chain of many operations prunes once at the end instead.
/// Throws InputError when the grids' transforms or backgrounds differ. `interrupted` (optional)
/// is polled once per leaf of a smooth blend (sharp composites are OpenVDB's and are not
/// interruptible inside); when it returns true this throws Interrupted and `a` is unspecified.
void csgCombine(openvdb::FloatGrid& a, openvdb::FloatGrid& b, CsgOp op, double blend = 0, bool prune = true,
                const std::function<bool()>& interrupted = {});

/// Extra band width (world units) the inputs of a smooth blend need so that the blended values
/// are right wherever the result is within its own band: where |a − b| ≥ k the blend is the sharp
/// min/max, and it lowers min(a,b) by at most k/4, so the other input must be valid up to
/// band + 5k/4.
inline double smoothBlendMargin(double k) { return 1.25 * k; }

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/analyze.h — putting derived operator grids (operators.h) beside the grids of a file.
//
// Shared by `lskit analyze` (derive grids from a level set read from a file) and
// `lskit build --grids` (derive grids from the level set just built): both pick the level set,
// compute the operators, and merge the results into the list of grids to write.
#pragma once

#include <openvdb/openvdb.h>

#include <string>
#include <vector>

namespace lskit {

/// The level set to differentiate among `grids`: the grid named `name` or, when `name` is
/// empty, the first FloatGrid of class GRID_LEVEL_SET. Throws BadFileError (naming `path`, listing
/// every grid present with its value type and class) when no grid has that name, when the named
/// grid is not a FloatGrid of class level set, or when `name` is empty and there is no level set.
openvdb::FloatGrid::Ptr findLevelSet(const openvdb::GridPtrVec& grids, const std::string& name,
                                     const std::string& path);

/// Merges `derived` into `grids`. A derived grid whose name is already used in `grids` replaces
/// that grid at its position (further grids of the same name are removed); the others are
/// appended in the order given. Returns the names that were replaced, in the order of `derived`,
/// each once. Throws InputError, leaving `grids` unchanged, when a derived grid is named
/// `surfaceName` (it would replace the level set it was computed from) or when two derived grids
/// share a name.
std::vector<std::string> addDerivedGrids(openvdb::GridPtrVec& grids, const openvdb::GridPtrVec& derived,
                                         const std::string& surfaceName);

} // namespace lskit

// SPDX-License-Identifier: Apache-2.0
// lskit/openvdb_init.h — OpenVDB's one-time initialisation (its grid, metadata and transform type
// registries), shared by every lskit entry point that reads, validates or writes files.
#pragma once

namespace lskit {

/// Calls openvdb::initialize() once (thread-safe; cheap after the first call).
void initializeOpenVdb();

} // namespace lskit

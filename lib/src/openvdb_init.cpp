// SPDX-License-Identifier: Apache-2.0
#include "lskit/openvdb_init.h"

#include <openvdb/openvdb.h>

#include <mutex>

namespace lskit {

void initializeOpenVdb()
{
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

} // namespace lskit

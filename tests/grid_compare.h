// SPDX-License-Identifier: Apache-2.0
// Exact comparison of two float level sets for the tests that promise bit-identical grids (the
// one-pass union, pattern nodes, spheres nodes against the same shapes written out).
#pragma once

#include <openvdb/openvdb.h>

#include <cstring>
#include <sstream>
#include <string>

namespace lskit_test {

inline std::string coordText(const openvdb::Coord& c)
{
    std::ostringstream o;
    o << c;
    return o.str();
}

/// Exact comparison of two level sets: same tree structure, same leaves (values by bits, masks),
/// same tiles (value and state). Returns "" when equal, else the first difference.
inline std::string compareExactly(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b)
{
    if (a.background() != b.background()) return "backgrounds differ";
    if (a.activeVoxelCount() != b.activeVoxelCount())
        return "active voxels " + std::to_string(a.activeVoxelCount()) + " vs " + std::to_string(b.activeVoxelCount());
    if (a.tree().leafCount() != b.tree().leafCount())
        return "leaves " + std::to_string(a.tree().leafCount()) + " vs " + std::to_string(b.tree().leafCount());
    if (a.tree().nonLeafCount() != b.tree().nonLeafCount())
        return "internal nodes " + std::to_string(a.tree().nonLeafCount()) + " vs " +
               std::to_string(b.tree().nonLeafCount());
    for (auto it = a.tree().cbeginLeaf(); it; ++it) {
        const auto* lb = b.tree().probeConstLeaf(it->origin());
        if (!lb) return "no leaf at " + coordText(it->origin()) + " in the second grid";
        if (it->getValueMask() != lb->getValueMask()) return "active masks differ in the leaf at " + coordText(it->origin());
        if (std::memcmp(it->buffer().data(), lb->buffer().data(), sizeof(float) * it->SIZE) != 0) {
            for (openvdb::Index n = 0; n < it->SIZE; ++n)
                if (std::memcmp(&it->buffer().data()[n], &lb->buffer().data()[n], sizeof(float)) != 0)
                    return "value at " + coordText(it->offsetToGlobalCoord(n)) + ": " + std::to_string(it->getValue(n)) +
                           " vs " + std::to_string(lb->getValue(n));
        }
    }
    for (auto it = a.tree().cbeginValueAll(); it; ++it) {
        if (it.isVoxelValue()) continue;
        const openvdb::Coord c = it.getCoord();
        if (b.tree().getValueDepth(c) != int(it.getDepth())) return "tile depth differs at " + coordText(c);
        if (std::memcmp(&*it, &b.tree().getValue(c), sizeof(float)) != 0 || b.tree().isValueOn(c) != it.isValueOn())
            return "tile at " + coordText(c) + ": " + std::to_string(*it) + " vs " + std::to_string(b.tree().getValue(c));
    }
    return "";
}

} // namespace lskit_test

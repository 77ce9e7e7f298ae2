// SPDX-License-Identifier: Apache-2.0
// lskit info FILE.vdb [--json] — what is in a .vdb file.
#include "cli.h"

#include "lskit/vdb_io.h"

#include <nlohmann/json.hpp>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Statistics.h>

#include <iostream>
#include <memory>

namespace lskit::cli {

namespace {

struct InfoOptions {
    std::string input;
    bool json = false;
};

nlohmann::json metaValue(const openvdb::Metadata& m)
{
    const std::string t = m.typeName();
    if (t == "bool") return static_cast<const openvdb::BoolMetadata&>(m).value();
    if (t == "int32") return static_cast<const openvdb::Int32Metadata&>(m).value();
    if (t == "int64") return static_cast<const openvdb::Int64Metadata&>(m).value();
    if (t == "float") return static_cast<const openvdb::FloatMetadata&>(m).value();
    if (t == "double") return static_cast<const openvdb::DoubleMetadata&>(m).value();
    if (t == "string") return static_cast<const openvdb::StringMetadata&>(m).value();
    return m.str();
}

template<class V>
nlohmann::json vec(const V& v)
{
    return {v[0], v[1], v[2]};
}

nlohmann::json describe(const openvdb::GridBase& g)
{
    nlohmann::json j;
    j["name"] = g.getName();
    j["type"] = g.valueType();
    j["class"] = openvdb::GridBase::gridClassToString(g.getGridClass());
    j["voxel_size"] = vec(g.voxelSize());
    j["active_voxels"] = g.activeVoxelCount();
    j["memory_bytes"] = g.memUsage();
    const openvdb::CoordBBox ib = g.evalActiveVoxelBoundingBox();
    if (!ib.empty()) {
        j["index_bbox"] = {vec(ib.min()), vec(ib.max())};
        const openvdb::BBoxd wb = g.transform().indexToWorld(ib);
        j["world_bbox"] = {vec(wb.min()), vec(wb.max())};
    }
    if (const auto* fg = dynamic_cast<const openvdb::FloatGrid*>(&g)) {
        j["background"] = fg->background();
        if (g.activeVoxelCount() > 0) {
            const auto ex = openvdb::tools::extrema(fg->cbeginValueOn());
            j["value_range"] = {ex.min(), ex.max()};
        }
    }
    nlohmann::json meta = nlohmann::json::object();
    for (auto it = g.beginMeta(); it != g.endMeta(); ++it) {
        if (it->first == "lskit_scene") continue; // shown separately, it is long
        meta[it->first] = metaValue(*it->second);
    }
    j["metadata"] = meta;
    if (auto scene = g.getMetadata<openvdb::StringMetadata>("lskit_scene")) j["lskit_scene"] = scene->value();
    return j;
}

int runInfo(const InfoOptions& o, const Common&)
{
    const VdbContents c = readVdb(o.input);
    nlohmann::json grids = nlohmann::json::array();
    for (const auto& g : c.grids) grids.push_back(describe(*g));
    if (o.json) {
        std::cout << nlohmann::json{{"file", o.input}, {"grids", grids}}.dump(2) << "\n";
        return 0;
    }
    std::cout << o.input << ": " << grids.size() << " grid(s)\n";
    for (const auto& g : grids) {
        std::cout << "  \"" << g["name"].get<std::string>() << "\": " << g["type"].get<std::string>() << ", class "
                  << g["class"].get<std::string>() << ", voxel size " << g["voxel_size"][0] << ", "
                  << g["active_voxels"] << " active voxels, " << formatBytes(g["memory_bytes"].get<double>()) << "\n";
        if (g.contains("index_bbox")) {
            std::cout << "    index bbox " << g["index_bbox"][0].dump() << " – " << g["index_bbox"][1].dump() << "\n";
            std::cout << "    world bbox " << g["world_bbox"][0].dump() << " – " << g["world_bbox"][1].dump() << "\n";
        }
        if (g.contains("value_range"))
            std::cout << "    values " << g["value_range"][0] << " … " << g["value_range"][1] << ", background "
                      << g["background"] << "\n";
        for (auto it = g["metadata"].begin(); it != g["metadata"].end(); ++it)
            std::cout << "    " << it.key() << " = " << it.value().dump() << "\n";
        if (g["metadata"].value("lskit_redistanced", false))
            std::cout << "    (redistanced: smooth blends or non-uniform transforms were made exact by fast sweeping)\n";
        if (g.contains("lskit_scene"))
            std::cout << "    lskit_scene: " << g["lskit_scene"].get<std::string>().size() << " bytes of scene JSON\n";
    }
    return 0;
}

} // namespace

Action addInfo(CLI::App& app, Common& common)
{
    auto o = std::make_shared<InfoOptions>();
    CLI::App* sub = app.add_subcommand("info", "List the grids of a .vdb file with their properties and metadata");
    sub->add_option("file", o->input, "Input .vdb file")->required();
    sub->add_flag("--json", o->json, "Print JSON instead of text");
    return [o, &common] { return runInfo(*o, common); };
}

} // namespace lskit::cli

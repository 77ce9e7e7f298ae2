// SPDX-License-Identifier: Apache-2.0
// lskit build SCENE.json -o OUT.vdb — the main job.
#include "cli.h"

#include "mpi_world.h"
#include "options.h"
#include "progress.h"

#include "lskit/analyze.h"
#include "lskit/atomic_file.h"
#include "lskit/build.h"
#include "lskit/leaf_stream.h"
#include "lskit/derived_grids.h"
#include "lskit/error.h"
#include "lskit/estimate.h"
#include "lskit/level_set_file.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/nanovdb_io.h"
#include "lskit/operators.h"
#include "lskit/output_set.h"
#include "lskit/render.h"
#include "lskit/scene.h"
#include "lskit/shard.h"
#include "lskit/shard_grids.h"
#include "lskit/vdb_bytes.h"
#include "lskit/vdb_io.h"
#include "lskit/vdb_merge.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Prune.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <cstdio>
#include <cstring>
#include <memory>
#include <optional>
#include <sstream>
#include <streambuf>

#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

namespace lskit::cli {

namespace {

// ---- Limits (issue 6): --dry-run and --max-memory. Kept in one block for easy merging. ----------
struct LimitOptions {
    bool dryRun = false;
    std::string maxMemory; ///< empty: the default, kDefaultMemoryFraction of MemAvailable
};

/// Share of the available memory a build may use by default.
constexpr double kDefaultMemoryFraction = 0.8;

void addLimitOptions(CLI::App* sub, LimitOptions& l)
{
    sub->add_flag("--dry-run", l.dryRun,
                  "Print the estimated active voxels, leaves and peak memory, and write nothing (no -o needed)");
    sub->add_option("--max-memory", l.maxMemory,
                    "Memory limit, SIZE (e.g. 500M, 8G; default: 80% of the available memory): a build whose "
                    "estimated peak exceeds it is built out of core, piece by piece into the one output "
                    "(byte-identical), or refused when one piece would exceed it");
}

struct MemoryLimit {
    double bytes = 0; ///< 0: no limit known
    std::string source;
};

MemoryLimit memoryLimit(const LimitOptions& l)
{
    if (!l.maxMemory.empty()) return {double(parseMemorySize(l.maxMemory)), "--max-memory " + l.maxMemory};
    const std::uint64_t avail = availableMemoryBytes();
    if (avail == 0) return {0, "no limit: /proc/meminfo is not readable"};
    return {kDefaultMemoryFraction * double(avail),
            "default: 80% of the " + formatBytes(double(avail)) + " available"};
}

std::string describeEstimate(const BuildEstimate& e)
{
    if (!std::isfinite(e.peakBytes) || !std::isfinite(e.activeVoxels) || e.peakBytes > 1e300)
        return "more voxels and memory than can be counted (the estimate overflows)";
    std::ostringstream s;
    s.precision(3);
    s << "about " << e.activeVoxels << " active voxels in " << e.leaves << " leaves, a grid of "
      << formatBytes(e.gridBytes) << ", peak memory " << formatBytes(e.peakBytes);
    return s.str();
}

/// Runs before anything is allocated: prints the estimate for --dry-run (returns true: stop
/// there), or throws InputError (exit 2) when the estimate exceeds the limit.
/// `overVerdict`: what --dry-run says of a build over the limit (default: that it is refused).
/// `e`: estimateScene() of the scene with the build's overrides (computed once per build: it costs
/// ~0.04 s for a million spheres).
bool checkLimits(const LimitOptions& l, const Scene& scene, const BuildEstimate& e, const std::string& overVerdict = "")
{
    const MemoryLimit limit = memoryLimit(l);
    const bool over = limit.bytes > 0 && e.peakBytes > limit.bytes;
    if (l.dryRun) {
        std::cout << "lskit build --dry-run: " << scene.fileName << "\n"
                  << "  estimate: " << describeEstimate(e) << "\n";
        for (const PointSetSummary& ps : pointSetSummaries(scene.shape))
            std::cout << "  spheres from " << ps.source << ": " << ps.count << " spheres, bounds [" << ps.bounds.min.x
                      << ", " << ps.bounds.min.y << ", " << ps.bounds.min.z << "] – [" << ps.bounds.max.x << ", "
                      << ps.bounds.max.y << ", " << ps.bounds.max.z << "]\n";
        std::cout
                  << "  limit: " << (limit.bytes > 0 ? formatBytes(limit.bytes) + " (" + limit.source + ")" : limit.source)
                  << "\n  "
                  << (!over ? std::string("the build fits the limit")
                            : !overVerdict.empty() ? overVerdict : std::string("the build would be refused (over the limit)"))
                  << "; nothing written\n";
        return true;
    }
    if (over)
        throw InputError(scene.fileName + ": the build would need " + describeEstimate(e) + ", more than the limit of "
                         + formatBytes(limit.bytes) + " (" + limit.source
                         + "); use a larger voxel_size, a smaller domain, or raise --max-memory");
    return false;
}
// ---- end of Limits ----------------------------------------------------------------------------

// ---- Derived outputs (issues 4 and 5): --grids, --mesh, --preview. ------------------------------
struct OutputOptions {
    std::vector<Operator> grids; ///< derived grids, none by default
    int order = 2;            ///< 2 or 4
    std::string mesh;         ///< .ply/.obj/.stl path, "" for none
    bool triangles = false;
    std::string preview;      ///< .png path, "" for none
    std::string previewColor = "normal";
    View previewView = View::Iso;
    std::array<int, 2> previewSize{800, 600};
};

void addOutputOptions(CLI::App* sub, OutputOptions& o)
{
    addOperatorList(sub, "--grids", o.grids,
                    "Also write derived grids, comma-separated: gradient, normal, laplacian, mean_curvature, "
                    "gaussian_curvature, k1, k2, or all (see docs/operators.md); computed on a band wide enough "
                    "for their stencils");
    sub->add_option("--order", o.order, "Accuracy order of the derived grids: 2 (OpenVDB's stencils) or 4")
        ->check(CLI::IsMember({2, 4}));
    sub->add_option("--mesh", o.mesh, "Also write the surface as a mesh (.ply binary, .obj or .stl; outward normals)");
    sub->add_flag("--triangles", o.triangles, "Split the mesh's quads into triangles (STL always is)");
    sub->add_option("--preview", o.preview, "Also render a preview picture (.png)");
    sub->add_option("--preview-color", o.previewColor,
                    "Colour of the preview: normal, none, or a grid such as mean_curvature (computed when needed)");
    addView(sub, "--preview-view", o.previewView, "Preview view: iso (default), front, side or top");
    addImageSize(sub, "--preview-size", o.previewSize, "Preview size in pixels, WIDTHxHEIGHT (default 800x600)");
}

/// Everything that can be checked before the build is: bad words fail in a second, not after it.
struct PreparedOutputs {
    std::vector<Operator> ops;
    RenderSettings render;
};

PreparedOutputs prepareOutputs(const OutputOptions& o)
{
    PreparedOutputs p;
    p.ops = o.grids;
    if (!o.mesh.empty()) {
        meshFormatFromPath(o.mesh);
    }
    if (!o.preview.empty()) {
        requireExtension("--preview", o.preview, {".png"});
        p.render.width = o.previewSize[0];
        p.render.height = o.previewSize[1];
        p.render.view = o.previewView;
        p.render.interrupted = interruptRequested;
        // Every operator name can be computed for the preview, asked for in --grids or not.
        if (o.previewColor != "normal" && o.previewColor != "none" && !canComputePreviewGrid(o.previewColor))
            throw InputError("--preview-color \"" + o.previewColor +
                             "\": expected normal, none or a derived grid name (mean_curvature, ...)");
    }
    return p;
}
// ---- end of Derived outputs -------------------------------------------------------------------

struct BuildOptions {
    std::string scene, output;
    double voxelSize = 0, halfWidth = 0;
    LimitOptions limits;
    OutputOptions outputs;
    // --- file options (file conventions, issue 5; write speed, issue 7) ---
    std::string codec = "blosc";
    bool half = false, fog = false;
    // --- end of file options ---
    std::string nanovdb; ///< also write the file's grids as NanoVDB (.nvdb), "" for none (issue 17)
    std::string shard; ///< "I/N": build piece I of N (issue 18), "" for the whole grid
};

/// Step timings of a build, for the summary (issue 12: each step, rounded).
struct StepTimes {
    std::vector<std::pair<std::string, double>> steps;
    std::chrono::steady_clock::time_point last = std::chrono::steady_clock::now();
    void mark(const std::string& step)
    {
        const auto now = std::chrono::steady_clock::now();
        steps.emplace_back(step, std::chrono::duration<double>(now - last).count());
        last = now;
    }
    std::string str() const
    {
        std::string s;
        for (const auto& [name, t] : steps) s += (s.empty() ? "" : ", ") + name + " " + formatSeconds(t);
        return s;
    }
};

// ---- Pieces (issue 18): --shard I/N. ------------------------------------------------------------
/// The words of the write options every piece of one build must share (in lskit_shard_key).
std::string writeOptionWords(const BuildOptions& o)
{
    return std::string("codec=") + o.codec + (o.half ? " half" : "") + (o.fog ? " fog" : "");
}

/// The grids of a piece's file, in the one-process file's order: the level set, the derived
/// grids of --grids (shard_grids.h), the fog volume of --fog.
openvdb::GridCPtrVec pieceFileGrids(const BuildOptions& o, const Scene& scene, const ShardPlan& plan, const ShardSpec& spec,
                                    const openvdb::FloatGrid::Ptr& grid)
{
    openvdb::GridPtrVec grids{grid};
    if (!o.outputs.grids.empty()) {
        OperatorSettings os;
        os.scheme = o.outputs.order == 4 ? Scheme::Central4 : Scheme::Central2;
        os.interrupted = interruptRequested;
        const openvdb::GridPtrVec derived = deriveShardGrids(scene, plan, spec, *grid, o.outputs.grids, os, o.voxelSize,
                                                             o.halfWidth, interruptRequested);
        addDerivedGrids(grids, derived, grid->getName());
    }
    openvdb::GridCPtrVec out(grids.begin(), grids.end());
    if (o.fog) out.push_back(makePieceFogVolume(*grid, "density"));
    return out;
}

/// The leaf stream for the build's level set (leaf_stream.h), when its `.vdb` is all the build
/// writes from its values (no derived grid, fog, mesh, preview or NanoVDB file reads them) and
/// streaming pays (leafStreamPays()); else null. `e`: the build's estimateScene().
std::shared_ptr<LeafStream> leafStreamFor(const BuildOptions& o, const Scene& scene, const BuildEstimate& e)
{
    if (!o.outputs.grids.empty() || o.fog || !o.outputs.mesh.empty() || !o.outputs.preview.empty() || !o.nanovdb.empty() ||
        !leafStreamPays(scene, e))
        return nullptr;
    VdbWriteOptions wo;
    wo.codec = parseVdbCodec(o.codec);
    wo.half = o.half;
    const double vs = o.voxelSize > 0 ? o.voxelSize : scene.voxelSize, hw = o.halfWidth > 0 ? o.halfWidth : scene.halfWidth;
    return std::make_shared<LeafStream>(wo, bandBackground(vs, hw));
}

/// lskit build --shard I/N: piece I of N (shard.h), written in the seekable layout for the merge.
int runShardBuild(const BuildOptions& o, const Common& c)
{
    const auto t0 = std::chrono::steady_clock::now();
    const ShardSpec spec = parseShardSpec(o.shard);
    if (o.output.empty()) throw InputError("--output is required (the piece .vdb file to write)");
    requireExtension("--output", o.output, {".vdb"});
    if (!o.outputs.mesh.empty() || !o.outputs.preview.empty() || !o.nanovdb.empty())
        throw InputError("--shard builds a piece of the level set (with --grids and --fog): --mesh, --preview and --nanovdb "
                         "are not available for pieces (make them from the merged file)");
    const Scene scene = loadScene(o.scene, [](const std::string& p) { return readMesh(p); });
    const BuildEstimate estimate = estimateScene(scene, o.voxelSize, o.halfWidth);
    if (checkLimits(o.limits, scene, estimate)) return 0;
    const VdbCodec codec = parseVdbCodec(o.codec);
    ProgressBar bar(ProgressBar::shouldShow(c.quiet));
    RasterSettings::ProgressFn onProgress;
    if (bar.enabled()) onProgress = [&bar](double f, const char* step) { bar.update(f, step); };
    BuildStats stats;
    const std::string key = shardKey(scene, o.voxelSize, o.halfWidth, writeOptionWords(o));
    const ShardPlan plan = planShards(scene, spec.count, o.voxelSize, o.halfWidth);
    const std::shared_ptr<LeafStream> streamed = leafStreamFor(o, scene, estimate);
    openvdb::FloatGrid::Ptr grid = buildShard(scene, plan, spec, key, &stats, o.voxelSize, o.halfWidth, interruptRequested,
                                              onProgress, streamed ? streamed->sink() : RasterSettings::NodeFn());
    if (streamed) streamed->bind(*grid);
    if (interruptRequested()) throw Interrupted();
    const openvdb::GridCPtrVec grids = pieceFileGrids(o, scene, plan, spec, grid);
    VdbWriteOptions wo;
    wo.codec = codec;
    wo.half = o.half;
    wo.seekable = true;
    wo.leaves = streamed.get();
    WriteHooks hooks;
    hooks.interrupted = interruptRequested;
    if (bar.enabled()) hooks.progress = [&bar](double f) { bar.update(f, "write"); };
    hooks.tempFile = [](const std::string& tmp) { setPendingTempFile(tmp); };
    try {
        writeVdb(o.output, grids, openvdb::MetaMap(), wo, hooks);
    } catch (...) {
        setPendingTempFile("");
        throw;
    }
    setPendingTempFile("");
    bar.clear();
    if (!c.quiet)
        std::cout << "lskit build: wrote piece " << spec.str() << " to " << o.output << ": " << grid->activeVoxelCount()
                  << " active voxels in " << grid->tree().leafCount() << " leaves, "
                  << grid->tree().root().childCount() << " root node(s); "
                  << formatSeconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count())
                  << " (merge the " << spec.count << " pieces with lskit merge)\n";
    return 0;
}

/// Out of core (issue 18): when the whole build's estimate exceeds the memory limit, the fewest
/// pieces (shard.h) each of whose estimates fits it, or nothing when the whole build fits (or
/// cannot be split: checkLimits() then refuses it as before). Throws InputError when even one
/// root node's piece would exceed the limit.
std::optional<ShardPlan> outOfCorePlan(const BuildOptions& o, const Scene& scene, const BuildEstimate& e)
{
    const MemoryLimit limit = memoryLimit(o.limits);
    if (limit.bytes <= 0 || !(e.peakBytes > limit.bytes) || !std::isfinite(e.peakBytes) || e.peakBytes > 1e300)
        return std::nullopt;
    if (!o.outputs.grids.empty() || !o.outputs.mesh.empty() || !o.outputs.preview.empty() || !o.nanovdb.empty())
        return std::nullopt; // these need the whole grid in memory: checkLimits() refuses as before
    const double vs = o.voxelSize > 0 ? o.voxelSize : scene.voxelSize, hw = o.halfWidth > 0 ? o.halfWidth : scene.halfWidth;
    // Planning estimates every root slot: only for grids of at most kMaxSlots of them (a 16k³
    // grid has 64); beyond, the build is refused as before.
    constexpr std::size_t kMaxSlots = 4096;
    if (shardSlotCount(scene, vs, hw) > kMaxSlots) return std::nullopt;
    // A piece's peak: the process baseline plus the rest of the whole build's, in proportion to
    // the piece's estimated grid, plus 20 %: for the margin it builds around its nodes, and for
    // what the estimate misses (the whole 1/1024 sphere peaks ~4 % above its estimate, and a piece
    // of it 3 % above its share). The allocator's freed pages go back to the system between
    // pieces (releaseFreedMemory()).
    // (The nodes' costs are estimated once, the cuts made for each N from them.)
    const ShardPlan base = planShards(scene, 2, vs, hw);
    ShardPlan plan = base;
    double total = 0;
    std::size_t nonEmpty = 0;
    for (std::size_t i = 0; i < base.slots.size(); ++i) {
        total += base.cost[i];
        if (base.cost[i] > 0 && base.nodeShare[i].empty()) nonEmpty += kShardNodesPerSlot;
        for (float f : base.nodeShare[i]) nonEmpty += f > 0 ? 1 : 0;
    }
    double worst = 0;
    for (int n = std::max(2, int(std::ceil(e.peakBytes / limit.bytes))); total > 0 && n <= int(kMaxSlots); n = std::max(n + 1, int(n * 1.25))) {
        plan = base.withCount(n);
        worst = 0;
        for (int i = 0; i < n; ++i)
            worst = std::max(worst, kProcessBaselineBytes + 1.2 * (e.peakBytes - kProcessBaselineBytes) * plan.costOf(i) / total);
        if (worst <= limit.bytes) return plan;
        if (std::size_t(n) >= nonEmpty) break; // one 128³ node per piece already
    }
    throw InputError(scene.fileName + ": the build would need " + describeEstimate(e) + ", more than the limit of "
                     + formatBytes(limit.bytes) + " (" + limit.source + "), and built out of core piece by piece its "
                     + "largest piece would still need " + formatBytes(worst)
                     + "; use a larger voxel_size, a smaller domain, or raise --max-memory");
}

/// Builds the pieces of `plan` one at a time into piece files beside the output and merges them
/// into the output (byte-identical to the in-memory build); the piece files are removed.
int runOutOfCoreBuild(const BuildOptions& o, const Common& c, const Scene& scene, const ShardPlan& plan, const BuildEstimate& estimate)
{
    const auto t0 = std::chrono::steady_clock::now();
    requireExtension("--output", o.output, {".vdb"});
    resolveOutputTarget(o.output); // the output's directory exists, the target is a file: before any work
    const std::string key = shardKey(scene, o.voxelSize, o.halfWidth, writeOptionWords(o));
    std::vector<std::string> pieces;
    const auto removePieces = [&] {
        for (const std::string& p : pieces) {
            std::remove(p.c_str());
            trackStagingFile(p, false);
        }
    };
    ProgressBar bar(ProgressBar::shouldShow(c.quiet));
    std::uint64_t voxels = 0;
    try {
        VdbWriteOptions wo;
        wo.codec = parseVdbCodec(o.codec);
        wo.half = o.half;
        wo.seekable = true;
        for (int i = 0; i < plan.count; ++i) {
            const std::string path = o.output + ".piece-" + std::to_string(i) + "-of-" + std::to_string(plan.count) + ".vdb";
            RasterSettings::ProgressFn onProgress;
            if (bar.enabled())
                onProgress = [&bar, i, &plan](double f, const char*) {
                    bar.update((i + f) / plan.count, ("piece " + std::to_string(i + 1) + "/" + std::to_string(plan.count)).c_str());
                };
            std::shared_ptr<LeafStream> streamed = leafStreamFor(o, scene, estimate);
            openvdb::FloatGrid::Ptr grid = buildShard(scene, plan, {i, plan.count}, key, nullptr, o.voxelSize, o.halfWidth,
                                                      interruptRequested, onProgress,
                                                      streamed ? streamed->sink() : RasterSettings::NodeFn());
            if (streamed) streamed->bind(*grid);
            if (interruptRequested()) throw Interrupted();
            voxels += grid->activeVoxelCount();
            openvdb::GridCPtrVec grids = pieceFileGrids(o, scene, plan, {i, plan.count}, grid);
            pieces.push_back(path);
            trackStagingFile(path, true);
            WriteHooks hooks;
            hooks.interrupted = interruptRequested;
            wo.leaves = streamed.get();
            writeVdb(path, grids, openvdb::MetaMap(), wo, hooks);
            wo.leaves = nullptr;
            grids.clear();
            grid.reset();
            streamed.reset();
            releaseFreedMemory();
        }
        if (bar.enabled()) bar.update(0.99, "merge");
        WriteHooks hooks;
        hooks.interrupted = interruptRequested;
        hooks.tempFile = [](const std::string& tmp) { setPendingTempFile(tmp); };
        mergeVdbPieces(pieces, o.output, hooks);
        setPendingTempFile("");
    } catch (...) {
        setPendingTempFile("");
        removePieces();
        throw;
    }
    removePieces();
    bar.clear();
    if (!c.quiet)
        std::cout << "lskit build: wrote " << o.output << " out of core, in " << plan.count << " pieces (the estimate exceeds "
                  << memoryLimit(o.limits).source << ")\n  level set \"" << scene.name << "\": " << voxels
                  << " active voxels; "
                  << formatSeconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count())
                  << " in all\n";
    return 0;
}

/// A seekable stream over bytes in memory, without copying them (rank 0's own piece).
class MemoryStream : public std::istream {
public:
    MemoryStream(const char* data, std::size_t size) : std::istream(nullptr), mBuf(data, size) { rdbuf(&mBuf); }

private:
    struct Buf : std::streambuf {
        Buf(const char* data, std::size_t size)
        {
            char* p = const_cast<char*>(data); // read only: the get area is never written
            setg(p, p, p + size);
        }
        pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override
        {
            const off_type base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? gptr() - eback() : egptr() - eback();
            return seekpos(pos_type(base + off), which);
        }
        pos_type seekpos(pos_type pos, std::ios_base::openmode) override
        {
            if (off_type(pos) < 0 || off_type(pos) > egptr() - eback()) return pos_type(off_type(-1));
            setg(eback(), eback() + off_type(pos), egptr());
            return pos;
        }
    } mBuf;
};

/// The steps of one rank's part of an MPI build, for the summary's timeline: when each ended
/// (wall clock, comparable across the ranks of one machine), and the process's CPU time and
/// minor page faults at that point (so that a step's own CPU and faults are differences: on a
/// shared machine the wall clock alone cannot tell a slow step from a descheduled one).
class RankTimeline {
public:
    /// The steps, in order; "start" is the process's start (from /proc/self/stat), "init" the
    /// start and end of MPI_Init (mpi::initTimes()).
    static constexpr const char* kSteps[] = {"start", "MPI_Init begin", "MPI_Init", "load", "plan", "build", "topology",
                                             "agree", "heads", "leaves", "send or write"};
    static constexpr std::size_t kCount = sizeof kSteps / sizeof kSteps[0];
    RankTimeline()
    {
        mValues.assign(3 * kCount, 0.0);
        set(0, processStart(), 0, 0);
        const mpi::InitTimes init = mpi::initTimes();
        set(1, init.before, 0, 0);
        set(2, init.after, 0, 0);
    }
    /// Records the end of step `name` now.
    void mark(const char* name)
    {
        for (std::size_t i = 0; i < kCount; ++i)
            if (std::string(kSteps[i]) == name) {
                timespec cpu{};
                clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu);
                rusage ru{};
                getrusage(RUSAGE_SELF, &ru);
                set(i, mpi::epochSeconds(), double(cpu.tv_sec) + 1e-9 * double(cpu.tv_nsec), double(ru.ru_minflt));
            }
    }
    /// 3 values per step (wall, cpu, faults): the same count on every rank, for mpi::gather().
    const std::vector<double>& values() const { return mValues; }

    /// The lines of the summary from every rank's values() (concatenated in rank order).
    static std::string describe(const std::vector<double>& all, int ranks)
    {
        double origin = 0;
        for (int r = 0; r < ranks; ++r) {
            const double t = all[std::size_t(r) * 3 * kCount];
            if (t > 0 && (origin == 0 || t < origin)) origin = t;
        }
        std::ostringstream s;
        s.setf(std::ios::fixed);
        s.precision(2);
        s << "  timeline (seconds from the first rank's start; each step's end, then its CPU seconds and minor page faults):\n";
        for (int r = 0; r < ranks; ++r) {
            const double* v = all.data() + std::size_t(r) * 3 * kCount;
            s << "    rank " << r << ": start " << (v[0] - origin) << ", MPI_Init " << (v[3] - origin) << "–" << (v[6] - origin);
            double cpu = 0, faults = 0;
            for (std::size_t i = 3; i < kCount; ++i) {
                if (v[3 * i] == 0) continue;
                s << ", " << kSteps[i] << " " << (v[3 * i] - origin) << " (" << (v[3 * i + 1] - cpu) << " cpu, "
                  << std::int64_t(v[3 * i + 2] - faults) << " faults)";
                cpu = v[3 * i + 1];
                faults = v[3 * i + 2];
            }
            s << "\n";
        }
        return s.str();
    }

private:
    void set(std::size_t i, double wall, double cpu, double faults)
    {
        mValues[3 * i] = wall;
        mValues[3 * i + 1] = cpu;
        mValues[3 * i + 2] = faults;
    }
    /// The process's start (seconds since the epoch; 0 when /proc is not readable): its start
    /// in clock ticks since boot, field 22 of /proc/self/stat, against CLOCK_BOOTTIME.
    static double processStart()
    {
        std::FILE* f = std::fopen("/proc/self/stat", "r");
        if (!f) return 0;
        char buf[1024];
        const std::size_t n = std::fread(buf, 1, sizeof buf - 1, f);
        std::fclose(f);
        buf[n] = 0;
        const char* p = std::strrchr(buf, ')'); // (the command name may hold spaces)
        if (!p) return 0;
        unsigned long long ticks = 0;
        // Fields 3 to 21 after the name, then starttime.
        if (std::sscanf(p + 1, " %*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %*u %*u %*d %*d %*d %*d %*d %*d %llu", &ticks) != 1)
            return 0;
        timespec boot{};
        clock_gettime(CLOCK_BOOTTIME, &boot);
        const double sinceBoot = double(boot.tv_sec) + 1e-9 * double(boot.tv_nsec);
        return mpi::epochSeconds() - sinceBoot + double(ticks) / double(sysconf(_SC_CLK_TCK));
    }
    std::vector<double> mValues;
};

/// `lskit: error: RANKS: ` before every line of a message from those ranks (rank 0 reports them).
void printRankError(const std::string& ranks, const std::string& message)
{
    std::istringstream lines(message);
    for (std::string line; std::getline(lines, line);) std::cerr << "lskit: error: " << ranks << ": " << line << "\n";
}

/// mpirun -np N lskit build (issue 18): rank r builds piece r of N (shard.h) and writes it in two
/// parts (vdb_merge.h SplitPiece): its head (the topology, a few percent of the bytes), which
/// every rank sends to rank 0 once all have succeeded, then its leaves. Rank 0 writes the one
/// file through the merge (vdb_merge.h) — the file's head and every piece's topology, then its
/// own leaves compressed straight into the file while the other ranks compress theirs and send
/// them block by block as they are made, then theirs — the bytes of the one-process build. A
/// failure on any rank makes every rank return its exit code, rank 0 printing what failed where;
/// nothing is written (rank 0 writes atomically, and drains the other ranks' sends first).
int runMpiBuild(const BuildOptions& o, const Common& c, const mpi::World& world)
{
    const auto t0 = std::chrono::steady_clock::now();
    const auto since = [](std::chrono::steady_clock::time_point t) {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
    };
    RankTimeline timeline;
    std::shared_ptr<LeafStream> streamed; // (before the piece: its leaf writers read it)
    SplitPiece piece; // this rank's piece: its head in memory, its leaves still to write
    double voxels = 0, buildSeconds = 0, serializeSeconds = 0;
    int code = 0;
    std::string message;
    try {
        if (!o.shard.empty())
            throw InputError("--shard cannot be used under mpirun: each of the " + std::to_string(world.size)
                             + " ranks builds its own piece (rank/" + std::to_string(world.size) + ")");
        if (o.limits.dryRun) throw InputError("--dry-run is for one process: run it without mpirun");
        if (!o.outputs.mesh.empty() || !o.outputs.preview.empty() || !o.nanovdb.empty())
            throw InputError("--mesh, --preview and --nanovdb are not available under mpirun (they need the whole "
                             "grid in one process): make them from the written file (lskit mesh, render, convert)");
        if (o.output.empty()) throw InputError("--output is required (the .vdb file rank 0 writes)");
        requireExtension("--output", o.output, {".vdb"});
        if (world.rank == 0) resolveOutputTarget(o.output); // the output's directory exists: before any work
        const Scene scene = loadScene(o.scene, [](const std::string& p) { return readMesh(p); });
        timeline.mark("load");
        const double vs = o.voxelSize > 0 ? o.voxelSize : scene.voxelSize, hw = o.halfWidth > 0 ? o.halfWidth : scene.halfWidth;
        // This rank's share of the whole build's estimated peak (as the out-of-core build counts
        // a piece's), against this rank's memory limit.
        const BuildEstimate e = estimateScene(scene, vs, hw);
        const MemoryLimit limit = memoryLimit(o.limits);
        const ShardPlan plan = planShards(scene, world.size, vs, hw); // (made once: the check and the build use it)
        if (limit.bytes > 0 && std::isfinite(e.peakBytes)) {
            double total = 0;
            for (double cost : plan.cost) total += cost;
            const double share = total > 0 ? plan.costOf(world.rank) / total : 0;
            const double peak = kProcessBaselineBytes + 1.1 * std::max(0.0, e.peakBytes - kProcessBaselineBytes) * share;
            if (peak > limit.bytes)
                throw InputError(scene.fileName + ": piece " + ShardSpec{world.rank, world.size}.str() + " of the build would need "
                                 + formatBytes(peak) + " (" + formatNumber(100 * share) + " % of " + describeEstimate(e)
                                 + "), more than this rank's limit of " + formatBytes(limit.bytes) + " (" + limit.source
                                 + "); run more ranks, use a larger voxel_size, or raise --max-memory");
        }
        const std::string key = shardKey(scene, o.voxelSize, o.halfWidth, writeOptionWords(o));
        timeline.mark("plan");
        streamed = leafStreamFor(o, scene, e);
        openvdb::FloatGrid::Ptr grid = buildShard(scene, plan, {world.rank, world.size}, key, nullptr, o.voxelSize, o.halfWidth,
                                                  interruptRequested, {}, streamed ? streamed->sink() : RasterSettings::NodeFn());
        if (streamed) streamed->bind(*grid);
        if (interruptRequested()) throw Interrupted();
        timeline.mark("build");
        voxels = double(grid->activeVoxelCount());
        const auto t1 = std::chrono::steady_clock::now();
        buildSeconds = std::chrono::duration<double>(t1 - t0).count();
        openvdb::GridCPtrVec grids = pieceFileGrids(o, scene, plan, {world.rank, world.size}, grid);
        VdbWriteOptions wo;
        wo.codec = parseVdbCodec(o.codec);
        wo.half = o.half;
        wo.seekable = true;
        wo.leaves = streamed.get(); // (the leaves' bytes, written as the rasterizer made them)
        // (Its leaf writers hold the trees; on a rank > 0 they free them as they go: the blocks
        // its leaves are sent from then reuse the trees' memory rather than fresh pages.)
        piece = writeSplitPiece(grids, wo, world.rank != 0);
        serializeSeconds = since(t1);
        timeline.mark("topology");
    } catch (...) {
        code = failureExitCode(std::current_exception(), message);
        piece = SplitPiece();
    }
    const mpi::Outcome agreed = mpi::agree(code, message);
    timeline.mark("agree");
    if (agreed.code != 0) {
        if (world.rank == 0) {
            for (const auto& [ranks, m] : agreed.messages) printRankError(ranks, m);
            std::cerr << "lskit: nothing written: " << (agreed.messages.size() == 1 ? agreed.messages.front().first : "several ranks")
                      << " failed\n";
        }
        return agreed.code;
    }
    // The heads to rank 0 (every piece's topology comes before rank 0's leaves in the file).
    const std::vector<std::string> heads = mpi::gatherBytes(piece.head.data(), piece.head.size());
    timeline.mark("heads");
    const std::size_t gridCount = piece.leaves.size();
    // Per rank, after its timeline: bytes sent to rank 0, active voxels, build, serialize and send seconds.
    constexpr std::size_t kExtras = 5;
    if (world.rank != 0) {
        const auto tl = std::chrono::steady_clock::now();
        mpi::LeafSender sender;
        int failed = 0;
        try {
            std::ostream os(&sender);
            for (const auto& leaves : piece.leaves) {
                if (interruptRequested()) throw Interrupted();
                if (leaves) leaves(os);
                if (!os) throw IoError("<MPI>", "cannot send the leaves to rank 0");
                sender.endGrid();
            }
        } catch (...) {
            std::string why;
            failed = failureExitCode(std::current_exception(), why);
            sender.fail(failed, why);
        }
        serializeSeconds += since(tl);
        timeline.mark("leaves");
        const double sendSeconds = sender.finish();
        piece = SplitPiece(); // (the grid's memory back)
        const int released = mpi::awaitRelease();
        timeline.mark("send or write");
        std::vector<double> mine = timeline.values();
        mine.insert(mine.end(), {double(sender.sent()), voxels, buildSeconds,
                                 serializeSeconds, sendSeconds});
        mpi::gather(mine); // (for rank 0's summary)
        return failed != 0 ? failed : released;
    }
    // Rank 0: the one file, streamed: the glue and the heads, its own leaves, the others'.
    const auto tw = std::chrono::steady_clock::now();
    std::vector<std::unique_ptr<mpi::LeafReceiver>> receivers;
    for (int r = 1; r < world.size; ++r) receivers.push_back(std::make_unique<mpi::LeafReceiver>(r, gridCount));
    double ownLeafSeconds = 0;
    MergeStats merged;
    const auto othersDone = [&](int releaseCode) {
        for (auto& r : receivers) r->drain(); // (their sends complete before they are released)
        mpi::release(releaseCode);
        std::vector<double> mine = timeline.values();
        mine.insert(mine.end(), kExtras, 0.0);
        return mpi::gather(mine);
    };
    try {
        std::vector<PieceStream> streams;
        streams.push_back({"rank 0's piece",
                           [&piece] {
                               return std::unique_ptr<std::istream>(std::make_unique<MemoryStream>(piece.head.data(), piece.head.size()));
                           },
                           [&](std::size_t g, std::ostream& out) {
                               const auto tl = std::chrono::steady_clock::now();
                               if (piece.leaves.at(g)) piece.leaves[g](out); // compressed straight into the file
                               ownLeafSeconds += since(tl);
                               if (g + 1 == gridCount) timeline.mark("leaves");
                           }});
        for (int r = 1; r < world.size; ++r) {
            const std::string& head = heads[std::size_t(r)];
            mpi::LeafReceiver& receiver = *receivers[std::size_t(r - 1)];
            streams.push_back({"rank " + std::to_string(r) + "'s piece",
                               [&head] { return std::unique_ptr<std::istream>(std::make_unique<MemoryStream>(head.data(), head.size())); },
                               [&receiver](std::size_t, std::ostream& out) { receiver.copyGrid(out); }});
        }
        WriteHooks hooks;
        hooks.interrupted = interruptRequested;
        hooks.tempFile = [](const std::string& tmp) { setPendingTempFile(tmp); };
        merged = mergeVdbPieceStreams(streams, o.output, hooks);
        setPendingTempFile("");
    } catch (const mpi::RankFailed& e) {
        setPendingTempFile("");
        othersDone(e.code);
        const std::string ranks = "rank " + std::to_string(e.rank) + " of " + std::to_string(world.size);
        printRankError(ranks, e.what());
        std::cerr << "lskit: nothing written: " << ranks << " failed\n";
        return e.code;
    } catch (...) {
        setPendingTempFile("");
        std::string m;
        othersDone(failureExitCode(std::current_exception(), m));
        throw;
    }
    serializeSeconds += ownLeafSeconds;
    piece = SplitPiece();
    mpi::release(0);
    timeline.mark("send or write");
    const double writeSeconds = since(tw);
    const double waitSeconds = mpi::receiveWaitSeconds();
    std::vector<double> mine = timeline.values();
    mine.insert(mine.end(), {0.0, voxels, buildSeconds, serializeSeconds, 0.0});
    const std::vector<double> gathered = mpi::gather(mine);
    const std::size_t per = mine.size();
    std::vector<double> timelines;
    double slowest = 0, serialize = 0, sent = 0, sendSeconds = 0, headBytes = 0;
    for (int r = 0; r < world.size; ++r) {
        const auto at = gathered.begin() + std::ptrdiff_t(per * std::size_t(r));
        timelines.insert(timelines.end(), at, at + std::ptrdiff_t(per - kExtras));
        const double* x = gathered.data() + per * std::size_t(r) + per - kExtras;
        sent += x[0];
        slowest = std::max(slowest, x[2]);
        serialize = std::max(serialize, x[3]);
        sendSeconds = std::max(sendSeconds, x[4]);
        headBytes += double(heads[std::size_t(r)].size());
    }
    if (!c.quiet) {
        std::cout << "lskit build: wrote " << o.output << " from " << world.size << " MPI ranks (one piece each)\n"
                  << "  level set: " << merged.activeVoxels << " active voxels, " << formatBytes(double(merged.bytes)) << " ("
                  << formatBytes(headBytes + sent) << " sent to rank 0: " << formatBytes(headBytes) << " of topology, then "
                  << formatBytes(sent) << " of leaves)\n"
                  << "  time: build " << formatSeconds(slowest) << " (slowest rank), serialize " << formatSeconds(serialize)
                  << " (slowest rank), gather and write " << formatSeconds(writeSeconds) << " (rank 0); "
                  << formatSeconds(since(t0)) << " in all\n"
                  << "  gather and write: rank 0 waited " << formatSeconds(waitSeconds) << " for the other ranks' bytes (their sends: "
                  << formatSeconds(sendSeconds) << " on the slowest), wrote its own leaves in " << formatSeconds(ownLeafSeconds)
                  << " (serialize and write overlap: the other ranks compressed theirs meanwhile), and wrote the heads and the "
                     "others' leaves for the rest\n"
                  << RankTimeline::describe(timelines, world.size);
    }
    return 0;
}
// ---- end of Pieces ----------------------------------------------------------------------------

int runBuild(const BuildOptions& o, const Common& c)
{
    if (const mpi::World world = mpi::world(); world.size > 1) return runMpiBuild(o, c, world);
    if (!o.shard.empty()) return runShardBuild(o, c);
    const auto t0 = std::chrono::steady_clock::now();
    if (o.output.empty() && !o.limits.dryRun)
        throw InputError("--output is required (the .vdb file to write), except with --dry-run");
    if (!o.output.empty()) requireExtension("--output", o.output, {".vdb"});
    const PreparedOutputs prepared = prepareOutputs(o.outputs);
    const Scene scene = loadScene(o.scene, [](const std::string& p) { return readMesh(p); });
    const BuildEstimate estimate = estimateScene(scene, o.voxelSize, o.halfWidth); // (once: the checks and the stream's choice use it)
    if (!o.limits.dryRun)
        if (const std::optional<ShardPlan> plan = outOfCorePlan(o, scene, estimate))
            return runOutOfCoreBuild(o, c, scene, *plan, estimate);
    // --dry-run over the limit says what the build would do: go out of core, or be refused and why.
    std::string overVerdict;
    if (o.limits.dryRun) {
        try {
            if (const std::optional<ShardPlan> plan = outOfCorePlan(o, scene, estimate))
                overVerdict = "over the limit: the build would go out of core, in " + std::to_string(plan->count)
                              + " pieces built one at a time and streamed into the one output";
        } catch (const InputError& e) {
            overVerdict = std::string("the build would be refused: ") + e.what();
        }
    }
    if (checkLimits(o.limits, scene, estimate, overVerdict)) return 0;
    // Every output path is checked before any work, and the files are committed together at the
    // end: all of them, or none (an existing output keeps its bytes when a later one fails).
    OutputSet outputs;
    outputs.onStaging = [](const std::string& path, bool exists) { trackStagingFile(path, exists); };
    outputs.add(o.output);
    if (!o.outputs.mesh.empty()) outputs.add(o.outputs.mesh);
    if (!o.outputs.preview.empty()) outputs.add(o.outputs.preview);
    if (!o.nanovdb.empty()) {
        requireExtension("--nanovdb", o.nanovdb, {".nvdb"});
        outputs.add(o.nanovdb);
    }
    StepTimes times;
    BuildStats stats;
    ProgressBar bar(ProgressBar::shouldShow(c.quiet));
    RasterSettings::ProgressFn onProgress;
    if (bar.enabled()) onProgress = [&bar](double f, const char* step) { bar.update(f, step); };
    // The leaves written for the file as they are made, where that pays (leafStreamFor()).
    const std::shared_ptr<LeafStream> streamed = leafStreamFor(o, scene, estimate);
    openvdb::FloatGrid::Ptr grid = buildScene(scene, &stats, o.voxelSize, o.halfWidth, interruptRequested, onProgress,
                                              streamed ? streamed->sink() : RasterSettings::NodeFn());
    if (streamed) streamed->bind(*grid);
    if (interruptRequested()) throw Interrupted();
    times.mark("build");
    openvdb::GridPtrVec grids{grid};
    std::vector<std::string> notes;
    if (!prepared.ops.empty()) {
        OperatorSettings os;
        os.scheme = o.outputs.order == 4 ? Scheme::Central4 : Scheme::Central2;
        os.interrupted = interruptRequested;
        if (bar.enabled()) bar.update(0, "derive");
        const double band = grid->background() / grid->voxelSize()[0];
        const int used = deriveSceneGrids(grids, grid, scene, prepared.ops, os, grid->voxelSize()[0],
                                          interruptRequested, onProgress);
        if (used > 0)
            notes.push_back("derived grids computed on a band of ±" + std::to_string(used)
                            + " voxels (their stencils need it); the level set keeps its band of ±"
                            + formatNumber(band));
        times.mark("derive");
    }
    // --- file options (file conventions, issue 5; write speed, issue 7) ---
    LevelSetFileOptions fo;
    fo.vdb.codec = parseVdbCodec(o.codec);
    fo.vdb.half = o.half;
    fo.vdb.leaves = streamed.get();
    fo.fog = o.fog;
    const openvdb::GridCPtrVec out = levelSetFileGrids(grids, fo);
    // The fog volume is also one of the grids the summary lists and the preview may colour by.
    if (o.fog) grids.push_back(openvdb::ConstPtrCast<openvdb::GridBase>(out.back()));
    // --- end of file options ---
    WriteHooks hooks;
    hooks.interrupted = interruptRequested;
    if (bar.enabled()) hooks.progress = [&bar](double f) { bar.update(f, "write"); };
    hooks.tempFile = [](const std::string& tmp) { setPendingTempFile(tmp); };
    try {
        outputs.write(o.output, [&](const std::string& path) { writeVdb(path, out, openvdb::MetaMap(), fo.vdb, hooks); });
    } catch (...) {
        setPendingTempFile("");
        throw;
    }
    setPendingTempFile("");
    times.mark("write");
    if (!o.nanovdb.empty()) {
        outputs.write(o.nanovdb, [&](const std::string& path) { writeNanoVdb(path, out); });
        notes.push_back("NanoVDB " + o.nanovdb + ": " + std::to_string(out.size()) + " grid(s), 32-bit floats");
        times.mark("nanovdb");
    }
    if (!o.outputs.mesh.empty()) {
        if (bar.enabled()) bar.update(0, "mesh");
        MeshSettings ms;
        ms.triangles = o.outputs.triangles;
        ms.interrupted = interruptRequested;
        const Mesh mesh = meshLevelSet(*grid, ms);
        outputs.write(o.outputs.mesh, [&](const std::string& path) { writeMesh(path, meshFormatFromPath(o.outputs.mesh), mesh); });
        // What the file holds: STL has triangles only (every quad split, as its writer does).
        std::size_t faces = mesh.faceCount();
        if (meshFormatFromPath(o.outputs.mesh) == MeshFormat::Stl) {
            faces = mesh.triangles.size();
            glm::uvec3 t[2];
            for (const auto& q : mesh.quads) faces += std::size_t(splitQuad(mesh.points, q, t));
        }
        notes.push_back("mesh " + o.outputs.mesh + ": " + std::to_string(mesh.points.size()) + " vertices, " +
                        std::to_string(faces) + " faces");
        times.mark("mesh");
    }
    if (!o.outputs.preview.empty()) {
        if (bar.enabled()) bar.update(0, "render");
        PreviewRequest req;
        req.surface = grid->getName();
        req.color = o.outputs.previewColor;
        std::vector<std::string> computed;
        RenderSettings rs = prepared.render;
        if (bar.enabled()) rs.progress = [&bar](double f) { bar.update(f, "render"); };
        outputs.write(o.outputs.preview,
                      [&](const std::string& path) { writePreview(path, grids, req, rs, o.output, &computed); });
        std::string note = "preview " + o.outputs.preview;
        for (const std::string& name : computed) note += " (computed \"" + name + "\" for it, not written to the .vdb)";
        notes.push_back(note);
        times.mark("preview");
    }
    if (interruptRequested()) throw Interrupted();
    outputs.commit();
    bar.clear();
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!c.quiet) {
        const openvdb::CoordBBox ib = grid->evalActiveVoxelBoundingBox();
        const openvdb::BBoxd wb = grid->transform().indexToWorld(ib);
        const double vs = grid->voxelSize()[0];
        std::cout << "lskit build: wrote " << o.output << "\n"
                  << "  level set \"" << grid->getName() << "\": " << grid->activeVoxelCount() << " active voxels in "
                  << grid->tree().leafCount() << " leaves, "
                  << formatBytes(double(grid->memUsage()) + (streamed ? double(streamed->bytes()) : 0.0)) << " in memory"
                  << (streamed ? " (written as built: the values held as the file's " + formatBytes(double(streamed->bytes()))
                                     + " of leaf bytes)"
                               : std::string())
                  << "\n"
                  << "  voxel size " << vs << ", band ±" << grid->background() / vs << " voxels, world bbox "
                  << wb.min() << " – " << wb.max() << " (index " << ib.min() << " – " << ib.max() << ")\n"
                  << "  " << stats.leafShapes << " shape(s), " << stats.csgOperations << " CSG operation(s)"
                  << (stats.redistanced ? ", redistanced (smooth blend or non-uniform transform)" : "")
                  << "; built in " << formatSeconds(stats.seconds) << "\n"
                  << "  time: " << times.str() << "; " << formatSeconds(total) << " in all\n";
        for (std::size_t i = 1; i < grids.size(); ++i)
            std::cout << "  derived grid \"" << grids[i]->getName() << "\": " << grids[i]->activeVoxelCount()
                      << " active voxels\n";
        for (const std::string& n : notes) std::cout << "  " << n << "\n";
    }
    for (const auto& g : grids) keepUntilExit(g);
    for (const auto& g : out) keepUntilExit(g);
    if (streamed) keepUntilExit(streamed);
    return 0;
}

} // namespace

Action addBuild(CLI::App& app, Common& common)
{
    auto o = std::make_shared<BuildOptions>();
    CLI::App* sub = app.add_subcommand("build", "Build the narrow-band level set of a JSON scene and write it as .vdb");
    sub->add_option("scene", o->scene, "Scene file (JSON, format version 1; see docs/scene-format.md)")->required();
    sub->add_option("-o,--output", o->output, "Output .vdb file (written atomically; required unless --dry-run)");
    sub->add_option("--voxel-size", o->voxelSize, "Override the scene's voxel_size (world units, > 0)")
        ->check(CLI::PositiveNumber);
    sub->add_option("--half-width", o->halfWidth, "Override the scene's half_width (voxels, >= 1)")
        ->check(CLI::Range(1.0, 1e6));
    sub->add_option("--threads", common.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 4096));
    // --- file options (file conventions, issue 5; write speed, issue 7) ---
    sub->add_option("--codec", o->codec,
                    "File codec: blosc (default, OpenVDB's), zip (OpenVDB never zips level sets or fog volumes: "
                    "they are written as with active), active (active values only, uncompressed: fastest to "
                    "write) or none")
        ->check(CLI::IsMember({"blosc", "zip", "active", "none"}));
    sub->add_flag("--half", o->half, "Store voxel values as 16-bit half floats (about 2^-11 relative error)");
    sub->add_flag("--fog", o->fog,
                  "Also write a fog volume grid named \"density\" (0 outside, ramp to 1 inside; for renderers)");
    // --- end of file options ---
    sub->add_option("--nanovdb", o->nanovdb,
                    "Also write the same grids as a NanoVDB file (.nvdb, 32-bit floats; see 'lskit convert' for "
                    "quantized ones)");
    sub->add_option("--shard", o->shard,
                    "Build only piece I of N (0-based, e.g. 0/4): a run of whole 128^3 VDB nodes, balanced by the estimate; "
                    "merge the N pieces with lskit merge (docs/scale-out.md)");
    sub->add_flag("-q,--quiet", common.quiet, "Print nothing on success (and no progress bar)");
    addLimitOptions(sub, o->limits);
    addOutputOptions(sub, o->outputs);
    return [o, &common] { return runBuild(*o, common); };
}

} // namespace lskit::cli

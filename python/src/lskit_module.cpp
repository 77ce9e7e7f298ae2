// SPDX-License-Identifier: Apache-2.0
// lskit._lskit — the compiled half of the Python package `lskit` (pybind11): building scenes,
// grids as numpy arrays, derived grids, meshes, pictures, files, the accuracy report.
//
// A thin front end, like the CLI: every operation is one library call (build.h, analyze.h,
// level_set_file.h, mesh.h, render.h, accuracy.h, nanovdb_io.h); this file converts arguments,
// releases the GIL around the long calls and turns lskit's typed errors into Python exceptions
// (lskit.SceneError, lskit.InputFileError, ... mirroring error.h; Interrupted becomes
// KeyboardInterrupt). The scene objects are pure Python (lskit/shapes.py).
#include "lskit/accuracy.h"
#include "lskit/accuracy_report.h"
#include "lskit/analyze.h"
#include "lskit/build.h"
#include "lskit/derived_grids.h"
#include "lskit/error.h"
#include "lskit/level_set_file.h"
#include "lskit/mesh.h"
#include "lskit/mesh_io.h"
#include "lskit/nanovdb_io.h"
#include "lskit/operators.h"
#include "lskit/render.h"
#include "lskit/scene.h"
#include "lskit/vdb_io.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>
#include <openvdb/tools/Interpolation.h>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <csignal>
#include <cstring>
#include <functional>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace py = pybind11;

namespace {

// ---- Ctrl-C ---------------------------------------------------------------------------------
// While a long call runs with the GIL released, Python's own SIGINT handler cannot run (it only
// sets a flag that the interpreter checks between bytecodes). So the call installs a C handler
// that sets gInterrupt, which the library's `interrupted` hooks poll (every long step does, about
// every 0.1 s); the previous handler is restored when the call ends, and an Interrupted error
// becomes KeyboardInterrupt. Only in the main thread, where Python delivers signals.

std::atomic<bool> gInterrupt{false};

extern "C" void lskitOnSigint(int) { gInterrupt.store(true, std::memory_order_relaxed); }

bool interruptRequested() { return gInterrupt.load(std::memory_order_relaxed); }

class SigintScope {
public:
    SigintScope()
    {
        py::object threading = py::module_::import("threading");
        if (!threading.attr("current_thread")().is(threading.attr("main_thread")())) return;
        gInterrupt.store(false);
        struct sigaction sa {};
        sa.sa_handler = lskitOnSigint;
        sigemptyset(&sa.sa_mask);
        mInstalled = sigaction(SIGINT, &sa, &mOld) == 0;
    }
    ~SigintScope()
    {
        if (mInstalled) sigaction(SIGINT, &mOld, nullptr);
    }
    SigintScope(const SigintScope&) = delete;
    SigintScope& operator=(const SigintScope&) = delete;

private:
    struct sigaction mOld {};
    bool mInstalled = false;
};

// ---- errors ---------------------------------------------------------------------------------
struct ErrorTypes {
    py::object error, inputError, invalidShape, sceneError, ioError, inputFileError, badFileError, fontError;
};
ErrorTypes* gErrors = nullptr; // created once in PYBIND11_MODULE, never freed (module lifetime)

void raiseTyped(const py::object& type, const char* what, const std::function<void(py::object&)>& fill = {})
{
    py::object e = type(what);
    if (fill) fill(e);
    PyErr_SetObject(type.ptr(), e.ptr());
}

void translate(std::exception_ptr p)
{
    try {
        if (p) std::rethrow_exception(p);
    } catch (const lskit::Interrupted&) {
        PyErr_SetNone(PyExc_KeyboardInterrupt);
    } catch (const lskit::SceneError& e) {
        raiseTyped(gErrors->sceneError, e.what(), [&](py::object& o) {
            o.attr("file") = e.file();
            o.attr("pointer") = e.pointer();
            o.attr("line") = e.line();
            o.attr("column") = e.column();
            o.attr("detail") = e.detail();
            py::list issues;
            for (const lskit::SceneIssue& i : e.issues()) {
                py::dict d;
                d["pointer"] = i.pointer;
                d["line"] = i.line;
                d["column"] = i.column;
                d["detail"] = i.detail;
                issues.append(d);
            }
            o.attr("issues") = issues;
        });
    } catch (const lskit::InvalidShape& e) {
        raiseTyped(gErrors->invalidShape, e.what());
    } catch (const lskit::BadFileError& e) {
        raiseTyped(gErrors->badFileError, e.what(), [&](py::object& o) { o.attr("path") = e.path(); });
    } catch (const lskit::InputError& e) {
        raiseTyped(gErrors->inputError, e.what());
    } catch (const lskit::InputFileError& e) {
        raiseTyped(gErrors->inputFileError, e.what(), [&](py::object& o) { o.attr("path") = e.path(); });
    } catch (const lskit::IoError& e) {
        raiseTyped(gErrors->ioError, e.what(), [&](py::object& o) { o.attr("path") = e.path(); });
    } catch (const lskit::FontError& e) {
        raiseTyped(gErrors->fontError, e.what());
    } catch (const lskit::Error& e) {
        raiseTyped(gErrors->error, e.what());
    }
    // Anything else (std::bad_alloc, pybind11's own) falls through to pybind11's translators.
}

// ---- grids ----------------------------------------------------------------------------------
using Vec3dT = std::array<double, 3>;
using Coord3 = std::array<int, 3>;

/// A grid as Python sees it: any OpenVDB grid (level sets, derived float and vector grids), plus
/// the scene it was built from, when it was (derived grids then get a band wide enough).
struct PyGrid {
    openvdb::GridBase::Ptr grid;
    std::shared_ptr<const lskit::Scene> scene;

    openvdb::FloatGrid::Ptr levelSet(const char* what) const
    {
        auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(grid);
        if (!f || grid->getGridClass() != openvdb::GRID_LEVEL_SET)
            throw lskit::InputError(std::string(what) + ": grid \"" + grid->getName() + "\" is not a float level set ("
                                    + grid->valueType() + ", "
                                    + openvdb::GridBase::gridClassToString(grid->getGridClass()) + ")");
        return f;
    }
};

PyGrid makeGrid(openvdb::GridBase::Ptr g, std::shared_ptr<const lskit::Scene> scene = {})
{
    return PyGrid{std::move(g), std::move(scene)};
}

/// The voxels of `tree` in leaf order (then the active tiles, voxel by voxel): index coordinates and
/// values. Leaves are counted first and then filled in parallel, each at its own offset.
template <typename TreeT, typename Fill>
std::size_t forActiveVoxels(const TreeT& tree, Fill fill)
{
    std::vector<const typename TreeT::LeafNodeType*> leaves;
    leaves.reserve(tree.leafCount());
    for (auto it = tree.cbeginLeaf(); it; ++it) leaves.push_back(it.getLeaf());
    std::vector<std::size_t> offsets(leaves.size() + 1, 0);
    for (std::size_t i = 0; i < leaves.size(); ++i) offsets[i + 1] = offsets[i] + leaves[i]->onVoxelCount();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            std::size_t n = offsets[i];
            for (auto v = leaves[i]->cbeginValueOn(); v; ++v) fill(n++, v.getCoord(), *v);
        }
    });
    std::size_t n = offsets.back();
    for (auto it = tree.cbeginValueOn(); it; ++it) {
        if (it.isVoxelValue()) continue;
        openvdb::CoordBBox b;
        it.getBoundingBox(b);
        for (auto c = b.begin(); c; ++c) fill(n++, *c, *it);
    }
    return n;
}

template <typename TreeT>
std::size_t tileVoxelCount(const TreeT& tree)
{
    std::size_t n = 0;
    for (auto it = tree.cbeginValueOn(); it; ++it)
        if (!it.isVoxelValue()) n += std::size_t(it.getVoxelCount());
    return n;
}

py::tuple activeVoxels(const PyGrid& g)
{
    if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g.grid)) {
        const std::size_t n = std::size_t(f->tree().activeLeafVoxelCount()) + tileVoxelCount(f->tree());
        py::array_t<std::int32_t> ijk({py::ssize_t(n), py::ssize_t(3)});
        py::array_t<float> values{py::ssize_t(n)};
        std::int32_t* pi = ijk.mutable_data();
        float* pv = values.mutable_data();
        {
            py::gil_scoped_release release;
            forActiveVoxels(f->tree(), [&](std::size_t k, const openvdb::Coord& c, float v) {
                pi[3 * k] = c.x(), pi[3 * k + 1] = c.y(), pi[3 * k + 2] = c.z();
                pv[k] = v;
            });
        }
        return py::make_tuple(ijk, values);
    }
    if (auto v3 = openvdb::gridPtrCast<openvdb::Vec3fGrid>(g.grid)) {
        const std::size_t n = std::size_t(v3->tree().activeLeafVoxelCount()) + tileVoxelCount(v3->tree());
        py::array_t<std::int32_t> ijk({py::ssize_t(n), py::ssize_t(3)});
        py::array_t<float> values({py::ssize_t(n), py::ssize_t(3)});
        std::int32_t* pi = ijk.mutable_data();
        float* pv = values.mutable_data();
        {
            py::gil_scoped_release release;
            forActiveVoxels(v3->tree(), [&](std::size_t k, const openvdb::Coord& c, const openvdb::Vec3f& v) {
                pi[3 * k] = c.x(), pi[3 * k + 1] = c.y(), pi[3 * k + 2] = c.z();
                pv[3 * k] = v.x(), pv[3 * k + 1] = v.y(), pv[3 * k + 2] = v.z();
            });
        }
        return py::make_tuple(ijk, values);
    }
    throw lskit::InputError("active_voxels: grids of type " + g.grid->valueType() + " are not supported (float, vec3s)");
}

openvdb::CoordBBox bboxArg(const PyGrid& g, const std::optional<std::array<Coord3, 2>>& bbox)
{
    if (!bbox) return g.grid->evalActiveVoxelBoundingBox();
    const auto& [lo, hi] = *bbox;
    return openvdb::CoordBBox(openvdb::Coord(lo[0], lo[1], lo[2]), openvdb::Coord(hi[0], hi[1], hi[2]));
}

py::array toDense(const PyGrid& g, const std::optional<std::array<Coord3, 2>>& bboxIn)
{
    const openvdb::CoordBBox b = bboxArg(g, bboxIn);
    if (b.empty()) throw lskit::InputError("to_dense: the box is empty (grid \"" + g.grid->getName() + "\" has no active voxels, or min > max)");
    const openvdb::Coord d = b.dim();
    const double cells = double(d.x()) * d.y() * d.z();
    if (cells > 4e9) throw lskit::InputError("to_dense: the box has " + std::to_string(cells) + " voxels, more than 4e9");
    // Dense's default layout (LayoutZYX) stores z fastest: numpy's C order for shape (nx, ny, nz).
    if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g.grid)) {
        py::array_t<float> a({py::ssize_t(d.x()), py::ssize_t(d.y()), py::ssize_t(d.z())});
        float* p = a.mutable_data();
        py::gil_scoped_release release;
        openvdb::tools::Dense<float> dense(b, p);
        openvdb::tools::copyToDense(*f, dense);
        return std::move(a);
    }
    if (auto v3 = openvdb::gridPtrCast<openvdb::Vec3fGrid>(g.grid)) {
        py::array_t<float> a({py::ssize_t(d.x()), py::ssize_t(d.y()), py::ssize_t(d.z()), py::ssize_t(3)});
        auto* p = reinterpret_cast<openvdb::Vec3f*>(a.mutable_data());
        py::gil_scoped_release release;
        openvdb::tools::Dense<openvdb::Vec3f> dense(b, p);
        openvdb::tools::copyToDense(*v3, dense);
        return std::move(a);
    }
    throw lskit::InputError("to_dense: grids of type " + g.grid->valueType() + " are not supported (float, vec3s)");
}

py::array sample(const PyGrid& g, py::array_t<double, py::array::c_style | py::array::forcecast> points)
{
    if (points.ndim() != 2 || points.shape(1) != 3)
        throw lskit::InputError("sample: expected an (N, 3) array of world points");
    const std::size_t n = std::size_t(points.shape(0));
    const double* p = points.data();
    if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g.grid)) {
        py::array_t<float> out{py::ssize_t(n)};
        float* o = out.mutable_data();
        py::gil_scoped_release release;
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const tbb::blocked_range<std::size_t>& r) {
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> s(
                f->getConstAccessor(), f->transform());
            for (std::size_t i = r.begin(); i != r.end(); ++i)
                o[i] = s.wsSample(openvdb::Vec3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]));
        });
        return std::move(out);
    }
    if (auto v3 = openvdb::gridPtrCast<openvdb::Vec3fGrid>(g.grid)) {
        py::array_t<float> out({py::ssize_t(n), py::ssize_t(3)});
        float* o = out.mutable_data();
        py::gil_scoped_release release;
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const tbb::blocked_range<std::size_t>& r) {
            openvdb::tools::GridSampler<openvdb::Vec3fGrid::ConstAccessor, openvdb::tools::BoxSampler> s(
                v3->getConstAccessor(), v3->transform());
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const openvdb::Vec3f v = s.wsSample(openvdb::Vec3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]));
                o[3 * i] = v.x(), o[3 * i + 1] = v.y(), o[3 * i + 2] = v.z();
            }
        });
        return std::move(out);
    }
    throw lskit::InputError("sample: grids of type " + g.grid->valueType() + " are not supported (float, vec3s)");
}

std::vector<lskit::Operator> parseOperators(const std::vector<std::string>& names)
{
    std::vector<lskit::Operator> ops;
    for (const std::string& n : names) {
        if (n == "all") {
            const auto all = lskit::allOperators();
            ops.insert(ops.end(), all.begin(), all.end());
        } else {
            ops.push_back(lskit::parseOperator(n));
        }
    }
    return ops;
}

lskit::Scheme schemeOf(int order)
{
    if (order != 2 && order != 4) throw lskit::InputError("order: expected 2 or 4, got " + std::to_string(order));
    return order == 4 ? lskit::Scheme::Central4 : lskit::Scheme::Central2;
}

/// The level set followed by its derived grids `names`: as `lskit build --grids` computes them
/// when the grid was built from a scene (a band widened as needed), as `lskit analyze` otherwise.
openvdb::GridPtrVec withDerived(const PyGrid& g, const std::vector<std::string>& names, int order)
{
    const openvdb::FloatGrid::Ptr phi = g.levelSet("analyze");
    const std::vector<lskit::Operator> ops = parseOperators(names);
    openvdb::GridPtrVec grids{phi};
    if (ops.empty()) return grids;
    lskit::OperatorSettings os;
    os.scheme = schemeOf(order);
    os.interrupted = interruptRequested;
    SigintScope sigint;
    py::gil_scoped_release release;
    if (g.scene) {
        lskit::deriveSceneGrids(grids, phi, *g.scene, ops, os, phi->voxelSize()[0], interruptRequested);
    } else {
        lskit::addDerivedGrids(grids, lskit::computeOperators(*phi, ops, os), phi->getName());
    }
    return grids;
}

// ---- meshes ---------------------------------------------------------------------------------
struct PyMesh {
    lskit::Mesh mesh;
};

py::array_t<float> vec3Array(const std::vector<glm::vec3>& v)
{
    py::array_t<float> a({py::ssize_t(v.size()), py::ssize_t(3)});
    if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(glm::vec3));
    return a;
}

/// Faces: (F, 4) for a quad-only mesh (adaptivity 0), else (F, 3) triangles (quads split as
/// triangulate() does).
py::array_t<std::int32_t> faceArray(const lskit::Mesh& m)
{
    if (m.triangles.empty() && !m.quads.empty()) {
        py::array_t<std::int32_t> a({py::ssize_t(m.quads.size()), py::ssize_t(4)});
        std::memcpy(a.mutable_data(), m.quads.data(), m.quads.size() * sizeof(glm::uvec4));
        return a;
    }
    lskit::Mesh t;
    t.points = m.points;
    t.triangles = m.triangles;
    t.quads = m.quads;
    if (!t.quads.empty()) lskit::triangulate(t);
    py::array_t<std::int32_t> a({py::ssize_t(t.triangles.size()), py::ssize_t(3)});
    if (!t.triangles.empty()) std::memcpy(a.mutable_data(), t.triangles.data(), t.triangles.size() * sizeof(glm::uvec3));
    return a;
}

// ---- building -------------------------------------------------------------------------------
std::shared_ptr<const lskit::Scene> sceneFrom(const py::object& arg)
{
    const lskit::MeshReader reader = [](const std::string& p) { return lskit::readMesh(p); };
    py::object os = py::module_::import("os");
    if (py::isinstance<py::dict>(arg)) {
        const std::string text = py::module_::import("json").attr("dumps")(arg, py::arg("indent") = 2).cast<std::string>();
        return std::make_shared<const lskit::Scene>(lskit::parseScene(text, "<scene dict>", reader));
    }
    if (py::isinstance(arg, os.attr("PathLike"))) {
        return std::make_shared<const lskit::Scene>(lskit::loadScene(os.attr("fspath")(arg).cast<std::string>(), reader));
    }
    if (py::isinstance<py::str>(arg)) {
        const std::string s = arg.cast<std::string>();
        const std::size_t first = s.find_first_not_of(" \t\r\n");
        if (first != std::string::npos && s[first] == '{')
            return std::make_shared<const lskit::Scene>(lskit::parseScene(s, "<scene string>", reader));
        return std::make_shared<const lskit::Scene>(lskit::loadScene(s, reader));
    }
    if (py::hasattr(arg, "to_dict")) { // an lskit.Shape without .scene(): not enough (no voxel size)
        throw py::type_error("build: a Shape is not a scene; pass shape.scene(voxel_size=...)");
    }
    throw py::type_error("build: expected a scene dict, a JSON string or a path");
}

PyGrid build(const py::object& sceneArg, std::optional<double> voxelSize, std::optional<double> halfWidth)
{
    std::shared_ptr<const lskit::Scene> scene = sceneFrom(sceneArg);
    if (voxelSize && !(*voxelSize > 0)) throw lskit::InputError("voxel_size: must be > 0");
    if (halfWidth && !(*halfWidth >= 1)) throw lskit::InputError("half_width: must be >= 1");
    SigintScope sigint;
    openvdb::FloatGrid::Ptr grid;
    {
        py::gil_scoped_release release;
        grid = lskit::buildScene(*scene, nullptr, voxelSize.value_or(0), halfWidth.value_or(0), interruptRequested);
    }
    if (interruptRequested()) throw lskit::Interrupted();
    return makeGrid(grid, scene);
}

py::object metaValue(const openvdb::Metadata& m)
{
    const std::string t = m.typeName();
    if (t == "string") return py::str(static_cast<const openvdb::StringMetadata&>(m).value());
    if (t == "bool") return py::bool_(static_cast<const openvdb::BoolMetadata&>(m).value());
    if (t == "float") return py::float_(static_cast<const openvdb::FloatMetadata&>(m).value());
    if (t == "double") return py::float_(static_cast<const openvdb::DoubleMetadata&>(m).value());
    if (t == "int32") return py::int_(static_cast<const openvdb::Int32Metadata&>(m).value());
    if (t == "int64") return py::int_(static_cast<const openvdb::Int64Metadata&>(m).value());
    if (t == "vec3i") {
        const auto v = static_cast<const openvdb::Vec3IMetadata&>(m).value();
        return py::make_tuple(v.x(), v.y(), v.z());
    }
    if (t == "vec3d") {
        const auto v = static_cast<const openvdb::Vec3DMetadata&>(m).value();
        return py::make_tuple(v.x(), v.y(), v.z());
    }
    return py::str(m.str());
}

lskit::NanoVdbCodec nanoCodec(const std::string& w) { return lskit::parseNanoVdbCodec(w); }

} // namespace

PYBIND11_MODULE(_lskit, m)
{
    m.doc() = "lskit's compiled core: see the package lskit";
    openvdb::initialize();

    py::object exc = py::module_::import("builtins").attr("Exception");
    auto make = [&](const char* name, py::object base, const char* doc) {
        py::object t = py::reinterpret_steal<py::object>(
            PyErr_NewExceptionWithDoc((std::string("lskit.") + name).c_str(), doc, base.ptr(), nullptr));
        m.attr(name) = t;
        return t;
    };
    gErrors = new ErrorTypes;
    gErrors->error = make("Error", exc, "Base of every error lskit raises on purpose (lskit::Error).");
    gErrors->inputError = make("InputError", gErrors->error, "Input the user can fix: a bad parameter, file or option.");
    gErrors->invalidShape = make("InvalidShape", gErrors->inputError, "A geometric parameter out of range.");
    gErrors->sceneError = make("SceneError", gErrors->inputError,
                               "A problem in a scene: .file, .pointer (JSON pointer), .line, .column (1-based, 0 when "
                               "unknown), .detail, .issues (every error); str() is the CLI's message.");
    gErrors->ioError = make("IoError", gErrors->error, "A file that cannot be read or written; .path names it.");
    gErrors->inputFileError = make("InputFileError", gErrors->ioError, "An input file that cannot be opened or read.");
    gErrors->badFileError = make("BadFileError", gErrors->inputError,
                                 "A file whose content is not what the operation needs (not a VDB, no such grid).");
    gErrors->fontError = make("FontError", gErrors->error, "No font for the text of pictures.");
    py::register_exception_translator(translate);

    m.attr("__version__") = std::string(lskit::versionString()).substr(6);
    m.def("version", [] { return std::string(lskit::versionString()); }, "\"lskit <version>\"");

    py::class_<PyGrid>(m, "Grid", "One OpenVDB grid: a level set (FloatGrid, negative inside) or a derived grid.")
        .def_property_readonly("name", [](const PyGrid& g) { return g.grid->getName(); })
        .def_property_readonly("voxel_size", [](const PyGrid& g) { return g.grid->voxelSize()[0]; },
                               "Voxel edge, world units")
        .def_property_readonly("active_voxel_count", [](const PyGrid& g) { return g.grid->activeVoxelCount(); })
        .def_property_readonly("value_type", [](const PyGrid& g) { return g.grid->valueType(); })
        .def_property_readonly("grid_class",
                               [](const PyGrid& g) { return openvdb::GridBase::gridClassToString(g.grid->getGridClass()); })
        .def_property_readonly("background",
                               [](const PyGrid& g) -> py::object {
                                   if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g.grid))
                                       return py::float_(f->background());
                                   return py::none();
                               },
                               "The value outside the band (world units for a level set: half_width * voxel_size)")
        .def_property_readonly("bbox",
                               [](const PyGrid& g) {
                                   const openvdb::CoordBBox ib = g.grid->evalActiveVoxelBoundingBox();
                                   const openvdb::BBoxd wb = g.grid->transform().indexToWorld(ib);
                                   py::object bbox = py::module_::import("lskit").attr("BBox");
                                   auto c = [](const openvdb::Coord& v) { return py::make_tuple(v.x(), v.y(), v.z()); };
                                   auto w = [](const openvdb::Vec3d& v) { return py::make_tuple(v.x(), v.y(), v.z()); };
                                   return bbox(py::make_tuple(c(ib.min()), c(ib.max())),
                                               py::make_tuple(w(wb.min()), w(wb.max())));
                               },
                               "BBox(index=((i,j,k) min, max), world=((x,y,z) min, max)) of the active voxels "
                               "(inclusive; world = voxel centres), as `lskit build` prints it")
        .def_property_readonly("metadata",
                               [](const PyGrid& g) {
                                   py::dict d;
                                   for (auto it = g.grid->beginMeta(); it != g.grid->endMeta(); ++it)
                                       d[py::str(it->first)] = metaValue(*it->second);
                                   return d;
                               })
        .def("write",
             [](const PyGrid& g, const std::string& path, const std::string& codec, bool half, bool fog,
                const std::vector<std::string>& grids, int order) {
                 lskit::LevelSetFileOptions fo;
                 fo.vdb.codec = lskit::parseVdbCodec(codec);
                 fo.vdb.half = half;
                 fo.fog = fog;
                 openvdb::GridPtrVec all = withDerived(g, grids, order);
                 SigintScope sigint;
                 py::gil_scoped_release release;
                 lskit::WriteHooks hooks;
                 hooks.interrupted = interruptRequested;
                 lskit::writeLevelSetFile(path, all, fo, hooks);
             },
             py::arg("path"), py::arg("codec") = "blosc", py::arg("half") = false, py::arg("fog") = false,
             py::arg("grids") = std::vector<std::string>{}, py::arg("order") = 2,
             "Writes the level set (and derived `grids`, a fog volume \"density\") to a .vdb file, atomically: "
             "the bytes `lskit build` writes with the same options")
        .def("write_nanovdb",
             [](const PyGrid& g, const std::string& path, const std::string& codec, double tolerance) {
                 lskit::NanoVdbWriteOptions no;
                 no.codec = nanoCodec(codec);
                 if (tolerance > 0) no.tolerance = tolerance;
                 py::gil_scoped_release release;
                 lskit::writeNanoVdb(path, {g.grid}, no);
             },
             py::arg("path"), py::arg("codec") = "float", py::arg("tolerance") = 0.0,
             "Writes the grid as a NanoVDB file (.nvdb), atomically; codec float (bit-exact), fp16, fp8, fp4 or fpn "
             "(with tolerance, world units)")
        .def("active_voxels", &activeVoxels,
             "(ijk int32 (N, 3), values float32 (N,) or (N, 3)): every active voxel, in leaf order")
        .def("to_dense", &toDense, py::arg("bbox") = py::none(),
             "The values in an index box ((i0, j0, k0), (i1, j1, k1)), inclusive (default: the active voxels' box), "
             "as a float32 array of shape (ni, nj, nk) (a[i - i0, j - j0, k - k0]); background outside the band")
        .def("sample", &sample, py::arg("points"),
             "Trilinear values at an (N, 3) array of world points (the background away from the band)")
        .def("analyze",
             [](const PyGrid& g, const std::vector<std::string>& names, int order) {
                 openvdb::GridPtrVec all = withDerived(g, names, order);
                 py::dict d;
                 for (std::size_t i = 1; i < all.size(); ++i) d[py::str(all[i]->getName())] = makeGrid(all[i]);
                 return d;
             },
             py::arg("grids") = std::vector<std::string>{"mean_curvature"}, py::arg("order") = 2,
             "Derived grids by name (gradient, normal, laplacian, mean_curvature, gaussian_curvature, k1, k2, all) "
             "as {name: Grid}; as `lskit build --grids` computes them")
        .def("mesh",
             [](const PyGrid& g, double adaptivity, double isovalue, bool triangles) {
                 const openvdb::FloatGrid::Ptr phi = openvdb::gridPtrCast<openvdb::FloatGrid>(g.grid);
                 if (!phi) throw lskit::InputError("mesh: grid \"" + g.grid->getName() + "\" is not a float grid");
                 lskit::MeshSettings ms;
                 ms.adaptivity = adaptivity;
                 ms.isovalue = isovalue;
                 ms.triangles = triangles;
                 ms.interrupted = interruptRequested;
                 SigintScope sigint;
                 py::gil_scoped_release release;
                 return PyMesh{lskit::meshLevelSet(*phi, ms)};
             },
             py::arg("adaptivity") = 0.0, py::arg("isovalue") = 0.0, py::arg("triangles") = false,
             "The isosurface as a Mesh (outward wound, gradient normals), as `lskit mesh`")
        .def("render",
             [](const PyGrid& g, const std::string& path, const std::string& color, std::array<int, 2> size,
                const std::string& view) {
                 lskit::RenderSettings rs;
                 rs.width = size[0];
                 rs.height = size[1];
                 rs.view = lskit::parseView(view);
                 rs.interrupted = interruptRequested;
                 lskit::PreviewRequest req;
                 req.surface = g.grid->getName();
                 req.color = color;
                 SigintScope sigint;
                 py::gil_scoped_release release;
                 lskit::writePreview(path, {g.grid}, req, rs, g.grid->getName());
             },
             py::arg("path"), py::arg("color") = "normal", py::arg("size") = std::array<int, 2>{800, 600},
             py::arg("view") = "iso", "Ray-traces a PNG picture, as `lskit render` (written atomically)")
        .def("__repr__", [](const PyGrid& g) {
            return "<lskit.Grid \"" + g.grid->getName() + "\" " + g.grid->valueType() + " "
                   + openvdb::GridBase::gridClassToString(g.grid->getGridClass()) + ", "
                   + std::to_string(g.grid->activeVoxelCount()) + " active voxels>";
        });

    py::class_<PyMesh>(m, "Mesh", "A polygon mesh of a level set, world coordinates, outward wound")
        .def_property_readonly("vertices", [](const PyMesh& p) { return vec3Array(p.mesh.points); }, "(V, 3) float32")
        .def_property_readonly("normals", [](const PyMesh& p) { return vec3Array(p.mesh.normals); },
                               "(V, 3) float32 unit outward normals")
        .def_property_readonly("faces", [](const PyMesh& p) { return faceArray(p.mesh); },
                               "(F, 4) int32 quads when the mesh has quads only, else (F, 3) triangles")
        .def("write",
             [](const PyMesh& p, const std::string& path, bool ascii) {
                 lskit::MeshWriteOptions wo;
                 wo.ascii = ascii;
                 py::gil_scoped_release release;
                 lskit::writeMesh(path, p.mesh, wo);
             },
             py::arg("path"), py::arg("ascii") = false, "Writes .ply/.obj/.stl (format from the extension), atomically")
        .def("__repr__", [](const PyMesh& p) {
            return "<lskit.Mesh " + std::to_string(p.mesh.points.size()) + " vertices, "
                   + std::to_string(p.mesh.faceCount()) + " faces>";
        });

    m.def("build", &build, py::arg("scene"), py::arg("voxel_size") = py::none(), py::arg("half_width") = py::none(),
          "Builds a scene (a dict, a JSON string or a path to a .json file) into a level-set Grid; "
          "voxel_size/half_width override the scene's. Ctrl-C raises KeyboardInterrupt.");
    m.def("read",
          [](const std::string& path, const std::string& grid) {
              lskit::VdbContents c;
              {
                  py::gil_scoped_release release;
                  c = lskit::readVdb(path);
              }
              if (grid.empty()) return makeGrid(lskit::findLevelSet(c.grids, "", path));
              return makeGrid(lskit::findGrid(c, grid, path));
          },
          py::arg("path"), py::arg("grid") = "",
          "A grid of a .vdb file: the one named `grid`, or the first level set");
    m.def("read_all",
          [](const std::string& path) {
              lskit::VdbContents c;
              {
                  py::gil_scoped_release release;
                  c = lskit::readVdb(path);
              }
              py::dict d;
              for (const auto& g : c.grids) d[py::str(g->getName())] = makeGrid(g);
              return d;
          },
          py::arg("path"), "Every grid of a .vdb file as {name: Grid}");
    m.def("convert_nanovdb",
          [](const std::string& in, const std::string& out, const std::string& grid, const std::string& codec,
             double tolerance) {
              lskit::NanoVdbWriteOptions no;
              no.codec = nanoCodec(codec);
              if (tolerance > 0) no.tolerance = tolerance;
              py::gil_scoped_release release;
              const lskit::VdbContents c = lskit::readVdb(in);
              openvdb::GridCPtrVec grids;
              if (grid.empty()) grids.assign(c.grids.begin(), c.grids.end());
              else grids.push_back(lskit::findGrid(c, grid, in));
              lskit::writeNanoVdb(out, grids, no);
          },
          py::arg("input"), py::arg("output"), py::arg("grid") = "", py::arg("codec") = "float",
          py::arg("tolerance") = 0.0, "`lskit convert IN.vdb -o OUT.nvdb`: every grid (or `grid`) as NanoVDB");
    m.def("accuracy",
          [](int levels, double coarsest, const std::vector<std::string>& surfaces,
             const std::vector<std::string>& operators, bool levelSetOps, double levelSetOpVoxel, bool warps,
             double warpVoxel) {
              lskit::AccuracySettings s;
              s.levels = levels;
              s.coarsest = coarsest;
              s.levelSetOps = levelSetOps;
              s.levelSetOpVoxelSize = levelSetOpVoxel;
              s.warps = warps;
              s.warpVoxelSize = warpVoxel;
              if (!surfaces.empty()) {
                  s.surfaces.clear();
                  for (const std::string& w : surfaces) s.surfaces.push_back(lskit::parseTestSurface(w));
              }
              if (!operators.empty()) {
                  s.methods.clear();
                  for (const std::string& w : operators) {
                      bool found = false;
                      for (lskit::AccuracyMethod am : lskit::allAccuracyMethods())
                          if (w == lskit::accuracyMethodName(am) || (w == "fd" && !lskit::isGridMethod(am))) {
                              s.methods.push_back(am);
                              found = true;
                          }
                      if (!found) throw lskit::InputError("accuracy: unknown operator \"" + w + "\"");
                  }
              }
              s.interrupted = interruptRequested;
              std::string text;
              {
                  SigintScope sigint;
                  py::gil_scoped_release release;
                  text = lskit::formatAccuracyReport(lskit::runAccuracy(s), lskit::AccuracyReportFormat::Json);
              }
              return py::module_::import("json").attr("loads")(text);
          },
          py::arg("levels") = 5, py::arg("coarsest") = 0.125, py::arg("surfaces") = std::vector<std::string>{},
          py::arg("operators") = std::vector<std::string>{}, py::arg("level_set_ops") = true,
          py::arg("level_set_op_voxel") = 0.025, py::arg("warps") = true, py::arg("warp_voxel") = 0.025,
          "The stencil accuracy report (`lskit accuracy --json`) as a dict; level_set_ops=False and warps=False "
          "skip the sections `--no-level-set-ops` and `--no-warps` skip");
}

// SPDX-License-Identifier: Apache-2.0
// lskit/scene.h — scene files: parsing, validation and compilation to a Shape tree.
//
// The format (version 1) is documented in docs/scene-format.md and published as
// data/scene.schema.json. Every error is a SceneError naming the file and either the line:column
// of a JSON syntax error or the JSON pointer of the offending value, and saying what was expected.
#pragma once

#include "lskit/bounds.h"
#include "lskit/shape.h"

#include <functional>
#include <optional>
#include <string>

namespace lskit {

/// Deepest nesting of CSG nodes a scene may have (guards the recursive parser and builder).
inline constexpr int kMaxSceneDepth = 64;

struct Scene {
    /// Format version (always 1 for now).
    int version = 1;
    /// Voxel edge length, world units (> 0).
    double voxelSize = 0.01;
    /// Narrow-band half width, voxel units (≥ 1).
    double halfWidth = 3;
    /// Name of the level-set grid.
    std::string name = "surface";
    /// World-space box that clips the grid; required when the shape is unbounded.
    std::optional<Bounds> domain;
    /// The compiled shape (transforms pushed to the leaves).
    Shape shape;
    /// The file name used in messages, and the scene text as read (stored as provenance).
    std::string fileName;
    std::string text;
};

/// Reads the mesh file that a {"type": "mesh"} node names, given its path (a relative "file" is
/// resolved against the scene file's directory first). Returns the mesh in the file's own
/// coordinates (the node's transform is applied afterwards); throws lskit::Error, whose message the
/// parser wraps in a SceneError at the node's "file".
///
/// lskit::core has no file formats, so it reads no mesh files itself: the caller injects the
/// reader. Programs that link lskit::io pass lskit::readMesh (mesh_io.h), e.g.
/// `lskit::loadScene(path, [](const std::string& p) { return lskit::readMesh(p); })`; the CLI does.
/// Without a reader (the default) a scene with a mesh node is a SceneError at its "file"; scenes
/// without mesh nodes never call it.
using MeshReader = std::function<Mesh(const std::string& path)>;

/// Parses and validates scene JSON `text`; `fileName` is used in messages only (and to resolve
/// relative mesh paths). Throws SceneError.
Scene parseScene(const std::string& text, const std::string& fileName = "scene.json",
                 const MeshReader& readMesh = {});

/// Reads and parses a scene file. Throws IoError when it cannot be read, SceneError when invalid.
Scene loadScene(const std::string& path, const MeshReader& readMesh = {});

} // namespace lskit

// lskit/scene.h — scene files: parsing, validation and compilation to a Shape tree.
//
// The format (version 1) is documented in docs/scene-format.md and published as
// data/scene.schema.json. Every error is a SceneError naming the file and either the line:column
// of a JSON syntax error or the JSON pointer of the offending value, and saying what was expected.
#pragma once

#include "lskit/bounds.h"
#include "lskit/shape.h"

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

/// Parses and validates scene JSON `text`; `fileName` is used in messages only.
/// Throws SceneError.
Scene parseScene(const std::string& text, const std::string& fileName = "scene.json");

/// Reads and parses a scene file. Throws IoError when it cannot be read, SceneError when invalid.
Scene loadScene(const std::string& path);

} // namespace lskit

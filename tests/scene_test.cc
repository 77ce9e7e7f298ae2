// SPDX-License-Identifier: Apache-2.0
// Tests of the scene parser (lskit/scene.h): defaults, the compiled shape tree, transforms pushed
// down to the leaves, and every class of error with its location and wording.
#include "test_util.h"

#include "lskit/error.h"
#include "lskit/mesh_io.h"
#include "lskit/scene.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using lskit_test::contains;

/// A scene with the given `shape` node (JSON text) and optional extra top-level members
/// (JSON text without braces, e.g. "\"half_width\": 2,").
std::string sceneWith(const std::string& shape, const std::string& extra = "")
{
    return "{\n  \"lskit\": 1,\n  \"voxel_size\": 0.1,\n  " + extra + "\n  \"shape\": " + shape + "\n}\n";
}

/// parseScene(text) must throw a SceneError; returns it (or nothing after recording a failure).
std::optional<lskit::SceneError> sceneError(const std::string& text, const std::string& file = "scene.json")
{
    try {
        lskit::parseScene(text, file);
    } catch (const lskit::SceneError& e) {
        return e;
    }
    ADD_FAILURE() << "parseScene accepted a scene that should be rejected:\n" << text;
    return std::nullopt;
}

/// Checks a semantic (JSON pointer) error, the first of the file: the exact pointer, the line and
/// column where that value (or its key) starts, the message's first line is
/// "scene.json:<line>:<column>: <pointer>: <detail>" and the message contains every string of
/// `parts`.
void checkPointerError(const std::string& text, const std::string& pointer, const std::vector<std::string>& parts)
{
    const auto e = sceneError(text);
    if (!e) return;
    const std::string what = e->what();
    EXPECT_EQ(e->file(), "scene.json") << what;
    EXPECT_EQ(e->pointer(), pointer) << what;
    EXPECT_GE(e->line(), 1u) << what;
    EXPECT_GE(e->column(), 1u) << what;
    ASSERT_FALSE(e->issues().empty()) << what;
    EXPECT_TRUE(e->issues().front().semantic) << what;
    const std::string prefix = "scene.json:" + std::to_string(e->line()) + ":" + std::to_string(e->column()) + ": "
                               + (pointer.empty() ? std::string("/") : pointer) + ": ";
    EXPECT_EQ(what.rfind(prefix, 0), 0u) << "message does not start with \"" << prefix << "\": " << what;
    EXPECT_EQ(what.substr(0, what.find('\n')), prefix + e->detail());
    for (const auto& p : parts) EXPECT_TRUE(contains(what, p)) << "expected \"" << p << "\" in: " << what;
}

/// Checks a syntax error: reported at `line` (and `column` when non-zero), message
/// "scene.json:<line>:<column>: ..." containing every string of `parts`.
void checkSyntaxError(const std::string& text, std::size_t line, std::size_t column,
                      const std::vector<std::string>& parts)
{
    const auto e = sceneError(text);
    if (!e) return;
    const std::string what = e->what();
    EXPECT_EQ(e->file(), "scene.json") << what;
    EXPECT_EQ(e->pointer(), "") << what;
    EXPECT_EQ(e->line(), line) << what;
    if (column) {
        EXPECT_EQ(e->column(), column) << what;
    }
    EXPECT_GE(e->column(), 1u) << what;
    const std::string prefix =
        "scene.json:" + std::to_string(e->line()) + ":" + std::to_string(e->column()) + ": ";
    EXPECT_EQ(what.rfind(prefix, 0), 0u) << "message does not start with \"" << prefix << "\": " << what;
    EXPECT_EQ(what, prefix + e->detail());
    for (const auto& p : parts) EXPECT_TRUE(contains(what, p)) << "expected \"" << p << "\" in: " << what;
}

#define EXPECT_POINTER_ERROR(text, pointer, ...)                                                  \
    do {                                                                                          \
        SCOPED_TRACE(pointer);                                                                    \
        checkPointerError((text), (pointer), std::vector<std::string>{__VA_ARGS__});             \
    } while (0)

const lskit::Shape& childAt(const lskit::Shape& s, std::initializer_list<std::size_t> path)
{
    const lskit::Shape* cur = &s;
    for (std::size_t i : path) cur = &cur->children.at(i);
    return *cur;
}

constexpr double kTol = 1e-9;

// ------------------------------------------------------------------------------------------------
// Valid scenes.

TEST(SceneParse, MinimalSceneTakesDefaults)
{
    const std::string text = R"({"lskit": 1, "voxel_size": 0.05, "shape": {"type": "sphere", "radius": 1}})";
    const lskit::Scene s = lskit::parseScene(text, "minimal.json");
    EXPECT_EQ(s.version, 1);
    EXPECT_DOUBLE_EQ(s.voxelSize, 0.05);
    EXPECT_DOUBLE_EQ(s.halfWidth, 3.0);
    EXPECT_EQ(s.name, "surface");
    EXPECT_FALSE(s.domain.has_value());
    EXPECT_EQ(s.fileName, "minimal.json");
    EXPECT_EQ(s.text, text);
    ASSERT_TRUE(s.shape.isLeaf());
    EXPECT_EQ(s.shape.leafCount(), 1u);
    EXPECT_STREQ(s.shape.leaf().typeName(), "sphere");
    EXPECT_EQ(s.shape.pointer, "/shape");
    EXPECT_TRUE(s.shape.leaf().exact());
    EXPECT_FALSE(s.shape.needsRedistance());
    EXPECT_NEAR(s.shape.evaluate({0, 0, 0}), -1.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({0, 0, 1}), 0.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({3, 0, 0}), 2.0, kTol);
    const lskit::Bounds b = s.shape.bounds();
    EXPECT_NEAR(b.min.x, -1.0, kTol);
    EXPECT_NEAR(b.max.z, 1.0, kTol);
}

TEST(SceneParse, TopLevelKeysAreRead)
{
    const std::string text = R"({
      "lskit": 1, "voxel_size": 0.25, "half_width": 4.5, "name": "my grid",
      "domain": {"min": [-1, -2, -3], "max": [4, 5, 6.5]},
      "shape": {"type": "halfspace", "normal": [0, 0, 2], "offset": 1}
    })";
    const lskit::Scene s = lskit::parseScene(text);
    EXPECT_DOUBLE_EQ(s.voxelSize, 0.25);
    EXPECT_DOUBLE_EQ(s.halfWidth, 4.5);
    EXPECT_EQ(s.name, "my grid");
    ASSERT_TRUE(s.domain.has_value());
    EXPECT_EQ(s.domain->min, glm::dvec3(-1, -2, -3));
    EXPECT_EQ(s.domain->max, glm::dvec3(4, 5, 6.5));
    // Normal normalised first, offset in world units (docs/scene-format.md; issue 12 — this test
    // used to expect the offset divided by |normal|, z = -0.5): the plane z = -1, inside below.
    EXPECT_NEAR(s.shape.evaluate({0, 0, -1}), 0.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({7, 3, 1.5}), 2.5, kTol);
}

TEST(SceneParse, ShapeTreeStructure)
{
    const std::string text = sceneWith(R"({
      "type": "union",
      "children": [
        {"type": "sphere", "radius": 1},
        {"type": "difference", "blend": 0.1, "children": [
          {"type": "box", "size": [1, 2, 3]},
          {"type": "sphere", "radius": 0.5},
          {"type": "cylinder", "radius": 0.2, "height": 4}
        ]},
        {"type": "intersection", "children": [
          {"type": "torus", "major_radius": 1, "minor_radius": 0.25},
          {"type": "capsule", "a": [0, 0, 0], "b": [0, 0, 1], "radius": 0.1}
        ]}
      ]
    })");
    const lskit::Scene s = lskit::parseScene(text);
    const lskit::Shape& root = s.shape;
    ASSERT_FALSE(root.isLeaf());
    EXPECT_EQ(root.op(), lskit::CsgOp::Union);
    EXPECT_EQ(root.blend, 0.0);
    ASSERT_EQ(root.children.size(), 3u);
    EXPECT_EQ(root.leafCount(), 6u);

    const lskit::Shape& diff = root.children[1];
    ASSERT_FALSE(diff.isLeaf());
    EXPECT_EQ(diff.op(), lskit::CsgOp::Difference);
    EXPECT_DOUBLE_EQ(diff.blend, 0.1);
    ASSERT_EQ(diff.children.size(), 3u);
    EXPECT_EQ(diff.pointer, "/shape/children/1");
    EXPECT_STREQ(diff.children[0].leaf().typeName(), "box");
    EXPECT_STREQ(diff.children[2].leaf().typeName(), "cylinder");
    EXPECT_EQ(diff.children[2].pointer, "/shape/children/1/children/2");

    const lskit::Shape& inter = root.children[2];
    EXPECT_EQ(inter.op(), lskit::CsgOp::Intersection);
    EXPECT_EQ(inter.blend, 0.0);
    EXPECT_STREQ(childAt(root, {2, 0}).leaf().typeName(), "torus");
    EXPECT_STREQ(childAt(root, {2, 1}).leaf().typeName(), "capsule");
    EXPECT_TRUE(root.needsRedistance()); // because of the blend
}

TEST(SceneParse, TranslatePushedToLeaf)
{
    const lskit::Scene s = lskit::parseScene(
        sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"translate": [1, 0, 0]}})"));
    EXPECT_NEAR(s.shape.evaluate({1, 0, 0}), -1.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({0, 0, 0}), 0.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({3, 0, 0}), 1.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({1, 0, -3}), 2.0, kTol);
    EXPECT_TRUE(s.shape.leaf().exact());
}

TEST(SceneParse, UniformScaleDoublesDistances)
{
    const lskit::Scene s =
        lskit::parseScene(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": 2}})"));
    EXPECT_NEAR(s.shape.evaluate({0, 0, 0}), -2.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({2, 0, 0}), 0.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({0, 5, 0}), 3.0, kTol);
    EXPECT_TRUE(s.shape.leaf().exact());
    EXPECT_NEAR(s.shape.bounds().max.x, 2.0, kTol);
    // The same with a vector of equal scales.
    const lskit::Scene v =
        lskit::parseScene(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": [2, 2, 2]}})"));
    EXPECT_NEAR(v.shape.evaluate({0, 5, 0}), 3.0, kTol);
    EXPECT_TRUE(v.shape.leaf().exact());
}

TEST(SceneParse, TrsOrderIsScaleThenRotateThenTranslate)
{
    // Local centre (1,0,0) → scale 2 → (2,0,0) → rotate 90° about z → (0,2,0) → translate → (0,2,5).
    const lskit::Scene s = lskit::parseScene(sceneWith(R"({"type": "sphere", "radius": 0.5, "center": [1, 0, 0],
        "transform": {"translate": [0, 0, 5], "rotate": [0, 0, 90], "scale": 2}})"));
    EXPECT_NEAR(s.shape.evaluate({0, 2, 5}), -1.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({0, 4, 5}), 1.0, kTol);
}

/// World position of the tip b of a capsule from the origin to (0,0,1) (radius 0.1) placed by
/// `transform`: the point where the field is -0.1, found among the six axis points.
double capsuleAt(const std::string& transform, const glm::dvec3& p)
{
    const lskit::Scene s = lskit::parseScene(sceneWith(
        R"({"type": "capsule", "a": [0, 0, 0], "b": [0, 0, 1], "radius": 0.1, "transform": )" + transform + "}"));
    return s.shape.evaluate(p);
}

TEST(SceneParse, RotationsAreDegreesAboutXThenYThenZ)
{
    // rotate [90, 0, 0]: local +z → −y.
    EXPECT_NEAR(capsuleAt(R"({"rotate": [90, 0, 0]})", {0, -1, 0}), -0.1, 1e-9);
    EXPECT_NEAR(capsuleAt(R"({"rotate": [90, 0, 0]})", {0, 1, 0}), 0.9, 1e-9);
    // rotate [0, 90, 0]: local +z → +x.
    EXPECT_NEAR(capsuleAt(R"({"rotate": [0, 90, 0]})", {1, 0, 0}), -0.1, 1e-9);
    // rotate [0, 0, 90] leaves z alone.
    EXPECT_NEAR(capsuleAt(R"({"rotate": [0, 0, 90]})", {0, 0, 1}), -0.1, 1e-9);
    // rotate [90, 0, 90]: x first (+z → −y), then z (−y → +x). The other order would give −y.
    EXPECT_NEAR(capsuleAt(R"({"rotate": [90, 0, 90]})", {1, 0, 0}), -0.1, 1e-9);
    EXPECT_GT(capsuleAt(R"({"rotate": [90, 0, 90]})", {0, -1, 0}), 0.5);
    // rotate [90, 90, 0]: x first (+z → −y), then y (−y stays −y). The other order gives +x.
    EXPECT_NEAR(capsuleAt(R"({"rotate": [90, 90, 0]})", {0, -1, 0}), -0.1, 1e-9);
    EXPECT_GT(capsuleAt(R"({"rotate": [90, 90, 0]})", {1, 0, 0}), 0.5);
    // 45 degrees about y: the tip at (sin 45°, 0, cos 45°).
    const double h = std::sqrt(0.5);
    EXPECT_NEAR(capsuleAt(R"({"rotate": [0, 45, 0]})", {h, 0, h}), -0.1, 1e-9);
}

TEST(SceneParse, MatrixFormIsRowMajorWithTranslationInLastColumn)
{
    // The example of docs/scene-format.md: 90° about y (local z → +x), then 2 along x.
    const std::string m = R"({"matrix": [[0, 0, 1, 2], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1]]})";
    EXPECT_NEAR(capsuleAt(m, {2, 0, 0}), -0.1, 1e-9); // a
    EXPECT_NEAR(capsuleAt(m, {3, 0, 0}), -0.1, 1e-9); // b
    EXPECT_NEAR(capsuleAt(m, {2.5, 0, 0.3}), 0.2, 1e-9);
}

TEST(SceneParse, ParentTransformAppliesAfterChild)
{
    // Child translate (1,0,0), then parent scale 2 → centre (2,0,0), radius 2; then the parent's
    // translate (0,0,1) → centre (2,0,1).
    const lskit::Scene s = lskit::parseScene(sceneWith(R"({
      "type": "union", "transform": {"scale": 2, "translate": [0, 0, 1]},
      "children": [
        {"type": "sphere", "radius": 1, "transform": {"translate": [1, 0, 0]}},
        {"type": "sphere", "radius": 0.5, "center": [-10, 0, 0]}
      ]
    })"));
    const lskit::Shape& sphere = s.shape.children.at(0);
    EXPECT_NEAR(sphere.evaluate({2, 0, 1}), -2.0, kTol);
    EXPECT_NEAR(sphere.evaluate({5, 0, 1}), 1.0, kTol);
    const lskit::Shape& other = s.shape.children.at(1);
    EXPECT_NEAR(other.evaluate({-20, 0, 1}), -1.0, kTol);
}

TEST(SceneParse, BlendScalesWithTheNodeTransform)
{
    const lskit::Scene s = lskit::parseScene(sceneWith(R"({
      "type": "union", "blend": 0.1, "transform": {"scale": 2},
      "children": [{"type": "sphere", "radius": 1}, {"type": "sphere", "radius": 1, "center": [1, 0, 0]}]
    })"));
    EXPECT_NEAR(s.shape.blend, 0.2, kTol);
}

TEST(SceneParse, NonUniformScaleGivesAConservativeBound)
{
    const lskit::Scene s =
        lskit::parseScene(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": [2, 1, 1]}})"));
    ASSERT_TRUE(s.shape.isLeaf());
    EXPECT_FALSE(s.shape.leaf().exact());
    EXPECT_TRUE(s.shape.needsRedistance());
    // Same zero set as the ellipsoid x²/4 + y² + z² = 1.
    EXPECT_NEAR(s.shape.evaluate({2, 0, 0}), 0.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({0, 1, 0}), 0.0, kTol);
    EXPECT_LT(s.shape.evaluate({1.5, 0, 0}), 0.0);
    // Never larger in magnitude than the true distance (1 at (3,0,0)).
    const double d = s.shape.evaluate({3, 0, 0});
    EXPECT_GT(d, 0.0);
    EXPECT_LE(d, 1.0 + kTol);
    EXPECT_NEAR(s.shape.bounds().max.x, 2.0, kTol);
}

TEST(SceneParse, HalfspaceTransformIsFoldedInExactly)
{
    // Plane z = 0 turned onto x = 0 (z → +x) and moved to x = 1, then scaled non-uniformly: a
    // half-space stays a half-space with an exact distance.
    const lskit::Scene s = lskit::parseScene(sceneWith(
        R"({"type": "halfspace", "normal": [0, 0, 1], "transform": {"rotate": [0, 90, 0], "translate": [1, 0, 0]}})",
        R"("domain": {"min": [-2, -2, -2], "max": [2, 2, 2]},)"));
    ASSERT_TRUE(s.shape.isLeaf());
    EXPECT_TRUE(s.shape.leaf().exact());
    EXPECT_NEAR(s.shape.evaluate({1, 5, 5}), 0.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({3, 0, 0}), 2.0, kTol);
    EXPECT_NEAR(s.shape.evaluate({-1, 0, 7}), -2.0, kTol);

    const lskit::Scene t = lskit::parseScene(sceneWith(
        R"({"type": "halfspace", "normal": [1, 1, 0], "transform": {"scale": [2, 1, 1]}})",
        R"("domain": {"min": [-2, -2, -2], "max": [2, 2, 2]},)"));
    // Local x + y < 0 → world x/2 + y < 0: normal (1, 2, 0)/√5.
    const double r5 = std::sqrt(5.0);
    EXPECT_NEAR(t.shape.evaluate({1, 2, 0}), 5.0 / r5, 1e-9);
    EXPECT_NEAR(t.shape.evaluate({2, -1, 3}), 0.0, 1e-9);
}

TEST(SceneParse, QuadricPresetFollowsItsTransform)
{
    const lskit::Scene s = lskit::parseScene(
        sceneWith(R"({"type": "ellipsoid", "radii": [1, 1, 1], "transform": {"translate": [1, 0, 0]}})"));
    ASSERT_TRUE(s.shape.isLeaf());
    EXPECT_STREQ(s.shape.leaf().typeName(), "quadric");
    EXPECT_NEAR(s.shape.evaluate({1, 0, 0}), -1.0, 1e-6);
    EXPECT_NEAR(s.shape.evaluate({4, 0, 0}), 2.0, 1e-6);
    EXPECT_TRUE(s.shape.bounds().isFinite());
}

TEST(SceneParse, KeysMayBeWrittenWithTheirDefaults)
{
    const lskit::Scene s = lskit::parseScene(sceneWith(
        R"({"type": "box", "size": [1, 1, 1], "center": [0, 0, 0], "rounding": 0,
            "transform": {"translate": [0, 0, 0], "rotate": [0, 0, 0], "scale": 1}})",
        R"("half_width": 3, "name": "surface",)"));
    EXPECT_NEAR(s.shape.evaluate({1, 0, 0}), 0.5, kTol);
}

TEST(SceneParse, DepthAtTheLimitIsAccepted)
{
    // kMaxSceneDepth nested unions: the deepest node is at depth kMaxSceneDepth.
    std::string shape = R"({"type": "sphere", "radius": 1})";
    for (int i = 0; i < lskit::kMaxSceneDepth; ++i)
        shape = R"({"type": "union", "children": [{"type": "sphere", "radius": 0.5}, )" + shape + "]}";
    const lskit::Scene s = lskit::parseScene(sceneWith(shape));
    EXPECT_EQ(s.shape.leafCount(), std::size_t(lskit::kMaxSceneDepth) + 1);
}

// ------------------------------------------------------------------------------------------------
// Syntax errors.

TEST(SceneErrors, EmptyFile)
{
    checkSyntaxError("", 1, 1, {"empty"});
    checkSyntaxError("  \n\t\n", 1, 1, {"empty"});
}

TEST(SceneErrors, SyntaxErrorReportsLineAndColumn)
{
    // A missing comma on line 3: the unexpected token "shape" starts at column 21.
    const std::string text = "{\n  \"lskit\": 1,\n  \"voxel_size\": 0.1 \"shape\": {}\n}\n";
    const auto e = sceneError(text);
    ASSERT_TRUE(e);
    EXPECT_EQ(e->line(), 3u) << e->what();
    // The column must point into the offending token (the string "shape", columns 21–27).
    EXPECT_GE(e->column(), 21u) << e->what();
    EXPECT_LE(e->column(), 27u) << e->what();
    EXPECT_EQ(e->pointer(), "");
    EXPECT_TRUE(contains(e->what(), "scene.json:3:")) << e->what();
    EXPECT_TRUE(contains(e->detail(), "syntax error")) << e->what();
    // nlohmann's "[json.exception.parse_error.101] parse error at line 3, column 22" prefix is
    // replaced by our own location.
    EXPECT_FALSE(contains(e->detail(), "json.exception")) << e->what();
}

TEST(SceneErrors, SyntaxErrorOnFirstLine)
{
    const auto e = sceneError("{\"lskit\": 1,, \"voxel_size\": 1}");
    ASSERT_TRUE(e);
    EXPECT_EQ(e->line(), 1u) << e->what();
    EXPECT_EQ(e->column(), 13u) << e->what(); // the second comma
}

TEST(SceneErrors, UnterminatedDocument)
{
    const std::string text = "{\n  \"lskit\": 1,\n  \"voxel_size\": 0.1,\n";
    const auto e = sceneError(text);
    ASSERT_TRUE(e);
    EXPECT_GE(e->line(), 3u) << e->what();
    EXPECT_TRUE(contains(e->what(), "end of input")) << e->what();
}

TEST(SceneErrors, TrailingGarbage)
{
    const std::string text = sceneWith(R"({"type": "sphere", "radius": 1})") + "x\n";
    const auto e = sceneError(text);
    ASSERT_TRUE(e);
    // The garbage is on the line after the closing brace.
    const std::size_t lines = std::count(text.begin(), text.end(), '\n');
    EXPECT_EQ(e->line(), lines) << e->what();
    EXPECT_EQ(e->column(), 1u) << e->what();
    EXPECT_TRUE(contains(e->what(), "end of input")) << e->what();

    const auto twice = sceneError(R"({"lskit": 1}{"lskit": 1})");
    ASSERT_TRUE(twice);
    EXPECT_EQ(twice->line(), 1u);
    EXPECT_EQ(twice->column(), 13u) << twice->what();
}

TEST(SceneErrors, NotAnObject)
{
    EXPECT_POINTER_ERROR("[1, 2, 3]", "", "a scene must be a JSON object, got an array", "scene.json:1:1: /: ");
    EXPECT_POINTER_ERROR("42", "", "a scene must be a JSON object, got a number");
    EXPECT_POINTER_ERROR("\"scene\"", "", "got a string");
    EXPECT_POINTER_ERROR("null", "", "got null");
}

TEST(SceneErrors, InvalidJsonConstants)
{
    // NaN and Infinity are not JSON.
    const auto nan = sceneError(sceneWith(R"({"type": "sphere", "radius": NaN})"));
    ASSERT_TRUE(nan);
    EXPECT_EQ(nan->line(), 5u) << nan->what();
    const auto inf = sceneError(sceneWith(R"({"type": "sphere", "radius": Infinity})"));
    ASSERT_TRUE(inf);
    EXPECT_EQ(inf->line(), 5u) << inf->what();
}

TEST(SceneErrors, OverflowingNumberIsRejected)
{
    for (const std::string v : {"1e999", "-1e999"}) {
        SCOPED_TRACE(v);
        const auto e = sceneError(sceneWith(R"({"type": "sphere", "radius": )" + v + "}"));
        ASSERT_TRUE(e);
        const std::string what = e->what();
        if (e->line() > 0) {
            // Rejected as a syntax error: on the line of the number, naming it.
            EXPECT_EQ(e->line(), 5u) << what;
            EXPECT_TRUE(contains(what, v)) << what;
        } else {
            EXPECT_EQ(e->pointer(), "/shape/radius") << what;
            EXPECT_TRUE(contains(what, "finite")) << what;
        }
    }
    const auto top = sceneError(R"({"lskit": 1, "voxel_size": 1e400, "shape": {"type": "sphere", "radius": 1}})");
    ASSERT_TRUE(top);
    EXPECT_TRUE(top->line() == 1 || top->pointer() == "/voxel_size") << top->what();
}

TEST(SceneErrors, SyntaxMessagesHaveNoJsonLibraryPrefix)
{
    // Every syntax message is "file:line:column: detail" without nlohmann's
    // "[json.exception.xxx.nnn]" tag, including the number-overflow error (out_of_range.406).
    for (const std::string& text : {std::string("{\n,"), sceneWith(R"({"type": "sphere", "radius": 1e999})"),
                                    sceneWith(R"({"type": "sphere", "radius": 1})") + "]"}) {
        const auto e = sceneError(text);
        ASSERT_TRUE(e);
        EXPECT_GT(e->line(), 0u) << e->what();
        EXPECT_FALSE(contains(e->detail(), "json.exception")) << "nlohmann's internal prefix leaks: " << e->what();
        EXPECT_FALSE(contains(e->detail(), "parse error at line")) << e->what();
    }
}

// ------------------------------------------------------------------------------------------------
// Top level.

TEST(SceneErrors, FormatVersion)
{
    const std::string rest = R"("voxel_size": 0.1, "shape": {"type": "sphere", "radius": 1}})";
    EXPECT_POINTER_ERROR(R"({"lskit": 2, )" + rest, "/lskit", "unsupported format version 2",
                         "this lskit reads version 1");
    EXPECT_POINTER_ERROR(R"({"lskit": "1", )" + rest, "/lskit", "unsupported format version \"1\"");
    EXPECT_POINTER_ERROR(R"({"lskit": 0, )" + rest, "/lskit", "unsupported format version 0");
    EXPECT_POINTER_ERROR(R"({"lskit": null, )" + rest, "/lskit", "unsupported format version null");
    EXPECT_POINTER_ERROR(R"({)" + rest, "", "missing required key \"lskit\"");
}

TEST(SceneErrors, VoxelSize)
{
    const std::string shape = R"("shape": {"type": "sphere", "radius": 1}})";
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": 0, )" + shape, "/voxel_size", "must be > 0, got 0");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": -0.5, )" + shape, "/voxel_size", "must be > 0, got -0.5");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": "0.1", )" + shape, "/voxel_size",
                         "must be a number, got a string");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": [0.1], )" + shape, "/voxel_size",
                         "must be a number, got an array");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": true, )" + shape, "/voxel_size", "got a boolean");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, )" + shape, "", "missing required key \"voxel_size\"");
}

TEST(SceneErrors, HalfWidth)
{
    const std::string sphere = R"({"type": "sphere", "radius": 1})";
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("half_width": 0.5,)"), "/half_width", "must be >= 1", "got 0.5");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("half_width": -3,)"), "/half_width", "must be >= 1", "got -3");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("half_width": "3",)"), "/half_width", "must be a number");
    EXPECT_NO_THROW(lskit::parseScene(sceneWith(sphere, R"("half_width": 1,)")));
}

TEST(SceneErrors, Name)
{
    const std::string sphere = R"({"type": "sphere", "radius": 1})";
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("name": 3,)"), "/name", "must be a non-empty string, got a number");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("name": "",)"), "/name", "must not be empty");
}

TEST(SceneErrors, UnknownTopLevelKey)
{
    const std::string sphere = R"({"type": "sphere", "radius": 1})";
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("voxelsize": 0.1,)"), "/voxelsize", "unknown key \"voxelsize\"",
                         "(did you mean \"voxel_size\"?)", "allowed here:", "\"half_width\"", "\"domain\"");
    // A key far from every allowed one gets no suggestion.
    const auto e = sceneError(sceneWith(sphere, R"("colour": "red",)"));
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer(), "/colour");
    EXPECT_TRUE(contains(e->what(), "unknown key \"colour\"")) << e->what();
    EXPECT_FALSE(contains(e->what(), "did you mean")) << e->what();
    // Keys with '/' and '~' are escaped in the pointer (RFC 6901).
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("a/b~c": 1,)"), "/a~1b~0c", "unknown key \"a/b~c\"");
}

TEST(SceneErrors, MissingShape)
{
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": 0.1})", "", "missing required key \"shape\"");
}

// ------------------------------------------------------------------------------------------------
// Nodes.

TEST(SceneErrors, UnknownNodeKeyWithSuggestion)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radios": 1.0})"), "/shape/radios",
                         "unknown key \"radios\"", "(did you mean \"radius\"?)", "\"center\"", "\"transform\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "torus", "major_radius": 1, "minor_radius": 0.2, "minorradius": 1})"),
                         "/shape/minorradius", "did you mean \"minor_radius\"");
    EXPECT_POINTER_ERROR(
        sceneWith(R"({"type": "union", "children": [{"type": "sphere", "radius": 1}, {"type": "sphere", "radius": 1}], "blnd": 1})"),
        "/shape/blnd", "did you mean \"blend\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"rotat": [0, 0, 0]}})"),
                         "/shape/transform/rotat", "unknown key \"rotat\"", "did you mean \"rotate\"");
}

TEST(SceneErrors, UnknownTypeWithSuggestion)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "spher", "radius": 1})"), "/shape/type",
                         "unknown shape type \"spher\"", "(did you mean \"sphere\"?)", "known types:", "\"torus\"",
                         "\"hyperboloid\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "unoin", "children": []})"), "/shape/type",
                         "did you mean \"union\"");
    const auto e = sceneError(sceneWith(R"({"type": "teapot"})"));
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer(), "/shape/type");
    EXPECT_FALSE(contains(e->what(), "did you mean")) << e->what();
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": 7})"), "/shape/type", "must be a string, got a number");
    EXPECT_POINTER_ERROR(sceneWith(R"({"radius": 1})"), "/shape", "missing required key \"type\"");
    EXPECT_POINTER_ERROR(sceneWith(R"([{"type": "sphere", "radius": 1}])"), "/shape",
                         "a shape node must be an object, got an array");
}

TEST(SceneErrors, MissingRequiredKey)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere"})"), "/shape", "missing required key \"radius\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "box"})"), "/shape", "missing required key \"size\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "torus", "major_radius": 1})"), "/shape",
                         "missing required key \"minor_radius\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "capsule", "a": [0, 0, 0], "radius": 1})"), "/shape",
                         "missing required key \"b\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union"})"), "/shape", "missing required key \"children\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "ellipsoid"})"), "/shape", "missing required key \"radii\"");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": 0.1, "domain": {"min": [0, 0, 0]},
                             "shape": {"type": "sphere", "radius": 1}})",
                         "/domain", "missing required key \"max\"");
}

TEST(SceneErrors, WrongValueTypes)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": "1"})"), "/shape/radius",
                         "must be a number, got a string");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": null})"), "/shape/radius",
                         "must be a number, got null");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "center": [1, 2]})"), "/shape/center",
                         "must be an array of 3 numbers, got an array of 2");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "center": [1, 2, 3, 4]})"),
                         "/shape/center", "got an array of 4");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "center": {"x": 1}})"), "/shape/center",
                         "must be an array of 3 numbers, got an object");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "center": [1, "2", 3]})"),
                         "/shape/center/1", "must be a number, got a string");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "box", "size": [1, 1]})"), "/shape/size",
                         "must be an array of 3 numbers > 0, got an array of 2");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "box", "size": [1, 0, 1]})"), "/shape/size/1", "must be > 0, got 0");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "box", "size": 1})"), "/shape/size", "got a number");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "halfspace", "normal": [0, 1]})", R"("domain": {"min": [0,0,0], "max": [1,1,1]},)"),
                         "/shape/normal", "must be an array of 3 numbers, got an array of 2");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "halfspace", "normal": [0, 0, 0]})", R"("domain": {"min": [0,0,0], "max": [1,1,1]},)"),
                         "/shape/normal", "must be non-zero");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "capsule", "a": [0, 0, 0], "b": [0, 0, true], "radius": 1})"),
                         "/shape/b/2", "must be a number, got a boolean");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "elliptic_cylinder", "radii": [1, 1, 1]})"), "/shape/radii",
                         "must be an array of 2 numbers > 0, got an array of 3");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "ellipsoid", "radii": [1, -1, 1]})"), "/shape/radii/1",
                         "must be > 0, got -1");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "hyperboloid", "radii": [1, 1, 1], "sheets": 3})",
                                   R"("domain": {"min": [0,0,0], "max": [1,1,1]},)"),
                         "/shape/sheets", "must be 1 or 2, got 3");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": [1, 0, 0]})"),
                         "/shape/transform", "must be an object, got an array");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"translate": [1, 0]}})"),
                         "/shape/transform/translate", "must be an array of 3 numbers, got an array of 2");
}

TEST(SceneErrors, OutOfRangeParameters)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 0})"), "/shape/radius", "must be > 0, got 0");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "cylinder", "radius": 1, "height": -2})"), "/shape/height",
                         "must be > 0, got -2");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "box", "size": [1, 1, 1], "rounding": -0.1})"), "/shape/rounding",
                         "must be >= 0, got -0.1");
}

TEST(SceneErrors, TorusMinorNotBelowMajor)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "torus", "major_radius": 1, "minor_radius": 1})"), "/shape",
                         "torus: ", "minor_radius (1) must be smaller than major_radius (1)");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "torus", "major_radius": 0.5, "minor_radius": 2})"), "/shape",
                         "minor_radius (2) must be smaller than major_radius (0.5)");
}

TEST(SceneErrors, BoxRoundingTooLarge)
{
    // The pointer names the rounding itself (issue 12), not the box.
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "box", "size": [1, 2, 3], "rounding": 0.6})"), "/shape/rounding",
                         "must be between 0 and half the smallest size (0.5), got 0.6");
    EXPECT_NO_THROW(lskit::parseScene(sceneWith(R"({"type": "box", "size": [1, 2, 3], "rounding": 0.5})")));
}

TEST(SceneErrors, CsgChildren)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "children": []})"), "/shape/children",
                         "union needs at least 2 children, got 0");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "intersection", "children": [{"type": "sphere", "radius": 1}]})"),
                         "/shape/children", "intersection needs at least 2 children, got 1");
    EXPECT_POINTER_ERROR(
        sceneWith(R"({"type": "difference", "children": {"type": "sphere", "radius": 1}})"), "/shape/children",
        "must be an array of shape nodes, got an object");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "children": [{"type": "sphere", "radius": 1}, 3]})"),
                         "/shape/children/1", "a shape node must be an object, got a number");
    // An error deep inside is reported at its own pointer.
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "children": [
                             {"type": "sphere", "radius": 1},
                             {"type": "difference", "children": [{"type": "sphere", "radius": 1},
                                                                {"type": "box", "size": [1, 1, -1]}]}]})"),
                         "/shape/children/1/children/1/size/2", "must be > 0, got -1");
}

TEST(SceneErrors, NegativeBlend)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "blend": -0.5,
                             "children": [{"type": "sphere", "radius": 1}, {"type": "sphere", "radius": 1}]})"),
                         "/shape/blend", "must be >= 0, got -0.5");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "blend": "smooth",
                             "children": [{"type": "sphere", "radius": 1}, {"type": "sphere", "radius": 1}]})"),
                         "/shape/blend", "must be a number, got a string");
}

TEST(SceneErrors, UnboundedShapeNeedsDomain)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "halfspace", "normal": [0, 0, 1]})"), "/shape", "unbounded",
                         "halfspace", "\"domain\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "children": [
                             {"type": "sphere", "radius": 1},
                             {"type": "intersection", "children": [
                               {"type": "halfspace", "normal": [0, 0, 1]},
                               {"type": "halfspace", "normal": [0, 1, 0]}]}]})"),
                         "/shape/children/1/children/0", "the shape is unbounded (halfspace)", "\"domain\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "elliptic_paraboloid", "radii": [1, 1]})"), "/shape", "unbounded",
                         "\"domain\"");
    // Bounded by structure: no domain needed.
    EXPECT_NO_THROW(lskit::parseScene(sceneWith(R"({"type": "intersection", "children": [
                        {"type": "halfspace", "normal": [0, 0, 1]}, {"type": "sphere", "radius": 1}]})")));
    EXPECT_NO_THROW(lskit::parseScene(sceneWith(R"({"type": "difference", "children": [
                        {"type": "sphere", "radius": 1}, {"type": "halfspace", "normal": [0, 0, 1]}]})")));
    // With a domain it is accepted.
    EXPECT_NO_THROW(lskit::parseScene(sceneWith(R"({"type": "halfspace", "normal": [0, 0, 1]})",
                                                R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)")));
}

TEST(SceneErrors, DisjointIntersectionIsNotCalledUnbounded)
{
    // Both children are bounded, so by the structural rule of docs/scene-format.md the
    // intersection is bounded and no domain is needed. Its bounds are empty (the spheres do not
    // meet); the parser must not report it as "unbounded" and ask for a domain.
    const std::string text = sceneWith(R"({"type": "intersection", "children": [
        {"type": "sphere", "radius": 1, "center": [-5, 0, 0]},
        {"type": "sphere", "radius": 1, "center": [5, 0, 0]}]})");
    try {
        lskit::parseScene(text);
    } catch (const lskit::SceneError& e) {
        EXPECT_FALSE(contains(e.what(), "unbounded")) << e.what();
        EXPECT_FALSE(contains(e.what(), "domain")) << e.what();
    }
}

TEST(SceneErrors, EmptyDomainNamesTheAxis)
{
    const std::string sphere = R"({"type": "sphere", "radius": 1})";
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("domain": {"min": [0, 0, 0], "max": [1, 0, 1]},)"), "/domain",
                         "empty domain", "min[1] = 0 is not less than max[1] = 0");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("domain": {"min": [0, 0, 5], "max": [1, 1, 1]},)"), "/domain",
                         "min[2] = 5 is not less than max[2] = 1");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("domain": [0, 1],)"), "/domain", "must be an object");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("domain": {"min": [0, 0], "max": [1, 1, 1]},)"), "/domain/min",
                         "must be an array of 3 numbers, got an array of 2");
    EXPECT_POINTER_ERROR(sceneWith(sphere, R"("domain": {"min": [0, 0, 0], "max": [1, 1, 1], "mid": [0, 0, 0]},)"),
                         "/domain/mid", "unknown key \"mid\"");
}

TEST(SceneErrors, MatrixTransform)
{
    auto withMatrix = [](const std::string& m) {
        return sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"matrix": )" + m + "}}");
    };
    EXPECT_POINTER_ERROR(withMatrix("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]]"),
                         "/shape/transform/matrix", "singular");
    EXPECT_POINTER_ERROR(withMatrix("[[1, 2, 3, 0], [2, 4, 6, 0], [0, 0, 1, 0], [0, 0, 0, 1]]"),
                         "/shape/transform/matrix", "singular");
    EXPECT_POINTER_ERROR(withMatrix("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]"),
                         "/shape/transform/matrix", "last row must be [0, 0, 0, 1]", "got [0, 0, 1, 1]");
    EXPECT_POINTER_ERROR(withMatrix("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 2]]"),
                         "/shape/transform/matrix", "last row must be [0, 0, 0, 1]");
    EXPECT_POINTER_ERROR(withMatrix("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]"), "/shape/transform/matrix",
                         "must be an array of 4 rows of 4 numbers, got an array of 3");
    EXPECT_POINTER_ERROR(withMatrix("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1], [0, 0, 0, 1]]"),
                         "/shape/transform/matrix/2", "must be a row of 4 numbers, got an array of 3");
    EXPECT_POINTER_ERROR(withMatrix("[[1, 0, 0, 0], [0, 1, 0, \"x\"], [0, 0, 1, 0], [0, 0, 0, 1]]"),
                         "/shape/transform/matrix/1/3", "must be a number, got a string");
    // The two forms cannot be mixed (data/scenes/bad/mixed_transform.json).
    EXPECT_POINTER_ERROR(
        sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"translate": [1, 0, 0], "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}})"),
        "/shape/transform/translate", "cannot be combined with \"matrix\"");
}

TEST(SceneErrors, ZeroScale)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": 0}})"),
                         "/shape/transform/scale", "must be > 0, got 0");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": [1, 0, 1]}})"),
                         "/shape/transform/scale/1", "must be > 0, got 0");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": [1, 1]}})"),
                         "/shape/transform/scale", "must be a number or an array of 3 numbers, got an array of 2");
}

TEST(SceneErrors, NegativeScaleIsRejectedAsDocumented)
{
    // docs/scene-format.md and data/scene.schema.json: scale is "number > 0, or [sx, sy, sz]
    // each > 0". A negative scale (a reflection) must be rejected.
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": -1}})"),
                         "/shape/transform/scale", "> 0");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "transform": {"scale": [1, -2, 1]}})"),
                         "/shape/transform/scale/1", "> 0");
}

TEST(SceneErrors, NestingDeeperThanTheLimit)
{
    // kMaxSceneDepth + 1 nested unions: the root union is at depth 0, the innermost at depth
    // kMaxSceneDepth, and its first child (depth kMaxSceneDepth + 1) is the first node too deep.
    std::string shape = R"({"type": "sphere", "radius": 1})";
    std::string pointer = "/shape";
    for (int i = 0; i < lskit::kMaxSceneDepth + 1; ++i)
        shape = R"({"type": "union", "children": [{"type": "sphere", "radius": 0.5}, )" + shape + "]}";
    for (int i = 0; i < lskit::kMaxSceneDepth; ++i) pointer += "/children/1";
    pointer += "/children/0";
    const auto e = sceneError(sceneWith(shape));
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer(), pointer);
    EXPECT_EQ(e->detail(),
              "nesting is deeper than the limit of " + std::to_string(lskit::kMaxSceneDepth) + " levels");
}

TEST(SceneErrors, VeryDeepNestingFailsCleanlyAndFast)
{
    // Far deeper than the limit (a 0.5 MB file): an error, not a stack overflow, and in about
    // linear time. (The JSON itself parses in ~10 ms; a second is far beyond any linear cost.)
    const int n = 8000;
    std::string shape;
    shape.reserve(std::size_t(n) * 70);
    for (int i = 0; i < n; ++i) shape += R"({"type": "union", "children": [{"type": "sphere", "radius": 1}, )";
    shape += R"({"type": "sphere", "radius": 1})";
    for (int i = 0; i < n; ++i) shape += "]}";
    const std::string text = sceneWith(shape);
    const auto t0 = std::chrono::steady_clock::now();
    const auto e = sceneError(text);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(e);
    EXPECT_TRUE(contains(e->what(), "deeper than the limit")) << std::string(e->what()).substr(0, 300);
    EXPECT_LT(seconds, 0.5) << "rejecting a " << text.size() << "-byte scene nested " << n
                            << " levels deep took " << seconds << " s (quadratic in the depth?)";
}

TEST(SceneErrors, DuplicateKeys)
{
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1, "radius": 2})"), "/shape",
                         "duplicate key \"radius\"");
    EXPECT_POINTER_ERROR(R"({"lskit": 1, "voxel_size": 0.1, "lskit": 1, "shape": {"type": "sphere", "radius": 1}})",
                         "", "duplicate key \"lskit\"", "scene.json:1:33: /: ");
    // In an object inside an array, after a nested object (the pointer must not be stale).
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "union", "children": [
                             {"type": "sphere", "radius": 1, "transform": {"translate": [0, 0, 0]}},
                             {"type": "sphere", "center": [0, 0, 0], "radius": 1, "center": [1, 0, 0]}]})"),
                         "/shape/children/1", "duplicate key \"center\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1,
                             "transform": {"translate": [0, 0, 0], "translate": [1, 0, 0]}})"),
                         "/shape/transform", "duplicate key \"translate\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "sphere", "radius": 1})",
                                   R"("domain": {"min": [0, 0, 0], "max": [1, 1, 1], "min": [0, 0, 0]},)"),
                         "/domain", "duplicate key \"min\"");
}

TEST(SceneErrors, QuadricMatrix)
{
    auto withQ = [](const std::string& q) {
        return sceneWith(R"({"type": "quadric", "Q": )" + q + "}",
                         R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)");
    };
    EXPECT_NO_THROW(lskit::parseScene(withQ("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1]]")));
    {
        SCOPED_TRACE("non-symmetric");
        const auto e = sceneError(withQ("[[1, 2, 0, 0], [3, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1]]"));
        ASSERT_TRUE(e);
        const std::string what = e->what();
        EXPECT_EQ(e->pointer(), "/shape/Q") << what;
        EXPECT_TRUE(contains(what, "Q[0][1]")) << what;
        EXPECT_TRUE(contains(what, "Q[1][0]")) << what;
        EXPECT_TRUE(contains(what, "differs")) << what;
        EXPECT_TRUE(contains(what, "= 2")) << what;
        EXPECT_TRUE(contains(what, "= 3")) << what;
    }
    {
        SCOPED_TRACE("all zero");
        const auto e = sceneError(withQ("[[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]"));
        ASSERT_TRUE(e);
        EXPECT_EQ(e->pointer(), "/shape/Q") << e->what();
        EXPECT_TRUE(contains(e->what(), "zero")) << e->what();
    }
    EXPECT_POINTER_ERROR(withQ("[[1, 0, 0], [0, 1, 0], [0, 0, 1]]"), "/shape/Q",
                         "must be an array of 4 rows of 4 numbers, got an array of 3");
    EXPECT_POINTER_ERROR(withQ("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, \"-1\"]]"), "/shape/Q/3/3",
                         "must be a number, got a string");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "quadric"})", R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)"),
                         "/shape", "missing required key \"Q\"");
    EXPECT_POINTER_ERROR(sceneWith(R"({"type": "quadric", "Q": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1]], "P": 1})",
                                   R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)"),
                         "/shape/P", "unknown key \"P\"", "allowed here: \"type\", \"transform\", \"Q\"");
}

TEST(SceneErrors, GeneralQuadricBoundedOnlyWhenItsSurfaceIs)
{
    // A general `quadric` is bounded exactly when its surface is (an ellipsoid written as Q): then
    // it needs no domain. Any other Q (here a cylinder) does, and the message names the node.
    EXPECT_NO_THROW(lskit::parseScene(
        sceneWith(R"({"type": "quadric", "Q": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1]]})")));
    EXPECT_POINTER_ERROR(
        sceneWith(R"({"type": "quadric", "Q": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, -1]]})"), "/shape",
        "unbounded", "\"domain\"");
    EXPECT_NO_THROW(lskit::parseScene(sceneWith(R"({"type": "ellipsoid", "radii": [1, 2, 3]})")));
}

TEST(SceneErrors, MessagesUseTheGivenFileName)
{
    try {
        lskit::parseScene(sceneWith(R"({"type": "sphere", "radius": -1})"), "dir/my scene.json");
        FAIL() << "accepted";
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(e.file(), "dir/my scene.json");
        // Line 5, column 31: where "radius" starts in `  "shape": {"type": "sphere", "radius": -1}`.
        EXPECT_EQ(std::string(e.what()), "dir/my scene.json:5:31: /shape/radius: must be > 0, got -1");
        EXPECT_EQ(e.line(), 5u);
        EXPECT_EQ(e.column(), 31u);
        EXPECT_EQ(e.detail(), "must be > 0, got -1");
    }
    try {
        lskit::parseScene("{\n,", "other.json");
        FAIL() << "accepted";
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(std::string(e.what()).rfind("other.json:2:1: ", 0), 0u) << e.what();
    }
}

TEST(SceneErrors, SceneErrorIsAnInputError)
{
    try {
        lskit::parseScene("[]");
        FAIL() << "accepted";
    } catch (const lskit::InputError& e) {
        EXPECT_NE(dynamic_cast<const lskit::SceneError*>(&e), nullptr);
    }
}

// ------------------------------------------------------------------------------------------------
// The scene files of the repository.

TEST(SceneFiles, EveryExampleSceneParses)
{
    const fs::path dir = lskit_test::sourcePath("data/scenes");
    std::size_t count = 0;
    for (const auto& entry : fs::directory_iterator(dir)) {
        if (!entry.is_regular_file() || entry.path().extension() != ".json") continue;
        ++count;
        const std::string path = entry.path().string();
        SCOPED_TRACE(path);
        try {
            const lskit::Scene s = lskit::loadScene(path, [](const std::string& p) { return lskit::readMesh(p); });
            const nlohmann::json j = nlohmann::json::parse(lskit_test::readFile(entry.path()));
            EXPECT_EQ(s.fileName, path);
            EXPECT_EQ(s.text, lskit_test::readFile(entry.path()));
            EXPECT_EQ(s.name, j.value("name", std::string("surface")));
            EXPECT_DOUBLE_EQ(s.voxelSize, j.at("voxel_size").get<double>());
            EXPECT_EQ(s.domain.has_value(), j.contains("domain"));
            EXPECT_GE(s.shape.leafCount(), 1u);
            EXPECT_TRUE(s.domain || s.shape.bounds().isFinite());
        } catch (const std::exception& e) {
            ADD_FAILURE() << "failed to load: " << e.what();
        }
    }
    EXPECT_GE(count, 10u) << "expected the example scenes in " << dir;
}

TEST(SceneFiles, EveryBadSceneIsRejectedForTheExpectedReason)
{
    struct Expect {
        std::string pointer;            ///< exact pointer, or empty for a syntax error
        std::size_t line;               ///< syntax errors: the line
        std::vector<std::string> parts; ///< in what()
    };
    const std::map<std::string, Expect> expected = {
        {"mixed_transform.json", {"/shape/transform/translate", 0, {"cannot be combined with \"matrix\""}}},
        {"negative_radius.json", {"/shape/children/1/radius", 0, {"/shape/children/1/radius", "> 0", "got -1"}}},
        {"one_child.json", {"/shape/children", 0, {"at least 2 children, got 1"}}},
        {"syntax_error.json", {"", 3, {":3:", "syntax error"}}},
        {"unbounded_no_domain.json", {"/shape/children/1", 0, {"unbounded", "halfspace", "\"domain\""}}},
        {"unknown_key.json", {"/shape/radios", 0, {"unknown key \"radios\"", "did you mean \"radius\""}}},
        {"unknown_type.json", {"/shape/children/1/type", 0, {"unknown shape type \"cube\""}}},
        {"wrong_version.json", {"/lskit", 0, {"unsupported format version 2"}}},
    };
    const fs::path dir = lskit_test::sourcePath("data/scenes/bad");
    std::set<std::string> seen;
    for (const auto& entry : fs::directory_iterator(dir)) {
        if (!entry.is_regular_file()) continue;
        const std::string name = entry.path().filename().string();
        const std::string path = entry.path().string();
        SCOPED_TRACE(path);
        seen.insert(name);
        try {
            lskit::loadScene(path);
            ADD_FAILURE() << "a bad scene was accepted";
        } catch (const lskit::SceneError& e) {
            const std::string what = e.what();
            EXPECT_EQ(e.file(), path);
            EXPECT_EQ(what.rfind(path + (e.line() ? ":" : ": "), 0), 0u) << what;
            auto it = expected.find(name);
            if (it == expected.end()) continue; // a new bad file: rejected is all we can check
            const Expect& x = it->second;
            if (x.line) {
                EXPECT_EQ(e.line(), x.line) << what;
            } else {
                EXPECT_EQ(e.pointer(), x.pointer) << what;
                EXPECT_GE(e.line(), 1u) << "a pointer error has its line:column too: " << what;
            }
            for (const auto& p : x.parts) EXPECT_TRUE(contains(what, p)) << "expected \"" << p << "\" in: " << what;
        }
    }
    for (const auto& [name, x] : expected) EXPECT_TRUE(seen.count(name)) << "missing bad scene " << name;
}

TEST(SceneFiles, SyntaxErrorPositionMatchesTheDocs)
{
    // docs/scene-format.md gives `scene.json:3:22: ...` as the example of a syntax error; in
    // data/scenes/bad/syntax_error.json the unexpected token "half_width" starts at line 3, column 22.
    const std::string path = lskit_test::sourcePath("data/scenes/bad/syntax_error.json").string();
    try {
        lskit::loadScene(path);
        FAIL() << "accepted";
    } catch (const lskit::SceneError& e) {
        EXPECT_EQ(e.line(), 3u) << e.what();
        EXPECT_EQ(e.column(), 22u) << "the column should point at the start of the unexpected token: " << e.what();
    }
}

TEST(SceneLoad, MissingFileThrowsIoErrorNamingThePath)
{
    lskit_test::TempDir dir;
    const std::string path = (dir / "no-such-scene.json").string();
    try {
        lskit::loadScene(path);
        FAIL() << "loadScene of a missing file did not throw";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), path);
        EXPECT_TRUE(contains(e.what(), path)) << e.what();
        EXPECT_TRUE(contains(e.what(), "cannot open")) << e.what();
    }
}

TEST(SceneLoad, DirectoryThrowsIoError)
{
    // A directory is not a scene file: loadScene must say it cannot be read, not that it is empty.
    lskit_test::TempDir dir;
    const std::string path = dir.path().string();
    try {
        lskit::loadScene(path);
        FAIL() << "loadScene of a directory did not throw";
    } catch (const lskit::IoError& e) {
        EXPECT_EQ(e.path(), path);
        EXPECT_TRUE(contains(e.what(), path)) << e.what();
    } catch (const std::exception& e) {
        FAIL() << "expected an IoError, got: " << e.what();
    }
}

TEST(SceneLoad, LoadsFileContent)
{
    lskit_test::TempDir dir;
    const auto path = dir / "s.json";
    const std::string text = sceneWith(R"({"type": "sphere", "radius": 2})", R"("name": "ball",)");
    lskit_test::writeFile(path, text);
    const lskit::Scene s = lskit::loadScene(path.string());
    EXPECT_EQ(s.name, "ball");
    EXPECT_EQ(s.text, text);
    EXPECT_EQ(s.fileName, path.string());
    EXPECT_NEAR(s.shape.evaluate({0, 0, 0}), -2.0, kTol);
}

} // namespace

// ------------------------------------------------------------------------------------------------
// Every error of a file in one run, each with its JSON pointer and line:column (issue 12, item 8).

TEST(SceneErrors, EveryErrorOfAFileInOneRunWithPointerAndLineColumn)
{
    const std::string text = "{\n"
                             "  \"lskit\": 1,\n"
                             "  \"voxel_size\": -0.1,\n"
                             "  \"shape\": {\"type\": \"union\", \"children\": [\n"
                             "    {\"type\": \"sphere\", \"radius\": -1},\n"
                             "    {\"type\": \"cube\"},\n"
                             "    {\"type\": \"box\", \"size\": [1, 1, 1], \"radious\": 0, \"centre\": [0, 0, 0]},\n"
                             "    {\"type\": \"sphere\", \"radius\": 1}\n"
                             "  ]}\n"
                             "}\n";
    const auto e = sceneError(text);
    ASSERT_TRUE(e);
    struct X {
        std::string pointer;
        std::size_t line, column;
        std::string part;
    };
    const std::vector<X> expected = {
        {"/voxel_size", 3, 3, "must be > 0, got -0.1"},
        {"/shape/children/0/radius", 5, 24, "must be > 0, got -1"},
        {"/shape/children/1/type", 6, 6, "unknown shape type \"cube\""},
        {"/shape/children/2/radious", 7, 40, "unknown key \"radious\""},
        {"/shape/children/2/centre", 7, 54, "unknown key \"centre\""},
    };
    ASSERT_EQ(e->issues().size(), expected.size()) << e->what();
    EXPECT_EQ(e->total(), expected.size());
    const std::string what = e->what();
    std::size_t start = 0;
    for (std::size_t i = 0; i < expected.size(); ++i) {
        const auto& got = e->issues()[i];
        const auto& x = expected[i];
        SCOPED_TRACE(x.pointer);
        EXPECT_TRUE(got.semantic);
        EXPECT_EQ(got.pointer, x.pointer) << what;
        EXPECT_EQ(got.line, x.line) << what;
        EXPECT_EQ(got.column, x.column) << what;
        EXPECT_TRUE(contains(got.detail, x.part)) << got.detail;
        // One line of what() each, in file order.
        const std::size_t nl = what.find('\n', start);
        const std::string line = what.substr(start, nl == std::string::npos ? std::string::npos : nl - start);
        EXPECT_EQ(line, "scene.json:" + std::to_string(x.line) + ":" + std::to_string(x.column) + ": " + x.pointer
                            + ": " + got.detail);
        start = nl + 1;
    }
    // The accessors describe the first error.
    EXPECT_EQ(e->pointer(), "/voxel_size");
    EXPECT_EQ(e->line(), 3u);
    EXPECT_EQ(e->column(), 3u);
}

TEST(SceneErrors, ErrorsAreCappedAndCounted)
{
    std::string kids;
    for (int i = 0; i < 25; ++i) kids += std::string(i ? ",\n" : "") + R"(  {"type": "sphere", "radius": -1})";
    const auto e = sceneError(sceneWith(R"({"type": "union", "children": [
)" + kids + "]}"));
    ASSERT_TRUE(e);
    EXPECT_EQ(e->issues().size(), 20u);
    EXPECT_EQ(e->total(), 25u);
    EXPECT_TRUE(contains(e->what(), "5 more error(s) not shown (25 in all)")) << e->what();
    EXPECT_EQ(e->issues().back().pointer, "/shape/children/19/radius");
}

TEST(SceneErrors, DuplicateKeyIsReportedWhereItsSecondOccurrenceStarts)
{
    const auto e = sceneError(sceneWith(R"({"type": "sphere", "radius": 1, "radius": 2})"));
    ASSERT_TRUE(e);
    EXPECT_EQ(e->pointer(), "/shape");
    EXPECT_EQ(e->line(), 5u);
    EXPECT_EQ(e->column(), 44u) << e->what();
}

TEST(SceneErrors, KeysWithEscapesKeepTheirPositions)
{
    // "\u0072adius" is "radius": the pointer and the position are those of the decoded key.
    const auto e = sceneError(sceneWith(R"({"type": "sphere", "\u0072adius": -1, "c\u00e9nter": 0})"));
    ASSERT_TRUE(e);
    ASSERT_EQ(e->issues().size(), 1u) << e->what(); // the unknown key abandons the node
    EXPECT_EQ(e->pointer(), "/shape/c\u00e9nter") << e->what();
    EXPECT_EQ(e->column(), 50u) << e->what();
}

TEST(SceneErrors, UnboundedHyperboloidIsCalledAHyperboloid)
{
    const auto e = sceneError(sceneWith(R"({"type": "hyperboloid", "radii": [1, 1, 1]})"));
    ASSERT_TRUE(e);
    EXPECT_TRUE(contains(e->what(), "the shape is unbounded (hyperboloid)")) << e->what();
    EXPECT_FALSE(contains(e->what(), "(quadric)")) << e->what();
}

// docs/scene-format.md: the normal is normalised first and the offset is in world units, so the
// boundary passes through −offset·n̂ (issue 12, item 2).
TEST(SceneShapes, HalfspaceAndPlaneOffsetsAreWorldLengthsAlongTheUnitNormal)
{
    for (const char* type : {"halfspace", "plane"}) {
        SCOPED_TRACE(type);
        const lskit::Scene s = lskit::parseScene(sceneWith(std::string(R"({"type": ")") + type
                                                               + R"(", "normal": [2, 0, 0], "offset": -0.2})",
                                                           R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)"));
        EXPECT_NEAR(s.shape.evaluate({0.2, 0.3, -0.4}), 0.0, 1e-12);  // on the surface: x = 0.2
        EXPECT_NEAR(s.shape.evaluate({0.5, 0, 0}), 0.3, 1e-12);       // a distance, not scaled by |n|
        EXPECT_NEAR(s.shape.evaluate({0.0, 0, 0}), -0.2, 1e-12);
        // A unit normal gives the same.
        const lskit::Scene u = lskit::parseScene(sceneWith(std::string(R"({"type": ")") + type
                                                               + R"(", "normal": [1, 0, 0], "offset": -0.2})",
                                                           R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)"));
        EXPECT_NEAR(u.shape.evaluate({0.5, 0, 0}), s.shape.evaluate({0.5, 0, 0}), 1e-12);
        // Under a uniform scale of 2 the offset scales too (it is a length of the node's frame).
        const lskit::Scene t = lskit::parseScene(sceneWith(std::string(R"({"type": ")") + type
                                                               + R"(", "normal": [0, 0, 3], "offset": -0.2, "transform": {"scale": 2}})",
                                                           R"("domain": {"min": [-1, -1, -1], "max": [1, 1, 1]},)"));
        EXPECT_NEAR(t.shape.evaluate({0.1, 0.2, 0.4}), 0.0, 1e-12);
    }
}

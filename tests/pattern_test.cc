// SPDX-License-Identifier: Apache-2.0
// Pattern nodes (mirror, repeat, radial_repeat; docs/scene-format.md): each builds to the same
// bits as its copies written out as separate nodes under one union (each copy with the copy's
// own "matrix", "translate" or "rotate" transform), including copies that overlap and a child
// larger than its lattice cell; and their errors are located (JSON pointer, line:column, exit 2).
#include "lskit/build.h"
#include "lskit/error.h"
#include "lskit/scene.h"

#include "grid_compare.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <cstring>
#include <sstream>

using lskit_test::contains;

namespace {

/// Same active set, same float bits at every voxel, same tiles (grid_compare.h).
void expectBitIdentical(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b)
{
    ASSERT_GT(a.activeVoxelCount(), 0u);
    EXPECT_EQ(lskit_test::compareExactly(a, b), "");
}

openvdb::FloatGrid::Ptr build(const std::string& shape, double vs = 0.02)
{
    return lskit::buildScene(lskit::parseScene(lskit_test::sceneText(shape, vs)));
}

/// `child` (a JSON object without its closing brace) with `transform` added.
std::string withTransform(const std::string& childOpen, const std::string& transform)
{
    return childOpen + R"(, "transform": )" + transform + "}";
}

std::string unionOf(const std::vector<std::string>& kids, const std::string& transform = "")
{
    std::string s = R"({"type": "union")" + (transform.empty() ? "" : R"(, "transform": )" + transform) + R"(, "children": [)";
    for (std::size_t i = 0; i < kids.size(); ++i) s += (i ? "," : "") + kids[i];
    return s + "]}";
}

std::string errorOf(const std::string& text)
{
    try {
        lskit::parseScene(text, "p.json");
    } catch (const lskit::SceneError& e) {
        return e.what();
    }
    return "(no error)";
}

} // namespace

TEST(MirrorNode, BitIdenticalToTheReflectedCopies)
{
    // A box off the planes, so the copies overlap across them (and a torus that straddles one).
    const std::string box = R"({"type": "box", "size": [0.3, 0.2, 0.25], "center": [0.08, 0.05, -0.03], "rounding": 0.02)";
    const std::string place = R"({"translate": [0.013, -0.02, 0.007], "rotate": [10, 25, -15], "scale": 1.25})";
    for (const std::string axes : {"x", "yz", "xyz"}) {
        std::vector<std::string> copies;
        const int n = int(std::strlen(axes.c_str()));
        for (unsigned m = 0; m < (1u << n); ++m) {
            double d[3] = {1, 1, 1};
            for (int k = 0; k < n; ++k)
                if (m & (1u << k)) d[axes[std::size_t(k)] - 'x'] = -1;
            std::ostringstream t;
            t << R"({"matrix": [[)" << d[0] << ",0,0,0],[0," << d[1] << ",0,0],[0,0," << d[2] << ",0],[0,0,0,1]]}";
            copies.push_back(withTransform(box, t.str()));
        }
        const auto ref = build(unionOf(copies, place));
        const auto got = build(R"({"type": "mirror", "axes": ")" + axes + R"(", "transform": )" + place +
                               R"(, "child": )" + box + "}}");
        SCOPED_TRACE(axes);
        expectBitIdentical(*got, *ref);
    }
}

TEST(RepeatNode, BitIdenticalToTheTranslatedCopiesEvenWhenTheyOverlap)
{
    // Spheres of radius 0.09 on a 0.1 lattice: each is larger than its cell and overlaps its
    // neighbours, so a value is the minimum over several copies, not the copy of its own cell.
    const std::string sphere = R"({"type": "sphere", "radius": 0.09, "center": [0.01, 0, 0.02])";
    const int n[3] = {3, 2, 4};
    const double sp[3] = {0.1, 0.13, 0.1};
    std::vector<std::string> copies;
    for (int k = 0; k < n[2]; ++k)
        for (int j = 0; j < n[1]; ++j)
            for (int i = 0; i < n[0]; ++i) {
                const double t[3] = {(double(i) - 0.5 * (n[0] - 1)) * sp[0], (double(j) - 0.5 * (n[1] - 1)) * sp[1],
                                     (double(k) - 0.5 * (n[2] - 1)) * sp[2]};
                copies.push_back(withTransform(sphere, R"({"translate": [)" + lskit_test::num17(t[0]) + "," + lskit_test::num17(t[1]) + "," +
                                                           lskit_test::num17(t[2]) + "]}"));
            }
    const auto ref = build(unionOf(copies));
    const auto got = build(R"({"type": "repeat", "spacing": [0.1, 0.13, 0.1], "count": [3, 2, 4], "child": )" + sphere + "}}");
    expectBitIdentical(*got, *ref);
}

TEST(RepeatNode, CopiesOfACsgChildMatchWrittenOutCopies)
{
    // The child is a difference (not a leaf): each copy is its own CSG subtree.
    const std::string kids = R"("children": [{"type": "box", "size": [0.16, 0.16, 0.16]}, {"type": "sphere", "radius": 0.1}]})";
    std::vector<std::string> copies;
    for (int i = 0; i < 3; ++i)
        copies.push_back(R"({"type": "difference", "transform": {"translate": [)" + lskit_test::num17((i - 1.0) * 0.15) +
                         R"(, 0, 0]}, )" + kids);
    const auto ref = build(unionOf(copies));
    const auto got = build(R"({"type": "repeat", "spacing": [0.15, 1, 1], "count": [3, 1, 1], "child": {"type": "difference", )" +
                           kids + "}");
    expectBitIdentical(*got, *ref);
}

TEST(RadialRepeatNode, BitIdenticalToTheRotatedCopies)
{
    const std::string box = R"({"type": "box", "size": [0.3, 0.08, 0.1], "center": [0.12, 0, 0])";
    for (int count : {2, 5}) {
        std::vector<std::string> copies;
        for (int k = 0; k < count; ++k)
            copies.push_back(withTransform(box, R"({"rotate": [0, 0, )" + lskit_test::num17(360.0 * k / count) + "]}"));
        const auto ref = build(unionOf(copies));
        const auto got = build(R"({"type": "radial_repeat", "count": )" + std::to_string(count) + R"(, "child": )" + box + "}}");
        SCOPED_TRACE(count);
        expectBitIdentical(*got, *ref);
    }
    // One copy is the child itself.
    expectBitIdentical(*build(R"({"type": "radial_repeat", "count": 1, "child": )" + box + "}}"), *build(box + "}"));
}

TEST(PatternNodes, CopiesOfALeafAreOneUnionOfLeaves)
{
    const lskit::Scene s = lskit::parseScene(lskit_test::sceneText(
        R"({"type": "repeat", "spacing": [1, 1, 1], "count": [4, 5, 6], "child": {"type": "sphere", "radius": 0.4}})", 0.02));
    ASSERT_FALSE(s.shape.isLeaf());
    EXPECT_EQ(s.shape.op(), lskit::CsgOp::Union);
    EXPECT_EQ(s.shape.children.size(), 120u);
    for (const lskit::Shape& c : s.shape.children) EXPECT_TRUE(c.isLeaf());
    EXPECT_FALSE(s.shape.needsRedistance());
}

TEST(PatternNodes, ErrorsAreLocated)
{
    const std::string sphere = R"({"type": "sphere", "radius": 0.1})";
    auto scene = [&](const std::string& shape) { return lskit_test::sceneText(shape, 0.02); };
    std::string e = errorOf(scene(R"({"type": "mirror", "axes": "xyw", "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "p.json:1:62: /shape/axes: unknown axes \"xyw\" (did you mean \"xy\"?)")) << e;
    e = errorOf(scene(R"({"type": "mirror", "axes": 3, "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/axes: must be a string, got a number")) << e;
    e = errorOf(scene(R"({"type": "repeat", "spacing": [1, 0, 1], "count": [2, 2, 2], "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/spacing/1: must be > 0, got 0")) << e;
    e = errorOf(scene(R"({"type": "repeat", "spacing": [1, 1, 1], "count": [2, 0, 2], "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/count/1: must be an integer from 1 to 1000000, got 0")) << e;
    e = errorOf(scene(R"({"type": "repeat", "spacing": [1, 1, 1], "count": [2, 2], "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/count: must be an array of 3 integers >= 1, got an array of 2")) << e;
    e = errorOf(scene(R"({"type": "repeat", "spacing": [1, 1, 1], "count": [1000, 1000, 2], "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/count: at most 1000000 copies")) << e;
    // Nested patterns multiply: the copies of the whole nest are bounded.
    e = errorOf(scene(R"({"type": "repeat", "spacing": [1, 1, 1], "count": [100, 100, 100], "child": {"type": "radial_repeat", "count": 2, "child": )" + sphere + "}}"));
    EXPECT_TRUE(contains(e, "/shape/child: nested patterns would make 2000000 copies, more than 1000000")) << e;
    e = errorOf(scene(R"({"type": "radial_repeat", "count": 0, "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/count: must be an integer from 1 to 1000000, got 0")) << e;
    e = errorOf(scene(R"({"type": "radial_repeat", "count": 2.5, "child": )" + sphere + "}"));
    EXPECT_TRUE(contains(e, "/shape/count: must be an integer")) << e;
    e = errorOf(scene(R"({"type": "radial_repeat", "count": 3})"));
    EXPECT_TRUE(contains(e, "/shape: missing required key \"child\"")) << e;
    e = errorOf(scene(R"({"type": "radial_repeat", "count": 3, "chlid": {}})"));
    EXPECT_TRUE(contains(e, "unknown key \"chlid\" (did you mean \"child\"?)")) << e;
    // An error inside the child is reported once (at the child), not once per copy.
    try {
        lskit::parseScene(scene(R"({"type": "repeat", "spacing": [1, 1, 1], "count": [5, 5, 5], "child": {"type": "sphere", "radius": -1}})"));
        ADD_FAILURE() << "no error";
    } catch (const lskit::SceneError& err) {
        EXPECT_EQ(err.total(), 1u) << err.what();
        EXPECT_TRUE(contains(err.what(), "/shape/child/radius: must be > 0, got -1")) << err.what();
    }
}

TEST(PatternNodes, CliBadPatternExitsTwoAndWritesNothing)
{
    lskit_test::TempDir dir;
    lskit_test::writeFile(dir / "scene.json",
                          lskit_test::sceneText(R"({"type": "repeat", "spacing": [1, -1, 1], "count": [2, 2, 2], "child": {"type": "sphere", "radius": 0.1}})", 0.02));
    const auto r = lskit_test::runCli({"build", (dir / "scene.json").string(), "-o", (dir / "out.vdb").string()});
    EXPECT_EQ(r.exitCode, 2) << lskit_test::describe(r);
    EXPECT_TRUE(contains(r.err, "/shape/spacing/1: must be > 0, got -1")) << lskit_test::describe(r);
    EXPECT_EQ(dir.list(), (std::vector<std::string>{"scene.json"}));
}

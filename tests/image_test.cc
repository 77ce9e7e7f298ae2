// SPDX-License-Identifier: Apache-2.0
// Image: drawing, text, PNG round trip and atomic writing.
#include "lskit/error.h"
#include "lskit/image.h"

#include "test_util.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

using lskit::Image;
using lskit::Rgb8;

TEST(Image, FillSetAndClip)
{
    Image img(10, 5, {1, 2, 3});
    EXPECT_EQ(img.pixel(9, 4), (Rgb8{1, 2, 3}));
    img.set(3, 2, {200, 100, 50});
    img.set(-1, 0, {9, 9, 9});
    img.set(10, 0, {9, 9, 9});
    EXPECT_EQ(img.pixel(3, 2), (Rgb8{200, 100, 50}));
    img.fillRect(8, 4, 20, 20, {0, 0, 0});
    EXPECT_EQ(img.pixel(9, 4), (Rgb8{0, 0, 0}));
    EXPECT_EQ(img.pixel(7, 4), (Rgb8{1, 2, 3}));
    EXPECT_THROW(Image(0, 10), lskit::InputError);
}

TEST(Image, LineCoversItsPixelsOnly)
{
    Image img(20, 20, {255, 255, 255});
    img.drawLine(2, 10.5, 18, 10.5, {0, 0, 0}, 1.0);
    EXPECT_EQ(img.pixel(10, 10), (Rgb8{0, 0, 0}));
    EXPECT_EQ(img.pixel(10, 5), (Rgb8{255, 255, 255}));
    EXPECT_EQ(img.pixel(10, 15), (Rgb8{255, 255, 255}));
}

TEST(Image, TextDrawsInk)
{
    Image img(100, 30, {255, 255, 255});
    ASSERT_TRUE(img.drawText(5, 20, "H=1/R", {0, 0, 0}, 16)) << "DejaVu Sans (fonts-dejavu-core) not found";
    int ink = 0;
    for (int y = 0; y < 30; ++y)
        for (int x = 0; x < 100; ++x) ink += img.pixel(x, y)[0] < 128;
    EXPECT_GT(ink, 30);
    EXPECT_GT(img.textWidth("H=1/R", 16), 20);
}

TEST(Image, PngRoundTrip)
{
    lskit_test::TempDir dir;
    Image img(7, 3);
    for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 7; ++x) img.set(x, y, {std::uint8_t(x * 30), std::uint8_t(y * 80), 7});
    const std::string path = (dir / "a.png").string();
    lskit::writePng(path, img);
    const Image back = lskit::readPng(path);
    EXPECT_EQ(back.width(), 7);
    EXPECT_EQ(back.height(), 3);
    EXPECT_EQ(back.bytes(), img.bytes());
}

TEST(Image, PngErrors)
{
    lskit_test::TempDir dir;
    EXPECT_THROW(lskit::writePng((dir / "missing/a.png").string(), Image(2, 2)), lskit::IoError);
    EXPECT_FALSE(std::filesystem::exists(dir / "missing"));
    EXPECT_THROW(lskit::readPng((dir / "none.png").string()), lskit::IoError);
    const std::string bad = (dir / "bad.png").string();
    { std::ofstream(bad) << "not a png"; }
    EXPECT_THROW(lskit::readPng(bad), lskit::BadFileError);
}

// The font comes from fontconfig. With a fontconfig configuration that lists no font directory,
// a picture with text (a render with a colour bar) fails with the FontError message and exit 1
// (a missing system resource, not bad input), and writes no picture.
TEST(Image, NoFontIsAClearError)
{
    lskit_test::TempDir dir;
    const auto scene = dir / "ball.json", vdb = dir / "ball.vdb", png = dir / "ball.png";
    lskit_test::writeFile(scene, R"({"lskit": 1, "voxel_size": 0.05, "shape": {"type": "sphere", "radius": 1}})");
    const auto built = lskit_test::runCli({"build", scene.string(), "-o", vdb.string(), "--grids", "mean_curvature", "-q"});
    ASSERT_EQ(built.exitCode, 0) << lskit_test::describe(built);
    const auto conf = dir / "fonts.conf", cache = dir / "cache";
    lskit_test::writeFile(conf, "<?xml version=\"1.0\"?>\n<!DOCTYPE fontconfig SYSTEM \"fonts.dtd\">\n<fontconfig><cachedir>"
                                    + cache.string() + "</cachedir></fontconfig>\n");
    const std::vector<std::string> render = {"render", vdb.string(), "-o", png.string(), "--color", "mean_curvature",
                                             "--size", "120x90", "-q"};
    std::vector<std::string> args = {"FONTCONFIG_FILE=" + conf.string(), LSKIT_CLI};
    args.insert(args.end(), render.begin(), render.end());
    const auto r = lskit_test::run("/usr/bin/env", args);
    EXPECT_EQ(r.exitCode, 1) << lskit_test::describe(r);
    EXPECT_TRUE(lskit_test::contains(r.err, "no font for the text of pictures")) << lskit_test::describe(r);
    EXPECT_TRUE(lskit_test::contains(r.err, "fonts-dejavu-core")) << lskit_test::describe(r);
    EXPECT_FALSE(std::filesystem::exists(png));
    // The same command with the system's fontconfig draws the picture.
    const auto ok = lskit_test::runCli(render);
    EXPECT_EQ(ok.exitCode, 0) << lskit_test::describe(ok);
    EXPECT_TRUE(std::filesystem::exists(png));
}

// SPDX-License-Identifier: Apache-2.0
// Colormaps: end points against the published maps, clamping, NaN, robust ranges, parsing.
#include "lskit/colormap.h"
#include "lskit/error.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using lskit::Colormap;
using lskit::Rgb8;

TEST(Colormap, EndPointsMatchPublishedMaps)
{
    EXPECT_EQ(lskit::sampleColormap(Colormap::Viridis, 0), (Rgb8{68, 1, 84}));
    EXPECT_EQ(lskit::sampleColormap(Colormap::Viridis, 1), (Rgb8{253, 231, 37}));
    EXPECT_EQ(lskit::sampleColormap(Colormap::Coolwarm, 0.5), (Rgb8{221, 221, 221}));
    EXPECT_EQ(lskit::sampleColormap(Colormap::Hsv, 0), (Rgb8{255, 0, 0}));
    EXPECT_EQ(lskit::sampleColormap(Colormap::Hsv, 0.4), (Rgb8{0, 255, 0}));
    EXPECT_EQ(lskit::sampleColormap(Colormap::Hsv, 1), (Rgb8{255, 0, 255}));
}

TEST(Colormap, ClampsAndGreysNaN)
{
    EXPECT_EQ(lskit::mapValue(Colormap::Viridis, -10, 0, 1), lskit::sampleColormap(Colormap::Viridis, 0));
    EXPECT_EQ(lskit::mapValue(Colormap::Viridis, 10, 0, 1), lskit::sampleColormap(Colormap::Viridis, 1));
    EXPECT_EQ(lskit::mapValue(Colormap::Hsv, std::nan(""), 0, 1), (Rgb8{128, 128, 128}));
}

TEST(Colormap, HsvIsContinuous)
{
    for (double t = 0; t < 1; t += 0.001) {
        const Rgb8 a = lskit::sampleColormap(Colormap::Hsv, t), b = lskit::sampleColormap(Colormap::Hsv, t + 0.001);
        for (int k = 0; k < 3; ++k) EXPECT_LE(std::abs(int(a[k]) - int(b[k])), 2) << t;
    }
}

TEST(Colormap, RobustRangeIgnoresOutliersAndNonFinite)
{
    std::vector<double> v;
    for (int i = 0; i <= 1000; ++i) v.push_back(i / 1000.0);
    v.push_back(1e9);
    v.push_back(std::numeric_limits<double>::infinity());
    v.push_back(std::nan(""));
    const auto r = lskit::robustRange(v);
    EXPECT_NEAR(r[0], 0.02, 0.002);
    EXPECT_NEAR(r[1], 0.98, 0.002);
}

TEST(Colormap, RobustRangeWidensConstantData)
{
    const auto r = lskit::robustRange(std::vector<double>(50, 2.0));
    EXPECT_DOUBLE_EQ(r[0], 1.98);
    EXPECT_DOUBLE_EQ(r[1], 2.02);
    EXPECT_THROW(lskit::robustRange({std::nan("")}), lskit::InputError);
}

TEST(Colormap, Parsing)
{
    EXPECT_EQ(lskit::parseColormap("coolwarm"), Colormap::Coolwarm);
    EXPECT_THROW(lskit::parseColormap("jet"), lskit::InputError);
    // LO,HI ranges are parsed by the CLI (tests/cli_options_test.cc).
}

// SPDX-License-Identifier: Apache-2.0
// lskit/image.h — a small 8-bit RGB picture with the drawing the previews and plots need, and
// its PNG writer (libpng; written atomically like every lskit output).
//
// Pixel (0, 0) is the top-left corner; x grows to the right, y downwards. Drawing outside the
// picture is clipped. Text is rendered with FreeType in the font fontconfig matches for
// "DejaVu Sans" (regular weight; on Debian the file of fonts-dejavu-core; elsewhere fontconfig's
// nearest match), looked up once per process on first use. When fontconfig matches no font that
// FreeType can load, drawText() and textWidth() throw FontError (a clear message saying what to
// install) instead of drawing an unlabelled picture.
#pragma once

#include "lskit/colormap.h"

#include <cstdint>
#include <string>
#include <vector>

namespace lskit {

class Image {
public:
    Image() = default;
    /// A width × height picture filled with `fill`. Throws InputError unless 1 ≤ width, height ≤ 16384.
    Image(int width, int height, Rgb8 fill = {255, 255, 255});

    int width() const { return width_; }
    int height() const { return height_; }
    /// Row-major RGB bytes, 3 per pixel, top row first.
    const std::vector<std::uint8_t>& bytes() const { return rgb_; }
    std::vector<std::uint8_t>& bytes() { return rgb_; }

    Rgb8 pixel(int x, int y) const;
    /// Sets a pixel (ignored outside the picture).
    void set(int x, int y, Rgb8 c);
    /// Blends `c` over the pixel with opacity alpha ∈ [0, 1].
    void blend(int x, int y, Rgb8 c, double alpha);

    void fillRect(int x0, int y0, int x1, int y1, Rgb8 c); ///< inclusive corners, any order
    /// An anti-aliased line of the given width in pixels, between real pixel coordinates.
    void drawLine(double x0, double y0, double x1, double y1, Rgb8 c, double width = 1.0);
    /// Draws `text` with its baseline's left end at (x, y), `pixelHeight` pixels tall (em size).
    /// Returns true (kept for callers of the earlier bool interface). Throws FontError when no font is
    /// available.
    bool drawText(int x, int y, const std::string& text, Rgb8 c, int pixelHeight = 14);
    /// Width in pixels drawText() would use. Throws FontError when no font is available.
    int textWidth(const std::string& text, int pixelHeight = 14) const;

private:
    int width_ = 0, height_ = 0;
    std::vector<std::uint8_t> rgb_;
};

/// Writes `image` as an 8-bit RGB PNG, atomically (atomic_file.h). Throws IoError.
void writePng(const std::string& path, const Image& image);

/// Reads an 8-bit RGB or RGBA PNG (alpha dropped); for tests and tools. Throws IoError / BadFileError.
Image readPng(const std::string& path);

} // namespace lskit

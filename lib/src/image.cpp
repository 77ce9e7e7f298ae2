// SPDX-License-Identifier: Apache-2.0
// Image drawing, FreeType text (font found with fontconfig) and libpng I/O.
#include "lskit/image.h"

#include "lskit/error.h"
#include "lskit/atomic_file.h"

#include <fontconfig/fontconfig.h>
#include <ft2build.h>
#include FT_FREETYPE_H
#include <png.h>

#include <algorithm>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <memory>
#include <mutex>

namespace lskit {

Image::Image(int width, int height, Rgb8 fill) : width_(width), height_(height)
{
    if (width < 1 || height < 1 || width > 16384 || height > 16384)
        throw InputError("picture size " + std::to_string(width) + "x" + std::to_string(height) +
                         " is out of range (1 to 16384 pixels per side)");
    rgb_.resize(std::size_t(width) * std::size_t(height) * 3);
    for (std::size_t i = 0; i < rgb_.size(); i += 3) {
        rgb_[i] = fill[0];
        rgb_[i + 1] = fill[1];
        rgb_[i + 2] = fill[2];
    }
}

Rgb8 Image::pixel(int x, int y) const
{
    if (x < 0 || y < 0 || x >= width_ || y >= height_) return {0, 0, 0};
    const std::size_t i = (std::size_t(y) * std::size_t(width_) + std::size_t(x)) * 3;
    return {rgb_[i], rgb_[i + 1], rgb_[i + 2]};
}

void Image::set(int x, int y, Rgb8 c)
{
    if (x < 0 || y < 0 || x >= width_ || y >= height_) return;
    const std::size_t i = (std::size_t(y) * std::size_t(width_) + std::size_t(x)) * 3;
    rgb_[i] = c[0];
    rgb_[i + 1] = c[1];
    rgb_[i + 2] = c[2];
}

void Image::blend(int x, int y, Rgb8 c, double alpha)
{
    if (x < 0 || y < 0 || x >= width_ || y >= height_ || !(alpha > 0)) return;
    alpha = std::min(alpha, 1.0);
    const std::size_t i = (std::size_t(y) * std::size_t(width_) + std::size_t(x)) * 3;
    for (int k = 0; k < 3; ++k)
        rgb_[i + k] = std::uint8_t(std::lround((1 - alpha) * rgb_[i + k] + alpha * c[k]));
}

void Image::fillRect(int x0, int y0, int x1, int y1, Rgb8 c)
{
    if (x0 > x1) std::swap(x0, x1);
    if (y0 > y1) std::swap(y0, y1);
    x0 = std::max(x0, 0);
    y0 = std::max(y0, 0);
    x1 = std::min(x1, width_ - 1);
    y1 = std::min(y1, height_ - 1);
    for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) set(x, y, c);
}

void Image::drawLine(double x0, double y0, double x1, double y1, Rgb8 c, double width)
{
    // Coverage of each pixel centre by a capsule of radius width/2 around the segment, with a
    // one-pixel linear fall-off for anti-aliasing.
    const double r = std::max(0.5, 0.5 * width);
    const int xa = int(std::floor(std::min(x0, x1) - r - 1)), xb = int(std::ceil(std::max(x0, x1) + r + 1));
    const int ya = int(std::floor(std::min(y0, y1) - r - 1)), yb = int(std::ceil(std::max(y0, y1) + r + 1));
    const double dx = x1 - x0, dy = y1 - y0, len2 = dx * dx + dy * dy;
    for (int y = std::max(ya, 0); y <= std::min(yb, height_ - 1); ++y)
        for (int x = std::max(xa, 0); x <= std::min(xb, width_ - 1); ++x) {
            const double px = x + 0.5 - x0, py = y + 0.5 - y0;
            const double t = len2 > 0 ? std::clamp((px * dx + py * dy) / len2, 0.0, 1.0) : 0.0;
            const double ex = px - t * dx, ey = py - t * dy;
            const double d = std::sqrt(ex * ex + ey * ey);
            blend(x, y, c, std::clamp(r + 0.5 - d, 0.0, 1.0));
        }
}

namespace {

/// The font file fontconfig matches for `kFontPattern`, or "" with `why` set.
constexpr const char* kFontPattern = "DejaVu Sans:style=Book";

std::string matchFontFile(std::string& why)
{
    FcConfig* config = FcInitLoadConfigAndFonts();
    if (!config) {
        why = "fontconfig could not load its configuration";
        return {};
    }
    std::string file;
    FcPattern* pattern = FcNameParse(reinterpret_cast<const FcChar8*>(kFontPattern));
    if (pattern) {
        FcConfigSubstitute(config, pattern, FcMatchPattern);
        FcDefaultSubstitute(pattern);
        FcResult result = FcResultNoMatch;
        if (FcPattern* match = FcFontMatch(config, pattern, &result)) {
            FcChar8* f = nullptr;
            if (FcPatternGetString(match, FC_FILE, 0, &f) == FcResultMatch && f) file = reinterpret_cast<const char*>(f);
            FcPatternDestroy(match);
        }
        FcPatternDestroy(pattern);
    }
    FcConfigDestroy(config);
    if (file.empty()) why = "fontconfig matched no font file (is any font installed?)";
    return file;
}

// One FreeType face for the process, guarded by a mutex (FreeType faces are not thread-safe).
// When no font can be loaded, `error` says why and every use throws FontError.
struct Font {
    FT_Library library = nullptr;
    FT_Face face = nullptr;
    std::mutex mutex;
    std::string error;
    Font()
    {
        if (FT_Init_FreeType(&library)) {
            library = nullptr;
            error = "FreeType could not be initialised";
            return;
        }
        std::string why;
        const std::string file = matchFontFile(why);
        if (file.empty()) {
            error = why;
            return;
        }
        if (FT_New_Face(library, file.c_str(), 0, &face)) {
            face = nullptr;
            error = "FreeType cannot load the font file " + file + " that fontconfig matched";
        }
    }
    ~Font()
    {
        if (face) FT_Done_Face(face);
        if (library) FT_Done_FreeType(library);
    }
    FT_Face require() const
    {
        if (!face)
            throw FontError("no font for the text of pictures: " + error + "; looked for \"" + kFontPattern
                            + "\" (install a font, e.g. Debian's fonts-dejavu-core)");
        return face;
    }
};

Font& font()
{
    static Font f;
    return f;
}

} // namespace

bool Image::drawText(int x, int y, const std::string& text, Rgb8 c, int pixelHeight)
{
    Font& f = font();
    f.require();
    std::lock_guard<std::mutex> lock(f.mutex);
    FT_Set_Pixel_Sizes(f.face, 0, FT_UInt(std::max(pixelHeight, 4)));
    int penX = x;
    for (unsigned char ch : text) {
        if (FT_Load_Char(f.face, ch, FT_LOAD_RENDER)) continue;
        const FT_GlyphSlot g = f.face->glyph;
        const FT_Bitmap& bm = g->bitmap;
        for (unsigned row = 0; row < bm.rows; ++row)
            for (unsigned col = 0; col < bm.width; ++col) {
                const unsigned char a = bm.buffer[row * unsigned(bm.pitch) + col];
                if (a) blend(penX + g->bitmap_left + int(col), y - g->bitmap_top + int(row), c, a / 255.0);
            }
        penX += int(g->advance.x >> 6);
    }
    return true;
}

int Image::textWidth(const std::string& text, int pixelHeight) const
{
    Font& f = font();
    f.require();
    std::lock_guard<std::mutex> lock(f.mutex);
    FT_Set_Pixel_Sizes(f.face, 0, FT_UInt(std::max(pixelHeight, 4)));
    int w = 0;
    for (unsigned char ch : text)
        if (!FT_Load_Char(f.face, ch, FT_LOAD_DEFAULT)) w += int(f.face->glyph->advance.x >> 6);
    return w;
}

namespace {

struct PngError {
    std::string message;
};

void pngErrorHandler(png_structp png, png_const_charp msg)
{
    auto* err = static_cast<PngError*>(png_get_error_ptr(png));
    err->message = msg ? msg : "libpng error";
    png_longjmp(png, 1);
}

void pngWarningHandler(png_structp, png_const_charp) {}

} // namespace

void writePng(const std::string& path, const Image& image)
{
    if (image.width() < 1 || image.height() < 1) throw InputError("cannot write an empty picture to " + path);
    writeAtomically(path, [&](const std::string& temp) {
        std::FILE* fp = std::fopen(temp.c_str(), "wb");
        if (!fp) throw IoError(temp, "cannot open for writing");
        std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(fp, &std::fclose);
        PngError err;
        png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &err, pngErrorHandler, pngWarningHandler);
        png_infop info = png ? png_create_info_struct(png) : nullptr;
        if (!png || !info) {
            png_destroy_write_struct(&png, nullptr);
            throw IoError(path, "libpng could not start");
        }
        std::vector<png_bytep> rows(std::size_t(image.height()));
        for (int y = 0; y < image.height(); ++y)
            rows[std::size_t(y)] = const_cast<png_bytep>(image.bytes().data() + std::size_t(y) * std::size_t(image.width()) * 3);
        if (setjmp(png_jmpbuf(png))) {
            png_destroy_write_struct(&png, &info);
            throw IoError(path, "writing PNG failed: " + err.message);
        }
        png_init_io(png, fp);
        png_set_IHDR(png, info, png_uint_32(image.width()), png_uint_32(image.height()), 8, PNG_COLOR_TYPE_RGB,
                     PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
        png_write_info(png, info);
        png_write_image(png, rows.data());
        png_write_end(png, nullptr);
        png_destroy_write_struct(&png, &info);
        if (std::fflush(fp) != 0 || std::ferror(fp)) throw IoError(path, "writing PNG failed (disk full?)");
    });
}

Image readPng(const std::string& path)
{
    std::FILE* fp = std::fopen(path.c_str(), "rb");
    if (!fp) throw IoError(path, "cannot open for reading");
    std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(fp, &std::fclose);
    png_byte sig[8];
    if (std::fread(sig, 1, 8, fp) != 8 || png_sig_cmp(sig, 0, 8)) throw BadFileError(path, "not a PNG file");
    PngError err;
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &err, pngErrorHandler, pngWarningHandler);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    if (!png || !info) {
        png_destroy_read_struct(&png, nullptr, nullptr);
        throw IoError(path, "libpng could not start");
    }
    Image image;
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_read_struct(&png, &info, nullptr);
        throw BadFileError(path, "corrupt PNG: " + err.message);
    }
    png_init_io(png, fp);
    png_set_sig_bytes(png, 8);
    png_read_info(png, info);
    png_set_strip_16(png);
    png_set_palette_to_rgb(png);
    png_set_gray_to_rgb(png);
    png_set_strip_alpha(png);
    png_read_update_info(png, info);
    const int w = int(png_get_image_width(png, info)), h = int(png_get_image_height(png, info));
    image = Image(w, h);
    std::vector<png_bytep> rows(static_cast<std::size_t>(h));
    for (int y = 0; y < h; ++y) rows[std::size_t(y)] = image.bytes().data() + std::size_t(y) * std::size_t(w) * 3;
    png_read_image(png, rows.data());
    png_destroy_read_struct(&png, &info, nullptr);
    return image;
}

} // namespace lskit

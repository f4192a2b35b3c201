// PNG through libpng's simplified API, which keeps libpng's setjmp error handling inside the library.
#include <png.h>

#include <cstdint>
#include <cstring>
#include <limits>
#include <string>

#include "render/image/image.h"

namespace unveil {

namespace {

void checkImage(const ImageRgba8& image, const char* what) {
  if (image.width <= 0 || image.height <= 0) {
    throw ImageError(std::string(what) + ": image size " + std::to_string(image.width) + "x" +
                     std::to_string(image.height) + " is empty");
  }
  const std::uint64_t bytes = static_cast<std::uint64_t>(image.width) * static_cast<std::uint64_t>(image.height) * 4;
  if (image.pixels.size() != bytes) {
    throw ImageError(std::string(what) + ": pixel buffer holds " + std::to_string(image.pixels.size()) +
                     " bytes, expected " + std::to_string(bytes));
  }
}

std::string pngMessage(const png_image& image) { return image.message[0] ? image.message : "unknown libpng error"; }

}  // namespace

std::vector<std::uint8_t> encodePng(const ImageRgba8& image) {
  checkImage(image, "PNG encode");
  if (static_cast<std::int64_t>(image.width) * 4 > std::numeric_limits<png_int_32>::max()) {
    throw ImageError("PNG encode: image is too wide");
  }
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(image.width);
  png.height = static_cast<png_uint_32>(image.height);
  png.format = PNG_FORMAT_RGBA;
  png_alloc_size_t size = 0;
  // First call sizes the output, second writes it.
  if (!png_image_write_to_memory(&png, nullptr, &size, 0, image.pixels.data(), 0, nullptr)) {
    const std::string message = pngMessage(png);
    png_image_free(&png);
    throw ImageError("PNG encode failed: " + message);
  }
  std::vector<std::uint8_t> out(size);
  if (!png_image_write_to_memory(&png, out.data(), &size, 0, image.pixels.data(), 0, nullptr)) {
    const std::string message = pngMessage(png);
    png_image_free(&png);
    throw ImageError("PNG encode failed: " + message);
  }
  out.resize(size);
  return out;
}

ImageRgba8 decodePng(std::span<const std::uint8_t> bytes, std::uint64_t maxPixels) {
  if (bytes.empty()) throw ImageError("PNG decode: no data");
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&png, bytes.data(), bytes.size())) {
    const std::string message = pngMessage(png);
    png_image_free(&png);
    throw ImageError("PNG decode: corrupt data: " + message);
  }
  const std::uint64_t pixels = static_cast<std::uint64_t>(png.width) * png.height;
  if (png.width == 0 || png.height == 0 || pixels > maxPixels ||
      png.width > static_cast<png_uint_32>(std::numeric_limits<int>::max() / 4) ||
      png.height > static_cast<png_uint_32>(std::numeric_limits<int>::max())) {
    const std::string size = std::to_string(png.width) + "x" + std::to_string(png.height);
    png_image_free(&png);
    throw ImageError("PNG decode: " + size + " exceeds the limit of " + std::to_string(maxPixels) + " pixels");
  }
  png.format = PNG_FORMAT_RGBA;
  ImageRgba8 image(static_cast<int>(png.width), static_cast<int>(png.height));
  if (!png_image_finish_read(&png, nullptr, image.pixels.data(), 0, nullptr)) {
    const std::string message = pngMessage(png);
    png_image_free(&png);
    throw ImageError("PNG decode: corrupt data: " + message);
  }
  png_image_free(&png);
  return image;
}

}  // namespace unveil

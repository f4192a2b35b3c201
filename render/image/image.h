// RGBA8 images and their PNG / JPEG encodings (libpng, libjpeg-turbo's TurboJPEG API).
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <stdexcept>
#include <vector>

namespace unveil {

// Row-major RGBA8, top row first, no padding.
struct ImageRgba8 {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;

  ImageRgba8() = default;
  ImageRgba8(int w, int h) : width(w), height(h), pixels(static_cast<std::size_t>(w) * h * 4, 0) {}
  std::uint8_t* at(int x, int y) { return pixels.data() + (static_cast<std::size_t>(y) * width + x) * 4; }
  const std::uint8_t* at(int x, int y) const { return pixels.data() + (static_cast<std::size_t>(y) * width + x) * 4; }
};

class ImageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class ImageFormat { kJpeg, kPng };

enum class ChromaSubsampling { k444, k422, k420 };

struct JpegSettings {
  static constexpr int kDefaultQuality = 85;
  int quality = kDefaultQuality;  // 1..100
  ChromaSubsampling subsampling = ChromaSubsampling::k420;
};

// Encodes RGBA8 frames to JPEG, reusing one TurboJPEG handle and one output buffer across frames.
// Not thread-safe: one encoder per thread.
class JpegEncoder {
 public:
  JpegEncoder();
  ~JpegEncoder();
  JpegEncoder(const JpegEncoder&) = delete;
  JpegEncoder& operator=(const JpegEncoder&) = delete;

  // `rgba` holds height rows of `pitchBytes` (>= width * 4) bytes.
  std::vector<std::uint8_t> encode(const std::uint8_t* rgba, int width, int height, int pitchBytes,
                                   const JpegSettings& settings);
  std::vector<std::uint8_t> encode(const ImageRgba8& image, const JpegSettings& settings) {
    return encode(image.pixels.data(), image.width, image.height, image.width * 4, settings);
  }

 private:
  void* handle_ = nullptr;  // tjhandle
};

// Decoders exist for tests and for uploads; they refuse images larger than maxPixels.
constexpr std::uint64_t kDefaultMaxDecodePixels = 64ull << 20;
ImageRgba8 decodeJpeg(std::span<const std::uint8_t> bytes, std::uint64_t maxPixels = kDefaultMaxDecodePixels);
std::vector<std::uint8_t> encodePng(const ImageRgba8& image);
ImageRgba8 decodePng(std::span<const std::uint8_t> bytes, std::uint64_t maxPixels = kDefaultMaxDecodePixels);

// The format a file's extension names (.png, .jpg, .jpeg); throws ImageError for any other.
ImageFormat imageFormatForPath(const std::filesystem::path& path);
// Writes PNG or JPEG by the file's extension.
void writeImageFile(const std::filesystem::path& path, const ImageRgba8& image, const JpegSettings& jpeg = {});
// Writes already encoded bytes; throws ImageError when the file cannot be written.
void writeFileBytes(const std::filesystem::path& path, std::span<const std::uint8_t> bytes);
ImageRgba8 readImageFile(const std::filesystem::path& path);

// Peak signal-to-noise ratio over RGB in dB (infinity for identical images); sizes must match.
double psnrRgb(const ImageRgba8& a, const ImageRgba8& b);

}  // namespace unveil

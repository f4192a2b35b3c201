// Image files by extension or signature, and the PSNR used to compare renders.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <string>
#include <system_error>

#include "render/image/image.h"

namespace unveil {

namespace {

// Larger image files than this are not renders or uploads this server deals with.
constexpr std::uint64_t kMaxImageFileBytes = 512ull << 20;

std::string lowercaseExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

}  // namespace

ImageFormat imageFormatForPath(const std::filesystem::path& path) {
  const std::string ext = lowercaseExtension(path);
  if (ext == ".png") return ImageFormat::kPng;
  if (ext == ".jpg" || ext == ".jpeg") return ImageFormat::kJpeg;
  throw ImageError(path.string() + ": unsupported image extension '" + ext + "' (use .png, .jpg or .jpeg)");
}

void writeImageFile(const std::filesystem::path& path, const ImageRgba8& image, const JpegSettings& jpeg) {
  std::vector<std::uint8_t> bytes;
  if (imageFormatForPath(path) == ImageFormat::kPng) {
    bytes = encodePng(image);
  } else {
    if (image.pixels.size() != static_cast<std::size_t>(std::max(image.width, 0)) * std::max(image.height, 0) * 4) {
      throw ImageError(path.string() + ": pixel buffer does not match the image size");
    }
    JpegEncoder encoder;
    bytes = encoder.encode(image, jpeg);
  }
  writeFileBytes(path, bytes);
}

void writeFileBytes(const std::filesystem::path& path, std::span<const std::uint8_t> bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw ImageError(path.string() + ": cannot open for writing");
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) throw ImageError(path.string() + ": write failed");
}

ImageRgba8 readImageFile(const std::filesystem::path& path) {
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw ImageError(path.string() + ": cannot read: " + ec.message());
  if (size > kMaxImageFileBytes) throw ImageError(path.string() + ": image file is too large");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ImageError(path.string() + ": cannot open for reading");
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size));
  if (static_cast<std::uintmax_t>(in.gcount()) != size) throw ImageError(path.string() + ": read failed");
  static constexpr std::uint8_t kPngSignature[] = {0x89, 'P', 'N', 'G'};
  try {
    if (bytes.size() >= 4 && std::equal(std::begin(kPngSignature), std::end(kPngSignature), bytes.begin())) {
      return decodePng(bytes);
    }
    if (bytes.size() >= 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 && bytes[2] == 0xFF) return decodeJpeg(bytes);
  } catch (const ImageError& e) {
    throw ImageError(path.string() + ": " + e.what());
  }
  throw ImageError(path.string() + ": neither a PNG nor a JPEG file");
}

double psnrRgb(const ImageRgba8& a, const ImageRgba8& b) {
  if (a.width != b.width || a.height != b.height) {
    throw ImageError("PSNR: image sizes differ (" + std::to_string(a.width) + "x" + std::to_string(a.height) +
                     " vs " + std::to_string(b.width) + "x" + std::to_string(b.height) + ")");
  }
  const std::size_t expected = static_cast<std::size_t>(std::max(a.width, 0)) * std::max(a.height, 0) * 4;
  if (expected == 0) throw ImageError("PSNR: images are empty");
  if (a.pixels.size() != expected || b.pixels.size() != expected) {
    throw ImageError("PSNR: pixel buffers do not match the image size");
  }
  std::uint64_t sumSquares = 0;
  for (std::size_t i = 0; i < expected; i += 4) {
    for (std::size_t c = 0; c < 3; ++c) {
      const int d = static_cast<int>(a.pixels[i + c]) - static_cast<int>(b.pixels[i + c]);
      sumSquares += static_cast<std::uint64_t>(d * d);
    }
  }
  if (sumSquares == 0) return std::numeric_limits<double>::infinity();
  const double mse = static_cast<double>(sumSquares) / static_cast<double>(expected / 4 * 3);
  return 10.0 * std::log10(255.0 * 255.0 / mse);
}

}  // namespace unveil

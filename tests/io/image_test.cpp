// PNG and JPEG codecs: exact and lossy round trips, encoder reuse, argument checks, damaged and oversized input.
#include <gtest/gtest.h>
#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "render/image/image.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::ScratchDir;

ImageRgba8 gradient(int width, int height) {
  ImageRgba8 image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      std::uint8_t* p = image.at(x, y);
      p[0] = static_cast<std::uint8_t>(255 * x / std::max(width - 1, 1));
      p[1] = static_cast<std::uint8_t>(255 * y / std::max(height - 1, 1));
      p[2] = static_cast<std::uint8_t>(128 + 100 * std::sin(0.05 * (x + y)));
      p[3] = 255;
    }
  return image;
}

ImageRgba8 noise(int width, int height, unsigned seed) {
  ImageRgba8 image(width, height);
  std::mt19937 rng(seed);
  for (auto& v : image.pixels) v = static_cast<std::uint8_t>(rng() & 0xFF);
  return image;
}

template <typename F>
void expectImageError(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "expected an ImageError mentioning '" << needle << "'";
  } catch (const ImageError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(PngCodec, RoundTripIsBitExact) {
  for (const auto& [w, h] : {std::pair{1, 1}, std::pair{17, 5}, std::pair{256, 128}}) {
    const ImageRgba8 image = noise(w, h, static_cast<unsigned>(w * 31 + h));
    const auto png = encodePng(image);
    ASSERT_GT(png.size(), 8u);
    EXPECT_EQ(png[1], 'P');
    const ImageRgba8 back = decodePng(png);
    EXPECT_EQ(back.width, w);
    EXPECT_EQ(back.height, h);
    EXPECT_EQ(back.pixels, image.pixels);
  }
}

TEST(PngCodec, RejectsCorruptTruncatedAndOversizedData) {
  const auto png = encodePng(gradient(64, 64));
  expectImageError([&] { decodePng(std::vector<std::uint8_t>{}); }, "no data");
  expectImageError([&] { decodePng(std::vector<std::uint8_t>(500, 0x33)); }, "PNG decode");
  expectImageError([&] { decodePng(std::span(png).first(png.size() / 2)); }, "PNG decode");
  auto flipped = png;
  flipped[flipped.size() / 2] ^= 0xFF;  // inside the image data: CRC or inflate error
  expectImageError([&] { decodePng(flipped); }, "PNG decode");
  expectImageError([&] { decodePng(png, 1000); }, "exceeds the limit of 1000 pixels");

  expectImageError([&] { encodePng(ImageRgba8()); }, "empty");
  ImageRgba8 wrong(4, 4);
  wrong.pixels.resize(10);
  expectImageError([&] { encodePng(wrong); }, "pixel buffer");
}

// A valid PNG header that claims 100000 x 100000 pixels: refused from the header alone.
TEST(PngCodec, RefusesHugeDimensionsBeforeDecoding) {
  std::vector<std::uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  const auto chunk = [&](const char* type, const std::vector<std::uint8_t>& data) {
    const auto be32 = [&](std::uint32_t v) {
      for (int s = 24; s >= 0; s -= 8) png.push_back(static_cast<std::uint8_t>(v >> s));
    };
    be32(static_cast<std::uint32_t>(data.size()));
    const std::size_t start = png.size();
    png.insert(png.end(), type, type + 4);
    png.insert(png.end(), data.begin(), data.end());
    be32(static_cast<std::uint32_t>(crc32(0, png.data() + start, static_cast<uInt>(png.size() - start))));
  };
  const std::uint32_t side = 100000;
  std::vector<std::uint8_t> ihdr;
  for (int i = 0; i < 2; ++i)
    for (int s = 24; s >= 0; s -= 8) ihdr.push_back(static_cast<std::uint8_t>(side >> s));
  ihdr.insert(ihdr.end(), {8, 6, 0, 0, 0});
  chunk("IHDR", ihdr);
  chunk("IDAT", {0x78, 0x9C, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01});
  chunk("IEND", {});
  expectImageError([&] { decodePng(png); }, "100000x100000 exceeds the limit");
}

TEST(JpegCodec, QualityNinetyFiveGradientKeepsDetail) {
  JpegEncoder encoder;
  const ImageRgba8 image = gradient(320, 200);
  JpegSettings settings;
  settings.quality = 95;
  for (auto subsampling : {ChromaSubsampling::k444, ChromaSubsampling::k422, ChromaSubsampling::k420}) {
    settings.subsampling = subsampling;
    const auto jpeg = encoder.encode(image, settings);
    ASSERT_GT(jpeg.size(), 100u);
    EXPECT_EQ(jpeg[0], 0xFF);
    EXPECT_EQ(jpeg[1], 0xD8);
    const ImageRgba8 back = decodeJpeg(jpeg);
    EXPECT_EQ(back.width, 320);
    EXPECT_EQ(back.height, 200);
    EXPECT_GT(psnrRgb(image, back), 35.0);
  }
  // Lower quality is smaller and less faithful.
  settings.subsampling = ChromaSubsampling::k420;
  settings.quality = 20;
  const auto low = encoder.encode(noise(320, 200, 3), settings);
  settings.quality = 95;
  const auto high = encoder.encode(noise(320, 200, 3), settings);
  EXPECT_LT(low.size(), high.size());
}

TEST(JpegCodec, OneEncoderServesFramesOfDifferentSizes) {
  JpegEncoder encoder;
  JpegSettings settings;
  settings.quality = 90;
  const std::pair<int, int> sizes[] = {{64, 48}, {640, 480}, {33, 17}, {1, 1}, {640, 480}, {1000, 3}};
  for (const auto& [w, h] : sizes) {
    const ImageRgba8 image = gradient(w, h);
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    const ImageRgba8 back = decodeJpeg(encoder.encode(image, settings));
    ASSERT_EQ(back.width, w);
    ASSERT_EQ(back.height, h);
    if (w > 8 && h > 8) {
      EXPECT_GT(psnrRgb(image, back), 30.0);
    }
  }
}

TEST(JpegCodec, HonoursRowPitch) {
  JpegEncoder encoder;
  const ImageRgba8 image = gradient(50, 40);
  const int pitch = 50 * 4 + 24;
  std::vector<std::uint8_t> padded(static_cast<std::size_t>(pitch) * 40, 0xCD);
  for (int y = 0; y < 40; ++y) {
    std::copy(image.at(0, y), image.at(0, y) + 200, padded.begin() + static_cast<std::ptrdiff_t>(y) * pitch);
  }
  JpegSettings settings;
  settings.quality = 95;
  EXPECT_EQ(encoder.encode(padded.data(), 50, 40, pitch, settings), encoder.encode(image, settings));
}

TEST(JpegCodec, ValidatesArguments) {
  JpegEncoder encoder;
  const ImageRgba8 image = gradient(8, 8);
  JpegSettings settings;
  expectImageError([&] { encoder.encode(image.pixels.data(), 0, 8, 32, settings); }, "image size");
  expectImageError([&] { encoder.encode(image.pixels.data(), 8, -1, 32, settings); }, "image size");
  expectImageError([&] { encoder.encode(image.pixels.data(), 8, 8, 31, settings); }, "pitch");
  expectImageError([&] { encoder.encode(nullptr, 8, 8, 32, settings); }, "no pixels");
  settings.quality = 0;
  expectImageError([&] { encoder.encode(image, settings); }, "quality");
  settings.quality = 101;
  expectImageError([&] { encoder.encode(image, settings); }, "quality");
  settings.quality = 100;
  EXPECT_NO_THROW(encoder.encode(image, settings));  // the encoder is still usable after errors
}

TEST(JpegCodec, RejectsCorruptTruncatedAndOversizedData) {
  JpegEncoder encoder;
  const auto jpeg = encoder.encode(noise(128, 96, 7), JpegSettings{});
  expectImageError([&] { decodeJpeg(std::vector<std::uint8_t>{}); }, "no data");
  expectImageError([&] { decodeJpeg(std::vector<std::uint8_t>(400, 0x11)); }, "JPEG decode");
  expectImageError([&] { decodeJpeg(std::span(jpeg).first(jpeg.size() / 2)); }, "JPEG decode");
  auto damaged = jpeg;
  for (std::size_t i = damaged.size() / 2; i < damaged.size() / 2 + 64; ++i) damaged[i] = 0xFF;
  expectImageError([&] { decodeJpeg(damaged); }, "JPEG decode");
  expectImageError([&] { decodeJpeg(jpeg, 128 * 96 - 1); }, "exceeds the limit");
  EXPECT_EQ(decodeJpeg(jpeg, 128 * 96).width, 128);
}

TEST(ImageFiles, WriteAndReadByExtension) {
  ScratchDir dir;
  const ImageRgba8 image = noise(40, 30, 11);
  writeImageFile(dir / "a.png", image);
  EXPECT_EQ(readImageFile(dir / "a.png").pixels, image.pixels);
  const ImageRgba8 smooth = gradient(40, 30);
  JpegSettings settings;
  settings.quality = 95;
  writeImageFile(dir / "b.JPG", smooth, settings);
  const ImageRgba8 back = readImageFile(dir / "b.JPG");
  EXPECT_EQ(back.width, 40);
  EXPECT_GT(psnrRgb(smooth, back), 35.0);
  expectImageError([&] { writeImageFile(dir / "c.bmp", image); }, "unsupported image extension");
  test::writeText(dir / "d.png", "not an image at all");
  expectImageError([&] { readImageFile(dir / "d.png"); }, "d.png");
  expectImageError([&] { readImageFile(dir / "missing.png"); }, "missing.png");
}

TEST(Psnr, MeasuresRgbDifferences) {
  const ImageRgba8 a = gradient(16, 16);
  EXPECT_EQ(psnrRgb(a, a), std::numeric_limits<double>::infinity());
  ImageRgba8 b = a;
  for (std::size_t i = 0; i < b.pixels.size(); i += 4) {
    b.pixels[i] = static_cast<std::uint8_t>(a.pixels[i] ^ 1);  // off by one in red only
    b.pixels[i + 3] = 0;                                         // alpha is ignored
  }
  EXPECT_NEAR(psnrRgb(a, b), 10.0 * std::log10(255.0 * 255.0 * 3.0), 1e-9);
  expectImageError([&] { psnrRgb(a, gradient(16, 15)); }, "sizes differ");
}

}  // namespace
}  // namespace unveil

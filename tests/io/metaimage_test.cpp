// MetaImage loader: .mhd + .raw/.zraw and .mha files built from known arrays, and malformed headers.
#include <gtest/gtest.h>
#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::ScratchDir;
using test::writeBytes;
using test::writeText;

constexpr int kNx = 5, kNy = 4, kNz = 3;

std::vector<std::int16_t> knownArray() {
  std::vector<std::int16_t> v(kNx * kNy * kNz);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = static_cast<std::int16_t>(static_cast<int>(i) * 53 - 1024);
  return v;
}

std::vector<std::uint8_t> bytesOfKnown(bool bigEndian = false) {
  const auto values = knownArray();
  std::vector<std::uint8_t> out(values.size() * 2);
  std::memcpy(out.data(), values.data(), out.size());
  if (bigEndian) {
    for (std::size_t i = 0; i < out.size(); i += 2) std::swap(out[i], out[i + 1]);
  }
  return out;
}

std::vector<std::uint8_t> zlibBytes(const std::vector<std::uint8_t>& data) {
  uLongf bound = compressBound(static_cast<uLong>(data.size()));
  std::vector<std::uint8_t> out(bound);
  EXPECT_EQ(compress2(out.data(), &bound, data.data(), static_cast<uLong>(data.size()), 9), Z_OK);
  out.resize(bound);
  return out;
}

std::string header(const std::string& extra, const std::string& dataFile, const std::string& type = "MET_SHORT") {
  return "ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\nElementSpacing = 0.7 0.8 2.5\nElementType = " + type +
         "\n" + extra + "ElementDataFile = " + dataFile + "\n";
}

void expectKnown(const Volume& volume) {
  ASSERT_EQ(volume.dims().x, kNx);
  ASSERT_EQ(volume.dims().y, kNy);
  ASSERT_EQ(volume.dims().z, kNz);
  EXPECT_EQ(volume.type(), VoxelType::kFloat32);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 0.7f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 0.8f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 2.5f);
  const auto values = knownArray();
  for (int z = 0; z < kNz; ++z)
    for (int y = 0; y < kNy; ++y)
      for (int x = 0; x < kNx; ++x) {
        EXPECT_EQ(volume.rawAt(x, y, z), static_cast<float>(values[static_cast<std::size_t>((z * kNy + y) * kNx + x)]));
      }
  EXPECT_EQ(volume.valueMin(), -1024.f);
  EXPECT_EQ(volume.provenance.format, "metaimage");
  EXPECT_EQ(volume.provenance.originalType, "int16");
}

TEST(MetaImageLoader, ReadsHeaderWithRawFile) {
  ScratchDir dir;
  writeText(dir / "ct.mhd", header("BinaryData = True\nBinaryDataByteOrderMSB = False\n", "ct.raw"));
  writeBytes(dir / "ct.raw", bytesOfKnown());
  const Volume volume = loadVolume(dir / "ct.mhd");
  expectKnown(volume);
  EXPECT_EQ(volume.provenance.source, (dir / "ct.mhd").string());
}

TEST(MetaImageLoader, ReadsCompressedAndBigEndianAndSingleFile) {
  ScratchDir dir;
  const auto packed = zlibBytes(bytesOfKnown());
  writeText(dir / "z.mhd", header("CompressedData = True\nCompressedDataSize = " + std::to_string(packed.size()) + "\n",
                                  "z.zraw"));
  writeBytes(dir / "z.zraw", packed);
  expectKnown(loadVolume(dir / "z.mhd"));

  // Without CompressedDataSize the rest of the file is the stream.
  writeText(dir / "z2.mhd", header("CompressedData = True\n", "z.zraw"));
  expectKnown(loadVolume(dir / "z2.mhd"));

  writeText(dir / "be.mhd", header("BinaryDataByteOrderMSB = True\n", "be.raw"));
  writeBytes(dir / "be.raw", bytesOfKnown(true));
  expectKnown(loadVolume(dir / "be.mhd"));

  std::string single = header("", "LOCAL");
  const auto data = bytesOfKnown();
  single.append(data.begin(), data.end());
  writeText(dir / "one.mha", single);
  expectKnown(loadVolume(dir / "one.mha"));

  std::string singleZ = header("CompressedData = True\nCompressedDataSize = " + std::to_string(packed.size()) + "\n",
                               "LOCAL");
  singleZ.append(packed.begin(), packed.end());
  writeText(dir / "onez.mha", singleZ);
  expectKnown(loadVolume(dir / "onez.mha"));
}

TEST(MetaImageLoader, ReadsOtherElementTypes) {
  ScratchDir dir;
  std::vector<std::uint8_t> u8(kNx * kNy * kNz);
  for (std::size_t i = 0; i < u8.size(); ++i) u8[i] = static_cast<std::uint8_t>(i * 4);
  writeText(dir / "u8.mhd", header("", "u8.raw", "MET_UCHAR"));
  writeBytes(dir / "u8.raw", u8);
  const Volume a = loadVolume(dir / "u8.mhd");
  EXPECT_EQ(a.type(), VoxelType::kUint8);
  EXPECT_EQ(a.rawAt(4, 3, 2), 236.f);

  std::vector<double> f64(kNx * kNy * kNz);
  for (std::size_t i = 0; i < f64.size(); ++i) f64[i] = static_cast<double>(i) * 0.25;
  writeText(dir / "f64.mhd", header("", "f64.raw", "MET_DOUBLE"));
  writeBytes(dir / "f64.raw", f64.data(), f64.size() * sizeof(double));
  const Volume b = loadVolume(dir / "f64.mhd");
  EXPECT_EQ(b.type(), VoxelType::kFloat32);
  EXPECT_EQ(b.rawAt(1, 0, 1), 5.25f);
  EXPECT_EQ(b.provenance.originalType, "float64");

  std::vector<std::uint16_t> u16(kNx * kNy * kNz, 1234);
  writeText(dir / "u16.mhd", header("", "u16.raw", "MET_USHORT"));
  writeBytes(dir / "u16.raw", u16.data(), u16.size() * 2);
  EXPECT_EQ(loadVolume(dir / "u16.mhd").type(), VoxelType::kUint16);

  std::vector<float> f32(kNx * kNy * kNz, -7.5f);
  writeText(dir / "f32.mhd", header("", "f32.raw", "MET_FLOAT"));
  writeBytes(dir / "f32.raw", f32.data(), f32.size() * 4);
  EXPECT_EQ(loadVolume(dir / "f32.mhd").rawAt(2, 2, 2), -7.5f);
}

TEST(MetaImageLoader, RejectsMalformedHeaders) {
  ScratchDir dir;
  writeBytes(dir / "ct.raw", bytesOfKnown());
  const auto load = [&](const std::string& text) {
    writeText(dir / "bad.mhd", text);
    return loadVolume(dir / "bad.mhd");
  };
  expectVolumeError([&] { load("ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"); },
                    {"bad.mhd", "no ElementDataFile"});
  expectVolumeError([&] { load(header("", "../ct.raw")); }, {"beside the header"});
  expectVolumeError([&] { load(header("", "/etc/passwd")); }, {"beside the header"});
  expectVolumeError([&] { load(header("", "slice%03d.raw 1 3 1")); }, {"not supported"});
  expectVolumeError([&] { load(header("", "missing.raw")); }, {"missing.raw", "file not found"});
  expectVolumeError([&] { load(header("", "ct.raw", "MET_FLOAT_ARRAY")); }, {"unsupported ElementType"});
  expectVolumeError([&] { load("ObjectType = Mesh\n" + header("", "ct.raw").substr(19)); }, {"is not Image"});
  expectVolumeError([&] { load("NDims = 4\nDimSize = 5 4 3 1\nElementType = MET_SHORT\nElementDataFile = ct.raw\n"); },
                    {"NDims"});
  expectVolumeError(
      [&] { load("NDims = 3\nDimSize = 5 4\nElementType = MET_SHORT\nElementDataFile = ct.raw\n"); }, {"DimSize"});
  expectVolumeError(
      [&] { load("NDims = 3\nDimSize = 5 4 x\nElementType = MET_SHORT\nElementDataFile = ct.raw\n"); },
      {"bad number"});
  expectVolumeError(
      [&] { load("NDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_SHORT\nElementDataFile = ct.raw\n"); },
      {"outside [1, 8192]"});
  expectVolumeError(
      [&] { load("NDims = 3\nDimSize = 8000 8000 8000\nElementType = MET_SHORT\nElementDataFile = ct.raw\n"); },
      {"bad.mhd"});
  expectVolumeError([&] { load(header("ElementNumberOfChannels = 3\n", "ct.raw")); }, {"ElementNumberOfChannels"});
  expectVolumeError([&] { load(header("BinaryData = False\n", "ct.raw")); }, {"ASCII"});
  expectVolumeError([&] { load("NDims = 3\nNDims = 3\n"); }, {"appears twice"});
  expectVolumeError([&] { load("\x01\x02 garbage"); }, {"not a MetaImage header"});
}

TEST(MetaImageLoader, RejectsTruncatedAndOversizedData) {
  ScratchDir dir;
  auto data = bytesOfKnown();
  data.pop_back();
  writeBytes(dir / "short.raw", data);
  writeText(dir / "short.mhd", header("", "short.raw"));
  expectVolumeError([&] { loadVolume(dir / "short.mhd"); }, {"short.raw", "truncated"});

  data = bytesOfKnown();
  data.push_back(0);
  writeBytes(dir / "long.raw", data);
  writeText(dir / "long.mhd", header("", "long.raw"));
  expectVolumeError([&] { loadVolume(dir / "long.mhd"); }, {"1 bytes more"});

  std::string single = header("", "LOCAL");
  single.append(40, 'x');
  writeText(dir / "cut.mha", single);
  expectVolumeError([&] { loadVolume(dir / "cut.mha"); }, {"cut.mha", "truncated"});

  auto packed = zlibBytes(bytesOfKnown());
  packed.resize(packed.size() - 4);
  writeBytes(dir / "cut.zraw", packed);
  writeText(dir / "cutz.mhd", header("CompressedData = True\n", "cut.zraw"));
  expectVolumeError([&] { loadVolume(dir / "cutz.mhd"); }, {"truncated"});

  writeText(dir / "size.mhd", header("CompressedData = True\nCompressedDataSize = 99999\n", "cut.zraw"));
  expectVolumeError([&] { loadVolume(dir / "size.mhd"); }, {"CompressedDataSize"});
}

TEST(MetaImageLoader, BoundsAZlibBomb) {
  ScratchDir dir;
  // The header claims 5x4x3 shorts (120 bytes); the stream inflates to 32 MiB.
  const auto bomb = test::gzipZeros(32u << 20);
  writeBytes(dir / "bomb.zraw", bomb);
  writeText(dir / "bomb.mhd", header("CompressedData = True\n", "bomb.zraw"));
  expectVolumeError([&] { loadVolume(dir / "bomb.mhd"); }, {"more than the expected 120 bytes"});
  // A header that claims a huge volume from a few bytes is refused before inflating.
  writeBytes(dir / "tiny.zraw", zlibBytes({0, 0, 0}));
  writeText(dir / "huge.mhd",
            "NDims = 3\nDimSize = 2048 2048 256\nElementType = MET_UCHAR\nCompressedData = True\n"
            "ElementDataFile = tiny.zraw\n");
  expectVolumeError([&] { loadVolume(dir / "huge.mhd"); }, {"expansion ratio"});
}

}  // namespace
}  // namespace unveil

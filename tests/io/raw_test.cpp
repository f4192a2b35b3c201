// Raw + JSON sidecar loader: round trips through both file names, a real volume re-packed as raw, hostile sidecars.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::readBytes;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;
using test::writeText;

std::vector<std::uint8_t> bigEndianUint16(const std::vector<std::uint16_t>& values) {
  std::vector<std::uint8_t> bytes;
  for (std::uint16_t v : values) {
    bytes.push_back(static_cast<std::uint8_t>(v >> 8));
    bytes.push_back(static_cast<std::uint8_t>(v & 0xFF));
  }
  return bytes;
}

TEST(RawLoader, LoadsBigEndianUint16ThroughEitherPath) {
  ScratchDir dir;
  std::vector<std::uint16_t> values(4 * 3 * 2);
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = static_cast<std::uint16_t>(1000 + i * 2500);
  std::vector<std::uint8_t> file(16, 0xAB);  // header bytes skipped by byteOffset
  const auto data = bigEndianUint16(values);
  file.insert(file.end(), data.begin(), data.end());
  writeBytes(dir / "ct.raw", file);
  writeText(dir / "ct.raw.json",
            R"({"dims": [4, 3, 2], "type": "uint16", "spacing": [0.5, 0.75, 2.5], "endian": "big",
                "byteOffset": 16, "valueRange": [0, 4095]})");
  for (const auto& path : {dir / "ct.raw", dir / "ct.raw.json"}) {
    const Volume volume = loadRawWithSidecar(path);
    ASSERT_EQ(volume.type(), VoxelType::kUint16);
    EXPECT_EQ(volume.dims().x, 4);
    EXPECT_EQ(volume.dims().y, 3);
    EXPECT_EQ(volume.dims().z, 2);
    EXPECT_FLOAT_EQ(volume.spacingMm().x, 0.5f);
    EXPECT_FLOAT_EQ(volume.spacingMm().y, 0.75f);
    EXPECT_FLOAT_EQ(volume.spacingMm().z, 2.5f);
    EXPECT_EQ(volume.valueMin(), 0.f);
    EXPECT_EQ(volume.valueMax(), 4095.f);
    EXPECT_EQ(volume.provenance.format, "raw");
    EXPECT_EQ(volume.provenance.source, (dir / "ct.raw").string());
    for (int z = 0; z < 2; ++z)
      for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 4; ++x) {
          EXPECT_EQ(volume.rawAt(x, y, z), static_cast<float>(values[static_cast<std::size_t>((z * 3 + y) * 4 + x)]));
        }
  }
}

TEST(RawLoader, PlainJsonSidecarNameAndSignedData) {
  ScratchDir dir;
  const std::vector<std::int16_t> values = {-1024, -1, 0, 1, 300, 3071, -500, 12};
  std::vector<std::uint8_t> bytes(values.size() * 2);
  std::memcpy(bytes.data(), values.data(), bytes.size());
  writeBytes(dir / "head.raw", bytes);
  writeText(dir / "head.json", R"({"type": "int16", "dims": [2, 2, 2]})");
  for (const auto& path : {dir / "head.raw", dir / "head.json"}) {
    const Volume volume = loadRawWithSidecar(path);
    ASSERT_EQ(volume.type(), VoxelType::kFloat32);
    EXPECT_EQ(volume.provenance.originalType, "int16");
    EXPECT_FLOAT_EQ(volume.spacingMm().x, 1.f);
    EXPECT_EQ(volume.rawAt(0, 0, 0), -1024.f);
    EXPECT_EQ(volume.rawAt(1, 1, 0), 1.f);
    EXPECT_EQ(volume.rawAt(0, 1, 1), -500.f);
    EXPECT_EQ(volume.valueMin(), -1024.f);
    EXPECT_EQ(volume.valueMax(), 3071.f);
  }
}

TEST(RawLoader, MatchesTheNrrdLoaderOnTheToothVolume) {
  ScratchDir dir;
  const auto tooth = readBytes(sharedData("ct/vtk-js-datasets/tooth.nrrd"));
  const std::size_t voxels = 103u * 94u * 161u;
  ASSERT_GT(tooth.size(), voxels);
  writeBytes(dir / "tooth.raw", std::vector<std::uint8_t>(tooth.end() - static_cast<std::ptrdiff_t>(voxels), tooth.end()));
  writeText(dir / "tooth.raw.json", R"({"dims": [103, 94, 161], "type": "uint8", "spacing": [1, 1, 1]})");
  const Volume raw = loadRawWithSidecar(dir / "tooth.raw");
  const Volume nrrd = loadNrrd(sharedData("ct/vtk-js-datasets/tooth.nrrd"));
  ASSERT_EQ(raw.memoryBytes(), nrrd.memoryBytes());
  EXPECT_TRUE(std::equal(raw.bytes().begin(), raw.bytes().end(), nrrd.bytes().begin()));
  EXPECT_EQ(raw.valueMin(), nrrd.valueMin());
  EXPECT_EQ(raw.valueMax(), nrrd.valueMax());
}

TEST(RawLoader, LoadsFloat32) {
  ScratchDir dir;
  const std::vector<float> values = {0.f, 0.5f, -2.f, 7.25f, 1e-3f, 3.f, 4.f, 100.f};
  writeBytes(dir / "f.raw", values.data(), values.size() * sizeof(float));
  writeText(dir / "f.raw.json", R"({"dims": [8, 1, 1], "type": "float32", "endian": "little"})");
  const Volume volume = loadRawWithSidecar(dir / "f.raw");
  for (int x = 0; x < 8; ++x) EXPECT_EQ(volume.rawAt(x, 0, 0), values[static_cast<std::size_t>(x)]);
  EXPECT_EQ(volume.valueMin(), -2.f);
  EXPECT_EQ(volume.valueMax(), 100.f);
}

class RawSidecarErrors : public ::testing::Test {
 protected:
  void SetUp() override { writeBytes(dir_ / "v.raw", std::vector<std::uint8_t>(8, 3)); }
  void expectSidecarError(const std::string& json, std::initializer_list<std::string> needles) {
    writeText(dir_ / "v.raw.json", json);
    expectVolumeError([&] { loadRawWithSidecar(dir_ / "v.raw"); }, needles);
  }
  ScratchDir dir_;
};

TEST_F(RawSidecarErrors, RejectsSizeMismatch) {
  expectSidecarError(R"({"dims": [2, 2, 3], "type": "uint8"})", {"v.raw", "truncated"});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint16"})", {"truncated"});
  expectSidecarError(R"({"dims": [2, 2, 1], "type": "uint8", "byteOffset": 1})", {"has 3 trailing bytes"});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "byteOffset": 9})", {"truncated"});
  expectSidecarError(R"({"dims": [1, 1, 1], "type": "uint8", "byteOffset": 18446744073709551615})", {"truncated"});
  writeText(dir_ / "v.raw.json", R"({"dims": [2, 2, 2], "type": "uint8"})");
  EXPECT_NO_THROW(loadRawWithSidecar(dir_ / "v.raw"));
}

TEST_F(RawSidecarErrors, RejectsUnknownAndMissingKeys) {
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "colour": "red"})", {"v.raw.json", "unknown sidecar key \"colour\""});
  expectSidecarError(R"({"type": "uint8"})", {"missing the required key \"dims\""});
  expectSidecarError(R"({"dims": [2, 2, 2]})", {"missing the required key \"type\""});
  expectSidecarError(R"({"dims": [2, 2], "type": "uint8"})", {"\"dims\""});
  expectSidecarError(R"({"dims": [2, 2, 2.5], "type": "uint8"})", {"\"dims\""});
  expectSidecarError(R"({"dims": [2, -2, 2], "type": "uint8"})", {"\"dims\""});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "rgb24"})", {"\"type\""});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "spacing": [1, 0, 1]})", {"\"spacing\""});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "endian": "middle"})", {"\"endian\""});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "byteOffset": -1})", {"\"byteOffset\""});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "valueRange": [5, 5]})", {"\"valueRange\""});
  expectSidecarError(R"([1, 2, 3])", {"JSON object"});
  expectSidecarError(R"({"dims": [2, 2, 2], "type": )", {"not valid JSON"});
}

TEST_F(RawSidecarErrors, RejectsAbsurdDimensions) {
  expectSidecarError(R"({"dims": [100000, 100000, 100000], "type": "float32"})", {"100000", "limit of 8192"});
  expectSidecarError(R"({"dims": [8000, 8000, 8000], "type": "float32"})", {"size limit"});
  expectSidecarError(R"({"dims": [1e300, 2, 2], "type": "uint8"})", {"\"dims\""});
}

TEST_F(RawSidecarErrors, RejectsDeepNestingButNotBracketsInStrings) {
  std::string deep = R"({"dims": [2, 2, 2], "type": "uint8", "x": )";
  for (int i = 0; i < 17; ++i) deep += "[";
  for (int i = 0; i < 17; ++i) deep += "]";
  deep += "}";
  expectSidecarError(deep, {"nested deeper than 16 levels"});
  // The same brackets inside a string are text, not nesting: the error is about the unknown key instead.
  expectSidecarError(R"({"dims": [2, 2, 2], "type": "uint8", "[[[[[[[[[[[[[[[[[[[[\"{{{{{{{{{{{{{{{{{{{": 1})",
                     {"unknown sidecar key"});
  std::string hostile;
  for (int i = 0; i < 100000; ++i) hostile += "[";
  expectSidecarError(hostile, {"nested deeper"});
}

TEST_F(RawSidecarErrors, RejectsMissingSidecarAndOversizedSidecar) {
  writeBytes(dir_ / "lonely.raw", std::vector<std::uint8_t>(8, 3));
  expectVolumeError([&] { loadRawWithSidecar(dir_ / "lonely.raw"); }, {"lonely.raw", "no JSON sidecar"});
  writeText(dir_ / "orphan.json", R"({"dims": [2, 2, 2], "type": "uint8"})");
  expectVolumeError([&] { loadRawWithSidecar(dir_ / "orphan.json"); }, {"orphan.json", "no raw data file"});
  writeText(dir_ / "v.raw.json", R"({"dims": [2, 2, 2], "type": "uint8"})" + std::string(4000, ' '));
  LoadOptions options;
  options.maxHeaderBytes = 1000;
  expectVolumeError([&] { loadRawWithSidecar(dir_ / "v.raw", options); }, {"more than the limit of 1000"});
}

}  // namespace
}  // namespace unveil

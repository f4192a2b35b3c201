// NRRD loader: the real tooth and headsq volumes checked against their bytes, synthetic variants, hostile files.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::gzipBytes;
using test::readBytes;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;
using test::writeText;

// Bytes of `values` in the given byte order.
template <typename T>
std::vector<std::uint8_t> encodeValues(const std::vector<T>& values, bool bigEndian) {
  std::vector<std::uint8_t> bytes(values.size() * sizeof(T));
  std::memcpy(bytes.data(), values.data(), bytes.size());
  if (bigEndian != (std::endian::native == std::endian::big)) {
    for (std::size_t i = 0; i < values.size(); ++i) {
      std::reverse(bytes.begin() + static_cast<std::ptrdiff_t>(i * sizeof(T)),
                   bytes.begin() + static_cast<std::ptrdiff_t>((i + 1) * sizeof(T)));
    }
  }
  return bytes;
}

std::vector<std::uint8_t> concat(const std::string& header, const std::vector<std::uint8_t>& data) {
  std::vector<std::uint8_t> out(header.begin(), header.end());
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

// 200 MB of zeros, gzip-compressed once for all the bomb tests (about 200 KB).
const std::vector<std::uint8_t>& zeroBomb() {
  static const std::vector<std::uint8_t> bomb = test::gzipZeros(200ull * 1000 * 1000);
  return bomb;
}

TEST(NrrdLoader, LoadsToothWithAttachedHeader) {
  const auto path = sharedData("ct/vtk-js-datasets/tooth.nrrd");
  const auto bytes = readBytes(path);
  const std::string start(bytes.begin(), bytes.begin() + 1024);
  const std::size_t blank = start.find("\n\n");
  ASSERT_NE(blank, std::string::npos);
  const std::size_t offset = blank + 2;
  const int nx = 103, ny = 94, nz = 161;
  ASSERT_EQ(bytes.size() - offset, static_cast<std::size_t>(nx) * ny * nz);

  const Volume volume = loadNrrd(path);
  EXPECT_EQ(volume.type(), VoxelType::kUint8);
  EXPECT_EQ(volume.dims().x, nx);
  EXPECT_EQ(volume.dims().y, ny);
  EXPECT_EQ(volume.dims().z, nz);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 1.f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 1.f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 1.f);
  EXPECT_EQ(volume.provenance.format, "nrrd");
  EXPECT_EQ(volume.provenance.originalType, "uint8");
  EXPECT_EQ(volume.provenance.source, path.string());

  const int probes[][3] = {{0, 0, 0}, {51, 47, 80}, {102, 93, 160}, {10, 80, 33}, {90, 5, 120}, {60, 60, 60}};
  for (const auto& p : probes) {
    const std::size_t i = offset + (static_cast<std::size_t>(p[2]) * ny + p[1]) * nx + p[0];
    EXPECT_EQ(volume.rawAt(p[0], p[1], p[2]), static_cast<float>(bytes[i])) << p[0] << "," << p[1] << "," << p[2];
  }
  const auto [lo, hi] = std::minmax_element(bytes.begin() + static_cast<std::ptrdiff_t>(offset), bytes.end());
  EXPECT_EQ(volume.valueMin(), static_cast<float>(*lo));
  EXPECT_EQ(volume.valueMax(), static_cast<float>(*hi));
}

TEST(NrrdLoader, LoadsHeadsqFromDetachedSlices) {
  const auto path = sharedData("ct/headsq_quarter/quarter.nhdr");
  const Volume volume = loadNrrd(path);
  ASSERT_EQ(volume.type(), VoxelType::kFloat32);
  EXPECT_EQ(volume.dims().x, 64);
  EXPECT_EQ(volume.dims().y, 64);
  EXPECT_EQ(volume.dims().z, 93);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 3.2f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 3.2f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 1.5f);
  EXPECT_EQ(volume.provenance.originalType, "int16");

  // quarter.N holds slice z = N - 1 as 64x64 little-endian int16.
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (int z = 0; z < 93; ++z) {
    const auto slice = readBytes(sharedData("ct/headsq_quarter/quarter." + std::to_string(z + 1)));
    ASSERT_EQ(slice.size(), 64u * 64u * 2u);
    for (int y = 0; y < 64; ++y) {
      for (int x = 0; x < 64; ++x) {
        const std::size_t i = (static_cast<std::size_t>(y) * 64 + x) * 2;
        const auto value = static_cast<std::int16_t>(slice[i] | (slice[i + 1] << 8));
        lo = std::min(lo, static_cast<float>(value));
        hi = std::max(hi, static_cast<float>(value));
        if ((x * 7 + y * 3 + z) % 97 == 0) {
          ASSERT_EQ(volume.rawAt(x, y, z), static_cast<float>(value)) << x << "," << y << "," << z;
        }
      }
    }
  }
  EXPECT_EQ(volume.valueMin(), lo);
  EXPECT_EQ(volume.valueMax(), hi);
  EXPECT_GT(hi, 1000.f);  // bone is there
}

TEST(NrrdLoader, ReadsGzipBigEndianUint16WithByteSkip) {
  ScratchDir dir;
  std::vector<std::uint16_t> values(5 * 4 * 3);
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = static_cast<std::uint16_t>(i * 1000 + 7);
  std::vector<std::uint8_t> payload = {1, 2, 3, 4, 5, 6};  // skipped after decompression
  const auto data = encodeValues(values, true);
  payload.insert(payload.end(), data.begin(), data.end());
  const std::string header =
      "NRRD0005\n# a comment\ncontent: test\ndimension: 3\ntype: unsigned short\nsizes: 5 4 3\n"
      "spacings: 0.5 0.25 2\nendian: big\nencoding: gzip\nbyte skip: 6\nkinds: domain domain domain\n\n";
  writeBytes(dir / "v.nrrd", concat(header, gzipBytes(payload)));
  const Volume volume = loadNrrd(dir / "v.nrrd");
  ASSERT_EQ(volume.type(), VoxelType::kUint16);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 0.5f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 0.25f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 2.f);
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 5; ++x) {
        EXPECT_EQ(volume.rawAt(x, y, z), static_cast<float>(values[static_cast<std::size_t>((z * 4 + y) * 5 + x)]));
      }
  EXPECT_EQ(volume.valueMin(), 7.f);
  EXPECT_EQ(volume.valueMax(), 59007.f);
  EXPECT_EQ(volume.provenance.originalType, "uint16");
}

template <typename T>
void checkConversion(const std::string& typeName, const std::vector<T>& values, bool bigEndian) {
  ScratchDir dir;
  ASSERT_EQ(values.size(), 8u);
  writeBytes(dir / "v.raw", encodeValues(values, bigEndian));
  writeText(dir / "v.nhdr", "NRRD0004\ntype: " + typeName + "\ndimension: 3\nsizes: 2 2 2\nendian: " +
                                (bigEndian ? "big" : "little") + "\nencoding: raw\ndata file: v.raw\n");
  const Volume volume = loadNrrd(dir / "v.nhdr");
  ASSERT_EQ(volume.type(), VoxelType::kFloat32) << typeName;
  for (int i = 0; i < 8; ++i) {
    EXPECT_FLOAT_EQ(volume.rawAt(i & 1, (i >> 1) & 1, i >> 2), static_cast<float>(values[static_cast<std::size_t>(i)]))
        << typeName << " voxel " << i;
  }
}

TEST(NrrdLoader, ConvertsOtherTypesToFloat32) {
  checkConversion<std::int8_t>("signed char", {-128, -1, 0, 1, 2, 3, 100, 127}, false);
  checkConversion<std::int16_t>("short", {-32768, -1000, -1, 0, 1, 500, 1200, 32767}, true);
  checkConversion<std::int16_t>("int16", {-5, -4, -3, -2, -1, 0, 1, 2}, false);
  checkConversion<std::int32_t>("int", {-2000000, -1, 0, 1, 70000, 123456, 7, 9}, true);
  checkConversion<std::uint32_t>("uint32", {0, 1, 2, 4000000000u, 70000, 5, 6, 7}, false);
  checkConversion<float>("float", {-1.5f, 0.f, 0.25f, 3.75f, 1e6f, -2e-3f, 8.f, 9.f}, true);
  checkConversion<double>("double", {-1.5, 0.0, 0.25, 3.75, 1e6, -2e-3, 8.0, 9.0}, false);
}

TEST(NrrdLoader, SpacingFromSpaceDirectionsAndUnits) {
  ScratchDir dir;
  writeBytes(dir / "v.raw", std::vector<std::uint8_t>(24, 9));
  writeText(dir / "v.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 3 4\nspace: right-anterior-superior\n"
            "space directions: (0,2,0) (1.5, 0, 0) (0,0,-3)\nencoding: raw\ndata file: v.raw\n");
  const Volume volume = loadNrrd(dir / "v.nhdr");
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 2.f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 1.5f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 3.f);

  writeText(dir / "m.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 3 4\nspace dimension: 3\n"
            "space directions: (0.001,0,0) (0,0.002,0) (0,0,0.003)\nspace units: \"m\" \"m\" \"m\"\n"
            "encoding: raw\ndata file: v.raw\n");
  const Volume metres = loadNrrd(dir / "m.nhdr");
  EXPECT_FLOAT_EQ(metres.spacingMm().x, 1.f);
  EXPECT_FLOAT_EQ(metres.spacingMm().y, 2.f);
  EXPECT_FLOAT_EQ(metres.spacingMm().z, 3.f);
}

TEST(NrrdLoader, DropsLeadingChannelAxisOfSizeOne) {
  ScratchDir dir;
  std::vector<std::uint8_t> data(3 * 4 * 5);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<std::uint8_t>(i);
  writeBytes(dir / "v.nrrd",
             concat("NRRD0004\ntype: uint8\ndimension: 4\nsizes: 1 3 4 5\nspacings: nan 1 2 3\nencoding: raw\n\n", data));
  const Volume volume = loadNrrd(dir / "v.nrrd");
  EXPECT_EQ(volume.dims().x, 3);
  EXPECT_EQ(volume.dims().y, 4);
  EXPECT_EQ(volume.dims().z, 5);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 2.f);
  EXPECT_EQ(volume.rawAt(2, 3, 4), 59.f);
}

TEST(NrrdLoader, PatternDataFilesWithWidthAndNegativeStep) {
  ScratchDir dir;
  // s003 is slice 0, s002 slice 1, s001 slice 2.
  for (int n = 1; n <= 3; ++n) {
    writeBytes(dir / ("s00" + std::to_string(n) + ".raw"), std::vector<std::uint8_t>(4, static_cast<std::uint8_t>(n * 10)));
  }
  writeText(dir / "v.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 3\nencoding: raw\ndata file: s%03d.raw 3 1 -1 2\n");
  const Volume volume = loadNrrd(dir / "v.nhdr");
  EXPECT_EQ(volume.rawAt(0, 0, 0), 30.f);
  EXPECT_EQ(volume.rawAt(1, 1, 1), 20.f);
  EXPECT_EQ(volume.rawAt(1, 0, 2), 10.f);
}

TEST(NrrdLoader, ListDataFilesWithLineSkip) {
  ScratchDir dir;
  const std::vector<std::int16_t> a = {1, 2, 3, 4}, b = {-5, -6, -7, -8};
  writeBytes(dir / "a.bin", concat("first line\nsecond line\n", encodeValues(a, false)));
  writeBytes(dir / "b.bin", concat("x\n\n", encodeValues(b, false)));
  writeText(dir / "v.nhdr",
            "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\nline skip: 2\n"
            "data file: LIST\na.bin\nb.bin\n");
  const Volume volume = loadNrrd(dir / "v.nhdr");
  EXPECT_EQ(volume.rawAt(1, 1, 0), 4.f);
  EXPECT_EQ(volume.rawAt(0, 0, 1), -5.f);
  EXPECT_EQ(volume.rawAt(1, 1, 1), -8.f);
}

TEST(NrrdLoader, ByteSkipMinusOneReadsTheLastBytes) {
  ScratchDir dir;
  std::vector<std::uint8_t> data(100, 0xEE);
  for (int i = 0; i < 8; ++i) data.push_back(static_cast<std::uint8_t>(i + 1));
  writeBytes(dir / "v.raw", data);
  writeText(dir / "v.nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nbyte skip: -1\n"
                            "data file: v.raw\n");
  const Volume volume = loadNrrd(dir / "v.nhdr");
  EXPECT_EQ(volume.rawAt(0, 0, 0), 1.f);
  EXPECT_EQ(volume.rawAt(1, 1, 1), 8.f);
}

// --- malformed and hostile headers ---

void writeAttached(const std::filesystem::path& path, const std::string& fields, std::size_t dataBytes) {
  writeBytes(path, concat("NRRD0004\n" + fields + "\n", std::vector<std::uint8_t>(dataBytes, 1)));
}

TEST(NrrdLoader, RejectsTruncatedData) {
  ScratchDir dir;
  const auto tooth = readBytes(sharedData("ct/vtk-js-datasets/tooth.nrrd"));
  writeBytes(dir / "cut.nrrd", std::vector<std::uint8_t>(tooth.begin(), tooth.begin() + 500000));
  expectVolumeError([&] { loadNrrd(dir / "cut.nrrd"); }, {"cut.nrrd", "truncated"});

  writeBytes(dir / "short.raw", std::vector<std::uint8_t>(7, 0));
  writeText(dir / "v.nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: short.raw\n");
  expectVolumeError([&] { loadNrrd(dir / "v.nhdr"); }, {"short.raw", "truncated"});
}

TEST(NrrdLoader, RejectsWrongSizes) {
  ScratchDir dir;
  writeAttached(dir / "a.nrrd", "type: uchar\ndimension: 3\nsizes: 4 4\nencoding: raw\n", 64);
  expectVolumeError([&] { loadNrrd(dir / "a.nrrd"); }, {"a.nrrd", "'sizes' has 2 entries"});
  writeAttached(dir / "b.nrrd", "type: uchar\ndimension: 3\nsizes: 4 0 4\nencoding: raw\n", 64);
  expectVolumeError([&] { loadNrrd(dir / "b.nrrd"); }, {"must be positive"});
  writeAttached(dir / "c.nrrd", "type: uchar\ndimension: 3\nsizes: 4 x 4\nencoding: raw\n", 64);
  expectVolumeError([&] { loadNrrd(dir / "c.nrrd"); }, {"non-integer"});
  writeAttached(dir / "d.nrrd", "type: uchar\ndimension: 2\nsizes: 8 8\nencoding: raw\n", 64);
  expectVolumeError([&] { loadNrrd(dir / "d.nrrd"); }, {"dimension 2"});
}

TEST(NrrdLoader, RejectsAbsurdDimensionsBeforeAllocating) {
  ScratchDir dir;
  writeAttached(dir / "huge.nrrd", "type: float\ndimension: 3\nsizes: 100000 100000 100000\nendian: little\nencoding: raw\n", 16);
  expectVolumeError([&] { loadNrrd(dir / "huge.nrrd"); }, {"huge.nrrd", "100000", "limit of 8192"});
  // Each axis within the per-axis limit, the product far beyond the byte limit.
  writeAttached(dir / "big.nrrd", "type: float\ndimension: 3\nsizes: 8000 8000 8000\nendian: little\nencoding: raw\n", 16);
  expectVolumeError([&] { loadNrrd(dir / "big.nrrd"); }, {"big.nrrd", "size limit"});
  // Products that overflow 64 bits when the per-axis limit is lifted.
  LoadOptions loose;
  loose.limits.maxDimension = std::numeric_limits<int>::max();
  writeAttached(dir / "wrap.nrrd", "type: double\ndimension: 3\nsizes: 2147483647 2147483647 2147483647\nendian: little\nencoding: raw\n", 16);
  expectVolumeError([&] { loadNrrd(dir / "wrap.nrrd", loose); }, {"size limit"});
}

TEST(NrrdLoader, RejectsMissingFields) {
  ScratchDir dir;
  const std::string full[] = {"type: uchar", "dimension: 3", "sizes: 2 2 2", "encoding: raw"};
  const std::string names[] = {"type", "dimension", "sizes", "encoding"};
  for (int skip = 0; skip < 4; ++skip) {
    std::string fields;
    for (int i = 0; i < 4; ++i) {
      if (i != skip) fields += full[i] + "\n";
    }
    writeAttached(dir / "m.nrrd", fields, 8);
    expectVolumeError([&] { loadNrrd(dir / "m.nrrd"); }, {"missing required field '" + names[skip] + "'"});
  }
  writeAttached(dir / "e.nrrd", "type: short\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n", 16);
  expectVolumeError([&] { loadNrrd(dir / "e.nrrd"); }, {"missing field 'endian'"});
}

TEST(NrrdLoader, RejectsUnknownEncodingTypeAndMagic) {
  ScratchDir dir;
  writeAttached(dir / "enc.nrrd", "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\n", 8);
  expectVolumeError([&] { loadNrrd(dir / "enc.nrrd"); }, {"enc.nrrd", "unsupported encoding 'bzip2'"});
  writeAttached(dir / "type.nrrd", "type: block\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n", 8);
  expectVolumeError([&] { loadNrrd(dir / "type.nrrd"); }, {"unsupported type 'block'"});
  writeText(dir / "magic.nrrd", "PNRRD\ntype: uchar\n\n");
  expectVolumeError([&] { loadNrrd(dir / "magic.nrrd"); }, {"not a NRRD file"});
  writeAttached(dir / "dup.nrrd", "type: uchar\ntype: short\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n", 8);
  expectVolumeError([&] { loadNrrd(dir / "dup.nrrd"); }, {"appears twice"});
  writeAttached(dir / "skip.nrrd", "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nbyte skip: -5\n", 8);
  expectVolumeError([&] { loadNrrd(dir / "skip.nrrd"); }, {"'byte skip'"});
  writeAttached(dir / "line.nrrd", "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding raw\n", 8);
  expectVolumeError([&] { loadNrrd(dir / "line.nrrd"); }, {"not a 'field: description' line"});
}

TEST(NrrdLoader, RejectsOverlongHeader) {
  ScratchDir dir;
  std::string fields = "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";
  for (int i = 0; i < 100; ++i) fields += "# padding padding padding padding\n";
  writeAttached(dir / "long.nrrd", fields, 8);
  LoadOptions options;
  options.maxHeaderBytes = 1024;
  expectVolumeError([&] { loadNrrd(dir / "long.nrrd", options); }, {"long.nrrd", "longer than the limit of 1024"});
  EXPECT_NO_THROW(loadNrrd(dir / "long.nrrd"));  // the default limit is far larger
}

TEST(NrrdLoader, RejectsDataFilesOutsideTheHeaderFolder) {
  ScratchDir dir;
  std::filesystem::create_directories(dir / "sub");
  writeBytes(dir / "outside.raw", std::vector<std::uint8_t>(8, 1));
  const std::string base = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";
  for (const std::string name : {"../outside.raw", "/etc/passwd", "a/../../outside.raw", "../s%d.raw 1 2 1"}) {
    writeText(dir / "sub" / "v.nhdr", base + "data file: " + name + "\n");
    expectVolumeError([&] { loadNrrd(dir / "sub" / "v.nhdr"); }, {"escapes the header's folder"});
  }
  writeText(dir / "sub" / "l.nhdr", base + "data file: LIST\nok.raw\n../outside.raw\n");
  expectVolumeError([&] { loadNrrd(dir / "sub" / "l.nhdr"); }, {"'../outside.raw' escapes"});
  writeText(dir / "sub" / "missing.nhdr", base + "data file: nowhere.raw\n");
  expectVolumeError([&] { loadNrrd(dir / "sub" / "missing.nhdr"); }, {"nowhere.raw", "file not found"});
}

TEST(NrrdLoader, RejectsMismatchedFileCounts) {
  ScratchDir dir;
  for (int n = 1; n <= 3; ++n) writeBytes(dir / ("s" + std::to_string(n)), std::vector<std::uint8_t>(4, 1));
  writeText(dir / "v.nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 4\nencoding: raw\ndata file: s%d 1 3 1\n");
  expectVolumeError([&] { loadNrrd(dir / "v.nhdr"); }, {"3 data files"});
  writeText(dir / "w.nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 3\nencoding: raw\ndata file: s%d 1 3 0\n");
  expectVolumeError([&] { loadNrrd(dir / "w.nhdr"); }, {"step 0"});
  writeText(dir / "x.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 3\nencoding: raw\ndata file: s%d 1 9000000000000000000 1\n");
  expectVolumeError([&] { loadNrrd(dir / "x.nhdr"); }, {"more files than the volume has slices"});
}

TEST(NrrdLoader, RejectsGzipBombClaimingSmallSizes) {
  ScratchDir dir;
  writeBytes(dir / "bomb.nrrd", concat("NRRD0004\ntype: uchar\ndimension: 3\nsizes: 10 10 10\nencoding: gzip\n\n", zeroBomb()));
  expectVolumeError([&] { loadNrrd(dir / "bomb.nrrd"); }, {"bomb.nrrd", "more than the expected 1000 bytes"});
}

TEST(NrrdLoader, RejectsGzipBombOverTheByteLimit) {
  ScratchDir dir;
  writeBytes(dir / "bomb.nrrd",
             concat("NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1000 1000 200\nencoding: gzip\n\n", zeroBomb()));
  LoadOptions options;
  options.limits.maxBytes = 16 << 20;
  expectVolumeError([&] { loadNrrd(dir / "bomb.nrrd", options); }, {"bomb.nrrd", "size limit of 16777216"});
}

TEST(NrrdLoader, RejectsGzipOverTheExpansionRatio) {
  ScratchDir dir;
  writeBytes(dir / "bomb.nrrd",
             concat("NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1000 1000 200\nencoding: gzip\n\n", zeroBomb()));
  LoadOptions options;
  options.maxExpansionRatio = 100;
  expectVolumeError([&] { loadNrrd(dir / "bomb.nrrd", options); }, {"bomb.nrrd", "expansion ratio of 100"});
}

TEST(NrrdLoader, RejectsTruncatedCorruptAndOverlongGzip) {
  ScratchDir dir;
  std::vector<std::uint8_t> data(4096);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<std::uint8_t>((i * 7919) >> 3);
  const auto gz = gzipBytes(data);
  const std::string header = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 16 16 16\nencoding: gz\n\n";

  writeBytes(dir / "ok.nrrd", concat(header, gz));
  EXPECT_EQ(loadNrrd(dir / "ok.nrrd").rawAt(5, 3, 2), static_cast<float>(data[(2 * 16 + 3) * 16 + 5]));

  writeBytes(dir / "cut.nrrd", concat(header, std::vector<std::uint8_t>(gz.begin(), gz.begin() + static_cast<std::ptrdiff_t>(gz.size() / 2))));
  expectVolumeError([&] { loadNrrd(dir / "cut.nrrd"); }, {"cut.nrrd", "truncated"});
  // Everything decoded but the stream's end (and its checksum) missing.
  writeBytes(dir / "tail.nrrd", concat(header, std::vector<std::uint8_t>(gz.begin(), gz.end() - 4)));
  expectVolumeError([&] { loadNrrd(dir / "tail.nrrd"); }, {"truncated"});

  auto garbage = gz;
  for (std::size_t i = 10; i < garbage.size(); i += 3) garbage[i] = static_cast<std::uint8_t>(garbage[i] ^ 0x5A);
  writeBytes(dir / "bad.nrrd", concat(header, garbage));
  expectVolumeError([&] { loadNrrd(dir / "bad.nrrd"); }, {"bad.nrrd", "gzip"});

  writeBytes(dir / "junk.nrrd", concat(header, std::vector<std::uint8_t>(300, 0x42)));
  expectVolumeError([&] { loadNrrd(dir / "junk.nrrd"); }, {"corrupt gzip data"});

  // A second gzip member after the expected bytes decodes to more data.
  auto twice = gz;
  const auto extra = gzipBytes(std::vector<std::uint8_t>(10, 1));
  twice.insert(twice.end(), extra.begin(), extra.end());
  writeBytes(dir / "two.nrrd", concat(header, twice));
  expectVolumeError([&] { loadNrrd(dir / "two.nrrd"); }, {"more than the expected 4096 bytes"});
}

}  // namespace
}  // namespace unveil

// NIfTI-1 loader: small .nii and .nii.gz files built here (both byte orders, scaling) and malformed headers.
#include <gtest/gtest.h>

#include <algorithm>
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

struct NiftiSpec {
  std::int16_t dims[4] = {3, 4, 3, 2};
  std::int16_t datatype = 4;
  std::int16_t bitpix = 16;
  float pixdim[3] = {0.5f, 0.75f, 2.f};
  float voxOffset = 352.f;
  float slope = 0.f, intercept = 0.f;
  bool bigEndian = false;
  const char* magic = "n+1";
};

template <typename T>
void put(std::vector<std::uint8_t>& out, std::size_t at, T value, bool bigEndian) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  if (bigEndian) std::reverse(b, b + sizeof(T));
  std::copy(b, b + sizeof(T), out.begin() + static_cast<std::ptrdiff_t>(at));
}

// Header, 4 bytes of extension flags, then the samples (given little endian; swapped for big-endian files).
std::vector<std::uint8_t> buildNifti(const NiftiSpec& spec, std::vector<std::uint8_t> samples, std::size_t sampleBytes) {
  std::vector<std::uint8_t> out(352, 0);
  put<std::int32_t>(out, 0, 348, spec.bigEndian);
  for (std::size_t i = 0; i < 4; ++i) put<std::int16_t>(out, 40 + 2 * i, spec.dims[i], spec.bigEndian);
  put<std::int16_t>(out, 70, spec.datatype, spec.bigEndian);
  put<std::int16_t>(out, 72, spec.bitpix, spec.bigEndian);
  for (std::size_t i = 0; i < 3; ++i) put<float>(out, 80 + 4 * i, spec.pixdim[i], spec.bigEndian);
  put<float>(out, 108, spec.voxOffset, spec.bigEndian);
  put<float>(out, 112, spec.slope, spec.bigEndian);
  put<float>(out, 116, spec.intercept, spec.bigEndian);
  std::memcpy(out.data() + 344, spec.magic, std::strlen(spec.magic) + 1);
  if (spec.bigEndian) {
    for (std::size_t i = 0; i + sampleBytes <= samples.size(); i += sampleBytes) {
      std::reverse(samples.begin() + static_cast<std::ptrdiff_t>(i),
                   samples.begin() + static_cast<std::ptrdiff_t>(i + sampleBytes));
    }
  }
  out.insert(out.end(), samples.begin(), samples.end());
  return out;
}

std::vector<std::uint8_t> int16Samples() {
  std::vector<std::int16_t> values(24);
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = static_cast<std::int16_t>(static_cast<int>(i) * 91 - 1000);
  std::vector<std::uint8_t> bytes(values.size() * 2);
  std::memcpy(bytes.data(), values.data(), bytes.size());
  return bytes;
}

void expectInt16Volume(const Volume& volume, float slope = 1.f, float intercept = 0.f) {
  ASSERT_EQ(volume.dims().x, 4);
  ASSERT_EQ(volume.dims().y, 3);
  ASSERT_EQ(volume.dims().z, 2);
  EXPECT_EQ(volume.type(), VoxelType::kFloat32);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 0.5f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 0.75f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 2.f);
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 4; ++x) {
        const int i = (z * 3 + y) * 4 + x;
        EXPECT_FLOAT_EQ(volume.rawAt(x, y, z), static_cast<float>(i * 91 - 1000) * slope + intercept);
      }
  EXPECT_EQ(volume.provenance.format, "nifti");
  EXPECT_EQ(volume.provenance.originalType, "int16");
}

TEST(NiftiLoader, ReadsBothByteOrdersAndGzip) {
  ScratchDir dir;
  NiftiSpec spec;
  writeBytes(dir / "le.nii", buildNifti(spec, int16Samples(), 2));
  expectInt16Volume(loadVolume(dir / "le.nii"));
  spec.bigEndian = true;
  writeBytes(dir / "be.nii", buildNifti(spec, int16Samples(), 2));
  expectInt16Volume(loadVolume(dir / "be.nii"));
  writeBytes(dir / "be.nii.gz", test::gzipBytes(buildNifti(spec, int16Samples(), 2)));
  expectInt16Volume(loadVolume(dir / "be.nii.gz"));
}

TEST(NiftiLoader, AppliesScalingAndKeepsOtherTypes) {
  ScratchDir dir;
  NiftiSpec spec;
  spec.slope = 0.5f;
  spec.intercept = -3.f;
  writeBytes(dir / "s.nii", buildNifti(spec, int16Samples(), 2));
  expectInt16Volume(loadVolume(dir / "s.nii"), 0.5f, -3.f);

  NiftiSpec u8;
  u8.datatype = 2;
  u8.bitpix = 8;
  std::vector<std::uint8_t> bytes(24);
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<std::uint8_t>(i * 10);
  writeBytes(dir / "u8.nii", buildNifti(u8, bytes, 1));
  const Volume a = loadVolume(dir / "u8.nii");
  EXPECT_EQ(a.type(), VoxelType::kUint8);
  EXPECT_EQ(a.rawAt(3, 2, 1), 230.f);

  NiftiSpec u16 = u8;
  u16.datatype = 512;
  u16.bitpix = 16;
  std::vector<std::uint16_t> words(24, 4000);
  std::vector<std::uint8_t> wordBytes(48);
  std::memcpy(wordBytes.data(), words.data(), 48);
  writeBytes(dir / "u16.nii", buildNifti(u16, wordBytes, 2));
  EXPECT_EQ(loadVolume(dir / "u16.nii").type(), VoxelType::kUint16);

  NiftiSpec f64 = u8;
  f64.datatype = 64;
  f64.bitpix = 64;
  std::vector<double> doubles(24, -2.25);
  std::vector<std::uint8_t> doubleBytes(24 * 8);
  std::memcpy(doubleBytes.data(), doubles.data(), doubleBytes.size());
  writeBytes(dir / "f64.nii", buildNifti(f64, doubleBytes, 8));
  const Volume b = loadVolume(dir / "f64.nii");
  EXPECT_EQ(b.rawAt(1, 1, 1), -2.25f);
  EXPECT_EQ(b.provenance.originalType, "float64");
}

TEST(NiftiLoader, RejectsMalformedFiles) {
  ScratchDir dir;
  const auto write = [&](const NiftiSpec& spec, const std::string& name = "bad.nii") {
    writeBytes(dir / name, buildNifti(spec, int16Samples(), 2));
    return dir / name;
  };
  NiftiSpec spec;
  spec.magic = "ni1";
  expectVolumeError([&] { loadVolume(write(spec)); }, {"bad.nii", "'ni1'"});
  spec = {};
  spec.magic = "xyz";
  expectVolumeError([&] { loadVolume(write(spec)); }, {"magic"});
  spec = {};
  spec.datatype = 128;  // RGB
  spec.bitpix = 24;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"unsupported datatype 128"});
  spec = {};
  spec.bitpix = 8;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"bitpix"});
  spec = {};
  spec.dims[1] = 30000;
  spec.dims[2] = 30000;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"bad.nii", "8192"});
  spec = {};
  spec.dims[1] = -4;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"not positive"});
  spec = {};
  spec.voxOffset = 10.f;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"vox_offset"});
  spec = {};
  spec.voxOffset = 4000.f;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"truncated"});
  spec = {};
  spec.dims[0] = 9;
  expectVolumeError([&] { loadVolume(write(spec)); }, {"dim[0]"});

  writeBytes(dir / "tiny.nii", std::vector<std::uint8_t>(100, 0));
  expectVolumeError([&] { loadVolume(dir / "tiny.nii"); }, {"tiny.nii", "truncated"});
  writeBytes(dir / "zero.nii", std::vector<std::uint8_t>(400, 0));
  expectVolumeError([&] { loadVolume(dir / "zero.nii"); }, {"sizeof_hdr"});

  auto file = buildNifti({}, int16Samples(), 2);
  file.resize(file.size() - 3);
  writeBytes(dir / "cut.nii", file);
  expectVolumeError([&] { loadVolume(dir / "cut.nii"); }, {"cut.nii", "truncated"});
  writeBytes(dir / "cut.nii.gz", test::gzipBytes(file));
  expectVolumeError([&] { loadVolume(dir / "cut.nii.gz"); }, {"cut.nii.gz", "truncated"});
  // A gzip bomb: a valid header that claims 24 voxels, followed by 32 MiB of zeros.
  auto big = buildNifti({}, int16Samples(), 2);
  big.resize(big.size() + (32u << 20), 0);
  writeBytes(dir / "bomb.nii.gz", test::gzipBytes(big));
  expectVolumeError([&] { loadVolume(dir / "bomb.nii.gz"); }, {"more than the expected"});
}

// Found by fuzzing: scaling that makes every voxel the same large value (7.9e28) left an empty value range, since
// v + 1 == v in float; the histogram then divided by zero. A constant volume now always gets a non-empty range.
TEST(NiftiLoader, ConstantLargeValuesStillGetARange) {
  ScratchDir dir;
  NiftiSpec spec;
  spec.slope = 0.68f;
  spec.intercept = 7.9e28f;
  std::vector<std::uint8_t> samples(4 * 3 * 2 * 2);
  for (std::size_t i = 0; i < samples.size(); ++i) samples[i] = static_cast<std::uint8_t>(i % 7);
  writeBytes(dir / "constant.nii", buildNifti(spec, samples, 2));
  const Volume volume = loadVolume(dir / "constant.nii");
  EXPECT_EQ(volume.rawAt(0, 0, 0), 7.9e28f);
  EXPECT_GT(volume.valueMax(), volume.valueMin());
  const auto bins = volumeHistogram(volume, 64);
  std::uint64_t counted = 0;
  for (const auto n : bins) counted += n;
  EXPECT_EQ(counted, volume.voxelCount());
  EXPECT_EQ(bins.front(), volume.voxelCount());
}

// Values spanning nearly the whole float range: the histogram's arithmetic must not overflow to a NaN bin (the
// sanitizer build turns the old float arithmetic's NaN-to-integer conversion into a failure).
TEST(NiftiLoader, HistogramOfTheWholeFloatRange) {
  ScratchDir dir;
  NiftiSpec spec;
  spec.datatype = 16;
  spec.bitpix = 32;
  const float values[] = {-3.3e38f, 3.3e38f, 0.f, 1.f};
  std::vector<std::uint8_t> samples(4 * 3 * 2 * 4, 0);
  for (std::size_t i = 0; i < 24; ++i) std::memcpy(samples.data() + 4 * i, &values[i % 4], 4);
  writeBytes(dir / "wide.nii", buildNifti(spec, samples, 4));
  const Volume volume = loadVolume(dir / "wide.nii");
  EXPECT_EQ(volume.valueMin(), -3.3e38f);
  EXPECT_EQ(volume.valueMax(), 3.3e38f);
  const auto bins = volumeHistogram(volume, 16);
  EXPECT_EQ(bins.front(), 6u);
  EXPECT_EQ(bins.back(), 6u);
  EXPECT_EQ(bins[8], 12u);
}

}  // namespace
}  // namespace unveil

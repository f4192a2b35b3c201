// Sizes before allocation: files that declare more than they hold, or more than the memory budget allows, are
// refused before the volume (or any buffer of its size) is allocated; the budget hook sees every allocation.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/allocation_probe.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

namespace fs = std::filesystem;
using test::expectVolumeError;
using test::LargestAllocation;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;
using test::writeText;

// Refused loads may allocate headers, names and stream buffers, never anything near the declared sizes.
constexpr std::size_t kSmallAllocation = 2u << 20;

template <typename Load>
void expectRefusedBeforeAllocating(Load&& load, std::initializer_list<std::string> needles) {
  LargestAllocation largest;
  expectVolumeError(load, needles);
  EXPECT_LT(largest.bytes(), kSmallAllocation) << "a refused load allocated " << largest.bytes() << " bytes";
}

std::vector<std::uint8_t> concat(const std::string& header, const std::vector<std::uint8_t>& data) {
  std::vector<std::uint8_t> out(header.begin(), header.end());
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

TEST(LoadSizes, NrrdGzipBeyondTheRatioIsRefusedBeforeAllocating) {
  ScratchDir dir;
  // 64 MiB declared, 1 KiB of gzip: no deflate stream expands that much.
  const auto stream = test::gzipZeros(1 << 20);
  ASSERT_LT(stream.size(), 4096u);
  const std::string header = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 512 512 256\nencoding: gzip\n";
  writeBytes(dir / "attached.nrrd", concat(header + "\n", stream));
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "attached.nrrd"); }, {"attached.nrrd", "expansion ratio"});
  // The same with the data in a file of its own.
  writeText(dir / "detached.nhdr", header + "data file: detached.raw.gz\n");
  writeBytes(dir / "detached.raw.gz", stream);
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "detached.nhdr"); }, {"detached.raw.gz", "expansion ratio"});
}

TEST(LoadSizes, NrrdRawShorterThanDeclaredIsRefusedBeforeAllocating) {
  ScratchDir dir;
  // Line skips used to skip the size check: the volume was allocated before the data ran out.
  writeText(dir / "short.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 512 512 256\nencoding: raw\nline skip: 2\n"
            "data file: short.raw\n");
  writeText(dir / "short.raw", "a header line\nanother\n" + std::string(1000, 'x'));
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "short.nhdr"); }, {"short.raw", "truncated"});
  // A list of files, the last one short.
  writeText(dir / "list.nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1024 1024 2\nencoding: raw\n"
                               "data file: LIST\nfull.raw\nshort.raw\n");
  writeBytes(dir / "full.raw", std::vector<std::uint8_t>(1 << 20, 1));
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "list.nhdr"); }, {"short.raw", "truncated"});
}

TEST(LoadSizes, VtiInlineTextLongerThanItsArrayIsNotRead) {
  ScratchDir dir;
  // Eight voxels of inline base64 followed by 8 MB of more base64: the array cannot need it.
  std::string text =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" "
      "header_type=\"UInt32\">\n<ImageData WholeExtent=\"0 1 0 1 0 1\" Spacing=\"1 1 1\">\n"
      "<Piece Extent=\"0 1 0 1 0 1\">\n<PointData Scalars=\"v\">\n"
      "<DataArray type=\"UInt8\" Name=\"v\" format=\"binary\">";
  text += std::string(8u << 20, 'A');
  text += "</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n";
  writeText(dir / "long.vti", text);
  LoadOptions options;
  options.maxHeaderBytes = 64 * 1024;
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "long.vti", options); }, {"inline data", "run on past"});
}

TEST(LoadSizes, VtiInlineDataPastTheHeaderLimitStillLoads) {
  ScratchDir dir;
  // 16^3 uint8 inline (about 5.5 KB of base64) with a 1 KB header limit: read on past it, as far as needed.
  std::vector<std::uint8_t> payload(4);
  const std::uint32_t count = 16 * 16 * 16;
  std::memcpy(payload.data(), &count, 4);
  for (std::uint32_t i = 0; i < count; ++i) payload.push_back(static_cast<std::uint8_t>(i % 251));
  static const char* kDigits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string base64;
  for (std::size_t i = 0; i < payload.size(); i += 3) {
    const std::uint32_t b0 = payload[i], b1 = i + 1 < payload.size() ? payload[i + 1] : 0u,
                        b2 = i + 2 < payload.size() ? payload[i + 2] : 0u;
    const std::uint32_t bits = (b0 << 16) | (b1 << 8) | b2;
    base64 += kDigits[(bits >> 18) & 63];
    base64 += kDigits[(bits >> 12) & 63];
    base64 += i + 1 < payload.size() ? kDigits[(bits >> 6) & 63] : '=';
    base64 += i + 2 < payload.size() ? kDigits[bits & 63] : '=';
  }
  writeText(dir / "inline.vti",
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n"
            "<ImageData WholeExtent=\"0 15 0 15 0 15\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 15 0 15 0 15\">\n"
            "<PointData Scalars=\"v\">\n<DataArray type=\"UInt8\" Name=\"v\" format=\"binary\">\n" +
                base64 + "\n</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n");
  LoadOptions options;
  options.maxHeaderBytes = 1024;
  const Volume volume = loadVolume(dir / "inline.vti", options);
  EXPECT_EQ(volume.dims().z, 16);
  EXPECT_EQ(volume.rawAt(5, 3, 2), static_cast<float>((2 * 256 + 3 * 16 + 5) % 251));
}

// One small file of each format and the bytes its volume takes.
struct Sample {
  std::string name;
  fs::path path;
  std::uint64_t volumeBytes;
};

std::vector<Sample> samples(const ScratchDir& dir) {
  std::vector<Sample> out;
  out.push_back({"nrrd", sharedData("ct/vtk-js-datasets/tooth.nrrd"), 103ull * 94 * 161});
  out.push_back({"vti", sharedData("ct/vtk-js-datasets/engine.vti"), 256ull * 256 * 128});
  out.push_back({"openvdb", sharedData("vdb/cortex/sphere.vdb"), 0});
  out.push_back({"nrrd-detached", sharedData("ct/headsq_quarter/quarter.nhdr"), 64ull * 64 * 93 * 4});
  writeBytes(dir / "ramp.raw", std::vector<std::uint8_t>(64 * 64 * 64, 9));
  writeText(dir / "ramp.raw.json", R"({"dims": [64, 64, 64], "type": "uint8"})");
  out.push_back({"raw", dir / "ramp.raw", 64ull * 64 * 64});
  writeText(dir / "ramp.mha", "NDims = 3\nDimSize = 64 64 64\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
                                  std::string(64 * 64 * 64, '\x09'));
  out.push_back({"metaimage", dir / "ramp.mha", 64ull * 64 * 64});
  std::string nifti(352, '\0');
  const auto put = [&](std::size_t at, auto value) { std::memcpy(nifti.data() + at, &value, sizeof(value)); };
  put(0, std::int32_t{348});
  const std::int16_t dims[4] = {3, 64, 64, 64};
  for (std::size_t i = 0; i < 4; ++i) put(40 + 2 * i, dims[i]);
  put(70, std::int16_t{2});
  put(72, std::int16_t{8});
  put(108, 352.f);
  std::memcpy(nifti.data() + 344, "n+1", 4);
  writeText(dir / "ramp.nii", nifti + std::string(64 * 64 * 64, '\x09'));
  out.push_back({"nifti", dir / "ramp.nii", 64ull * 64 * 64});
  const fs::path lung = sharedData("ct/lung_ct_cptac-lscc_C3N-00247");
  fs::create_directories(dir / "series");
  for (const char* slice : {"000075.dcm", "000096.dcm", "000038.dcm"}) fs::copy_file(lung / slice, dir / "series" / slice);
  out.push_back({"dicom", dir / "series", 512ull * 512 * 3 * 4});
  return out;
}

TEST(LoadSizes, TheMemoryBudgetRefusesBeforeAllocatingAndTheHookSeesEveryLoad) {
  if (!fs::exists(sharedData("ct/lung_ct_cptac-lscc_C3N-00247/000075.dcm"))) GTEST_SKIP() << "shared data missing";
  ScratchDir dir;
  for (const Sample& sample : samples(dir)) {
    SCOPED_TRACE(sample.name);
    // Within budget: loads, and the hook is asked once, for at least the volume.
    int asked = 0;
    std::uint64_t askedBytes = 0;
    LoadOptions generous;
    generous.memoryBudgetBytes = 1ull << 30;
    generous.reserveMemory = [&](std::uint64_t bytes) {
      ++asked;
      askedBytes = bytes;
      return true;
    };
    const Volume volume = loadVolume(sample.path, generous);
    EXPECT_EQ(asked, 1);
    EXPECT_GE(askedBytes, volume.memoryBytes());
    if (sample.volumeBytes > 0) {
      EXPECT_EQ(volume.memoryBytes(), sample.volumeBytes);
    }

    // One byte short of the volume: refused, naming the budget, before the volume exists and without asking
    // (stream buffers of 64 KiB are allocated; the samples are larger).
    LoadOptions tight;
    tight.memoryBudgetBytes = volume.memoryBytes() - 1;
    tight.reserveMemory = [&](std::uint64_t) {
      ADD_FAILURE() << "asked to reserve memory for a load over the budget";
      return true;
    };
    {
      LargestAllocation largest;
      expectVolumeError([&] { loadVolume(sample.path, tight); },
                        {std::to_string(volume.memoryBytes() - 1) + " bytes of memory left for volumes"});
      EXPECT_LT(largest.bytes(), volume.memoryBytes());
    }

    // The hook may refuse, too (another load took the memory meanwhile).
    LoadOptions refusing;
    refusing.reserveMemory = [](std::uint64_t) { return false; };
    expectVolumeError([&] { loadVolume(sample.path, refusing); }, {"cannot give it now"});
  }
}

TEST(LoadSizes, AnOpenVdbTreeIsBoundedByItsBytesBeforeItIsRead) {
  // Metadata can lie; the file's own size cannot: the tree of a grid is bounded by 40 times its bytes.
  const fs::path sphere = sharedData("vdb/cortex/sphere.vdb");
  const Volume volume = loadVolume(sphere);
  const std::uint64_t bound = 40 * fs::file_size(sphere);
  ASSERT_LT(volume.memoryBytes() * 2, bound);
  LoadOptions options;
  options.memoryBudgetBytes = bound / 2;  // the dense volume fits, the tree's worst case does not
  expectRefusedBeforeAllocating([&] { loadVolume(sphere, options); }, {"may take up to", "memory left for volumes"});
  options.memoryBudgetBytes = bound + volume.memoryBytes();
  EXPECT_EQ(loadVolume(sphere, options).memoryBytes(), volume.memoryBytes());
}

TEST(LoadSizes, GzipFormatsCheckTheRatioBeforeAllocating) {
  ScratchDir dir;
  const auto stream = test::gzipZeros(1 << 20);
  // MetaImage, NIfTI: 64 MiB declared over a 1 KiB stream.
  writeBytes(dir / "big.zraw", stream);
  writeText(dir / "big.mhd", "NDims = 3\nDimSize = 512 512 256\nElementType = MET_UCHAR\nCompressedData = True\n"
                             "ElementDataFile = big.zraw\n");
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "big.mhd"); }, {"expansion ratio"});
  std::vector<std::uint8_t> header(352, 0);
  const auto put = [&](std::size_t at, auto value) { std::memcpy(header.data() + at, &value, sizeof(value)); };
  put(0, std::int32_t{348});
  const std::int16_t dims[4] = {3, 512, 512, 256};
  for (std::size_t i = 0; i < 4; ++i) put(40 + 2 * i, dims[i]);
  put(70, std::int16_t{2});
  put(72, std::int16_t{8});
  put(108, 352.f);
  std::memcpy(header.data() + 344, "n+1", 4);
  writeBytes(dir / "big.nii.gz", test::gzipBytes(header));
  expectRefusedBeforeAllocating([&] { loadVolume(dir / "big.nii.gz"); }, {"expansion ratio"});
}

}  // namespace
}  // namespace unveil

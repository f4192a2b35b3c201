// DICOM series loader: the lung CT series (order, geometry, Hounsfield values) and broken copies of it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/allocation_probe.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::ScratchDir;
using test::sharedData;

const std::filesystem::path& lungFolder() {
  static const std::filesystem::path kFolder = sharedData("ct/lung_ct_cptac-lscc_C3N-00247");
  return kFolder;
}

// Where an element's tag and explicit VR stand in a slice (little endian), found without a DICOM library; the
// size of the bytes when it is not there.
std::size_t elementAt(const std::vector<std::uint8_t>& bytes, std::uint16_t group, std::uint16_t element, const char* vr) {
  const std::uint8_t tag[] = {static_cast<std::uint8_t>(group & 0xff), static_cast<std::uint8_t>(group >> 8),
                              static_cast<std::uint8_t>(element & 0xff), static_cast<std::uint8_t>(element >> 8),
                              static_cast<std::uint8_t>(vr[0]), static_cast<std::uint8_t>(vr[1])};
  return static_cast<std::size_t>(std::search(bytes.begin(), bytes.end(), std::begin(tag), std::end(tag)) - bytes.begin());
}

// The z of ImagePositionPatient (0020,0032), found in the explicit VR little endian bytes without a DICOM library.
double positionZ(const std::vector<std::uint8_t>& bytes) {
  const std::size_t at = elementAt(bytes, 0x0020, 0x0032, "DS");
  EXPECT_LT(at, bytes.size());
  const std::size_t length = bytes[at + 6] | (static_cast<std::size_t>(bytes[at + 7]) << 8);
  const std::string value(bytes.begin() + static_cast<std::ptrdiff_t>(at + 8),
                          bytes.begin() + static_cast<std::ptrdiff_t>(at + 8 + length));
  return std::stod(value.substr(value.rfind('\\') + 1));
}

// The 512x512 uint16 pixels of (7FE0,0010) OW, located by hand.
std::vector<std::uint16_t> pixelsOf(const std::vector<std::uint8_t>& bytes) {
  const std::uint8_t tag[] = {0xe0, 0x7f, 0x10, 0x00, 'O', 'W'};
  const auto it = std::find_end(bytes.begin(), bytes.end(), std::begin(tag), std::end(tag));
  EXPECT_NE(it, bytes.end());
  const std::size_t at = static_cast<std::size_t>(it - bytes.begin()) + 12;
  std::vector<std::uint16_t> pixels(512 * 512);
  EXPECT_EQ(bytes.size() - at, pixels.size() * 2);
  std::memcpy(pixels.data(), bytes.data() + at, pixels.size() * 2);
  return pixels;
}

// Files of the series by z position.
std::map<double, std::filesystem::path> filesByPosition() {
  std::map<double, std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(lungFolder())) {
    files[positionZ(test::readBytes(entry.path()))] = entry.path();
  }
  return files;
}

TEST(DicomLoader, ReadsTheLungSeriesInPositionOrder) {
  const Volume volume = loadVolume(lungFolder());
  EXPECT_EQ(volume.type(), VoxelType::kFloat32);
  ASSERT_EQ(volume.dims().x, 512);
  ASSERT_EQ(volume.dims().y, 512);
  ASSERT_EQ(volume.dims().z, 99);
  EXPECT_NEAR(volume.spacingMm().x, 0.564453125f, 1e-6f);
  EXPECT_NEAR(volume.spacingMm().y, 0.564453125f, 1e-6f);
  EXPECT_NEAR(volume.spacingMm().z, 3.0f, 1e-4f);
  EXPECT_EQ(volume.provenance.format, "dicom");
  EXPECT_EQ(volume.provenance.originalType, "uint16");
  EXPECT_EQ(volume.provenance.source, lungFolder().string());
  // Chest CT in Hounsfield units: air near -1024, bone and contrast up to a few thousand.
  EXPECT_GE(volume.valueMin(), -1100.f);
  EXPECT_LE(volume.valueMin(), -900.f);
  EXPECT_GE(volume.valueMax(), 1000.f);
  EXPECT_LE(volume.valueMax(), 3100.f);

  const auto files = filesByPosition();
  ASSERT_EQ(files.size(), 99u);
  // The names are not in slice order: 000000.dcm is not the lowest slice, so order by name would be wrong.
  EXPECT_NE(files.begin()->second.filename(), "000000.dcm");
  int k = 0;
  for (const auto& [z, file] : files) {
    if (k == 0 || k == 40 || k == 98) {
      const auto pixels = pixelsOf(test::readBytes(file));
      for (std::size_t i = 0; i < pixels.size(); i += 4099) {
        const int x = static_cast<int>(i % 512), y = static_cast<int>(i / 512);
        // RescaleSlope 1, RescaleIntercept -1024 in every file of this series.
        ASSERT_EQ(volume.rawAt(x, y, k), static_cast<float>(pixels[i]) - 1024.f) << file << " voxel " << i;
      }
    }
    ++k;
  }
}

// Copies the `count` lowest slices, leaving out those listed, into `dir`.
void copySlices(const ScratchDir& dir, std::size_t count, const std::vector<std::size_t>& skip = {}) {
  std::size_t k = 0;
  for (const auto& [z, file] : filesByPosition()) {
    if (k >= count) break;
    if (std::find(skip.begin(), skip.end(), k) == skip.end()) {
      std::filesystem::copy_file(file, dir / file.filename().string());
    }
    ++k;
  }
}

TEST(DicomLoader, ReadsASubsetAndFindsTheFolderFormat) {
  ScratchDir dir;
  copySlices(dir, 6);
  EXPECT_EQ(findVolumeFormat(dir.path())->name, "dicom");
  const Volume volume = loadVolume(dir.path());
  EXPECT_EQ(volume.dims().z, 6);
  EXPECT_NEAR(volume.spacingMm().z, 3.0f, 1e-4f);
}

TEST(DicomLoader, RejectsAMissingSliceNamingTheGap) {
  ScratchDir dir;
  copySlices(dir, 10, {5});
  const auto files = filesByPosition();
  auto it = files.begin();
  std::advance(it, 4);
  const std::string before = it->second.filename().string();
  std::advance(it, 2);
  const std::string after = it->second.filename().string();
  expectVolumeError([&] { loadVolume(dir.path()); }, {"uneven slice gap", "6.000 mm", before, after});
}

TEST(DicomLoader, RejectsANonDicomFileAndATruncatedSlice) {
  {
    ScratchDir dir;
    copySlices(dir, 4);
    test::writeText(dir / "zz_notes.dcm", "this is not DICOM");
    expectVolumeError([&] { loadVolume(dir.path()); }, {"zz_notes.dcm", "not a readable DICOM"});
  }
  {
    ScratchDir dir;
    copySlices(dir, 4);
    const auto victim = std::filesystem::directory_iterator(dir.path())->path();
    auto bytes = test::readBytes(victim);
    bytes.resize(bytes.size() / 2);
    test::writeBytes(victim, bytes);
    expectVolumeError([&] { loadVolume(dir.path()); }, {victim.filename().string(), "truncated"});
    // Cut by only a few bytes: still caught.
    bytes = test::readBytes(lungFolder() / victim.filename());
    bytes.resize(bytes.size() - 100);
    test::writeBytes(victim, bytes);
    expectVolumeError([&] { loadVolume(dir.path()); }, {victim.filename().string(), "truncated"});
  }
  {
    ScratchDir dir;
    copySlices(dir, 3);
    const auto files = filesByPosition();
    std::filesystem::copy_file(files.begin()->second, dir / "duplicate.dcm");
    expectVolumeError([&] { loadVolume(dir.path()); }, {"duplicated slice position", "duplicate.dcm"});
  }
  {
    ScratchDir dir;
    expectVolumeError([&] { loadDicomSeries(dir.path()); }, {"no DICOM files"});
  }
}

// GDCM allocates an element's declared length before it reads the value: found by fuzzing, a 4 KB slice whose
// pixel data claimed 1.3 GB cost 1.3 GB. The loader walks the element lengths first and refuses the file.
TEST(DicomLoader, RefusesElementLengthsBeyondTheFileBeforeGdcmAllocatesThem) {
  ScratchDir dir;
  auto bytes = test::readBytes(lungFolder() / "000075.dcm");
  const std::uint8_t pixelTag[] = {0xe0, 0x7f, 0x10, 0x00, 'O', 'W', 0, 0};
  const auto at = static_cast<std::size_t>(
      std::find_end(bytes.begin(), bytes.end(), std::begin(pixelTag), std::end(pixelTag)) - bytes.begin());
  ASSERT_LT(at, bytes.size());
  const std::uint32_t claimed = 0x4e000000;  // 1.3 GB
  std::memcpy(bytes.data() + at + 8, &claimed, 4);
  bytes.resize(at + 12 + 4096);
  test::writeBytes(dir / "huge.dcm", bytes);
  {
    test::LargestAllocation largest;
    expectVolumeError([&] { loadVolume(dir.path()); }, {"huge.dcm", "claims 1308622848 bytes", "truncated"});
    EXPECT_LT(largest.bytes(), 8u << 20);
  }
  // A sequence item that claims more than its sequence holds.
  bytes = test::readBytes(lungFolder() / "000075.dcm");
  std::vector<std::uint8_t> sequence = {0x08, 0x00, 0x15, 0x11, 'S', 'Q', 0, 0, 16, 0, 0, 0,  // (0008,1115) 16 bytes
                                        0xfe, 0xff, 0x00, 0xe0, 0xff, 0xff, 0xff, 0x0f,          // item: 268 MB
                                        0, 0, 0, 0, 0, 0, 0, 0};
  const std::uint8_t studyDate[] = {0x08, 0x00, 0x20, 0x00, 'D', 'A'};
  const auto date = static_cast<std::size_t>(
      std::search(bytes.begin(), bytes.end(), std::begin(studyDate), std::end(studyDate)) - bytes.begin());
  ASSERT_LT(date, bytes.size());
  bytes.insert(bytes.begin() + static_cast<std::ptrdiff_t>(date), sequence.begin(), sequence.end());
  test::writeBytes(dir / "huge.dcm", bytes);
  expectVolumeError([&] { loadVolume(dir.path()); }, {"huge.dcm", "container has 8 left"});
}

// GDCM asserts on the form of the image elements it reads into its pixel format (found by fuzzing: samples per
// pixel 5 aborted the process). The walk refuses such a file before GDCM reads it.
TEST(DicomLoader, RefusesImageElementsThatWouldTripGdcmAsserts) {
  ScratchDir dir;
  const auto original = test::readBytes(lungFolder() / "000075.dcm");
  const auto find = [&](std::uint16_t element) {
    const std::size_t at = elementAt(original, 0x0028, element, "US");
    EXPECT_LT(at, original.size());
    return at;
  };
  auto bytes = original;
  bytes[find(0x0002) + 8] = 5;
  test::writeBytes(dir / "slice.dcm", bytes);
  expectVolumeError([&] { loadVolume(dir.path()); }, {"slice.dcm", "samples per pixel 5"});
  bytes = original;
  bytes[find(0x0100) + 4] = 'O';
  bytes[find(0x0100) + 5] = 'B';
  test::writeBytes(dir / "slice.dcm", bytes);
  // OB has a long length: the header now claims a length the walk may refuse first; either way the file is refused.
  expectVolumeError([&] { loadVolume(dir.path()); }, {"slice.dcm", "truncated"});
  bytes = original;
  bytes[find(0x0010) + 4] = 'S';
  bytes[find(0x0010) + 5] = 'S';
  test::writeBytes(dir / "slice.dcm", bytes);
  expectVolumeError([&] { loadVolume(dir.path()); }, {"slice.dcm", "rows has the value representation SS, not US"});
  // Without rows GDCM's image reader goes down a path that asserts on the recognition code (found by fuzzing).
  bytes = original;
  bytes.erase(bytes.begin() + static_cast<std::ptrdiff_t>(find(0x0010)),
              bytes.begin() + static_cast<std::ptrdiff_t>(find(0x0010) + 10));
  test::writeBytes(dir / "slice.dcm", bytes);
  expectVolumeError([&] { loadVolume(dir.path()); }, {"slice.dcm", "no rows, columns"});
  // The unchanged slice still loads.
  test::writeBytes(dir / "slice.dcm", original);
  EXPECT_EQ(loadVolume(dir.path()).dims().x, 512);
}


// GDCM's image reader asserts on a photometric interpretation it does not know and on a palette colour image
// without its lookup tables (found by fuzzing: "PALETTE COL" then a stray byte, taken for PALETTE COLOR).
TEST(DicomLoader, RefusesPhotometricInterpretationsOtherThanGrey) {
  ScratchDir dir;
  const auto original = test::readBytes(lungFolder() / "000075.dcm");
  const std::size_t at = elementAt(original, 0x0028, 0x0004, "CS");
  ASSERT_LT(at, original.size());
  ASSERT_EQ(original[at + 6], 12);  // "MONOCHROME2 "
  ASSERT_EQ(std::string(original.begin() + static_cast<std::ptrdiff_t>(at + 8), original.begin() + static_cast<std::ptrdiff_t>(at + 19)),
            "MONOCHROME2");
  const struct {
    const char* value;  // 12 bytes
    const char* shown;
  } kRefused[] = {{"PALETTE COL(", "PALETTE COL("}, {"PALETTE COLO", "PALETTE COLO"}, {"RGB         ", "RGB"},
                  {"MONOCHROME3 ", "MONOCHROME3"}, {"\x01\x02\x03\x04\x05\x06\x07\x08\x09\x0a\x0b\x0c", "????????????"}};
  for (const auto& r : kRefused) {
    SCOPED_TRACE(r.shown);
    auto bytes = original;
    std::memcpy(bytes.data() + at + 8, r.value, 12);
    test::writeBytes(dir / "slice.dcm", bytes);
    expectVolumeError([&] { loadVolume(dir / "slice.dcm"); },
                      {"slice.dcm", std::string("photometric interpretation '") + r.shown + "'", "MONOCHROME1 or MONOCHROME2"});
  }
  // MONOCHROME1 (white is low) is grey too, and so is a value padded with a NUL.
  for (const char* grey : {"MONOCHROME1 ", "MONOCHROME2\0"}) {
    auto bytes = original;
    std::memcpy(bytes.data() + at + 8, grey, 12);
    test::writeBytes(dir / "slice.dcm", bytes);
    EXPECT_EQ(loadVolume(dir / "slice.dcm").dims().x, 512);
  }
  test::writeBytes(dir / "slice.dcm", original);
  EXPECT_EQ(loadVolume(dir / "slice.dcm").dims().x, 512);
}


// GDCM reads the image's geometry through attributes that assert on a value representation other than the
// dictionary's (found by fuzzing: the frame increment pointer (0028,0009), an AT, as a US). The walk holds every
// element of the image groups to the dictionary.
TEST(DicomLoader, RefusesImageGroupElementsOfAnotherValueRepresentationThanTheDictionarys) {
  ScratchDir dir;
  const auto original = test::readBytes(lungFolder() / "000075.dcm");
  const std::size_t rows = elementAt(original, 0x0028, 0x0010, "US");
  ASSERT_LT(rows, original.size());
  // (0028,0009) just before the rows (the data set, so the meta group's length holds), pointing at (0018,0050).
  const auto withFrameIncrementPointer = [&](const char* vr) {
    const std::uint8_t element[] = {0x28, 0x00, 0x09, 0x00, static_cast<std::uint8_t>(vr[0]), static_cast<std::uint8_t>(vr[1]),
                                    0x04, 0x00, 0x18, 0x00, 0x50, 0x00};
    auto bytes = original;
    bytes.insert(bytes.begin() + static_cast<std::ptrdiff_t>(rows), std::begin(element), std::end(element));
    test::writeBytes(dir / "slice.dcm", bytes);
  };
  withFrameIncrementPointer("US");
  expectVolumeError([&] { loadVolume(dir / "slice.dcm"); }, {"slice.dcm", "(0028,0009)", "US", "AT"});
  withFrameIncrementPointer("AT");
  EXPECT_EQ(loadVolume(dir / "slice.dcm").dims().x, 512);
}


// GDCM reads the file meta information with asserts of its own: on a file that ends right after the meta group
// (found by fuzzing: the tag GDCM reads to find the group's end is not there) and on a sequence inside the group.
// Every single .dcm file is first peeked at for a DICOS class, so this guards that path as well.
TEST(DicomLoader, RefusesFileMetaInformationThatWouldTripGdcmAsserts) {
  ScratchDir dir;
  const auto original = test::readBytes(lungFolder() / "000075.dcm");
  // (0002,0000) UL, the group's length in bytes after it, opens the meta group at byte 132.
  ASSERT_EQ(original[132], 0x02);
  ASSERT_EQ(original[136], 'U');
  std::uint32_t groupBytes = 0;
  std::memcpy(&groupBytes, original.data() + 140, 4);
  const std::size_t metaEnd = 144 + groupBytes;
  ASSERT_LT(metaEnd + 4, original.size());
  ASSERT_NE(original[metaEnd], 0x02);  // the data set's first tag
  for (const std::size_t keep : {metaEnd, metaEnd + 2}) {
    SCOPED_TRACE(keep);
    test::writeBytes(dir / "slice.dcm", std::vector<std::uint8_t>(original.begin(), original.begin() + static_cast<std::ptrdiff_t>(keep)));
    expectVolumeError([&] { loadVolume(dir / "slice.dcm"); }, {"slice.dcm", "no data set after the file meta information"});
  }
  // (0002,0001) OB, the meta information version, claimed as a sequence of the same length.
  auto bytes = original;
  ASSERT_EQ(bytes[144], 0x02);
  ASSERT_EQ(bytes[146], 0x01);
  ASSERT_EQ(bytes[148], 'O');
  bytes[148] = 'S';
  bytes[149] = 'Q';
  test::writeBytes(dir / "slice.dcm", bytes);
  expectVolumeError([&] { loadVolume(dir / "slice.dcm"); }, {"slice.dcm", "a sequence in the file meta information"});
  test::writeBytes(dir / "slice.dcm", original);
  EXPECT_EQ(loadVolume(dir / "slice.dcm").dims().x, 512);
}

}  // namespace
}  // namespace unveil

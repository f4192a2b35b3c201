// Format registry: which loader a path gets, and the errors for unknown and missing files.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;
using test::writeText;

std::string formatOf(const std::filesystem::path& path) {
  const VolumeFormat* format = findVolumeFormat(path);
  return format ? format->name : "";
}

TEST(VolumeRegistry, ListsTheBuiltInFormats) {
  std::vector<std::string> names;
  for (const auto& format : volumeFormats()) {
    names.push_back(format.name);
    EXPECT_TRUE(format.matches);
    EXPECT_TRUE(format.load);
  }
  EXPECT_EQ(names, (std::vector<std::string>{"nrrd", "raw", "openvdb", "vti", "metaimage", "dicos", "dicom", "nifti"}));
}

TEST(VolumeRegistry, MatchesByExtensionAndSidecar) {
  ScratchDir dir;
  EXPECT_EQ(formatOf(sharedData("ct/vtk-js-datasets/tooth.nrrd")), "nrrd");
  EXPECT_EQ(formatOf(sharedData("ct/headsq_quarter/quarter.nhdr")), "nrrd");
  EXPECT_EQ(formatOf(dir / "UPPER.NRRD"), "nrrd");
  EXPECT_EQ(formatOf(sharedData("vdb/cortex/smoke.vdb")), "openvdb");

  writeBytes(dir / "a.raw", std::vector<std::uint8_t>(8, 0));
  EXPECT_EQ(formatOf(dir / "a.raw"), "");  // no sidecar yet
  writeText(dir / "a.raw.json", R"({"dims": [2, 2, 2], "type": "uint8"})");
  EXPECT_EQ(formatOf(dir / "a.raw"), "raw");
  EXPECT_EQ(formatOf(dir / "a.raw.json"), "raw");
  writeText(dir / "tf.json", R"({"points": [[0, 0], [1, 1]]})");
  EXPECT_EQ(formatOf(dir / "tf.json"), "");  // JSON, but not a sidecar
  EXPECT_EQ(formatOf(dir / "b.xyz"), "");
  EXPECT_EQ(formatOf(sharedData("ct/vtk-js-datasets/engine.vti")), "vti");
  EXPECT_EQ(formatOf(dir / "CT.MHD"), "metaimage");
  EXPECT_EQ(formatOf(dir / "ct.mha"), "metaimage");
  EXPECT_EQ(formatOf(sharedData("ct/lung_ct_cptac-lscc_C3N-00247")), "dicom");
  EXPECT_EQ(formatOf(sharedData("ct/lung_ct_cptac-lscc_C3N-00247/000042.dcm")), "dicom");
  EXPECT_EQ(formatOf(sharedData("ct/vtk-js-datasets")), "");
  EXPECT_EQ(formatOf(dir / "brain.nii"), "nifti");
  EXPECT_EQ(formatOf(dir / "brain.NII.GZ"), "nifti");
  EXPECT_EQ(formatOf(dir / "brain.tar.gz"), "");
}

TEST(VolumeRegistry, LoadVolumeDispatches) {
  ScratchDir dir;
  EXPECT_EQ(loadVolume(sharedData("ct/vtk-js-datasets/tooth.nrrd")).provenance.format, "nrrd");
  EXPECT_EQ(loadVolume(sharedData("vdb/cortex/sphere.vdb")).provenance.format, "openvdb");
  EXPECT_EQ(loadVolume(sharedData("ct/vtk-js-datasets/aneurism.vti")).provenance.format, "vti");
  writeBytes(dir / "a.raw", std::vector<std::uint8_t>(8, 4));
  writeText(dir / "a.raw.json", R"({"dims": [2, 2, 2], "type": "uint8"})");
  const Volume raw = loadVolume(dir / "a.raw.json");
  EXPECT_EQ(raw.provenance.format, "raw");
  EXPECT_EQ(raw.rawAt(1, 1, 1), 4.f);
}

TEST(VolumeRegistry, RejectsUnknownAndMissingFiles) {
  ScratchDir dir;
  writeText(dir / "notes.txt", "hello");
  expectVolumeError([&] { loadVolume(dir / "notes.txt"); }, {"notes.txt", "unsupported format"});
  writeBytes(dir / "lonely.raw", std::vector<std::uint8_t>(8, 0));
  expectVolumeError([&] { loadVolume(dir / "lonely.raw"); }, {"lonely.raw", "unsupported format", "sidecar"});
  expectVolumeError([&] { loadVolume(dir / "absent.nrrd"); }, {"absent.nrrd", "not found"});
  expectVolumeError([&] { loadVolume(dir / "absent.xyz"); }, {"absent.xyz", "not found"});
  LoadOptions options;
  options.maxExpansionRatio = 0;
  expectVolumeError([&] { loadVolume(sharedData("ct/vtk-js-datasets/tooth.nrrd"), options); }, {"maxExpansionRatio"});
}

}  // namespace
}  // namespace unveil

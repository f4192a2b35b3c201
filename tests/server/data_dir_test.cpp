// The data directory: one small file of each format (real pieces of shared/data: whole small files, or slices of the
// headsq scan written as raw, MetaImage and NIfTI; three slices of the chest CT as a DICOM series) is loaded at
// start, listed, and reported with its provenance; paths that leave the directory are refused.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <map>

#include "protocol/rest_messages.h"
#include "session/backend_selection.h"
#include "session/services.h"
#include "server_test_util.h"

namespace unveil::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::TempDir;

fs::path shared(const std::string& relative) { return fs::path(UNVEIL_SHARED_DATA_DIR) / relative; }

// Slices 40-42 of the headsq scan: 64 x 64 x 3 int16, little endian (3.2 x 3.2 x 1.5 mm).
std::string headsqSlab() {
  std::string bytes;
  for (int slice = 40; slice <= 42; ++slice) bytes += testing::readFile(shared("ct/headsq_quarter/quarter." + std::to_string(slice)));
  return bytes;
}

std::string niftiOf(const std::string& samples) {
  std::string out(352, '\0');
  auto put = [&](std::size_t at, auto value) { std::memcpy(out.data() + at, &value, sizeof(value)); };
  put(0, std::int32_t{348});
  const std::int16_t dims[4] = {3, 64, 64, 3};
  for (std::size_t i = 0; i < 4; ++i) put(40 + 2 * i, dims[i]);
  put(70, std::int16_t{4});   // int16
  put(72, std::int16_t{16});  // bits per voxel
  const float pixdim[3] = {3.2f, 3.2f, 1.5f};
  for (std::size_t i = 0; i < 3; ++i) put(80 + 4 * i, pixdim[i]);
  put(108, 352.f);
  std::memcpy(out.data() + 344, "n+1", 4);
  return out + samples;
}

class DataDirTest : public ::testing::Test {
 protected:
  DataDirTest()
      : data_("data-dir"),
        render_(session::makeBackends({.backend = "cpu", .cpuThreads = 2})),
        hub_(4),
        services_(testing::testLimits(), data_.path(), volumes_, render_, metrics_, hub_) {}

  void SetUp() override {
    if (!fs::exists(shared("ct/headsq_quarter/quarter.40")) ||
        !fs::exists(shared("ct/lung_ct_cptac-lscc_C3N-00247/000075.dcm"))) {
      GTEST_SKIP() << "shared data missing under " << UNVEIL_SHARED_DATA_DIR;
    }
    const fs::path& d = data_.path();
    fs::create_directories(d / "ct");
    fs::create_directories(d / "lung");
    fs::copy_file(shared("ct/vtk-js-datasets/tooth.nrrd"), d / "ct" / "tooth.nrrd");
    fs::copy_file(shared("ct/vtk-js-datasets/aneurism.vti"), d / "ct" / "aneurism.vti");
    fs::copy_file(shared("vdb/cortex/sphere.vdb"), d / "sphere.vdb");
    // Three neighbouring slices (z = -144, -141, -138 mm); the file names are not in slice order.
    for (const char* slice : {"000075.dcm", "000096.dcm", "000038.dcm"}) {
      fs::copy_file(shared(std::string("ct/lung_ct_cptac-lscc_C3N-00247/") + slice), d / "lung" / slice);
    }
    const std::string slab = headsqSlab();
    testing::writeFile(d / "headsq-raw.raw", slab);
    testing::writeFile(d / "headsq-raw.raw.json",
                       R"({"dims": [64, 64, 3], "type": "int16", "spacing": [3.2, 3.2, 1.5], "endian": "little"})");
    testing::writeFile(d / "headsq-meta.mha",
                       "ObjectType = Image\nNDims = 3\nDimSize = 64 64 3\nElementSpacing = 3.2 3.2 1.5\n"
                       "ElementType = MET_SHORT\nElementByteOrderMSB = False\nElementDataFile = LOCAL\n" + slab);
    testing::writeFile(d / "headsq-nifti.nii", niftiOf(slab));
    testing::writeFile(d / "notes.txt", "not a volume");
    testing::writeFile(d / "scene.json", R"({"camera": {}})");
  }

  TempDir data_;
  session::Metrics metrics_;
  session::VolumeRegistry volumes_;
  session::RenderService render_;
  session::SessionHub hub_;
  session::Services services_;
};

struct Expected {
  std::string format;
  std::string file;
  std::string originalType;
  json dims;
  json spacingMm;  // null: not checked
};

TEST_F(DataDirTest, ListsEveryFormatWithItsProvenance) {
  EXPECT_EQ(services_.loadDirectory(data_.path()), 7);
  const std::map<std::string, Expected> expected = {
      {"tooth", {"nrrd", "ct/tooth.nrrd", "uint8", {103, 94, 161}, {1, 1, 1}}},
      {"aneurism", {"vti", "ct/aneurism.vti", "uint8", {256, 256, 256}, {1, 1, 1}}},
      {"headsq-raw", {"raw", "headsq-raw.raw", "int16", {64, 64, 3}, {3.2, 3.2, 1.5}}},
      {"headsq-meta", {"metaimage", "headsq-meta.mha", "int16", {64, 64, 3}, {3.2, 3.2, 1.5}}},
      {"headsq-nifti", {"nifti", "headsq-nifti.nii", "int16", {64, 64, 3}, {3.2, 3.2, 1.5}}},
      {"lung", {"dicom", "lung", "uint16", {512, 512, 3}, {0.564453125, 0.564453125, 3.0}}},
      {"sphere", {"openvdb", "sphere.vdb", "float32", nullptr, nullptr}},
  };

  const json list = services_.listVolumes({})["volumes"];
  ASSERT_EQ(list.size(), expected.size()) << list.dump();
  for (const json& summary : list) {
    const std::string id = summary["id"];
    ASSERT_TRUE(expected.count(id)) << "unexpected volume " << id;
    EXPECT_EQ(summary["format"], expected.at(id).format) << id;
    EXPECT_EQ(summary["file"], expected.at(id).file) << id;
  }
  for (const auto& [id, want] : expected) {
    const json p = services_.volumeDetails(id, {})["provenance"];
    SCOPED_TRACE(id + ": " + p.dump());
    EXPECT_EQ(p["format"], want.format);
    EXPECT_EQ(p["file"], want.file);
    EXPECT_EQ(p["originalType"], want.originalType);
    EXPECT_NE(p["source"].get<std::string>().find(want.file), std::string::npos);
    if (!want.dims.is_null()) {
      EXPECT_EQ(p["dims"], want.dims);
    } else {
      for (int axis = 0; axis < 3; ++axis) EXPECT_GT(p["dims"][axis].get<int>(), 0);
    }
    if (!want.spacingMm.is_null()) {
      for (int axis = 0; axis < 3; ++axis) {
        EXPECT_NEAR(p["spacingMm"][axis].get<double>(), want.spacingMm[axis].get<double>(), 1e-5);
      }
    }
  }
}

TEST_F(DataDirTest, LoadsByPathInsideTheDirectoryOnly) {
  protocol::VolumeLoadRequest request;
  request.path = "ct/tooth.nrrd";
  const json details = services_.loadVolume(request);
  EXPECT_EQ(details["id"], "tooth");
  EXPECT_EQ(details["provenance"]["file"], "ct/tooth.nrrd");
  EXPECT_EQ(details["provenance"]["format"], "nrrd");

  TempDir outside("data-dir-outside");
  testing::writeFile(outside.path() / "secret.nrrd", testing::makeNrrdBytes(4));
  auto expectForbidden = [&](const std::string& path) {
    protocol::VolumeLoadRequest r;
    r.path = path;
    try {
      services_.loadVolume(r);
      ADD_FAILURE() << path << " was loaded";
    } catch (const session::ApiError& e) {
      EXPECT_EQ(e.status(), 403) << path << ": " << e.what();
    }
  };
  expectForbidden(fs::relative(outside.path() / "secret.nrrd", data_.path()).string());
  expectForbidden((outside.path() / "secret.nrrd").string());
  expectForbidden("ct/../../secret.nrrd");
  fs::create_symlink(outside.path() / "secret.nrrd", data_.path() / "link.nrrd");
  expectForbidden("link.nrrd");
}

TEST_F(DataDirTest, TheScanFollowsNoLinkOutOfTheDirectory) {
  TempDir outside("data-dir-scan-outside");
  testing::writeFile(outside.path() / "secret.nrrd", testing::makeNrrdBytes(4));
  testing::writeFile(outside.path() / "secret.raw", std::string(8, '\x2a'));
  fs::create_directories(outside.path() / "series");
  fs::copy_file(shared("ct/lung_ct_cptac-lscc_C3N-00247/000075.dcm"), outside.path() / "series" / "000075.dcm");
  const fs::path& d = data_.path();
  // A volume linked in, a header whose data file is linked in, a folder of slices linked in, and one slice of
  // the real series replaced by a link.
  fs::create_symlink(outside.path() / "secret.nrrd", d / "linked.nrrd");
  testing::writeFile(d / "detached.nhdr",
                     "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: detached.raw\n");
  fs::create_symlink(outside.path() / "secret.raw", d / "detached.raw");
  fs::create_directory_symlink(outside.path() / "series", d / "linked-series");
  fs::remove(d / "lung" / "000096.dcm");
  fs::create_symlink(shared("ct/lung_ct_cptac-lscc_C3N-00247/000096.dcm"), d / "lung" / "000096.dcm");

  // The seven real volumes but the lung series, whose slice leads out: six.
  EXPECT_EQ(services_.loadDirectory(d), 6);
  const json list = services_.listVolumes({})["volumes"];
  for (const json& summary : list) {
    const std::string id = summary["id"];
    EXPECT_TRUE(id != "linked" && id != "detached" && id != "linked-series" && id != "lung") << id;
  }
}

}  // namespace
}  // namespace unveil::server

// Confinement (LoadOptions::confineTo): hostile trees of symbolic links and detached data files built in a scratch
// folder; every loader that opens a second file stays inside the folder, and an upload reads nothing but itself.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

namespace fs = std::filesystem;
using test::expectVolumeError;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;
using test::writeText;

// Bytes an attacker wants to read: their values show in a loaded volume's value range.
const std::vector<std::uint8_t> kSecret = {7, 42, 99, 200, 13, 250, 1, 77};

std::string nrrdHeader(const std::string& dataFile, const std::string& sizes = "2 2 2") {
  return "NRRD0004\ntype: uchar\ndimension: 3\nsizes: " + sizes + "\nencoding: raw\ndata file: " + dataFile + "\n";
}

// A data folder (the root) and a folder beside it that holds what must stay unread.
class Confinement : public ::testing::Test {
 protected:
  Confinement() : data_(scratch_ / "data"), outside_(scratch_ / "outside") {
    fs::create_directories(data_);
    fs::create_directories(outside_);
    writeBytes(outside_ / "secret.raw", kSecret);
    confined_.confineTo = data_;
  }

  ScratchDir scratch_;
  fs::path data_;
  fs::path outside_;
  LoadOptions confined_;
};

TEST_F(Confinement, NrrdDataFileLinkedOutOfTheFolderIsRefused) {
  writeText(data_ / "v.nhdr", nrrdHeader("v.raw"));
  fs::create_symlink(outside_ / "secret.raw", data_ / "v.raw");
  // Unconfined, the link is followed and the volume holds the secret: this is what the confinement prevents.
  EXPECT_EQ(loadVolume(data_ / "v.nhdr").valueMax(), 250.f);
  expectVolumeError([&] { loadVolume(data_ / "v.nhdr", confined_); },
                    {"v.nhdr", "data file 'v.raw'", "outside the folder this load is confined to"});
  // A relative link that climbs out is the same as an absolute one.
  fs::remove(data_ / "v.raw");
  fs::create_symlink("../outside/secret.raw", data_ / "v.raw");
  expectVolumeError([&] { loadNrrd(data_ / "v.nhdr", confined_); }, {"outside the folder"});
}

TEST_F(Confinement, NrrdDataFileThroughALinkedFolderIsRefused) {
  writeText(data_ / "v.nhdr", nrrdHeader("sub/secret.raw"));
  fs::create_directory_symlink(outside_, data_ / "sub");
  EXPECT_EQ(loadVolume(data_ / "v.nhdr").valueMax(), 250.f);
  expectVolumeError([&] { loadVolume(data_ / "v.nhdr", confined_); }, {"sub/secret.raw", "outside the folder"});
}

TEST_F(Confinement, NrrdPatternsAndListsAreCheckedFileByFile) {
  writeBytes(data_ / "slice1.raw", std::vector<std::uint8_t>(4, 5));
  fs::create_symlink(outside_ / "secret.raw", data_ / "slice2.raw");  // 8 bytes: only 4 are read
  writeText(data_ / "pattern.nhdr", nrrdHeader("slice%d.raw 1 2 1 2"));
  writeText(data_ / "list.nhdr", nrrdHeader("LIST 2") + "slice1.raw\nslice2.raw\n");
  for (const char* header : {"pattern.nhdr", "list.nhdr"}) {
    SCOPED_TRACE(header);
    EXPECT_NO_THROW(loadVolume(data_ / header));
    expectVolumeError([&] { loadVolume(data_ / header, confined_); }, {"slice2.raw", "outside the folder"});
  }
}

TEST_F(Confinement, LinksThatStayInsideAreFollowed) {
  fs::create_directories(data_ / "real");
  writeBytes(data_ / "real" / "v.raw", {1, 2, 3, 4, 5, 6, 7, 8});
  fs::create_symlink("real/v.raw", data_ / "v.raw");
  writeText(data_ / "v.nhdr", nrrdHeader("v.raw"));
  const Volume volume = loadVolume(data_ / "v.nhdr", confined_);
  EXPECT_EQ(volume.valueMin(), 1.f);
  EXPECT_EQ(volume.valueMax(), 8.f);
  // The root itself may be reached through a link.
  fs::create_directory_symlink(data_, scratch_ / "data-link");
  LoadOptions throughLink;
  throughLink.confineTo = scratch_ / "data-link";
  EXPECT_EQ(loadVolume(scratch_ / "data-link" / "v.nhdr", throughLink).valueMax(), 8.f);
}

TEST_F(Confinement, TheNamedFileItselfMustBeInside) {
  writeText(outside_ / "attached.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" +
                                            std::string(kSecret.begin(), kSecret.end()));
  fs::create_symlink(outside_ / "attached.nrrd", data_ / "link.nrrd");
  EXPECT_EQ(loadVolume(data_ / "link.nrrd").valueMax(), 250.f);
  expectVolumeError([&] { loadVolume(data_ / "link.nrrd", confined_); }, {"link.nrrd", "outside the folder"});
  expectVolumeError([&] { loadVolume(data_ / ".." / "outside" / "attached.nrrd", confined_); }, {"outside the folder"});
  // Each loader checks on its own too, not only the registry.
  expectVolumeError([&] { loadNrrd(data_ / "link.nrrd", confined_); }, {"outside the folder"});
}

TEST_F(Confinement, AnUploadReadsOnlyItself) {
  // The upload lands in a shared temporary folder; what lies beside it is no business of the upload's.
  const fs::path tmp = scratch_ / "tmp";
  fs::create_directories(tmp);
  writeBytes(tmp / "secret.raw", kSecret);
  const fs::path upload = tmp / "unveil-upload-abc123.nrrd";
  writeText(upload, nrrdHeader("secret.raw"));
  EXPECT_EQ(loadVolume(upload).valueMax(), 250.f);
  LoadOptions asUpload;
  asUpload.confineTo = upload;
  expectVolumeError([&] { loadVolume(upload, asUpload); },
                    {"unveil-upload-abc123.nrrd", "data file 'secret.raw' is refused", "only the one file"});
  // An attached volume is the upload alone: it loads.
  writeText(upload, "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" +
                        std::string(8, '\x03'));
  EXPECT_EQ(loadVolume(upload, asUpload).valueMin(), 3.f);
  // Another file is not the upload, even in the same folder.
  expectVolumeError([&] { loadVolume(tmp / "secret.raw", asUpload); }, {"only the one file"});
}

TEST_F(Confinement, MetaImageDataFileLinkedOutIsRefused) {
  writeText(data_ / "v.mhd", "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
                             "ElementDataFile = v.raw\n");
  fs::create_symlink(outside_ / "secret.raw", data_ / "v.raw");
  EXPECT_EQ(loadVolume(data_ / "v.mhd").valueMax(), 250.f);
  expectVolumeError([&] { loadVolume(data_ / "v.mhd", confined_); },
                    {"v.mhd", "ElementDataFile 'v.raw'", "outside the folder"});
  LoadOptions asUpload;
  asUpload.confineTo = data_ / "v.mhd";
  expectVolumeError([&] { loadVolume(data_ / "v.mhd", asUpload); }, {"only the one file"});
}

TEST_F(Confinement, RawDataAndSidecarLinkedOutAreRefused) {
  const std::string sidecar = R"({"dims": [2, 2, 2], "type": "uint8"})";
  // The raw file links out; its sidecar is real.
  fs::create_symlink(outside_ / "secret.raw", data_ / "a.raw");
  writeText(data_ / "a.raw.json", sidecar);
  EXPECT_EQ(loadVolume(data_ / "a.raw").valueMax(), 250.f);
  expectVolumeError([&] { loadVolume(data_ / "a.raw", confined_); }, {"a.raw", "outside the folder"});
  expectVolumeError([&] { loadVolume(data_ / "a.raw.json", confined_); }, {"raw data file 'a.raw'", "outside the folder"});
  // The sidecar links out (it could describe any file as voxels); the raw file is real.
  writeText(outside_ / "b.raw.json", sidecar);
  writeBytes(data_ / "b.raw", kSecret);
  fs::create_symlink(outside_ / "b.raw.json", data_ / "b.raw.json");
  EXPECT_NO_THROW(loadVolume(data_ / "b.raw"));
  expectVolumeError([&] { loadVolume(data_ / "b.raw", confined_); }, {"sidecar 'b.raw.json'", "outside the folder"});
}

TEST_F(Confinement, DicomSlicesAndSeriesFoldersLinkedOutAreRefused) {
  const fs::path lung = sharedData("ct/lung_ct_cptac-lscc_C3N-00247");
  if (!fs::exists(lung / "000075.dcm")) GTEST_SKIP() << "shared data missing";
  // Three neighbouring slices (z = -144, -141, -138 mm), one of them a link to a copy outside.
  fs::create_directories(data_ / "series");
  fs::create_directories(outside_ / "series");
  fs::copy_file(lung / "000075.dcm", data_ / "series" / "000075.dcm");
  fs::copy_file(lung / "000096.dcm", data_ / "series" / "000096.dcm");
  fs::copy_file(lung / "000038.dcm", outside_ / "series" / "000038.dcm");
  fs::create_symlink(outside_ / "series" / "000038.dcm", data_ / "series" / "000038.dcm");
  EXPECT_EQ(loadVolume(data_ / "series").dims().z, 3);
  expectVolumeError([&] { loadVolume(data_ / "series", confined_); }, {"000038.dcm", "outside the folder"});
  // A series folder that is itself a link out.
  fs::copy_file(lung / "000075.dcm", outside_ / "series" / "000075.dcm");
  fs::create_directory_symlink(outside_ / "series", data_ / "linked-series");
  EXPECT_NO_THROW(loadVolume(data_ / "linked-series"));
  expectVolumeError([&] { loadDicomSeries(data_ / "linked-series", confined_); },
                    {"linked-series", "outside the folder"});
}

TEST_F(Confinement, SingleFileFormatsLoadAsUploads) {
  for (const char* name : {"ct/vtk-js-datasets/tooth.nrrd", "ct/vtk-js-datasets/aneurism.vti", "vdb/cortex/sphere.vdb"}) {
    SCOPED_TRACE(name);
    const fs::path source = sharedData(name);
    if (!fs::exists(source)) GTEST_SKIP() << "shared data missing";
    const fs::path upload = data_ / ("unveil-upload-x" + source.extension().string());
    fs::copy_file(source, upload, fs::copy_options::overwrite_existing);
    LoadOptions asUpload;
    asUpload.confineTo = upload;
    EXPECT_GT(loadVolume(upload, asUpload).voxelCount(), 0u);
  }
}

TEST_F(Confinement, FifosAreRefusedWithoutWaiting) {
  ASSERT_EQ(::mkfifo((data_ / "v.raw").c_str(), 0600), 0);
  writeText(data_ / "v.nhdr", nrrdHeader("v.raw"));
  expectVolumeError([&] { loadVolume(data_ / "v.nhdr", confined_); }, {"v.raw", "not a regular file"});
}

TEST_F(Confinement, AMissingRootRefusesEverything) {
  writeText(data_ / "v.nhdr", nrrdHeader("v.raw"));
  LoadOptions gone;
  gone.confineTo = scratch_ / "no-such-folder";
  expectVolumeError([&] { loadVolume(data_ / "v.nhdr", gone); }, {"no-such-folder", "missing"});
}

}  // namespace
}  // namespace unveil

// DICOS files laid out as another DICOM library writes them (dicom_bytes.h: a meta group with its length, explicit
// VR little endian, sequences and items of defined length, per-frame functional groups with Frame Content): the
// CT loads in position order in Hounsfield units, its report reads into the loaded volume's millimetres, and the
// report's identity (study, referenced scan) is read without a scan.
#include <gtest/gtest.h>

#include "render/io/dicos.h"
#include "render/io/volume_loader.h"
#include "tests/io/dicom_bytes.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::OtherLibraryCt;
using test::OtherLibraryThreat;
using test::ScratchDir;

TEST(DicosOtherLibrary, AMultiFrameCtWithDefinedLengthSequencesLoadsInPositionOrder) {
  const ScratchDir dir;
  const OtherLibraryCt ct;
  test::otherLibraryCt(ct).write(dir / "scan.dcm");
  // A .dcm file: the probe reads its SOP class to know it is DICOS.
  const VolumeFormat* format = findVolumeFormat(dir / "scan.dcm");
  ASSERT_NE(format, nullptr);
  EXPECT_EQ(format->name, "dicos");
  const Volume v = loadVolume(dir / "scan.dcm");
  ASSERT_EQ(v.dims().x, ct.columns);
  ASSERT_EQ(v.dims().y, ct.rows);
  ASSERT_EQ(v.dims().z, ct.frames);
  EXPECT_FLOAT_EQ(v.spacingMm().x, 0.7f);
  EXPECT_FLOAT_EQ(v.spacingMm().y, 0.9f);
  EXPECT_NEAR(v.spacingMm().z, 1.5f, 1e-5f);
  EXPECT_EQ(*v.provenance.metadataValue("DicosFrameOrder"), "reversed");
  EXPECT_EQ(*v.provenance.metadataValue("StudyInstanceUID"), ct.study);
  EXPECT_EQ(*v.provenance.metadataValue("BitsStored"), "12");
  for (int z = 0; z < ct.frames; ++z)
    for (int y = 0; y < ct.rows; ++y)
      for (int x = 0; x < ct.columns; ++x) {
        // Slice z (ascending position) is stored frame frames - 1 - z, in HU.
        ASSERT_EQ(v.rawAt(x, y, z), static_cast<float>(ct.value(x, y, ct.frames - 1 - z) - 1024)) << x << " " << y << " " << z;
      }
}

TEST(DicosOtherLibrary, ADicomEnhancedCtLoadsAsItsDicosTwinDoes) {
  const ScratchDir dir;
  OtherLibraryCt ct;
  ct.sopClass = std::string(kEnhancedCtImageStorage);
  test::otherLibraryCt(ct).write(dir / "enhanced.dcm");
  ASSERT_NE(findVolumeFormat(dir / "enhanced.dcm"), nullptr);
  const Volume v = loadVolume(dir / "enhanced.dcm");
  EXPECT_EQ(v.dims().z, ct.frames);
  EXPECT_EQ(v.rawAt(3, 2, 0), static_cast<float>(ct.value(3, 2, ct.frames - 1) - 1024));
  EXPECT_EQ(*v.provenance.metadataValue("SOPClassUID"), kEnhancedCtImageStorage);
  // Alone in a folder (an upload of one DICOM file), the folder is that scan.
  std::filesystem::create_directory(dir / "upload");
  test::otherLibraryCt(ct).write(dir / "upload" / "scan.dcm");
  EXPECT_EQ(findVolumeFormat(dir / "upload")->name, "dicos");
  EXPECT_EQ(loadVolume(dir / "upload").dims().z, ct.frames);
  // A single-frame CT Image is not read here: it is a DICOM series' slice.
  ct.sopClass = "1.2.840.10008.5.1.4.1.1.2";
  test::otherLibraryCt(ct).write(dir / "slice.dcm");
  test::expectVolumeError([&] { loadDicos(dir / "slice.dcm", LoadOptions{}); }, {"is not DICOS CT Image Storage"});
}

TEST(DicosOtherLibrary, ItsReportReadsIntoTheLoadedVolumesMillimetres) {
  const ScratchDir dir;
  const OtherLibraryCt ct;
  test::otherLibraryCt(ct).write(dir / "scan.dcm");
  OtherLibraryThreat threat;
  threat.base = {2, 1, 0};  // stored frames 0 and 1: the top two slices once the loader turns the frames around
  threat.extents = {4, 3, 2};
  test::otherLibraryReport(ct, {threat}).write(dir / "report.dcm");
  const DicosScanGeometry g = dicosScanGeometry(loadVolume(dir / "scan.dcm"));
  ASSERT_TRUE(g.framesReversed);
  const ThreatDetectionReport r = readThreatDetectionReport(dir / "report.dcm", g);
  EXPECT_EQ(r.tdrType, "MACHINE");
  EXPECT_EQ(r.alarmDecision, "ALARM");
  EXPECT_EQ(r.studyInstanceUid, ct.study);
  ASSERT_EQ(r.threats.size(), 1u);
  const ScannerThreat& t = r.threats[0];
  EXPECT_EQ(t.id, 1);
  EXPECT_EQ(t.category, "EXPLOSIVE");
  ASSERT_TRUE(t.probability.has_value());
  EXPECT_FLOAT_EQ(*t.probability, 0.9f);
  EXPECT_NEAR(t.boxMinMm.x, 2 * 0.7f, 1e-4f);
  EXPECT_NEAR(t.boxMaxMm.x, 6 * 0.7f, 1e-4f);
  EXPECT_NEAR(t.boxMinMm.y, 1 * 0.9f, 1e-4f);
  EXPECT_NEAR(t.boxMaxMm.y, 4 * 0.9f, 1e-4f);
  EXPECT_NEAR(t.boxMinMm.z, 3 * 1.5f, 1e-4f);
  EXPECT_NEAR(t.boxMaxMm.z, 5 * 1.5f, 1e-4f);
}

TEST(DicosOtherLibrary, AReportsIdentityIsReadWithoutItsScan) {
  const ScratchDir dir;
  const OtherLibraryCt ct;
  test::otherLibraryReport(ct, {OtherLibraryThreat{}, OtherLibraryThreat{2}}).write(dir / "report.dcm");
  const ReportIdentity id = peekThreatDetectionReport(dir / "report.dcm");
  EXPECT_EQ(id.sopInstanceUid, "1.2.826.0.1.3680043.10.1001.69");
  EXPECT_EQ(id.studyInstanceUid, ct.study);
  EXPECT_EQ(id.tdrType, "MACHINE");
  EXPECT_EQ(id.algorithm, "other-atr 2.1");
  EXPECT_EQ(id.referencedScanUids, std::vector<std::string>{ct.sopInstance});
  // A report that references no scan is still matched by its study.
  test::otherLibraryReport(ct, {OtherLibraryThreat{}}, "1.2.826.0.1.3680043.10.1001.70", false).write(dir / "bare.dcm");
  const ReportIdentity bare = peekThreatDetectionReport(dir / "bare.dcm");
  EXPECT_TRUE(bare.referencedScanUids.empty());
  EXPECT_EQ(bare.studyInstanceUid, ct.study);
  // The CT is no report.
  test::otherLibraryCt(ct).write(dir / "scan.dcm");
  test::expectVolumeError([&] { peekThreatDetectionReport(dir / "scan.dcm"); },
                          {"is not DICOS Threat Detection Report Storage"});
}

}  // namespace
}  // namespace unveil

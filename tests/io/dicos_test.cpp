// DICOS: CT images built with GDCM (multi-frame with functional groups, single-frame series) load with their
// frames in place and values rescaled; reports read into world-mm marks; a screener's decision round-trips as an
// OPERATOR report; malformed, oversized and hostile files are refused with a VolumeError that says why.
#include <gtest/gtest.h>

#include <gdcmReader.h>

#include <cmath>
#include <fstream>

#include "render/io/dicos.h"
#include "render/io/volume_loader.h"
#include "render/tip/material_calibration.h"
#include "tests/io/dicos_test_util.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::DicosCt;
using test::expectVolumeError;
using test::MachineThreat;
using test::ScratchDir;

// Positions 2.5 mm apart along z, stored from the top down (the loader turns them around).
DicosCt descendingFrames() {
  DicosCt ct;
  ct.positions = {{0, 0, 7.5}, {0, 0, 5.0}, {0, 0, 2.5}, {0, 0, 0.0}};
  return ct;
}

TEST(DicosLoader, AMultiFrameObjectLoadsFramesInPositionOrder) {
  const ScratchDir dir;
  const DicosCt ct = descendingFrames();
  test::writeDicosCt(dir / "scan.dcs", ct);
  ASSERT_EQ(findVolumeFormat(dir / "scan.dcs")->name, "dicos");
  const Volume v = loadVolume(dir / "scan.dcs");
  EXPECT_EQ(v.type(), VoxelType::kFloat32);
  ASSERT_EQ(v.dims().x, 6);
  ASSERT_EQ(v.dims().y, 5);
  ASSERT_EQ(v.dims().z, 4);
  EXPECT_FLOAT_EQ(v.spacingMm().x, 0.8f);  // PixelSpacing is (rows, columns): x is the second value
  EXPECT_FLOAT_EQ(v.spacingMm().y, 0.6f);
  EXPECT_FLOAT_EQ(v.spacingMm().z, 2.5f);
  for (int z = 0; z < 4; ++z)
    for (int y = 0; y < 5; ++y)
      for (int x = 0; x < 6; ++x) {
        // Slice z (ascending position) is stored frame 3 - z; stored value * 1 - 1024.
        ASSERT_EQ(v.rawAt(x, y, z), static_cast<float>(ct.value(x, y, 3 - z) - 1024)) << x << " " << y << " " << z;
      }
  EXPECT_EQ(v.provenance.format, "dicos");
  EXPECT_EQ(*v.provenance.metadataValue("DicosFrameOrder"), "reversed");
  EXPECT_EQ(*v.provenance.metadataValue("RescaleType"), "HU");
  EXPECT_EQ(*v.provenance.metadataValue("SOPInstanceUID"), ct.sopInstance);
  // Hounsfield units: the calibration follows from the provenance.
  const MaterialCalibration c = calibrationFor(v);
  EXPECT_EQ(c.value(Material::kAir), -1000.f);
  EXPECT_EQ(c.ceilingValue(), 65535.f - 1024.f);
}

TEST(DicosLoader, WithoutPositionsTheSharedSpacingPlacesTheFrames) {
  const ScratchDir dir;
  DicosCt ct;
  ct.spacingBetweenSlices = 1.75;
  test::writeDicosCt(dir / "scan.dcs", ct);
  const Volume v = loadVolume(dir / "scan.dcs");
  EXPECT_FLOAT_EQ(v.spacingMm().z, 1.75f);
  EXPECT_EQ(*v.provenance.metadataValue("DicosFrameOrder"), "stored");
  EXPECT_EQ(v.rawAt(2, 3, 1), static_cast<float>(ct.value(2, 3, 1) - 1024));
}

TEST(DicosLoader, EachFrameKeepsItsOwnRescale) {
  const ScratchDir dir;
  DicosCt ct = descendingFrames();
  ct.slopes = {1, 2, 1, 0.5};
  ct.intercepts = {-1000, -1000, 0, 10};
  test::writeDicosCt(dir / "scan.dcs", ct);
  const Volume v = loadVolume(dir / "scan.dcs");
  for (int z = 0; z < 4; ++z) {
    const int f = 3 - z;
    EXPECT_FLOAT_EQ(v.rawAt(1, 1, z), static_cast<float>(ct.value(1, 1, f) * ct.slopes[static_cast<std::size_t>(f)] +
                                                         ct.intercepts[static_cast<std::size_t>(f)]));
  }
}

TEST(DicosLoader, AFolderOfSingleFramesIsOneScanAndSkipsItsReports) {
  const ScratchDir dir;
  const char* names[] = {"c.dcs", "a.dcs", "d.dcs", "b.dcs"};  // not in position order
  for (int k = 0; k < 4; ++k) {
    DicosCt ct;
    ct.frames = 1;
    ct.functionalGroups = false;
    ct.positions = {{10, 20, 3.0 * k}};
    ct.sopInstance = "1.2.826.0.1.3680043.10.1001.1." + std::to_string(k);
    ct.value = [k](int x, int y, int) { return 100 * k + x + y; };
    test::writeDicosCt(dir / names[k], ct);
  }
  test::writeDataSet(dir / "report.dcs", test::machineReport("1.2.826.0.1.3680043.10.1001.1.0", {MachineThreat{}}));
  EXPECT_EQ(findVolumeFormat(dir.path())->name, "dicos");
  const Volume v = loadVolume(dir.path());
  ASSERT_EQ(v.dims().z, 4);
  EXPECT_FLOAT_EQ(v.spacingMm().z, 3.f);
  for (int z = 0; z < 4; ++z) EXPECT_EQ(v.rawAt(2, 1, z), static_cast<float>(100 * z + 3 - 1024));
}

TEST(DicosLoader, ADcmFileWithADicosClassIsDicosAndDicomStaysDicom) {
  const ScratchDir dir;
  test::writeDicosCt(dir / "scan.dcm", descendingFrames());
  EXPECT_EQ(findVolumeFormat(dir / "scan.dcm")->name, "dicos");
  EXPECT_EQ(findVolumeFormat(test::sharedData("ct/lung_ct_cptac-lscc_C3N-00247"))->name, "dicom");
}

TEST(DicosLoader, MalformedFilesAreRefusedSayingWhy) {
  const ScratchDir dir;
  auto refuses = [&](const DicosCt& ct, std::initializer_list<std::string> needles) {
    test::writeDicosCt(dir / "bad.dcs", ct);
    expectVolumeError([&] { loadVolume(dir / "bad.dcs"); }, needles);
  };
  DicosCt wrongClass = descendingFrames();
  wrongClass.sopClass = "1.2.840.10008.5.1.4.1.1.2";  // plain CT Image Storage
  refuses(wrongClass, {"bad.dcs", "is not DICOS CT Image Storage"});
  DicosCt groups = descendingFrames();
  groups.perFrameItems = 3;
  refuses(groups, {"Per-frame Functional Groups Sequence has 3 items for 4 frames"});
  DicosCt frames = descendingFrames();
  frames.numberOfFrames = "four";
  refuses(frames, {"NumberOfFrames is not a positive integer"});
  DicosCt many = descendingFrames();
  many.numberOfFrames = "100000";
  refuses(many, {"NumberOfFrames 100000 exceeds the limit"});
  DicosCt duplicate = descendingFrames();
  duplicate.positions = {{0, 0, 0}, {0, 0, 2.5}, {0, 0, 2.5}, {0, 0, 5}};
  refuses(duplicate, {"two frames at position 2.500 mm"});
  DicosCt gap = descendingFrames();
  gap.positions = {{0, 0, 0}, {0, 0, 2.5}, {0, 0, 5}, {0, 0, 10}};
  refuses(gap, {"uneven frame gap of 5.000 mm"});
  DicosCt unplaced;
  refuses(unplaced, {"neither positions", "SpacingBetweenSlices"});
  DicosCt negative = descendingFrames();
  negative.spacingX = -1;
  refuses(negative, {"PixelSpacing must be positive"});
  DicosCt zeroSlope = descendingFrames();
  zeroSlope.slopes = {0};
  refuses(zeroSlope, {"RescaleSlope is zero"});
}

TEST(DicosLoader, HostileSizesAreRefusedBeforeAnythingIsAllocated) {
  const ScratchDir dir;
  // Attributes that claim 60000 x 60000 x 2000 frames over a few hundred bytes of pixel data.
  DicosCt huge = descendingFrames();
  gdcm::DataSet ds = test::dicosCtDataSet(huge);
  test::putUS(ds, 0x0028, 0x0010, 60000);
  test::putUS(ds, 0x0028, 0x0011, 60000);
  test::putText(ds, 0x0028, 0x0008, gdcm::VR::IS, "2000");
  test::writeDataSet(dir / "huge.dcs", ds);
  expectVolumeError([&] { loadVolume(dir / "huge.dcs"); }, {"huge.dcs", "outside the limits"});
  // Within the per-axis limit but not the bytes: 4096 x 4096 x 4000 frames.
  test::putUS(ds, 0x0028, 0x0010, 4096);
  test::putUS(ds, 0x0028, 0x0011, 4096);
  test::putText(ds, 0x0028, 0x0008, gdcm::VR::IS, "4000");
  test::writeDataSet(dir / "huge.dcs", ds);
  expectVolumeError([&] { loadVolume(dir / "huge.dcs"); }, {"exceed the volume size limit"});
  // Claims more frames than the file holds.
  test::putUS(ds, 0x0028, 0x0010, 64);
  test::putUS(ds, 0x0028, 0x0011, 64);
  test::putText(ds, 0x0028, 0x0008, gdcm::VR::IS, "4");
  ds.Remove(gdcm::Tag(0x5200, 0x9230));
  test::writeDataSet(dir / "huge.dcs", ds);
  expectVolumeError([&] { loadVolume(dir / "huge.dcs"); }, {"truncated"});
  // A file cut inside its pixel data.
  test::writeDicosCt(dir / "cut.dcs", descendingFrames());
  auto bytes = test::readBytes(dir / "cut.dcs");
  bytes.resize(bytes.size() - 40);
  test::writeBytes(dir / "cut.dcs", bytes);
  expectVolumeError([&] { loadVolume(dir / "cut.dcs"); }, {"cut.dcs"});
  // Not DICOM at all, and larger than the limits allow.
  test::writeText(dir / "junk.dcs", std::string(5000, 'x'));
  expectVolumeError([&] { loadVolume(dir / "junk.dcs"); }, {"junk.dcs", "not a readable DICOS file"});
  LoadOptions small;
  small.limits.maxBytes = 64;
  test::writeDicosCt(dir / "scan.dcs", descendingFrames());
  expectVolumeError([&] { loadVolume(dir / "scan.dcs", small); }, {"scan.dcs"});
  // An empty folder, and a report alone.
  const ScratchDir empty;
  test::writeText(empty / "notes.txt", "none");
  test::writeDataSet(empty / "report.dcs", test::machineReport("1.2.3", {MachineThreat{}}));
  expectVolumeError([&] { loadVolume(empty.path()); }, {"holds no DICOS CT image"});
  expectVolumeError([&] { loadVolume(empty / "report.dcs"); }, {"Threat Detection Report, not an image"});
}

TEST(DicosReport, ThreatsReadIntoTheScansWorldMillimetres) {
  const ScratchDir dir;
  const DicosCt ct = descendingFrames();  // 6 x 5 x 4 voxels of 0.8 x 0.6 x 2.5 mm, frames reversed
  test::writeDicosCt(dir / "scan.dcs", ct);
  const Volume scan = loadVolume(dir / "scan.dcs");
  const DicosScanGeometry g = dicosScanGeometry(scan);
  EXPECT_TRUE(g.framesReversed);
  MachineThreat a;
  a.id = 7;
  a.base = {1, 2, 0};
  a.extents = {3, 2, 1};  // stored frame 0 = slice 3 after the reversal
  a.bitmap = {0x3f, 0x00};  // 6 of the 3*2*1 voxels, padded to an even length
  MachineThreat b;
  b.id = 9;
  b.category = "PROHIBITED_ITEM";
  b.flag = "UNKNOWN";
  b.probability.reset();
  b.boundingPolygon = {0, 0, 1, 2, 4, 1, 1, 1, 3};
  test::writeDataSet(dir / "tdr.dcs", test::machineReport(ct.sopInstance, {a, b}));
  const ThreatDetectionReport r = readThreatDetectionReport(dir / "tdr.dcs", g);
  EXPECT_EQ(r.tdrType, "MACHINE");
  EXPECT_EQ(r.alarmDecision, "ALARM");
  EXPECT_EQ(r.algorithm, "test-atr 1.0");
  ASSERT_EQ(r.referencedScanUids.size(), 1u);
  EXPECT_EQ(r.referencedScanUids[0], ct.sopInstance);
  ASSERT_EQ(r.threats.size(), 2u);
  const ScannerThreat& t = r.threats[0];
  EXPECT_EQ(t.id, 7);
  EXPECT_FLOAT_EQ(t.boxMinMm.x, 0.8f);
  EXPECT_FLOAT_EQ(t.boxMaxMm.x, 3.2f);
  EXPECT_FLOAT_EQ(t.boxMinMm.y, 1.2f);
  EXPECT_FLOAT_EQ(t.boxMaxMm.y, 2.4f);
  EXPECT_FLOAT_EQ(t.boxMinMm.z, 7.5f);  // slice 3 of 4
  EXPECT_FLOAT_EQ(t.boxMaxMm.z, 10.f);
  EXPECT_EQ(t.category, "EXPLOSIVE");
  EXPECT_EQ(t.assessment, "THREAT");
  EXPECT_EQ(t.ability, "NO_INTERFERENCE");
  ASSERT_TRUE(t.probability);
  EXPECT_FLOAT_EQ(*t.probability, 0.8f);
  EXPECT_EQ(t.bitmapVoxels, 6u);
  const ScannerThreat& p = r.threats[1];
  EXPECT_EQ(p.category, "PROHIBITED_ITEM");
  EXPECT_FALSE(p.probability);
  EXPECT_FLOAT_EQ(p.boxMaxMm.x, 1.6f);  // polygon x in [0, 2] voxels
  EXPECT_FLOAT_EQ(p.boxMaxMm.y, 2.4f);  // y in [0, 4]
  EXPECT_FLOAT_EQ(p.boxMinMm.z, 2.5f);  // stored z in [1, 3]: slices 1 to 3
  EXPECT_FLOAT_EQ(p.boxMaxMm.z, 7.5f);
  EXPECT_NEAR(length(p.centerMm - (p.boxMinMm + p.boxMaxMm) * 0.5f), 0.f, 1e-5f);
}

TEST(DicosReport, ARegionPastTheGridWithinTheToleranceIsCutToTheScan) {
  const ScratchDir dir;
  test::writeDicosCt(dir / "scan.dcs", descendingFrames());  // 6 x 5 x 4 voxels of 0.8 x 0.6 x 2.5 mm
  const DicosScanGeometry g = dicosScanGeometry(loadVolume(dir / "scan.dcs"));
  MachineThreat past;
  past.base = {-0.5f, 4.f, 3.5f};  // half a voxel before x = 0, and past the last row and frame
  past.extents = {2.f, 1.6f, 1.f};
  test::writeDataSet(dir / "tdr.dcs", test::machineReport("1.2.3", {past}));
  const ThreatDetectionReport r = readThreatDetectionReport(dir / "tdr.dcs", g);
  ASSERT_EQ(r.threats.size(), 1u);
  const ScannerThreat& t = r.threats[0];
  // Every box lies in the Volume's [0, dims * spacing] (found by fuzzing: the box went past it).
  EXPECT_FLOAT_EQ(t.boxMinMm.x, 0.f);
  EXPECT_FLOAT_EQ(t.boxMaxMm.x, 1.5f * 0.8f);
  EXPECT_FLOAT_EQ(t.boxMaxMm.y, 5.f * 0.6f);
  EXPECT_FLOAT_EQ(t.boxMinMm.z, 0.f);  // frames reversed: stored frames 3.5 to 4.5 are slices -0.5 to 0.5
  EXPECT_FLOAT_EQ(t.boxMaxMm.z, 0.5f * 2.5f);
  EXPECT_NEAR(length(t.centerMm - (t.boxMinMm + t.boxMaxMm) * 0.5f), 0.f, 1e-5f);
}

TEST(DicosReport, MalformedReportsAreRefused) {
  const ScratchDir dir;
  test::writeDicosCt(dir / "scan.dcs", descendingFrames());
  const DicosScanGeometry g = dicosScanGeometry(loadVolume(dir / "scan.dcs"));
  auto refuses = [&](const std::vector<MachineThreat>& threats, std::initializer_list<std::string> needles) {
    test::writeDataSet(dir / "tdr.dcs", test::machineReport("1.2.3", threats));
    expectVolumeError([&] { readThreatDetectionReport(dir / "tdr.dcs", g); }, needles);
  };
  MachineThreat outside;
  outside.base = {4, 4, 0};
  outside.extents = {5, 1, 1};
  refuses({outside}, {"tdr.dcs", "lies outside the scan's 6x5x4 voxels"});
  MachineThreat nan;
  nan.extents = {std::nanf(""), 1, 1};
  refuses({nan}, {"outside the scan"});
  MachineThreat shortBase;
  shortBase.base = {1, 1};
  refuses({shortBase}, {"Threat ROI Base and Extents need 3 floats each"});
  MachineThreat badBitmap;
  badBitmap.bitmap = std::vector<std::uint8_t>(40, 0xff);
  refuses({badBitmap}, {"Threat ROI Bitmap holds 40 bytes"});
  MachineThreat badProbability;
  badProbability.probability = 3.f;
  refuses({badProbability}, {"ATD Assessment Probability is not in [0, 1]"});
  refuses(std::vector<MachineThreat>(DicosLimits::kMaxThreats + 1), {"threats exceed the limit"});
  // Not a report, and too large to be one.
  expectVolumeError([&] { readThreatDetectionReport(dir / "scan.dcs", g); }, {"is not DICOS Threat Detection Report Storage"});
  test::writeText(dir / "big.dcs", std::string(DicosLimits::kMaxReportBytes + 1, '\0'));
  expectVolumeError([&] { readThreatDetectionReport(dir / "big.dcs", g); }, {"exceeds the limit"});
  Volume other(VoxelType::kUint8, {2, 2, 2}, {1, 1, 1});
  EXPECT_THROW(dicosScanGeometry(other), VolumeError);
}

TEST(DicosReport, AScreenersDecisionRoundTripsAsAnOperatorReport) {
  const ScratchDir dir;
  const DicosCt ct = descendingFrames();
  test::writeDicosCt(dir / "scan.dcs", ct);
  const DicosScanGeometry g = dicosScanGeometry(loadVolume(dir / "scan.dcs"));
  ScreenerDecision d;
  d.alarm = true;
  d.screener = "s042";
  d.decisionDateTime = "20261215103000";
  d.machineReportUid = "1.2.826.0.1.3680043.10.1001.9";
  d.marks.push_back({{2.4f, 1.5f, 5.0f}, 0.6f, true, "EXPLOSIVE", "confirmed sheet", 7, std::nullopt});
  d.marks.push_back({{1.2f, 1.2f, 2.5f}, 0.5f, false, "ANOMALY", "a battery", std::nullopt, std::nullopt});
  const std::string uid = writeThreatDetectionReport(dir / "decision.dcs", d, g);
  EXPECT_FALSE(uid.empty());
  const ThreatDetectionReport r = readThreatDetectionReport(dir / "decision.dcs", g);
  EXPECT_EQ(r.sopInstanceUid, uid);
  EXPECT_EQ(r.tdrType, "OPERATOR");
  EXPECT_EQ(r.alarmDecision, "ALARM");
  EXPECT_EQ(r.algorithm, "screener:s042");
  ASSERT_EQ(r.threats.size(), 2u);
  EXPECT_EQ(r.threats[0].id, 7);
  EXPECT_EQ(r.threats[0].assessment, "THREAT");
  EXPECT_EQ(r.threats[1].assessment, "NO_THREAT");
  EXPECT_EQ(r.threats[1].description, "a battery");
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_NEAR(length(r.threats[i].centerMm - d.marks[i].centerMm), 0.f, 1e-4f) << i;
    EXPECT_NEAR(r.threats[i].boxMaxMm.x - r.threats[i].boxMinMm.x, 2.f * d.marks[i].radiusMm, 1e-4f);
  }
  ASSERT_EQ(r.referencedScanUids.size(), 1u);
  EXPECT_EQ(r.referencedScanUids[0], ct.sopInstance);
  // The machine report it answers, and the counts, read with GDCM directly.
  gdcm::Reader reader;
  reader.SetFileName((dir / "decision.dcs").string().c_str());
  ASSERT_TRUE(reader.Read());
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  ASSERT_TRUE(ds.FindDataElement(gdcm::Tag(0x4010, 0x1077)));
  const auto refs = ds.GetDataElement(gdcm::Tag(0x4010, 0x1077)).GetValueAsSQ();
  ASSERT_EQ(refs->GetNumberOfItems(), 1u);
  const gdcm::ByteValue* ref = refs->GetItem(1).GetNestedDataSet().GetDataElement(gdcm::Tag(0x0008, 0x1155)).GetByteValue();
  EXPECT_EQ(std::string(ref->GetPointer(), ref->GetLength()).substr(0, d.machineReportUid.size()), d.machineReportUid);
  const gdcm::ByteValue* alarms = ds.GetDataElement(gdcm::Tag(0x4010, 0x1034)).GetByteValue();
  ASSERT_EQ(alarms->GetLength(), 2u);
  EXPECT_EQ(static_cast<unsigned char>(alarms->GetPointer()[0]), 1u);
}

TEST(DicosReport, TheReportsBesideAScanAreThoseReferencingIt) {
  const ScratchDir dir;
  const DicosCt ct = descendingFrames();
  test::writeDicosCt(dir / "scan.dcs", ct);
  const DicosScanGeometry g = dicosScanGeometry(loadVolume(dir / "scan.dcs"));
  test::writeDataSet(dir / "mine.dcs", test::machineReport(ct.sopInstance, {MachineThreat{}}, "1.2.3.1"));
  test::writeDataSet(dir / "other.dcs", test::machineReport("1.2.999", {MachineThreat{}}, "1.2.3.2"));
  const auto reports = findThreatDetectionReports(dir.path(), g);
  ASSERT_EQ(reports.size(), 1u);
  EXPECT_EQ(reports[0].filename(), "mine.dcs");
}

}  // namespace
}  // namespace unveil

// Materials and calibrations: the reference CT numbers follow from the table's figures, each source of calibration
// maps materials where it should (the packer's named values exactly, Hounsfield units clamped to the stored
// range, profiles interpolated), and volumes without one are refused with a message that says what to give.
#include <gtest/gtest.h>

#include <cmath>

#include "render/demo/bag_painter.h"
#include "render/io/volume_loader.h"
#include "render/pack/bag_packer.h"
#include "render/pack/pack_spec.h"
#include "render/tip/material_calibration.h"
#include "tests/io/io_test_util.h"
#include "tests/tip/tip_test_util.h"
#include "vector/nrrd_writer.h"

namespace unveil {
namespace {

TEST(Materials, ReferenceCtNumbersFollowTheirDefinition) {
  EXPECT_EQ(materialInfo(Material::kAir).referenceHu, -1000.f);
  EXPECT_NEAR(materialInfo(Material::kLiquid).referenceHu, 0.f, 1e-3f);
  for (const MaterialInfo& m : materialTable()) {
    if (m.material == Material::kAir) continue;
    const float expected = 1000.f * (m.densityGPerCm3 * m.massAttenuationCm2PerG / 0.1837f - 1.f);
    EXPECT_NEAR(m.referenceHu, expected, 1e-2f) << m.name;
  }
  // Aluminium at 80 keV: 2.699 g/cm^3 * 0.2018 cm^2/g against water's 0.1837 cm^2/g.
  EXPECT_NEAR(materialInfo(Material::kAluminium).referenceHu, 1965.f, 1.f);
  EXPECT_GT(materialInfo(Material::kSteel).referenceHu, 20000.f);
  EXPECT_GT(materialInfo(Material::kCopper).referenceHu, materialInfo(Material::kSteel).referenceHu);
}

TEST(Materials, NamesAndSynonyms) {
  for (const MaterialInfo& m : materialTable()) EXPECT_EQ(materialByName(m.name), m.material);
  EXPECT_EQ(materialByName("Water"), Material::kLiquid);
  EXPECT_EQ(materialByName("aluminum"), Material::kAluminium);
  EXPECT_EQ(materialByName("metal"), Material::kSteel);
  EXPECT_EQ(materialByName("brass"), Material::kCopper);
  EXPECT_FALSE(materialByName("unobtainium"));
}

TEST(Calibration, PackedBagsUseThePackersNamedMaterialsExactly) {
  const Volume bag = test::packScaleVolume({8, 8, 8}, 1.f);
  const auto c = calibrationFromProvenance(bag);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->value(Material::kAir), 0.f);
  EXPECT_FLOAT_EQ(c->value(Material::kCeramic), 0.55f * kBagValueScale);
  EXPECT_FLOAT_EQ(c->value(Material::kSteel), 0.92f * kBagValueScale);
  EXPECT_FLOAT_EQ(c->value(Material::kGlass), 0.50f * kBagValueScale);
  EXPECT_FLOAT_EQ(c->value(Material::kLiquid), 0.28f * kBagValueScale);
  EXPECT_FLOAT_EQ(c->value(Material::kBattery), 0.80f * kBagValueScale);
  // Organic has no packer name: between plastic and ceramic, its neighbours by reference CT number.
  const float hPlastic = materialInfo(Material::kPlastic).referenceHu, hCeramic = materialInfo(Material::kCeramic).referenceHu;
  const float hOrganic = materialInfo(Material::kOrganic).referenceHu;
  const float expected = (0.33f + (0.55f - 0.33f) * (hOrganic - hPlastic) / (hCeramic - hPlastic)) * kBagValueScale;
  EXPECT_NEAR(c->value(Material::kOrganic), expected, 0.5f);
  // Copper lies beyond steel: the last segment extended, held within the scale.
  EXPECT_GT(c->value(Material::kCopper), c->value(Material::kSteel));
  EXPECT_LE(c->value(Material::kCopper), kBagValueScale);
}

TEST(Calibration, ThePackersRecordSurvivesTheNrrdFile) {
  const test::ScratchDir dir;
  const std::string spec = R"({"grid": {"dims": [32, 32, 32], "spacingMm": [2, 2, 2]},
    "suitcase": {"minMm": [4, 4, 4], "maxMm": [60, 60, 60], "handle": false, "wheels": false}})";
  const PackedBag bag = packBag(parsePackSpec(spec, dir.path()));
  const std::string* record = bag.volume.provenance.metadataValue(kPackMaterialsKey);
  ASSERT_NE(record, nullptr);
  EXPECT_NE(record->find("scale=60000; air=0; fabric=0.18"), std::string::npos) << *record;
  vector::NrrdWriteOptions options;
  options.keyValues = bag.keyValues;
  vector::writeNrrd(dir / "bag.nrrd", bag.volume, options);
  const Volume loaded = loadVolume(dir / "bag.nrrd");
  ASSERT_NE(loaded.provenance.metadataValue(kPackMaterialsKey), nullptr);
  const auto a = calibrationFromProvenance(bag.volume), b = calibrationFromProvenance(loaded);
  ASSERT_TRUE(a && b);
  for (const MaterialInfo& m : materialTable()) EXPECT_EQ(a->value(m.material), b->value(m.material)) << m.name;
  EXPECT_NE(b->source().find(std::string(kPackMaterialsKey)), std::string::npos);
}

TEST(Calibration, CtScansAreInHounsfieldUnitsClampedToTheStoredRange) {
  Volume ct(VoxelType::kFloat32, {4, 4, 4}, {1, 1, 1});
  ct.name = "ct";
  ct.provenance.format = "dicom";
  ct.provenance.metadata = {{"Modality", "CT"}, {"RescaleSlope", "1"}, {"RescaleIntercept", "-1024"},
                            {"BitsStored", "12"}, {"PixelRepresentation", "0"}};
  const auto c = calibrationFromProvenance(ct);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->value(Material::kAir), -1000.f);
  EXPECT_NEAR(c->value(Material::kLiquid), 0.f, 1e-3f);
  EXPECT_NEAR(c->value(Material::kAluminium), materialInfo(Material::kAluminium).referenceHu, 1e-2f);
  // 12 bits stored, intercept -1024: nothing above 4095 - 1024 = 3071 HU, so steel saturates there.
  EXPECT_EQ(c->value(Material::kSteel), 3071.f);
  EXPECT_EQ(c->ceilingValue(), 3071.f);
  EXPECT_EQ(c->floorValue(), -1024.f);

  ct.provenance.metadata.push_back({"RescaleType", "US"});
  std::string why;
  EXPECT_FALSE(calibrationFromProvenance(ct, &why));
  EXPECT_NE(why.find("RescaleType"), std::string::npos) << why;

  Volume mr = ct;
  mr.provenance.metadata = {{"Modality", "MR"}, {"BitsStored", "12"}};
  EXPECT_FALSE(calibrationFromProvenance(mr, &why));
  EXPECT_NE(why.find("modality 'MR'"), std::string::npos) << why;
}

TEST(Calibration, TheRealLungSeriesGetsHounsfieldUnits) {
  const Volume lung = loadVolume(test::sharedData("ct/lung_ct_cptac-lscc_C3N-00247"));
  const MaterialCalibration c = calibrationFor(lung);
  EXPECT_EQ(c.value(Material::kAir), -1000.f);
  EXPECT_EQ(c.ceilingValue(), 3071.f);  // BitsStored 12, RescaleIntercept -1024
  EXPECT_NE(c.source().find("Hounsfield"), std::string::npos);
}

TEST(Calibration, AVolumeWithoutAScaleIsRefusedWithWhatToGive) {
  Volume raw(VoxelType::kUint16, {4, 4, 4}, {1, 1, 1});
  raw.name = "scan";
  raw.provenance.format = "raw";
  try {
    calibrationFor(raw);
    FAIL() << "expected a TipError";
  } catch (const TipError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("refuses 'scan'"), std::string::npos) << m;
    EXPECT_NE(m.find("--material-scale"), std::string::npos) << m;
  }
  // With a profile it is calibrated: plastic lies between water and organic by reference CT number.
  const MaterialCalibration c = calibrationFor(raw, parseMaterialScale("air=0, organic=2600, water=2000, aluminium=9000, steel=40000"));
  EXPECT_EQ(c.value(Material::kLiquid), 2000.f);
  const float hw = materialInfo(Material::kLiquid).referenceHu, ho = materialInfo(Material::kOrganic).referenceHu,
              hp = materialInfo(Material::kPlastic).referenceHu;
  EXPECT_NEAR(c.value(Material::kPlastic), 2000.f + 600.f * (hp - hw) / (ho - hw), 0.5f);
  // Copper beyond steel: extended, then clamped to what uint16 holds.
  EXPECT_LE(c.value(Material::kCopper), 65535.f);
  EXPECT_GT(c.value(Material::kCopper), 40000.f);
  EXPECT_EQ(c.source(), "material-scale profile");
}

TEST(Calibration, MalformedProfilesAreRefusedNamingTheEntry) {
  auto refuses = [](const char* text, const char* needle) {
    try {
      parseMaterialScale(text);
      ADD_FAILURE() << "accepted '" << text << "'";
    } catch (const TipError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  refuses("organic=1,water=2,steel=3", "air is missing");
  refuses("air=0,water=1", "at least 2 more");
  refuses("air=0,water=1,kryptonite=2", "unknown material 'kryptonite'");
  refuses("air=0,water=x,steel=3", "needs a finite number");
  refuses("air=0,water=1,water=2,steel=3", "given twice");
  refuses("air=0,water=100,steel=50", "steel=50 must be above liquid=100");
  refuses("air=0,water=1e999,steel=3", "finite number");
  refuses(std::string(2000, 'a').c_str(), "longer than");
  Volume v(VoxelType::kUint8, {2, 2, 2}, {1, 1, 1});
  EXPECT_THROW(calibrationFor(v, parseMaterialScale("air=0,water=100,steel=300")), TipError);  // 300 > 255
}

TEST(Calibration, ThresholdsLieBetweenTheirMaterials) {
  const auto c = calibrationFromProvenance(test::packScaleVolume({4, 4, 4}, 1.f));
  ASSERT_TRUE(c);
  EXPECT_GT(c->occupiedThreshold(), c->value(Material::kAir));
  EXPECT_LT(c->occupiedThreshold(), c->value(Material::kFabric));
  EXPECT_GT(c->solidThreshold(), c->value(Material::kFabric));
  EXPECT_LT(c->solidThreshold(), c->value(Material::kLiquid));
  EXPECT_GT(c->opaqueThreshold(), c->value(Material::kPlastic));
  EXPECT_LT(c->opaqueThreshold(), c->value(Material::kGlass));
}

}  // namespace
}  // namespace unveil

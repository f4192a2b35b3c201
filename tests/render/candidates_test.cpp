// The threat-candidate search on synthetic calibrated bags with known objects, its bands, limits and weights, and
// the weights' fit.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "render/assist/candidate_fit.h"
#include "render/assist/candidates.h"
#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/pack/pack_spec.h"
#include "render/tip/material_calibration.h"

namespace unveil {
namespace {

using M = DemoMaterials;

MaterialCalibration packCalibration() {
  return packScaleCalibration("packed bag (test)", kBagValueScale, namedMaterials());
}

// A material's value in the packer's scale, as a normalised density.
float packValueOf(Material m) { return packCalibration().value(m) / kBagValueScale; }

Volume packBag(Vec3i dims, float spacingMm = 1.f) {
  Volume v(VoxelType::kUint16, dims, Vec3f{spacingMm, spacingMm, spacingMm});
  v.provenance.format = "pack";
  v.setValueRange(0.f, kBagValueScale);
  return v;
}

// The candidate whose centre is nearest `pointMm`, or nullptr when none lies within `withinMm`.
const Candidate* candidateNear(const CandidateSearch& s, Vec3f pointMm, float withinMm) {
  const Candidate* best = nullptr;
  float bestMm = withinMm;
  for (const Candidate& c : s.candidates) {
    const float d = length(c.centerMm - pointMm);
    if (d <= bestMm) {
      bestMm = d;
      best = &c;
    }
  }
  return best;
}

// A tube along x: outer radius, wall, from x0 to x1 about the line (y, z).
void paintTube(BagWriter& w, float x0, float x1, float y, float z, float radius, float wall, float material) {
  w.paint({x0 - 2, y - radius - 2, z - radius - 2}, {x1 + 2, y + radius + 2, z + radius + 2}, [&](Vec3f p) {
    const float r = std::hypot(p.y - y, p.z - z);
    const float d = std::max(std::max(r - radius, (radius - wall) - r), std::max(x0 - p.x, p.x - x1));
    return material * w.edge(d);
  });
}

// A steel blade 150 x 24 x 2.5 mm lying in clothes, off the voxel grid so its faces are partial voxels.
constexpr float kBladeLengthMm = 150.f, kBladeWidthMm = 24.f, kBladeThicknessMm = 2.5f;
const Vec3f kBladeLo{20.4f, 40.3f, 30.25f};
Vec3f bladeCenter() { return kBladeLo + Vec3f{kBladeLengthMm, kBladeWidthMm, kBladeThicknessMm} * 0.5f; }

Volume bladeBag(bool withClutter) {
  Volume v = packBag({200, 110, 64});
  BagWriter w(v);
  paintShell(w, {1, 1, 1}, {199, 109, 63}, 3.f, M::kPlastic);
  paintFabric(w, {5, 5, 5}, {195, 105, 28}, 7, M::kFabric);
  paintFabric(w, {5, 5, 34}, {195, 105, 59}, 8, M::kFabric);
  paintBox(w, kBladeLo, kBladeLo + Vec3f{kBladeLengthMm, kBladeWidthMm, kBladeThicknessMm}, M::kMetal);
  if (withClutter) {
    // A bottle of water (plastic wall) and three coins.
    paintTube(w, 40, 160, 85, 18, 14.f, 1.5f, M::kPlastic);
    paintCylinder(w, {42, 85, 18}, {158, 85, 18}, 12.5f, M::kLiquid);
    for (int i = 0; i < 3; ++i) {
      const Vec3f c{120.f + 26.f * static_cast<float>(i), 20.f, 45.f};
      paintCylinder(w, c, c + Vec3f{0, 0, 2.f}, 11.f, M::kMetal - 0.03f);
    }
  }
  return v;
}

TEST(CandidateBands, FollowTheCalibrationsMaterials) {
  for (const MaterialCalibration& c : {packCalibration(), hounsfieldCalibration("ct", -1024.f, 3071.f),
                                       hounsfieldCalibration("float ct", -1024.f, 40000.f)}) {
    SCOPED_TRACE(c.source());
    const CandidateBands b = candidateBands(c);
    const auto in = [&](CandidateClass k, Material m) {
      const int i = static_cast<int>(k);
      return c.value(m) >= b.lo[i] && c.value(m) < b.hi[i];
    };
    EXPECT_TRUE(in(CandidateClass::kLiquid, Material::kLiquid));
    EXPECT_TRUE(in(CandidateClass::kDenseOrganic, Material::kOrganic));
    EXPECT_TRUE(in(CandidateClass::kCeramicGlass, Material::kCeramic));
    EXPECT_TRUE(in(CandidateClass::kCeramicGlass, Material::kGlass));
    EXPECT_TRUE(in(CandidateClass::kMetal, Material::kSteel));
    EXPECT_TRUE(in(CandidateClass::kMetal, Material::kBattery));
    for (const Material benign : {Material::kAir, Material::kFabric, Material::kPaper, Material::kPlastic}) {
      for (int k = 0; k < kCandidateClassCount; ++k) EXPECT_FALSE(in(static_cast<CandidateClass>(k), benign)) << materialName(benign);
    }
    // Bands rise with the classes' densities and never overlap.
    EXPECT_LE(b.hi[static_cast<int>(CandidateClass::kLiquid)], b.lo[static_cast<int>(CandidateClass::kDenseOrganic)]);
    EXPECT_LE(b.hi[static_cast<int>(CandidateClass::kDenseOrganic)], b.lo[static_cast<int>(CandidateClass::kCeramicGlass)]);
    EXPECT_LE(b.hi[static_cast<int>(CandidateClass::kCeramicGlass)], b.lo[static_cast<int>(CandidateClass::kMetal)]);
  }
  // The packer's battery is lighter than its steel; a 12-bit CT saturates both at its top.
  const CandidateBands pack = candidateBands(packCalibration());
  ASSERT_TRUE(pack.batteryBand);
  EXPECT_GE(packCalibration().value(Material::kBattery), pack.batteryLo);
  EXPECT_LT(packCalibration().value(Material::kBattery), pack.batteryHi);
  EXPECT_GE(packCalibration().value(Material::kSteel), pack.batteryHi);
  EXPECT_FALSE(candidateBands(hounsfieldCalibration("ct", -1024.f, 3071.f)).batteryBand);
  EXPECT_TRUE(candidateBands(hounsfieldCalibration("float ct", -1024.f, 40000.f)).batteryBand);
}

TEST(Candidates, SteelBladeAmongClothesIsFoundMeasuredAndFirst) {
  const Volume bag = bladeBag(false);
  const CandidateSearch s = findCandidates(bag, packCalibration());
  EXPECT_FALSE(s.budgetExceeded);
  ASSERT_FALSE(s.candidates.empty());
  const Candidate& c = s.candidates.front();
  EXPECT_EQ(c.id, 1);
  EXPECT_EQ(c.materialClass, CandidateClass::kMetal);
  EXPECT_LT(length(c.centerMm - bladeCenter()), 1.5f);
  EXPECT_NEAR(c.features.lengthMm, kBladeLengthMm, 2.f);
  EXPECT_NEAR(c.features.extentMm.y, kBladeWidthMm, 2.f);
  EXPECT_NEAR(c.features.thicknessMm, kBladeThicknessMm, 1.5f);
  EXPECT_GT(c.features.elongation, 5.f);
  EXPECT_GT(c.features.flatness, 5.f);
  // Steel's density times the blade's volume, within the voxels its faces gain or lose.
  const float trueVolumeCm3 = kBladeLengthMm * kBladeWidthMm * kBladeThicknessMm / 1000.f;
  EXPECT_NEAR(c.features.volumeCm3, trueVolumeCm3, 0.35f * trueVolumeCm3);
  EXPECT_NEAR(c.features.massG, c.features.volumeCm3 * materialInfo(Material::kSteel).densityGPerCm3, 0.01f * c.features.massG);
  // The hand-chosen weights make it an alarm as well as the first; the built-in ones, fitted on bags where a steel
  // plate lies in every bag, rank it first but score a lone flat steel strip (a ruler's shape too) below the alarm.
  CandidateSettings byHand;
  byHand.weights = CandidateWeights::handChosen();
  const CandidateSearch hand = findCandidates(bag, packCalibration(), byHand);
  ASSERT_FALSE(hand.candidates.empty());
  EXPECT_LT(length(hand.candidates.front().centerMm - bladeCenter()), 1.5f);
  EXPECT_GE(hand.candidates.front().score, 0.5f);
  EXPECT_EQ(hand.candidates.front().features.voxels, c.features.voxels) << "the weights change scores, not regions";
  // The anchor is a voxel of the blade (a lens target inside it), the outline its box, the radius reaches its ends.
  for (int a = 0; a < 3; ++a) {
    const float lo[3] = {kBladeLo.x, kBladeLo.y, kBladeLo.z};
    const float size[3] = {kBladeLengthMm, kBladeWidthMm, kBladeThicknessMm};
    const float anchor[3] = {c.anchorMm.x, c.anchorMm.y, c.anchorMm.z};
    EXPECT_GE(anchor[a], lo[a] - 0.5f);
    EXPECT_LE(anchor[a], lo[a] + size[a] + 0.5f);
  }
  EXPECT_NEAR(c.outlineMm[0].x, c.boundsMinMm.x, 1e-4f);
  EXPECT_NEAR(c.outlineMm[7].z, c.boundsMaxMm.z, 1e-4f);
  EXPECT_GE(c.radiusMm, 0.5f * kBladeLengthMm);
  EXPECT_LT(c.radiusMm, 0.5f * kBladeLengthMm + 15.f);
  EXPECT_NE(c.why.find("metal"), std::string::npos);
  char lengthText[32];
  std::snprintf(lengthText, sizeof lengthText, "%.0f mm long", static_cast<double>(c.features.lengthMm));
  EXPECT_NE(c.why.find(lengthText), std::string::npos) << c.why;
  // No partial-volume rim of the blade or of the suitcase counts as an item of its own.
  for (const Candidate& other : s.candidates) {
    if (&other == &c) continue;
    EXPECT_GT(length(other.centerMm - bladeCenter()), 20.f) << other.why;
  }
}

TEST(Candidates, WaterBottleAndCoinsScoreBelowTheBlade) {
  const Volume bag = bladeBag(true);
  const CandidateSearch s = findCandidates(bag, packCalibration());
  ASSERT_FALSE(s.candidates.empty());
  EXPECT_LT(length(s.candidates.front().centerMm - bladeCenter()), 1.5f) << s.candidates.front().why;
  const float bladeScore = s.candidates.front().score;
  const Candidate* bottle = candidateNear(s, {100, 85, 18}, 6.f);
  ASSERT_NE(bottle, nullptr);
  EXPECT_EQ(bottle->materialClass, CandidateClass::kLiquid);
  EXPECT_NEAR(bottle->features.lengthMm, 116.f, 6.f);
  EXPECT_LT(bottle->score, bladeScore);
  int coins = 0;
  for (int i = 0; i < 3; ++i) {
    const Candidate* coin = candidateNear(s, {120.f + 26.f * static_cast<float>(i), 20.f, 46.f}, 3.f);
    if (!coin) continue;
    ++coins;
    EXPECT_EQ(coin->materialClass, CandidateClass::kMetal);
    EXPECT_LT(coin->score, bladeScore);
    EXPECT_LT(coin->score, 0.5f);
  }
  EXPECT_EQ(coins, 3);
  // Best first, ids in rank order.
  for (std::size_t i = 0; i < s.candidates.size(); ++i) {
    EXPECT_EQ(s.candidates[i].id, static_cast<int>(i) + 1);
    if (i > 0) {
      EXPECT_GE(s.candidates[i - 1].score, s.candidates[i].score);
    }
  }
  // Stable for one bag and one set of settings.
  const CandidateSearch again = findCandidates(bag, packCalibration());
  ASSERT_EQ(again.candidates.size(), s.candidates.size());
  for (std::size_t i = 0; i < s.candidates.size(); ++i) {
    EXPECT_EQ(again.candidates[i].features.voxels, s.candidates[i].features.voxels);
    EXPECT_EQ(again.candidates[i].score, s.candidates[i].score);
  }
}

// Ceramic mugs with a ceramic disc (60 mm across, 8 mm thick) standing upright behind them; `bridge` joins the disc
// to the front mug by a 2 x 2 mm ceramic stub, else a millimetre of air parts them (the mug's outer face at y = 90,
// the disc's front face at y = 91).
constexpr float kDiscRadiusMm = 30.f, kDiscThicknessMm = 8.f;
const Vec3f kDiscCenter{100.f, 95.f, 50.f};

Volume mugsBag(bool bridge) {
  Volume v = packBag({200, 150, 110});
  BagWriter w(v);
  paintFabric(w, {5, 5, 2}, {195, 145, 12}, 3, M::kFabric);
  paintMug(w, {100, 50, 12}, 40.f, 95.f, 6.f, M::kCeramic);
  paintMug(w, {35, 120, 12}, 22.f, 80.f, 5.f, M::kCeramic);
  const Vec3f a = kDiscCenter - Vec3f{0, 0.5f * kDiscThicknessMm, 0}, b = kDiscCenter + Vec3f{0, 0.5f * kDiscThicknessMm, 0};
  paintCylinder(w, a, b, kDiscRadiusMm, M::kCeramic);
  if (bridge) paintBox(w, {99, 88, 49}, {101, 92, 51}, M::kCeramic);
  return v;
}

TEST(Candidates, CeramicDiscBehindCeramicMugsIsItsOwnCandidate) {
  const float discVolumeCm3 = kPi * kDiscRadiusMm * kDiscRadiusMm * kDiscThicknessMm / 1000.f;
  for (const bool bridge : {false, true}) {
    SCOPED_TRACE(bridge ? "joined by a thin stub" : "a millimetre apart");
    const Volume bag = mugsBag(bridge);
    const CandidateSearch s = findCandidates(bag, packCalibration());
    const Candidate* disc = candidateNear(s, kDiscCenter, 3.f);
    ASSERT_NE(disc, nullptr);
    EXPECT_EQ(disc->materialClass, CandidateClass::kCeramicGlass);
    EXPECT_NEAR(disc->features.volumeCm3, discVolumeCm3, 0.2f * discVolumeCm3);
    EXPECT_NEAR(disc->features.thicknessMm, kDiscThicknessMm, 1.5f);
    EXPECT_GT(disc->features.flatness, 4.f);
    // A disc fills pi/4 of its square.
    EXPECT_NEAR(disc->features.solidity, kPi / 4.f, 0.08f);
    EXPECT_EQ(disc->why.find("pointed"), std::string::npos) << disc->why;
    // The mug in front is a candidate of its own, not merged into the disc.
    const Candidate* mug = candidateNear(s, {100, 50, 52}, 12.f);
    ASSERT_NE(mug, nullptr);
    EXPECT_NE(mug, disc);
    EXPECT_EQ(mug->materialClass, CandidateClass::kCeramicGlass);
    EXPECT_LT(mug->boundsMaxMm.y, kDiscCenter.y - 0.5f * kDiscThicknessMm + 2.f);
    // Under the hand-chosen weights the flat disc outscores the mugs around it. (The built-in ones, fitted where a
    // ceramic plate lies in every bag, rank flat solid ceramic below hollow mugs.)
    const auto byHand = [](const Candidate& c) {
      return candidateScore(CandidateWeights::handChosen(), c.materialClass, c.features);
    };
    for (const Candidate& c : s.candidates) {
      if (&c != disc && c.materialClass == CandidateClass::kCeramicGlass) {
        EXPECT_LT(byHand(c), byHand(*disc)) << c.why;
      }
    }
  }
}

// A ceramic four-pointed star (the library's shuriken: 100 mm across, inner radius 0.3 R, 8 mm thick, a 12 mm hole)
// lying flat, and a ceramic disc of the same thickness and area beside it.
constexpr float kStarRadiusMm = 50.f;
const Vec3f kStarCenter{70.f, 70.f, 30.f};
const Vec3f kStarDiscCenter{190.f, 70.f, 30.f};

Volume starBag() {
  Volume v = packBag({260, 140, 60});
  BagWriter w(v);
  paintFabric(w, {5, 5, 2}, {255, 135, 12}, 3, M::kFabric);
  ShurikenShape star;
  star.center = kStarCenter;
  star.normal = {0, 0, 1};
  star.right = normalize(Vec3f{1.f, 0.3f, 0.f});
  star.up = cross(star.normal, star.right);
  star.radiusMm = kStarRadiusMm;
  star.thicknessMm = 8.f;
  paintShuriken(w, star, M::kCeramic);
  // The star's area: eight triangles of the outer and inner radii 45 degrees apart, less the hole.
  const float starAreaMm2 = 8.f * 0.5f * kStarRadiusMm * 0.3f * kStarRadiusMm * std::sin(kPi / 4.f) -
                            kPi * std::pow(0.12f * kStarRadiusMm, 2.f);
  const float discRadiusMm = std::sqrt(starAreaMm2 / kPi);
  paintCylinder(w, kStarDiscCenter - Vec3f{0, 0, 4.f}, kStarDiscCenter + Vec3f{0, 0, 4.f}, discRadiusMm, M::kCeramic);
  return v;
}

TEST(Candidates, AStarFillsLittleOfItsBoxAndADiscPiOverFour) {
  const CandidateSearch s = findCandidates(starBag(), packCalibration());
  const Candidate* star = candidateNear(s, kStarCenter, 4.f);
  const Candidate* disc = candidateNear(s, kStarDiscCenter, 4.f);
  ASSERT_NE(star, nullptr);
  ASSERT_NE(disc, nullptr);
  EXPECT_GT(star->features.lengthMm, 1.3f * kStarRadiusMm);
  EXPECT_LT(star->features.lengthMm, 2.1f * kStarRadiusMm);
  EXPECT_GT(star->features.flatness, 6.f);
  // The same volume and thickness: what tells them apart is the share of the box they fill. The star's principal
  // axes are any two in its plane (it has four-fold symmetry): its box is from 71 to 100 mm a side, a fill of 0.2 to
  // 0.4 of it.
  EXPECT_NEAR(star->features.volumeCm3, disc->features.volumeCm3, 0.2f * disc->features.volumeCm3);
  EXPECT_NEAR(disc->features.solidity, kPi / 4.f, 0.08f);
  EXPECT_GT(star->features.solidity, 0.15f);
  EXPECT_LT(star->features.solidity, 0.45f);
  EXPECT_NE(star->why.find("pointed"), std::string::npos) << star->why;
  EXPECT_EQ(disc->why.find("pointed"), std::string::npos) << disc->why;
  // The points feature: (1 - solidity) times the flat share (ln flatness over ln of its cap, at most 1); weighted
  // alone, it ranks the star well above the disc.
  const auto x = candidateFeatureVector(star->materialClass, star->features);
  const float flatShare = std::min(1.f, std::log(star->features.flatness) / std::log(CandidateSettings::kFeatureRatioCap));
  EXPECT_NEAR(x[kCandidateClassCount + 7], (1.f - star->features.solidity) * flatShare, 1e-5f);
  EXPECT_GT(x[kCandidateClassCount + 7], 0.5f);
  CandidateWeights pointsOnly;
  pointsOnly.bias = -2.f;
  pointsOnly.points = 4.f;
  EXPECT_GT(candidateScore(pointsOnly, star->materialClass, star->features),
            candidateScore(pointsOnly, disc->materialClass, disc->features) + 0.25f);
}

// A capped steel pipe full of organic filler, along x; with `device`, a battery strapped on top and two copper wires
// from it into the cap.
const Vec3f kPipeCenter{100.f, 60.f, 50.f};

Volume pipeBag(bool device) {
  Volume v = packBag({200, 120, 100});
  BagWriter w(v);
  paintFabric(w, {5, 5, 2}, {195, 115, 20}, 5, M::kFabric);
  const float x0 = kPipeCenter.x - 90.f, x1 = kPipeCenter.x + 90.f;
  paintCylinder(w, {x0 + 3, kPipeCenter.y, kPipeCenter.z}, {x1 - 3, kPipeCenter.y, kPipeCenter.z}, 13.3f,
                packValueOf(Material::kOrganic));
  paintTube(w, x0, x1, kPipeCenter.y, kPipeCenter.z, 16.7f, 3.4f, M::kMetal);
  paintCylinder(w, {x1 - 4, kPipeCenter.y, kPipeCenter.z}, {x1, kPipeCenter.y, kPipeCenter.z}, 16.7f, M::kMetal);
  paintCylinder(w, {x0, kPipeCenter.y, kPipeCenter.z}, {x0 + 4, kPipeCenter.y, kPipeCenter.z}, 16.7f, M::kMetal);
  if (device) {
    const Vec3f batteryLo{110.f, 47.f, 67.f}, batteryHi{158.5f, 73.5f, 84.5f};
    paintBox(w, batteryLo, batteryHi, M::kBattery);
    const float copper = packValueOf(Material::kCopper);
    for (const float y : {54.f, 66.f}) {
      const Vec3f path[] = {{159.f, y, 80.f}, {180.f, y, 82.f}, {192.f, y, 70.f}, {189.f, y, 56.f}};
      for (int i = 0; i + 1 < 4; ++i) paintCylinder(w, path[i], path[i + 1], 1.1f, copper);
    }
  }
  return v;
}

TEST(Candidates, PipeWithWiresAndBatteryOutscoresALonePipe) {
  const CandidateSearch wired = findCandidates(pipeBag(true), packCalibration());
  const CandidateSearch lone = findCandidates(pipeBag(false), packCalibration());
  // The filler sits at the pipe's centre too: take the metal one.
  const auto metalAtPipe = [](const CandidateSearch& s) {
    const Candidate* found = nullptr;
    for (const Candidate& c : s.candidates) {
      if (c.materialClass == CandidateClass::kMetal && length(c.centerMm - kPipeCenter) < 6.f) found = &c;
    }
    return found;
  };
  const Candidate* wiredPipe = metalAtPipe(wired);
  const Candidate* lonePipe = metalAtPipe(lone);
  ASSERT_NE(lonePipe, nullptr);
  ASSERT_NE(wiredPipe, nullptr);
  EXPECT_TRUE(wiredPipe->features.wiresAndPower) << wiredPipe->why;
  EXPECT_FALSE(lonePipe->features.wiresAndPower);
  EXPECT_NEAR(wiredPipe->features.lengthMm, 180.f, 12.f);
  EXPECT_LT(wiredPipe->features.thicknessMm, 8.f);
  // The hand-chosen weights score wires and power as the strongest sign; the built-in ones, fitted on bags where
  // the flag says little, all but ignore it (docs/assist.md).
  const CandidateWeights hand = CandidateWeights::handChosen();
  EXPECT_GT(candidateScore(hand, wiredPipe->materialClass, wiredPipe->features),
            candidateScore(hand, lonePipe->materialClass, lonePipe->features) + 0.1f);
  EXPECT_NE(wiredPipe->why.find("wires"), std::string::npos);
  // The battery is found as a battery; the filler as dense organic.
  const Candidate* battery = candidateNear(wired, {134.f, 60.f, 76.f}, 5.f);
  ASSERT_NE(battery, nullptr);
  EXPECT_TRUE(battery->features.batteryLike) << battery->why;
  bool filler = false;
  for (const Candidate& c : lone.candidates) {
    filler = filler || (c.materialClass == CandidateClass::kDenseOrganic && length(c.centerMm - kPipeCenter) < 6.f);
  }
  EXPECT_TRUE(filler);
}

TEST(Candidates, PipeWithWiresAndBatteryInHounsfieldUnits) {
  // A 12-bit CT: battery and steel both at the top of the range, so the battery is told by its size and shape.
  Volume v(VoxelType::kFloat32, {120, 80, 70}, {1.f, 1.f, 1.f});
  const MaterialCalibration ct = hounsfieldCalibration("ct", -1024.f, 3071.f);
  float* p = v.voxels<float>();
  for (std::uint64_t i = 0; i < v.voxelCount(); ++i) p[i] = -1000.f;
  const auto fill = [&](Vec3i lo, Vec3i hi, float hu) {
    for (int z = lo.z; z < hi.z; ++z)
      for (int y = lo.y; y < hi.y; ++y)
        for (int x = lo.x; x < hi.x; ++x) p[v.index(x, y, z)] = hu;
  };
  // A square steel pipe of 3 mm walls, a battery 4 mm above it, and a wire of 2 x 2 mm from the battery to the pipe.
  fill({10, 30, 20}, {110, 54, 44}, 3071.f);
  fill({10, 33, 23}, {110, 51, 41}, ct.value(Material::kOrganic));
  fill({50, 32, 48}, {90, 52, 64}, 3071.f);
  fill({90, 41, 56}, {112, 43, 58}, 3071.f);
  fill({110, 41, 40}, {112, 43, 58}, 3071.f);
  const CandidateSearch s = findCandidates(v, ct);
  const Candidate* pipe = nullptr;
  for (const Candidate& c : s.candidates) {
    if (c.materialClass == CandidateClass::kMetal && length(c.centerMm - Vec3f{60, 42, 32}) < 5.f) pipe = &c;
  }
  ASSERT_NE(pipe, nullptr);
  EXPECT_TRUE(pipe->features.wiresAndPower) << pipe->why;
  // Without the wire the battery is only a battery.
  fill({90, 41, 56}, {112, 43, 58}, -1000.f);
  fill({110, 41, 40}, {112, 43, 58}, -1000.f);
  for (const Candidate& c : findCandidates(v, ct).candidates) EXPECT_FALSE(c.features.wiresAndPower) << c.why;
}

TEST(Candidates, EmptyBagsGiveNothing) {
  const Volume empty = packBag({64, 64, 64});
  const CandidateSearch s = findCandidates(empty, packCalibration());
  EXPECT_TRUE(s.candidates.empty());
  EXPECT_FALSE(s.budgetExceeded);
  // Clothes and a suitcase shell hold nothing threat-like either.
  Volume clothes = packBag({96, 96, 64});
  BagWriter w(clothes);
  paintShell(w, {1, 1, 1}, {95, 95, 63}, 3.f, M::kPlastic);
  paintFabric(w, {5, 5, 5}, {91, 91, 59}, 2, M::kFabric);
  EXPECT_TRUE(findCandidates(clothes, packCalibration()).candidates.empty());
  // A volume without voxels.
  EXPECT_TRUE(findCandidates(Volume(), packCalibration()).candidates.empty());
}

// The regions are split and measured by as many threads as asked: the candidates are the same, field for field.
TEST(Candidates, EveryThreadCountFindsTheSameCandidates) {
  for (const Volume& bag : {mugsBag(true), pipeBag(true), starBag()}) {
    CandidateSettings one;
    one.threads = 1;
    const CandidateSearch a = findCandidates(bag, packCalibration(), one);
    ASSERT_FALSE(a.candidates.empty());
    for (const int threads : {2, 3, 8, 0}) {
      CandidateSettings many;
      many.threads = threads;
      const CandidateSearch b = findCandidates(bag, packCalibration(), many);
      ASSERT_EQ(b.candidates.size(), a.candidates.size()) << threads << " threads";
      for (std::size_t i = 0; i < a.candidates.size(); ++i) {
        const Candidate &x = a.candidates[i], &y = b.candidates[i];
        EXPECT_EQ(x.id, y.id);
        EXPECT_EQ(x.materialClass, y.materialClass);
        EXPECT_EQ(x.features.voxels, y.features.voxels);
        EXPECT_EQ(x.features.thicknessMm, y.features.thicknessMm);
        EXPECT_EQ(x.features.lengthMm, y.features.lengthMm);
        EXPECT_EQ(x.features.wiresAndPower, y.features.wiresAndPower);
        EXPECT_EQ(x.score, y.score);
        EXPECT_EQ(x.why, y.why);
        EXPECT_EQ(x.anchorMm.x, y.anchorMm.x);
        EXPECT_EQ(x.anchorMm.y, y.anchorMm.y);
        EXPECT_EQ(x.anchorMm.z, y.anchorMm.z);
      }
    }
  }
}

TEST(Candidates, BudgetStopsTheSearchAndSaysSo) {
  const Volume bag = bladeBag(true);
  CandidateSettings settings;
  settings.budgetMs = 0.0;
  const CandidateSearch s = findCandidates(bag, packCalibration(), settings);
  EXPECT_TRUE(s.budgetExceeded);
  EXPECT_TRUE(s.candidates.empty());
  settings.budgetMs = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(findCandidates(bag, packCalibration(), settings).budgetExceeded);
  settings.budgetMs = 1e9;
  EXPECT_FALSE(findCandidates(bag, packCalibration(), settings).budgetExceeded);
}

TEST(Candidates, SettingsBoundTheList) {
  const Volume bag = bladeBag(true);
  CandidateSettings settings;
  settings.maxCandidates = 2;
  const CandidateSearch two = findCandidates(bag, packCalibration(), settings);
  EXPECT_EQ(two.candidates.size(), 2u);
  settings.maxCandidates = 0;
  EXPECT_TRUE(findCandidates(bag, packCalibration(), settings).candidates.empty());
  // Above the coins' volume only the blade and the bottle remain.
  settings.maxCandidates = 16;
  settings.minVolumeCm3 = 5.f;
  const CandidateSearch big = findCandidates(bag, packCalibration(), settings);
  for (const Candidate& c : big.candidates) EXPECT_GE(c.features.volumeCm3, 5.f);
  EXPECT_EQ(big.candidates.size(), 2u);
}

TEST(Candidates, HostileVolumesNeverBreakTheSearch) {
  for (const VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    Volume one(type, {1, 1, 1}, {1.f, 1.f, 1.f});
    one.setRaw(0, 0, 0, type == VoxelType::kUint8 ? 255.f : 60000.f);
    CandidateSettings settings;
    settings.minVolumeCm3 = 0.f;
    const CandidateSearch s = findCandidates(one, packCalibration(), settings);
    ASSERT_LE(s.candidates.size(), 1u);
    if (!s.candidates.empty()) {
      EXPECT_EQ(s.candidates[0].features.voxels, 1);
      EXPECT_TRUE(std::isfinite(s.candidates[0].score));
    }
  }
  // NaN and infinite voxels are nothing; a steel block among them is still found, its mean value finite.
  Volume f(VoxelType::kFloat32, {40, 40, 40}, {1.f, 1.f, 1.f});
  float* p = f.voxels<float>();
  for (std::uint64_t i = 0; i < f.voxelCount(); ++i) {
    p[i] = (i % 3 == 0) ? std::numeric_limits<float>::quiet_NaN() : (i % 3 == 1 ? std::numeric_limits<float>::infinity() : -1000.f);
  }
  for (int z = 10; z < 30; ++z)
    for (int y = 10; y < 30; ++y)
      for (int x = 10; x < 30; ++x) p[f.index(x, y, z)] = 3071.f;
  const CandidateSearch s = findCandidates(f, hounsfieldCalibration("ct", -1024.f, 3071.f));
  ASSERT_FALSE(s.candidates.empty());
  EXPECT_EQ(s.candidates[0].materialClass, CandidateClass::kMetal);
  EXPECT_TRUE(std::isfinite(s.candidates[0].features.meanValue));
  EXPECT_NEAR(s.candidates[0].features.lengthMm, 20.f, 2.f);
  // Huge voxels: every figure finite, every score within [0, 1].
  Volume huge = bladeBag(true);
  huge.setSpacingMm({1e6f, 1e6f, 1e6f});
  const CandidateSearch h = findCandidates(huge, packCalibration());
  ASSERT_FALSE(h.candidates.empty());
  for (const Candidate& c : h.candidates) {
    EXPECT_TRUE(std::isfinite(c.features.volumeCm3) && std::isfinite(c.features.massG) && std::isfinite(c.radiusMm));
    EXPECT_GE(c.score, 0.f);
    EXPECT_LE(c.score, 1.f);
  }
}

// A volume of more runs than the labelling keeps (every other voxel along x dense, the rest air: a run per voxel)
// stops the search with runsLimited, however many slabs share the labelling, and one of an eighth of the runs does
// not.
TEST(Candidates, TheRunLimitHoldsForEverySlabCount) {
  const int dx = 512, dy = 256;
  const int overPlanes = static_cast<int>(CandidateSettings::kMaxRuns / (dx / 2 * dy)) + 2;
  const auto steel = static_cast<std::uint16_t>(std::lround(M::kMetal * kBagValueScale));
  Volume v = packBag({dx, dy, overPlanes});
  std::uint16_t* p = v.voxels<std::uint16_t>();
  for (std::uint64_t i = 0; i < v.voxelCount(); i += 2) p[i] = steel;
  for (const int threads : {1, 4}) {
    CandidateSettings settings;
    settings.threads = threads;
    settings.budgetMs = 1e9;
    const CandidateSearch s = findCandidates(v, packCalibration(), settings);
    EXPECT_TRUE(s.runsLimited) << threads << " threads";
    EXPECT_FALSE(s.budgetExceeded) << threads << " threads";
    EXPECT_TRUE(s.candidates.empty());
  }
  Volume under = packBag({dx, dy, overPlanes / 8});
  std::uint16_t* q = under.voxels<std::uint16_t>();
  for (std::uint64_t i = 0; i < under.voxelCount(); i += 2) q[i] = steel;
  CandidateSettings four;
  four.threads = 4;
  four.budgetMs = 1e9;
  EXPECT_FALSE(findCandidates(under, packCalibration(), four).runsLimited);
}

TEST(CandidateWeights, JsonRoundTripsAndRefusesWhatIsNotTheFormat) {
  CandidateWeights w = CandidateWeights::builtIn();
  w.flatness = 0.125f;
  w.classWeight[2] = -3.5f;
  w.solidity = -1.75f;
  w.points = 2.5f;
  w.logVolumeSquared = 0.0625f;
  const CandidateWeights back = parseCandidateWeights(candidateWeightsJson(w));
  EXPECT_EQ(back.bias, w.bias);
  EXPECT_EQ(back.classWeight, w.classWeight);
  EXPECT_EQ(back.logMassG, w.logMassG);
  EXPECT_EQ(back.logLengthMm, w.logLengthMm);
  EXPECT_EQ(back.thinness, w.thinness);
  EXPECT_EQ(back.elongation, w.elongation);
  EXPECT_EQ(back.flatness, w.flatness);
  EXPECT_EQ(back.wiresAndPower, w.wiresAndPower);
  EXPECT_EQ(back.solidity, w.solidity);
  EXPECT_EQ(back.points, w.points);
  EXPECT_EQ(back.logVolumeSquared, w.logVolumeSquared);

  const std::string good = candidateWeightsJson(CandidateWeights::builtIn());
  const auto refusal = [](const std::string& text) {
    try {
      parseCandidateWeights(text);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  const auto with = [&](const std::string& key, const std::string& value) {
    const std::size_t at = good.find("\"" + key + "\"");
    const std::size_t colon = good.find(':', at);
    const std::size_t end = good.find_first_of(",\n}", colon + 2);
    return good.substr(0, colon + 1) + " " + value + good.substr(end);
  };
  EXPECT_NE(refusal(good.substr(0, good.size() - 1) + ", \"extra\": 1}").find("'extra'"), std::string::npos);
  EXPECT_NE(refusal(with("thinness", "1e400")).find("'thinness'"), std::string::npos) << refusal(with("thinness", "1e400"));
  EXPECT_NE(refusal(with("elongation", "\"big\"")).find("'elongation'"), std::string::npos);
  EXPECT_NE(refusal(with("bias", "5000")).find("'bias'"), std::string::npos);
  EXPECT_NE(refusal(with("metal", "1e39")).find("'classWeight.metal'"), std::string::npos);
  EXPECT_NE(refusal(with("liquid", "1") + "").find("accepted"), std::string::npos);
  std::string noFlatness = good;
  const std::size_t line = noFlatness.rfind('\n', noFlatness.find("\"flatness\"")) + 1;
  noFlatness.erase(line, noFlatness.find('\n', line) + 1 - line);
  EXPECT_NE(refusal(noFlatness).find("'flatness' is missing"), std::string::npos) << noFlatness;
  for (const char* key : {"solidity", "points", "logVolumeSquared"}) {
    std::string without = good;
    const std::size_t at = without.rfind('\n', without.find(std::string("\"") + key + "\"")) + 1;
    const std::size_t end = without.find('\n', at);
    // The last key has no comma after it: drop the one before it instead.
    if (without[end - 1] == ',') without.erase(at, end + 1 - at);
    else without.erase(without.rfind(',', at), end - without.rfind(',', at));
    EXPECT_NE(refusal(without).find(std::string("'") + key + "' is missing"), std::string::npos) << without;
    EXPECT_NE(refusal(with(key, "\"1\"")).find(std::string("'") + key + "'"), std::string::npos);
  }
  std::string badClass = good;
  badClass.replace(badClass.find("\"liquid\""), 8, "\"water\"");
  EXPECT_NE(refusal(badClass).find("'classWeight.water'"), std::string::npos);
  EXPECT_NE(refusal("[1, 2]").find("object"), std::string::npos);
  EXPECT_NE(refusal("{\"bias\": ").find("JSON"), std::string::npos);
  EXPECT_NE(refusal(std::string(kMaxCandidateWeightsJsonBytes + 1, ' ')).find("longer"), std::string::npos);
  EXPECT_EQ(refusal(good), "accepted");
}

// The built-in set is the bench's fit, written in bench/assist/fitted_weights.json; the two cannot drift apart. The
// names a setting may give stand for the two sets in code.
TEST(CandidateWeights, TheBuiltInSetIsTheBenchFitAndTheNamesResolve) {
  std::ifstream in(std::filesystem::path(UNVEIL_SOURCE_DIR) / "bench/assist/fitted_weights.json", std::ios::binary);
  ASSERT_TRUE(in);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const CandidateWeights fitted = parseCandidateWeights(text);
  const CandidateWeights builtIn = CandidateWeights::builtIn();
  const auto near = [](float a, float b) { return std::fabs(a - b) <= 1e-5f * std::max(1.f, std::fabs(b)); };
  EXPECT_TRUE(near(builtIn.bias, fitted.bias)) << builtIn.bias << " " << fitted.bias;
  const auto a = candidateWeightVector(builtIn), b = candidateWeightVector(fitted);
  for (std::size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(near(a[k], b[k])) << "weight " << k << ": " << a[k] << " " << b[k];
  ASSERT_TRUE(namedCandidateWeights("built-in").has_value());
  EXPECT_EQ(candidateWeightsJson(*namedCandidateWeights("built-in")), candidateWeightsJson(builtIn));
  ASSERT_TRUE(namedCandidateWeights("hand-chosen").has_value());
  EXPECT_EQ(namedCandidateWeights("hand-chosen")->wiresAndPower, CandidateWeights::handChosen().wiresAndPower);
  EXPECT_NE(candidateWeightsJson(CandidateWeights::handChosen()), candidateWeightsJson(builtIn));
  EXPECT_FALSE(namedCandidateWeights("fitted_weights.json").has_value());
  EXPECT_FALSE(namedCandidateWeights("").has_value());
}

TEST(CandidateWeights, TheScoreIsTheLogisticOfTheWeightedFeatures) {
  CandidateFeatures f;
  f.massG = std::exp(2.f) - 1.f;
  f.lengthMm = 100.f;
  f.thicknessMm = 25.f;
  f.elongation = 100.f;  // capped
  f.flatness = 2.f;
  f.wiresAndPower = true;
  f.solidity = 0.25f;
  f.volumeCm3 = std::exp(1.5f);
  CandidateWeights w;
  w.bias = -1.f;
  w.classWeight = {0.5f, 0.f, 0.f, 0.f};
  w.logMassG = 1.f;
  w.thinness = 2.f;
  w.elongation = 1.f;
  w.flatness = 1.f;
  w.wiresAndPower = 0.25f;
  w.solidity = -2.f;
  w.points = 3.f;
  w.logVolumeSquared = -0.5f;
  const double points = 0.75 * std::log(2.0) / std::log(CandidateSettings::kFeatureRatioCap);
  const double z = -1.0 + 0.5 + 2.0 + 2.0 * 0.75 + std::log(CandidateSettings::kFeatureRatioCap) + std::log(2.0) + 0.25 -
                   2.0 * 0.25 + 3.0 * points - 0.5 * 1.5 * 1.5;
  EXPECT_NEAR(candidateScore(w, CandidateClass::kMetal, f), 1.0 / (1.0 + std::exp(-z)), 1e-5);
  EXPECT_NEAR(candidateScore(w, CandidateClass::kLiquid, f), 1.0 / (1.0 + std::exp(-(z - 0.5))), 1e-5);
}

// Candidates of two kinds: threats long, heavy and flat, the rest not; the fit must rank every threat first.
std::vector<LabelledCandidate> separableSamples() {
  std::vector<LabelledCandidate> samples;
  for (int i = 0; i < 40; ++i) {
    LabelledCandidate c;
    c.positive = i % 4 == 0;
    c.materialClass = static_cast<CandidateClass>(i % kCandidateClassCount);
    const float jitter = static_cast<float>((i * 37) % 11) / 11.f;
    c.features.massG = c.positive ? 150.f + 100.f * jitter : 5.f + 30.f * jitter;
    c.features.lengthMm = c.positive ? 160.f + 40.f * jitter : 30.f + 60.f * jitter;
    c.features.thicknessMm = c.positive ? 2.f + jitter : 10.f + 20.f * jitter;
    c.features.elongation = c.positive ? 6.f : 1.5f + jitter;
    c.features.flatness = c.positive ? 8.f : 1.f + jitter;
    c.features.wiresAndPower = false;
    samples.push_back(c);
  }
  return samples;
}

TEST(CandidateFit, LogisticRegressionSeparatesThreatsAndIsDeterministic) {
  const auto samples = separableSamples();
  const CandidateFit fit = fitCandidateWeights(samples);
  EXPECT_EQ(fit.positives, 10);
  EXPECT_EQ(fit.negatives, 30);
  EXPECT_LT(fit.logLoss, 0.1);
  float lowestThreat = 1.f, highestOther = 0.f;
  for (const LabelledCandidate& s : samples) {
    const float score = candidateScore(fit.weights, s.materialClass, s.features);
    if (s.positive) lowestThreat = std::min(lowestThreat, score);
    else highestOther = std::max(highestOther, score);
  }
  EXPECT_GT(lowestThreat, 0.5f);
  EXPECT_LT(highestOther, 0.5f);
  // A constant feature (wires) gets no weight; the same samples give the same weights, which parse back.
  EXPECT_EQ(fit.weights.wiresAndPower, 0.f);
  const CandidateFit again = fitCandidateWeights(samples);
  EXPECT_EQ(candidateWeightsJson(again.weights), candidateWeightsJson(fit.weights));
  EXPECT_EQ(candidateWeightsJson(parseCandidateWeights(candidateWeightsJson(fit.weights))), candidateWeightsJson(fit.weights));
  // Fewer iterations fit worse.
  CandidateFitSettings brief;
  brief.iterations = 5;
  EXPECT_GT(fitCandidateWeights(samples, brief).logLoss, fit.logLoss);
}

// A threat found in nine parts in one bag and one found whole in another, the whole one just like three other
// candidates: with each positive weighing its share of its bag, the whole one counts as much as the nine together
// and scores higher than when every positive weighs 1 (near 5 / 8 against 1 / 4).
// A prior: the ridge pulls towards its weights instead of zero, and a feature the samples hold constant (no sample
// has wires and power here) keeps the prior's weight instead of none.
TEST(CandidateFit, APriorKeepsWhatTheSamplesDoNotTell) {
  const auto samples = separableSamples();
  CandidateFitSettings towardsHand;
  towardsHand.prior = CandidateWeights::handChosen();
  const CandidateFit weak = fitCandidateWeights(samples, towardsHand);
  EXPECT_FLOAT_EQ(weak.weights.wiresAndPower, CandidateWeights::handChosen().wiresAndPower);
  EXPECT_EQ(fitCandidateWeights(samples).weights.wiresAndPower, 0.f);
  EXPECT_LT(weak.logLoss, 0.1) << "a weak pull still fits the samples";
  // A strong pull stays near the prior; the same pull towards zero does not.
  const auto distanceToHand = [](const CandidateWeights& w) {
    const auto a = candidateWeightVector(w), b = candidateWeightVector(CandidateWeights::handChosen());
    double d = 0.0;
    for (std::size_t k = 0; k < a.size(); ++k) d += (a[k] - b[k]) * (a[k] - b[k]);
    return std::sqrt(d);
  };
  towardsHand.l2 = 1.5;
  CandidateFitSettings towardsZero;
  towardsZero.l2 = 1.5;
  const double strong = distanceToHand(fitCandidateWeights(samples, towardsHand).weights);
  const double zero = distanceToHand(fitCandidateWeights(samples, towardsZero).weights);
  EXPECT_LT(strong, 0.5 * zero) << strong << " against " << zero;
}

TEST(CandidateFit, EveryThreatBagWeighsAlikeWhateverItsParts) {
  std::vector<LabelledCandidate> samples;
  const auto add = [&](CandidateClass c, float massG, float flatness, bool positive, double share) {
    LabelledCandidate s;
    s.materialClass = c;
    s.features.massG = massG;
    s.features.lengthMm = 100.f;
    s.features.thicknessMm = 5.f;
    s.features.elongation = 2.f;
    s.features.flatness = flatness;
    s.positive = positive;
    s.bagShare = share;
    samples.push_back(s);
  };
  for (int i = 0; i < 9; ++i) add(CandidateClass::kMetal, 200.f + 5.f * static_cast<float>(i), 1.5f, true, 1.0 / 9.0);
  add(CandidateClass::kCeramicGlass, 30.f, 8.f, true, 1.0);
  // Three other candidates just like the whole one: its score is a share of the four, which the weights decide.
  for (int i = 0; i < 3; ++i) add(CandidateClass::kCeramicGlass, 30.f, 8.f, false, 1.0);
  for (int i = 0; i < 60; ++i) {
    add(static_cast<CandidateClass>(i % kCandidateClassCount), 20.f + 7.f * static_cast<float>(i % 13), 1.f + 0.05f * static_cast<float>(i % 7),
        false, 1.0);
  }
  const CandidateFit shared = fitCandidateWeights(samples);
  std::vector<LabelledCandidate> plain = samples;
  for (LabelledCandidate& s : plain) s.bagShare = 1.0;
  const CandidateFit counted = fitCandidateWeights(plain);
  const LabelledCandidate& whole = samples[9];
  EXPECT_GT(candidateScore(shared.weights, whole.materialClass, whole.features), 0.5f);
  EXPECT_LT(candidateScore(counted.weights, whole.materialClass, whole.features), 0.35f);
  // Shares only weigh positives against each other: all of them 1 is the plain fit, all of them 0.5 too.
  for (LabelledCandidate& s : plain) s.bagShare = 0.5;
  EXPECT_EQ(candidateWeightsJson(fitCandidateWeights(plain).weights), candidateWeightsJson(counted.weights));
}

TEST(CandidateFit, RefusesSamplesOfOneKindAndSettingsOutOfRange) {
  auto samples = separableSamples();
  std::vector<LabelledCandidate> negatives;
  for (const auto& s : samples) {
    if (!s.positive) negatives.push_back(s);
  }
  EXPECT_THROW(fitCandidateWeights(negatives), std::invalid_argument);
  EXPECT_THROW(fitCandidateWeights({}), std::invalid_argument);
  CandidateFitSettings bad;
  bad.iterations = 0;
  EXPECT_THROW(fitCandidateWeights(samples, bad), std::invalid_argument);
  bad = {};
  bad.learningRate = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(fitCandidateWeights(samples, bad), std::invalid_argument);
  // A ridge the step would overshoot (every weight's distance to the prior growing each step) is refused.
  bad = {};
  bad.l2 = 50.0;
  EXPECT_THROW(fitCandidateWeights(samples, bad), std::invalid_argument);
  bad.learningRate = 0.01;
  EXPECT_NO_THROW(fitCandidateWeights(samples, bad));
}

TEST(CandidateFit, LabelsCandidatesByTheThreatsBox) {
  CandidateSearch search;
  Candidate inside, outside, alsoInside;
  inside.centerMm = {10, 20, 30};
  outside.centerMm = {10, 20, 41};
  alsoInside.centerMm = {19, 39, 39};
  search.candidates = {inside, outside, alsoInside};
  const std::array<Vec3f, 2> box{Vec3f{0, 0, 0}, Vec3f{20, 40, 40}};
  const auto labelled = labelCandidates(search, box);
  ASSERT_EQ(labelled.size(), 3u);
  EXPECT_TRUE(labelled[0].positive);
  EXPECT_FALSE(labelled[1].positive);
  EXPECT_TRUE(labelled[2].positive);
  // The bag's two positives share it.
  EXPECT_DOUBLE_EQ(labelled[0].bagShare, 0.5);
  EXPECT_DOUBLE_EQ(labelled[2].bagShare, 0.5);
  for (const auto& l : labelCandidates(search, std::nullopt)) EXPECT_FALSE(l.positive);
}

TEST(CandidateFit, BagListParsesStrictly) {
  const auto bags = parseFitBagList(
      R"({"bags": [{"file": "a.nrrd", "threatBoxMm": [[1, 2, 3], [4, 5, 6]]}, {"file": "/data/clean.nrrd", "threatBoxMm": null},
                   {"file": "b.nrrd", "materialScale": "air=0,water=100,steel=900"}]})",
      "/lists");
  ASSERT_EQ(bags.size(), 3u);
  EXPECT_EQ(bags[0].file, std::filesystem::path("/lists/a.nrrd"));
  ASSERT_TRUE(bags[0].threatBoxMm.has_value());
  EXPECT_EQ((*bags[0].threatBoxMm)[1].z, 6.f);
  EXPECT_EQ(bags[1].file, std::filesystem::path("/data/clean.nrrd"));
  EXPECT_FALSE(bags[1].threatBoxMm.has_value());
  EXPECT_EQ(bags[2].materialScale.value_or(""), "air=0,water=100,steel=900");
  const auto refusal = [](const std::string& text) {
    try {
      parseFitBagList(text, "/");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(refusal(R"({"bags": [{"file": "a", "box": 1}]})").find("'box'"), std::string::npos);
  EXPECT_NE(refusal(R"({"bags": [], "extra": 1})").find("'extra'"), std::string::npos);
  EXPECT_NE(refusal(R"({"bags": [{"file": "a"}, {"file": "b", "threatBoxMm": [[5, 0, 0], [4, 1, 1]]}]})").find("bags[1]"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"bags": [{"file": "a", "threatBoxMm": [[0, 0], [4, 1, 1]]}]})").find("threatBoxMm"), std::string::npos);
  EXPECT_NE(refusal(R"({"bags": [{"threatBoxMm": null}]})").find("'file'"), std::string::npos);
  EXPECT_NE(refusal(R"({"bags": {}})").find("'bags'"), std::string::npos);
  EXPECT_NE(refusal("[[[[[[[[[[1]]]]]]]]]]").find("deeper"), std::string::npos);
}

}  // namespace
}  // namespace unveil

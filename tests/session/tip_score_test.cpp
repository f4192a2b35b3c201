// Scoring a decision on a projected threat: a hit is a suspect mark within 20 mm of the threat's own voxels (a mark
// inside its bounding sphere but 100 mm from a knife is a miss); the answer says what was projected, where, how
// near the nearest mark came, and carries the point and outline the client opens the lens on and draws.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "render/pack/bag_packer.h"
#include "render/tip/threat_model.h"
#include "session/tip_score.h"
#include "tests/tip/tip_test_util.h"

namespace unveil::session {
namespace {

Projection knife() {
  Volume bag = test::shelfBag(128, 3.f, false);
  bag.provenance.metadata.push_back({std::string(kPackSuitcaseKey), "[2, 2, 2] - [382, 382, 382] mm, wall 3 mm"});
  return projectThreat(bag, *calibrationFromProvenance(bag), *findThreat("kitchen-knife"), 7);
}

protocol::ScreeningMark markAt(Vec3f p) { return protocol::ScreeningMark{{p.x, p.y, p.z}, std::nullopt, std::nullopt}; }

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST(TipScore, AMarkBesideTheBladeInsideTheSphereIsAMissAndANearOneAHit) {
  const Projection p = knife();
  const Vec3f beside = p.anchorMm + p.pose.axisY * 120.f;
  ASSERT_LT(length(beside - p.sphereCenterMm), p.sphereRadiusMm);
  const protocol::ThreatResultMessage miss = scoreTip(p, screening::Verdict::kSuspect, {markAt(beside)});
  EXPECT_FALSE(miss.hit);
  ASSERT_TRUE(miss.nearestMarkMm);
  EXPECT_GE(*miss.nearestMarkMm, 100.0);
  EXPECT_EQ(miss.nearestMark, 0);
  EXPECT_TRUE(contains(miss.message, "TIP: Kitchen knife (kitchen-knife) was projected at (")) << miss.message;
  EXPECT_TRUE(contains(miss.message, "The mark lay ")) << miss.message;
  EXPECT_TRUE(contains(miss.message, "a miss (a hit is within 20 mm)")) << miss.message;
  EXPECT_TRUE(contains(miss.message, "comes back without it")) << miss.message;

  const protocol::ThreatResultMessage hit =
      scoreTip(p, screening::Verdict::kSuspect, {markAt(beside), markAt(p.anchorMm + p.pose.axisY * 10.f)});
  EXPECT_TRUE(hit.hit);
  EXPECT_EQ(hit.nearestMark, 1);
  ASSERT_TRUE(hit.nearestMarkMm);
  EXPECT_LE(*hit.nearestMarkMm, 10.0 + 1e-3);
  EXPECT_TRUE(contains(hit.message, "Mark 2, the nearest, lay ")) << hit.message;
  EXPECT_TRUE(contains(hit.message, ": a hit.")) << hit.message;
  // The same near mark with a clear verdict scores nothing.
  EXPECT_FALSE(scoreTip(p, screening::Verdict::kClear, {markAt(p.anchorMm)}).hit);
}

TEST(TipScore, AClearedBagIsAMissAndTheAnswerLocatesTheThreat) {
  const Projection p = knife();
  const protocol::ThreatResultMessage r = scoreTip(p, screening::Verdict::kClear, {});
  EXPECT_FALSE(r.hit);
  EXPECT_FALSE(r.nearestMark);
  EXPECT_FALSE(r.nearestMarkMm);
  EXPECT_TRUE(contains(r.message, "The bag was cleared: a miss.")) << r.message;
  EXPECT_EQ(r.threat, "kitchen-knife");
  EXPECT_EQ(r.title, "Kitchen knife");
  EXPECT_DOUBLE_EQ(r.radiusMm, p.sphereRadiusMm);
  EXPECT_DOUBLE_EQ(r.centerMm[0], p.sphereCenterMm.x);
  EXPECT_DOUBLE_EQ(r.pointMm[2], p.anchorMm.z);
  EXPECT_DOUBLE_EQ(r.hitMarginMm, Projection::kHitMarginMm);
  for (std::size_t i = 0; i < r.outlineMm.size(); ++i) {
    EXPECT_DOUBLE_EQ(r.outlineMm[i][1], p.outlineMm[i].y) << i;
  }
  // The point lies on the threat; the box holds it.
  EXPECT_TRUE(isHit(p, p.anchorMm));
  EXPECT_LT(distanceToThreat(p, p.anchorMm), 1e-3f);
}

}  // namespace
}  // namespace unveil::session

// The demo bag: deterministic, its materials where the layout says, and the shuriken hidden from the default
// view but revealed by the lens.
#include <gtest/gtest.h>

#include <cmath>

#include "render/demo/demo_bag.h"
#include "render_test_util.h"

namespace unveil {
namespace {

float valueAt(const Volume& v, Vec3f mm) {
  const Vec3f s = v.spacingMm();
  return v.normalizedAt(static_cast<int>(mm.x / s.x), static_cast<int>(mm.y / s.y), static_cast<int>(mm.z / s.z));
}

TEST(DemoBag, IsDeterministic) {
  const Volume a = makeDemoBag(48), b = makeDemoBag(48);
  ASSERT_EQ(a.bytes().size(), b.bytes().size());
  EXPECT_TRUE(std::equal(a.bytes().begin(), a.bytes().end(), b.bytes().begin()));
  EXPECT_EQ(a.dims().x, 48);
  EXPECT_FLOAT_EQ(a.extentMm().x, DemoBagLayout::kExtentMm);
}

TEST(DemoBag, ShurikenHasTheDensityOfTheMugs) {
  const Volume bag = makeDemoBag(192);
  const DemoBagLayout l = demoBagLayout();
  const float spike = valueAt(bag, l.shurikenCenter + l.shurikenRight * (0.55f * l.shurikenRadiusMm));
  const Vec3f mugWall = l.occludingMugCenter + Vec3f{l.mugRadiusMm - 3.f, 0, 0};
  EXPECT_NEAR(spike, DemoMaterials::kCeramic, 0.02f);
  EXPECT_NEAR(valueAt(bag, mugWall), DemoMaterials::kCeramic, 0.02f);
  EXPECT_LT(valueAt(bag, l.shurikenCenter + l.shurikenNormal * 20.f), 0.05f) << "air in front of the shuriken";
  EXPECT_THROW(makeDemoBag(4), VolumeError);
}

float distanceToShurikenPlane(Vec3f p) {
  const DemoBagLayout l = demoBagLayout();
  return std::fabs(dot(p - l.shurikenCenter, l.shurikenNormal));
}

bool onShuriken(Vec3f p) {
  const DemoBagLayout l = demoBagLayout();
  return distanceToShurikenPlane(p) < 7.f && length(p - l.shurikenCenter) < l.shurikenRadiusMm + 4.f;
}

TEST(DemoBag, ShurikenIsHiddenFromTheDefaultViewAndRevealedByTheLens) {
  const Volume bag = makeDemoBag(256);
  const DemoBagLayout l = demoBagLayout();
  RenderView view;
  view.width = 640;
  view.height = 480;
  view.camera = demoBagDefaultCamera();
  const PreparedFrame plain = prepareFrame(bag, nullptr, view);
  Vec2f centerPx, tipPx;
  ASSERT_TRUE(projectToScreen(plain.params.camera, l.shurikenCenter + l.shurikenUp * 20.f, centerPx));
  ASSERT_TRUE(projectToScreen(plain.params.camera, l.visibleTip, tipPx));
  // The middle of the shuriken is behind a mug; its tip is visible.
  const PickResult middle = pickAt(bag, plain, centerPx);
  ASSERT_TRUE(middle.hit);
  EXPECT_GT(dot(middle.point - l.shurikenCenter, l.shurikenNormal), 30.f) << "the mug in front is hit first";
  const PickResult tip = pickAt(bag, plain, tipPx);
  ASSERT_TRUE(tip.hit);
  EXPECT_TRUE(onShuriken(tip.point)) << "the tip is visible";

  // A double-click on the tip opens the lens; picks through it now land on the shuriken.
  LensSettings lens;
  lens.centerPx = tipPx;
  lens.radiusPx = 140.f;
  view.lens = lens;
  const PreparedFrame lensed = prepareFrame(bag, nullptr, view);
  int samples = 0, shurikenWithLens = 0, shurikenWithout = 0;
  for (int dy = -60; dy <= 60; dy += 12)
    for (int dx = -60; dx <= 60; dx += 12) {
      const Vec2f px{tipPx.x + static_cast<float>(dx), tipPx.y + static_cast<float>(dy)};
      ++samples;
      const PickResult a = pickAt(bag, lensed, px), b = pickAt(bag, plain, px);
      if (a.hit && onShuriken(a.point)) ++shurikenWithLens;
      if (b.hit && onShuriken(b.point)) ++shurikenWithout;
    }
  EXPECT_GT(shurikenWithLens, samples / 6) << "with the lens " << shurikenWithLens << " of " << samples;
  EXPECT_LT(shurikenWithout, samples / 10) << "without the lens " << shurikenWithout << " of " << samples;
  EXPECT_GT(shurikenWithLens, 3 * shurikenWithout);
}

}  // namespace
}  // namespace unveil

// The demo suitcase: its layout, default camera and the items painted into it.
#include "render/demo/demo_bag.h"

#include <string>

#include "render/demo/bag_painter.h"

namespace unveil {

namespace {

Vec3f defaultViewDirection() { return normalize(Vec3f{0.3f, -1.f, 0.55f}); }

}  // namespace

DemoBagLayout demoBagLayout() {
  DemoBagLayout l;
  const Vec3f v = defaultViewDirection();
  l.shurikenCenter = {370.f, 330.f, 255.f};
  l.shurikenNormal = v;
  // Right as seen from the camera (camera right = forward x up with forward = -v).
  l.shurikenRight = normalize(cross(-v, Vec3f{0, 0, 1}));
  l.shurikenUp = cross(l.shurikenRight, -v);
  l.visibleTip = l.shurikenCenter + l.shurikenRight * (0.62f * l.shurikenRadiusMm);
  l.occludingMugCenter = l.shurikenCenter + v * 95.f - l.shurikenRight * 20.f;
  return l;
}

CameraSettings demoBagDefaultCamera() {
  CameraSettings c;
  c.center = {300.f, 300.f, 290.f};
  c.eye = c.center + defaultViewDirection() * 1150.f;
  c.up = {0.f, 0.f, 1.f};
  c.fovYDegrees = 40.f;
  return c;
}

Volume makeDemoBag(int size) {
  if (size < 16 || size > 1024) throw VolumeError("demo bag size must be in [16, 1024], got " + std::to_string(size));
  const float voxelMm = DemoBagLayout::kExtentMm / static_cast<float>(size);
  Volume volume(VoxelType::kUint16, Vec3i{size, size, size}, Vec3f{voxelMm, voxelMm, voxelMm});
  volume.name = "demo-bag";
  volume.provenance = {"demo", "built-in suitcase generator, " + std::to_string(size) + "^3", "uint16", "", {}};
  BagWriter w(volume);
  const DemoBagLayout l = demoBagLayout();
  using M = DemoMaterials;

  // Suitcase shell (plastic), 5 mm walls, with a handle and two wheels.
  const Vec3f bagLo{40, 95, 150}, bagHi{560, 505, 420};
  paintShell(w, bagLo, bagHi, 5.f, M::kPlastic);
  paintCylinder(w, {220, 300, 424}, {380, 300, 424}, 9.f, M::kPlastic);
  paintCylinder(w, {70, 110, 145}, {70, 140, 145}, 14.f, M::kPlastic + 0.04f);
  paintCylinder(w, {530, 110, 145}, {530, 140, 145}, 14.f, M::kPlastic + 0.04f);
  paintCylinder(w, {230, 300, 424}, {230, 300, 410}, 5.f, M::kMetal);
  paintCylinder(w, {370, 300, 424}, {370, 300, 410}, 5.f, M::kMetal);

  // Folded clothes: layered fabric in the left half and along the bottom, kept clear of the mugs.
  paintFabric(w, {50, 105, 160}, {250, 495, 300}, 1, M::kFabric);
  paintFabric(w, {255, 105, 160}, {550, 230, 205}, 2, M::kFabric);
  paintFabric(w, {440, 380, 160}, {550, 495, 330}, 3, M::kFabric);

  // Paper: a book and a magazine.
  paintBox(w, {70, 130, 305}, {230, 250, 335}, M::kPaper);
  paintBox(w, {80, 300, 305}, {220, 480, 312}, M::kPaper - 0.02f);

  // Metal: a wrench, coins, a pair of scissors-like blades, and batteries.
  paintCylinder(w, {100, 290, 350}, {230, 350, 350}, 6.f, M::kMetal);
  paintCylinder(w, {90, 285, 350}, {100, 290, 350}, 14.f, M::kMetal);
  for (int i = 0; i < 5; ++i) {
    const Vec3f c{110.f + 22.f * static_cast<float>(i), 420.f, 352.f + 1.5f * static_cast<float>(i)};
    paintCylinder(w, c, c + Vec3f{0, 0, 2.5f}, 11.f, M::kMetal - 0.03f);
  }
  paintCylinder(w, {470, 150, 230}, {470, 150, 280}, 8.f, M::kBattery);
  paintCylinder(w, {495, 150, 230}, {495, 150, 280}, 8.f, M::kBattery);
  paintBox(w, {300, 420, 215}, {420, 440, 222}, M::kMetal);

  // A glass bottle with liquid.
  paintCylinder(w, {480, 300, 215}, {480, 300, 345}, 32.f, M::kGlass);
  paintCylinder(w, {480, 300, 220}, {480, 300, 335}, 27.f, M::kLiquid);

  // The mugs: two right in front of the shuriken (seen from the default view), more around.
  const Vec3f v = defaultViewDirection();
  const float mugHeight = 95.f;
  const float wall = 6.f;
  auto mugAt = [&](Vec3f center) { paintMug(w, center - Vec3f{0, 0, 0.5f * mugHeight}, l.mugRadiusMm, mugHeight, wall, M::kCeramic); };
  mugAt(l.occludingMugCenter);
  mugAt(l.shurikenCenter + v * 95.f - l.shurikenRight * 102.f);
  mugAt(l.shurikenCenter - v * 40.f - l.shurikenRight * 150.f);
  mugAt(Vec3f{300.f, 420.f, 270.f});

  paintShuriken(w, {l.shurikenCenter, l.shurikenNormal, l.shurikenRight, l.shurikenUp, l.shurikenRadiusMm, 8.f},
                M::kCeramic);
  volume.setValueRange(0.f, kBagValueScale);
  return volume;
}

}  // namespace unveil

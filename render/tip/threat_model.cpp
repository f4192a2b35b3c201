// Shapes as signed distances, and the threat library built from them (sizes and their sources in docs/tip.md).
#include "render/tip/threat_model.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace unveil {

namespace {

struct Local {
  float x, y, z;
};

Local toLocal(const ThreatShape& s, Vec3f p) {
  const Vec3f d = p - s.center;
  return {dot(d, s.u), dot(d, s.v), dot(d, s.w)};
}

// Combines a planar (or radial) distance with the distance to the slab |w| <= half: the exact distance to their
// intersection where both are exact.
float extrude(float planar, float axial) {
  const float outside = std::sqrt(std::max(planar, 0.f) * std::max(planar, 0.f) + std::max(axial, 0.f) * std::max(axial, 0.f));
  return std::min(std::max(planar, axial), 0.f) + outside;
}

float polygonDistance(const std::vector<Vec2f>& poly, Vec2f q) {
  float best = 1e30f;
  bool inside = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Vec2f a = poly[j], b = poly[i];
    const Vec2f ab{b.x - a.x, b.y - a.y}, aq{q.x - a.x, q.y - a.y};
    const float len2 = ab.x * ab.x + ab.y * ab.y;
    const float t = len2 > 0.f ? clampf((aq.x * ab.x + aq.y * ab.y) / len2, 0.f, 1.f) : 0.f;
    const float dx = aq.x - ab.x * t, dy = aq.y - ab.y * t;
    best = std::min(best, dx * dx + dy * dy);
    if ((a.y > q.y) != (b.y > q.y) && q.x < a.x + (b.x - a.x) * (q.y - a.y) / (b.y - a.y)) inside = !inside;
  }
  const float d = std::sqrt(best);
  return inside ? -d : d;
}

// Any unit vector perpendicular to w, and the third axis.
void perpendicularAxes(Vec3f w, Vec3f& u, Vec3f& v) {
  const Vec3f a = std::fabs(w.x) < 0.9f ? Vec3f{1, 0, 0} : Vec3f{0, 1, 0};
  u = normalize(cross(a, w));
  v = cross(w, u);
}

}  // namespace

float shapeDistance(const ThreatShape& s, Vec3f p) {
  const Local q = toLocal(s, p);
  float d = 0.f;
  bool radialShell = false;
  switch (s.kind) {
    case ShapeKind::kBox: {
      const float r = s.roundingMm;
      const float dx = std::fabs(q.x) - (s.halfExtentMm.x - r), dy = std::fabs(q.y) - (s.halfExtentMm.y - r),
                  dz = std::fabs(q.z) - (s.halfExtentMm.z - r);
      const float ox = std::max(dx, 0.f), oy = std::max(dy, 0.f), oz = std::max(dz, 0.f);
      d = std::sqrt(ox * ox + oy * oy + oz * oz) + std::min(std::max(dx, std::max(dy, dz)), 0.f) - r;
      break;
    }
    case ShapeKind::kCylinder:
      d = extrude(std::sqrt(q.x * q.x + q.y * q.y) - s.radiusMm, std::fabs(q.z) - 0.5f * s.lengthMm);
      break;
    case ShapeKind::kTube: {
      const float r = std::sqrt(q.x * q.x + q.y * q.y);
      d = extrude(std::max(r - s.radiusMm, (s.radiusMm - s.shellMm) - r), std::fabs(q.z) - 0.5f * s.lengthMm);
      radialShell = true;
      break;
    }
    case ShapeKind::kCone: {
      const float half = 0.5f * s.lengthMm;
      const float t = clampf((q.z + half) / s.lengthMm, 0.f, 1.f);
      const float radius = s.radiusMm + (s.radius2Mm - s.radiusMm) * t;
      const float slope = (s.radius2Mm - s.radiusMm) / s.lengthMm;
      const float r = std::sqrt(q.x * q.x + q.y * q.y);
      // The radial distance scaled onto the slanted side's normal: exact near the side, a bound elsewhere.
      const float side = (r - radius) / std::sqrt(1.f + slope * slope);
      const float wall = s.shellMm > 0.f ? std::max(side, -side - s.shellMm) : side;
      d = extrude(wall, std::fabs(q.z) - half);
      radialShell = true;
      break;
    }
    case ShapeKind::kPrism:
      d = extrude(polygonDistance(s.polygon, Vec2f{q.x, q.y}), std::fabs(q.z) - 0.5f * s.lengthMm);
      break;
  }
  if (s.shellMm > 0.f && !radialShell) d = std::max(d, -d - s.shellMm);
  return d;
}

void shapeBounds(const ThreatShape& s, Vec3f& lo, Vec3f& hi) {
  Vec3f a, b;  // local box
  switch (s.kind) {
    case ShapeKind::kBox:
      a = -s.halfExtentMm, b = s.halfExtentMm;
      break;
    case ShapeKind::kCylinder:
    case ShapeKind::kTube:
      a = {-s.radiusMm, -s.radiusMm, -0.5f * s.lengthMm}, b = {s.radiusMm, s.radiusMm, 0.5f * s.lengthMm};
      break;
    case ShapeKind::kCone: {
      const float r = std::max(s.radiusMm, s.radius2Mm);
      a = {-r, -r, -0.5f * s.lengthMm}, b = {r, r, 0.5f * s.lengthMm};
      break;
    }
    case ShapeKind::kPrism: {
      a = {1e30f, 1e30f, -0.5f * s.lengthMm}, b = {-1e30f, -1e30f, 0.5f * s.lengthMm};
      for (const Vec2f& p : s.polygon) {
        a.x = std::min(a.x, p.x), a.y = std::min(a.y, p.y);
        b.x = std::max(b.x, p.x), b.y = std::max(b.y, p.y);
      }
      break;
    }
  }
  lo = {1e30f, 1e30f, 1e30f};
  hi = {-1e30f, -1e30f, -1e30f};
  for (int corner = 0; corner < 8; ++corner) {
    const float x = (corner & 1) ? b.x : a.x, y = (corner & 2) ? b.y : a.y, z = (corner & 4) ? b.z : a.z;
    const Vec3f p = s.center + s.u * x + s.v * y + s.w * z;
    lo = minVec(lo, p);
    hi = maxVec(hi, p);
  }
}

ThreatShape boxShape(Vec3f center, Vec3f halfExtentMm, float roundingMm) {
  ThreatShape s;
  s.kind = ShapeKind::kBox;
  s.center = center;
  s.halfExtentMm = halfExtentMm;
  s.roundingMm = roundingMm;
  return s;
}

ThreatShape orientedBoxShape(Vec3f center, Vec3f u, Vec3f v, Vec3f halfExtentMm, float roundingMm) {
  ThreatShape s = boxShape(center, halfExtentMm, roundingMm);
  s.u = normalize(u);
  s.v = normalize(v);
  s.w = cross(s.u, s.v);
  return s;
}

ThreatShape cylinderShape(Vec3f from, Vec3f to, float radiusMm) {
  ThreatShape s;
  s.kind = ShapeKind::kCylinder;
  s.center = (from + to) * 0.5f;
  s.lengthMm = length(to - from);
  s.w = normalize(to - from);
  perpendicularAxes(s.w, s.u, s.v);
  s.radiusMm = radiusMm;
  return s;
}

ThreatShape tubeShape(Vec3f from, Vec3f to, float radiusMm, float wallMm) {
  ThreatShape s = cylinderShape(from, to, radiusMm);
  s.kind = ShapeKind::kTube;
  s.shellMm = wallMm;
  return s;
}

ThreatShape coneShape(Vec3f from, Vec3f to, float radiusFromMm, float radiusToMm) {
  ThreatShape s = cylinderShape(from, to, radiusFromMm);
  s.kind = ShapeKind::kCone;
  s.radius2Mm = radiusToMm;
  return s;
}

ThreatShape prismShape(Vec3f center, Vec3f u, Vec3f v, std::vector<Vec2f> polygon, float thicknessMm) {
  ThreatShape s;
  s.kind = ShapeKind::kPrism;
  s.center = center;
  s.u = normalize(u);
  s.v = normalize(v);
  s.w = cross(s.u, s.v);
  s.polygon = std::move(polygon);
  s.lengthMm = thicknessMm;
  return s;
}

std::vector<Material> ThreatModel::materials() const {
  std::vector<Material> out;
  for (const ThreatPart& part : parts) {
    if (part.material == Material::kAir) continue;
    if (std::find(out.begin(), out.end(), part.material) == out.end()) out.push_back(part.material);
  }
  return out;
}

void finishThreatModel(ThreatModel& model) {
  Vec3f lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
  for (const ThreatPart& part : model.parts) {
    if (part.material == Material::kAir) continue;
    Vec3f a, b;
    shapeBounds(part.shape, a, b);
    lo = minVec(lo, a);
    hi = maxVec(hi, b);
  }
  const Vec3f center = (lo + hi) * 0.5f;
  for (ThreatPart& part : model.parts) part.shape.center = part.shape.center - center;
  model.boundsMinMm = lo - center;
  model.boundsMaxMm = hi - center;
}

namespace {

constexpr Vec3f kX{1, 0, 0}, kY{0, 1, 0}, kZ{0, 0, 1};

ThreatPart part(std::string name, Material material, ThreatShape shape) {
  return {std::move(name), material, std::move(shape)};
}

// The demo bag's plate (render/demo/bag_painter.h): four points, inner radius 0.3 R, a hole of 0.12 R; in the x-z
// plane, thickness along y.
ThreatModel shuriken() {
  ThreatModel m;
  m.name = "shuriken";
  m.title = "Ceramic shuriken";
  m.description = "a four-pointed throwing star, 100 mm across and 8 mm thick, with a 12 mm hole; all ceramic";
  m.sizeSource = "the demo bag's plate (render/demo/bag_painter.h)";
  m.primary = Material::kCeramic;
  const float outer = 50.f, inner = 0.3f * outer;
  std::vector<Vec2f> star;
  for (int i = 0; i < 8; ++i) {
    const float angle = static_cast<float>(i) * kPi / 4.f;
    const float r = (i % 2 == 0) ? outer : inner;
    star.push_back({r * std::cos(angle), r * std::sin(angle)});
  }
  m.parts.push_back(part("plate", Material::kCeramic, prismShape({0, 0, 0}, kX, kZ, star, 8.f)));
  m.parts.push_back(part("hole", Material::kAir, cylinderShape({0, -5, 0}, {0, 5, 0}, 0.12f * outer)));
  finishThreatModel(m);
  return m;
}

// Blade in the x-z plane (x from the heel to the tip, z up from the edge), thickness along y.
ThreatModel kitchenKnife() {
  ThreatModel m;
  m.name = "kitchen-knife";
  m.title = "Kitchen knife";
  m.description = "a chef's knife: 200 mm steel blade (45 mm high at the heel, 2.5 mm thick) with bolster, full "
                  "tang and three rivets in a 120 mm plastic handle";
  m.sizeSource = "20 cm (8 in), the most common chef's knife length; 2-3 mm spine (Wikipedia, \"Chef's knife\")";
  m.primary = Material::kSteel;
  const std::vector<Vec2f> blade{{0, 0},    {110, 0},  {150, 4},  {175, 12}, {192, 22},
                                 {200, 32}, {185, 38}, {150, 44}, {0, 45}};
  m.parts.push_back(part("handle", Material::kPlastic, boxShape({-68, 0, 25}, {60, 10, 13}, 6.f)));
  m.parts.push_back(part("tang", Material::kSteel, boxShape({-64, 0, 25}, {56, 1.25f, 9})));
  for (const float x : {-30.f, -65.f, -100.f}) {
    m.parts.push_back(part("rivet", Material::kSteel, cylinderShape({x, -10, 25}, {x, 10, 25}, 2.5f)));
  }
  m.parts.push_back(part("bolster", Material::kSteel, boxShape({-4, 0, 24}, {4, 6, 21}, 2.f)));
  m.parts.push_back(part("blade", Material::kSteel, prismShape({0, 0, 0}, kX, kZ, blade, 2.5f)));
  finishThreatModel(m);
  return m;
}

ThreatModel ceramicKnife() {
  ThreatModel m;
  m.name = "ceramic-knife";
  m.title = "Ceramic knife";
  m.description = "a 150 mm ceramic (zirconia) blade, 38 mm high and 2 mm thick, with a short ceramic tang in a "
                  "115 mm plastic handle; no metal at all";
  m.sizeSource = "15 cm (6 in), a common ceramic chef's knife blade; zirconia blades about 2 mm thick "
                 "(Wikipedia, \"Ceramic knife\")";
  m.primary = Material::kCeramic;
  const std::vector<Vec2f> blade{{0, 0}, {95, 0}, {122, 4}, {140, 13}, {150, 26}, {138, 32}, {100, 37}, {0, 38}};
  m.parts.push_back(part("handle", Material::kPlastic, boxShape({-58, 0, 20}, {57, 9, 12}, 5.f)));
  m.parts.push_back(part("tang", Material::kCeramic, boxShape({-20, 0, 20}, {20, 1, 7})));
  m.parts.push_back(part("blade", Material::kCeramic, prismShape({0, 0, 0}, kX, kZ, blade, 2.f)));
  finishThreatModel(m);
  return m;
}

// x towards the muzzle, z up, y across; a polymer-frame semi-automatic pistol of the Glock 17 class.
ThreatModel handgun() {
  ThreatModel m;
  m.name = "handgun";
  m.title = "Handgun";
  m.description = "a polymer-frame pistol: steel slide (186 mm) and barrel (114 mm, 9 mm bore), polymer frame, grip "
                  "and trigger, a steel magazine in the grip holding 17 brass 9x19 mm cartridges";
  m.sizeSource = "Glock 17 class: length 202 mm, height 139 mm with magazine, slide 186 mm, barrel 114 mm, 17 "
                 "rounds (Glock specifications); 9x19 mm cartridge 29.7 mm long, 9.9 mm case (C.I.P.)";
  m.primary = Material::kSteel;
  // Frame: the rail under the slide, the raked grip, the trigger guard and the trigger.
  m.parts.push_back(part("frame", Material::kPlastic, boxShape({-2.5f, 0, 105}, {93.5f, 11, 7}, 2.f)));
  m.parts.push_back(part("grip", Material::kPlastic,
                         prismShape({0, 0, 0}, kX, kZ, {{-75, 100}, {-33, 100}, {-61, 4}, {-103, 4}}, 29.f)));
  m.parts.push_back(part("trigger guard", Material::kPlastic, boxShape({-8, 0, 86}, {3, 5, 12}, 1.f)));
  m.parts.push_back(part("trigger guard", Material::kPlastic, boxShape({-27, 0, 76}, {21, 5, 2.5f}, 1.f)));
  m.parts.push_back(part("trigger", Material::kPlastic, boxShape({-26, 0, 88}, {2.5f, 3, 8})));
  // The magazine follows the grip's rake.
  const Vec3f g = normalize(Vec3f{28, 0, 96});
  const Vec3f n = Vec3f{g.z, 0, -g.x};
  const Vec3f magazine{-67, 0, 55.5f};
  ThreatShape body = orientedBoxShape(magazine, g, kY, {48, 11, 15}, 1.f);
  body.shellMm = 1.2f;
  m.parts.push_back(part("magazine", Material::kSteel, body));
  m.parts.push_back(part("magazine base", Material::kPlastic, orientedBoxShape(magazine - g * 50.5f, g, kY, {2.5f, 12, 17}, 1.f)));
  // Double stack: neighbours alternate sides, 5 mm apart along the magazine and 8.6 mm across, so cases touch.
  for (int i = 0; i < 17; ++i) {
    const Vec3f c = magazine + g * (-40.f + 5.f * static_cast<float>(i)) + kY * ((i % 2) ? 4.3f : -4.3f);
    m.parts.push_back(part("cartridge", Material::kCopper, cylinderShape(c - n * 14.85f, c + n * 14.85f, 4.95f)));
  }
  m.parts.push_back(part("recoil spring guide", Material::kSteel, cylinderShape({-10, 0, 106}, {86, 0, 106}, 2.f)));
  m.parts.push_back(part("slide", Material::kSteel, boxShape({8, 0, 125}, {93, 12.75f, 14}, 1.5f)));
  m.parts.push_back(part("slide bore", Material::kAir, cylinderShape({-30, 0, 126}, {102, 0, 126}, 7.5f)));
  m.parts.push_back(part("barrel", Material::kSteel, tubeShape({-13, 0, 126}, {101, 0, 126}, 7.f, 2.5f)));
  finishThreatModel(m);
  return m;
}

// Along x: a capped steel pipe full of an organic filler, a 9 V battery on top, wires into one cap.
ThreatModel pipeBomb() {
  ThreatModel m;
  m.name = "pipe-bomb";
  m.title = "Pipe with end caps, wires and battery";
  m.description = "an IED-like assembly: 220 mm of 1 in schedule 40 steel pipe (33.4 mm outside, 3.4 mm wall) "
                  "closed by two steel caps and filled with a dense organic filler, a 9 V battery strapped on, "
                  "two insulated copper wires from the battery into a cap";
  m.sizeSource = "1 in NPS schedule 40 pipe: 33.4 mm OD, 3.38 mm wall (ASME B36.10M); 9 V battery 48.5 x 26.5 x "
                 "17.5 mm (IEC 60086, 6LR61)";
  m.primary = Material::kSteel;
  m.parts.push_back(part("filler", Material::kOrganic, cylinderShape({-117, 0, 0}, {117, 0, 0}, 16.f)));
  m.parts.push_back(part("pipe", Material::kSteel, tubeShape({-110, 0, 0}, {110, 0, 0}, 16.7f, 3.38f)));
  for (const float s : {-1.f, 1.f}) {
    m.parts.push_back(part("end cap", Material::kSteel, tubeShape({s * 94, 0, 0}, {s * 124, 0, 0}, 21.f, 4.3f)));
    m.parts.push_back(part("end cap", Material::kSteel, cylinderShape({s * 117, 0, 0}, {s * 124, 0, 0}, 21.f)));
  }
  m.parts.push_back(part("battery", Material::kBattery, boxShape({40, 0, 16.7f + 8.75f}, {24.25f, 13.25f, 8.75f}, 1.f)));
  for (const float y : {-6.f, 6.f}) {
    const Vec3f path[] = {{64, y, 32}, {90, y, 38}, {116, y, 28}, {126, y, 10}, {124.5f, y * 0.5f, 0}};
    for (int i = 0; i + 1 < 5; ++i) {
      m.parts.push_back(part("wire insulation", Material::kPlastic, cylinderShape(path[i], path[i + 1], 1.6f)));
    }
    for (int i = 0; i + 1 < 5; ++i) {
      m.parts.push_back(part("wire", Material::kCopper, cylinderShape(path[i], path[i + 1], 0.8f)));
    }
  }
  finishThreatModel(m);
  return m;
}

// Standing along z: a 750 ml glass bottle filled to the neck, with a plastic stopper.
ThreatModel bottle() {
  ThreatModel m;
  m.name = "bottle";
  m.title = "Bottle of liquid";
  m.description = "a 750 ml glass bottle (300 mm tall, 76 mm across, 3.5 mm glass) filled to the neck with an "
                  "aqueous liquid, closed by a plastic stopper";
  m.sizeSource = "the common 750 ml wine bottle, about 300 mm tall and 75-76 mm across";
  m.primary = Material::kLiquid;
  // The liquid reaches into the glass by half the wall, so that the glass painted over it leaves no gap.
  m.parts.push_back(part("liquid", Material::kLiquid, cylinderShape({0, 0, 3}, {0, 0, 185}, 36.25f)));
  m.parts.push_back(part("liquid", Material::kLiquid, coneShape({0, 0, 185}, {0, 0, 225}, 36.25f, 12.25f)));
  m.parts.push_back(part("liquid", Material::kLiquid, cylinderShape({0, 0, 225}, {0, 0, 280}, 12.25f)));
  m.parts.push_back(part("stopper", Material::kPlastic, cylinderShape({0, 0, 281}, {0, 0, 301}, 10.5f)));
  m.parts.push_back(part("base", Material::kGlass, cylinderShape({0, 0, 0}, {0, 0, 5}, 38.f)));
  m.parts.push_back(part("body", Material::kGlass, tubeShape({0, 0, 0}, {0, 0, 185}, 38.f, 3.5f)));
  ThreatShape shoulder = coneShape({0, 0, 185}, {0, 0, 225}, 38.f, 14.f);
  shoulder.shellMm = 3.5f;
  m.parts.push_back(part("shoulder", Material::kGlass, shoulder));
  m.parts.push_back(part("neck", Material::kGlass, tubeShape({0, 0, 225}, {0, 0, 300}, 14.f, 3.5f)));
  m.parts.push_back(part("lip", Material::kGlass, tubeShape({0, 0, 290}, {0, 0, 300}, 15.5f, 5.f)));
  finishThreatModel(m);
  return m;
}

}  // namespace

const std::vector<ThreatModel>& threatLibrary() {
  static const std::vector<ThreatModel> kLibrary = {shuriken(), kitchenKnife(), ceramicKnife(),
                                                    handgun(),  pipeBomb(),     bottle()};
  return kLibrary;
}

const ThreatModel* findThreat(std::string_view name) {
  for (const ThreatModel& m : threatLibrary()) {
    if (m.name == name) return &m;
  }
  return nullptr;
}

std::string threatNames() {
  std::string names;
  for (const ThreatModel& m : threatLibrary()) names += (names.empty() ? "" : ", ") + m.name;
  return names;
}

}  // namespace unveil

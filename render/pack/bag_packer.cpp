// The bag packer: loads each item, resamples it (trilinear) through its placement into the bag, maps its values
// into densities, and paints suitcase, clutter, scattered small items and the threat with the demo bag's shapes.
#include "render/pack/bag_packer.h"

#include <cmath>
#include <cstdint>
#include <sstream>

#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"

namespace unveil {

namespace {

// Deterministic on every platform, unlike the standard distributions.
class SplitMix {
 public:
  explicit SplitMix(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  // Uniform in [lo, hi).
  float uniform(float lo, float hi) {
    return lo + (hi - lo) * (static_cast<float>(next() >> 40) / 16777216.f);
  }

 private:
  std::uint64_t state_;
};

std::string text(Vec3f v) {
  std::ostringstream out;
  out << "[" << v.x << ", " << v.y << ", " << v.z << "]";
  return out.str();
}
std::string text(Vec3i v) {
  return std::to_string(v.x) + "x" + std::to_string(v.y) + "x" + std::to_string(v.z);
}
std::string bracket(Vec3i v) {
  return "[" + std::to_string(v.x) + ", " + std::to_string(v.y) + ", " + std::to_string(v.z) + "]";
}
std::string number(float v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

// Rotation by a quarter turn about one axis, as exact integer rows.
void quarterTurn(Vec3f rows[3], int axis) {
  Vec3f r[3];
  for (int i = 0; i < 3; ++i) r[i] = rows[i];
  // New rotation = Q * R; Q maps (x, y, z) to (x, -z, y) about x, (z, y, -x) about y, (-y, x, z) about z.
  auto row = [&](int i) { return r[i]; };
  if (axis == 0) {
    rows[0] = row(0), rows[1] = -row(2), rows[2] = row(1);
  } else if (axis == 1) {
    rows[0] = row(2), rows[1] = row(1), rows[2] = -row(0);
  } else {
    rows[0] = -row(1), rows[1] = row(0), rows[2] = row(2);
  }
}

Vec3f apply(const Vec3f rows[3], Vec3f v) { return {dot(rows[0], v), dot(rows[1], v), dot(rows[2], v)}; }

// The item's voxels as floats in the item's own units, cropped.
struct ItemGrid {
  Vec3i dims;
  Vec3f spacingMm;
  std::vector<float> values;

  float at(int x, int y, int z) const {
    return values[(static_cast<std::size_t>(z) * static_cast<std::size_t>(dims.y) + static_cast<std::size_t>(y)) *
                      static_cast<std::size_t>(dims.x) +
                  static_cast<std::size_t>(x)];
  }
  // Trilinear at voxel coordinate u (voxel centres at integers), clamped to the edge inside the box
  // [-0.5, dims - 0.5]; false outside it.
  bool sample(Vec3f u, float& out) const {
    if (u.x < -0.5f || u.y < -0.5f || u.z < -0.5f || u.x > static_cast<float>(dims.x) - 0.5f ||
        u.y > static_cast<float>(dims.y) - 0.5f || u.z > static_cast<float>(dims.z) - 0.5f) {
      return false;
    }
    const float fx = std::floor(u.x), fy = std::floor(u.y), fz = std::floor(u.z);
    const float tx = u.x - fx, ty = u.y - fy, tz = u.z - fz;
    auto clampIndex = [](float f, int n) { return std::min(std::max(static_cast<int>(f), 0), n - 1); };
    const int x0 = clampIndex(fx, dims.x), x1 = clampIndex(fx + 1.f, dims.x);
    const int y0 = clampIndex(fy, dims.y), y1 = clampIndex(fy + 1.f, dims.y);
    const int z0 = clampIndex(fz, dims.z), z1 = clampIndex(fz + 1.f, dims.z);
    // Exact zero weights keep values on voxel centres exact.
    auto mix = [](float a, float b, float t) { return t == 0.f ? a : a + (b - a) * t; };
    const float c00 = mix(at(x0, y0, z0), at(x1, y0, z0), tx), c10 = mix(at(x0, y1, z0), at(x1, y1, z0), tx);
    const float c01 = mix(at(x0, y0, z1), at(x1, y0, z1), tx), c11 = mix(at(x0, y1, z1), at(x1, y1, z1), tx);
    out = mix(mix(c00, c10, ty), mix(c01, c11, ty), tz);
    return true;
  }
};

ItemGrid loadItemGrid(const PackItem& item, const std::string& where, const LoadOptions& options, PlacedItem& placed) {
  Volume source;
  try {
    source = loadVolume(item.path, options);
  } catch (const VolumeError& e) {
    throw PackError(where + ".file: " + e.what());
  }
  placed.format = source.provenance.format;
  placed.originalType = source.provenance.originalType;
  const Vec3i d = source.dims();
  PackCrop crop{{0, 0, 0}, d};
  if (item.crop) {
    crop = *item.crop;
    if (crop.max.x > d.x || crop.max.y > d.y || crop.max.z > d.z) {
      throw PackError(where + ".cropVoxels: max " + bracket(crop.max) + " exceeds the volume's dims " + bracket(d));
    }
  }
  ItemGrid grid;
  grid.dims = {crop.max.x - crop.min.x, crop.max.y - crop.min.y, crop.max.z - crop.min.z};
  grid.spacingMm = source.spacingMm();
  grid.values.resize(static_cast<std::size_t>(grid.dims.x) * static_cast<std::size_t>(grid.dims.y) *
                     static_cast<std::size_t>(grid.dims.z));
  std::size_t i = 0;
  for (int z = crop.min.z; z < crop.max.z; ++z)
    for (int y = crop.min.y; y < crop.max.y; ++y)
      for (int x = crop.min.x; x < crop.max.x; ++x) grid.values[i++] = source.rawAt(x, y, z);
  placed.sourceDims = grid.dims;
  placed.sourceSpacingMm = grid.spacingMm;
  return grid;
}

void paintItem(BagWriter& w, const PackItem& item, const ItemGrid& grid, Vec3f lo, Vec3f hi) {
  const ItemTransform transform(item);
  const Vec3f half{0.5f * static_cast<float>(grid.dims.x), 0.5f * static_cast<float>(grid.dims.y),
                   0.5f * static_cast<float>(grid.dims.z)};
  const float window = item.windowHi - item.windowLo;
  w.paint(lo, hi, [&](Vec3f p) {
    const Vec3f local = transform.toItem(p);
    const Vec3f u = local / grid.spacingMm + half - Vec3f{0.5f, 0.5f, 0.5f};
    float raw = 0.f;
    if (!grid.sample(u, raw) || raw < item.windowLo) return 0.f;
    const float t = clampf((raw - item.windowLo) / window, 0.f, 1.f);
    return item.densityLo + (item.densityHi - item.densityLo) * t;
  });
}

void paintSuitcase(BagWriter& w, const PackSuitcase& s) {
  paintShell(w, s.minMm, s.maxMm, s.wallMm, s.material);
  const Vec3f c = (s.minMm + s.maxMm) * 0.5f;
  const float top = s.maxMm.z + 4.f;
  const float halfHandle = 0.15f * (s.maxMm.x - s.minMm.x);
  if (s.handle) {
    paintCylinder(w, {c.x - halfHandle, c.y, top}, {c.x + halfHandle, c.y, top}, 9.f, s.material);
    paintCylinder(w, {c.x - halfHandle + 10.f, c.y, top}, {c.x - halfHandle + 10.f, c.y, top - 14.f}, 5.f,
                  DemoMaterials::kMetal);
    paintCylinder(w, {c.x + halfHandle - 10.f, c.y, top}, {c.x + halfHandle - 10.f, c.y, top - 14.f}, 5.f,
                  DemoMaterials::kMetal);
  }
  if (s.wheels) {
    for (const float x : {s.minMm.x + 30.f, s.maxMm.x - 30.f}) {
      paintCylinder(w, {x, s.minMm.y + 15.f, s.minMm.z - 5.f}, {x, s.minMm.y + 45.f, s.minMm.z - 5.f}, 14.f,
                    s.material + 0.04f);
    }
  }
}

// Coins, batteries and plastic buttons at seeded places: the same seed gives the same bag.
void paintScatter(BagWriter& w, const PackScatter& s, std::uint32_t seed) {
  SplitMix random(seed * 0x100000001b3ull + 0x5ca77e12ull);
  for (int i = 0; i < s.count; ++i) {
    const Vec3f p{random.uniform(s.minMm.x, s.maxMm.x), random.uniform(s.minMm.y, s.maxMm.y),
                  random.uniform(s.minMm.z, s.maxMm.z)};
    const float angle = random.uniform(0.f, 2.f * kPi);
    const Vec3f dir{std::cos(angle), std::sin(angle), 0.f};
    switch (random.next() % 3) {
      case 0:
        paintCylinder(w, p, p + Vec3f{0, 0, 2.5f}, random.uniform(8.f, 13.f), DemoMaterials::kMetal - 0.03f);
        break;
      case 1:
        paintCylinder(w, p - dir * 22.f, p + dir * 22.f, 7.f, DemoMaterials::kBattery);
        break;
      default:
        paintCylinder(w, p, p + Vec3f{0, 0, 3.f}, random.uniform(5.f, 9.f), DemoMaterials::kPlastic);
        break;
    }
  }
}

ShurikenShape shurikenOf(const PackThreat& t) {
  ShurikenShape s;
  s.center = t.centerMm;
  s.normal = t.facing;
  // Right as seen from a viewer the plate faces; any horizontal direction when it faces straight up or down.
  const Vec3f side = cross(-t.facing, Vec3f{0, 0, 1});
  s.right = length(side) > 1e-4f ? normalize(side) : Vec3f{1, 0, 0};
  s.up = cross(s.right, -t.facing);
  s.radiusMm = t.radiusMm;
  s.thicknessMm = t.thicknessMm;
  return s;
}

}  // namespace

ItemTransform::ItemTransform(const PackItem& item) : center_(item.centerMm), scale_(item.scale) {
  rows_[0] = {1, 0, 0};
  rows_[1] = {0, 1, 0};
  rows_[2] = {0, 0, 1};
  const int turns[3] = {item.quarterTurns.x, item.quarterTurns.y, item.quarterTurns.z};
  for (int axis = 0; axis < 3; ++axis) {
    for (int n = 0; n < ((turns[axis] % 4) + 4) % 4; ++n) quarterTurn(rows_, axis);
  }
  if (item.yawDegrees != 0.f) {
    const float a = radiansFromDegrees(item.yawDegrees), c = std::cos(a), s = std::sin(a);
    const Vec3f r0 = rows_[0], r1 = rows_[1];
    rows_[0] = r0 * c - r1 * s;
    rows_[1] = r0 * s + r1 * c;
  }
}

Vec3f ItemTransform::toBag(Vec3f localMm) const { return center_ + apply(rows_, localMm) * scale_; }

Vec3f ItemTransform::toItem(Vec3f bagMm) const {
  const Vec3f d = bagMm - center_;
  // The transpose undoes the rotation.
  const Vec3f r{rows_[0].x * d.x + rows_[1].x * d.y + rows_[2].x * d.z,
                rows_[0].y * d.x + rows_[1].y * d.y + rows_[2].y * d.z,
                rows_[0].z * d.x + rows_[1].z * d.y + rows_[2].z * d.z};
  return scale_ == 1.f ? r : r / scale_;
}

PackedBag packBag(const PackSpec& spec, const LoadOptions& loadOptions) {
  PackedBag bag;
  try {
    bag.volume = Volume(VoxelType::kUint16, spec.dims, spec.spacingMm);
  } catch (const VolumeError& e) {
    throw PackError(std::string("grid: ") + e.what());
  }
  bag.volume.name = spec.specFile.empty() ? "packed-bag" : spec.specFile.stem().string();
  bag.volume.provenance = {"pack", spec.specFile.empty() ? "packing description" : spec.specFile.string(), "uint16", "", {}};
  BagWriter w(bag.volume);
  const PackSuitcase& s = spec.suitcase;
  const Vec3f wall{s.wallMm, s.wallMm, s.wallMm};
  const Vec3f interiorLo = s.minMm + wall, interiorHi = s.maxMm - wall;

  auto& kv = bag.keyValues;
  kv.emplace_back("unveil_pack_description", spec.specFile.filename().string());
  kv.emplace_back("unveil_pack_seed", std::to_string(spec.seed));
  // The value scale, so that a reader can tell which value each named material has (render/tip/ calibrates
  // projected threats with it): "scale=60000; air=0; fabric=0.18; ...".
  std::string materials = "scale=" + number(kBagValueScale) + "; air=0";
  for (const auto& [name, density] : namedMaterials()) materials += "; " + name + "=" + number(density);
  kv.emplace_back(std::string(kPackMaterialsKey), materials);
  kv.emplace_back(std::string(kPackSuitcaseKey), text(s.minMm) + " - " + text(s.maxMm) + " mm, wall " + number(s.wallMm) + " mm");

  for (std::size_t i = 0; i < spec.items.size(); ++i) {
    const PackItem& item = spec.items[i];
    const std::string where = "items[" + std::to_string(i) + "] (" + item.name + ")";
    PlacedItem placed;
    placed.name = item.name;
    placed.file = item.file;
    const ItemGrid grid = loadItemGrid(item, where, loadOptions, placed);
    // The item's box in the bag: the hull of its eight transformed corners.
    const ItemTransform transform(item);
    const Vec3f half{0.5f * static_cast<float>(grid.dims.x) * grid.spacingMm.x,
                     0.5f * static_cast<float>(grid.dims.y) * grid.spacingMm.y,
                     0.5f * static_cast<float>(grid.dims.z) * grid.spacingMm.z};
    Vec3f lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3f local{(corner & 1) ? half.x : -half.x, (corner & 2) ? half.y : -half.y, (corner & 4) ? half.z : -half.z};
      const Vec3f p = transform.toBag(local);
      lo = minVec(lo, p);
      hi = maxVec(hi, p);
    }
    constexpr float kToleranceMm = 1e-3f;
    if (lo.x < interiorLo.x - kToleranceMm || lo.y < interiorLo.y - kToleranceMm || lo.z < interiorLo.z - kToleranceMm ||
        hi.x > interiorHi.x + kToleranceMm || hi.y > interiorHi.y + kToleranceMm || hi.z > interiorHi.z + kToleranceMm) {
      throw PackError(where + ": its box " + text(lo) + " - " + text(hi) + " mm leaves the suitcase's inside " +
                      text(interiorLo) + " - " + text(interiorHi) + " mm (move it, turn it or scale it down)");
    }
    placed.boxMinMm = lo;
    placed.boxMaxMm = hi;
    paintItem(w, item, grid, lo, hi);
    std::string description = "name=" + item.name + "; file=" + item.file + "; format=" + placed.format +
                              "; originalType=" + placed.originalType + "; voxels=" + text(grid.dims) +
                              "; spacingMm=" + text(grid.spacingMm);
    if (item.crop) description += "; cropVoxels=" + bracket(item.crop->min) + " - " + bracket(item.crop->max);
    description += "; centerMm=" + text(item.centerMm) + "; quarterTurns=" + bracket(item.quarterTurns) +
                   "; yawDegrees=" + number(item.yawDegrees) + "; scale=" + number(item.scale) + "; window=[" +
                   number(item.windowLo) + ", " + number(item.windowHi) + "] -> density [" + number(item.densityLo) +
                   ", " + number(item.densityHi) + "]";
    kv.emplace_back("unveil_pack_item" + std::to_string(i), description);
    bag.items.push_back(std::move(placed));
  }

  paintSuitcase(w, s);
  const PackClutter& c = spec.clutter;
  for (std::size_t i = 0; i < c.fabric.size(); ++i) {
    paintFabric(w, c.fabric[i].minMm, c.fabric[i].maxMm, spec.seed + static_cast<std::uint32_t>(i), DemoMaterials::kFabric);
  }
  for (const PackBox& box : c.boxes) paintBox(w, box.minMm, box.maxMm, box.material);
  for (const PackRod& rod : c.rods) paintCylinder(w, rod.fromMm, rod.toMm, rod.radiusMm, rod.material);
  if (c.scatter) paintScatter(w, *c.scatter, spec.seed);
  kv.emplace_back("unveil_pack_clutter", std::to_string(c.fabric.size()) + " fabric, " + std::to_string(c.boxes.size()) +
                                             " boxes, " + std::to_string(c.rods.size()) + " rods, " +
                                             std::to_string(c.scatter ? c.scatter->count : 0) + " scattered items");

  if (spec.threat) {
    const PackThreat& t = *spec.threat;
    for (const Vec3f& m : t.mugCentersMm) {
      paintMug(w, m - Vec3f{0, 0, 0.5f * t.mugHeightMm}, t.mugRadiusMm, t.mugHeightMm, t.mugWallMm, t.density);
    }
    paintShuriken(w, shurikenOf(t), t.density);
    kv.emplace_back("unveil_pack_threat", "shuriken radius " + number(t.radiusMm) + " mm at " + text(t.centerMm) +
                                              " facing " + text(t.facing) + ", density " + number(t.density) + ", " +
                                              std::to_string(t.mugCentersMm.size()) + " mugs of the same density");
  }
  bag.volume.setValueRange(0.f, kBagValueScale);
  bag.volume.provenance.metadata = bag.keyValues;
  return bag;
}

}  // namespace unveil

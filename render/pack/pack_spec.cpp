// Reading a packing description: a strict reader that knows each object's fields and names the one at fault.
#include "render/pack/pack_spec.h"

#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <system_error>

#include <nlohmann/json.hpp>

namespace unveil {

namespace {

using nlohmann::json;
namespace fs = std::filesystem;

constexpr int kMaxNesting = 16;

std::string formatNumber(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

// One JSON object being read: every field read is remembered, and finish() rejects the others.
class Fields {
 public:
  Fields(const json& object, std::string where) : object_(object), where_(std::move(where)) {
    if (!object_.is_object()) fail("", "must be an object");
  }

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw PackError(path(field) + ": " + what);
  }
  std::string path(const std::string& field) const {
    if (field.empty()) return where_.empty() ? "the packing description" : where_;
    return where_.empty() ? field : where_ + "." + field;
  }

  bool has(const std::string& field) {
    seen_.insert(field);
    return object_.contains(field);
  }
  const json& require(const std::string& field) {
    if (!has(field)) fail(field, "is missing");
    return object_.at(field);
  }

  double number(const std::string& field, double lo, double hi) {
    const json& v = require(field);
    if (!v.is_number()) fail(field, "must be a number");
    const double d = v.get<double>();
    if (!std::isfinite(d) || d < lo || d > hi) {
      fail(field, "must be in [" + formatNumber(lo) + ", " + formatNumber(hi) + "], got " + formatNumber(d));
    }
    return d;
  }
  float number(const std::string& field, double lo, double hi, float fallback) {
    return has(field) ? static_cast<float>(number(field, lo, hi)) : fallback;
  }
  std::int64_t integer(const std::string& field, std::int64_t lo, std::int64_t hi) {
    const json& v = require(field);
    if (!v.is_number_integer()) fail(field, "must be an integer");
    // Unsigned values above the signed range are out of range whichever bound applies.
    if (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)) {
      fail(field, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    }
    const auto i = v.get<std::int64_t>();
    if (i < lo || i > hi) {
      fail(field, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(i));
    }
    return i;
  }
  bool boolean(const std::string& field, bool fallback) {
    if (!has(field)) return fallback;
    const json& v = object_.at(field);
    if (!v.is_boolean()) fail(field, "must be true or false");
    return v.get<bool>();
  }
  std::string text(const std::string& field) {
    const json& v = require(field);
    if (!v.is_string()) fail(field, "must be a string");
    return v.get<std::string>();
  }
  std::string text(const std::string& field, const std::string& fallback) {
    return has(field) ? text(field) : fallback;
  }

  std::array<double, 3> triple(const std::string& field, double lo, double hi) {
    const json& v = require(field);
    if (!v.is_array() || v.size() != 3) fail(field, "must be an array of 3 numbers");
    std::array<double, 3> out{};
    for (int i = 0; i < 3; ++i) {
      if (!v[i].is_number()) fail(field, "must be an array of 3 numbers");
      out[i] = v[i].get<double>();
      if (!std::isfinite(out[i]) || out[i] < lo || out[i] > hi) {
        fail(field + "[" + std::to_string(i) + "]",
             "must be in [" + formatNumber(lo) + ", " + formatNumber(hi) + "], got " + formatNumber(out[i]));
      }
    }
    return out;
  }
  Vec3f vec3(const std::string& field, double lo, double hi) {
    const auto t = triple(field, lo, hi);
    return {static_cast<float>(t[0]), static_cast<float>(t[1]), static_cast<float>(t[2])};
  }
  Vec3f position(const std::string& field) {
    return vec3(field, -PackLimits::kMaxCoordinateMm, PackLimits::kMaxCoordinateMm);
  }
  Vec3i vec3i(const std::string& field, int lo, int hi) {
    const json& v = require(field);
    if (!v.is_array() || v.size() != 3) fail(field, "must be an array of 3 integers");
    Vec3i out{};
    int* parts[3] = {&out.x, &out.y, &out.z};
    for (int i = 0; i < 3; ++i) {
      if (!v[i].is_number_integer()) fail(field, "must be an array of 3 integers");
      const bool tooBig = v[i].is_number_unsigned() && v[i].get<std::uint64_t>() > static_cast<std::uint64_t>(hi);
      const auto n = tooBig ? std::int64_t{hi} + 1 : v[i].get<std::int64_t>();
      if (n < lo || n > hi) {
        fail(field + "[" + std::to_string(i) + "]",
             "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + v[i].dump());
      }
      *parts[i] = static_cast<int>(n);
    }
    return out;
  }
  // A pair [lo, hi] with lo < hi.
  std::array<double, 2> range(const std::string& field, double lo, double hi) {
    const json& v = require(field);
    if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number()) {
      fail(field, "must be an array of 2 numbers [lo, hi]");
    }
    const double a = v[0].get<double>(), b = v[1].get<double>();
    if (!std::isfinite(a) || !std::isfinite(b) || a < lo || b > hi) {
      fail(field, "must lie in [" + formatNumber(lo) + ", " + formatNumber(hi) + "]");
    }
    if (!(a < b)) fail(field, "must have lo < hi, got [" + formatNumber(a) + ", " + formatNumber(b) + "]");
    return {a, b};
  }
  // A normalised density: a number in [0, 1] or a material name.
  float material(const std::string& field, float fallback) {
    if (!has(field)) return fallback;
    const json& v = object_.at(field);
    if (v.is_string()) {
      if (const auto m = namedMaterial(v.get<std::string>())) return *m;
      fail(field, "unknown material '" + v.get<std::string>() +
                      "' (known: fabric, plastic, paper, liquid, glass, ceramic, battery, metal)");
    }
    return static_cast<float>(number(field, 0.0, 1.0));
  }
  // Calls read(Fields&) for each element of an array of objects.
  template <typename Read>
  void each(const std::string& field, int maxCount, Read read) {
    if (!has(field)) return;
    const json& v = object_.at(field);
    if (!v.is_array()) fail(field, "must be an array");
    if (v.size() > static_cast<std::size_t>(maxCount)) {
      fail(field, "has " + std::to_string(v.size()) + " entries, at most " + std::to_string(maxCount) + " are allowed");
    }
    for (std::size_t i = 0; i < v.size(); ++i) {
      Fields element(v[i], path(field) + "[" + std::to_string(i) + "]");
      read(element);
      element.finish();
    }
  }
  Fields object(const std::string& field) { return Fields(require(field), path(field)); }

  void finish() const {
    for (const auto& [key, unused] : object_.items()) {
      if (!seen_.count(key)) fail(key, "unknown field");
    }
  }

 private:
  const json& object_;
  std::string where_;
  std::set<std::string> seen_;
};

void requireBox(Fields& f, const std::string& what, Vec3f lo, Vec3f hi) {
  if (!(lo.x < hi.x && lo.y < hi.y && lo.z < hi.z)) f.fail(what, "minMm must be below maxMm on every axis");
}

bool inside(Vec3f p, Vec3f lo, Vec3f hi) {
  return p.x >= lo.x && p.y >= lo.y && p.z >= lo.z && p.x <= hi.x && p.y <= hi.y && p.z <= hi.z;
}

std::string describe(Vec3f p) {
  return "[" + formatNumber(p.x) + ", " + formatNumber(p.y) + ", " + formatNumber(p.z) + "]";
}

void requireInside(Fields& f, const std::string& field, Vec3f lo, Vec3f hi, const PackSuitcase& bag) {
  if (!inside(lo, bag.minMm, bag.maxMm) || !inside(hi, bag.minMm, bag.maxMm)) {
    f.fail(field, "the box " + describe(lo) + " - " + describe(hi) + " leaves the suitcase " + describe(bag.minMm) +
                      " - " + describe(bag.maxMm));
  }
}

PackItem readItem(Fields& f, const fs::path& dataRoot, const PackSuitcase& bag) {
  PackItem item;
  item.file = f.text("file");
  item.name = f.text("name", fs::path(item.file).stem().string());
  if (item.file.empty()) f.fail("file", "must not be empty");
  const fs::path file(item.file);
  item.path = file.is_absolute() ? file : dataRoot / file;
  std::error_code error;
  if (!fs::exists(item.path, error)) f.fail("file", "no such file or folder: " + item.path.string());
  item.centerMm = f.position("centerMm");
  if (!inside(item.centerMm, bag.minMm, bag.maxMm)) {
    f.fail("centerMm", describe(item.centerMm) + " is outside the suitcase");
  }
  if (f.has("quarterTurns")) item.quarterTurns = f.vec3i("quarterTurns", -3, 3);
  item.yawDegrees = f.number("yawDegrees", -360.0, 360.0, 0.f);
  item.scale = f.number("scale", PackLimits::kMinScale, PackLimits::kMaxScale, 1.f);
  const auto window = f.range("window", -1e30, 1e30);
  item.windowLo = static_cast<float>(window[0]);
  item.windowHi = static_cast<float>(window[1]);
  if (f.has("density")) {
    const auto density = f.range("density", 0.0, 1.0);
    item.densityLo = static_cast<float>(density[0]);
    item.densityHi = static_cast<float>(density[1]);
  }
  if (f.has("cropVoxels")) {
    Fields crop = f.object("cropVoxels");
    PackCrop c;
    c.min = crop.vec3i("min", 0, 1 << 20);
    c.max = crop.vec3i("max", 1, 1 << 20);
    crop.finish();
    if (!(c.min.x < c.max.x && c.min.y < c.max.y && c.min.z < c.max.z)) {
      f.fail("cropVoxels", "min must be below max on every axis");
    }
    item.crop = c;
  }
  return item;
}

PackThreat readThreat(Fields& f, const PackSuitcase& bag) {
  PackThreat t;
  t.centerMm = f.position("centerMm");
  if (!inside(t.centerMm, bag.minMm, bag.maxMm)) f.fail("centerMm", describe(t.centerMm) + " is outside the suitcase");
  if (f.has("facing")) {
    t.facing = f.vec3("facing", -1e6, 1e6);
    if (length(t.facing) < 1e-6f) f.fail("facing", "must not be the zero vector");
  }
  t.facing = normalize(t.facing);
  t.radiusMm = f.number("radiusMm", 5.0, 500.0, t.radiusMm);
  t.thicknessMm = f.number("thicknessMm", 1.0, 100.0, t.thicknessMm);
  t.density = f.material("density", t.density);
  t.mugRadiusMm = f.number("mugRadiusMm", 10.0, 200.0, t.mugRadiusMm);
  t.mugHeightMm = f.number("mugHeightMm", 10.0, 400.0, t.mugHeightMm);
  t.mugWallMm = f.number("mugWallMm", 1.0, 50.0, t.mugWallMm);
  if (t.mugWallMm >= t.mugRadiusMm) f.fail("mugWallMm", "must be smaller than mugRadiusMm");
  f.each("mugs", PackLimits::kMaxMugs, [&](Fields& mug) {
    const Vec3f c = mug.position("centerMm");
    if (!inside(c, bag.minMm, bag.maxMm)) mug.fail("centerMm", describe(c) + " is outside the suitcase");
    t.mugCentersMm.push_back(c);
  });
  return t;
}

}  // namespace

const std::vector<std::pair<std::string, float>>& namedMaterials() {
  static const std::vector<std::pair<std::string, float>> kMaterials = {
      {"fabric", 0.18f}, {"liquid", 0.28f}, {"plastic", 0.33f}, {"paper", 0.38f},
      {"glass", 0.50f},  {"ceramic", 0.55f}, {"battery", 0.80f}, {"metal", 0.92f}};
  return kMaterials;
}

std::optional<float> namedMaterial(const std::string& name) {
  for (const auto& [materialName, density] : namedMaterials()) {
    if (materialName == name) return density;
  }
  return std::nullopt;
}

PackSpec parsePackSpec(const std::string& jsonText, const fs::path& baseDir,
                       const std::optional<fs::path>& dataRootOverride, const PackLimits& limits) {
  if (jsonText.size() > PackLimits::kMaxSpecBytes) {
    throw PackError("the packing description is larger than " + std::to_string(PackLimits::kMaxSpecBytes) + " bytes");
  }
  json root;
  try {
    root = json::parse(jsonText, [](int depth, json::parse_event_t, json&) {
      if (depth > kMaxNesting) throw PackError("the packing description is nested deeper than " + std::to_string(kMaxNesting) + " levels");
      return true;
    });
  } catch (const json::parse_error& e) {
    throw PackError(std::string("the packing description is not valid JSON: ") + e.what());
  }
  Fields f(root, "");
  PackSpec spec;
  spec.dataRoot = dataRootOverride ? *dataRootOverride : baseDir;
  if (f.has("dataRoot")) {
    const fs::path written = f.text("dataRoot");
    if (!dataRootOverride) spec.dataRoot = written.is_absolute() ? written : baseDir / written;
  }
  {
    Fields grid = f.object("grid");
    spec.dims = grid.vec3i("dims", 8, PackLimits::kMaxAxisVoxels);
    spec.spacingMm = grid.vec3("spacingMm", PackLimits::kMinSpacingMm, PackLimits::kMaxSpacingMm);
    grid.finish();
    const std::uint64_t voxels = static_cast<std::uint64_t>(spec.dims.x) * static_cast<std::uint64_t>(spec.dims.y) *
                                 static_cast<std::uint64_t>(spec.dims.z);
    if (voxels > limits.maxVoxels) {
      grid.fail("dims", std::to_string(voxels) + " voxels exceed the limit of " + std::to_string(limits.maxVoxels));
    }
  }
  if (f.has("seed")) spec.seed = static_cast<std::uint32_t>(f.integer("seed", 0, 0xffffffffLL));
  const Vec3f gridMm{static_cast<float>(spec.dims.x) * spec.spacingMm.x, static_cast<float>(spec.dims.y) * spec.spacingMm.y,
                     static_cast<float>(spec.dims.z) * spec.spacingMm.z};
  {
    Fields bag = f.object("suitcase");
    PackSuitcase& s = spec.suitcase;
    s.minMm = bag.position("minMm");
    s.maxMm = bag.position("maxMm");
    requireBox(bag, "maxMm", s.minMm, s.maxMm);
    if (!inside(s.minMm, {0, 0, 0}, gridMm) || !inside(s.maxMm, {0, 0, 0}, gridMm)) {
      bag.fail("", "the box " + describe(s.minMm) + " - " + describe(s.maxMm) + " leaves the grid [0, 0, 0] - " +
                       describe(gridMm));
    }
    s.wallMm = bag.number("wallMm", 0.5, 100.0, s.wallMm);
    s.material = bag.material("material", s.material);
    s.handle = bag.boolean("handle", s.handle);
    s.wheels = bag.boolean("wheels", s.wheels);
    bag.finish();
  }
  f.each("items", PackLimits::kMaxItems, [&](Fields& item) {
    spec.items.push_back(readItem(item, spec.dataRoot, spec.suitcase));
  });
  if (f.has("clutter")) {
    Fields c = f.object("clutter");
    int shapes = 0;
    auto count = [&](Fields& shape) {
      if (++shapes > PackLimits::kMaxClutterShapes) {
        shape.fail("", "more than " + std::to_string(PackLimits::kMaxClutterShapes) + " clutter shapes");
      }
    };
    c.each("fabric", PackLimits::kMaxClutterShapes, [&](Fields& e) {
      count(e);
      PackFabric fabric{e.position("minMm"), e.position("maxMm")};
      requireBox(e, "maxMm", fabric.minMm, fabric.maxMm);
      requireInside(e, "", fabric.minMm, fabric.maxMm, spec.suitcase);
      spec.clutter.fabric.push_back(fabric);
    });
    c.each("boxes", PackLimits::kMaxClutterShapes, [&](Fields& e) {
      count(e);
      PackBox box{e.position("minMm"), e.position("maxMm"), 0.f};
      requireBox(e, "maxMm", box.minMm, box.maxMm);
      requireInside(e, "", box.minMm, box.maxMm, spec.suitcase);
      box.material = e.material("material", PackBox{}.material);
      spec.clutter.boxes.push_back(box);
    });
    c.each("rods", PackLimits::kMaxClutterShapes, [&](Fields& e) {
      count(e);
      PackRod rod;
      rod.fromMm = e.position("fromMm");
      rod.toMm = e.position("toMm");
      if (length(rod.toMm - rod.fromMm) < 0.1f) e.fail("toMm", "must differ from fromMm");
      requireInside(e, "", minVec(rod.fromMm, rod.toMm), maxVec(rod.fromMm, rod.toMm), spec.suitcase);
      rod.radiusMm = e.number("radiusMm", 0.5, 200.0, rod.radiusMm);
      rod.material = e.material("material", rod.material);
      spec.clutter.rods.push_back(rod);
    });
    if (c.has("scatter")) {
      Fields s = c.object("scatter");
      PackScatter scatter;
      scatter.count = static_cast<int>(s.integer("count", 0, PackLimits::kMaxScatterCount));
      scatter.minMm = s.position("minMm");
      scatter.maxMm = s.position("maxMm");
      requireBox(s, "maxMm", scatter.minMm, scatter.maxMm);
      requireInside(s, "", scatter.minMm, scatter.maxMm, spec.suitcase);
      s.finish();
      spec.clutter.scatter = scatter;
    }
    c.finish();
  }
  if (f.has("threat")) {
    Fields t = f.object("threat");
    spec.threat = readThreat(t, spec.suitcase);
    t.finish();
  }
  f.finish();
  return spec;
}

void regridPackSpec(PackSpec& spec, Vec3i dims, const PackLimits& limits) {
  const std::array<int, 3> newDims{dims.x, dims.y, dims.z}, oldDims{spec.dims.x, spec.dims.y, spec.dims.z};
  const std::array<float, 3> oldSpacing{spec.spacingMm.x, spec.spacingMm.y, spec.spacingMm.z};
  std::array<float, 3> spacing{};
  std::uint64_t voxels = 1;
  for (int a = 0; a < 3; ++a) {
    if (newDims[a] < 8 || newDims[a] > PackLimits::kMaxAxisVoxels) {
      throw PackError("grid dims must lie in [8, " + std::to_string(PackLimits::kMaxAxisVoxels) + "] per axis, not " +
                      std::to_string(newDims[a]));
    }
    voxels *= static_cast<std::uint64_t>(newDims[a]);
    spacing[a] = static_cast<float>(oldDims[a]) * oldSpacing[a] / static_cast<float>(newDims[a]);
    if (!(spacing[a] >= PackLimits::kMinSpacingMm && spacing[a] <= PackLimits::kMaxSpacingMm)) {
      throw PackError("grid dims: a spacing of " + std::to_string(spacing[a]) + " mm leaves [" +
                      std::to_string(PackLimits::kMinSpacingMm) + ", " + std::to_string(PackLimits::kMaxSpacingMm) +
                      "]");
    }
  }
  if (voxels > limits.maxVoxels) {
    throw PackError("grid dims: " + std::to_string(voxels) + " voxels exceed the limit of " +
                    std::to_string(limits.maxVoxels));
  }
  spec.dims = dims;
  spec.spacingMm = Vec3f{spacing[0], spacing[1], spacing[2]};
}

PackSpec loadPackSpec(const fs::path& file, const std::optional<fs::path>& dataRootOverride, const PackLimits& limits) {
  std::error_code error;
  if (!fs::is_regular_file(file, error)) throw PackError(file.string() + ": no such packing description");
  const auto size = fs::file_size(file, error);
  if (error || size > PackLimits::kMaxSpecBytes) {
    throw PackError(file.string() + ": larger than " + std::to_string(PackLimits::kMaxSpecBytes) + " bytes");
  }
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in && !in.eof()) throw PackError(file.string() + ": cannot read");
  fs::path base = file.parent_path();
  if (base.empty()) base = ".";
  try {
    PackSpec spec = parsePackSpec(text.str(), base, dataRootOverride, limits);
    spec.specFile = file;
    return spec;
  } catch (const PackError& e) {
    throw PackError(file.string() + ": " + e.what());
  }
}

}  // namespace unveil

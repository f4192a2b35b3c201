// The labelled bags of the candidate finder's measurement: variants of the shipped packing of real scans, mugs,
// plates and a flask of the threats' materials, and one threat projected by TIP, hidden behind a plate of its
// density where the bag's hiding asks for it.
#include "bench/assist/assist_bags.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "render/demo/bag_painter.h"
#include "render/pack/pack_spec.h"
#include "render/tip/material_calibration.h"
#include "render/tip/threat_model.h"
#include "render/tip/tip_composite.h"
#include "render/volume/loaded_volume.h"
#include "bench/assist/tour_share.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"
#include "session/view_conversion.h"

namespace unveil::assist_bench {

namespace {

// Items move by at most this much (mm) along x and y between variants, within the room their box has.
constexpr float kMaxItemShiftMm = 40.f;
constexpr float kMaxClutterShiftMm = 25.f;
constexpr float kMaxMugGroupShiftMm = 30.f;
// A decoy is placed where at most this share of its voxels lies on solid items (it may lean on them), an
// occluder where at most kMaxOccluderOverlapShare does (it must stand in front of one given threat).
constexpr float kMaxDecoyOverlapShare = 0.02f;
constexpr float kMaxOccluderOverlapShare = 0.15f;
constexpr int kDecoyPlaceTries = 96;
// The occluder stands this far in front of the threat's nearest voxel (room for the lens between them) and
// reaches this far beyond its silhouette on every side it covers.
constexpr float kOccluderGapMm = 12.f;
// The margin tried first, then wider ones until a wholly hidden threat shows no pixel on screen.
constexpr std::array<float, 3> kOccluderMarginsVoxels{2.f, 4.f, 6.f};
// Projections tried per layout (each a new TIP seed), and layouts per bag (items, mugs and decoys placed anew)
// before the bag is given up.
constexpr int kMaxPlacementAttempts = 8;
// A mostly hidden threat shows less than GeneratorSettings::kMostlyHiddenShare of itself; the occluder covers these
// shares of its silhouette in turn until one gives a visible share in (0, kMostlyHiddenShare).
constexpr float kMostlyHiddenShare = GeneratorSettings::kMostlyHiddenShare;
constexpr std::array<float, 8> kPartialCovers{0.90f, 0.94f, 0.97f, 0.85f, 0.80f, 0.70f, 0.60f, 0.50f};
// For threats that must hide, the TIP interior leaves room for the occluder in front (towards -y) and above.
constexpr float kHiddenFrontRoomMm = 50.f;
constexpr float kHiddenTopRoomMm = 60.f;

class Random {
 public:
  explicit Random(std::uint64_t seed) : state_(seed * 0x9e3779b97f4a7c15ull + 0x632be59bd9b4e019ull) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  float uniform(float lo, float hi) { return lo + (hi - lo) * static_cast<float>(next() >> 40) / 16777216.f; }

 private:
  std::uint64_t state_;
};

struct DecoyKind {
  const char* name;
  const char* material;  // the packer's name; "liquid" is a flask: liquid in glass walls
  float thicknessMm;
  Vec2f minSizeMm, maxSizeMm;  // in its plane
};
// A steel plate (a tray, a pan's base), a ceramic plate, a flat glass flask of liquid.
constexpr std::array<DecoyKind, 3> kDecoyKinds{{
    {"steel plate", "metal", 5.f, {140.f, 90.f}, {240.f, 160.f}},
    {"ceramic plate", "ceramic", 10.f, {150.f, 110.f}, {230.f, 180.f}},
    {"glass flask", "liquid", 40.f, {110.f, 80.f}, {180.f, 140.f}},
}};
constexpr float kFlaskWallMm = 8.f;

const DecoyKind& occluderKindFor(Material primary) {
  switch (primary) {
    case Material::kCeramic:
    case Material::kGlass: return kDecoyKinds[1];
    case Material::kLiquid: return kDecoyKinds[2];
    default: return kDecoyKinds[0];
  }
}

float packerDensity(const std::string& name) {
  const auto d = namedMaterial(name);
  if (!d) throw std::runtime_error("the packer names no material '" + name + "'");
  return *d;
}

// The plate's frame: u and v span its plane, n is its normal.
void plateFrame(Vec3f n, Vec3f& u, Vec3f& v) {
  const Vec3f up = std::fabs(n.z) > 0.9f ? Vec3f{1.f, 0.f, 0.f} : Vec3f{0.f, 0.f, 1.f};
  u = normalize(cross(n, up));
  v = cross(u, n);
}

std::array<Vec3f, 8> plateCorners(const Decoy& d) {
  Vec3f u, v;
  plateFrame(d.normal, u, v);
  std::array<Vec3f, 8> c{};
  for (int i = 0; i < 8; ++i) {
    c[static_cast<std::size_t>(i)] = d.centerMm + u * ((i & 1) ? d.halfSizeMm.x : -d.halfSizeMm.x) +
                                     v * ((i & 2) ? d.halfSizeMm.y : -d.halfSizeMm.y) +
                                     d.normal * ((i & 4) ? d.halfSizeMm.z : -d.halfSizeMm.z);
  }
  return c;
}

bool insideBox(const std::array<Vec3f, 8>& corners, Vec3f lo, Vec3f hi) {
  for (const Vec3f& p : corners) {
    if (p.x < lo.x || p.y < lo.y || p.z < lo.z || p.x > hi.x || p.y > hi.y || p.z > hi.z) return false;
  }
  return true;
}

// The plate's voxels inside the box [clipLo, clipHi] (the suitcase's inside: a plate ends at its walls).
template <typename Fn>
void forPlateVoxels(const Volume& volume, const Decoy& d, Vec3f clipLo, Vec3f clipHi, Fn fn) {
  Vec3f u, v;
  plateFrame(d.normal, u, v);
  const auto corners = plateCorners(d);
  Vec3f lo = corners[0], hi = corners[0];
  for (const Vec3f& p : corners) lo = minVec(lo, p), hi = maxVec(hi, p);
  lo = maxVec(lo, clipLo);
  hi = minVec(hi, clipHi);
  const Vec3f s = volume.spacingMm();
  const Vec3i n = volume.dims();
  const int x0 = std::max(0, static_cast<int>(std::floor(lo.x / s.x))), x1 = std::min(n.x - 1, static_cast<int>(std::ceil(hi.x / s.x)));
  const int y0 = std::max(0, static_cast<int>(std::floor(lo.y / s.y))), y1 = std::min(n.y - 1, static_cast<int>(std::ceil(hi.y / s.y)));
  const int z0 = std::max(0, static_cast<int>(std::floor(lo.z / s.z))), z1 = std::min(n.z - 1, static_cast<int>(std::ceil(hi.z / s.z)));
  for (int z = z0; z <= z1; ++z)
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const Vec3f p{(static_cast<float>(x) + 0.5f) * s.x, (static_cast<float>(y) + 0.5f) * s.y, (static_cast<float>(z) + 0.5f) * s.z};
        const Vec3f q = p - d.centerMm;
        if (p.x < clipLo.x || p.y < clipLo.y || p.z < clipLo.z || p.x > clipHi.x || p.y > clipHi.y || p.z > clipHi.z) continue;
        if (std::fabs(dot(q, u)) <= d.halfSizeMm.x && std::fabs(dot(q, v)) <= d.halfSizeMm.y &&
            std::fabs(dot(q, d.normal)) <= d.halfSizeMm.z) {
          fn(x, y, z);
        }
      }
}

// Share of the plate's voxels that already hold a solid item.
float overlapShare(const Volume& volume, const Decoy& d, Vec3f clipLo, Vec3f clipHi, float solidValue) {
  std::uint64_t all = 0, solid = 0;
  forPlateVoxels(volume, d, clipLo, clipHi, [&](int x, int y, int z) {
    ++all;
    if (volume.rawAt(x, y, z) >= solidValue) ++solid;
  });
  return all ? static_cast<float>(solid) / static_cast<float>(all) : 1.f;
}

// Painted within [clipLo, clipHi] only.
void paintPlate(Volume& volume, const Decoy& d, Vec3f clipLo, Vec3f clipHi) {
  Vec3f u, v;
  plateFrame(d.normal, u, v);
  const auto corners = plateCorners(d);
  Vec3f lo = corners[0], hi = corners[0];
  for (const Vec3f& p : corners) lo = minVec(lo, p), hi = maxVec(hi, p);
  lo = maxVec(lo, clipLo);
  hi = minVec(hi, clipHi);
  BagWriter w(volume);
  const Vec3f half = d.halfSizeMm;
  auto local = [&](Vec3f p) {
    const Vec3f q = p - d.centerMm;
    // Outside the clip box: as far outside the plate as can be.
    if (p.x < clipLo.x || p.y < clipLo.y || p.z < clipLo.z || p.x > clipHi.x || p.y > clipHi.y || p.z > clipHi.z) {
      return Vec3f{1e6f, 1e6f, 1e6f};
    }
    return Vec3f{dot(q, u), dot(q, v), dot(q, d.normal)};
  };
  if (d.material == "liquid") {
    // Liquid in glass walls: the liquid first, then the denser glass over it (the densest material wins).
    const Vec3f inner = half - Vec3f{kFlaskWallMm, kFlaskWallMm, kFlaskWallMm};
    const float liquid = packerDensity("liquid"), glass = packerDensity("glass");
    w.paint(lo, hi, [&](Vec3f p) { return liquid * w.edge(boxDistance(local(p), inner * -1.f, inner)); });
    w.paint(lo, hi, [&](Vec3f p) {
      const Vec3f q = local(p);
      return glass * w.edge(std::max(boxDistance(q, half * -1.f, half), -boxDistance(q, inner * -1.f, inner)));
    });
  } else {
    const float density = packerDensity(d.material);
    w.paint(lo, hi, [&](Vec3f p) { return density * w.edge(boxDistance(local(p), half * -1.f, half)); });
  }
}

// A decoy of `kind` somewhere inside, tilted up to about 45 degrees from facing the default view, where it
// barely touches solid items; nullopt when no try fits.
std::optional<Decoy> placeDecoy(const Volume& volume, const DecoyKind& kind, Vec3f towardsViewer, Vec3f lo, Vec3f hi,
                                float solidValue, Random& random) {
  for (int t = 0; t < kDecoyPlaceTries; ++t) {
    Decoy d;
    d.name = kind.name;
    d.material = kind.material;
    const Vec3f jitter{random.uniform(-1.f, 1.f), random.uniform(-1.f, 1.f), random.uniform(-1.f, 1.f)};
    d.normal = normalize(towardsViewer + jitter * 0.6f);
    d.halfSizeMm = {0.5f * random.uniform(kind.minSizeMm.x, kind.maxSizeMm.x),
                    0.5f * random.uniform(kind.minSizeMm.y, kind.maxSizeMm.y), 0.5f * kind.thicknessMm};
    d.centerMm = {random.uniform(lo.x, hi.x), random.uniform(lo.y, hi.y), random.uniform(lo.z, hi.z)};
    if (!insideBox(plateCorners(d), lo, hi)) continue;
    if (overlapShare(volume, d, lo, hi, solidValue) > kMaxDecoyOverlapShare) continue;
    return d;
  }
  return std::nullopt;
}

// The plate of `kind` in front of the threat, facing the viewer, covering the silhouette of its solid voxels
// (their centres as the placement's rays leave them) wholly, or up to the `cover` quantile along its longer side.
Decoy occluderFor(const Projection& p, const DecoyKind& kind, float cover, float marginVoxels) {
  const Vec3f n = normalize(p.towardsViewer);
  Vec3f u, v;
  plateFrame(n, u, v);
  std::vector<float> as, bs;
  float cMax = -1e30f;
  for (const Projection::SolidBlock& b : p.solidBlocks) {
    for (int i = 0; i < 8; ++i) {
      const Vec3f q{(i & 1) ? b.maxMm.x : b.minMm.x, (i & 2) ? b.maxMm.y : b.minMm.y, (i & 4) ? b.maxMm.z : b.minMm.z};
      as.push_back(dot(q, u));
      bs.push_back(dot(q, v));
      cMax = std::max(cMax, dot(q, n));
    }
  }
  const float margin = marginVoxels * std::max(p.bagSpacingMm.x, std::max(p.bagSpacingMm.y, p.bagSpacingMm.z));
  const auto [aLoIt, aHiIt] = std::minmax_element(as.begin(), as.end());
  const auto [bLoIt, bHiIt] = std::minmax_element(bs.begin(), bs.end());
  float aLo = *aLoIt - margin, aHi = *aHiIt + margin, bLo = *bLoIt - margin, bHi = *bHiIt + margin;
  if (cover < 1.f) {
    // Cut back along the longer side: the threat's far end there shows.
    std::vector<float>& along = (*aHiIt - *aLoIt) >= (*bHiIt - *bLoIt) ? as : bs;
    const std::size_t k = std::min(along.size() - 1, static_cast<std::size_t>(cover * static_cast<float>(along.size())));
    std::nth_element(along.begin(), along.begin() + static_cast<std::ptrdiff_t>(k), along.end());
    if (&along == &as) aHi = as[k];
    else bHi = bs[k];
  }
  Decoy d;
  d.name = kind.name;
  d.material = kind.material;
  d.normal = n;
  d.occluder = true;
  d.halfSizeMm = {0.5f * (aHi - aLo), 0.5f * (bHi - bLo), 0.5f * kind.thicknessMm};
  const float c = cMax + kOccluderGapMm + 0.5f * kind.thicknessMm;
  d.centerMm = u * (0.5f * (aLo + aHi)) + v * (0.5f * (bLo + bHi)) + n * c;
  return d;
}

nlohmann::json vec(Vec3f v) { return nlohmann::json::array({v.x, v.y, v.z}); }
Vec3f vecOf(const nlohmann::json& j, const char* key) {
  const nlohmann::json& a = j.at(key);
  if (!a.is_array() || a.size() != 3) throw std::runtime_error(std::string("label field ") + key + " is not [x, y, z]");
  return {a[0].get<float>(), a[1].get<float>(), a[2].get<float>()};
}

}  // namespace

std::string readText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path.string());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

RenderView readViewFile(const std::filesystem::path& path) {
  const protocol::ProtocolLimits limits;
  return session::toRender(protocol::parseViewDescription(protocol::parseJsonLimited(readText(path), limits), limits));
}

void checkBagSet(const LabelFile& labels, const BagSetInfo& set) {
  for (const BagLabel& b : labels.bags) {
    if (b.set != set.name || b.seed < set.firstSeed || b.seed > set.lastSeed) {
      throw std::runtime_error("bag " + b.file + " (seed " + std::to_string(b.seed) + ", set " + b.set +
                               ") is not of the " + set.name + " set's seeds " + std::to_string(set.firstSeed) + "-" +
                               std::to_string(set.lastSeed));
    }
  }
}

const BagSetInfo* bagSetByName(const std::string& name) {
  if (name == kFitSet.name) return &kFitSet;
  if (name == kMeasureSet.name) return &kMeasureSet;
  return nullptr;
}

const char* hidingName(Hiding hiding) {
  switch (hiding) {
    case Hiding::kPlaced: return "placed";
    case Hiding::kMostlyHidden: return "mostly-hidden";
    case Hiding::kWhollyHidden: return "wholly-hidden";
  }
  return "placed";
}

Hiding hidingOfBag(int i) {
  const int h = i % 4;
  return h < 2 ? Hiding::kPlaced : h == 2 ? Hiding::kMostlyHidden : Hiding::kWhollyHidden;
}

const std::string& threatOfBag(int i) {
  const auto& library = threatLibrary();
  return library[static_cast<std::size_t>((i + i / 4) % static_cast<int>(library.size()))].name;
}

nlohmann::json labelJson(const BagLabel& l) {
  nlohmann::json j{{"file", l.file}, {"set", l.set}, {"seed", l.seed}, {"layout", l.layout}, {"dims", l.dims}, {"spacingMm", l.spacingMm},
                   {"hasThreat", l.hasThreat}};
  nlohmann::json decoys = nlohmann::json::array();
  for (const Decoy& d : l.decoys) {
    decoys.push_back({{"name", d.name}, {"material", d.material}, {"centerMm", vec(d.centerMm)}, {"normal", vec(d.normal)},
                      {"halfSizeMm", vec(d.halfSizeMm)}, {"occluder", d.occluder}});
  }
  j["decoys"] = decoys;
  nlohmann::json contents = nlohmann::json::array();
  for (const Content& c : l.contents) contents.push_back({{"name", c.name}, {"boxMinMm", vec(c.boxMinMm)}, {"boxMaxMm", vec(c.boxMaxMm)}});
  j["contents"] = contents;
  if (l.hasThreat) {
    j["withoutFile"] = l.withoutFile;
    j["threat"] = l.threat;
    j["hiding"] = hidingName(l.hiding);
    j["pose"] = {{"centerMm", vec(l.pose.centerMm)}, {"axisX", vec(l.pose.axisX)}, {"axisY", vec(l.pose.axisY)},
                 {"axisZ", vec(l.pose.axisZ)}};
    j["digest"] = l.digest;
    j["boxMinMm"] = vec(l.boxMinMm);
    j["boxMaxMm"] = vec(l.boxMaxMm);
    j["anchorMm"] = vec(l.anchorMm);
    j["sphereCenterMm"] = vec(l.sphereCenterMm);
    j["sphereRadiusMm"] = l.sphereRadiusMm;
    j["visibleShare"] = l.visibleShare;
    j["hiddenShare"] = l.hiddenShare;
    j["occludedShare"] = l.occludedShare;
    j["projectionSeed"] = l.projectionSeed;
    j["seenShare"] = l.seenShare;
  }
  return j;
}

BagLabel labelFromJson(const nlohmann::json& j) {
  BagLabel l;
  l.file = j.at("file").get<std::string>();
  l.set = j.at("set").get<std::string>();
  l.seed = j.at("seed").get<std::uint32_t>();
  l.layout = j.at("layout").get<int>();
  l.dims = j.at("dims").get<int>();
  l.spacingMm = j.at("spacingMm").get<float>();
  l.hasThreat = j.at("hasThreat").get<bool>();
  for (const auto& d : j.at("decoys")) {
    l.decoys.push_back({d.at("name").get<std::string>(), d.at("material").get<std::string>(), vecOf(d, "centerMm"),
                        vecOf(d, "normal"), vecOf(d, "halfSizeMm"), d.at("occluder").get<bool>()});
  }
  for (const auto& c : j.at("contents")) l.contents.push_back({c.at("name").get<std::string>(), vecOf(c, "boxMinMm"), vecOf(c, "boxMaxMm")});
  if (l.hasThreat) {
    l.withoutFile = j.at("withoutFile").get<std::string>();
    l.threat = j.at("threat").get<std::string>();
    const std::string hiding = j.at("hiding").get<std::string>();
    if (hiding == "placed") l.hiding = Hiding::kPlaced;
    else if (hiding == "mostly-hidden") l.hiding = Hiding::kMostlyHidden;
    else if (hiding == "wholly-hidden") l.hiding = Hiding::kWhollyHidden;
    else throw std::runtime_error("label hiding '" + hiding + "' is none of placed, mostly-hidden, wholly-hidden");
    const nlohmann::json& pose = j.at("pose");
    l.pose.centerMm = vecOf(pose, "centerMm");
    l.pose.axisX = vecOf(pose, "axisX");
    l.pose.axisY = vecOf(pose, "axisY");
    l.pose.axisZ = vecOf(pose, "axisZ");
    l.digest = j.at("digest").get<std::string>();
    l.boxMinMm = vecOf(j, "boxMinMm");
    l.boxMaxMm = vecOf(j, "boxMaxMm");
    l.anchorMm = vecOf(j, "anchorMm");
    l.sphereCenterMm = vecOf(j, "sphereCenterMm");
    l.sphereRadiusMm = j.at("sphereRadiusMm").get<float>();
    l.visibleShare = j.at("visibleShare").get<float>();
    l.hiddenShare = j.at("hiddenShare").get<float>();
    l.occludedShare = j.at("occludedShare").get<float>();
    l.projectionSeed = j.at("projectionSeed").get<std::uint32_t>();
    l.seenShare = j.at("seenShare").get<float>();
  }
  return l;
}

LabelFile readLabels(const std::filesystem::path& labelsJson) {
  LabelFile f;
  f.folder = labelsJson.parent_path();
  const nlohmann::json j = nlohmann::json::parse(readText(labelsJson));
  f.header = j.at("generator");
  for (const auto& b : j.at("bags")) f.bags.push_back(labelFromJson(b));
  return f;
}

BagGenerator::BagGenerator(const GeneratorSettings& settings) : settings_(settings), backend_(makeCpuBackend(settings.threads)) {
  if (settings_.dims < 16 || settings_.dims > 512) throw std::runtime_error("--dims must be in [16, 512]");
  baseSpec_ = nlohmann::json::parse(readText(settings_.spec));
  std::optional<std::filesystem::path> root;
  if (!settings_.dataRoot.empty()) root = settings_.dataRoot;
  // The items' boxes in the shipped packing, to know how far each may move.
  const PackSpec base = parsePackSpec(baseSpec_.dump(), settings_.spec.parent_path(), root);
  baseItems_ = packBag(base).items;
  const Vec3f wall{base.suitcase.wallMm, base.suitcase.wallMm, base.suitcase.wallMm};
  interiorMinMm_ = base.suitcase.minMm + wall;
  interiorMaxMm_ = base.suitcase.maxMm - wall;
}

GeneratedBag BagGenerator::threatBag(const BagSetInfo& set, int index) const {
  if (index < 0 || index >= kMaxBagsPerKind) throw std::runtime_error("threat bag index out of range");
  return make(set, set.firstSeed + static_cast<std::uint32_t>(index), &threatOfBag(index), hidingOfBag(index));
}

GeneratedBag BagGenerator::cleanBag(const BagSetInfo& set, int index) const {
  if (index < 0 || index >= kMaxBagsPerKind) throw std::runtime_error("clean bag index out of range");
  return make(set, set.firstSeed + kCleanSeedOffset + static_cast<std::uint32_t>(index), nullptr, Hiding::kPlaced);
}

GeneratedBag BagGenerator::make(const BagSetInfo& set, std::uint32_t seed, const std::string* threatName, Hiding hiding) const {
  std::string tried;
  for (int layout = 0; layout < kMaxLayouts; ++layout) {
    if (auto bag = makeLayout(set, seed, layout, threatName, hiding, tried)) return std::move(*bag);
  }
  throw std::runtime_error("bag " + std::to_string(seed) + ": no placement of " + *threatName + " is " + hidingName(hiding) +
                           " in " + std::to_string(kMaxLayouts) + " layouts of " + std::to_string(kMaxPlacementAttempts) +
                           " attempts:" + tried);
}

std::optional<GeneratedBag> BagGenerator::makeLayout(const BagSetInfo& set, std::uint32_t seed, int layout,
                                                     const std::string* threatName, Hiding hiding, std::string& tried) const {
  // Layout 0 of a seed, then others where its threat found no place that hides it as asked.
  Random random(static_cast<std::uint64_t>(seed) * kMaxLayouts + static_cast<std::uint64_t>(layout));
  const float spacing = GeneratorSettings::kGridEdgeMm / static_cast<float>(settings_.dims);
  // The packing: the shipped one without its shuriken, on this grid, its items and clutter moved, another seed.
  nlohmann::json j = baseSpec_;
  j.erase("threat");
  j["grid"] = {{"dims", {settings_.dims, settings_.dims, settings_.dims}}, {"spacingMm", {spacing, spacing, spacing}}};
  j["seed"] = seed;
  const Vec3f lo = interiorMinMm_, hi = interiorMaxMm_;
  for (std::size_t i = 0; i < baseItems_.size() && i < j["items"].size(); ++i) {
    auto& c = j["items"][i]["centerMm"];
    const float room[2][2] = {{lo.x - baseItems_[i].boxMinMm.x, hi.x - baseItems_[i].boxMaxMm.x},
                              {lo.y - baseItems_[i].boxMinMm.y, hi.y - baseItems_[i].boxMaxMm.y}};
    for (int a = 0; a < 2; ++a) {
      const float minShift = std::max(-kMaxItemShiftMm, room[a][0] + 0.5f), maxShift = std::min(kMaxItemShiftMm, room[a][1] - 0.5f);
      const float shift = random.uniform(minShift, maxShift);
      if (maxShift > minShift) c[static_cast<std::size_t>(a)] = c[static_cast<std::size_t>(a)].get<float>() + shift;
    }
  }
  if (j.contains("clutter")) {
    auto shiftBox = [&](nlohmann::json& a, nlohmann::json& b) {
      for (std::size_t k = 0; k < 2; ++k) {
        const float amin = std::min(a[k].get<float>(), b[k].get<float>()), amax = std::max(a[k].get<float>(), b[k].get<float>());
        const float loK = k == 0 ? lo.x : lo.y, hiK = k == 0 ? hi.x : hi.y;
        const float minShift = std::max(-kMaxClutterShiftMm, loK - amin + 1.f), maxShift = std::min(kMaxClutterShiftMm, hiK - amax - 1.f);
        const float shift = random.uniform(minShift, maxShift);
        if (maxShift <= minShift) continue;
        a[k] = a[k].get<float>() + shift;
        b[k] = b[k].get<float>() + shift;
      }
    };
    for (auto& box : j["clutter"]["boxes"]) shiftBox(box["minMm"], box["maxMm"]);
    for (auto& rod : j["clutter"]["rods"]) shiftBox(rod["fromMm"], rod["toMm"]);
  }
  std::optional<std::filesystem::path> root;
  if (!settings_.dataRoot.empty()) root = settings_.dataRoot;
  PackedBag packed = packBag(parsePackSpec(j.dump(), settings_.spec.parent_path(), root));
  Volume bag = std::move(packed.volume);
  GeneratedBag out;
  BagLabel& label = out.label;
  // What the bench names candidates by: the scans, the clutter, the scattered small items.
  for (const PlacedItem& item : packed.items) label.contents.push_back({item.name, item.boxMinMm, item.boxMaxMm});
  if (j.contains("clutter")) {
    const nlohmann::json& c = j["clutter"];
    auto v3 = [](const nlohmann::json& a) { return Vec3f{a[0].get<float>(), a[1].get<float>(), a[2].get<float>()}; };
    int k = 0;
    for (const auto& box : c.value("boxes", nlohmann::json::array())) {
      const Vec3f a = v3(box["minMm"]), b = v3(box["maxMm"]);
      label.contents.push_back({"box " + std::to_string(k++) + " (" + box.value("material", std::string("paper")) + ")", minVec(a, b), maxVec(a, b)});
    }
    k = 0;
    for (const auto& rod : c.value("rods", nlohmann::json::array())) {
      const Vec3f a = v3(rod["fromMm"]), b = v3(rod["toMm"]);
      const float r = rod.value("radiusMm", 5.f);
      const Vec3f pad{r, r, r};
      label.contents.push_back({"rod " + std::to_string(k++) + " (" + rod.value("material", std::string("metal")) + ")",
                                minVec(a, b) - pad, maxVec(a, b) + pad});
    }
    if (c.contains("scatter")) {
      const Vec3f pad{15.f, 15.f, 15.f};  // a battery reaches 22 mm from its centre, a coin 13
      label.contents.push_back({"scattered coins, batteries, buttons", v3(c["scatter"]["minMm"]) - pad, v3(c["scatter"]["maxMm"]) + pad});
    }
  }
  const MaterialCalibration calibration = calibrationFor(bag);
  const float solid = calibration.solidThreshold();

  // The shipped packing's four mugs (without its shuriken), moved together.
  if (baseSpec_.contains("threat")) {
    const nlohmann::json& t = baseSpec_["threat"];
    const float dx = random.uniform(-kMaxMugGroupShiftMm, kMaxMugGroupShiftMm), dy = random.uniform(-kMaxMugGroupShiftMm, kMaxMugGroupShiftMm);
    const float radius = t.value("mugRadiusMm", 40.f), height = t.value("mugHeightMm", 95.f), wallMm = t.value("mugWallMm", 6.f);
    BagWriter w(bag);
    for (const auto& mug : t["mugs"]) {
      const Vec3f c{mug["centerMm"][0].get<float>() + dx, mug["centerMm"][1].get<float>() + dy, mug["centerMm"][2].get<float>()};
      paintMug(w, c - Vec3f{0.f, 0.f, 0.5f * height}, radius, height, wallMm, packerDensity("ceramic"));
      const float handle = 0.45f * height;  // the handle reaches out on the +x side
      label.contents.push_back({"mug", c - Vec3f{radius, radius, 0.5f * height}, c + Vec3f{radius + handle, radius, 0.5f * height}});
    }
  }

  // The share of the threat seen from the default view, rendered (when the settings give the view).
  auto seenOnScreen = [&](const Volume& without, const Projection& p) -> std::optional<TourShare> {
    if (!settings_.view) return std::nullopt;
    const LoadedVolume withV("with", compositeThreat(without, p, settings_.threads)), withoutV("without", Volume(without));
    return seenWithoutLens(*backend_, withV, withoutV, p, *settings_.view, settings_.threads);
  };
  const ThreatModel* threat = threatName ? findThreat(*threatName) : nullptr;
  if (threatName && !threat) throw std::runtime_error("no threat named " + *threatName);
  const ProjectionOptions defaults;
  const DecoyKind* occluderKind = threat && hiding != Hiding::kPlaced ? &occluderKindFor(threat->primary) : nullptr;
  for (const DecoyKind& kind : kDecoyKinds) {
    if (&kind == occluderKind) continue;
    if (auto d = placeDecoy(bag, kind, defaults.towardsViewer, lo, hi, solid, random)) {
      paintPlate(bag, *d, lo, hi);
      label.decoys.push_back(*d);
    }
  }

  label.set = set.name;
  label.seed = seed;
  label.layout = layout;
  label.dims = settings_.dims;
  label.spacingMm = spacing;
  out.keyValues = packed.keyValues;
  if (!threat) {
    out.keyValues.emplace_back("unveil_assist_bag", std::string("set=") + set.name + "; seed=" + std::to_string(seed) + "; clean");
    out.volume = std::move(bag);
    return std::optional<GeneratedBag>(std::move(out));
  }

  tried += " (layout " + std::to_string(layout) + ")";
  for (int attempt = 0; attempt < kMaxPlacementAttempts; ++attempt) {
    ProjectionOptions options;
    options.threads = settings_.threads;
    // Every other attempt of a threat that must hide leaves room in front of it and above it for the occluder.
    if (hiding != Hiding::kPlaced && attempt % 2 == 0) {
      options.interiorMinMm = lo + Vec3f{0.f, kHiddenFrontRoomMm, 0.f};
      options.interiorMaxMm = hi - Vec3f{0.f, 0.f, kHiddenTopRoomMm};
    }
    const std::uint32_t projectionSeed = (seed * static_cast<std::uint32_t>(kMaxLayouts) + static_cast<std::uint32_t>(layout)) *
                                             static_cast<std::uint32_t>(kMaxPlacementAttempts) + static_cast<std::uint32_t>(attempt);
    std::optional<Projection> placed;
    try {
      placed = projectThreat(bag, calibration, *threat, projectionSeed, options);
    } catch (const TipError& e) {
      tried += " [" + std::to_string(attempt) + ": " + e.what() + "]";
      continue;
    }
    std::optional<Projection> chosen;
    std::optional<Decoy> occluder;
    Volume hidden;
    std::optional<TourShare> seen;
    if (hiding == Hiding::kPlaced) {
      chosen = projectThreatAt(bag, calibration, *threat, placed->pose);
      seen = seenOnScreen(bag, *chosen);
    } else {
      // Mostly hidden: the covers in turn at the first margin; wholly hidden: the whole silhouette, wider and wider.
      std::vector<std::pair<float, float>> tries;  // cover, margin (voxels)
      if (hiding == Hiding::kWhollyHidden) {
        for (float m : kOccluderMarginsVoxels) tries.push_back({1.f, m});
      } else {
        for (float c : kPartialCovers) tries.push_back({c, kOccluderMarginsVoxels[0]});
      }
      for (const auto& [cover, margin] : tries) {
        const Decoy d = occluderFor(*placed, *occluderKind, cover, margin);
        if (overlapShare(bag, d, lo, hi, solid) > kMaxOccluderOverlapShare) {
          tried += " [" + std::to_string(attempt) + ": the occluder cuts through items]";
          break;
        }
        Volume candidate = bag;
        paintPlate(candidate, d, lo, hi);
        Projection p = projectThreatAt(candidate, calibration, *threat, placed->pose);
        const float visible = 1.f - std::max(p.hiddenShare, p.occludedShare);
        bool ok = hiding == Hiding::kWhollyHidden ? visible <= 0.f : visible > 0.f && visible < kMostlyHiddenShare;
        std::optional<TourShare> onScreen;
        if (ok) {
          onScreen = seenOnScreen(candidate, p);
          if (onScreen) {
            ok = hiding == Hiding::kWhollyHidden ? onScreen->seenPixels == 0
                                                 : onScreen->seenPixels > 0 && onScreen->seen() < kMostlyHiddenShare;
          }
        }
        if (ok) {
          chosen = std::move(p);
          occluder = d;
          hidden = std::move(candidate);
          seen = onScreen;
          break;
        }
        char note[128];
        std::snprintf(note, sizeof note, " [%d: cover %.2f, margin %.0f: %.3f visible, %.3f seen]", attempt,
                      static_cast<double>(cover), static_cast<double>(margin), static_cast<double>(visible),
                      onScreen ? onScreen->seen() : -1.0);
        tried += note;
      }
      if (!chosen) continue;
      bag = std::move(hidden);
      label.decoys.push_back(*occluder);
    }
    const Projection& p = *chosen;
    label.hasThreat = true;
    label.threat = threat->name;
    label.hiding = hiding;
    label.pose = p.pose;
    label.digest = projectionDigest(p);
    label.boxMinMm = p.solidBlocks.empty() ? p.sphereCenterMm : p.solidBlocks.front().minMm;
    label.boxMaxMm = label.boxMinMm;
    for (const auto& b : p.solidBlocks) label.boxMinMm = minVec(label.boxMinMm, b.minMm), label.boxMaxMm = maxVec(label.boxMaxMm, b.maxMm);
    label.anchorMm = p.anchorMm;
    label.sphereCenterMm = p.sphereCenterMm;
    label.sphereRadiusMm = p.sphereRadiusMm;
    label.hiddenShare = p.hiddenShare;
    label.occludedShare = p.occludedShare;
    label.visibleShare = 1.f - std::max(p.hiddenShare, p.occludedShare);
    label.seenShare = seen ? static_cast<float>(seen->seen()) : -1.f;
    label.projectionSeed = projectionSeed;
    out.keyValues.emplace_back("unveil_assist_bag", std::string("set=") + set.name + "; seed=" + std::to_string(seed) +
                                                        "; threat=" + threat->name + "; hiding=" + hidingName(hiding) +
                                                        "; digest=" + label.digest);
    out.volume = compositeThreat(bag, p, settings_.threads);
    out.without = std::move(bag);
    out.projection = std::move(chosen);
    return out;
  }
  return std::nullopt;
}

Projection labelledProjection(const Volume& bag, const BagLabel& label) {
  const ThreatModel* threat = findThreat(label.threat);
  if (!threat) throw std::runtime_error("label names no threat of the library: " + label.threat);
  Projection p = projectThreatAt(bag, calibrationFor(bag), *threat, label.pose);
  if (projectionDigest(p) != label.digest) {
    throw std::runtime_error("bag " + std::to_string(label.seed) + ": the threat projected again has digest " +
                             projectionDigest(p) + ", the label says " + label.digest);
  }
  return p;
}

}  // namespace unveil::assist_bench

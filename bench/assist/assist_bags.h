// Labelled bags for measuring the candidate finder: packed from real scans, one projected threat each (placed by
// TIP, mostly hidden or wholly hidden behind an item of its density) or none, and the label of each as JSON.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "render/backend.h"
#include "render/core/vec_math.h"
#include "render/pack/bag_packer.h"
#include "render/tip/projection.h"
#include "render/view/render_view.h"
#include "render/volume/volume.h"

namespace unveil::assist_bench {

// The two bag sets and their seed ranges, which never meet: weights are fitted on one and measured on the other.
// Within a set, threat bag i has seed first + i and clean bag j first + kCleanSeedOffset + j.
struct BagSetInfo {
  const char* name;
  std::uint32_t firstSeed;
  std::uint32_t lastSeed;  // inclusive
};
inline constexpr BagSetInfo kFitSet{"fit", 1000, 1999};
inline constexpr BagSetInfo kMeasureSet{"measure", 5000, 5999};
inline constexpr std::uint32_t kCleanSeedOffset = 500;
inline constexpr int kMaxBagsPerKind = 500;  // threat bags, and clean bags, per set
const BagSetInfo* bagSetByName(const std::string& name);

// How the threat of a bag hides from the default view. Threat bag i: i % 4 of 0 and 1 as TIP placed it, 2 mostly
// hidden, 3 wholly hidden; its kind is the library's (i + i / 4) % 6th, so every kind comes in every hiding.
enum class Hiding { kPlaced, kMostlyHidden, kWhollyHidden };
const char* hidingName(Hiding hiding);
Hiding hidingOfBag(int threatBagIndex);
const std::string& threatOfBag(int threatBagIndex);

// Layouts tried per bag (BagGenerator): items, mugs and decoys placed anew where the threat found no place.
inline constexpr int kMaxLayouts = 6;

struct GeneratorSettings {
  // Voxels per axis; the grid is a cube of kGridEdgeMm whatever the count (256: 2.5 mm voxels, 512: 1.25 mm).
  static constexpr float kGridEdgeMm = 640.f;
  int dims = 256;
  std::filesystem::path spec;      // the packing the variants start from (examples/packs/real-items-bag.json)
  std::filesystem::path dataRoot;  // empty: the description's own
  int threads = 0;
  // The default view: where given, a hidden threat must also be hidden on screen (the share of its pixels seen
  // without the lens, docs/tip.md "Measurement", below kMostlyHiddenSeenShare, or none seen when wholly hidden),
  // and every threat bag's label says how much of it is seen.
  std::optional<RenderView> view;
  // A mostly hidden threat shows less than this share of itself, by the placement's rays and on screen.
  static constexpr float kMostlyHiddenShare = 0.2f;
};

// Items every bag holds besides the packed scans: plates and a flask of the threats' materials, so that an item
// of the threat's density is in every bag, clean ones included, and its presence says nothing.
struct Decoy {
  std::string name;      // "steel plate", "ceramic plate", "glass flask"
  std::string material;  // of the packer's names: metal, ceramic, liquid (in glass)
  Vec3f centerMm;
  Vec3f normal;          // the plate's thin axis
  Vec3f halfSizeMm;      // along u, v (in its plane) and the normal
  bool occluder = false; // put in front of the threat to hide it (painted only inside the suitcase)
};

// A thing of the bag (a packed scan, a clutter box or rod, a mug, the scattered small items), its box in mm: what
// the bench names a candidate by.
struct Content {
  std::string name;
  Vec3f boxMinMm, boxMaxMm;
};

// One bag's label: what is in it and where (everything a measurement needs to score a candidate against it).
struct BagLabel {
  std::string file;         // the bag with its threat (or the clean bag), relative to the labels file
  std::string withoutFile;  // threat bags: the same bag without the threat (for the lens shares); else empty
  std::string set;
  std::uint32_t seed = 0;
  int layout = 0;           // which layout of the seed (the first where the threat could hide as asked)
  int dims = 0;
  float spacingMm = 0.f;
  bool hasThreat = false;
  // Threat bags only.
  std::string threat;
  Hiding hiding = Hiding::kPlaced;
  ThreatPose pose;
  std::string digest;       // projectionDigest of projectThreatAt(bag, calibration, threat, pose)
  Vec3f boxMinMm, boxMaxMm; // of its solid voxels' centres
  Vec3f anchorMm;
  Vec3f sphereCenterMm;
  float sphereRadiusMm = 0.f;
  float hiddenShare = 0.f, occludedShare = 0.f;
  // Share of its voxels neither hidden behind its own density nor behind anything opaque, from the default view:
  // at most 1 - max(hiddenShare, occludedShare) (the placement's two shares; their union is not kept).
  float visibleShare = 0.f;
  // The share of its pixels seen from the default view without the lens (rendered; -1: not measured).
  float seenShare = -1.f;
  std::uint32_t projectionSeed = 0;
  std::vector<Decoy> decoys;
  std::vector<Content> contents;
};

nlohmann::json labelJson(const BagLabel& label);
BagLabel labelFromJson(const nlohmann::json& j);

struct LabelFile {
  std::filesystem::path folder;
  nlohmann::json header;
  std::vector<BagLabel> bags;
};
// Throws std::runtime_error naming what is wrong.
LabelFile readLabels(const std::filesystem::path& labelsJson);
// Throws std::runtime_error unless every bag of `labels` is of `set`: its name and its seed range.
void checkBagSet(const LabelFile& labels, const BagSetInfo& set);

// A file's whole text; std::runtime_error naming it when it cannot be read.
std::string readText(const std::filesystem::path& path);
// A view description (`unveil render --view`'s), parsed within the protocol's limits.
RenderView readViewFile(const std::filesystem::path& path);

// A generated bag: the volume with its threat (or clean), the same bag without it, the projection, the label.
struct GeneratedBag {
  Volume volume;
  std::optional<Volume> without;
  std::optional<Projection> projection;
  BagLabel label;
  std::vector<std::pair<std::string, std::string>> keyValues;  // NRRD keys (the packer's calibration among them)
};

class BagGenerator {
 public:
  explicit BagGenerator(const GeneratorSettings& settings);
  // Threat bag `index` (0-based) or clean bag `index` of a set; deterministic for (set, index, dims). Throws
  // std::runtime_error when no placement satisfies the bag's hiding (the message says what was tried).
  GeneratedBag threatBag(const BagSetInfo& set, int index) const;
  GeneratedBag cleanBag(const BagSetInfo& set, int index) const;

 private:
  GeneratedBag make(const BagSetInfo& set, std::uint32_t seed, const std::string* threat, Hiding hiding) const;
  std::optional<GeneratedBag> makeLayout(const BagSetInfo& set, std::uint32_t seed, int layout, const std::string* threat,
                                         Hiding hiding, std::string& tried) const;
  GeneratorSettings settings_;
  std::shared_ptr<RenderBackend> backend_;
  nlohmann::json baseSpec_;
  std::vector<PlacedItem> baseItems_;
  Vec3f interiorMinMm_, interiorMaxMm_;
};

// The threat's projection as the label says (projectThreatAt at its pose on `bag`); throws when the digest is not
// the label's (the bag or the library changed since the label was written).
Projection labelledProjection(const Volume& bag, const BagLabel& label);

}  // namespace unveil::assist_bench

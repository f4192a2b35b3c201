// Builds a luggage volume from a packing description: scanned items resampled into the suitcase, clutter and the
// demo bag's hidden threat, in the demo bag's uint16 density scale, with a record of what came from where.
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "render/io/volume_loader.h"
#include "render/pack/pack_spec.h"
#include "render/volume/volume.h"

namespace unveil {

// The NRRD key under which a packed bag records its value scale and named materials.
inline constexpr std::string_view kPackMaterialsKey = "unveil_pack_materials";
// The key that records the suitcase's outer box and wall: "[x, y, z] - [x, y, z] mm, wall W mm".
inline constexpr std::string_view kPackSuitcaseKey = "unveil_pack_suitcase";

// Where an item ended up: its box in the bag (mm) and what it was read from.
struct PlacedItem {
  std::string name;
  std::string file;
  std::string format;
  std::string originalType;
  Vec3i sourceDims;  // after the crop
  Vec3f sourceSpacingMm;
  Vec3f boxMinMm;
  Vec3f boxMaxMm;
};

struct PackedBag {
  Volume volume;  // uint16, value range [0, kBagValueScale] = normalised density [0, 1]
  std::vector<PlacedItem> items;
  // Provenance as NRRD key/values: the description, the seed, each item with its file, the clutter, the threat.
  std::vector<std::pair<std::string, std::string>> keyValues;
};

// Maps an item's own position (mm, relative to the centre of its box) into the bag and back.
class ItemTransform {
 public:
  explicit ItemTransform(const PackItem& item);
  Vec3f toBag(Vec3f localMm) const;
  Vec3f toItem(Vec3f bagMm) const;

 private:
  Vec3f center_;
  float scale_;
  Vec3f rows_[3];  // rotation: bag = center + scale * R * local
};

// Throws PackError naming the item or field at fault (an item outside the suitcase, an unreadable file...).
PackedBag packBag(const PackSpec& spec, const LoadOptions& loadOptions = {});

}  // namespace unveil

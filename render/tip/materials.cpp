// The material table: densities, mass attenuation at 80 keV and the reference CT numbers derived from them.
#include "render/tip/materials.h"

#include <algorithm>
#include <cctype>
#include <string>

namespace unveil {

namespace {

// Water's mass attenuation coefficient at 80 keV (NIST SRD 126), the Hounsfield scale's reference.
constexpr float kWaterMassAttenuation80keV = 0.1837f;

constexpr float hounsfield(float density, float massAttenuation) {
  return 1000.f * (density * massAttenuation / kWaterMassAttenuation80keV - 1.f);
}

constexpr MaterialInfo entry(Material m, const char* name, float density, float massAttenuation, const char* example) {
  return {m, name, density, massAttenuation, hounsfield(density, massAttenuation), example};
}

}  // namespace

const std::array<MaterialInfo, kMaterialCount>& materialTable() {
  // Sources and approximations: docs/tip.md, "Materials". Air is -1000 by the scale's definition.
  static const std::array<MaterialInfo, kMaterialCount> kTable = {{
      {Material::kAir, "air", 0.0012f, 0.1662f, -1000.f, "the bag's empty space"},
      entry(Material::kFabric, "fabric", 0.30f, 0.178f, "folded clothes (bulk, fibres with air between them)"),
      entry(Material::kPaper, "paper", 0.80f, 0.178f, "a book"),
      entry(Material::kLiquid, "liquid", 1.00f, 0.1837f, "water, aqueous liquids"),
      entry(Material::kPlastic, "plastic", 1.15f, 0.178f, "nylon, ABS, polyacetal: handles, pistol frames"),
      entry(Material::kOrganic, "organic", 1.65f, 0.178f, "a dense organic solid such as an explosive filler"),
      entry(Material::kGlass, "glass", 2.50f, 0.200f, "soda-lime bottle glass"),
      entry(Material::kCeramic, "ceramic", 2.40f, 0.190f, "porcelain, technical ceramics"),
      entry(Material::kAluminium, "aluminium", 2.699f, 0.2018f, "aluminium alloy parts"),
      entry(Material::kBattery, "battery", 2.90f, 0.45f, "an alkaline cell's interior"),
      entry(Material::kSteel, "steel", 7.874f, 0.5952f, "blades, slides, barrels, pipes"),
      entry(Material::kCopper, "copper", 8.96f, 0.7625f, "wire cores, brass cartridge cases"),
  }};
  return kTable;
}

const MaterialInfo& materialInfo(Material material) {
  return materialTable()[static_cast<std::size_t>(material)];
}

const char* materialName(Material material) { return materialInfo(material).name; }

std::optional<Material> materialByName(std::string_view name) {
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const MaterialInfo& info : materialTable()) {
    if (lower == info.name) return info.material;
  }
  if (lower == "water") return Material::kLiquid;
  if (lower == "aluminum") return Material::kAluminium;
  if (lower == "metal" || lower == "iron") return Material::kSteel;
  if (lower == "brass") return Material::kCopper;
  if (lower == "polymer") return Material::kPlastic;
  return std::nullopt;
}

}  // namespace unveil

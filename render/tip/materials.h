// The materials threats are made of, with the physical figures that place each on one common scale (reference
// Hounsfield units), so that any bag's calibration can say which value each material has in that bag.
#pragma once

#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace unveil {

// Raised for every refusal of threat image projection: no calibration for the bag, no place for the threat, a
// malformed profile or projection. The message says what is missing and how to supply it.
class TipError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The materials of threats and of the calibration anchors; materialTable() gives each one's figures.
enum class Material : int {
  kAir = 0,
  kFabric,     // folded clothing, bulk (fibres and the air between them)
  kPaper,      // books, magazines
  kLiquid,     // water and aqueous liquids
  kPlastic,    // polymers: knife handles, pistol frames, insulation
  kOrganic,    // dense organic solids: an explosive-like filler
  kGlass,      // soda-lime glass
  kCeramic,    // technical ceramics and porcelain (the demo's mugs and shuriken)
  kAluminium,
  kBattery,    // a battery's mixed interior (zinc, manganese dioxide, steel can)
  kSteel,
  kCopper,     // copper and brass: wires, cartridge cases
};

inline constexpr int kMaterialCount = 12;

struct MaterialInfo {
  Material material;
  const char* name;            // lowercase, as written in profiles and listings
  float densityGPerCm3;        // bulk density used for the reference value
  float massAttenuationCm2PerG;  // mu/rho at the reference energy (80 keV)
  // 1000 * (rho * (mu/rho) / (mu/rho)_water - 1), water's mu/rho = 0.1837 cm^2/g at 80 keV: a monochromatic
  // estimate of the CT number on the extended Hounsfield scale (docs/tip.md gives the sources).
  float referenceHu;
  const char* example;
};

// Every material, in enum order.
const std::array<MaterialInfo, kMaterialCount>& materialTable();
const MaterialInfo& materialInfo(Material material);
const char* materialName(Material material);
// Accepts the names above and a few synonyms ("water" for liquid, "aluminum", "metal" for steel, "brass" for
// copper, "polymer" for plastic).
std::optional<Material> materialByName(std::string_view name);

}  // namespace unveil

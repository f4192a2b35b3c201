// Which value each material has in a given bag: Hounsfield units for CT scans, the packer's scale for packed bags,
// a user's profile for raw volumes. Derived from the volume's provenance; without one, projection is refused.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "render/tip/materials.h"
#include "render/volume/volume.h"

namespace unveil {

struct MaterialAnchor {
  Material material;
  float value;  // in the bag's own value scale
};

// A user's profile for volumes whose file says nothing about its values (raw data, VTK image data...):
// "air=0,organic=2400,water=1500,aluminium=9000,steel=40000" (commas or semicolons; any material names of
// materialTable(); air and at least two more; values rising with the materials' reference CT numbers).
struct MaterialScale {
  static constexpr std::size_t kMaxTextBytes = 1024;
  static constexpr std::size_t kMinAnchors = 3;
  std::vector<MaterialAnchor> anchors;
};
// Throws TipError naming the entry at fault.
MaterialScale parseMaterialScale(std::string_view text);
// The source of a calibration made from a profile (MaterialCalibration::source()).
inline constexpr std::string_view kMaterialScaleSource = "material-scale profile";

class MaterialCalibration {
 public:
  // Share of the span from air to steel within which a bag value counts as "the same density" as a material.
  static constexpr float kSameDensityShare = 0.04f;

  // Materials between two anchors (by reference CT number) are interpolated linearly in reference CT number;
  // beyond the last anchor the last segment is extended. Every value is clamped to [floorValue, ceilingValue],
  // the values the bag can hold (a scanner's saturation shows there: steel at 3071 HU in a 12-bit CT).
  MaterialCalibration(std::string source, std::vector<MaterialAnchor> anchors, float floorValue, float ceilingValue);

  float value(Material material) const { return values_[static_cast<std::size_t>(material)]; }
  const std::string& source() const { return source_; }
  const std::vector<MaterialAnchor>& anchors() const { return anchors_; }
  float floorValue() const { return floor_; }
  float ceilingValue() const { return ceiling_; }

  // Voxels at or above this hold something (halfway between air and fabric).
  float occupiedThreshold() const;
  // Voxels at or above this are solid items a threat must not overlap (halfway between fabric and the lower of
  // paper and liquid): a threat may lie in folded clothes, not inside a book or a mug.
  float solidThreshold() const;
  // Voxels at or above this are opaque under the screening palette (halfway between plastic and glass).
  float opaqueThreshold() const;
  // Half-width of the "same density" band around a material's value.
  float sameDensityTolerance() const;

 private:
  std::string source_;
  std::vector<MaterialAnchor> anchors_;
  float floor_;
  float ceiling_;
  float values_[kMaterialCount];
};

// Hounsfield units, every material at its reference CT number, within [floor, ceiling].
MaterialCalibration hounsfieldCalibration(std::string source, float floorHu, float ceilingHu);
// The packer's scale: normalised density 1 = `scale`, its named materials (pack_spec.h) as anchors.
MaterialCalibration packScaleCalibration(std::string source, float scale,
                                         const std::vector<std::pair<std::string, float>>& namedDensities);

// The calibration the volume's provenance implies, or nullopt with the reason in `whyNot`:
// - a packed bag: the "unveil_pack_materials" key/value its NRRD header carries (or, for files written before
//   that key, the packer's named materials, recognised by its other keys); the demo bag likewise;
// - DICOM and DICOS CT (Modality CT, RescaleType absent or HU): Hounsfield units up to the stored range's top
//   (RescaleSlope * (2^BitsStored - 1) + RescaleIntercept);
// - anything else: none.
std::optional<MaterialCalibration> calibrationFromProvenance(const Volume& volume, std::string* whyNot = nullptr);

// The profile when one is given (it wins over the provenance), else the provenance's calibration; throws TipError
// saying why there is none and how to give a profile.
MaterialCalibration calibrationFor(const Volume& volume, const std::optional<MaterialScale>& profile = std::nullopt);

}  // namespace unveil

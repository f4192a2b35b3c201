// How a luggage scan is first shown: the screening palette placed at the scan's own material values, and a camera
// that fills the frame with what the scan holds.
#pragma once

#include <array>
#include <optional>
#include <string>

#include "render/tip/material_calibration.h"
#include "render/view/render_view.h"
#include "render/volume/skip_grid.h"
#include "render/volume/volume.h"

namespace unveil {

// Where a scan's calibration comes from: a CT's Hounsfield units, the packer's scale (packed bags and the demo), or
// the operator's --material-scale profile for a scan whose file says nothing of its values.
enum class CalibrationKind { kHounsfield, kPackScale, kProfile };
// "hounsfield", "packed", "profile"
const char* calibrationKindName(CalibrationKind kind);

struct LuggageLook {
  CalibrationKind kind = CalibrationKind::kHounsfield;
  std::string source;  // MaterialCalibration::source()
  // Every material's value in the scan's own units (materialTable() order), as the calibration gives it.
  std::array<float, kMaterialCount> materialValues{};
  // The screening palette at those values, normalised over the volume's value range.
  TransferFunction transferFunction;
  // Normalised value at and above which a voxel holds something (halfway between air and fabric).
  float occupiedValue = 0.f;
};

// The scan's calibration (its provenance's, else the profile's, as threat image projection takes them) and the
// palette placed at it; nullopt for a scan with neither (its file says nothing and no profile fits it).
std::optional<LuggageLook> luggageLook(const Volume& volume, const std::optional<MaterialScale>& profile = std::nullopt);

// The screening palette (organic orange, inorganic green, metal blue, air and the lightest fabric clear) with its
// points at the calibration's materials, each value clamped into [valueMin, valueMax] and normalised over it; the
// points rise strictly (a later one that would not is moved up by kLuggagePointGap, dropped beyond 1).
inline constexpr float kLuggagePointGap = 1e-3f;
TransferFunction luggageTransferFunction(const MaterialCalibration& calibration, float valueMin, float valueMax);

// The box of the bricks whose highest normalised value reaches `threshold` (each brick's whole extent, within the
// volume's world box [0, dims * spacing]); nullopt when no brick does.
std::optional<BoxMm> occupiedBox(const Volume& volume, const BrickRanges& ranges, float threshold);

// Space left around the box on the tighter side of the frame, as a share of the box's half size on screen.
inline constexpr float kFramingMargin = 0.06f;
// A camera on the line from the box's centre towards `towardsEye`, as near as it can be with all eight corners of
// the box (grown by kFramingMargin) inside a frame of `aspect` (width / height) and `fovYDegrees`.
CameraSettings framingCamera(const BoxMm& box, Vec3f towardsEye, Vec3f up, float fovYDegrees, float aspect);

}  // namespace unveil

// The screening palette at a scan's materials, the box of what the scan holds, and the camera that frames it.
#include "render/tip/luggage_look.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace unveil {

const char* calibrationKindName(CalibrationKind kind) {
  switch (kind) {
    case CalibrationKind::kHounsfield: return "hounsfield";
    case CalibrationKind::kPackScale: return "packed";
    case CalibrationKind::kProfile: return "profile";
  }
  return "profile";
}

TransferFunction luggageTransferFunction(const MaterialCalibration& calibration, float valueMin, float valueMax) {
  const float span = valueMax > valueMin ? valueMax - valueMin : 1.f;
  const auto at = [&](Material m) { return std::clamp(calibration.value(m), valueMin, valueMax); };
  const float air = at(Material::kAir), fabric = at(Material::kFabric), liquid = at(Material::kLiquid);
  const float organic = at(Material::kOrganic), aluminium = at(Material::kAluminium), steel = at(Material::kSteel);
  const float mineral = std::min(at(Material::kGlass), at(Material::kCeramic));
  const float clearBelow = 0.5f * (air + fabric);
  const float metal = 0.5f * (aluminium + steel);
  // The same bands as the baggage preset has on the packer's scale (render/view/transfer_function_points.cpp),
  // each tied to the materials it stands for rather than to a place in [0, 1].
  const struct {
    float value;
    Vec4f rgba;
  } anchors[] = {
      {air, {0.f, 0.f, 0.f, 0.f}},
      {clearBelow, {0.f, 0.f, 0.f, 0.f}},
      {0.5f * (clearBelow + fabric), {0.95f, 0.55f, 0.15f, 0.010f}},
      {liquid, {1.00f, 0.60f, 0.10f, 0.030f}},
      {organic, {0.90f, 0.70f, 0.20f, 0.040f}},
      {0.5f * (organic + mineral), {0.35f, 0.95f, 0.35f, 0.55f}},
      {0.5f * (aluminium + metal), {0.30f, 1.00f, 0.40f, 0.65f}},
      {metal, {0.25f, 0.60f, 1.00f, 0.80f}},
      {steel, {0.20f, 0.45f, 1.00f, 0.95f}},
  };
  TransferFunction tf;
  float previous = -std::numeric_limits<float>::infinity();
  for (const auto& a : anchors) {
    float value = std::clamp((a.value - valueMin) / span, 0.f, 1.f);
    if (value < previous + kLuggagePointGap) value = previous + kLuggagePointGap;
    if (value > 1.f) break;
    tf.points.push_back({value, a.rgba});
    previous = value;
  }
  return tf;
}

std::optional<LuggageLook> luggageLook(const Volume& volume, const std::optional<MaterialScale>& profile) {
  std::optional<MaterialCalibration> calibration = calibrationFromProvenance(volume);
  CalibrationKind kind = volume.provenance.format == "dicom" || volume.provenance.format == "dicos"
                             ? CalibrationKind::kHounsfield
                             : CalibrationKind::kPackScale;
  if (!calibration && profile) {
    try {
      calibration = calibrationFor(volume, profile);
      kind = CalibrationKind::kProfile;
    } catch (const TipError&) {
      return std::nullopt;  // the profile's values do not fit this volume's type
    }
  }
  if (!calibration) return std::nullopt;
  LuggageLook look;
  look.kind = kind;
  look.source = calibration->source();
  for (const MaterialInfo& info : materialTable()) {
    look.materialValues[static_cast<std::size_t>(info.material)] = calibration->value(info.material);
  }
  look.transferFunction = luggageTransferFunction(*calibration, volume.valueMin(), volume.valueMax());
  const float span = volume.valueMax() > volume.valueMin() ? volume.valueMax() - volume.valueMin() : 1.f;
  look.occupiedValue = (calibration->occupiedThreshold() - volume.valueMin()) / span;
  return look;
}

std::optional<BoxMm> occupiedBox(const Volume& volume, const BrickRanges& ranges, float threshold) {
  const Vec3i n = ranges.bricks;
  Vec3i lo{n.x, n.y, n.z}, hi{-1, -1, -1};
  for (int z = 0; z < n.z; ++z) {
    for (int y = 0; y < n.y; ++y) {
      const std::size_t row = (static_cast<std::size_t>(z) * n.y + y) * n.x;
      for (int x = 0; x < n.x; ++x) {
        if (!(ranges.maxValue[row + x] >= threshold)) continue;
        lo = {std::min(lo.x, x), std::min(lo.y, y), std::min(lo.z, z)};
        hi = {std::max(hi.x, x), std::max(hi.y, y), std::max(hi.z, z)};
      }
    }
  }
  if (hi.x < 0) return std::nullopt;
  const Vec3i d = volume.dims();
  const Vec3f s = volume.spacingMm();
  const float b = static_cast<float>(ranges.brickVoxels);
  const auto lowEdge = [&](int i, float spacing) { return static_cast<float>(i) * b * spacing; };
  const auto highEdge = [&](int i, int dim, float spacing) {
    return std::min(static_cast<float>(i + 1) * b, static_cast<float>(dim)) * spacing;
  };
  return BoxMm{{lowEdge(lo.x, s.x), lowEdge(lo.y, s.y), lowEdge(lo.z, s.z)},
               {highEdge(hi.x, d.x, s.x), highEdge(hi.y, d.y, s.y), highEdge(hi.z, d.z, s.z)}};
}

CameraSettings framingCamera(const BoxMm& box, Vec3f towardsEye, Vec3f up, float fovYDegrees, float aspect) {
  const Vec3f center = (box.minMm + box.maxMm) * 0.5f;
  const Vec3f back = normalize(towardsEye);
  // The renderer's axes for a camera looking along -back (render/core/camera.h).
  const Vec3f forward = -back;
  const Vec3f right = normalize(cross(forward, up));
  const Vec3f screenUp = cross(right, forward);
  const float tanY = std::tan(radiansFromDegrees(fovYDegrees) * 0.5f);
  const float tanX = tanY * std::max(aspect, 1e-3f);
  const Vec3f half = (box.maxMm - box.minMm) * 0.5f;
  const float grow = 1.f + kFramingMargin;
  // A corner at screen offsets (x, y) and height z towards the eye fits at distance D when |x| <= (D - z) tanX and
  // |y| <= (D - z) tanY; the camera stays outside the box by a hundredth of its diagonal at least.
  float distance = length(half) * 1.01f;
  for (int i = 0; i < 8; ++i) {
    const Vec3f corner{i & 1 ? half.x : -half.x, i & 2 ? half.y : -half.y, i & 4 ? half.z : -half.z};
    const float x = std::fabs(dot(corner, right)) * grow, y = std::fabs(dot(corner, screenUp)) * grow;
    const float z = dot(corner, back);
    distance = std::max({distance, z + x / tanX, z + y / tanY});
  }
  CameraSettings camera;
  camera.center = center;
  camera.eye = center + back * distance;
  camera.up = up;
  camera.fovYDegrees = fovYDegrees;
  return camera;
}

}  // namespace unveil

// Pictures of single threats: the volume, and the camera that frames its bounding sphere.
#include "render/tip/threat_picture.h"

#include <algorithm>
#include <cmath>

#include "render/demo/bag_painter.h"
#include "render/pack/pack_spec.h"
#include "render/tip/tip_composite.h"

namespace unveil {

Volume threatPictureVolume(const ThreatModel& threat, int voxelsAlongLongest) {
  if (voxelsAlongLongest < ThreatPictureLimits::kMinVoxelsAlongLongest ||
      voxelsAlongLongest > ThreatPictureLimits::kMaxVoxelsAlongLongest) {
    throw TipError("voxels along the threat's longest side must be in [" +
                   std::to_string(ThreatPictureLimits::kMinVoxelsAlongLongest) + ", " +
                   std::to_string(ThreatPictureLimits::kMaxVoxelsAlongLongest) + "]");
  }
  const Vec3f size = threat.sizeMm();
  const float longest = std::max(size.x, std::max(size.y, size.z));
  const float voxel = longest / static_cast<float>(voxelsAlongLongest);
  const float margin = ThreatPictureLimits::kMarginShare * longest;
  auto cells = [&](float mm) { return static_cast<int>(std::ceil((mm + 2.f * margin) / voxel)); };
  Volume volume(VoxelType::kUint16, {cells(size.x), cells(size.y), cells(size.z)}, {voxel, voxel, voxel});
  volume.name = threat.name;
  volume.provenance.format = "pack";
  volume.provenance.source = "threat library: " + threat.name;
  volume.provenance.originalType = "uint16";
  volume.setValueRange(0.f, kBagValueScale);
  const MaterialCalibration calibration = packScaleCalibration("packed bag (the packer's named materials)", kBagValueScale, namedMaterials());
  ThreatPose pose;
  pose.centerMm = volume.extentMm() * 0.5f;
  compositeThreatInPlace(volume, projectThreatAt(volume, calibration, threat, pose), 0);
  return volume;
}

RenderView threatPictureView(const Volume& volume, const ThreatModel& threat, int sizePx) {
  if (sizePx < ThreatPictureLimits::kMinSizePx || sizePx > ThreatPictureLimits::kMaxSizePx) {
    throw TipError("picture size must be in [" + std::to_string(ThreatPictureLimits::kMinSizePx) + ", " +
                   std::to_string(ThreatPictureLimits::kMaxSizePx) + "] pixels");
  }
  RenderView view;
  view.width = view.height = sizePx;
  const float fovDegrees = 30.f;
  const float radius = 0.5f * length(threat.sizeMm());
  const Vec3f center = volume.extentMm() * 0.5f;
  const Vec3f towards = normalize(Vec3f{0.35f, -1.f, 0.45f});
  view.camera.center = center;
  view.camera.eye = center + towards * (1.05f * radius / std::tan(radiansFromDegrees(0.5f * fovDegrees)));
  view.camera.up = {0, 0, 1};
  view.camera.fovYDegrees = fovDegrees;
  view.transferFunction = transferFunctionPreset("baggage");
  view.background = {0.05f, 0.05f, 0.07f};
  view.stepVoxels = 0.5f;
  return view;
}

}  // namespace unveil

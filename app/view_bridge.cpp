// Field-by-field mapping between protocol descriptions and renderer settings.
#include "app/view_bridge.h"

#include "render/demo/demo_bag.h"

namespace unveil {

namespace {
Vec3f toVec(const protocol::Vec3& v) {
  return {static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2])};
}
protocol::Vec3 toArray(Vec3f v) { return {v.x, v.y, v.z}; }
float f(double v) { return static_cast<float>(v); }
}  // namespace

TransferFunction toRender(const protocol::TransferFunctionDescription& tf) {
  if (!tf.preset.empty()) return transferFunctionPreset(tf.preset);
  TransferFunction out;
  for (const auto& p : tf.points) {
    out.points.push_back({f(p.value), Vec4f{f(p.rgba[0]), f(p.rgba[1]), f(p.rgba[2]), f(p.rgba[3])}});
  }
  return out;
}

ShadingParams toRender(const protocol::ShadingDescription& s) {
  ShadingParams out;
  out.enabled = s.enabled ? 1 : 0;
  out.ambient = f(s.ambient);
  out.diffuse = f(s.diffuse);
  out.specular = f(s.specular);
  out.shininess = f(s.shininess);
  return out;
}

LensSettings toRender(const protocol::LensDescription& l) {
  LensSettings out;
  out.centerPx = {f(l.centerPx[0]), f(l.centerPx[1])};
  out.radiusPx = f(l.radiusPx);
  if (l.target) out.target = toVec(*l.target);
  out.attraction = f(l.attraction);
  if (l.fovDegrees.isAuto) {
    out.fovDegrees.reset();
  } else {
    out.fovDegrees = f(l.fovDegrees.value);
  }
  out.yawDegrees = f(l.yawDegrees);
  out.pitchDegrees = f(l.pitchDegrees);
  if (l.standoff.isAuto) {
    out.standoffMm.reset();
  } else {
    out.standoffMm = f(l.standoff.value);
  }
  out.falloff = l.falloff == "quadratic" ? kFalloffQuadratic : kFalloffSmooth;
  out.innerRadius = f(l.innerRadius);
  out.progress = f(l.progress);
  for (const auto& p : l.path) out.path.push_back(toVec(p));
  if (l.focusTransferFunction) out.focusTransferFunction = toRender(*l.focusTransferFunction);
  if (l.focusShading) out.focusShading = toRender(*l.focusShading);
  return out;
}

RenderView toRender(const protocol::ViewDescription& v) {
  RenderView out;
  out.width = v.width;
  out.height = v.height;
  out.camera.eye = toVec(v.camera.eye);
  out.camera.center = toVec(v.camera.center);
  out.camera.up = toVec(v.camera.up);
  out.camera.fovYDegrees = f(v.camera.fovYDegrees);
  out.transferFunction = toRender(v.transferFunction);
  out.shading = toRender(v.shading);
  out.stepVoxels = f(v.stepVoxels);
  out.background = toVec(v.background);
  if (v.lens) out.lens = toRender(*v.lens);
  return out;
}

protocol::LensDescription toProtocol(const LensSettings& l) {
  protocol::LensDescription out;
  out.centerPx = {l.centerPx.x, l.centerPx.y};
  out.radiusPx = l.radiusPx;
  if (l.target) out.target = toArray(*l.target);
  out.attraction = l.attraction;
  out.fovDegrees = l.fovDegrees ? protocol::AutoOr{false, *l.fovDegrees} : protocol::AutoOr{true, 0.0};
  out.yawDegrees = l.yawDegrees;
  out.pitchDegrees = l.pitchDegrees;
  out.standoff = l.standoffMm ? protocol::AutoOr{false, *l.standoffMm} : protocol::AutoOr{true, 0.0};
  out.falloff = l.falloff == kFalloffQuadratic ? "quadratic" : "smooth";
  out.innerRadius = l.innerRadius;
  out.progress = l.progress;
  for (const auto& p : l.path) out.path.push_back(toArray(p));
  // Focus transfer functions travel as control points: the preset name is not kept by the renderer.
  if (l.focusTransferFunction) {
    protocol::TransferFunctionDescription tf;
    for (const auto& p : l.focusTransferFunction->points) {
      tf.points.push_back({p.value, {p.rgba.x, p.rgba.y, p.rgba.z, p.rgba.w}});
    }
    out.focusTransferFunction = tf;
  }
  if (l.focusShading) {
    const ShadingParams& s = *l.focusShading;
    out.focusShading = protocol::ShadingDescription{s.enabled != 0, s.ambient, s.diffuse, s.specular, s.shininess};
  }
  return out;
}

protocol::CameraDescription toProtocol(const CameraSettings& c) {
  return {toArray(c.eye), toArray(c.center), toArray(c.up), c.fovYDegrees};
}

protocol::ViewDescription defaultViewDescription(const Volume& volume, int width, int height) {
  protocol::ViewDescription v;
  v.width = width;
  v.height = height;
  if (volume.provenance.format == "demo") {
    v.camera = toProtocol(demoBagDefaultCamera());
    return v;
  }
  const Vec3f extent = volume.extentMm();
  const Vec3f center = extent * 0.5f;
  const float distance = 1.9f * length(extent);
  v.camera = toProtocol(CameraSettings{center + normalize(Vec3f{0.4f, -1.f, 0.5f}) * distance, center,
                                       Vec3f{0, 0, 1}, 40.f});
  v.transferFunction = {"ct-bone", {}};
  return v;
}

}  // namespace unveil

// Field-by-field mapping between protocol descriptions (doubles, names) and renderer settings (floats, tables).
#include "session/view_conversion.h"

#include <algorithm>

#include "protocol/view_json.h"
#include "render/demo/demo_bag.h"

namespace unveil::session {

namespace {
float f(double v) { return toRender(v); }
}  // namespace

Vec3f toRender(const protocol::Vec3& v) { return {f(v[0]), f(v[1]), f(v[2])}; }
protocol::Vec3 toProtocol(Vec3f v) { return {v.x, v.y, v.z}; }

TransferFunction toRender(const protocol::TransferFunctionDescription& tf) {
  if (!tf.preset.empty()) return transferFunctionPreset(tf.preset);
  TransferFunction out;
  for (const auto& p : tf.points) {
    out.points.push_back({f(p.value), Vec4f{f(p.rgba[0]), f(p.rgba[1]), f(p.rgba[2]), f(p.rgba[3])}});
  }
  return out;
}

protocol::TransferFunctionDescription toProtocol(const TransferFunction& tf) {
  protocol::TransferFunctionDescription out;
  if (!tf.preset.empty()) {
    out.preset = tf.preset;
    return out;
  }
  for (const auto& p : tf.points) out.points.push_back({p.value, {p.rgba.x, p.rgba.y, p.rgba.z, p.rgba.w}});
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

protocol::ShadingDescription toProtocol(const ShadingParams& s) {
  return protocol::ShadingDescription{s.enabled != 0, s.ambient, s.diffuse, s.specular, s.shininess};
}

CameraSettings toRender(const protocol::CameraDescription& c) {
  return CameraSettings{toRender(c.eye), toRender(c.center), toRender(c.up), f(c.fovYDegrees)};
}

protocol::CameraDescription toProtocol(const CameraSettings& c) {
  return {toProtocol(c.eye), toProtocol(c.center), toProtocol(c.up), c.fovYDegrees};
}

LensSettings toRender(const protocol::LensDescription& l) {
  LensSettings out;
  out.centerPx = {f(l.centerPx[0]), f(l.centerPx[1])};
  out.radiusPx = f(l.radiusPx);
  if (l.target) out.target = toRender(*l.target);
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
  // "auto" renders the straight axis here: choosing a path needs the gap memory only a session keeps.
  for (const auto& p : l.path.waypoints) out.path.push_back(toRender(p));
  if (l.focusTransferFunction) out.focusTransferFunction = toRender(*l.focusTransferFunction);
  if (l.focusShading) out.focusShading = toRender(*l.focusShading);
  return out;
}

protocol::LensDescription toProtocol(const LensSettings& l) {
  protocol::LensDescription out;
  out.centerPx = {l.centerPx.x, l.centerPx.y};
  out.radiusPx = l.radiusPx;
  if (l.target) out.target = toProtocol(*l.target);
  out.attraction = l.attraction;
  out.fovDegrees = l.fovDegrees ? protocol::AutoOr{false, *l.fovDegrees} : protocol::AutoOr{true, 0.0};
  out.yawDegrees = l.yawDegrees;
  out.pitchDegrees = l.pitchDegrees;
  out.standoff = l.standoffMm ? protocol::AutoOr{false, *l.standoffMm} : protocol::AutoOr{true, 0.0};
  out.falloff = l.falloff == kFalloffQuadratic ? "quadratic" : "smooth";
  out.innerRadius = l.innerRadius;
  out.progress = l.progress;
  // The renderer's lens has its waypoints or none; none is written as "auto" (a session writes the user's choice).
  out.path.isAuto = l.path.empty();
  for (const auto& p : l.path) out.path.waypoints.push_back(toProtocol(p));
  if (l.focusTransferFunction) out.focusTransferFunction = toProtocol(*l.focusTransferFunction);
  if (l.focusShading) out.focusShading = toProtocol(*l.focusShading);
  return out;
}

RenderView toRender(const protocol::ViewDescription& v) {
  RenderView out;
  out.width = v.width;
  out.height = v.height;
  out.camera = toRender(v.camera);
  out.transferFunction = toRender(v.transferFunction);
  out.shading = toRender(v.shading);
  out.stepVoxels = f(v.stepVoxels);
  out.background = toRender(v.background);
  if (v.lens) out.lens = toRender(*v.lens);
  return out;
}

protocol::ViewDescription toProtocol(const RenderView& v) {
  protocol::ViewDescription out;
  out.width = v.width;
  out.height = v.height;
  out.camera = toProtocol(v.camera);
  out.transferFunction = toProtocol(v.transferFunction);
  out.shading = toProtocol(v.shading);
  out.stepVoxels = v.stepVoxels;
  out.background = toProtocol(v.background);
  if (v.lens) out.lens = toProtocol(*v.lens);
  return out;
}

nlohmann::json viewJson(const RenderView& view) { return protocol::toJson(toProtocol(view)); }

ImageFormat toRender(protocol::ImageFormat format) {
  return format == protocol::ImageFormat::kPng ? ImageFormat::kPng : ImageFormat::kJpeg;
}

RenderView defaultView(const Volume& volume, int width, int height, const std::optional<LuggageLook>& luggage,
                       const BoxMm& framedBox) {
  RenderView v;
  v.width = width;
  v.height = height;
  if (volume.provenance.format == "demo") {
    v.camera = demoBagDefaultCamera();
    return v;
  }
  v.camera = framingCamera(framedBox, Vec3f{0.4f, -1.f, 0.5f}, Vec3f{0, 0, 1}, 40.f,
                           static_cast<float>(width) / static_cast<float>(std::max(height, 1)));
  v.transferFunction = luggage ? luggage->transferFunction : transferFunctionPreset("ct-bone");
  return v;
}

RenderView defaultView(const Volume& volume, int width, int height) {
  return defaultView(volume, width, height, luggageLook(volume), BoxMm{{0.f, 0.f, 0.f}, volume.extentMm()});
}

RenderView defaultView(const VolumeRecord& record, int width, int height) {
  return defaultView(record.loaded.volume, width, height, record.luggage, record.framedBox);
}

protocol::LensPathState toProtocol(LensPathKind kind, const std::vector<Vec3f>& waypoints) {
  protocol::LensPathState out;
  out.kind = lensPathKindName(kind);
  for (const Vec3f& p : waypoints) out.waypoints.push_back(toProtocol(p));
  return out;
}

}  // namespace unveil::session

// Strict reading of the view description's JSON form, with field paths in every error, and writing it back.
#include "protocol/view_json.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <numeric>
#include <optional>
#include <sstream>
#include <vector>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_fields.h"

namespace unveil::protocol {
namespace {

using nlohmann::json;

// Below this sine of the angle between up and the viewing direction the camera's right vector is numerically
// meaningless, even in the float arithmetic of the GPU backend.
constexpr double kMinUpSine = 1e-6;

// The shared strict readers; only the wording for the whole document is this parser's own.
using fields::child;
using fields::element;
using fields::expectObject;
using fields::find;
using fields::Range;
using fields::readBool;
using fields::readInteger;
using fields::readNumber;
using fields::readNumbers;
using fields::require;

template <typename Names>
std::string joinNames(const Names& names) {
  std::string result;
  for (const auto& name : names) {
    if (!result.empty()) {
      result += ", ";
    }
    result += name;
  }
  return result;
}

[[noreturn]] void fail(std::string_view code, const std::string& field, const std::string& problem) {
  throw ProtocolError(code, (field.empty() ? std::string("the view description") : field) + " " + problem, field);
}

template <std::size_t N>
std::string readChoice(const json& j, const std::string& path, const std::array<std::string_view, N>& choices,
                       const char* what) {
  if (!j.is_string()) {
    fail(error_code::kWrongType, path, std::string("must be a string, got ") + j.type_name());
  }
  const auto& text = j.get_ref<const std::string&>();
  if (std::find(choices.begin(), choices.end(), text) == choices.end()) {
    fail(error_code::kInvalidField, path,
         std::string("has unknown ") + what + " " + quoteForMessage(text) + "; valid: " + joinNames(choices));
  }
  return text;
}

AutoOr readAutoOr(const json& j, const std::string& path, const Range& range) {
  if (j.is_string()) {
    if (j.get_ref<const std::string&>() != "auto") {
      fail(error_code::kInvalidField, path,
           "must be a number in " + range.describe() + " or \"auto\", got " +
               quoteForMessage(j.get_ref<const std::string&>()));
    }
    return AutoOr{true, 0.0};
  }
  if (!j.is_number()) {
    fail(error_code::kWrongType, path,
         "must be a number in " + range.describe() + " or \"auto\", got " + std::string(j.type_name()));
  }
  return AutoOr{false, readNumber(j, path, range)};
}

json toJson(const AutoOr& value) { return value.isAuto ? json("auto") : json(value.value); }

Range worldRange(const ProtocolLimits& limits) {
  return Range{-limits.maxWorldCoordinate, limits.maxWorldCoordinate};
}

// Dividing by the largest component keeps the products below finite for any finite input.
Vec3 scaledToUnitMax(const Vec3& v) {
  const double m = std::max({std::abs(v[0]), std::abs(v[1]), std::abs(v[2])});
  return Vec3{v[0] / m, v[1] / m, v[2] / m};
}

bool isZero(const Vec3& v) { return v[0] == 0.0 && v[1] == 0.0 && v[2] == 0.0; }

bool nearlyParallel(const Vec3& a, const Vec3& b) {
  const Vec3 u = scaledToUnitMax(a);
  const Vec3 d = scaledToUnitMax(b);
  const Vec3 c{u[1] * d[2] - u[2] * d[1], u[2] * d[0] - u[0] * d[2], u[0] * d[1] - u[1] * d[0]};
  const auto norm2 = [](const Vec3& v) { return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]; };
  return norm2(c) <= kMinUpSine * kMinUpSine * norm2(u) * norm2(d);
}

ControlPoint parseControlPoint(const json& j, const std::string& path) {
  expectObject(j, path, {"value", "rgba"});
  ControlPoint point;
  point.value = readNumber(require(j, path, "value"), child(path, "value"), Range{0, 1});
  point.rgba = readNumbers<4>(require(j, path, "rgba"), child(path, "rgba"), Range{0, 1});
  return point;
}

}  // namespace

CameraDescription parseCameraDescription(const json& j, const ProtocolLimits& limits, const std::string& path) {
  expectObject(j, path, {"eye", "center", "up", "fovYDegrees"});
  CameraDescription camera;
  camera.eye = readNumbers<3>(require(j, path, "eye"), child(path, "eye"), worldRange(limits));
  camera.center = readNumbers<3>(require(j, path, "center"), child(path, "center"), worldRange(limits));
  if (const json* up = find(j, "up")) {
    camera.up = readNumbers<3>(*up, child(path, "up"), worldRange(limits));
  }
  if (const json* fov = find(j, "fovYDegrees")) {
    camera.fovYDegrees = readNumber(*fov, child(path, "fovYDegrees"), Range{0, 170, true, true});
  }
  const Vec3 direction{camera.center[0] - camera.eye[0], camera.center[1] - camera.eye[1],
                       camera.center[2] - camera.eye[2]};
  if (isZero(direction)) {
    fail(error_code::kInvalidField, child(path, "center"), "must differ from " + child(path, "eye"));
  }
  if (isZero(camera.up)) {
    fail(error_code::kInvalidField, child(path, "up"), "must not be the zero vector");
  }
  if (nearlyParallel(camera.up, direction)) {
    fail(error_code::kInvalidField, child(path, "up"),
         "must not be parallel to the viewing direction (center - eye)");
  }
  return camera;
}

TransferFunctionDescription parseTransferFunctionDescription(const json& j, const ProtocolLimits& limits,
                                                             const std::string& path) {
  expectObject(j, path, {"preset", "points"});
  const json* preset = find(j, "preset");
  const json* points = find(j, "points");
  if ((preset == nullptr) == (points == nullptr)) {
    fail(error_code::kInvalidField, path,
         preset != nullptr ? "must have either \"preset\" or \"points\", not both"
                           : "must have one of \"preset\" and \"points\"");
  }
  TransferFunctionDescription tf;
  if (preset != nullptr) {
    tf.preset = readChoice(*preset, child(path, "preset"), kTransferFunctionPresets, "preset");
    return tf;
  }

  const std::string pointsPath = child(path, "points");
  if (!points->is_array()) {
    fail(error_code::kWrongType, pointsPath, std::string("must be an array, got ") + points->type_name());
  }
  if (points->empty() || points->size() > limits.maxTransferFunctionPoints) {
    fail(error_code::kOutOfRange, pointsPath,
         "must have 1 to " + std::to_string(limits.maxTransferFunctionPoints) + " control points, got " +
             std::to_string(points->size()));
  }
  tf.points.reserve(points->size());
  for (std::size_t i = 0; i < points->size(); ++i) {
    tf.points.push_back(parseControlPoint((*points)[i], element(pointsPath, i)));
  }

  // Sort through an index so that a repeated value is reported at the position the client wrote it.
  std::vector<std::size_t> order(tf.points.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&tf](std::size_t a, std::size_t b) { return tf.points[a].value < tf.points[b].value; });
  for (std::size_t k = 1; k < order.size(); ++k) {
    if (tf.points[order[k]].value == tf.points[order[k - 1]].value) {
      const std::size_t first = std::min(order[k], order[k - 1]);
      const std::size_t second = std::max(order[k], order[k - 1]);
      fail(error_code::kInvalidField, child(element(pointsPath, second), "value"),
           "repeats the value of " + element(pointsPath, first) + "; control point values must be distinct");
    }
  }
  std::vector<ControlPoint> sorted;
  sorted.reserve(order.size());
  for (const std::size_t index : order) {
    sorted.push_back(tf.points[index]);
  }
  tf.points = std::move(sorted);
  return tf;
}

ShadingDescription parseShadingDescription(const json& j, const ProtocolLimits& /*limits*/,
                                           const std::string& path) {
  expectObject(j, path, {"enabled", "ambient", "diffuse", "specular", "shininess"});
  ShadingDescription shading;
  const Range coefficient{0, 10};
  if (const json* v = find(j, "enabled")) {
    shading.enabled = readBool(*v, child(path, "enabled"));
  }
  if (const json* v = find(j, "ambient")) {
    shading.ambient = readNumber(*v, child(path, "ambient"), coefficient);
  }
  if (const json* v = find(j, "diffuse")) {
    shading.diffuse = readNumber(*v, child(path, "diffuse"), coefficient);
  }
  if (const json* v = find(j, "specular")) {
    shading.specular = readNumber(*v, child(path, "specular"), coefficient);
  }
  if (const json* v = find(j, "shininess")) {
    shading.shininess = readNumber(*v, child(path, "shininess"), Range{1, 1000});
  }
  return shading;
}

LensPathChoice parseLensPathChoice(const json& j, const ProtocolLimits& limits, const std::string& path) {
  LensPathChoice choice;
  if (j.is_string()) {
    if (j.get_ref<const std::string&>() != "auto") {
      fail(error_code::kInvalidField, path,
           "must be \"auto\" or an array of waypoints, got " + quoteForMessage(j.get_ref<const std::string&>()));
    }
    return choice;
  }
  if (!j.is_array()) {
    fail(error_code::kWrongType, path, std::string("must be \"auto\" or an array, got ") + j.type_name());
  }
  if (j.size() > kMaxLensWaypoints) {
    fail(error_code::kOutOfRange, path,
         "must have at most " + std::to_string(kMaxLensWaypoints) + " waypoints, got " + std::to_string(j.size()));
  }
  choice.isAuto = false;
  for (std::size_t i = 0; i < j.size(); ++i) {
    choice.waypoints.push_back(readNumbers<3>(j[i], element(path, i), worldRange(limits)));
  }
  return choice;
}

json toJson(const LensPathChoice& path) { return path.isAuto ? json("auto") : json(path.waypoints); }

LensDescription parseLensDescription(const json& j, const ProtocolLimits& limits, const std::string& path) {
  expectObject(j, path,
               {"centerPx", "radiusPx", "target", "attraction", "fovDegrees", "yawDegrees", "pitchDegrees",
                "standoff", "falloff", "innerRadius", "progress", "path", "focusTransferFunction",
                "focusShading"});
  LensDescription lens;
  lens.centerPx = readNumbers<2>(require(j, path, "centerPx"), child(path, "centerPx"),
                                 Range{-limits.maxScreenCoordinate, limits.maxScreenCoordinate});
  if (const json* v = find(j, "radiusPx")) {
    lens.radiusPx = readNumber(*v, child(path, "radiusPx"), Range{8, 4096});
  }
  if (const json* v = find(j, "target")) {
    lens.target = readNumbers<3>(*v, child(path, "target"), worldRange(limits));
  }
  if (const json* v = find(j, "attraction")) {
    lens.attraction = readNumber(*v, child(path, "attraction"), Range{0, 1});
  }
  if (const json* v = find(j, "fovDegrees")) {
    lens.fovDegrees = readAutoOr(*v, child(path, "fovDegrees"), Range{1, 180});
  }
  if (const json* v = find(j, "yawDegrees")) {
    lens.yawDegrees = readNumber(*v, child(path, "yawDegrees"), Range{-180, 180});
  }
  if (const json* v = find(j, "pitchDegrees")) {
    lens.pitchDegrees = readNumber(*v, child(path, "pitchDegrees"), Range{-89, 89});
  }
  if (const json* v = find(j, "standoff")) {
    lens.standoff = readAutoOr(*v, child(path, "standoff"), Range{0, limits.maxWorldCoordinate, true, false});
  }
  if (const json* v = find(j, "falloff")) {
    lens.falloff = readChoice(*v, child(path, "falloff"), kLensFalloffs, "falloff");
  }
  if (const json* v = find(j, "innerRadius")) {
    lens.innerRadius = readNumber(*v, child(path, "innerRadius"), Range{0, 1, false, true});
  }
  if (const json* v = find(j, "progress")) {
    lens.progress = readNumber(*v, child(path, "progress"), Range{0, 1});
  }
  if (const json* v = find(j, "path")) lens.path = parseLensPathChoice(*v, limits, child(path, "path"));
  if (const json* v = find(j, "focusTransferFunction")) {
    lens.focusTransferFunction = parseTransferFunctionDescription(*v, limits, child(path, "focusTransferFunction"));
  }
  if (const json* v = find(j, "focusShading")) {
    lens.focusShading = parseShadingDescription(*v, limits, child(path, "focusShading"));
  }
  return lens;
}

ViewDescription parseViewDescription(const json& j, const ProtocolLimits& limits) {
  const std::string root;
  if (!j.is_object()) {
    fail(error_code::kWrongType, root, std::string("must be an object, got ") + j.type_name());
  }
  expectObject(j, root,
               {"width", "height", "camera", "transferFunction", "shading", "stepVoxels", "background", "lens"});
  ViewDescription view;
  if (const json* v = find(j, "width")) {
    view.width = readInteger(*v, "width", limits.minImageWidth, limits.maxImageWidth);
  }
  if (const json* v = find(j, "height")) {
    view.height = readInteger(*v, "height", limits.minImageHeight, limits.maxImageHeight);
  }
  view.camera = parseCameraDescription(require(j, root, "camera"), limits, "camera");
  if (const json* v = find(j, "transferFunction")) {
    view.transferFunction = parseTransferFunctionDescription(*v, limits, "transferFunction");
  }
  if (const json* v = find(j, "shading")) {
    view.shading = parseShadingDescription(*v, limits, "shading");
  }
  if (const json* v = find(j, "stepVoxels")) {
    view.stepVoxels = readNumber(*v, "stepVoxels", Range{0.05, 4});
  }
  if (const json* v = find(j, "background")) {
    view.background = readNumbers<3>(*v, "background", Range{0, 1});
  }
  if (const json* v = find(j, "lens")) {
    view.lens = parseLensDescription(*v, limits, "lens");
  }
  return view;
}

json toJson(const CameraDescription& camera) {
  return json{{"eye", camera.eye}, {"center", camera.center}, {"up", camera.up}, {"fovYDegrees", camera.fovYDegrees}};
}

json toJson(const TransferFunctionDescription& transferFunction) {
  if (!transferFunction.preset.empty()) {
    return json{{"preset", transferFunction.preset}};
  }
  json points = json::array();
  for (const ControlPoint& point : transferFunction.points) {
    points.push_back(json{{"value", point.value}, {"rgba", point.rgba}});
  }
  return json{{"points", std::move(points)}};
}

json toJson(const ShadingDescription& shading) {
  return json{{"enabled", shading.enabled},
              {"ambient", shading.ambient},
              {"diffuse", shading.diffuse},
              {"specular", shading.specular},
              {"shininess", shading.shininess}};
}

json toJson(const LensDescription& lens) {
  json out{{"centerPx", lens.centerPx},
           {"radiusPx", lens.radiusPx},
           {"attraction", lens.attraction},
           {"fovDegrees", toJson(lens.fovDegrees)},
           {"yawDegrees", lens.yawDegrees},
           {"pitchDegrees", lens.pitchDegrees},
           {"standoff", toJson(lens.standoff)},
           {"falloff", lens.falloff},
           {"innerRadius", lens.innerRadius},
           {"progress", lens.progress}};
  if (lens.target) {
    out["target"] = *lens.target;
  }
  out["path"] = toJson(lens.path);
  if (lens.focusTransferFunction) {
    out["focusTransferFunction"] = toJson(*lens.focusTransferFunction);
  }
  if (lens.focusShading) {
    out["focusShading"] = toJson(*lens.focusShading);
  }
  return out;
}

json toJson(const ViewDescription& view) {
  json out{{"width", view.width},
           {"height", view.height},
           {"camera", toJson(view.camera)},
           {"transferFunction", toJson(view.transferFunction)},
           {"shading", toJson(view.shading)},
           {"stepVoxels", view.stepVoxels},
           {"background", view.background}};
  if (view.lens) {
    out["lens"] = toJson(*view.lens);
  }
  return out;
}

}  // namespace unveil::protocol

// REST bodies: the view description's parser for the shared part, strict readers for the rest.
#include "protocol/rest_messages.h"

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_fields.h"
#include "protocol/session_messages.h"
#include "protocol/view_json.h"

namespace unveil::protocol {

using nlohmann::json;
using namespace fields;

namespace {

const std::string kRoot;

bool isIdChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
         c == '-';
}

std::string readVolumeId(const json& j, const std::string& path) {
  const std::string id = readString(j, path, kMaxVolumeIdLength);
  if (!isValidVolumeId(id)) {
    fail(error_code::kInvalidField, path, "must be 1 to 64 of A-Z a-z 0-9 . _ - (not starting with '.'), got " +
                                              quoteForMessage(id));
  }
  return id;
}

// The view description rejects unknown keys itself, so it sees the body without the request's own keys.
ViewDescription readView(const json& j, const ProtocolLimits& limits, std::initializer_list<std::string_view> own) {
  if (!j.is_object()) fail(error_code::kWrongType, kRoot, std::string("must be an object, got ") + j.type_name());
  return parseViewDescription(without(j, own), limits);
}

}  // namespace

bool isValidVolumeId(std::string_view id) {
  if (id.empty() || id.size() > kMaxVolumeIdLength || id.front() == '.') return false;
  for (const char c : id) {
    if (!isIdChar(c)) return false;
  }
  return true;
}

std::string volumeIdFromName(std::string_view name) {
  std::string id;
  for (const char c : name.substr(0, kMaxVolumeIdLength)) id.push_back(isIdChar(c) ? c : '-');
  while (!id.empty() && id.front() == '.') id.erase(id.begin());
  return id.empty() ? std::string("volume") : id;
}

std::string_view imageFormatName(ImageFormat format) { return format == ImageFormat::kPng ? "png" : "jpeg"; }

std::string_view imageFormatContentType(ImageFormat format) {
  return format == ImageFormat::kPng ? "image/png" : "image/jpeg";
}

RenderRequest parseRenderRequest(const json& j, const ProtocolLimits& limits) {
  RenderRequest r;
  r.view = readView(j, limits, {"volume", "format", "quality"});
  r.volume = readVolumeId(require(j, kRoot, "volume"), "volume");
  if (const json* v = find(j, "format")) {
    const std::string format = readString(*v, "format", 16);
    if (format == "jpeg") {
      r.format = ImageFormat::kJpeg;
    } else if (format == "png") {
      r.format = ImageFormat::kPng;
    } else {
      fail(error_code::kInvalidField, "format", "has unknown format " + quoteForMessage(format) + "; valid: jpeg, png");
    }
  }
  if (const json* v = find(j, "quality")) {
    if (r.format != ImageFormat::kJpeg) fail(error_code::kInvalidField, "quality", "applies to \"jpeg\" only");
    r.jpegQuality = readInteger(*v, "quality", 1, 100);
  }
  return r;
}

PickRequest parsePickRequest(const json& j, const ProtocolLimits& limits) {
  PickRequest r;
  r.view = readView(j, limits, {"volume", "px"});
  r.volume = readVolumeId(require(j, kRoot, "volume"), "volume");
  r.px = readNumbers<2>(require(j, kRoot, "px"), "px",
                        Range{-limits.maxScreenCoordinate, limits.maxScreenCoordinate});
  return r;
}

VolumeLoadRequest parseVolumeLoadRequest(const json& j, const ProtocolLimits& /*limits*/) {
  expectObject(j, kRoot, {"path", "id"});
  VolumeLoadRequest r;
  r.path = readString(require(j, kRoot, "path"), "path", kMaxVolumePathBytes);
  if (r.path.find('\0') != std::string::npos) fail(error_code::kInvalidField, "path", "must not contain NUL");
  if (const json* v = find(j, "id")) r.id = readVolumeId(*v, "id");
  return r;
}

json toJson(const RenderRequest& r) {
  json out = toJson(r.view);
  out["volume"] = r.volume;
  out["format"] = imageFormatName(r.format);
  if (r.format == ImageFormat::kJpeg) out["quality"] = r.jpegQuality;
  return out;
}

json toJson(const PickRequest& r) {
  json out = toJson(r.view);
  out["volume"] = r.volume;
  out["px"] = r.px;
  return out;
}

}  // namespace unveil::protocol

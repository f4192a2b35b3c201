// Parsing and writing of session messages, and the binary frame header's byte layout.
#include "protocol/session_messages.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include "protocol/json_guard.h"
#include "protocol/session_fields.h"
#include "protocol/view_json.h"

namespace unveil::protocol {

using nlohmann::json;
using namespace fields;

namespace {

const std::string kRoot;

Range screenRange(const ProtocolLimits& limits) {
  return Range{-limits.maxScreenCoordinate, limits.maxScreenCoordinate};
}
Range worldRange(const ProtocolLimits& limits) { return Range{-limits.maxWorldCoordinate, limits.maxWorldCoordinate}; }

// Commands that take "either an absolute value or a step" name both alternatives in one error.
void requireExactlyOne(const json& j, std::string_view a, std::string_view b) {
  const bool hasA = find(j, a) != nullptr;
  const bool hasB = find(j, b) != nullptr;
  if (hasA && hasB) {
    fail(error_code::kInvalidField, std::string(b),
         "cannot be combined with \"" + std::string(a) + "\"; give one of them");
  }
  if (!hasA && !hasB) {
    fail(error_code::kMissingField, std::string(a), "is required (or \"" + std::string(b) + "\")");
  }
}

OpenCommand parseOpen(const json& j, const ProtocolLimits& limits) {
  expectObject(j, kRoot, {"type", "id", "volume", "width", "height"});
  OpenCommand c;
  c.volume = readString(require(j, kRoot, "volume"), "volume", kMaxVolumeIdBytes);
  c.width = readInteger(require(j, kRoot, "width"), "width", limits.minImageWidth, limits.maxImageWidth);
  c.height = readInteger(require(j, kRoot, "height"), "height", limits.minImageHeight, limits.maxImageHeight);
  return c;
}

CameraCommand parseCamera(const json& j, const ProtocolLimits& limits) {
  expectObject(j, kRoot, {"type", "id", "orbit", "pan", "zoom", "eye", "center", "up", "fovYDegrees"});
  std::vector<std::string> given;
  for (const char* form : {"orbit", "pan", "zoom", "eye"}) {
    if (find(j, form) != nullptr) given.emplace_back(form);
  }
  if (given.empty()) {
    for (const char* part : {"center", "up", "fovYDegrees"}) {
      if (find(j, part) != nullptr) fail(error_code::kMissingField, "eye", std::string("is required with \"") + part + "\"");
    }
    fail(error_code::kMissingField, "orbit", "is required (or one of \"pan\", \"zoom\", \"eye\")");
  }
  if (given.size() > 1) {
    fail(error_code::kInvalidField, given[1], "cannot be combined with \"" + given[0] + "\"; one camera change per command");
  }
  if (given[0] != "eye") {
    for (const char* part : {"center", "up", "fovYDegrees"}) {
      if (find(j, part) != nullptr) {
        fail(error_code::kInvalidField, part, "cannot be combined with \"" + given[0] + "\"; one camera change per command");
      }
    }
  }
  CameraCommand c;
  if (given[0] == "orbit") {
    c.kind = CameraCommand::Kind::kOrbit;
    c.orbitDegrees = readNumbers<2>(j["orbit"], "orbit", Range{-kMaxOrbitStepDegrees, kMaxOrbitStepDegrees});
  } else if (given[0] == "pan") {
    c.kind = CameraCommand::Kind::kPan;
    c.panPx = readNumbers<2>(j["pan"], "pan", screenRange(limits));
  } else if (given[0] == "zoom") {
    c.kind = CameraCommand::Kind::kZoom;
    c.zoomFactor = readNumber(j["zoom"], "zoom", Range{kMinZoomFactor, kMaxZoomFactor});
  } else {
    c.kind = CameraCommand::Kind::kSet;
    c.camera = parseCameraDescription(without(j, {"type", "id"}), limits, kRoot);
  }
  return c;
}

LensRadiusCommand parseLensRadius(const json& j) {
  expectObject(j, kRoot, {"type", "id", "radiusPx", "deltaPx"});
  requireExactlyOne(j, "radiusPx", "deltaPx");
  LensRadiusCommand c;
  if (const json* v = find(j, "radiusPx")) c.radiusPx = readNumber(*v, "radiusPx", Range{8, 4096});
  if (const json* v = find(j, "deltaPx")) c.deltaPx = readNumber(*v, "deltaPx", Range{-4096, 4096});
  return c;
}

LensAttractionCommand parseLensAttraction(const json& j) {
  expectObject(j, kRoot, {"type", "id", "value", "delta"});
  requireExactlyOne(j, "value", "delta");
  LensAttractionCommand c;
  if (const json* v = find(j, "value")) c.value = readNumber(*v, "value", Range{0, 1});
  if (const json* v = find(j, "delta")) c.delta = readNumber(*v, "delta", Range{-1, 1});
  return c;
}

LensFovCommand parseLensFov(const json& j) {
  expectObject(j, kRoot, {"type", "id", "degrees", "delta"});
  requireExactlyOne(j, "degrees", "delta");
  LensFovCommand c;
  if (const json* v = find(j, "degrees")) {
    if (v->is_string()) {
      if (v->get_ref<const std::string&>() != "auto") {
        fail(error_code::kInvalidField, "degrees",
             "must be a number in [1, 180] or \"auto\", got " + quoteForMessage(v->get_ref<const std::string&>()));
      }
      c.degrees = AutoOr{true, 0.0};
    } else {
      c.degrees = AutoOr{false, readNumber(*v, "degrees", Range{1, 180})};
    }
  }
  if (const json* v = find(j, "delta")) c.delta = readNumber(*v, "delta", Range{-180, 180});
  return c;
}

LensRotateCommand parseLensRotate(const json& j) {
  expectObject(j, kRoot, {"type", "id", "dYawDegrees", "dPitchDegrees"});
  if (!find(j, "dYawDegrees") && !find(j, "dPitchDegrees")) {
    fail(error_code::kMissingField, "dYawDegrees", "is required (or \"dPitchDegrees\")");
  }
  LensRotateCommand c;
  if (const json* v = find(j, "dYawDegrees")) c.dYawDegrees = readNumber(*v, "dYawDegrees", Range{-360, 360});
  if (const json* v = find(j, "dPitchDegrees")) c.dPitchDegrees = readNumber(*v, "dPitchDegrees", Range{-180, 180});
  return c;
}

LensFocusCommand parseLensFocus(const json& j, const ProtocolLimits& limits) {
  expectObject(j, kRoot, {"type", "id", "dxPx", "dyPx", "dDepthMm"});
  if (!find(j, "dxPx") && !find(j, "dyPx") && !find(j, "dDepthMm")) {
    fail(error_code::kMissingField, "dxPx", "is required (or \"dyPx\" or \"dDepthMm\")");
  }
  LensFocusCommand c;
  if (const json* v = find(j, "dxPx")) c.dxPx = readNumber(*v, "dxPx", screenRange(limits));
  if (const json* v = find(j, "dyPx")) c.dyPx = readNumber(*v, "dyPx", screenRange(limits));
  if (const json* v = find(j, "dDepthMm")) c.dDepthMm = readNumber(*v, "dDepthMm", worldRange(limits));
  return c;
}

LensPathCommand parseLensPath(const json& j, const ProtocolLimits& limits) {
  expectObject(j, kRoot, {"type", "id", "waypoints"});
  LensPathCommand c;
  c.path = parseLensPathChoice(require(j, kRoot, "waypoints"), limits, "waypoints");
  return c;
}

LensCandidateCommand parseLensCandidate(const json& j) {
  expectObject(j, kRoot, {"type", "id", "index"});
  const json& index = require(j, kRoot, "index");
  LensCandidateCommand c;
  if (index.is_string()) {
    const std::string& word = index.get_ref<const std::string&>();
    if (word == "next") {
      c.step = LensCandidateCommand::Step::kNext;
    } else if (word == "previous") {
      c.step = LensCandidateCommand::Step::kPrevious;
    } else {
      fail(error_code::kInvalidField, "index",
           "must be a candidate's index in [1, " + std::to_string(kMaxCandidateIndex) +
               "], \"next\" or \"previous\", got " + quoteForMessage(word));
    }
    return c;
  }
  c.index = readInteger(index, "index", 1, kMaxCandidateIndex);
  return c;
}

QualityCommand parseQuality(const json& j) {
  expectObject(j, kRoot, {"type", "id", "preset", "interactive", "still"});
  if (!find(j, "preset") && !find(j, "interactive") && !find(j, "still")) {
    fail(error_code::kMissingField, "interactive", "is required (or \"still\", or \"preset\")");
  }
  QualityCommand c;
  if (const json* v = find(j, "preset")) {
    std::string names;
    for (const QualityPreset& preset : kQualityPresets) names += (names.empty() ? "\"" : ", \"") + std::string(preset.name) + "\"";
    if (!v->is_string()) fail(error_code::kWrongType, "preset", "must be a string: one of " + names);
    if (!qualityPreset(v->get_ref<const std::string&>())) {
      fail(error_code::kInvalidField, "preset", "must be one of " + names);
    }
    c.preset = v->get<std::string>();
  }
  if (const json* v = find(j, "interactive")) {
    expectObject(*v, "interactive", {"jpegQuality", "scale"});
    if (const json* q = find(*v, "jpegQuality")) c.interactiveJpegQuality = readInteger(*q, "interactive.jpegQuality", 1, 100);
    if (const json* s = find(*v, "scale")) {
      c.interactiveScale = readNumber(*s, "interactive.scale", Range{QualitySettings::kMinScale, 1});
    }
  }
  if (const json* v = find(j, "still")) {
    expectObject(*v, "still", {"jpegQuality"});
    if (const json* q = find(*v, "jpegQuality")) c.stillJpegQuality = readInteger(*q, "still.jpegQuality", 1, 100);
  }
  return c;
}

struct CommandWriter {
  json operator()(const OpenCommand& c) const {
    return {{"volume", c.volume}, {"width", c.width}, {"height", c.height}};
  }
  json operator()(const CameraCommand& c) const {
    switch (c.kind) {
      case CameraCommand::Kind::kOrbit: return {{"orbit", c.orbitDegrees}};
      case CameraCommand::Kind::kPan: return {{"pan", c.panPx}};
      case CameraCommand::Kind::kZoom: return {{"zoom", c.zoomFactor}};
      case CameraCommand::Kind::kSet: return protocol::toJson(c.camera);
    }
    return json::object();
  }
  json operator()(const TransferFunctionCommand& c) const { return protocol::toJson(c.transferFunction); }
  json operator()(const ShadingCommand& c) const { return protocol::toJson(c.shading); }
  json operator()(const LensSelectCommand& c) const { return {{"px", c.px}}; }
  json operator()(const LensRadiusCommand& c) const {
    return c.radiusPx ? json{{"radiusPx", *c.radiusPx}} : json{{"deltaPx", c.deltaPx.value_or(0.0)}};
  }
  json operator()(const LensAttractionCommand& c) const {
    return c.value ? json{{"value", *c.value}} : json{{"delta", c.delta.value_or(0.0)}};
  }
  json operator()(const LensFovCommand& c) const {
    if (c.degrees) return {{"degrees", c.degrees->isAuto ? json("auto") : json(c.degrees->value)}};
    return {{"delta", c.delta.value_or(0.0)}};
  }
  json operator()(const LensRotateCommand& c) const {
    return {{"dYawDegrees", c.dYawDegrees}, {"dPitchDegrees", c.dPitchDegrees}};
  }
  json operator()(const LensFocusCommand& c) const {
    return {{"dxPx", c.dxPx}, {"dyPx", c.dyPx}, {"dDepthMm", c.dDepthMm}};
  }
  json operator()(const LensPathCommand& c) const { return {{"waypoints", protocol::toJson(c.path)}}; }
  json operator()(const LensFocusTransferFunctionCommand& c) const {
    return c.transferFunction ? json{{"transferFunction", protocol::toJson(*c.transferFunction)}} : json::object();
  }
  json operator()(const LensCloseCommand&) const { return json::object(); }
  json operator()(const ResizeCommand& c) const { return {{"width", c.width}, {"height", c.height}}; }
  json operator()(const LensCandidatesCommand&) const { return json::object(); }
  json operator()(const LensCandidateCommand& c) const {
    switch (c.step) {
      case LensCandidateCommand::Step::kNext: return {{"index", "next"}};
      case LensCandidateCommand::Step::kPrevious: return {{"index", "previous"}};
      case LensCandidateCommand::Step::kIndex: break;
    }
    return {{"index", c.index}};
  }
  json operator()(const QualityCommand& c) const {
    json out = json::object();
    if (c.preset) out["preset"] = *c.preset;
    if (c.interactiveJpegQuality || c.interactiveScale) {
      json interactive = json::object();
      if (c.interactiveJpegQuality) interactive["jpegQuality"] = *c.interactiveJpegQuality;
      if (c.interactiveScale) interactive["scale"] = *c.interactiveScale;
      out["interactive"] = interactive;
    }
    if (c.stillJpegQuality) out["still"] = {{"jpegQuality", *c.stillJpegQuality}};
    return out;
  }
};

void putU16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void putU32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void putU64(std::uint8_t* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void putF32(std::uint8_t* p, float v) {
  std::uint32_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  putU32(p, bits);
}
std::uint16_t getU16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
std::uint32_t getU32(const std::uint8_t* p) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(p[i]) << (8 * i);
  return v;
}
std::uint64_t getU64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(p[i]) << (8 * i);
  return v;
}
float getF32(const std::uint8_t* p) {
  const std::uint32_t bits = getU32(p);
  float v = 0.f;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}

void requireKeys(const json& j, std::initializer_list<std::pair<const char*, json::value_t>> keys) {
  for (const auto& [key, type] : keys) {
    const json& v = require(j, kRoot, key);
    const bool numberOk = (type == json::value_t::number_float && v.is_number()) ||
                          (type == json::value_t::number_unsigned && v.is_number_unsigned());
    if (!numberOk && v.type() != type) {
      fail(error_code::kWrongType, key, std::string("has the wrong type ") + v.type_name());
    }
  }
}

}  // namespace

const std::vector<std::string_view>& commandTypeNames() {
  static const std::vector<std::string_view> names{
      "open",         "camera",     "transferFunction", "shading",     "lens.select",
      "lens.radius",  "lens.attraction", "lens.fov",    "lens.rotate", "lens.focus",
      "lens.path",    "lens.focusTransferFunction",     "lens.close",  "resize",
      "quality",      "lens.candidates", "lens.candidate"};
  return names;
}

std::string_view commandTypeName(const CommandBody& body) { return commandTypeNames()[body.index()]; }

std::optional<QualitySettings> qualityPreset(std::string_view name) {
  for (const QualityPreset& preset : kQualityPresets) {
    if (preset.name == name) return preset.settings;
  }
  return std::nullopt;
}

std::string_view qualityPresetName(const QualitySettings& settings) {
  for (const QualityPreset& preset : kQualityPresets) {
    if (preset.settings == settings) return preset.name;
  }
  return kCustomQuality;
}

QualitySettings applyQuality(QualitySettings settings, const QualityCommand& command) {
  if (command.preset) settings = qualityPreset(*command.preset).value_or(settings);
  if (command.interactiveJpegQuality) settings.interactiveJpegQuality = *command.interactiveJpegQuality;
  if (command.interactiveScale) settings.interactiveScale = *command.interactiveScale;
  if (command.stillJpegQuality) settings.stillJpegQuality = *command.stillJpegQuality;
  return settings;
}

std::optional<std::uint64_t> peekCommandId(const json& j) {
  if (!j.is_object()) return std::nullopt;
  const auto it = j.find("id");
  if (it == j.end() || !it->is_number_unsigned() || it->get<std::uint64_t>() > kMaxSafeInteger) return std::nullopt;
  return it->get<std::uint64_t>();
}

SessionCommand parseSessionCommandText(std::string_view text, const ProtocolLimits& limits) {
  return parseSessionCommand(parseJsonLimited(text, limits, limits.maxCommandBytes), limits);
}

SessionCommand parseSessionCommand(const json& j, const ProtocolLimits& limits) {
  if (!j.is_object()) {
    fail(error_code::kWrongType, kRoot, std::string("must be an object, got ") + j.type_name());
  }
  const json& typeValue = require(j, kRoot, "type");
  if (!typeValue.is_string()) {
    fail(error_code::kWrongType, "type", std::string("must be a string, got ") + typeValue.type_name());
  }
  const std::string& type = typeValue.get_ref<const std::string&>();
  SessionCommand command;
  command.id = readUnsigned(require(j, kRoot, "id"), "id", kMaxSafeInteger);

  if (type == "open") {
    command.body = parseOpen(j, limits);
  } else if (type == "camera") {
    command.body = parseCamera(j, limits);
  } else if (type == "transferFunction") {
    command.body = TransferFunctionCommand{parseTransferFunctionDescription(without(j, {"type", "id"}), limits, kRoot)};
  } else if (type == "shading") {
    command.body = ShadingCommand{parseShadingDescription(without(j, {"type", "id"}), limits, kRoot)};
  } else if (type == "lens.select") {
    expectObject(j, kRoot, {"type", "id", "px"});
    command.body = LensSelectCommand{readNumbers<2>(require(j, kRoot, "px"), "px", screenRange(limits))};
  } else if (type == "lens.radius") {
    command.body = parseLensRadius(j);
  } else if (type == "lens.attraction") {
    command.body = parseLensAttraction(j);
  } else if (type == "lens.fov") {
    command.body = parseLensFov(j);
  } else if (type == "lens.rotate") {
    command.body = parseLensRotate(j);
  } else if (type == "lens.focus") {
    command.body = parseLensFocus(j, limits);
  } else if (type == "lens.path") {
    command.body = parseLensPath(j, limits);
  } else if (type == "lens.focusTransferFunction") {
    expectObject(j, kRoot, {"type", "id", "transferFunction"});
    LensFocusTransferFunctionCommand c;
    if (const json* v = find(j, "transferFunction")) {
      c.transferFunction = parseTransferFunctionDescription(*v, limits, "transferFunction");
    }
    command.body = c;
  } else if (type == "lens.close") {
    expectObject(j, kRoot, {"type", "id"});
    command.body = LensCloseCommand{};
  } else if (type == "resize") {
    expectObject(j, kRoot, {"type", "id", "width", "height"});
    ResizeCommand c;
    c.width = readInteger(require(j, kRoot, "width"), "width", limits.minImageWidth, limits.maxImageWidth);
    c.height = readInteger(require(j, kRoot, "height"), "height", limits.minImageHeight, limits.maxImageHeight);
    command.body = c;
  } else if (type == "quality") {
    command.body = parseQuality(j);
  } else if (type == "lens.candidates") {
    expectObject(j, kRoot, {"type", "id"});
    command.body = LensCandidatesCommand{};
  } else if (type == "lens.candidate") {
    command.body = parseLensCandidate(j);
  } else {
    std::string valid;
    for (const auto name : commandTypeNames()) valid += (valid.empty() ? "" : ", ") + std::string(name);
    fail(error_code::kUnknownType, "type", "has unknown command " + quoteForMessage(type) + "; valid: " + valid);
  }
  return command;
}

json toJson(const SessionCommand& command) {
  json out{{"type", commandTypeName(command.body)}, {"id", command.id}};
  json body = std::visit(CommandWriter{}, command.body);
  for (auto& item : body.items()) out[item.key()] = item.value();
  return out;
}

json toJson(const HelloMessage& m) {
  return json{{"type", "hello"},
              {"server", m.server},
              {"limits",
               {{"commandBytes", m.maxCommandBytes},
                {"commandsPerSecond", m.maxCommandsPerSecond},
                {"maxWidth", m.maxWidth},
                {"maxHeight", m.maxHeight}}},
              {"volumes", m.volumes}};
}

json toJson(const StateMessage& m) {
  json lens{{"open", m.view.lens.has_value()},
            {"animating", m.lensAnimating},
            {"fovAuto", m.lensFovAuto},
            {"radiusRangePx", m.lensRadiusRangePx}};
  if (m.lensPath) lens["path"] = json{{"kind", m.lensPath->kind}, {"waypoints", m.lensPath->waypoints}};
  if (m.lensCandidate) lens["candidate"] = *m.lensCandidate;
  return json{{"type", "state"},
              {"id", m.id},
              {"volume", m.volume},
              {"view", protocol::toJson(m.view)},
              {"lens", std::move(lens)},
              {"quality",
               {{"preset", qualityPresetName(m.quality)},
                {"interactive", {{"jpegQuality", m.quality.interactiveJpegQuality}, {"scale", m.quality.interactiveScale}}},
                {"still", {{"jpegQuality", m.quality.stillJpegQuality}}}}}};
}

json toJson(const PickedMessage& m) {
  json out{{"type", "picked"}, {"id", m.id}, {"hit", m.hit}};
  if (m.hit) {
    out["point"] = m.point;
    if (m.lens) out["lens"] = protocol::toJson(*m.lens);
  }
  return out;
}

json toJson(const StatsMessage& m) {
  return json{{"type", "stats"},         {"fps", m.fps},           {"frames", m.frames},
              {"dropped", m.dropped},    {"commands", m.commands}, {"renderMsAverage", m.renderMsAverage}};
}

json toJson(const CandidateDescription& c) {
  json outline = json::array();
  for (const Vec3& corner : c.outlineMm) outline.push_back(corner);
  return json{{"index", c.index},
              {"class", c.materialClass},
              {"score", c.score},
              {"centerMm", c.centerMm},
              {"anchorMm", c.anchorMm},
              {"radiusMm", c.radiusMm},
              {"outlineMm", std::move(outline)},
              {"lengthMm", c.lengthMm},
              {"thicknessMm", c.thicknessMm},
              {"massG", c.massG},
              {"volumeCm3", c.volumeCm3},
              {"elongation", c.elongation},
              {"wiresAndPower", c.wiresAndPower},
              {"why", c.why}};
}

json toJson(const CandidatesMessage& m) {
  json list = json::array();
  for (const CandidateDescription& c : m.candidates) list.push_back(toJson(c));
  return json{{"type", "candidates"},
              {"id", m.id},
              {"volumeId", m.volumeId},
              {"alarmScore", m.alarmScore},
              {"elapsedMs", m.elapsedMs},
              {"budgetExceeded", m.budgetExceeded},
              {"candidates", std::move(list)}};
}

json toJson(const CandidateMessage& m) {
  return json{{"type", "candidate"},       {"id", m.id},
              {"volumeId", m.volumeId},    {"count", static_cast<std::uint64_t>(std::max(0, m.count))},
              {"candidate", toJson(m.candidate)}, {"lens", protocol::toJson(m.lens)}};
}

CandidateDescription parseCandidateDescription(const json& j, const ProtocolLimits& limits, const std::string& path) {
  expectObject(j, path,
               {"index", "class", "score", "centerMm", "anchorMm", "radiusMm", "outlineMm", "lengthMm", "thicknessMm",
                "massG", "volumeCm3", "elongation", "wiresAndPower", "why"});
  const Range world{-limits.maxWorldCoordinate, limits.maxWorldCoordinate};
  const Range positive{0, std::numeric_limits<double>::max()};
  CandidateDescription c;
  c.index = readInteger(require(j, path, "index"), child(path, "index"), 1, kMaxCandidateIndex);
  c.materialClass = readString(require(j, path, "class"), child(path, "class"), 32);
  c.score = readNumber(require(j, path, "score"), child(path, "score"), Range{0, 1});
  c.centerMm = readNumbers<3>(require(j, path, "centerMm"), child(path, "centerMm"), world);
  c.anchorMm = readNumbers<3>(require(j, path, "anchorMm"), child(path, "anchorMm"), world);
  c.radiusMm = readNumber(require(j, path, "radiusMm"), child(path, "radiusMm"), positive);
  const json& outline = require(j, path, "outlineMm");
  const std::string outlinePath = child(path, "outlineMm");
  if (!outline.is_array() || outline.size() != c.outlineMm.size()) {
    fail(error_code::kWrongType, outlinePath, "must be an array of 8 corners");
  }
  for (std::size_t i = 0; i < c.outlineMm.size(); ++i) c.outlineMm[i] = readNumbers<3>(outline[i], element(outlinePath, i), world);
  c.lengthMm = readNumber(require(j, path, "lengthMm"), child(path, "lengthMm"), positive);
  c.thicknessMm = readNumber(require(j, path, "thicknessMm"), child(path, "thicknessMm"), positive);
  c.massG = readNumber(require(j, path, "massG"), child(path, "massG"), positive);
  c.volumeCm3 = readNumber(require(j, path, "volumeCm3"), child(path, "volumeCm3"), positive);
  c.elongation = readNumber(require(j, path, "elongation"), child(path, "elongation"), positive);
  c.wiresAndPower = readBool(require(j, path, "wiresAndPower"), child(path, "wiresAndPower"));
  const json& why = require(j, path, "why");
  if (!why.is_string()) fail(error_code::kWrongType, child(path, "why"), "must be a string");
  if (why.get_ref<const std::string&>().size() > kMaxCandidateWhyBytes) {
    fail(error_code::kOutOfRange, child(path, "why"), "must be at most " + std::to_string(kMaxCandidateWhyBytes) + " bytes");
  }
  c.why = why.get<std::string>();
  return c;
}

json errorMessageJson(const ProtocolError& error, std::optional<std::uint64_t> id) {
  json out{{"type", "error"}, {"id", id ? json(*id) : json(nullptr)}};
  out["error"] = protocol::toJson(error)["error"];
  return out;
}

const std::vector<std::string_view>& replyTypeNames() {
  static const std::vector<std::string_view> names{"hello", "state", "picked", "error", "stats", "candidates",
                                                   "candidate"};
  return names;
}

std::string validateReply(const json& j, const ProtocolLimits& limits) {
  using vt = json::value_t;
  if (!j.is_object()) fail(error_code::kWrongType, kRoot, "must be an object");
  const json& typeValue = require(j, kRoot, "type");
  if (!typeValue.is_string()) fail(error_code::kWrongType, "type", "must be a string");
  const std::string type = typeValue.get<std::string>();
  if (type == "hello") {
    expectObject(j, kRoot, {"type", "server", "limits", "volumes"});
    requireKeys(j, {{"server", vt::string}, {"limits", vt::object}, {"volumes", vt::array}});
    expectObject(j["limits"], "limits", {"commandBytes", "commandsPerSecond", "maxWidth", "maxHeight"});
  } else if (type == "state") {
    expectObject(j, kRoot, {"type", "id", "volume", "view", "lens", "quality"});
    requireKeys(j, {{"id", vt::number_unsigned}, {"volume", vt::string}, {"view", vt::object},
                    {"lens", vt::object}, {"quality", vt::object}});
    parseViewDescription(j["view"], limits);
    expectObject(j["lens"], "lens", {"open", "animating", "fovAuto", "radiusRangePx", "path", "candidate"});
    if (const json* candidate = find(j["lens"], "candidate")) {
      readInteger(*candidate, "lens.candidate", 1, kMaxCandidateIndex);
    }
    if (const json* path = find(j["lens"], "path")) {
      expectObject(*path, "lens.path", {"kind", "waypoints"});
      const json& kind = require(*path, "lens.path", "kind");
      if (!kind.is_string() || std::find(kLensPathKinds.begin(), kLensPathKinds.end(),
                                         kind.get_ref<const std::string&>()) == kLensPathKinds.end()) {
        fail(error_code::kInvalidField, "lens.path.kind", "must be one of the lens path kinds");
      }
      const LensPathChoice waypoints =
          parseLensPathChoice(require(*path, "lens.path", "waypoints"), limits, "lens.path.waypoints");
      if (waypoints.isAuto) fail(error_code::kWrongType, "lens.path.waypoints", "must be an array");
    }
    expectObject(j["quality"], "quality", {"preset", "interactive", "still"});
    const json& preset = require(j["quality"], "quality", "preset");
    if (!preset.is_string() || (preset.get_ref<const std::string&>() != kCustomQuality &&
                                !qualityPreset(preset.get_ref<const std::string&>()))) {
      fail(error_code::kInvalidField, "quality.preset", "must be a preset's name or \"custom\"");
    }
  } else if (type == "picked") {
    expectObject(j, kRoot, {"type", "id", "hit", "point", "lens"});
    requireKeys(j, {{"id", vt::number_unsigned}, {"hit", vt::boolean}});
    if (j["hit"].get<bool>()) {
      readNumbers<3>(require(j, kRoot, "point"), "point", Range{-limits.maxWorldCoordinate, limits.maxWorldCoordinate});
      if (const json* lens = find(j, "lens")) parseLensDescription(*lens, limits, "lens");
    } else if (find(j, "point") || find(j, "lens")) {
      fail(error_code::kInvalidField, "point", "must be absent when nothing was hit");
    }
  } else if (type == "error") {
    expectObject(j, kRoot, {"type", "id", "error"});
    const json& id = require(j, kRoot, "id");
    if (!id.is_null() && !id.is_number_unsigned()) fail(error_code::kWrongType, "id", "must be an id or null");
    const json& error = require(j, kRoot, "error");
    expectObject(error, "error", {"code", "message", "field"});
    requireKeys(error, {{"code", vt::string}, {"message", vt::string}});
    const json& field = require(error, "error", "field");
    if (!field.is_null() && !field.is_string()) fail(error_code::kWrongType, "error.field", "must be a string or null");
  } else if (type == "stats") {
    expectObject(j, kRoot, {"type", "fps", "frames", "dropped", "commands", "renderMsAverage"});
    requireKeys(j, {{"fps", vt::number_float}, {"frames", vt::number_unsigned}, {"dropped", vt::number_unsigned},
                    {"commands", vt::number_unsigned}, {"renderMsAverage", vt::number_float}});
  } else if (type == "candidates") {
    expectObject(j, kRoot, {"type", "id", "volumeId", "alarmScore", "elapsedMs", "budgetExceeded", "candidates"});
    requireKeys(j, {{"id", vt::number_unsigned}, {"volumeId", vt::string}, {"alarmScore", vt::number_float},
                    {"elapsedMs", vt::number_float}, {"budgetExceeded", vt::boolean}, {"candidates", vt::array}});
    const json& list = j["candidates"];
    if (list.size() > static_cast<std::size_t>(kMaxCandidateIndex)) {
      fail(error_code::kOutOfRange, "candidates", "holds more than " + std::to_string(kMaxCandidateIndex));
    }
    for (std::size_t i = 0; i < list.size(); ++i) {
      if (parseCandidateDescription(list[i], limits, element("candidates", i)).index != static_cast<int>(i) + 1) {
        fail(error_code::kInvalidField, element("candidates", i) + ".index", "must be the candidate's rank, from 1");
      }
    }
  } else if (type == "candidate") {
    expectObject(j, kRoot, {"type", "id", "volumeId", "count", "candidate", "lens"});
    requireKeys(j, {{"id", vt::number_unsigned}, {"volumeId", vt::string}, {"count", vt::number_unsigned},
                    {"candidate", vt::object}, {"lens", vt::object}});
    const CandidateDescription c = parseCandidateDescription(j["candidate"], limits, "candidate");
    if (c.index > j["count"].get<std::int64_t>()) fail(error_code::kInvalidField, "candidate.index", "must not exceed count");
    parseLensDescription(j["lens"], limits, "lens");
  } else {
    fail(error_code::kUnknownType, "type", "has unknown reply " + quoteForMessage(type));
  }
  return type;
}

std::array<std::uint8_t, FrameHeader::kBytes> encodeFrameHeader(const FrameHeader& h) {
  std::array<std::uint8_t, FrameHeader::kBytes> out{};
  std::uint8_t* p = out.data();
  putU32(p + 0, FrameHeader::kMagic);
  putU16(p + 4, FrameHeader::kBytes);
  putU16(p + 6, h.flags);
  putU64(p + 8, h.frameId);
  putU64(p + 16, h.lastCommandId);
  putU16(p + 24, h.imageWidth);
  putU16(p + 26, h.imageHeight);
  putU16(p + 28, h.viewWidth);
  putU16(p + 30, h.viewHeight);
  putF32(p + 32, h.renderMs);
  putF32(p + 36, h.encodeMs);
  putU16(p + 40, h.jpegQuality);
  putU16(p + 42, 0);  // reserved
  putU32(p + 44, h.payloadBytes);
  return out;
}

FrameHeader decodeFrameHeader(std::span<const std::uint8_t> message) {
  if (message.size() < 8) fail(error_code::kInvalidField, "frame", "is shorter than its header");
  const std::uint8_t* p = message.data();
  if (getU32(p) != FrameHeader::kMagic) fail(error_code::kInvalidField, "frame", "does not start with UVF1");
  const std::uint16_t headerBytes = getU16(p + 4);
  // A later version may append fields; readers skip to headerBytes.
  if (headerBytes < FrameHeader::kBytes || headerBytes > message.size()) {
    fail(error_code::kInvalidField, "frame", "has an invalid header size " + std::to_string(headerBytes));
  }
  FrameHeader h;
  h.flags = getU16(p + 6);
  h.frameId = getU64(p + 8);
  h.lastCommandId = getU64(p + 16);
  h.imageWidth = getU16(p + 24);
  h.imageHeight = getU16(p + 26);
  h.viewWidth = getU16(p + 28);
  h.viewHeight = getU16(p + 30);
  h.renderMs = getF32(p + 32);
  h.encodeMs = getF32(p + 36);
  h.jpegQuality = getU16(p + 40);
  h.payloadBytes = getU32(p + 44);
  if (static_cast<std::uint64_t>(headerBytes) + h.payloadBytes != message.size()) {
    fail(error_code::kInvalidField, "frame", "payload size does not match the message size");
  }
  return h;
}

}  // namespace unveil::protocol

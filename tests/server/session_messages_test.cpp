// Session command parsing (one rejection per rule, naming the field), round trips, replies and the frame header.
#include "protocol/session_messages.h"

#include <gtest/gtest.h>

#include <optional>
#include <string>

#include "protocol/json_guard.h"

namespace unveil::protocol {
namespace {

using nlohmann::json;

SessionCommand parse(const std::string& text) { return parseSessionCommandText(text, ProtocolLimits{}); }

std::optional<ProtocolError> commandError(const std::string& text) {
  try {
    parse(text);
  } catch (const ProtocolError& e) {
    return e;
  }
  return std::nullopt;
}

void expectRejected(const std::string& text, std::string_view code, const std::string& field) {
  const auto error = commandError(text);
  ASSERT_TRUE(error.has_value()) << "accepted: " << text;
  EXPECT_EQ(error->code(), code) << error->what();
  EXPECT_EQ(error->field(), field) << error->what();
}

TEST(SessionMessages, ParsesEveryCommandType) {
  const std::vector<std::string> examples{
      R"({"type": "open", "id": 1, "volume": "demo-bag", "width": 800, "height": 600})",
      R"({"type": "camera", "id": 2, "orbit": [5, -2]})",
      R"({"type": "camera", "id": 3, "pan": [10, 4]})",
      R"({"type": "camera", "id": 4, "zoom": 1.1})",
      R"({"type": "camera", "id": 5, "eye": [0, -500, 0], "center": [0, 0, 0], "up": [0, 0, 1], "fovYDegrees": 35})",
      R"({"type": "transferFunction", "id": 6, "preset": "ct-bone"})",
      R"({"type": "shading", "id": 7, "enabled": false})",
      R"({"type": "lens.select", "id": 8, "px": [400, 300]})",
      R"({"type": "lens.radius", "id": 9, "deltaPx": -10})",
      R"({"type": "lens.attraction", "id": 10, "value": 0.5})",
      R"({"type": "lens.fov", "id": 11, "degrees": "auto"})",
      R"({"type": "lens.rotate", "id": 12, "dYawDegrees": 5, "dPitchDegrees": -5})",
      R"({"type": "lens.focus", "id": 13, "dxPx": 2, "dyPx": 0, "dDepthMm": 5})",
      R"({"type": "lens.path", "id": 14, "waypoints": [[1, 2, 3]]})",
      R"({"type": "lens.path", "id": 14, "waypoints": "auto"})",
      R"({"type": "lens.path", "id": 14, "waypoints": []})",
      R"({"type": "lens.focusTransferFunction", "id": 15, "transferFunction": {"preset": "grayscale"}})",
      R"({"type": "lens.close", "id": 16})",
      R"({"type": "resize", "id": 17, "width": 1024, "height": 768})",
      R"({"type": "quality", "id": 18, "interactive": {"jpegQuality": 50, "scale": 0.5}, "still": {"jpegQuality": 95}})",
      R"({"type": "quality", "id": 19, "preset": "slow-link"})",
      R"({"type": "quality", "id": 20, "preset": "full", "still": {"jpegQuality": 80}})",
      R"({"type": "lens.candidates", "id": 21})",
      R"({"type": "lens.candidate", "id": 22, "index": 3})",
      R"({"type": "lens.candidate", "id": 23, "index": "next"})",
      R"({"type": "lens.candidate", "id": 24, "index": "previous"})",
  };
  std::set<std::string_view> seen;
  for (const auto& text : examples) {
    SCOPED_TRACE(text);
    const SessionCommand command = parse(text);
    seen.insert(commandTypeName(command.body));
    // The writer's form reads back as the same command.
    EXPECT_EQ(parseSessionCommand(toJson(command), ProtocolLimits{}), command);
  }
  EXPECT_EQ(seen.size(), commandTypeNames().size());
}

TEST(SessionMessages, CommandFieldsAreRead) {
  const auto open = std::get<OpenCommand>(parse(R"({"type":"open","id":7,"volume":"v","width":64,"height":32})").body);
  EXPECT_EQ(open.volume, "v");
  EXPECT_EQ(open.width, 64);
  EXPECT_EQ(open.height, 32);
  const auto command = parse(R"({"type":"lens.fov","id":9007199254740991,"delta":-5})");
  EXPECT_EQ(command.id, 9007199254740991ull);
  EXPECT_EQ(std::get<LensFovCommand>(command.body).delta, -5.0);
  const auto camera = std::get<CameraCommand>(parse(R"({"type":"camera","id":1,"zoom":2})").body);
  EXPECT_EQ(camera.kind, CameraCommand::Kind::kZoom);
  EXPECT_EQ(camera.zoomFactor, 2.0);
}

TEST(SessionMessages, RejectsWithFieldPaths) {
  expectRejected(R"({"id": 1})", error_code::kMissingField, "type");
  expectRejected(R"({"type": "open", "volume": "v", "width": 64, "height": 64})", error_code::kMissingField, "id");
  expectRejected(R"({"type": "open", "id": -1})", error_code::kOutOfRange, "id");
  expectRejected(R"({"type": "open", "id": 1.5})", error_code::kWrongType, "id");
  expectRejected(R"({"type": "fly", "id": 1})", error_code::kUnknownType, "type");
  expectRejected(R"({"type": 3, "id": 1})", error_code::kWrongType, "type");
  expectRejected(R"({"type": "open", "id": 1, "volume": "v", "width": 8, "height": 64})", error_code::kOutOfRange,
                 "width");
  expectRejected(R"({"type": "open", "id": 1, "volume": "", "width": 64, "height": 64})", error_code::kOutOfRange,
                 "volume");
  expectRejected(R"({"type": "open", "id": 1, "volume": "v", "width": 64, "height": 64, "x": 1})",
                 error_code::kUnknownField, "x");
  expectRejected(R"({"type": "camera", "id": 1})", error_code::kMissingField, "orbit");
  expectRejected(R"({"type": "camera", "id": 1, "orbit": [1, 2], "zoom": 2})", error_code::kInvalidField, "zoom");
  expectRejected(R"({"type": "camera", "id": 1, "orbit": [1, 2], "center": [0, 0, 0]})", error_code::kInvalidField,
                 "center");
  expectRejected(R"({"type": "camera", "id": 1, "orbit": [1]})", error_code::kWrongType, "orbit");
  expectRejected(R"({"type": "camera", "id": 1, "orbit": [1, "a"]})", error_code::kWrongType, "orbit[1]");
  expectRejected(R"({"type": "camera", "id": 1, "zoom": 0})", error_code::kOutOfRange, "zoom");
  expectRejected(R"({"type": "camera", "id": 1, "eye": [0, 0, 0], "center": [0, 0, 0]})", error_code::kInvalidField,
                 "center");
  expectRejected(R"({"type": "camera", "id": 1, "center": [0, 0, 0]})", error_code::kMissingField, "eye");
  expectRejected(R"({"type": "transferFunction", "id": 1, "preset": "bones"})", error_code::kInvalidField, "preset");
  expectRejected(R"({"type": "shading", "id": 1, "ambient": 11})", error_code::kOutOfRange, "ambient");
  expectRejected(R"({"type": "lens.select", "id": 1})", error_code::kMissingField, "px");
  expectRejected(R"({"type": "lens.select", "id": 1, "px": [1e7, 0]})", error_code::kOutOfRange, "px[0]");
  expectRejected(R"({"type": "lens.radius", "id": 1})", error_code::kMissingField, "radiusPx");
  expectRejected(R"({"type": "lens.radius", "id": 1, "radiusPx": 100, "deltaPx": 5})", error_code::kInvalidField,
                 "deltaPx");
  expectRejected(R"({"type": "lens.radius", "id": 1, "radiusPx": 4})", error_code::kOutOfRange, "radiusPx");
  expectRejected(R"({"type": "lens.attraction", "id": 1, "value": 1.5})", error_code::kOutOfRange, "value");
  expectRejected(R"({"type": "lens.fov", "id": 1, "degrees": "wide"})", error_code::kInvalidField, "degrees");
  expectRejected(R"({"type": "lens.fov", "id": 1, "degrees": 0})", error_code::kOutOfRange, "degrees");
  expectRejected(R"({"type": "lens.rotate", "id": 1})", error_code::kMissingField, "dYawDegrees");
  expectRejected(R"({"type": "lens.focus", "id": 1})", error_code::kMissingField, "dxPx");
  expectRejected(R"({"type": "lens.path", "id": 1, "waypoints": [[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]})",
                 error_code::kOutOfRange, "waypoints");
  expectRejected(R"({"type": "lens.path", "id": 1, "waypoints": [[0, 0]]})", error_code::kWrongType, "waypoints[0]");
  expectRejected(R"({"type": "lens.path", "id": 1, "waypoints": "straight"})", error_code::kInvalidField, "waypoints");
  expectRejected(R"({"type": "lens.path", "id": 1, "waypoints": {"auto": true}})", error_code::kWrongType, "waypoints");
  expectRejected(R"({"type": "lens.focusTransferFunction", "id": 1, "transferFunction": {}})",
                 error_code::kInvalidField, "transferFunction");
  expectRejected(R"({"type": "lens.close", "id": 1, "now": true})", error_code::kUnknownField, "now");
  expectRejected(R"({"type": "quality", "id": 1})", error_code::kMissingField, "interactive");
  expectRejected(R"({"type": "quality", "id": 1, "interactive": {"scale": 0.1}})", error_code::kOutOfRange,
                 "interactive.scale");
  expectRejected(R"({"type": "quality", "id": 1, "still": {"jpegQuality": 101}})", error_code::kOutOfRange,
                 "still.jpegQuality");
  expectRejected(R"({"type": "quality", "id": 1, "preset": "dial-up"})", error_code::kInvalidField, "preset");
  expectRejected(R"({"type": "quality", "id": 1, "preset": "Slow-Link"})", error_code::kInvalidField, "preset");
  expectRejected(R"({"type": "quality", "id": 1, "preset": 2})", error_code::kWrongType, "preset");
  expectRejected(R"({"type": "quality", "id": 1, "preset": "full", "interactive": {"scale": 1.5}})",
                 error_code::kOutOfRange, "interactive.scale");
  expectRejected(R"([1, 2])", error_code::kWrongType, "");
}

// The tour's commands: an index in range or a step; anything else is refused naming "index".
TEST(SessionMessages, CandidateCommandsTakeAnIndexOrAStep) {
  const auto step = [](const std::string& text) { return std::get<LensCandidateCommand>(parse(text).body); };
  EXPECT_EQ(step(R"({"type":"lens.candidate","id":1,"index":7})").index, 7);
  EXPECT_EQ(step(R"({"type":"lens.candidate","id":1,"index":"next"})").step, LensCandidateCommand::Step::kNext);
  EXPECT_EQ(step(R"({"type":"lens.candidate","id":1,"index":"previous"})").step,
            LensCandidateCommand::Step::kPrevious);
  expectRejected(R"({"type":"lens.candidate","id":1})", "missing_field", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":0})", "out_of_range", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":257})", "out_of_range", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":1e300})", "wrong_type", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":2.5})", "wrong_type", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":"last"})", "invalid_field", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":[1]})", "wrong_type", "index");
  expectRejected(R"({"type":"lens.candidate","id":1,"index":1,"lens":{}})", "unknown_field", "lens");
  expectRejected(R"({"type":"lens.candidates","id":1,"volume":"demo-bag"})", "unknown_field", "volume");
}

TEST(SessionMessages, CandidateRepliesValidate) {
  const ProtocolLimits limits;
  CandidateDescription first;
  first.index = 1;
  first.materialClass = "metal";
  first.score = 0.83;
  first.centerMm = {10, 20, 30};
  first.anchorMm = {11, 20, 30};
  first.radiusMm = 40;
  first.lengthMm = 150;
  first.why = "steel, 150 mm long";
  EXPECT_EQ(parseCandidateDescription(toJson(first), limits, "c"), first);
  CandidatesMessage list;
  list.id = 5;
  list.volumeId = "bag-1";
  list.candidates = {first};
  EXPECT_EQ(validateReply(toJson(list), limits), "candidates");
  EXPECT_EQ(toJson(list)["candidates"][0]["class"], "metal");
  // The list is in rank order from 1.
  CandidatesMessage unranked = list;
  unranked.candidates[0].index = 2;
  EXPECT_THROW(validateReply(toJson(unranked), limits), ProtocolError);
  json badScore = toJson(list);
  badScore["candidates"][0]["score"] = 1.5;
  EXPECT_THROW(validateReply(badScore, limits), ProtocolError);
  json shortOutline = toJson(list);
  shortOutline["candidates"][0]["outlineMm"].erase(0);
  EXPECT_THROW(validateReply(shortOutline, limits), ProtocolError);
  CandidateMessage shown;
  shown.id = 6;
  shown.volumeId = "bag-1";
  shown.count = 1;
  shown.candidate = first;
  EXPECT_EQ(validateReply(toJson(shown), limits), "candidate");
  shown.count = 0;
  EXPECT_THROW(validateReply(toJson(shown), limits), ProtocolError) << "the index lies within the count";
  // The state names the candidate its lens was opened on.
  StateMessage state;
  state.view.camera.eye = {0, -500, 0};
  state.view.lens = LensDescription{};
  state.lensCandidate = 2;
  EXPECT_EQ(toJson(state)["lens"]["candidate"], 2);
  EXPECT_EQ(validateReply(toJson(state), limits), "state");
  json badCandidate = toJson(state);
  badCandidate["lens"]["candidate"] = 0;
  EXPECT_THROW(validateReply(badCandidate, limits), ProtocolError);
}

TEST(SessionMessages, QualityPresetsApplyBeforeTheFieldsGiven) {
  const auto command = [](const std::string& text) { return std::get<QualityCommand>(parse(text).body); };
  const QualitySettings custom{75, 0.8, 95};
  const QualitySettings slow = applyQuality(custom, command(R"({"type": "quality", "id": 1, "preset": "slow-link"})"));
  EXPECT_EQ(slow, qualityPreset("slow-link"));
  EXPECT_EQ(qualityPresetName(slow), "slow-link");
  // The still frame of the slow link is full's: only the interactive frames are cheaper.
  EXPECT_EQ(slow.stillJpegQuality, QualitySettings{}.stillJpegQuality);
  EXPECT_LT(slow.interactiveJpegQuality, QualitySettings{}.interactiveJpegQuality);
  EXPECT_LT(slow.interactiveScale, QualitySettings{}.interactiveScale);
  EXPECT_GE(slow.interactiveScale, QualitySettings::kMinScale);
  // Fields beside a preset change it; the result is no preset's.
  const QualitySettings adjusted =
      applyQuality(custom, command(R"({"type": "quality", "id": 2, "preset": "full", "interactive": {"jpegQuality": 30}})"));
  EXPECT_EQ(adjusted.interactiveJpegQuality, 30);
  EXPECT_EQ(adjusted.interactiveScale, QualitySettings{}.interactiveScale);
  EXPECT_EQ(adjusted.stillJpegQuality, QualitySettings{}.stillJpegQuality);
  EXPECT_EQ(qualityPresetName(adjusted), kCustomQuality);
  // Without a preset only the fields given change.
  const QualitySettings still = applyQuality(custom, command(R"({"type": "quality", "id": 3, "still": {"jpegQuality": 50}})"));
  EXPECT_EQ(still, (QualitySettings{75, 0.8, 50}));
  EXPECT_EQ(qualityPresetName(QualitySettings{}), "full");
  EXPECT_FALSE(qualityPreset("custom").has_value());
}

TEST(SessionMessages, GuardsRawText) {
  const ProtocolLimits limits;
  EXPECT_EQ(commandError(std::string(5000, '[') + std::string(5000, ']'))->code(), error_code::kTooDeep);
  EXPECT_EQ(commandError(std::string(limits.maxCommandBytes + 1, ' '))->code(), error_code::kTooLarge);
  EXPECT_EQ(commandError(R"({"type": "lens.close", "id": 1, "id": 2})")->code(), error_code::kInvalidJson);
  EXPECT_EQ(commandError("{not json")->code(), error_code::kInvalidJson);
}

TEST(SessionMessages, PeekIdNamesTheCommandInErrors) {
  EXPECT_EQ(peekCommandId(json::parse(R"({"type": "x", "id": 12})")), 12u);
  EXPECT_FALSE(peekCommandId(json::parse(R"({"type": "x", "id": "12"})")).has_value());
  EXPECT_FALSE(peekCommandId(json::parse(R"([12])")).has_value());
}

TEST(SessionMessages, RepliesValidate) {
  const ProtocolLimits limits;
  HelloMessage hello{"unveil", 65536, 200, 7680, 4320, {"demo-bag"}};
  EXPECT_EQ(validateReply(toJson(hello), limits), "hello");
  StateMessage state;
  state.id = 3;
  state.volume = "demo-bag";
  state.view.camera.eye = {0, -500, 0};
  state.view.lens = LensDescription{};
  EXPECT_EQ(validateReply(toJson(state), limits), "state");
  // The quality's preset is named when the settings are one's, else "custom"; another name is refused.
  EXPECT_EQ(toJson(state)["quality"]["preset"], "full");
  state.quality = *qualityPreset("slow-link");
  EXPECT_EQ(toJson(state)["quality"]["preset"], "slow-link");
  state.quality.stillJpegQuality = 70;
  EXPECT_EQ(toJson(state)["quality"]["preset"], "custom");
  EXPECT_EQ(validateReply(toJson(state), limits), "state");
  json badPreset = toJson(state);
  badPreset["quality"]["preset"] = "fast";
  EXPECT_THROW(validateReply(badPreset, limits), ProtocolError);
  json noPreset = toJson(state);
  noPreset["quality"].erase("preset");
  EXPECT_THROW(validateReply(noPreset, limits), ProtocolError);
  // The path in use: its kind and waypoints; a kind the protocol does not name, or "auto" for waypoints, is refused.
  state.lensPath = LensPathState{"through-gap", {Vec3{1, 2, 3}}};
  const json withPath = toJson(state);
  EXPECT_EQ(withPath["lens"]["path"]["kind"], "through-gap");
  EXPECT_EQ(withPath["lens"]["path"]["waypoints"], json::parse("[[1, 2, 3]]"));
  EXPECT_EQ(validateReply(withPath, limits), "state");
  json badKind = withPath;
  badKind["lens"]["path"]["kind"] = "curved";
  EXPECT_THROW(validateReply(badKind, limits), ProtocolError);
  json autoWaypoints = withPath;
  autoWaypoints["lens"]["path"]["waypoints"] = "auto";
  EXPECT_THROW(validateReply(autoWaypoints, limits), ProtocolError);
  PickedMessage picked;
  picked.id = 4;
  EXPECT_EQ(validateReply(toJson(picked), limits), "picked");
  picked.hit = true;
  picked.lens = LensDescription{};
  EXPECT_EQ(validateReply(toJson(picked), limits), "picked");
  EXPECT_EQ(validateReply(toJson(StatsMessage{}), limits), "stats");
  const json error = errorMessageJson(ProtocolError(error_code::kOutOfRange, "too big", "width"), 5);
  EXPECT_EQ(validateReply(error, limits), "error");
  EXPECT_EQ(error["error"]["field"], "width");
  EXPECT_TRUE(errorMessageJson(ProtocolError(error_code::kTooDeep, "deep"), std::nullopt)["id"].is_null());
  EXPECT_THROW(validateReply(json{{"type", "nope"}}, limits), ProtocolError);
}

TEST(FrameHeader, RoundTripsLittleEndian) {
  FrameHeader h;
  h.flags = FrameHeader::kInteractive | FrameHeader::kLensOpen;
  h.frameId = 0x0102030405060708ull;
  h.lastCommandId = 42;
  h.imageWidth = 320;
  h.imageHeight = 240;
  h.viewWidth = 640;
  h.viewHeight = 480;
  h.renderMs = 12.5f;
  h.encodeMs = 1.25f;
  h.jpegQuality = 60;
  h.payloadBytes = 3;
  const auto bytes = encodeFrameHeader(h);
  EXPECT_EQ(bytes[0], 'U');
  EXPECT_EQ(bytes[1], 'V');
  EXPECT_EQ(bytes[2], 'F');
  EXPECT_EQ(bytes[3], '1');
  EXPECT_EQ(bytes[4], 48);
  EXPECT_EQ(bytes[8], 0x08);  // frame id, least significant byte first
  EXPECT_EQ(bytes[16], 42);
  std::vector<std::uint8_t> message(bytes.begin(), bytes.end());
  message.insert(message.end(), {1, 2, 3});
  EXPECT_EQ(decodeFrameHeader(message), h);
  message.pop_back();
  EXPECT_THROW(decodeFrameHeader(message), ProtocolError);
  message[0] = 'X';
  EXPECT_THROW(decodeFrameHeader(message), ProtocolError);
}

}  // namespace
}  // namespace unveil::protocol

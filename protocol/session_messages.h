// WebSocket session messages (PROTOCOL.md section 5): commands, replies and the binary frame header.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"
#include "protocol/limits.h"
#include "protocol/view_description.h"

namespace unveil::protocol {

// Codes the server adds to those of errors.h; part of the wire format like them (PROTOCOL.md, section 2).
namespace error_code {
inline constexpr std::string_view kUnknownType = "unknown_type";        // a command "type" the server does not know
inline constexpr std::string_view kUnknownVolume = "unknown_volume";    // no volume with that id
inline constexpr std::string_view kVolumeRemoved = "volume_removed";    // the session's volume was deleted
inline constexpr std::string_view kNotOpen = "not_open";                // the command needs an open volume
inline constexpr std::string_view kNoLens = "no_lens";                  // the command needs an open lens
inline constexpr std::string_view kRateLimited = "rate_limited";        // too many commands per second
inline constexpr std::string_view kUnsupportedMessage = "unsupported_message";  // a binary message from a client
inline constexpr std::string_view kRenderFailed = "render_failed";      // the renderer refused the view
inline constexpr std::string_view kBusy = "busy";                       // the server is at a capacity limit
inline constexpr std::string_view kNotFound = "not_found";              // REST: no such route or resource
inline constexpr std::string_view kMethodNotAllowed = "method_not_allowed";
inline constexpr std::string_view kUnsupportedMediaType = "unsupported_media_type";
inline constexpr std::string_view kForbidden = "forbidden";             // not allowed: a path, a role, an origin
inline constexpr std::string_view kUnauthenticated = "unauthenticated"; // REST: no or a bad credential
inline constexpr std::string_view kInvalidVolume = "invalid_volume";    // a volume file that does not load
inline constexpr std::string_view kTooMuchWork = "too_much_work";      // a frame beyond the render work budget
inline constexpr std::string_view kDeadlineExceeded = "deadline_exceeded";  // a render stopped at its deadline
inline constexpr std::string_view kCancelled = "cancelled";            // REST: the client went before the answer
inline constexpr std::string_view kInternal = "internal_error";
// The candidate tour (PROTOCOL.md 5.2): the volume has no material calibration to find candidates in; its search
// has not finished within the wait; the server runs without a candidate search.
inline constexpr std::string_view kNoCalibration = "no_calibration";
inline constexpr std::string_view kCandidatesPending = "candidates_pending";
inline constexpr std::string_view kCandidatesUnavailable = "candidates_unavailable";
}  // namespace error_code

using Vec2 = std::array<double, 2>;

// ---- Commands (client to server) ----

struct OpenCommand {
  std::string volume;
  int width = 0;
  int height = 0;
  bool operator==(const OpenCommand&) const = default;
};

// Exactly one of the four forms.
struct CameraCommand {
  enum class Kind { kOrbit, kPan, kZoom, kSet };
  Kind kind = Kind::kOrbit;
  Vec2 orbitDegrees{0, 0};  // dYaw about the camera's up, dPitch about its right
  Vec2 panPx{0, 0};         // the content follows the pointer
  double zoomFactor = 1.0;  // > 1 moves closer
  CameraDescription camera; // kSet
  bool operator==(const CameraCommand&) const = default;
};

struct TransferFunctionCommand {
  TransferFunctionDescription transferFunction;
  bool operator==(const TransferFunctionCommand&) const = default;
};

struct ShadingCommand {
  ShadingDescription shading;
  bool operator==(const ShadingCommand&) const = default;
};

struct LensSelectCommand {
  Vec2 px{0, 0};
  bool operator==(const LensSelectCommand&) const = default;
};

// Exactly one of an absolute value or a step, for each lens setting below.
struct LensRadiusCommand {
  std::optional<double> radiusPx;
  std::optional<double> deltaPx;
  bool operator==(const LensRadiusCommand&) const = default;
};

struct LensAttractionCommand {
  std::optional<double> value;
  std::optional<double> delta;
  bool operator==(const LensAttractionCommand&) const = default;
};

struct LensFovCommand {
  std::optional<AutoOr> degrees;
  std::optional<double> delta;
  bool operator==(const LensFovCommand&) const = default;
};

struct LensRotateCommand {
  double dYawDegrees = 0.0;
  double dPitchDegrees = 0.0;
  bool operator==(const LensRotateCommand&) const = default;
};

struct LensFocusCommand {
  double dxPx = 0.0;      // moves the focal point across the screen, at its depth
  double dyPx = 0.0;      // y grows downward
  double dDepthMm = 0.0;  // positive: away from the eye
  bool operator==(const LensFocusCommand&) const = default;
};

struct LensPathCommand {
  LensPathChoice path;  // the "waypoints" field: "auto", or the user's waypoints ([]: the straight axis)
  bool operator==(const LensPathCommand&) const = default;
};

struct LensFocusTransferFunctionCommand {
  std::optional<TransferFunctionDescription> transferFunction;  // absent: use the global one again
  bool operator==(const LensFocusTransferFunctionCommand&) const = default;
};

struct LensCloseCommand {
  bool operator==(const LensCloseCommand&) const = default;
};

struct ResizeCommand {
  int width = 0;
  int height = 0;
  bool operator==(const ResizeCommand&) const = default;
};

struct QualitySettings {
  static constexpr int kDefaultInteractiveJpegQuality = 60;
  static constexpr double kDefaultInteractiveScale = 0.5;
  static constexpr int kDefaultStillJpegQuality = 90;
  static constexpr double kMinScale = 0.25;
  int interactiveJpegQuality = kDefaultInteractiveJpegQuality;
  double interactiveScale = kDefaultInteractiveScale;  // fraction of the session's width and height
  int stillJpegQuality = kDefaultStillJpegQuality;
  bool operator==(const QualitySettings&) const = default;
};

// Named quality settings a client picks by its link (PROTOCOL.md 5.2, `quality`). "full" is the defaults;
// "slow-link" keeps a 1280x720 session at 30 frames/s well under 4 Mbit/s while the input moves (a 0.35 scale,
// half of full's interactive pixels, at JPEG quality 35: about half of full's interactive bytes, bench/RESULTS.md
// "Bandwidth"), and its still frame is full's.
struct QualityPreset {
  std::string_view name;
  QualitySettings settings;
};
inline constexpr std::array<QualityPreset, 2> kQualityPresets{{
    {"full", QualitySettings{}},
    {"slow-link", QualitySettings{35, 0.35, QualitySettings::kDefaultStillJpegQuality}},
}};
// What a state reports for settings that are no preset's.
inline constexpr std::string_view kCustomQuality = "custom";
// The preset of that name, or none.
std::optional<QualitySettings> qualityPreset(std::string_view name);
// The name of the preset whose settings these are exactly, else kCustomQuality.
std::string_view qualityPresetName(const QualitySettings& settings);

// The preset first (when given), then only the fields given change.
struct QualityCommand {
  std::optional<std::string> preset;  // one of kQualityPresets' names
  std::optional<int> interactiveJpegQuality;
  std::optional<double> interactiveScale;
  std::optional<int> stillJpegQuality;
  bool operator==(const QualityCommand&) const = default;
};
// `settings` after the command.
QualitySettings applyQuality(QualitySettings settings, const QualityCommand& command);

// lens.candidates: the threat-like objects the server found in the open volume (render/assist/candidates.h).
struct LensCandidatesCommand {
  bool operator==(const LensCandidatesCommand&) const = default;
};

// lens.candidate: opens the lens on candidate `index` (1 = the highest score), or on the one after ("next") or
// before ("previous") the candidate this session showed last, wrapping around the list.
struct LensCandidateCommand {
  enum class Step { kIndex, kNext, kPrevious };
  Step step = Step::kIndex;
  int index = 0;  // kIndex: in [1, kMaxCandidateIndex]
  bool operator==(const LensCandidateCommand&) const = default;
};
// No search lists more candidates than this (CandidateSettings::maxCandidates is bounded by it).
inline constexpr int kMaxCandidateIndex = 256;

using CommandBody =
    std::variant<OpenCommand, CameraCommand, TransferFunctionCommand, ShadingCommand, LensSelectCommand,
                 LensRadiusCommand, LensAttractionCommand, LensFovCommand, LensRotateCommand, LensFocusCommand,
                 LensPathCommand, LensFocusTransferFunctionCommand, LensCloseCommand, ResizeCommand, QualityCommand,
                 LensCandidatesCommand, LensCandidateCommand>;

struct SessionCommand {
  std::uint64_t id = 0;
  CommandBody body;
  bool operator==(const SessionCommand&) const = default;
};

// Every command "type", in the order of CommandBody's alternatives.
const std::vector<std::string_view>& commandTypeNames();
std::string_view commandTypeName(const CommandBody& body);

// Limits on relative steps: far beyond what a pointer produces, close enough that arithmetic stays sane.
inline constexpr double kMaxOrbitStepDegrees = 3600.0;
inline constexpr double kMinZoomFactor = 0.01;
inline constexpr double kMaxZoomFactor = 100.0;
inline constexpr std::size_t kMaxVolumeIdBytes = 128;

// Parses one text message (size and depth limits first, with limits.maxCommandBytes). Throws ProtocolError.
SessionCommand parseSessionCommandText(std::string_view text, const ProtocolLimits& limits);
SessionCommand parseSessionCommand(const nlohmann::json& json, const ProtocolLimits& limits);
// The command's "id" when the message has a valid one, so that an error reply can still name the command.
std::optional<std::uint64_t> peekCommandId(const nlohmann::json& json);

// Writes a command as a client sends it; parseSessionCommand(toJson(c)) == c.
nlohmann::json toJson(const SessionCommand& command);

// ---- Replies (server to client) ----

struct HelloMessage {
  std::string server;
  std::size_t maxCommandBytes = 0;
  int maxCommandsPerSecond = 0;
  int maxWidth = 0;
  int maxHeight = 0;
  std::vector<std::string> volumes;
};

// The centre line an open lens uses, as a state reports it.
inline constexpr std::array<std::string_view, 5> kLensPathKinds{"straight", "through-gap", "searched", "user",
                                                               "no-free-path"};
struct LensPathState {
  std::string kind = "straight";  // one of kLensPathKinds
  std::vector<Vec3> waypoints;    // mm, world; for "no-free-path" the last free path, which stays in use
  bool operator==(const LensPathState&) const = default;
};

struct StateMessage {
  std::uint64_t id = 0;  // the last command applied
  std::string volume;
  ViewDescription view;  // the lens, when open, with every automatic value resolved
  bool lensAnimating = false;
  bool lensFovAuto = false;
  // The radii a lens may take at the session's size (the server clamps lens.radius to it; clients draw within it).
  std::array<double, 2> lensRadiusRangePx{0, 0};
  std::optional<LensPathState> lensPath;  // while a lens is open
  // While the open lens is the one lens.candidate opened (its target not moved since): that candidate's index.
  std::optional<int> lensCandidate;
  QualitySettings quality;
};

struct PickedMessage {
  std::uint64_t id = 0;
  bool hit = false;
  Vec3 point{0, 0, 0};
  std::optional<LensDescription> lens;  // the lens opened at the point
};

// One candidate as the tour shows it: what it is, where, and why it scored; millimetres in the volume's world.
struct CandidateDescription {
  int index = 0;               // 1 = the highest score
  std::string materialClass;   // "class": metal, ceramic-glass, liquid, dense-organic
  double score = 0.0;          // [0, 1]
  Vec3 centerMm{0, 0, 0};
  Vec3 anchorMm{0, 0, 0};      // a point inside it: the lens's target
  double radiusMm = 0.0;       // its bounding sphere about centerMm
  std::array<Vec3, 8> outlineMm{};  // its box's corners
  double lengthMm = 0.0;
  double thicknessMm = 0.0;
  double massG = 0.0;
  double volumeCm3 = 0.0;
  double elongation = 0.0;
  bool wiresAndPower = false;
  std::string why;             // one line, at most kMaxCandidateWhyBytes
  bool operator==(const CandidateDescription&) const = default;
};
inline constexpr std::size_t kMaxCandidateWhyBytes = 512;

// The reply to lens.candidates: the whole list, best first (empty: the search found nothing).
struct CandidatesMessage {
  std::uint64_t id = 0;
  std::string volumeId;
  double alarmScore = 0.0;      // candidates at or above it are offered as machine alarms
  double elapsedMs = 0.0;       // the search's time
  bool budgetExceeded = false;  // the search stopped at its budget: the list holds what it found until then
  std::vector<CandidateDescription> candidates;
};

// The reply to lens.candidate: the candidate the lens opened on, among `count`, and the lens as it opened.
struct CandidateMessage {
  std::uint64_t id = 0;
  std::string volumeId;
  int count = 0;
  CandidateDescription candidate;
  LensDescription lens;
};

struct StatsMessage {
  double fps = 0.0;          // frames sent per second over the last interval
  std::uint64_t frames = 0;  // since the session opened
  std::uint64_t dropped = 0; // frames replaced by a newer one before they were sent
  std::uint64_t commands = 0;
  double renderMsAverage = 0.0;
};

nlohmann::json toJson(const HelloMessage& message);
nlohmann::json toJson(const StateMessage& message);
nlohmann::json toJson(const PickedMessage& message);
nlohmann::json toJson(const StatsMessage& message);
nlohmann::json toJson(const CandidateDescription& candidate);
nlohmann::json toJson(const CandidatesMessage& message);
nlohmann::json toJson(const CandidateMessage& message);
// Reads what toJson(CandidateDescription) writes; throws ProtocolError naming the field.
CandidateDescription parseCandidateDescription(const nlohmann::json& json, const ProtocolLimits& limits,
                                               const std::string& path);
// {"type": "error", "id": N or null, "error": {...}}
nlohmann::json errorMessageJson(const ProtocolError& error, std::optional<std::uint64_t> id);

// Every reply "type".
const std::vector<std::string_view>& replyTypeNames();
// Checks that a server message has its type's fields with the right types (for clients and tests). Returns the type.
std::string validateReply(const nlohmann::json& json, const ProtocolLimits& limits);

// ---- Binary frames (server to client): a fixed little-endian header, then the JPEG bytes ----

struct FrameHeader {
  static constexpr std::uint32_t kMagic = 0x31465655;  // "UVF1" in byte order
  static constexpr std::uint16_t kBytes = 48;
  enum Flags : std::uint16_t {
    kInteractive = 1 << 0,  // reduced quality and scale while the user interacts
    kStill = 1 << 1,        // full quality, sent once input has settled
    kLensAnimating = 1 << 2,
    kLensOpen = 1 << 3,
  };
  std::uint16_t flags = 0;
  std::uint64_t frameId = 0;
  std::uint64_t lastCommandId = 0;
  std::uint16_t imageWidth = 0;   // of the JPEG
  std::uint16_t imageHeight = 0;
  std::uint16_t viewWidth = 0;    // the session's size, which the client scales the image to
  std::uint16_t viewHeight = 0;
  float renderMs = 0.f;
  float encodeMs = 0.f;
  std::uint16_t jpegQuality = 0;
  std::uint32_t payloadBytes = 0;

  bool operator==(const FrameHeader&) const = default;
};

std::array<std::uint8_t, FrameHeader::kBytes> encodeFrameHeader(const FrameHeader& header);
// Throws ProtocolError(invalid_field) for a short buffer, a wrong magic or a payload size that does not match.
FrameHeader decodeFrameHeader(std::span<const std::uint8_t> message);

}  // namespace unveil::protocol

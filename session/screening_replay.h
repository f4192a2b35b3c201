// A still frame of the audit trail as recorded (its view and pixel hash), and the supervisor's replay of a bag's
// still frames (GET /api/v1/bags/{id}/replay): what it and `unveil replay` render again.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "protocol/limits.h"
#include "protocol/view_description.h"
#include "render/backend.h"
#include "render/tip/projection.h"
#include "screening/screening_store.h"
#include "screening/types.h"
#include "session/api_services.h"

namespace unveil::session {

class BagResidency;
class Services;

struct RecordedStill {
  std::int64_t seq = 0;
  screening::TimeMs timeMs = 0;
  std::string user;
  std::uint64_t frameId = 0;
  std::string pixelSha256;  // lowercase hex SHA-256 of the frame's RGBA pixels (pixelsSha256)
  protocol::ViewDescription view;
};

// The still frame of a frame.still record; nullopt for a record of another action. Throws std::invalid_argument
// for a frame.still record whose view or hash the protocol does not accept (a store written by something else).
std::optional<RecordedStill> recordedStill(const screening::AuditRecord& record, const protocol::ProtocolLimits& limits);

// A threat that a tip.projected record says was projected into a bag's volume, projected again into `bag` (its
// scan as loaded) from what the record keeps: the threat, the seed, the view it hid from and the calibration (the
// scan's own, or the --material-scale profile recorded with it). The projection is deterministic, so it comes out
// the same unless the library or the placement changed since: the record's digest (projectionDigest) tells. Null
// with the reason in `whyNot` when it cannot be done or does not come out the same.
std::shared_ptr<const Projection> projectRecordedTip(const Volume& bag, const std::string& payloadText, std::string& whyNot);

// The audit actions between which a bag's volume held a projected threat: from tip.projected until tip.removed or
// bag.decided (the residency drops the threat from every backend before it writes either).
bool tipEntersVolume(const std::string& action);
bool tipLeavesVolume(const std::string& action);

// A still frame rendered again: the record, the PNG, and the hash of the replayed pixels.
struct ReplayedFrame {
  RecordedStill still;
  EncodedImage png;
  std::string replayedSha256;
};

// Every call throws ApiError (the store's errors with their HTTP status, PROTOCOL.md section 6).
class ScreeningReplay {
 public:
  ScreeningReplay(screening::ScreeningStore& store, Services& services, BagResidency& residency);

  // The bag's still frames as the audit trail recorded them (of one user, or of all), in order: seq, time, user,
  // frame id, size, pixel hash; a record that cannot be read is listed with its error. At most
  // ScreeningSettings::kMaxReplayFrames frames from ScreeningSettings::kMaxReplayAuditRecords records.
  nlohmann::json frames(screening::BagId id, const std::optional<std::string>& user);
  // The still frame of record `seq` rendered again from the bag's scan (made resident if it is not) through
  // Services::render, as PNG, with the hash of the replayed pixels.
  ReplayedFrame frame(screening::BagId id, std::int64_t seq, const CallContext& call);

 private:
  screening::ScreeningStore& store_;
  Services& services_;
  BagResidency& residency_;
};

}  // namespace unveil::session

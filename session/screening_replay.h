// A still frame of the audit trail as recorded (its view and pixel hash): what `unveil replay` and the supervisor's
// replay (GET /api/v1/bags/{id}/replay) render again.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "protocol/limits.h"
#include "protocol/view_description.h"
#include "screening/types.h"

namespace unveil::session {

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

}  // namespace unveil::session

// Reading a frame.still record of the audit trail back into the view it rendered and the hash of its pixels.
#include "session/screening_replay.h"

#include <stdexcept>

#include <nlohmann/json.hpp>

#include "protocol/view_json.h"

namespace unveil::session {

std::optional<RecordedStill> recordedStill(const screening::AuditRecord& record, const protocol::ProtocolLimits& limits) {
  if (record.action != "frame.still") return std::nullopt;
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument("record " + std::to_string(record.seq) + " is not a still frame record: " + why);
  };
  const nlohmann::json payload = nlohmann::json::parse(record.payload, nullptr, false);
  if (!payload.is_object() || !payload.contains("view")) throw bad("no view");
  const auto hash = payload.find("pixelSha256");
  if (hash == payload.end() || !hash->is_string() || hash->get_ref<const std::string&>().size() != 64) {
    throw bad("no pixel hash");
  }
  RecordedStill still;
  still.seq = record.seq;
  still.timeMs = record.timeMs;
  still.user = record.user;
  const auto frameId = payload.find("frameId");
  if (frameId != payload.end() && frameId->is_number_unsigned()) still.frameId = frameId->get<std::uint64_t>();
  still.pixelSha256 = hash->get<std::string>();
  try {
    still.view = protocol::parseViewDescription(payload["view"], limits);
  } catch (const std::exception& e) {
    throw bad(e.what());
  }
  return still;
}

}  // namespace unveil::session

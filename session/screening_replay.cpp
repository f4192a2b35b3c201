// Reading a frame.still record of the audit trail back into the view it rendered and the hash of its pixels.
#include "session/screening_replay.h"

#include <algorithm>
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
  const auto isHex = [](const std::string& text) {
    return text.size() == 64 && std::all_of(text.begin(), text.end(), [](char c) {
             return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
           });
  };
  if (hash == payload.end() || !hash->is_string() || !isHex(hash->get_ref<const std::string&>())) {
    throw bad("no pixel hash (64 lowercase hex digits)");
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

// Fuzz target: the screening messages (protocol/screening_messages.h) from a JSON text: a REST decision (lease
// token, verdict, marks), the same without a token as a session sends it, the next-bag request, an alarm's answer,
// and the bag.* session commands, with the round trip of an accepted command and the bounds every accepted
// decision must keep.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <variant>

#include "fuzz/protocol_checks.h"
#include "protocol/json_guard.h"
#include "protocol/screening_messages.h"

namespace {

using namespace unveil;

void checkDecision(const protocol::DecisionRequest& decision, bool requireToken) {
  if (decision.marks.size() > protocol::kMaxMarksPerDecision) fuzz::invariantBroken();
  if (requireToken && (decision.leaseToken.empty() || decision.leaseToken.size() > protocol::kMaxLeaseTokenBytes)) {
    fuzz::invariantBroken();
  }
  for (const protocol::ScreeningMark& mark : decision.marks) {
    for (const double v : mark.pointMm) {
      if (!std::isfinite(v) || std::abs(v) > protocol::kMaxMarkCoordinateMm) fuzz::invariantBroken();
    }
    if (mark.note && mark.note->size() > protocol::kMaxMarkNoteBytes) fuzz::invariantBroken();
    if (mark.label && !protocol::parseMarkLabel(protocol::toString(*mark.label))) fuzz::invariantBroken();
  }
}

template <class Parse>
void tryParse(std::string_view text, Parse parse) {
  try {
    parse();
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, text);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const protocol::ProtocolLimits limits;
  nlohmann::json json;
  try {
    json = protocol::parseJsonLimited(text, limits, limits.maxRestBodyBytes);
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, text);
    return 0;
  }
  tryParse(text, [&] { checkDecision(protocol::parseDecisionRequest(json, true), true); });
  tryParse(text, [&] { checkDecision(protocol::parseDecisionRequest(json, false), false); });
  tryParse(text, [&] {
    const protocol::NextBagRequest next = protocol::parseNextBagRequest(json);
    if (next.level != 1 && next.level != 2) fuzz::invariantBroken();
  });
  tryParse(text, [&] {
    const protocol::AlarmAnswerRequest answer = protocol::parseAlarmAnswerRequest(json, true);
    if (answer.alarm < 1 || answer.alarm > static_cast<std::int64_t>(protocol::kMaxAlarmsPerBag)) fuzz::invariantBroken();
    if (!(protocol::parseAlarmAnswerRequest(protocol::toJson(answer), true) == answer)) fuzz::invariantBroken();
  });
  tryParse(text, [&] {
    const auto command = protocol::parseBagCommand(json);
    if (!command) return;
    if (const auto* decision = std::get_if<protocol::DecisionRequest>(&command->body)) checkDecision(*decision, false);
    const nlohmann::json again = protocol::toJson(*command);
    const auto reread = protocol::parseBagCommand(protocol::parseJsonLimited(again.dump(), limits, limits.maxCommandBytes));
    if (!reread || !(*reread == *command)) fuzz::invariantBroken();
  });
  return 0;
}

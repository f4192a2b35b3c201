// Screening request bodies (PROTOCOL.md section 6): taking the next bag and deciding it, parsed strictly.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/limits.h"
#include "protocol/screening_vocabulary.h"

namespace unveil::protocol {

// Mark labels on the wire (kMarkLabelNames).
const std::vector<std::string>& markLabelNames();

struct ScreeningMark {
  std::array<double, 3> pointMm{0, 0, 0};
  std::optional<std::string> label;
  std::optional<std::string> note;
  bool operator==(const ScreeningMark&) const = default;
};

// POST /api/v1/bags/{id}/decision and the session command bag.decide (which carries no token: the session keeps
// its lease).
struct DecisionRequest {
  std::string leaseToken;  // empty in a session command
  ScreeningVerdict verdict = ScreeningVerdict::kClear;
  std::vector<ScreeningMark> marks;
  bool operator==(const DecisionRequest&) const = default;
};

// POST /api/v1/bags/next and the session command bag.next.
struct NextBagRequest {
  int level = 1;
  bool operator==(const NextBagRequest&) const = default;
};

// Each throws ProtocolError naming the field. requireToken: the REST form, where leaseToken is required.
DecisionRequest parseDecisionRequest(const nlohmann::json& json, bool requireToken);
NextBagRequest parseNextBagRequest(const nlohmann::json& json);
ScreeningMark parseScreeningMark(const nlohmann::json& json, const std::string& path);

nlohmann::json toJson(const ScreeningMark& mark);

// The session commands of screening: {"type": "bag.next", "id": N, "level": 1} and {"type": "bag.decide", "id": N,
// "verdict": ..., "marks": [...]}. The transport handles them (they reach the store, not the view).
struct BagCommand {
  std::uint64_t id = 0;
  std::variant<NextBagRequest, DecisionRequest> body;
  bool operator==(const BagCommand&) const = default;
};
inline constexpr std::string_view kBagNextType = "bag.next";
inline constexpr std::string_view kBagDecideType = "bag.decide";
// A message whose "type" starts with "bag." is a screening command: parsed here (ProtocolError for a bad one, an
// unknown bag.* type included); nullopt for every other message.
std::optional<BagCommand> parseBagCommand(const nlohmann::json& json);
nlohmann::json toJson(const BagCommand& command);

}  // namespace unveil::protocol

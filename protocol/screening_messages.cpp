// Parsing of the screening request bodies: verdicts, marks and levels, each field checked with its path.
#include "protocol/screening_messages.h"

#include <algorithm>
#include <cmath>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_fields.h"
#include "protocol/session_messages.h"

namespace unveil::protocol {

namespace ec = error_code;
using nlohmann::json;
using namespace fields;

const std::vector<std::string>& markLabelNames() {
  static const std::vector<std::string> names(kMarkLabelNames.begin(), kMarkLabelNames.end());
  return names;
}

ScreeningMark parseScreeningMark(const json& j, const std::string& path) {
  expectObject(j, path, {"pointMm", "label", "note"});
  ScreeningMark mark;
  mark.pointMm = readNumbers<3>(require(j, path, "pointMm"), child(path, "pointMm"),
                                Range{-kMaxMarkCoordinateMm, kMaxMarkCoordinateMm});
  if (const json* label = find(j, "label"); label != nullptr && !label->is_null()) {
    const std::string text = readString(*label, child(path, "label"), 16);
    const auto& names = markLabelNames();
    if (std::find(names.begin(), names.end(), text) == names.end()) {
      fail(ec::kInvalidField, child(path, "label"), "must be one of knife, gun, ied, liquid, other");
    }
    mark.label = text;
  }
  if (const json* note = find(j, "note"); note != nullptr && !note->is_null()) {
    if (!note->is_string()) fail(ec::kWrongType, child(path, "note"), "must be a string");
    const std::string& text = note->get_ref<const std::string&>();
    if (text.size() > kMaxMarkNoteBytes) {
      fail(ec::kOutOfRange, child(path, "note"), "must be at most " + std::to_string(kMaxMarkNoteBytes) + " bytes");
    }
    if (!text.empty()) mark.note = text;
  }
  return mark;
}

DecisionRequest parseDecisionRequest(const json& j, bool requireToken) {
  if (requireToken) {
    expectObject(j, "", {"leaseToken", "verdict", "marks"});
  } else {
    expectObject(j, "", {"verdict", "marks"});
  }
  DecisionRequest request;
  if (requireToken) request.leaseToken = readString(require(j, "", "leaseToken"), "leaseToken", kMaxLeaseTokenBytes);
  const std::string verdict = readString(require(j, "", "verdict"), "verdict", 16);
  if (verdict == "clear") {
    request.verdict = ScreeningVerdict::kClear;
  } else if (verdict == "suspect") {
    request.verdict = ScreeningVerdict::kSuspect;
  } else {
    fail(ec::kInvalidField, "verdict", "must be clear or suspect");
  }
  if (const json* marks = find(j, "marks"); marks != nullptr) {
    if (!marks->is_array()) fail(ec::kWrongType, "marks", "must be an array");
    if (marks->size() > kMaxMarksPerDecision) {
      fail(ec::kOutOfRange, "marks", "may hold at most " + std::to_string(kMaxMarksPerDecision) + " marks");
    }
    for (std::size_t i = 0; i < marks->size(); ++i) {
      request.marks.push_back(parseScreeningMark((*marks)[i], element("marks", i)));
    }
  }
  if (request.verdict == ScreeningVerdict::kClear && !request.marks.empty()) {
    fail(ec::kInvalidField, "marks", "a clear decision has no marks");
  }
  if (request.verdict == ScreeningVerdict::kSuspect && request.marks.empty()) {
    fail(ec::kMissingField, "marks", "a suspect decision needs at least one mark");
  }
  return request;
}

NextBagRequest parseNextBagRequest(const json& j) {
  NextBagRequest request;
  if (j.is_null()) return request;
  expectObject(j, "", {"level"});
  if (const json* level = find(j, "level"); level != nullptr) request.level = readInteger(*level, "level", 1, 2);
  return request;
}

std::optional<BagCommand> parseBagCommand(const json& j) {
  if (!j.is_object()) return std::nullopt;
  const auto type = j.find("type");
  if (type == j.end() || !type->is_string() || !type->get_ref<const std::string&>().starts_with("bag.")) {
    return std::nullopt;
  }
  BagCommand command;
  command.id = readUnsigned(require(j, "", "id"), "id", kMaxSafeInteger);
  const std::string& name = type->get_ref<const std::string&>();
  const json rest = without(j, {"type", "id"});
  if (name == kBagNextType) {
    command.body = parseNextBagRequest(rest.empty() ? json(nullptr) : rest);
  } else if (name == kBagDecideType) {
    command.body = parseDecisionRequest(rest, false);
  } else {
    // Quoted as every message quotes what it was sent: cut between characters, so that the reply stays UTF-8.
    fail(ec::kUnknownType, "type", "is not a known command: " + quoteForMessage(name) + " (bag.next, bag.decide)");
  }
  return command;
}

json toJson(const BagCommand& command) {
  json out{{"id", command.id}};
  if (const auto* next = std::get_if<NextBagRequest>(&command.body)) {
    out["type"] = kBagNextType;
    out["level"] = next->level;
  } else {
    const auto& decide = std::get<DecisionRequest>(command.body);
    out["type"] = kBagDecideType;
    out["verdict"] = decide.verdict == ScreeningVerdict::kClear ? "clear" : "suspect";
    if (!decide.marks.empty()) {
      json marks = json::array();
      for (const auto& mark : decide.marks) marks.push_back(toJson(mark));
      out["marks"] = std::move(marks);
    }
  }
  return out;
}

json toJson(const ScreeningMark& mark) {
  json out{{"pointMm", json::array({mark.pointMm[0], mark.pointMm[1], mark.pointMm[2]})}};
  if (mark.label) out["label"] = *mark.label;
  if (mark.note) out["note"] = *mark.note;
  return out;
}

}  // namespace unveil::protocol

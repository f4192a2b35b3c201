// The screening messages: the request bodies parsed strictly (verdicts, marks, levels, lease tokens, each field
// checked with its path), and the replies written and read back.
#include "protocol/screening_messages.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_fields.h"
#include "protocol/session_messages.h"

namespace unveil::protocol {

namespace ec = error_code;
using nlohmann::json;
using namespace fields;

ScreeningMark parseScreeningMark(const json& j, const std::string& path) {
  expectObject(j, path, {"pointMm", "label", "note"});
  ScreeningMark mark;
  mark.pointMm = readNumbers<3>(require(j, path, "pointMm"), child(path, "pointMm"),
                                Range{-kMaxMarkCoordinateMm, kMaxMarkCoordinateMm});
  if (const json* label = find(j, "label"); label != nullptr && !label->is_null()) {
    mark.label = parseMarkLabel(readString(*label, child(path, "label"), kMaxScreeningWordBytes));
    if (!mark.label) fail(ec::kInvalidField, child(path, "label"), "must be one of " + joinedNames(kMarkLabelNames));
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
  const auto verdict = parseVerdict(readString(require(j, "", "verdict"), "verdict", kMaxScreeningWordBytes));
  if (!verdict) fail(ec::kInvalidField, "verdict", "must be " + joinedNames(kVerdictNames, " or "));
  request.verdict = *verdict;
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

AlarmAnswerRequest parseAlarmAnswerRequest(const json& j, bool requireToken) {
  if (requireToken) {
    expectObject(j, "", {"leaseToken", "alarm", "answer"});
  } else {
    expectObject(j, "", {"alarm", "answer"});
  }
  AlarmAnswerRequest request;
  if (requireToken) request.leaseToken = readString(require(j, "", "leaseToken"), "leaseToken", kMaxLeaseTokenBytes);
  request.alarm = readInteger(require(j, "", "alarm"), "alarm", 1, static_cast<int>(kMaxAlarmsPerBag));
  const auto answer = parseAlarmAnswer(readString(require(j, "", "answer"), "answer", kMaxScreeningWordBytes));
  if (!answer) fail(ec::kInvalidField, "answer", "must be " + joinedNames(kAlarmAnswerNames, " or "));
  request.answer = *answer;
  return request;
}

CandidateOutcomeRequest parseCandidateOutcomeRequest(const json& j) {
  expectObject(j, "", {"index", "outcome"});
  CandidateOutcomeRequest request;
  request.index = readInteger(require(j, "", "index"), "index", 1, kMaxCandidateIndex);
  const auto outcome = parseCandidateOutcome(readString(require(j, "", "outcome"), "outcome", kMaxScreeningWordBytes));
  if (!outcome) fail(ec::kInvalidField, "outcome", "must be " + joinedNames(kCandidateOutcomeNames, " or "));
  request.outcome = *outcome;
  return request;
}

NextBagRequest parseNextBagRequest(const json& j) {
  NextBagRequest request;
  if (j.is_null()) return request;
  expectObject(j, "", {"level", "bagId"});
  if (const json* level = find(j, "level"); level != nullptr) request.level = readInteger(*level, "level", 1, 2);
  if (const json* bag = find(j, "bagId"); bag != nullptr && !bag->is_null()) {
    const std::string range = "[1, " + std::to_string(kMaxSafeInteger) + "]";
    if (!bag->is_number_integer()) {
      const std::string got = bag->is_number() ? json(bag->get<double>()).dump() : std::string(bag->type_name());
      fail(ec::kWrongType, "bagId", "must be an integer in " + range + ", got " + got);
    }
    // Parsed text gives a non-negative integer as unsigned, a value built in memory may be signed.
    const bool inRange = bag->is_number_unsigned()
                             ? bag->get<std::uint64_t>() >= 1 && bag->get<std::uint64_t>() <= kMaxSafeInteger
                             : bag->get<std::int64_t>() >= 1 &&
                                   static_cast<std::uint64_t>(bag->get<std::int64_t>()) <= kMaxSafeInteger;
    if (!inRange) fail(ec::kOutOfRange, "bagId", "must be in " + range + ", got " + bag->dump());
    request.bagId = bag->get<std::int64_t>();
    // Level-1 bags go out in queue order only, so that no screener picks the bags they screen.
    if (request.level != 2) fail(ec::kInvalidField, "bagId", "names a bag at level 2 only: send \"level\": 2 with it");
  }
  return request;
}

LeaseRenewalRequest parseLeaseRenewalRequest(const json& j) {
  expectObject(j, "", {"leaseToken"});
  return LeaseRenewalRequest{readString(require(j, "", "leaseToken"), "leaseToken", kMaxLeaseTokenBytes)};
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
  } else if (name == kBagAlarmType) {
    command.body = parseAlarmAnswerRequest(rest, false);
  } else if (name == kBagCandidateType) {
    command.body = parseCandidateOutcomeRequest(rest);
  } else {
    // Quoted as every message quotes what it was sent: cut between characters, so that the reply stays UTF-8.
    fail(ec::kUnknownType, "type",
         "is not a known command: " + quoteForMessage(name) + " (bag.next, bag.decide, bag.alarm, bag.candidate)");
  }
  return command;
}

json toJson(const BagCommand& command) {
  json out{{"id", command.id}};
  if (const auto* next = std::get_if<NextBagRequest>(&command.body)) {
    out["type"] = kBagNextType;
    out["level"] = next->level;
    if (next->bagId) out["bagId"] = *next->bagId;
  } else if (const auto* alarm = std::get_if<AlarmAnswerRequest>(&command.body)) {
    out["type"] = kBagAlarmType;
    out["alarm"] = alarm->alarm;
    out["answer"] = toString(alarm->answer);
  } else if (const auto* candidate = std::get_if<CandidateOutcomeRequest>(&command.body)) {
    out["type"] = kBagCandidateType;
    out["index"] = candidate->index;
    out["outcome"] = toString(candidate->outcome);
  } else {
    DecisionRequest decide = std::get<DecisionRequest>(command.body);
    decide.leaseToken.clear();  // a session's decision carries none
    out.update(toJson(decide));
    out["type"] = kBagDecideType;
  }
  return out;
}

json toJson(const ScreeningMark& mark) {
  json out{{"pointMm", json::array({mark.pointMm[0], mark.pointMm[1], mark.pointMm[2]})}};
  if (mark.label) out["label"] = toString(*mark.label);
  if (mark.note) out["note"] = *mark.note;
  return out;
}

json toJson(const DecisionRequest& request) {
  json out{{"verdict", toString(request.verdict)}};
  if (!request.leaseToken.empty()) out["leaseToken"] = request.leaseToken;
  if (!request.marks.empty()) {
    json marks = json::array();
    for (const auto& mark : request.marks) marks.push_back(toJson(mark));
    out["marks"] = std::move(marks);
  }
  return out;
}

json toJson(const NextBagRequest& request) {
  json out{{"level", request.level}};
  if (request.bagId) out["bagId"] = *request.bagId;
  return out;
}

json toJson(const LeaseRenewalRequest& request) { return json{{"leaseToken", request.leaseToken}}; }

json toJson(const AlarmAnswerRequest& request) {
  json out{{"alarm", request.alarm}, {"answer", toString(request.answer)}};
  if (!request.leaseToken.empty()) out["leaseToken"] = request.leaseToken;
  return out;
}

// ---- Replies ----

namespace {

json nullable(const std::optional<std::int64_t>& value) { return value ? json(*value) : json(nullptr); }

template <typename T>
json array(const std::vector<T>& items) {
  json out = json::array();
  for (const auto& item : items) out.push_back(toJson(item));
  return out;
}

// Present and not null.
const json* given(const json& j, std::string_view key) {
  const json* value = find(j, key);
  return value != nullptr && !value->is_null() ? value : nullptr;
}

void expectReplyObject(const json& j, const std::string& path) {
  if (!j.is_object()) fail(ec::kWrongType, path, std::string("must be an object, got ") + j.type_name());
}

std::int64_t readInt64(const json& j, const std::string& path, std::int64_t lo = 0) {
  if (!j.is_number_integer()) fail(ec::kWrongType, path, std::string("must be an integer, got ") + j.type_name());
  if (j.is_number_unsigned() && j.get<std::uint64_t>() > static_cast<std::uint64_t>(INT64_MAX)) {
    fail(ec::kOutOfRange, path, "must be at most " + std::to_string(INT64_MAX));
  }
  const auto value = j.get<std::int64_t>();
  if (value < lo) fail(ec::kOutOfRange, path, "must be at least " + std::to_string(lo));
  return value;
}

std::int64_t requireInt64(const json& j, const std::string& path, std::string_view key, std::int64_t lo = 0) {
  return readInt64(require(j, path, key), child(path, key), lo);
}

std::optional<std::int64_t> optionalInt64(const json& j, const std::string& path, std::string_view key) {
  const json* value = given(j, key);
  if (value == nullptr) return std::nullopt;
  return readInt64(*value, child(path, key));
}

int requireLevel(const json& j, const std::string& path) {
  return readInteger(require(j, path, "level"), child(path, "level"), 1, 2);
}

// Any string, the empty one included: a reply's text is the server's (bounded by the reply's size).
std::string readText(const json& j, const std::string& path) {
  if (!j.is_string()) fail(ec::kWrongType, path, std::string("must be a string, got ") + j.type_name());
  return j.get<std::string>();
}

std::string requireText(const json& j, const std::string& path, std::string_view key) {
  return readText(require(j, path, key), child(path, key));
}

std::optional<std::string> optionalText(const json& j, const std::string& path, std::string_view key) {
  const json* value = given(j, key);
  if (value == nullptr) return std::nullopt;
  return readText(*value, child(path, key));
}

bool requireBool(const json& j, const std::string& path, std::string_view key) {
  return readBool(require(j, path, key), child(path, key));
}

constexpr Range kAnyNumber{-std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
constexpr Range kShare{0.0, 1.0};

template <typename Enum, std::size_t N>
Enum requireWord(const json& j, const std::string& path, std::string_view key,
                 const std::array<std::string_view, N>& names, std::optional<Enum> (*parse)(std::string_view)) {
  const std::string field = child(path, key);
  const auto value = parse(readText(require(j, path, key), field));
  if (!value) fail(ec::kInvalidField, field, "must be " + joinedNames(names, " or "));
  return *value;
}

template <typename T, typename Parse>
std::vector<T> requireArray(const json& j, const std::string& path, std::string_view key, Parse parse) {
  const std::string field = child(path, key);
  const json& items = require(j, path, key);
  if (!items.is_array()) fail(ec::kWrongType, field, std::string("must be an array, got ") + items.type_name());
  std::vector<T> out;
  out.reserve(items.size());
  for (std::size_t i = 0; i < items.size(); ++i) out.push_back(parse(items[i], element(field, i)));
  return out;
}

BagMetadataMessage parseBagMetadata(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  BagMetadataMessage m;
  m.scanner = optionalText(j, path, "scanner");
  m.flight = optionalText(j, path, "flight");
  m.scanTimeMs = optionalInt64(j, path, "scanTimeMs");
  if (const json* extra = given(j, "extra")) {
    if (!extra->is_object()) fail(ec::kWrongType, child(path, "extra"), "must be an object");
    m.extra = *extra;
  }
  return m;
}

HoldingMessage parseHolding(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  return HoldingMessage{requireText(j, path, "user"),        requireText(j, path, "role"),
                        requireInt64(j, path, "bag", 1),     requireLevel(j, path),
                        requireInt64(j, path, "assignedMs"), requireInt64(j, path, "leaseExpiresMs")};
}

ScreenerFiguresMessage parseScreenerFigures(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  return ScreenerFiguresMessage{requireText(j, path, "user"),
                                requireLevel(j, path),
                                requireInt64(j, path, "decisions"),
                                requireInt64(j, path, "clear"),
                                requireInt64(j, path, "suspect"),
                                requireInt64(j, path, "totalDurationMs"),
                                requireInt64(j, path, "maxDurationMs")};
}

LevelCountsMessage parseLevelCounts(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  return LevelCountsMessage{requireInt64(j, path, "queued"), requireInt64(j, path, "assigned"),
                            optionalInt64(j, path, "oldestQueuedMs")};
}

ScreenerStatisticsMessage parseScreenerStatistics(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  ScreenerStatisticsMessage row;
  row.user = requireText(j, path, "user");
  row.bags = requireInt64(j, path, "bags");
  row.bagsPerHour = readNumber(require(j, path, "bagsPerHour"), child(path, "bagsPerHour"), kAnyNumber);
  row.medianMsPerBag = requireInt64(j, path, "medianMsPerBag");
  row.p90MsPerBag = requireInt64(j, path, "p90MsPerBag");
  row.level1Decisions = requireInt64(j, path, "level1Decisions");
  row.falseAlarms = requireInt64(j, path, "falseAlarms");
  if (const json* rate = given(j, "falseAlarmRate")) {
    row.falseAlarmRate = readNumber(*rate, child(path, "falseAlarmRate"), kShare);
  }
  row.tipEvents = requireInt64(j, path, "tipEvents");
  row.tipHits = requireInt64(j, path, "tipHits");
  if (const json* rate = given(j, "tipHitRate")) row.tipHitRate = readNumber(*rate, child(path, "tipHitRate"), kShare);
  if (const json* interval = given(j, "tipHitRate95")) {
    row.tipHitRate95 = readNumbers<2>(*interval, child(path, "tipHitRate95"), kShare);
  }
  row.lensBeforeHit = requireInt64(j, path, "lensBeforeHit");
  row.viewedDecisions = requireInt64(j, path, "viewedDecisions");
  row.medianViewedMs = optionalInt64(j, path, "medianViewedMs");
  row.lensDecisions = requireInt64(j, path, "lensDecisions");
  row.candidatesShown = requireInt64(j, path, "candidatesShown");
  row.threatFoundThroughTour = requireInt64(j, path, "threatFoundThroughTour");
  row.briefClears = requireInt64(j, path, "briefClears");
  return row;
}

}  // namespace

json toJson(const BagMetadataMessage& m) {
  json out = json::object();
  if (m.scanner) out["scanner"] = *m.scanner;
  if (m.flight) out["flight"] = *m.flight;
  if (m.scanTimeMs) out["scanTimeMs"] = *m.scanTimeMs;
  if (!m.extra.is_null()) out["extra"] = m.extra;
  return out;
}

json toJson(const HoldingMessage& h) {
  return json{{"user", h.user},
              {"role", h.role},
              {"bag", h.bag},
              {"level", h.level},
              {"assignedMs", h.assignedMs},
              {"leaseExpiresMs", h.leaseExpiresMs}};
}

json toJson(const ScreenerFiguresMessage& f) {
  return json{{"user", f.user},
              {"level", f.level},
              {"decisions", f.decisions},
              {"clear", f.clear},
              {"suspect", f.suspect},
              {"totalDurationMs", f.totalDurationMs},
              {"maxDurationMs", f.maxDurationMs}};
}

json toJson(const LevelCountsMessage& c) {
  return json{{"queued", c.queued}, {"assigned", c.assigned}, {"oldestQueuedMs", nullable(c.oldestQueuedMs)}};
}

json toJson(const BagMessage& bag) {
  json out{{"id", bag.id},
           {"createdMs", bag.createdMs},
           {"source", toString(bag.source)},
           {"fileName", bag.fileName},
           {"format", bag.format},
           {"metadata", toJson(bag.metadata)},
           {"status", toString(bag.status)},
           {"level", bag.level},
           {"queuedMs", bag.queuedMs}};
  if (bag.rejectReason) out["rejectReason"] = *bag.rejectReason;
  if (bag.holder) {
    out["holder"] = json{{"user", bag.holder->user},
                         {"role", bag.holder->role},
                         {"assignedMs", bag.holder->assignedMs},
                         {"leaseExpiresMs", bag.holder->leaseExpiresMs}};
  }
  if (bag.finalVerdict) out["finalVerdict"] = toString(*bag.finalVerdict);
  if (bag.decidedMs) out["decidedMs"] = *bag.decidedMs;
  return out;
}

BagMessage parseBagMessage(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  BagMessage bag;
  bag.id = requireInt64(j, path, "id", 1);
  bag.createdMs = requireInt64(j, path, "createdMs");
  bag.source = requireWord<BagSource>(j, path, "source", kBagSourceNames, parseBagSource);
  bag.fileName = requireText(j, path, "fileName");
  bag.format = requireText(j, path, "format");
  bag.metadata = parseBagMetadata(require(j, path, "metadata"), child(path, "metadata"));
  bag.status = requireWord<BagStatus>(j, path, "status", kBagStatusNames, parseBagStatus);
  bag.level = requireLevel(j, path);
  bag.queuedMs = requireInt64(j, path, "queuedMs");
  bag.rejectReason = optionalText(j, path, "rejectReason");
  if (const json* holder = given(j, "holder")) {
    const std::string at = child(path, "holder");
    expectReplyObject(*holder, at);
    bag.holder = BagHolderMessage{requireText(*holder, at, "user"), requireText(*holder, at, "role"),
                                  requireInt64(*holder, at, "assignedMs"), requireInt64(*holder, at, "leaseExpiresMs")};
  }
  if (given(j, "finalVerdict") != nullptr) {
    bag.finalVerdict = requireWord<ScreeningVerdict>(j, path, "finalVerdict", kVerdictNames, parseVerdict);
  }
  bag.decidedMs = optionalInt64(j, path, "decidedMs");
  return bag;
}

json toJson(const DecisionMessage& d) {
  return json{{"id", d.id},
              {"bag", d.bag},
              {"level", d.level},
              {"user", d.user},
              {"role", d.role},
              {"verdict", toString(d.verdict)},
              {"assignedMs", d.assignedMs},
              {"decidedMs", d.decidedMs},
              {"durationMs", d.durationMs},
              {"marks", array(d.marks)}};
}

DecisionMessage parseDecisionMessage(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  DecisionMessage d;
  d.id = requireInt64(j, path, "id", 1);
  d.bag = requireInt64(j, path, "bag", 1);
  d.level = requireLevel(j, path);
  d.user = requireText(j, path, "user");
  d.role = requireText(j, path, "role");
  d.verdict = requireWord<ScreeningVerdict>(j, path, "verdict", kVerdictNames, parseVerdict);
  d.assignedMs = requireInt64(j, path, "assignedMs");
  d.decidedMs = requireInt64(j, path, "decidedMs");
  d.durationMs = requireInt64(j, path, "durationMs");
  d.marks = requireArray<ScreeningMark>(j, path, "marks", parseScreeningMark);
  return d;
}

json toJson(const LeaseMessage& lease) { return json{{"token", lease.token}, {"expiresMs", lease.expiresMs}}; }

LeaseMessage parseLeaseMessage(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  return LeaseMessage{readString(require(j, path, "token"), child(path, "token"), kMaxLeaseTokenBytes),
                      requireInt64(j, path, "expiresMs")};
}

json toJson(const QueueCountsMessage& c) {
  return json{{"level1", toJson(c.level1)},
              {"level2", toJson(c.level2)},
              {"decidedClear", c.decidedClear},
              {"decidedSuspect", c.decidedSuspect},
              {"rejected", c.rejected}};
}

QueueCountsMessage parseQueueCounts(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  return QueueCountsMessage{parseLevelCounts(require(j, path, "level1"), child(path, "level1")),
                            parseLevelCounts(require(j, path, "level2"), child(path, "level2")),
                            requireInt64(j, path, "decidedClear"), requireInt64(j, path, "decidedSuspect"),
                            requireInt64(j, path, "rejected")};
}

json toJson(const ThreatResultMessage& r) {
  const auto point = [](const std::array<double, 3>& p) { return json::array({p[0], p[1], p[2]}); };
  json outline = json::array();
  for (const auto& corner : r.outlineMm) outline.push_back(point(corner));
  return json{{"threat", r.threat},
              {"title", r.title},
              {"hit", r.hit},
              {"centerMm", point(r.centerMm)},
              {"radiusMm", r.radiusMm},
              {"pointMm", point(r.pointMm)},
              {"outlineMm", std::move(outline)},
              {"nearestMark", nullable(r.nearestMark)},
              {"nearestMarkMm", r.nearestMarkMm ? json(*r.nearestMarkMm) : json(nullptr)},
              {"hitMarginMm", r.hitMarginMm},
              {"message", r.message}};
}

ThreatResultMessage parseThreatResult(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  ThreatResultMessage r;
  r.threat = requireText(j, path, "threat");
  r.title = requireText(j, path, "title");
  r.hit = requireBool(j, path, "hit");
  r.centerMm = readNumbers<3>(require(j, path, "centerMm"), child(path, "centerMm"), kAnyNumber);
  r.radiusMm = readNumber(require(j, path, "radiusMm"), child(path, "radiusMm"), Range{0, kAnyNumber.hi});
  r.pointMm = readNumbers<3>(require(j, path, "pointMm"), child(path, "pointMm"), kAnyNumber);
  const json& outline = require(j, path, "outlineMm");
  const std::string outlinePath = child(path, "outlineMm");
  if (!outline.is_array() || outline.size() != r.outlineMm.size()) {
    fail(ec::kInvalidField, outlinePath, "must be an array of 8 points");
  }
  for (std::size_t i = 0; i < r.outlineMm.size(); ++i) {
    r.outlineMm[i] = readNumbers<3>(outline[i], element(outlinePath, i), kAnyNumber);
  }
  r.nearestMark = optionalInt64(j, path, "nearestMark");
  if (const json* distance = given(j, "nearestMarkMm")) {
    r.nearestMarkMm = readNumber(*distance, child(path, "nearestMarkMm"), Range{0, kAnyNumber.hi});
  }
  if (r.nearestMark.has_value() != r.nearestMarkMm.has_value()) {
    fail(ec::kInvalidField, child(path, "nearestMark"), "and nearestMarkMm are both null or both given");
  }
  r.hitMarginMm = readNumber(require(j, path, "hitMarginMm"), child(path, "hitMarginMm"), Range{0, kAnyNumber.hi});
  r.message = requireText(j, path, "message");
  return r;
}

json toJson(const AuditRecordMessage& r) {
  return json{{"seq", r.seq},
              {"timeMs", r.timeMs},
              {"time", r.time},
              {"user", r.user},
              {"role", r.role},
              {"bag", nullable(r.bag)},
              {"action", r.action},
              {"payload", r.payload},
              {"prevHash", r.prevHash},
              {"hash", r.hash}};
}

AuditRecordMessage parseAuditRecord(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  AuditRecordMessage r;
  r.seq = requireInt64(j, path, "seq", 1);
  r.timeMs = requireInt64(j, path, "timeMs");
  r.time = requireText(j, path, "time");
  r.user = requireText(j, path, "user");
  r.role = requireText(j, path, "role");
  r.bag = optionalInt64(j, path, "bag");
  r.action = requireText(j, path, "action");
  r.payload = require(j, path, "payload");
  r.prevHash = requireText(j, path, "prevHash");
  r.hash = requireText(j, path, "hash");
  return r;
}

json toJson(const NextBagReply& reply) {
  if (!reply.bag) return json{{"bag", nullptr}, {"queues", toJson(reply.queues)}};
  json out{{"bag", toJson(*reply.bag)},
           {"volume", reply.volume},
           {"lease", toJson(reply.lease)},
           {"resumed", reply.resumed},
           {"queues", toJson(reply.queues)}};
  if (!reply.alarms.empty()) out["alarms"] = array(reply.alarms);
  return out;
}

NextBagReply parseNextBagReply(const json& j) {
  expectReplyObject(j, "");
  NextBagReply reply;
  reply.queues = parseQueueCounts(require(j, "", "queues"), "queues");
  const json& bag = require(j, "", "bag");
  if (bag.is_null()) return reply;
  reply.bag = parseBagMessage(bag, "bag");
  reply.volume = requireText(j, "", "volume");
  reply.lease = parseLeaseMessage(require(j, "", "lease"), "lease");
  reply.resumed = requireBool(j, "", "resumed");
  if (given(j, "alarms") != nullptr) reply.alarms = requireArray<AlarmMessage>(j, "", "alarms", parseAlarmMessage);
  return reply;
}

json toJson(const DecisionReply& reply) {
  const json bag = reply.bag ? toJson(*reply.bag) : json(nullptr);
  if (reply.tip) {
    return json{
        {"tip", toJson(*reply.tip)}, {"rescreen", true}, {"leaseExpiresMs", reply.leaseExpiresMs}, {"bag", bag}};
  }
  return json{{"decision", reply.decision ? toJson(*reply.decision) : json(nullptr)}, {"bag", bag}};
}

DecisionReply parseDecisionReply(const json& j) {
  expectReplyObject(j, "");
  DecisionReply reply;
  if (const json* bag = given(j, "bag")) reply.bag = parseBagMessage(*bag, "bag");
  if (const json* tip = given(j, "tip")) {
    reply.tip = parseThreatResult(*tip, "tip");
    reply.leaseExpiresMs = requireInt64(j, "", "leaseExpiresMs");
    return reply;
  }
  reply.decision = parseDecisionMessage(require(j, "", "decision"), "decision");
  if (!reply.bag) fail(ec::kMissingField, "bag", "is required with a decision");
  return reply;
}

json toJson(const LeaseRenewalReply& reply) { return json{{"bag", reply.bag}, {"expiresMs", reply.expiresMs}}; }

LeaseRenewalReply parseLeaseRenewalReply(const json& j) {
  expectReplyObject(j, "");
  return LeaseRenewalReply{requireInt64(j, "", "bag", 1), requireInt64(j, "", "expiresMs")};
}

json toJson(const QueueSummaryReply& reply) {
  return json{{"queues", toJson(reply.queues)}, {"bags", array(reply.bags)}, {"nextAfter", nullable(reply.nextAfter)}};
}

QueueSummaryReply parseQueueSummaryReply(const json& j) {
  expectReplyObject(j, "");
  return QueueSummaryReply{parseQueueCounts(require(j, "", "queues"), "queues"),
                           requireArray<BagMessage>(j, "", "bags", parseBagMessage), optionalInt64(j, "", "nextAfter")};
}

json toJson(const BagHistoryReply& reply) {
  return json{{"bag", toJson(reply.bag)},
              {"decisions", array(reply.decisions)},
              {"audit", array(reply.audit)},
              {"auditTruncated", reply.auditTruncated}};
}

BagHistoryReply parseBagHistoryReply(const json& j) {
  expectReplyObject(j, "");
  return BagHistoryReply{parseBagMessage(require(j, "", "bag"), "bag"),
                         requireArray<DecisionMessage>(j, "", "decisions", parseDecisionMessage),
                         requireArray<AuditRecordMessage>(j, "", "audit", parseAuditRecord),
                         requireBool(j, "", "auditTruncated")};
}

json toJson(const AuditPageReply& reply) {
  return json{{"records", array(reply.records)}, {"nextAfter", nullable(reply.nextAfter)}};
}

AuditPageReply parseAuditPageReply(const json& j) {
  expectReplyObject(j, "");
  return AuditPageReply{requireArray<AuditRecordMessage>(j, "", "records", parseAuditRecord),
                        optionalInt64(j, "", "nextAfter")};
}

json toJson(const ScreenersReply& reply) {
  return json{{"holdings", array(reply.holdings)},
              {"figures", array(reply.figures)},
              {"decisions", array(reply.decisions)},
              {"queues", toJson(reply.queues)},
              {"fromMs", reply.fromMs},
              {"toMs", reply.toMs}};
}

ScreenersReply parseScreenersReply(const json& j) {
  expectReplyObject(j, "");
  return ScreenersReply{requireArray<HoldingMessage>(j, "", "holdings", parseHolding),
                        requireArray<ScreenerFiguresMessage>(j, "", "figures", parseScreenerFigures),
                        requireArray<DecisionMessage>(j, "", "decisions", parseDecisionMessage),
                        parseQueueCounts(require(j, "", "queues"), "queues"),
                        requireInt64(j, "", "fromMs"),
                        requireInt64(j, "", "toMs")};
}

json toJson(const ScreenerStatisticsMessage& row) {
  const auto rate = [](const std::optional<double>& value) { return value ? json(*value) : json(nullptr); };
  return json{{"user", row.user},
              {"bags", row.bags},
              {"bagsPerHour", row.bagsPerHour},
              {"medianMsPerBag", row.medianMsPerBag},
              {"p90MsPerBag", row.p90MsPerBag},
              {"level1Decisions", row.level1Decisions},
              {"falseAlarms", row.falseAlarms},
              {"falseAlarmRate", rate(row.falseAlarmRate)},
              {"tipEvents", row.tipEvents},
              {"tipHits", row.tipHits},
              {"tipHitRate", rate(row.tipHitRate)},
              {"tipHitRate95", row.tipHitRate95 ? json::array({(*row.tipHitRate95)[0], (*row.tipHitRate95)[1]})
                                                : json(nullptr)},
              {"lensBeforeHit", row.lensBeforeHit},
              {"viewedDecisions", row.viewedDecisions},
              {"medianViewedMs", nullable(row.medianViewedMs)},
              {"lensDecisions", row.lensDecisions},
              {"candidatesShown", row.candidatesShown},
              {"threatFoundThroughTour", row.threatFoundThroughTour},
              {"briefClears", row.briefClears}};
}

json toJson(const StatisticsReply& reply) {
  return json{{"fromMs", reply.fromMs},
              {"toMs", reply.toMs},
              {"screeners", array(reply.screeners)},
              {"truncated", reply.truncated}};
}

StatisticsReply parseStatisticsReply(const json& j) {
  expectReplyObject(j, "");
  return StatisticsReply{requireInt64(j, "", "fromMs"), requireInt64(j, "", "toMs"),
                         requireArray<ScreenerStatisticsMessage>(j, "", "screeners", parseScreenerStatistics),
                         requireBool(j, "", "truncated")};
}

json toSessionJson(const NextBagReply& reply, std::uint64_t commandId) {
  json out{{"type", kBagReplyType}, {"id", commandId}, {"queues", toJson(reply.queues)}};
  if (!reply.bag) {
    out["bag"] = nullptr;
    return out;
  }
  out["bag"] = toJson(*reply.bag);
  out["volume"] = reply.volume;
  out["leaseExpiresMs"] = reply.lease.expiresMs;
  out["resumed"] = reply.resumed;
  if (!reply.alarms.empty()) out["alarms"] = array(reply.alarms);
  return out;
}

json toSessionJson(const DecisionReply& reply, std::uint64_t commandId) {
  json out = toJson(reply);
  out["type"] = kDecidedReplyType;
  out["id"] = commandId;
  return out;
}

json toSessionJson(const AlarmAnswerReply& reply, std::uint64_t commandId) {
  json out = toJson(reply);
  out["type"] = kAlarmReplyType;
  out["id"] = commandId;
  return out;
}

json toSessionJson(const CandidateOutcomeReply& reply, std::uint64_t commandId) {
  json out{{"type", kCandidateOutcomeReplyType},
           {"id", commandId},
           {"bag", reply.bag},
           {"index", reply.index},
           {"outcome", toString(reply.outcome)}};
  if (reply.mark) out["mark"] = toJson(*reply.mark);
  return out;
}

CandidateOutcomeReply parseCandidateOutcomeReply(const json& j) {
  expectObject(j, "", {"type", "id", "bag", "index", "outcome", "mark"});
  if (require(j, "", "type") != kCandidateOutcomeReplyType) {
    fail(ec::kInvalidField, "type", "must be " + std::string(kCandidateOutcomeReplyType));
  }
  readUnsigned(require(j, "", "id"), "id", kMaxSafeInteger);
  CandidateOutcomeReply reply;
  reply.bag = requireInt64(j, "", "bag");
  reply.index = readInteger(require(j, "", "index"), "index", 1, kMaxCandidateIndex);
  const auto outcome = parseCandidateOutcome(readString(require(j, "", "outcome"), "outcome", kMaxScreeningWordBytes));
  if (!outcome) fail(ec::kInvalidField, "outcome", "must be " + joinedNames(kCandidateOutcomeNames, " or "));
  reply.outcome = *outcome;
  if (const json* mark = find(j, "mark"); mark != nullptr) reply.mark = parseScreeningMark(*mark, "mark");
  if (reply.mark.has_value() != (reply.outcome == CandidateOutcome::kMarked)) {
    fail(ec::kInvalidField, "mark", "comes with the outcome marked, and only with it");
  }
  return reply;
}

json toJson(const AlarmAnswerMessage& a) {
  return json{{"answer", toString(a.answer)}, {"user", a.user}, {"level", a.level}, {"timeMs", a.timeMs}};
}

json toJson(const AlarmMessage& a) {
  return json{{"id", a.id},
              {"pto", a.pto},
              {"report", a.report},
              {"category", a.category},
              {"description", a.description},
              {"probability", a.probability ? json(*a.probability) : json(nullptr)},
              {"boxMinMm", json::array({a.boxMinMm[0], a.boxMinMm[1], a.boxMinMm[2]})},
              {"boxMaxMm", json::array({a.boxMaxMm[0], a.boxMaxMm[1], a.boxMaxMm[2]})},
              {"answer", a.answer ? toJson(*a.answer) : json(nullptr)},
              {"source", a.source}};
}

AlarmMessage parseAlarmMessage(const json& j, const std::string& path) {
  expectReplyObject(j, path);
  AlarmMessage a;
  a.id = requireInt64(j, path, "id", 1);
  a.pto = requireInt64(j, path, "pto");
  a.report = requireText(j, path, "report");
  a.category = requireText(j, path, "category");
  a.description = requireText(j, path, "description");
  if (const json* p = given(j, "probability")) a.probability = readNumber(*p, child(path, "probability"), kShare);
  a.boxMinMm = readNumbers<3>(require(j, path, "boxMinMm"), child(path, "boxMinMm"), kAnyNumber);
  a.boxMaxMm = readNumbers<3>(require(j, path, "boxMaxMm"), child(path, "boxMaxMm"), kAnyNumber);
  if (const json* answer = given(j, "answer")) {
    const std::string at = child(path, "answer");
    expectReplyObject(*answer, at);
    a.answer = AlarmAnswerMessage{requireWord<AlarmAnswer>(*answer, at, "answer", kAlarmAnswerNames, parseAlarmAnswer),
                                  requireText(*answer, at, "user"), requireLevel(*answer, at),
                                  requireInt64(*answer, at, "timeMs")};
  }
  if (const auto source = optionalText(j, path, "source")) a.source = *source;
  return a;
}

json toJson(const ScannerReportMessage& r) {
  return json{{"fileName", r.fileName},
              {"sopInstanceUid", r.sopInstanceUid},
              {"algorithm", r.algorithm},
              {"alarmDecision", r.alarmDecision},
              {"threats", r.threats},
              {"alarms", r.alarms},
              {"error", r.error ? json(*r.error) : json(nullptr)},
              {"source", r.source}};
}

json toJson(const BagAlarmsReply& reply) {
  return json{{"bag", reply.bag}, {"reports", array(reply.reports)}, {"alarms", array(reply.alarms)}, {"open", reply.open}};
}

BagAlarmsReply parseBagAlarmsReply(const json& j) {
  expectReplyObject(j, "");
  BagAlarmsReply reply;
  reply.bag = requireInt64(j, "", "bag", 1);
  reply.reports = requireArray<ScannerReportMessage>(j, "", "reports", [](const json& r, const std::string& path) {
    expectReplyObject(r, path);
    return ScannerReportMessage{requireText(r, path, "fileName"),        requireText(r, path, "sopInstanceUid"),
                                requireText(r, path, "algorithm"),
                                requireText(r, path, "alarmDecision"), requireInt64(r, path, "threats"),
                                requireInt64(r, path, "alarms"),     optionalText(r, path, "error"),
                                optionalText(r, path, "source").value_or("scanner")};
  });
  reply.alarms = requireArray<AlarmMessage>(j, "", "alarms", parseAlarmMessage);
  reply.open = requireInt64(j, "", "open");
  return reply;
}

json toJson(const AlarmAnswerReply& reply) {
  return json{{"bag", reply.bag}, {"alarm", toJson(reply.alarm)}, {"open", reply.open}};
}

AlarmAnswerReply parseAlarmAnswerReply(const json& j) {
  expectReplyObject(j, "");
  return AlarmAnswerReply{requireInt64(j, "", "bag", 1), parseAlarmMessage(require(j, "", "alarm"), "alarm"),
                          requireInt64(j, "", "open")};
}

json toJson(const ReportReceiptReply& reply) {
  json reports = json::array();
  for (const ReportReceiptMessage& r : reply.reports) {
    reports.push_back(json{{"fileName", r.fileName},
                           {"sopInstanceUid", r.sopInstanceUid},
                           {"studyInstanceUid", r.studyInstanceUid},
                           {"status", r.attached ? "attached" : "waiting"},
                           {"bag", nullable(r.bag)},
                           {"waitUntilMs", nullable(r.waitUntilMs)}});
  }
  return json{{"reports", reports}};
}

ReportReceiptReply parseReportReceiptReply(const json& j) {
  expectReplyObject(j, "");
  ReportReceiptReply reply;
  reply.reports = requireArray<ReportReceiptMessage>(j, "", "reports", [](const json& r, const std::string& path) {
    expectReplyObject(r, path);
    ReportReceiptMessage m;
    m.fileName = requireText(r, path, "fileName");
    m.sopInstanceUid = requireText(r, path, "sopInstanceUid");
    m.studyInstanceUid = requireText(r, path, "studyInstanceUid");
    const std::string status = requireText(r, path, "status");
    if (status != "attached" && status != "waiting") fail(ec::kInvalidField, child(path, "status"), "must be attached or waiting");
    m.attached = status == "attached";
    m.bag = optionalInt64(r, path, "bag");
    m.waitUntilMs = optionalInt64(r, path, "waitUntilMs");
    return m;
  });
  return reply;
}

}  // namespace unveil::protocol

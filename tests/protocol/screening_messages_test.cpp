// The screening messages: every reply written and read back to the same value, the readers' errors naming the
// field, the replies documented in PROTOCOL.md section 6 read and written back as they stand, and the vocabulary's
// spellings.
#include "protocol/screening_messages.h"

#include <gtest/gtest.h>

#include <array>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "protocol/errors.h"
#include "protocol/json_guard.h"

namespace unveil::protocol {
namespace {

using nlohmann::json;

BagMessage decidedBag() {
  BagMessage bag;
  bag.id = 17;
  bag.createdMs = 1'797'240'605'000;
  bag.source = BagSource::kUpload;
  bag.fileName = "bag-0417.nrrd";
  bag.format = "nrrd";
  bag.metadata = BagMetadataMessage{"CT-80DR", "LH 454", 1'797'240'600'000, json{{"belt", 3}}};
  bag.status = BagStatus::kDecided;
  bag.level = 2;
  bag.queuedMs = 1'797'240'606'000;
  bag.finalVerdict = ScreeningVerdict::kSuspect;
  bag.decidedMs = 1'797'240'900'000;
  return bag;
}

BagMessage heldBag() {
  BagMessage bag;
  bag.id = 18;
  bag.fileName = "bag-0418.nrrd";
  bag.format = "nrrd";
  bag.status = BagStatus::kAssigned;
  bag.holder = BagHolderMessage{"sam", "screener", 1'797'240'610'000, 1'797'240'730'000};
  return bag;
}

DecisionMessage suspectDecision() {
  DecisionMessage d;
  d.id = 9;
  d.bag = 17;
  d.user = "sam";
  d.role = "screener";
  d.verdict = ScreeningVerdict::kSuspect;
  d.assignedMs = 1'797'240'610'000;
  d.decidedMs = 1'797'240'731'000;
  d.durationMs = 121'000;
  d.marks = {ScreeningMark{{212.5, 140.0, 96.0}, MarkLabel::kIed, "under the laptop"},
             ScreeningMark{{-1.0 / 3, 0.0, kMaxMarkCoordinateMm}, std::nullopt, std::nullopt}};
  return d;
}

QueueCountsMessage counts() {
  return QueueCountsMessage{{3, 1, 1'797'240'606'000}, {0, 0, std::nullopt}, 12, 2, 1};
}

AuditRecordMessage record(std::int64_t seq, std::optional<std::int64_t> bag, json payload) {
  return AuditRecordMessage{seq, 1'797'240'731'000, "2026-12-14T09:32:11.000Z", "sam", "screener", bag,
                            "bag.decided", std::move(payload), std::string(64, '9'), std::string(64, '1')};
}

NextBagReply emptyQueues() {
  NextBagReply reply;
  reply.queues = counts();
  return reply;
}

ScreenerStatisticsMessage statistics(const std::string& user, std::optional<double> tipHitRate = std::nullopt) {
  ScreenerStatisticsMessage row;
  row.user = user;
  row.tipHitRate = tipHitRate;
  return row;
}

template <typename Message, typename Read>
void expectRoundTrip(const Message& message, Read read) {
  const json written = toJson(message);
  EXPECT_EQ(read(written), message) << written.dump();
  // Through text, as a client receives it.
  EXPECT_EQ(read(json::parse(written.dump())), message) << written.dump();
}

ThreatResultMessage threatResult() {
  ThreatResultMessage r;
  r.threat = "ceramic-knife";
  r.title = "Ceramic knife";
  r.hit = true;
  r.centerMm = {212.5, 140.0, 96.0};
  r.radiusMm = 92.0;
  r.pointMm = {208.5, 141.5, 95.0};
  for (int i = 0; i < 8; ++i) {
    r.outlineMm[static_cast<std::size_t>(i)] = {(i & 1) ? 300.0 : 120.0, (i & 2) ? 150.0 : 130.0, (i & 4) ? 110.0 : 80.0};
  }
  r.nearestMark = 1;
  r.nearestMarkMm = 4.5;
  r.hitMarginMm = 20;
  r.message = "TIP: Ceramic knife was projected at (212, 140, 96) mm. Mark 2 lay 4.5 mm from it: a hit.";
  return r;
}

TEST(ScreeningMessages, RepliesReadBackAsWritten) {
  NextBagReply next;
  next.bag = heldBag();
  next.volume = "bag-18";
  next.lease = LeaseMessage{"5b1c0e6f2a9d43e8b7c1d0a4f3e2b1c0", 1'797'240'730'000};
  next.resumed = true;
  next.queues = counts();
  expectRoundTrip(next, parseNextBagReply);
  expectRoundTrip(emptyQueues(), parseNextBagReply);

  DecisionReply decided;
  decided.decision = suspectDecision();
  decided.bag = decidedBag();
  expectRoundTrip(decided, parseDecisionReply);
  DecisionReply rescreen;
  rescreen.tip = threatResult();
  rescreen.leaseExpiresMs = 1'797'240'851'000;
  rescreen.bag = heldBag();
  expectRoundTrip(rescreen, parseDecisionReply);
  rescreen.bag.reset();
  expectRoundTrip(rescreen, parseDecisionReply);
  // A clear verdict: no mark to measure.
  rescreen.tip->hit = false;
  rescreen.tip->nearestMark.reset();
  rescreen.tip->nearestMarkMm.reset();
  expectRoundTrip(rescreen, parseDecisionReply);

  expectRoundTrip(LeaseRenewalReply{18, 1'797'240'851'000}, parseLeaseRenewalReply);
  expectRoundTrip(QueueSummaryReply{counts(), {decidedBag(), heldBag()}, 18}, parseQueueSummaryReply);
  expectRoundTrip(QueueSummaryReply{counts(), {}, std::nullopt}, parseQueueSummaryReply);
  expectRoundTrip(BagHistoryReply{decidedBag(),
                                  {suspectDecision()},
                                  {record(41, 17, json{{"level", 1}}), record(42, std::nullopt, "not JSON")},
                                  true},
                  parseBagHistoryReply);
  expectRoundTrip(AuditPageReply{{record(42, 17, json::object())}, 42}, parseAuditPageReply);
  expectRoundTrip(ScreenersReply{{HoldingMessage{"sam", "screener", 18, 1, 1'797'240'610'000, 1'797'240'730'000}},
                                 {ScreenerFiguresMessage{"sam", 1, 5, 4, 1, 600'000, 240'000}},
                                 {suspectDecision()},
                                 counts(),
                                 1'797'154'331'000,
                                 1'797'240'731'000},
                  parseScreenersReply);

  const ScreenerStatisticsMessage sam{"sam", 5, 12.5, 90'000, 240'000, 4, 1, 0.25, 3, 2, 2.0 / 3,
                                      std::array<double, 2>{0.2077, 0.9385}, 1, 5, 41'000, 3, 1, 6, 1};
  const ScreenerStatisticsMessage sue{"sue", 0, 0.0, 0, 0, 0, 0, std::nullopt, 0, 0, std::nullopt, std::nullopt, 0};
  expectRoundTrip(StatisticsReply{1'797'154'331'000, 1'797'240'731'000, {sam, sue}, false}, parseStatisticsReply);
}

// What the writers leave out, and the kinds of numbers they write (the CSV of the statistics prints them as JSON).
TEST(ScreeningMessages, WritersLeaveOutWhatIsAbsent) {
  const json empty = toJson(emptyQueues());
  EXPECT_EQ(empty, (json{{"bag", nullptr}, {"queues", toJson(counts())}}));
  const json held = toJson(heldBag());
  for (const char* key : {"rejectReason", "finalVerdict", "decidedMs"}) EXPECT_FALSE(held.contains(key)) << key;
  EXPECT_EQ(held["metadata"], json::object());
  EXPECT_EQ(held["holder"]["role"], "screener");
  EXPECT_EQ(toJson(counts())["level2"]["oldestQueuedMs"], nullptr);
  const json bare = toJson(ScreeningMark{{1, 2, 3}, std::nullopt, std::nullopt});
  EXPECT_EQ(bare, (json{{"pointMm", {1.0, 2.0, 3.0}}}));
  const json row = toJson(statistics("sue"));
  EXPECT_TRUE(row["bagsPerHour"].is_number_float());
  EXPECT_EQ(row["bagsPerHour"].dump(), "0.0");
  EXPECT_TRUE(row["bags"].is_number_integer());
  for (const char* key : {"falseAlarmRate", "tipHitRate", "tipHitRate95", "medianViewedMs"}) {
    EXPECT_TRUE(row[key].is_null()) << key;
  }
  DecisionReply rescreen;
  rescreen.tip = ThreatResultMessage{};
  const json tip = toJson(rescreen);
  EXPECT_EQ(tip["rescreen"], true);
  EXPECT_TRUE(tip["bag"].is_null());
  EXPECT_FALSE(tip.contains("decision"));
}

void expectRefused(const std::function<void()>& read, const std::string& field, std::string_view code) {
  try {
    read();
    ADD_FAILURE() << "accepted; expected a refusal at " << field;
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.field(), field) << e.what();
    EXPECT_EQ(e.code(), code) << e.what();
  }
}

TEST(ScreeningMessages, ReadersNameTheBadField) {
  json history = toJson(BagHistoryReply{decidedBag(), {suspectDecision()}, {}, false});
  history["decisions"][0]["verdict"] = "maybe";
  expectRefused([&] { parseBagHistoryReply(history); }, "decisions[0].verdict", error_code::kInvalidField);
  history["decisions"][0]["verdict"] = "suspect";
  history["decisions"][0]["marks"][1]["label"] = "spoon";
  expectRefused([&] { parseBagHistoryReply(history); }, "decisions[0].marks[1].label", error_code::kInvalidField);

  json bag = toJson(decidedBag());
  bag["status"] = "lost";
  expectRefused([&] { parseBagMessage(bag); }, "status", error_code::kInvalidField);
  bag = toJson(decidedBag());
  bag["id"] = 0;
  expectRefused([&] { parseBagMessage(bag); }, "id", error_code::kOutOfRange);
  bag = toJson(decidedBag());
  bag["level"] = 3;
  expectRefused([&] { parseBagMessage(bag); }, "level", error_code::kOutOfRange);
  bag = toJson(decidedBag());
  bag["createdMs"] = "yesterday";
  expectRefused([&] { parseBagMessage(bag); }, "createdMs", error_code::kWrongType);
  bag = toJson(decidedBag());
  bag["metadata"]["extra"] = json::array();
  expectRefused([&] { parseBagMessage(bag); }, "metadata.extra", error_code::kWrongType);
  bag = toJson(decidedBag());
  bag.erase("fileName");
  expectRefused([&] { parseBagMessage(bag); }, "fileName", error_code::kMissingField);

  const LeaseMessage longToken{std::string(kMaxLeaseTokenBytes + 1, 'a'), 1};
  const json next = toJson(NextBagReply{heldBag(), "bag-18", longToken, false, counts(), {}});
  expectRefused([&] { parseNextBagReply(next); }, "lease.token", error_code::kOutOfRange);
  json queues = toJson(counts());
  queues["level1"]["queued"] = -1;
  expectRefused([&] { parseQueueCounts(queues); }, "level1.queued", error_code::kOutOfRange);
  json decided = toJson(DecisionReply{suspectDecision(), std::nullopt, 0, std::nullopt});
  expectRefused([&] { parseDecisionReply(decided); }, "bag", error_code::kMissingField);
  DecisionReply scored;
  scored.tip = threatResult();
  json tip = toJson(scored);
  tip["tip"]["outlineMm"].erase(7);
  expectRefused([&] { parseDecisionReply(tip); }, "tip.outlineMm", error_code::kInvalidField);
  tip = toJson(scored);
  tip["tip"]["outlineMm"][3][2] = "high";
  expectRefused([&] { parseDecisionReply(tip); }, "tip.outlineMm[3][2]", error_code::kWrongType);
  tip = toJson(scored);
  tip["tip"]["nearestMarkMm"] = nullptr;
  expectRefused([&] { parseDecisionReply(tip); }, "tip.nearestMark", error_code::kInvalidField);
  tip = toJson(scored);
  tip["tip"]["nearestMarkMm"] = -1;
  expectRefused([&] { parseDecisionReply(tip); }, "tip.nearestMarkMm", error_code::kOutOfRange);
  json stats = toJson(StatisticsReply{0, 1, {statistics("sam", 1.5)}, false});
  expectRefused([&] { parseStatisticsReply(stats); }, "screeners[0].tipHitRate", error_code::kOutOfRange);

  // Keys a later server adds are left alone.
  bag = toJson(decidedBag());
  bag["shelf"] = "B3";
  EXPECT_EQ(parseBagMessage(bag), decidedBag());
}

TEST(ScreeningMessages, LeaseRenewalRequest) {
  const LeaseRenewalRequest request{"5b1c0e6f2a9d43e8b7c1d0a4f3e2b1c0"};
  EXPECT_EQ(parseLeaseRenewalRequest(toJson(request)), request);
  expectRefused([] { parseLeaseRenewalRequest(json::object()); }, "leaseToken", error_code::kMissingField);
  expectRefused([] { parseLeaseRenewalRequest({{"leaseToken", ""}}); }, "leaseToken", error_code::kOutOfRange);
  expectRefused([] { parseLeaseRenewalRequest({{"leaseToken", std::string(kMaxLeaseTokenBytes + 1, 'a')}}); },
                "leaseToken", error_code::kOutOfRange);
  expectRefused([] { parseLeaseRenewalRequest({{"leaseToken", "a"}, {"renew", true}}); }, "renew",
                error_code::kUnknownField);
}

TEST(ScreeningMessages, DecisionRequestWritesWhatItParses) {
  DecisionRequest request;
  request.leaseToken = "5b1c0e6f2a9d43e8b7c1d0a4f3e2b1c0";
  request.verdict = ScreeningVerdict::kSuspect;
  request.marks = suspectDecision().marks;
  EXPECT_EQ(parseDecisionRequest(toJson(request), true), request);
  EXPECT_EQ(parseNextBagRequest(toJson(NextBagRequest{2, std::nullopt})), (NextBagRequest{2, std::nullopt}));
}

TEST(ScreeningMessages, ANamedBagIsALevel2BagIdInRange) {
  const NextBagRequest named{2, 9'007'199'254'740'991};
  EXPECT_EQ(parseNextBagRequest(toJson(named)), named);
  EXPECT_EQ(toJson(named)["bagId"], 9'007'199'254'740'991);
  EXPECT_FALSE(toJson(NextBagRequest{2, std::nullopt}).contains("bagId"));
  EXPECT_EQ(parseNextBagRequest({{"level", 2}, {"bagId", nullptr}}), (NextBagRequest{2, std::nullopt}));
  const BagCommand command{7, named};
  EXPECT_EQ(std::get<NextBagRequest>(parseBagCommand(toJson(command))->body), named);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bagId", 0}}); }, "bagId", error_code::kOutOfRange);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bagId", -1}}); }, "bagId", error_code::kOutOfRange);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bagId", 9'007'199'254'740'992}}); }, "bagId",
                error_code::kOutOfRange);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bagId", "3"}}); }, "bagId", error_code::kWrongType);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bagId", 3.5}}); }, "bagId", error_code::kWrongType);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bagId", true}}); }, "bagId", error_code::kWrongType);
  expectRefused([] { parseNextBagRequest({{"bagId", 3}}); }, "bagId", error_code::kInvalidField);
  expectRefused([] { parseNextBagRequest({{"level", 1}, {"bagId", 3}}); }, "bagId", error_code::kInvalidField);
  expectRefused([] { parseNextBagRequest({{"level", 2}, {"bag", 3}}); }, "bag", error_code::kUnknownField);
}

TEST(ScreeningVocabulary, EverySpellingReadsBackAndOthersDoNot) {
  for (std::size_t i = 0; i < kMarkLabelNames.size(); ++i) {
    const auto label = static_cast<MarkLabel>(i);
    EXPECT_EQ(parseMarkLabel(toString(label)), label);
  }
  for (std::size_t i = 0; i < kVerdictNames.size(); ++i) {
    EXPECT_EQ(parseVerdict(toString(static_cast<ScreeningVerdict>(i))), static_cast<ScreeningVerdict>(i));
  }
  for (std::size_t i = 0; i < kBagStatusNames.size(); ++i) {
    EXPECT_EQ(parseBagStatus(toString(static_cast<BagStatus>(i))), static_cast<BagStatus>(i));
  }
  for (std::size_t i = 0; i < kBagSourceNames.size(); ++i) {
    EXPECT_EQ(parseBagSource(toString(static_cast<BagSource>(i))), static_cast<BagSource>(i));
  }
  EXPECT_EQ(toString(static_cast<MarkLabel>(kMarkLabelNames.size())), "unknown");
  EXPECT_FALSE(parseMarkLabel("unknown"));
  EXPECT_FALSE(parseMarkLabel("Knife"));
  EXPECT_FALSE(parseVerdict(""));
  EXPECT_EQ(joinedNames(kMarkLabelNames), "knife, gun, ied, liquid, other");
  EXPECT_EQ(joinedNames(kBagStatusNames, " or "), "queued, assigned, decided or rejected");
  EXPECT_EQ(kMaxLeaseMs, kMaxLeaseS * 1000);
}

// The JSON examples of section 6 that are REST replies, by the keys that tell them apart.
std::vector<json> documentedReplies(std::initializer_list<const char*> keys) {
  std::ifstream in(std::string(UNVEIL_SOURCE_DIR) + "/protocol/PROTOCOL.md");
  std::vector<json> out;
  bool inScreening = false;
  std::string block;
  bool open = false;
  for (std::string line; std::getline(in, line);) {
    if (line.starts_with("## ")) inScreening = line.starts_with("## 6.");
    if (!inScreening) continue;
    if (line.starts_with("```")) {
      if (open) {
        const json j = json::parse(block, nullptr, false);
        bool all = j.is_object() && !j.contains("type");
        for (const char* key : keys) all = all && j.contains(key);
        if (all) out.push_back(j);
      }
      open = !open && line.starts_with("```json");
      block.clear();
      continue;
    }
    if (open) block += line + "\n";
  }
  return out;
}

AlarmMessage confirmedAlarm() {
  AlarmMessage a;
  a.id = 1;
  a.pto = 3;
  a.report = "1.2.826.0.1.3680043.10.1001.9";
  a.category = "EXPLOSIVE";
  a.description = "sheet explosive";
  a.probability = 0.8;
  a.boxMinMm = {120, 96, 40};
  a.boxMaxMm = {180, 130, 52.5};
  a.answer = AlarmAnswerMessage{AlarmAnswer::kConfirmed, "sam", 1, 1'797'240'700'000};
  return a;
}

TEST(ScreeningMessages, AlarmsReadBackAsWrittenAndTheirRequestsAreStrict) {
  AlarmMessage open = confirmedAlarm();
  open.id = 2;
  open.probability.reset();
  open.answer.reset();
  BagAlarmsReply alarms{17, {ScannerReportMessage{"tdr.dcs", "1.2.3", "atr 1", "ALARM", 3, 2, std::nullopt},
                             ScannerReportMessage{"bad.dcs", "", "", "", 0, 0, std::string("region outside the scan")}},
                        {confirmedAlarm(), open}, 1};
  EXPECT_EQ(parseBagAlarmsReply(toJson(alarms)), alarms);
  EXPECT_TRUE(toJson(alarms)["alarms"][1]["answer"].is_null());
  const AlarmAnswerReply answered{17, confirmedAlarm(), 0};
  EXPECT_EQ(parseAlarmAnswerReply(toJson(answered)), answered);
  const json session = toSessionJson(answered, 32);
  EXPECT_EQ(session["type"], "alarm");
  EXPECT_EQ(session["id"], 32);
  ReportReceiptReply receipts{{ReportReceiptMessage{"tdr.dcs", "1.2.3", "1.2.4", false, std::nullopt, 1'797'240'800'000},
                               ReportReceiptMessage{"tdr2.dcs", "1.2.5", "", true, 17, std::nullopt}}};
  EXPECT_EQ(parseReportReceiptReply(toJson(receipts)), receipts);
  EXPECT_EQ(toJson(receipts)["reports"][0]["status"], "waiting");
  // A next-bag reply writes its alarms only when it has some.
  NextBagReply next;
  next.bag = heldBag();
  next.volume = "bag-17";
  next.lease = LeaseMessage{"5b1c0e6f2a9d43e8b7c1d0a4f3e2b1c0", 1'797'240'730'000};
  EXPECT_FALSE(toJson(next).contains("alarms"));
  next.alarms = {confirmedAlarm()};
  EXPECT_EQ(parseNextBagReply(toJson(next)), next);
  EXPECT_EQ(toSessionJson(next, 3)["alarms"].size(), 1u);

  // The REST body and the session command.
  const AlarmAnswerRequest request{"5b1c0e6f2a9d43e8b7c1d0a4f3e2b1c0", 2, AlarmAnswer::kRejected};
  EXPECT_EQ(parseAlarmAnswerRequest(toJson(request), true), request);
  const auto command = parseBagCommand(json::parse(R"({"type": "bag.alarm", "id": 5, "alarm": 1, "answer": "confirmed"})"));
  ASSERT_TRUE(command.has_value());
  EXPECT_EQ(std::get<AlarmAnswerRequest>(command->body), (AlarmAnswerRequest{"", 1, AlarmAnswer::kConfirmed}));
  EXPECT_EQ(parseBagCommand(toJson(*command)), command);
  auto refused = [](const std::string& text, bool token, const std::string& field) {
    try {
      parseAlarmAnswerRequest(json::parse(text), token);
      ADD_FAILURE() << "accepted " << text;
    } catch (const ProtocolError& e) {
      EXPECT_EQ(e.field(), field) << text << ": " << e.what();
    }
  };
  refused(R"({"alarm": 1, "answer": "maybe"})", false, "answer");
  refused(R"({"alarm": 0, "answer": "confirmed"})", false, "alarm");
  refused(R"({"alarm": 33, "answer": "confirmed"})", false, "alarm");
  refused(R"({"alarm": 1})", false, "answer");
  refused(R"({"alarm": 1, "answer": "confirmed"})", true, "leaseToken");
  refused(R"({"alarm": 1, "answer": "confirmed", "leaseToken": "x"})", false, "leaseToken");
  EXPECT_EQ(parseAlarmAnswer("confirmed"), AlarmAnswer::kConfirmed);
  EXPECT_FALSE(parseAlarmAnswer("Confirmed"));
}

TEST(ScreeningMessages, DocumentedRepliesReadAndWriteBackUnchanged) {
  const auto nextBags = documentedReplies({"bag", "lease", "queues"});
  ASSERT_FALSE(nextBags.empty()) << "PROTOCOL.md section 6 lost its next-bag reply";
  for (const json& reply : nextBags) EXPECT_EQ(toJson(parseNextBagReply(reply)), reply);
  const auto records = documentedReplies({"seq", "action", "prevHash"});
  ASSERT_FALSE(records.empty()) << "PROTOCOL.md section 6 lost its audit record";
  for (const json& record : records) EXPECT_EQ(toJson(parseAuditRecord(record)), record);
  const auto alarms = documentedReplies({"bag", "open", "reports", "alarms"});
  ASSERT_FALSE(alarms.empty()) << "PROTOCOL.md section 6 lost its alarms reply";
  for (const json& reply : alarms) EXPECT_EQ(toJson(parseBagAlarmsReply(reply)), reply);
}

}  // namespace
}  // namespace unveil::protocol

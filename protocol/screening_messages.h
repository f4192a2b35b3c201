// Screening messages (PROTOCOL.md section 6): the request bodies, parsed strictly, and the replies (bags,
// decisions, leases, queue counts, threat results, statistics), each with its writer and its reader here.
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

// A point a screener marks on a suspect bag, within kMaxMarkCoordinateMm; the note within kMaxMarkNoteBytes.
struct ScreeningMark {
  std::array<double, 3> pointMm{0, 0, 0};
  std::optional<MarkLabel> label;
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

// POST /api/v1/bags/next and the session command bag.next. bagId names the bag wanted (a supervisor following a
// link to one suspect bag): level 2 only, 1 to kMaxSafeInteger; without it the oldest waiting bag of the level.
struct NextBagRequest {
  int level = 1;
  std::optional<std::int64_t> bagId;
  bool operator==(const NextBagRequest&) const = default;
};

// POST /api/v1/bags/{id}/lease: {"leaseToken": ...}, the token of the lease to renew.
struct LeaseRenewalRequest {
  std::string leaseToken;
  bool operator==(const LeaseRenewalRequest&) const = default;
};

// POST /api/v1/bags/{id}/alarms and the session command bag.alarm (no token: the session keeps its lease): the
// screener's answer to one of the bag's scanner alarms (PROTOCOL.md 6.10).
struct AlarmAnswerRequest {
  std::string leaseToken;  // empty in a session command
  std::int64_t alarm = 0;  // the alarm's id within the bag
  AlarmAnswer answer = AlarmAnswer::kConfirmed;
  bool operator==(const AlarmAnswerRequest&) const = default;
};

// The session command bag.candidate: what the screener did with candidate `index` of the held bag, which the tour
// showed them (PROTOCOL.md 6.4). Its index bound is the session's (kMaxCandidateIndex of session_messages.h).
struct CandidateOutcomeRequest {
  int index = 1;
  CandidateOutcome outcome = CandidateOutcome::kMarked;
  bool operator==(const CandidateOutcomeRequest&) const = default;
};

// Each throws ProtocolError naming the field. requireToken: the REST form, where leaseToken is required.
DecisionRequest parseDecisionRequest(const nlohmann::json& json, bool requireToken);
AlarmAnswerRequest parseAlarmAnswerRequest(const nlohmann::json& json, bool requireToken);
CandidateOutcomeRequest parseCandidateOutcomeRequest(const nlohmann::json& json);
NextBagRequest parseNextBagRequest(const nlohmann::json& json);
LeaseRenewalRequest parseLeaseRenewalRequest(const nlohmann::json& json);
ScreeningMark parseScreeningMark(const nlohmann::json& json, const std::string& path);

nlohmann::json toJson(const ScreeningMark& mark);
nlohmann::json toJson(const DecisionRequest& request);
nlohmann::json toJson(const NextBagRequest& request);
nlohmann::json toJson(const LeaseRenewalRequest& request);
nlohmann::json toJson(const AlarmAnswerRequest& request);

// The session commands of screening: {"type": "bag.next", "id": N, "level": 1}, {"type": "bag.decide", "id": N,
// "verdict": ..., "marks": [...]}, {"type": "bag.alarm", "id": N, "alarm": 1, "answer": "confirmed"} and
// {"type": "bag.candidate", "id": N, "index": 2, "outcome": "marked"}. The transport handles them (they reach the
// store, not the view).
struct BagCommand {
  std::uint64_t id = 0;
  std::variant<NextBagRequest, DecisionRequest, AlarmAnswerRequest, CandidateOutcomeRequest> body;
  bool operator==(const BagCommand&) const = default;
};
inline constexpr std::string_view kBagNextType = "bag.next";
inline constexpr std::string_view kBagDecideType = "bag.decide";
inline constexpr std::string_view kBagAlarmType = "bag.alarm";
inline constexpr std::string_view kBagCandidateType = "bag.candidate";
// A message whose "type" starts with "bag." is a screening command: parsed here (ProtocolError for a bad one, an
// unknown bag.* type included); nullopt for every other message.
std::optional<BagCommand> parseBagCommand(const nlohmann::json& json);
nlohmann::json toJson(const BagCommand& command);

// ---- Replies ----
// Written by the server and read by clients (and tests). Times are UTC milliseconds since 1970. A reader takes what
// its writer writes, each field checked for its type and range (ProtocolError naming the field, as the request
// parsers do); keys it does not know are left alone, so that a client keeps reading a server that adds fields.

struct BagMetadataMessage {
  std::optional<std::string> scanner;
  std::optional<std::string> flight;
  std::optional<std::int64_t> scanTimeMs;
  // null, or the free part of the metadata: a JSON object.
  nlohmann::json extra;
  bool operator==(const BagMetadataMessage&) const = default;
};

// Present while a bag is assigned. role: the store's role of the holder (screener, level2, supervisor, system).
struct BagHolderMessage {
  std::string user;
  std::string role;
  std::int64_t assignedMs = 0;
  std::int64_t leaseExpiresMs = 0;
  bool operator==(const BagHolderMessage&) const = default;
};

// A bag as every reply shows it: rejectReason when rejected, holder while assigned, finalVerdict and decidedMs once
// decided.
struct BagMessage {
  std::int64_t id = 0;
  std::int64_t createdMs = 0;
  BagSource source = BagSource::kInbox;
  // The scan's file name, never the server's path to it.
  std::string fileName;
  std::string format;
  BagMetadataMessage metadata;
  BagStatus status = BagStatus::kQueued;
  int level = 1;
  std::int64_t queuedMs = 0;
  std::optional<std::string> rejectReason;
  std::optional<BagHolderMessage> holder;
  std::optional<ScreeningVerdict> finalVerdict;
  std::optional<std::int64_t> decidedMs;
  bool operator==(const BagMessage&) const = default;
};

// One decision: its verdict and marks, who gave it at which level, and the time on the bag.
struct DecisionMessage {
  std::int64_t id = 0;
  std::int64_t bag = 0;
  int level = 1;
  std::string user;
  std::string role;  // the store's role, as in BagHolderMessage
  ScreeningVerdict verdict = ScreeningVerdict::kClear;
  std::int64_t assignedMs = 0;
  std::int64_t decidedMs = 0;
  std::int64_t durationMs = 0;
  std::vector<ScreeningMark> marks;
  bool operator==(const DecisionMessage&) const = default;
};

// The lease of a bag taken (REST): the token to decide and renew with, and when it runs out.
struct LeaseMessage {
  std::string token;
  std::int64_t expiresMs = 0;
  bool operator==(const LeaseMessage&) const = default;
};

struct LevelCountsMessage {
  std::int64_t queued = 0;
  std::int64_t assigned = 0;
  std::optional<std::int64_t> oldestQueuedMs;  // null when none is queued
  bool operator==(const LevelCountsMessage&) const = default;
};

struct QueueCountsMessage {
  LevelCountsMessage level1;
  LevelCountsMessage level2;
  std::int64_t decidedClear = 0;
  std::int64_t decidedSuspect = 0;
  std::int64_t rejected = 0;
  bool operator==(const QueueCountsMessage&) const = default;
};

// A projected threat (PROTOCOL.md 6.6), revealed when the screener decides the bag: what it was, where, and whether
// a mark hit it; what the client needs to open the lens on it and draw its outline.
struct ThreatResultMessage {
  std::string threat;  // the library's name
  std::string title;
  bool hit = false;
  // The sphere holding every voxel it touches (bag mm).
  std::array<double, 3> centerMm{0, 0, 0};
  double radiusMm = 0;
  // A point on the threat, where the lens opens on it.
  std::array<double, 3> pointMm{0, 0, 0};
  // Its box as 8 corners (bag mm): corner i at the low or high end of the threat's own x, y and z as bits 0, 1 and
  // 2 of i say; the 12 edges join corners one bit apart.
  std::array<std::array<double, 3>, 8> outlineMm{};
  // The mark nearest the threat's own voxels (its index in the decision's marks) and that distance; null without
  // marks.
  std::optional<std::int64_t> nearestMark;
  std::optional<double> nearestMarkMm;
  double hitMarginMm = 0;  // a hit is a suspect verdict with a mark within this of the threat's voxels
  std::string message;
  bool operator==(const ThreatResultMessage&) const = default;
};

// A screener's answer to a scanner alarm, as the audit trail recorded it.
struct AlarmAnswerMessage {
  AlarmAnswer answer = AlarmAnswer::kConfirmed;
  std::string user;
  int level = 1;
  std::int64_t timeMs = 0;
  bool operator==(const AlarmAnswerMessage&) const = default;
};

// A scanner's alarm on a bag (PROTOCOL.md 6.10): one threat object of a Threat Detection Report that came with its
// scan, its box in the bag volume's millimetres, and the latest answer to it (null while open).
struct AlarmMessage {
  std::int64_t id = 0;          // 1, 2, ... within the bag
  std::int64_t pto = 0;         // the report's Potential Threat Object ID
  std::string report;           // the report's SOP Instance UID
  std::string category;         // Threat Category (EXPLOSIVE, ...)
  std::string description;      // Threat Category Description
  std::optional<double> probability;  // ATD Assessment Probability, 0 to 1
  std::array<double, 3> boxMinMm{0, 0, 0};
  std::array<double, 3> boxMaxMm{0, 0, 0};
  std::optional<AlarmAnswerMessage> answer;
  // "scanner": a threat object of a scanner's report; "machine": a candidate of the server's own search at or above
  // the alarm score (report then names the search, pto the candidate's index).
  std::string source = "scanner";
  bool operator==(const AlarmMessage&) const = default;
};

// A Threat Detection Report that came with a bag's scan.
struct ScannerReportMessage {
  std::string fileName;
  std::string sopInstanceUid;
  std::string algorithm;      // Threat Detection Algorithm and Version
  std::string alarmDecision;  // ALARM, CLEAR, UNKNOWN
  std::int64_t threats = 0;   // threat objects the report holds
  std::int64_t alarms = 0;    // of them, shown as alarms (kMaxAlarmsPerBag a bag, none the scanner cleared)
  std::optional<std::string> error;  // why the report could not be read (then it shows no alarm)
  std::string source = "scanner";    // "machine": the server's candidate search (no file, no SOP instance)
  bool operator==(const ScannerReportMessage&) const = default;
};

// GET /api/v1/bags/{id}/alarms: the reports and alarms of a bag; open counts the alarms without an answer.
struct BagAlarmsReply {
  std::int64_t bag = 0;
  std::vector<ScannerReportMessage> reports;
  std::vector<AlarmMessage> alarms;
  std::int64_t open = 0;
  bool operator==(const BagAlarmsReply&) const = default;
};

// POST /api/v1/bags/{id}/alarms: the alarm with its new answer, and the alarms still open.
struct AlarmAnswerReply {
  std::int64_t bag = 0;
  AlarmMessage alarm;
  std::int64_t open = 0;
  bool operator==(const AlarmAnswerReply&) const = default;
};

// A Threat Detection Report given without its scan (POST /api/v1/bags): attached to the bag of its scan, or
// waiting for the scan until waitUntilMs.
struct ReportReceiptMessage {
  std::string fileName;
  std::string sopInstanceUid;
  std::string studyInstanceUid;
  bool attached = false;
  std::optional<std::int64_t> bag;          // attached
  std::optional<std::int64_t> waitUntilMs;  // waiting
  bool operator==(const ReportReceiptMessage&) const = default;
};
struct ReportReceiptReply {
  std::vector<ReportReceiptMessage> reports;
  bool operator==(const ReportReceiptReply&) const = default;
};

// One audit record as the store kept it; payload is the record's JSON (a string when it is not JSON).
struct AuditRecordMessage {
  std::int64_t seq = 0;
  std::int64_t timeMs = 0;
  std::string time;  // timeMs in ISO 8601
  std::string user;
  std::string role;
  std::optional<std::int64_t> bag;
  std::string action;
  nlohmann::json payload;
  std::string prevHash;
  std::string hash;
  bool operator==(const AuditRecordMessage&) const = default;
};

// POST /api/v1/bags/next: the bag with its volume id and lease, or only the queues when none is queued (bag null).
struct NextBagReply {
  std::optional<BagMessage> bag;
  std::string volume;
  LeaseMessage lease;
  bool resumed = false;
  QueueCountsMessage queues;
  // The scanner's alarms on the bag (written only when it has some).
  std::vector<AlarmMessage> alarms;
  bool operator==(const NextBagReply&) const = default;
};

// POST /api/v1/bags/{id}/decision: the decision and the bag after it; or, on a bag with a projected threat, the
// threat's result instead (rescreen): the bag stays the screener's, its lease renewed, for the real decision.
struct DecisionReply {
  std::optional<DecisionMessage> decision;
  std::optional<ThreatResultMessage> tip;
  std::int64_t leaseExpiresMs = 0;  // with tip
  std::optional<BagMessage> bag;    // null only with tip, for a bag the store no longer has
  bool operator==(const DecisionReply&) const = default;
};

// POST /api/v1/bags/{id}/lease.
struct LeaseRenewalReply {
  std::int64_t bag = 0;
  std::int64_t expiresMs = 0;
  bool operator==(const LeaseRenewalReply&) const = default;
};

// GET /api/v1/bags: the queues and a page of bags; nextAfter pages on.
struct QueueSummaryReply {
  QueueCountsMessage queues;
  std::vector<BagMessage> bags;
  std::optional<std::int64_t> nextAfter;
  bool operator==(const QueueSummaryReply&) const = default;
};

// GET /api/v1/bags/{id}: the bag, its decisions and its audit records.
struct BagHistoryReply {
  BagMessage bag;
  std::vector<DecisionMessage> decisions;
  std::vector<AuditRecordMessage> audit;
  bool auditTruncated = false;
  bool operator==(const BagHistoryReply&) const = default;
};

// GET /api/v1/audit.
struct AuditPageReply {
  std::vector<AuditRecordMessage> records;
  std::optional<std::int64_t> nextAfter;
  bool operator==(const AuditPageReply&) const = default;
};

// GET /api/v1/screeners: who holds which bag, decisions and figures per screener and level in [fromMs, toMs).
struct HoldingMessage {
  std::string user;
  std::string role;
  std::int64_t bag = 0;
  int level = 1;
  std::int64_t assignedMs = 0;
  std::int64_t leaseExpiresMs = 0;
  bool operator==(const HoldingMessage&) const = default;
};
struct ScreenerFiguresMessage {
  std::string user;
  int level = 1;
  std::int64_t decisions = 0;
  std::int64_t clear = 0;
  std::int64_t suspect = 0;
  std::int64_t totalDurationMs = 0;
  std::int64_t maxDurationMs = 0;
  bool operator==(const ScreenerFiguresMessage&) const = default;
};
struct ScreenersReply {
  std::vector<HoldingMessage> holdings;
  std::vector<ScreenerFiguresMessage> figures;
  std::vector<DecisionMessage> decisions;
  QueueCountsMessage queues;
  std::int64_t fromMs = 0;
  std::int64_t toMs = 0;
  bool operator==(const ScreenersReply&) const = default;
};

// GET /api/v1/stats (PROTOCOL.md 6.7): one row per screener. The rates are null without events to count;
// tipHitRate95 is Wilson's 95 % interval of tipHitRate.
struct ScreenerStatisticsMessage {
  std::string user;
  std::int64_t bags = 0;
  double bagsPerHour = 0;
  std::int64_t medianMsPerBag = 0;
  std::int64_t p90MsPerBag = 0;
  std::int64_t level1Decisions = 0;
  std::int64_t falseAlarms = 0;
  std::optional<double> falseAlarmRate;
  std::int64_t tipEvents = 0;
  std::int64_t tipHits = 0;
  std::optional<double> tipHitRate;
  std::optional<std::array<double, 2>> tipHitRate95;
  std::int64_t lensBeforeHit = 0;
  // From the decisions' viewing records (PROTOCOL.md 6.4): decisions that kept one, the median time the bag was
  // shown before its decision (null without such decisions), decisions with the lens used, and clear verdicts
  // given after less than ScreeningSettings::kBriefClearMs on the bag.
  std::int64_t viewedDecisions = 0;
  std::optional<std::int64_t> medianViewedMs;
  std::int64_t lensDecisions = 0;
  std::int64_t briefClears = 0;
  // The candidate tour (PROTOCOL.md 6.7): candidates the lens opened on for the screener, and TIP hits whose mark
  // was one bag.candidate gave (its outcome "marked").
  std::int64_t candidatesShown = 0;
  std::int64_t threatFoundThroughTour = 0;
  bool operator==(const ScreenerStatisticsMessage&) const = default;
};
struct StatisticsReply {
  std::int64_t fromMs = 0;
  std::int64_t toMs = 0;
  std::vector<ScreenerStatisticsMessage> screeners;
  // The period held more decisions or audit records than one query reads (ScreeningSettings::kMaxStats*).
  bool truncated = false;
  bool operator==(const StatisticsReply&) const = default;
};

nlohmann::json toJson(const BagMetadataMessage& metadata);
nlohmann::json toJson(const BagMessage& bag);
nlohmann::json toJson(const DecisionMessage& decision);
nlohmann::json toJson(const LeaseMessage& lease);
nlohmann::json toJson(const LevelCountsMessage& counts);
nlohmann::json toJson(const QueueCountsMessage& counts);
nlohmann::json toJson(const ThreatResultMessage& result);
nlohmann::json toJson(const AuditRecordMessage& record);
nlohmann::json toJson(const NextBagReply& reply);
nlohmann::json toJson(const DecisionReply& reply);
nlohmann::json toJson(const LeaseRenewalReply& reply);
nlohmann::json toJson(const QueueSummaryReply& reply);
nlohmann::json toJson(const BagHistoryReply& reply);
nlohmann::json toJson(const AuditPageReply& reply);
nlohmann::json toJson(const HoldingMessage& holding);
nlohmann::json toJson(const ScreenerFiguresMessage& figures);
nlohmann::json toJson(const ScreenersReply& reply);
nlohmann::json toJson(const ScreenerStatisticsMessage& row);
nlohmann::json toJson(const StatisticsReply& reply);
nlohmann::json toJson(const AlarmAnswerMessage& answer);
nlohmann::json toJson(const AlarmMessage& alarm);
nlohmann::json toJson(const ScannerReportMessage& report);
nlohmann::json toJson(const BagAlarmsReply& reply);
nlohmann::json toJson(const AlarmAnswerReply& reply);
nlohmann::json toJson(const ReportReceiptReply& reply);

// The readers: parseX(toJson(x)) == x. path names the value in an error ("" for a whole reply).
BagMessage parseBagMessage(const nlohmann::json& json, const std::string& path = "");
DecisionMessage parseDecisionMessage(const nlohmann::json& json, const std::string& path = "");
LeaseMessage parseLeaseMessage(const nlohmann::json& json, const std::string& path = "");
QueueCountsMessage parseQueueCounts(const nlohmann::json& json, const std::string& path = "");
ThreatResultMessage parseThreatResult(const nlohmann::json& json, const std::string& path = "");
AuditRecordMessage parseAuditRecord(const nlohmann::json& json, const std::string& path = "");
// With bag null, NextBagReply's volume, lease and resumed keep their defaults.
NextBagReply parseNextBagReply(const nlohmann::json& json);
DecisionReply parseDecisionReply(const nlohmann::json& json);
LeaseRenewalReply parseLeaseRenewalReply(const nlohmann::json& json);
QueueSummaryReply parseQueueSummaryReply(const nlohmann::json& json);
BagHistoryReply parseBagHistoryReply(const nlohmann::json& json);
AuditPageReply parseAuditPageReply(const nlohmann::json& json);
ScreenersReply parseScreenersReply(const nlohmann::json& json);
StatisticsReply parseStatisticsReply(const nlohmann::json& json);
AlarmMessage parseAlarmMessage(const nlohmann::json& json, const std::string& path = "");
BagAlarmsReply parseBagAlarmsReply(const nlohmann::json& json);
AlarmAnswerReply parseAlarmAnswerReply(const nlohmann::json& json);
ReportReceiptReply parseReportReceiptReply(const nlohmann::json& json);

// ---- A session's replies to its bag commands ----
// bag.next is answered {"type": "bag", "id": N, "bag", "queues"} and, with a bag, "volume", "leaseExpiresMs" and
// "resumed" (and "alarms" when it has some): the REST reply without the lease's token, which the session keeps.
// bag.decide is answered {"type": "decided", "id": N} with the REST decision reply's fields, bag.alarm
// {"type": "alarm", "id": N} with the REST alarm answer reply's, bag.candidate {"type": "candidateOutcome",
// "id": N, "bag", "index", "outcome"} and, when marked, the "mark" the client adds to the decision's marks.
inline constexpr std::string_view kBagReplyType = "bag";
inline constexpr std::string_view kDecidedReplyType = "decided";
inline constexpr std::string_view kAlarmReplyType = "alarm";
inline constexpr std::string_view kCandidateOutcomeReplyType = "candidateOutcome";
struct CandidateOutcomeReply {
  std::int64_t bag = 0;
  int index = 1;
  CandidateOutcome outcome = CandidateOutcome::kMarked;
  std::optional<ScreeningMark> mark;  // marked: at the candidate's anchor, its label and a note naming it
  bool operator==(const CandidateOutcomeReply&) const = default;
};
nlohmann::json toSessionJson(const NextBagReply& reply, std::uint64_t commandId);
nlohmann::json toSessionJson(const DecisionReply& reply, std::uint64_t commandId);
nlohmann::json toSessionJson(const AlarmAnswerReply& reply, std::uint64_t commandId);
nlohmann::json toSessionJson(const CandidateOutcomeReply& reply, std::uint64_t commandId);
// Reads what toSessionJson(CandidateOutcomeReply) writes (clients and tests).
CandidateOutcomeReply parseCandidateOutcomeReply(const nlohmann::json& json);

}  // namespace unveil::protocol

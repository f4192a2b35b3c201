// The screening store's data model: bags, leases, decisions with marks, audit records, filters and typed errors.
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "protocol/screening_vocabulary.h"
#include "screening/limits.h"

namespace unveil::screening {

// UTC milliseconds since 1970-01-01.
using TimeMs = std::int64_t;
using BagId = std::int64_t;
using DecisionId = std::int64_t;

// The words the wire and the store share, with their spellings (protocol/screening_vocabulary.h): the store keeps
// what the wire says, so neither maps the other's.
using BagSource = protocol::BagSource;
using BagStatus = protocol::BagStatus;
using Verdict = protocol::ScreeningVerdict;
using MarkLabel = protocol::MarkLabel;
using protocol::parseBagSource;
using protocol::parseBagStatus;
using protocol::parseMarkLabel;
using protocol::parseVerdict;
using protocol::toString;

// screener: level 1; level2: level-2 screener (levels 1 and 2); supervisor: levels 1 and 2, and may reject bags;
// system: the server itself (loader, sweeps), never screens.
enum class Role { kScreener, kLevel2, kSupervisor, kSystem };

// The stored and wire spellings of the store's own enumerations ("level2", "system", ...).
std::string_view toString(Role role);
std::optional<Role> parseRole(std::string_view text);

// Which roles may screen which level: level 1 any screening role, level 2 level2 and supervisor.
bool mayScreenLevel(Role role, int level);

struct Bag;

// What a scan refused as a copy is told: "a byte-identical scan is bag 12 already (bag-0417.nrrd, decided clear)".
std::string duplicateScanMessage(const Bag& earlier);

// Who acts: every operation names one, and its audit record keeps it.
struct Actor {
  std::string user;
  Role role = Role::kScreener;
};

struct BagMetadata {
  std::optional<std::string> scanner;
  std::optional<std::string> flight;
  std::optional<TimeMs> scanTimeMs;
  // null, or a JSON object of at most kMaxMetadataExtraBytes as compact text.
  nlohmann::json extra;
};

struct NewBag {
  BagSource source = BagSource::kInbox;
  // Where the server stored the scan; unique in the store (a second bag with the same path is refused).
  std::string filePath;
  std::string format;
  BagMetadata metadata;
  // The SHA-256 of the scan's bytes (64 lowercase hex digits; for a folder of slices, over the files' digests):
  // no two bags that are not rejected hold the same (addBag refuses a second with kDuplicateBag).
  std::optional<std::string> contentSha256;
};

// Present while a bag is assigned.
struct BagHolder {
  std::string user;
  Role role = Role::kScreener;
  TimeMs assignedMs = 0;
  TimeMs leaseExpiresMs = 0;
};

struct Bag {
  BagId id = 0;
  TimeMs createdMs = 0;
  BagSource source = BagSource::kInbox;
  std::string filePath;
  std::string format;
  BagMetadata metadata;
  BagStatus status = BagStatus::kQueued;
  int level = 1;
  // When the bag entered the queue of its current level; a bag given back keeps its place.
  TimeMs queuedMs = 0;
  std::optional<std::string> rejectReason;
  std::optional<BagHolder> holder;
  std::optional<Verdict> finalVerdict;
  std::optional<TimeMs> decidedMs;
  std::optional<std::string> contentSha256;  // NewBag::contentSha256
};

// A lease on one bag: the token proves that the caller is the holder (it never appears in the audit trail).
struct Lease {
  BagId bagId = 0;
  std::string token;
  TimeMs expiresMs = 0;
};

struct Claim {
  Bag bag;
  Lease lease;
  // True when the user already held this bag and claimNext handed the same lease back.
  bool resumed = false;
};

struct Mark {
  std::array<double, 3> pointMm{0, 0, 0};
  std::optional<MarkLabel> label;
  std::optional<std::string> note;
};

struct Decision {
  DecisionId id = 0;
  BagId bagId = 0;
  int level = 1;
  std::string user;
  Role role = Role::kScreener;
  Verdict verdict = Verdict::kClear;
  TimeMs assignedMs = 0;
  TimeMs decidedMs = 0;
  // Time on the bag: from its assignment to the decision.
  std::int64_t durationMs = 0;
  std::vector<Mark> marks;
};

// What the decider was shown of the bag before deciding, as the server counted it; a decision's audit record keeps
// it ("viewing"), so that a bag cleared after a glance shows in the trail and in the statistics.
struct Viewing {
  std::int64_t frames = 0;      // frames of the bag's volume delivered to the decider
  std::int64_t lensFrames = 0;  // of them, with the lens open
  std::int64_t viewedMs = 0;    // from the first of them to the decision
  bool operator==(const Viewing&) const = default;
};

struct DecisionOutcome {
  Decision decision;
  // The bag after the decision: queued at level 2 after a level-1 suspect, else decided.
  Bag bag;
};

// What the store keeps of one audit record. role is text so that records read back exactly as they were hashed.
struct AuditRecord {
  std::int64_t seq = 0;
  TimeMs timeMs = 0;
  std::string user;
  std::string role;
  std::optional<BagId> bagId;
  std::string action;
  // Compact JSON text, exactly as hashed (docs/screening-store.md, "Audit trail").
  std::string payload;
  std::string prevHash;
  std::string hash;
};

// An audit record to append; the store assigns seq, time and hashes.
struct AuditEntry {
  Actor actor;
  std::optional<BagId> bagId;
  // Dotted lower-case words ("session.opened", "frame.still"); the store's own action names are refused.
  std::string action;
  // A JSON object (null counts as {}), at most kMaxAuditPayloadBytes as compact text.
  nlohmann::json payload;
};

// The chain's head as stored: the last record's seq, hash and time (0, 64 zeros and no time for an empty trail).
// Whoever keeps a copy can later tell a rewritten chain from the one they saw: that record must still be there,
// with that hash.
struct AuditHead {
  std::int64_t seq = 0;
  std::string hash;
  std::optional<TimeMs> timeMs;
};

// A row of bags, decisions or marks that is not what the chain's records say it is.
struct RowDifference {
  // "bags", "decisions" or "marks".
  std::string table;
  // The row's key: "id 7", or "decision_id 12, idx 0" for a mark.
  std::string row;
  // The column that differs; "(row)" when the row itself is missing from the table or from the chain.
  std::string column;
  // Both values as JSON text ("clear" quoted, 12.5, null), or "(no row)" / "(no record)".
  std::string tableValue;
  std::string chainValue;
  // The record that holds the chain's value (or says what the row should be), when there is one.
  std::optional<std::int64_t> seq;
};

struct AuditVerification {
  bool ok = false;
  std::int64_t records = 0;
  // The chain's head as stored: the last record's seq and hash (0 and 64 zeros for an empty trail).
  std::int64_t headSeq = 0;
  std::string headHash;
  // The first bad record (or, for a missing tail, the first missing one) and why.
  std::optional<std::int64_t> badSeq;
  // The first row of the tables that the chain contradicts (the chain itself verified).
  std::optional<RowDifference> difference;
  std::string reason;
  // Rows compared with the chain (all of them when ok).
  std::int64_t bags = 0;
  std::int64_t decisions = 0;
  std::int64_t marks = 0;
};

struct LevelCounts {
  std::int64_t queued = 0;
  std::int64_t assigned = 0;
  // queuedMs of the bag waiting longest at this level.
  std::optional<TimeMs> oldestQueuedMs;
};

struct QueueCounts {
  LevelCounts level1;
  LevelCounts level2;
  std::int64_t decidedClear = 0;
  std::int64_t decidedSuspect = 0;
  std::int64_t rejected = 0;
};

// One bag held by one screener.
struct Holding {
  BagId bagId = 0;
  int level = 1;
  BagHolder holder;
};

// Filters: absent fields do not filter. Times are [fromMs, toMs). Pages go by increasing id (or seq): pass the
// previous page's next cursor as afterId / afterSeq.
struct BagFilter {
  std::optional<BagStatus> status;
  std::optional<int> level;
  std::optional<BagId> afterId;
  int limit = kDefaultPageLimit;
};

struct BagPage {
  std::vector<Bag> bags;
  std::optional<BagId> nextAfterId;
};

struct DecisionFilter {
  std::optional<BagId> bagId;
  std::optional<std::string> user;
  std::optional<int> level;
  std::optional<Verdict> verdict;
  // On the decision time.
  std::optional<TimeMs> fromMs;
  std::optional<TimeMs> toMs;
  std::optional<DecisionId> afterId;
  int limit = kDefaultPageLimit;
};

struct DecisionPage {
  std::vector<Decision> decisions;
  std::optional<DecisionId> nextAfterId;
};

struct AuditFilter {
  std::optional<BagId> bagId;
  std::optional<std::string> user;
  // Only records whose action starts with this ("alarm." for a bag's scanner alarms and their answers).
  std::optional<std::string> actionPrefix;
  std::optional<TimeMs> fromMs;
  std::optional<TimeMs> toMs;
  std::optional<std::int64_t> afterSeq;
  int limit = kDefaultPageLimit;
};

struct BagHistory {
  Bag bag;
  std::vector<Decision> decisions;
  // The bag's audit records in order, at most kMaxHistoryAuditRecords.
  std::vector<AuditRecord> audit;
  bool auditTruncated = false;
};

// Per screener and level over a time range: what per-screener figures are built from.
struct ScreenerFigures {
  std::string user;
  int level = 1;
  std::int64_t decisions = 0;
  std::int64_t clear = 0;
  std::int64_t suspect = 0;
  std::int64_t totalDurationMs = 0;
  std::int64_t maxDurationMs = 0;
};

enum class StoreErrorCode {
  kInvalidInput,    // a field out of its limits or malformed (the message names it)
  kInvalidMark,     // a mark that is not finite, out of range, badly labelled, or too many of them
  kUnknownBag,      // no bag with that id
  kDuplicateBag,    // a bag with that file path exists
  kLeaseLost,       // the caller does not hold the bag's lease (wrong token, given back, reassigned)
  kLeaseExpired,    // the caller's lease ran out before the operation
  kAlreadyDecided,  // the bag has its final verdict
  kBagRejected,     // the bag was rejected by the loader
  kNotPermitted,    // the role may not do this (screen that level, reject bags, decide a bag twice)
  kAlreadyHolding,  // the user holds a bag of another level; decide or release it first
  kBagUnavailable,  // the bag named in a claim is not waiting at that level (held by someone else, another level)
  kStoreMissing,    // no store where asked, and creating one was not allowed
  kNotAStore,       // the file or database is something else
  kStoreCorrupt,    // truncated or damaged
  kSchemaTooNew,    // written by a newer unveil
  kSchemaTooOld,    // needs a migration that this opening did not allow
  kUnavailable,     // the database cannot be reached (or the commit's outcome is unknown)
  kBackend,         // any other database error
};

// Stable snake_case names for the wire protocol ("lease_lost", ...).
std::string_view toString(StoreErrorCode code);

class StoreError : public std::runtime_error {
 public:
  StoreError(StoreErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  StoreErrorCode code() const noexcept { return code_; }

 private:
  StoreErrorCode code_;
};

}  // namespace unveil::screening

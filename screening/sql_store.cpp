// The screening operations over SQL: one transaction per state change, its audit records chained at its end.
#include "screening/sql_store.h"

#include <openssl/crypto.h>
#include <openssl/rand.h>

#include <algorithm>
#include <charconv>
#include <condition_variable>
#include <deque>
#include <exception>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>

#include "screening/audit_chain.h"
#include "screening/audit_tables.h"
#include "screening/limits.h"
#include "screening/sql_backend.h"
#include "screening/validation.h"

namespace unveil::screening {

using detail::SqlError;
using detail::SqlErrorKind;
using detail::SqlParams;
using detail::SqlRow;
using detail::SqlTx;
using detail::SqlValue;

namespace {

// Holdings are bounded by the number of users (one bag each); this caps the answer all the same.
constexpr int kMaxHoldingsListed = 10'000;
// verifyAudit reads the chain in pages of this many records, then the tables in pages of this many bags (with
// their decisions, marks and records). A page of more rows than the last bound is not what the store writes (at
// most two decisions a bag, 32 marks a decision): it is refused as damage rather than held in memory.
constexpr int kVerifyPageRecords = 1000;
constexpr int kVerifyPageBags = 500;
constexpr int kMaxVerifyRowsPerPage = 200'000;
// appendAudit calls that arrive while a commit is under way join the next one, up to this many: each commit costs
// a disk sync, so appends from many sessions share it instead of queueing for one each.
constexpr std::size_t kMaxAppendsPerCommit = 64;

// Column order of every bag query; rowToBag and kLeaseTokenColumn go by these positions.
constexpr const char* kBagColumns =
    "id, created_ms, source, file_path, format, scanner, flight, scan_time_ms, extra_json, status, level, queued_ms, "
    "reject_reason, holder, holder_role, lease_token, assigned_ms, lease_expires_ms, final_verdict, decided_ms, "
    "content_sha256";
constexpr std::size_t kLeaseTokenColumn = 15;
constexpr const char* kDecisionColumns =
    "id, bag_id, level, user_name, role, verdict, assigned_ms, decided_ms, duration_ms";
constexpr const char* kAuditColumns = "seq, time_ms, user_name, role, bag_id, action, payload, prev_hash, hash";
// A bag leaving its holder: every lease column cleared together (the schema checks that they go together).
constexpr const char* kClearHolder =
    "holder = NULL, holder_role = NULL, lease_token = NULL, assigned_ms = NULL, lease_expires_ms = NULL";

[[noreturn]] void corrupt(const std::string& message) {
  throw StoreError(StoreErrorCode::kStoreCorrupt, "the store holds an invalid value: " + message);
}

template <typename T>
T parseStored(std::optional<T> (*parse)(std::string_view), const std::string& text, const char* what) {
  const auto value = parse(text);
  if (!value) corrupt(std::string(what) + " '" + text + "'");
  return *value;
}

Bag rowToBag(const SqlRow& row) {
  Bag bag;
  bag.id = row.getInt(0);
  bag.createdMs = row.getInt(1);
  bag.source = parseStored(parseBagSource, row.getText(2), "bag source");
  bag.filePath = row.getText(3);
  bag.format = row.getText(4);
  bag.metadata.scanner = row.getOptionalText(5);
  bag.metadata.flight = row.getOptionalText(6);
  bag.metadata.scanTimeMs = row.getOptionalInt(7);
  if (const auto extra = row.getOptionalText(8)) {
    // The store wrote at most kMaxMetadataExtraBytes; anything longer was not written by it.
    if (extra->size() > kMaxMetadataExtraBytes) corrupt("metadata of bag " + std::to_string(bag.id) + " too long");
    bag.metadata.extra = nlohmann::json::parse(*extra, nullptr, false);
    if (bag.metadata.extra.is_discarded()) corrupt("metadata of bag " + std::to_string(bag.id));
  }
  bag.status = parseStored(parseBagStatus, row.getText(9), "bag status");
  bag.level = static_cast<int>(row.getInt(10));
  bag.queuedMs = row.getInt(11);
  bag.rejectReason = row.getOptionalText(12);
  if (bag.status == BagStatus::kAssigned) {
    BagHolder holder;
    holder.user = row.getText(13);
    holder.role = parseStored(parseRole, row.getText(14), "holder role");
    holder.assignedMs = row.getInt(16);
    holder.leaseExpiresMs = row.getInt(17);
    bag.holder = holder;
  }
  if (const auto verdict = row.getOptionalText(18)) bag.finalVerdict = parseStored(parseVerdict, *verdict, "verdict");
  bag.decidedMs = row.getOptionalInt(19);
  bag.contentSha256 = row.getOptionalText(20);
  return bag;
}

Decision rowToDecision(const SqlRow& row) {
  Decision d;
  d.id = row.getInt(0);
  d.bagId = row.getInt(1);
  d.level = static_cast<int>(row.getInt(2));
  d.user = row.getText(3);
  d.role = parseStored(parseRole, row.getText(4), "decision role");
  d.verdict = parseStored(parseVerdict, row.getText(5), "verdict");
  d.assignedMs = row.getInt(6);
  d.decidedMs = row.getInt(7);
  d.durationMs = row.getInt(8);
  return d;
}

AuditRecord rowToAudit(const SqlRow& row) {
  AuditRecord r;
  r.seq = row.getInt(0);
  r.timeMs = row.getInt(1);
  r.user = row.getText(2);
  r.role = row.getText(3);
  r.bagId = row.getOptionalInt(4);
  r.action = row.getText(5);
  r.payload = row.getText(6);
  r.prevHash = row.getText(7);
  r.hash = row.getText(8);
  return r;
}

nlohmann::json markToJson(const Mark& mark) {
  nlohmann::json j{{"pointMm", {mark.pointMm[0], mark.pointMm[1], mark.pointMm[2]}}};
  if (mark.label) j["label"] = toString(*mark.label);
  if (mark.note) j["note"] = *mark.note;
  return j;
}

std::string newLeaseToken() {
  unsigned char bytes[kLeaseTokenBytes];
  if (RAND_bytes(bytes, sizeof bytes) != 1) {
    throw StoreError(StoreErrorCode::kBackend, "no random bytes for a lease token (libcrypto RAND_bytes failed)");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string token(2 * sizeof bytes, '0');
  for (std::size_t i = 0; i < sizeof bytes; ++i) {
    token[2 * i] = kHex[bytes[i] >> 4];
    token[2 * i + 1] = kHex[bytes[i] & 0xf];
  }
  return token;
}

bool sameToken(std::string_view a, std::string_view b) {
  return a.size() == b.size() && CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

// An audit record waiting for the end of its transaction, where the head is locked and the chain extended.
struct PendingAudit {
  TimeMs timeMs = 0;
  std::string user;
  std::string role;
  std::optional<BagId> bagId;
  std::string action;
  std::string payload;
};

PendingAudit pending(const Actor& actor, std::optional<BagId> bagId, std::string_view action,
                     const nlohmann::json& payload, TimeMs nowMs) {
  return {nowMs, actor.user,          std::string(toString(actor.role)),
          bagId, std::string(action), payload.dump(-1, ' ', false, nlohmann::json::error_handler_t::strict)};
}

// WHERE clauses built from the filters that are set; '?' in a condition becomes the next $N.
class Where {
 public:
  void add(std::string_view condition, SqlValue value) {
    params_.push_back(std::move(value));
    std::string text(condition);
    const auto mark = text.find('?');
    text.replace(mark, 1, "$" + std::to_string(params_.size()));
    sql_ += sql_.empty() ? " WHERE " : " AND ";
    sql_ += text;
  }
  // The next placeholder, for a LIMIT after the conditions.
  std::string param(SqlValue value) {
    params_.push_back(std::move(value));
    return "$" + std::to_string(params_.size());
  }
  const std::string& sql() const { return sql_; }
  const SqlParams& params() const { return params_; }

 private:
  std::string sql_;
  SqlParams params_;
};

// SQL that differs between the dialects: row locks exist only on PostgreSQL (SQLite has one writer at a time).
class Dialect {
 public:
  explicit Dialect(detail::SqlDialect d) : postgres_(d == detail::SqlDialect::kPostgres) {}
  // NO KEY UPDATE: these updates never touch keys, so foreign-key checks of other transactions need not wait.
  const char* lockRow() const { return postgres_ ? " FOR NO KEY UPDATE" : ""; }
  const char* lockRowSkipLocked() const { return postgres_ ? " FOR NO KEY UPDATE SKIP LOCKED" : ""; }
  const char* lockHead() const { return postgres_ ? " FOR UPDATE" : ""; }
  // WITH x AS (INSERT ...) UPDATE ...: PostgreSQL only.
  bool dataModifyingCte() const { return postgres_; }
  // Claims of one user run one at a time across servers, so a user never ends up holding two bags.
  void lockUser(SqlTx& tx, const std::string& user) const {
    if (postgres_) {
      tx.query("SELECT pg_advisory_xact_lock($1, hashtext($2))", {std::int64_t{detail::kPostgresLockClass}, user});
    }
  }

 private:
  bool postgres_;
};

// The audit records the write transaction running on this thread appended (SqlScreeningStore::writeSql), told to
// the observer once it commits.
thread_local std::vector<AuditRecord>* tAppended = nullptr;

// Extends the chain by the pending records: locks the head (always the last lock a transaction takes, so that it
// is held briefly and never waited for while holding it), hashes and inserts each record, moves the head.
std::vector<AuditRecord> appendChained(SqlTx& tx, const Dialect& dialect, const std::vector<PendingAudit>& entries) {
  std::vector<AuditRecord> records;
  if (entries.empty()) return records;
  const auto head =
      tx.query(std::string("SELECT last_seq, last_hash FROM audit_head WHERE id = 1") + dialect.lockHead());
  if (head.empty()) corrupt("the audit head row is missing");
  std::int64_t seq = head[0].getInt(0);
  std::string prev = head[0].getText(1);
  std::string sql =
      "INSERT INTO audit (seq, time_ms, user_name, role, bag_id, action, payload, prev_hash, hash) VALUES ";
  SqlParams params;
  for (const PendingAudit& e : entries) {
    AuditRecord r;
    r.seq = ++seq;
    r.timeMs = e.timeMs;
    r.user = e.user;
    r.role = e.role;
    r.bagId = e.bagId;
    r.action = e.action;
    r.payload = e.payload;
    r.prevHash = prev;
    r.hash = auditRecordHash(r);
    const std::size_t base = params.size();
    sql += base == 0 ? "(" : ", (";
    for (std::size_t k = 1; k <= 9; ++k) sql += (k == 1 ? "$" : ", $") + std::to_string(base + k);
    sql += ")";
    params.insert(params.end(), {r.seq, r.timeMs, r.user, r.role, detail::sqlOptional(r.bagId), r.action, r.payload,
                                 r.prevHash, r.hash});
    prev = r.hash;
    records.push_back(std::move(r));
  }
  const std::string moveHead = "UPDATE audit_head SET last_seq = $" + std::to_string(params.size() + 1) +
                               ", last_hash = $" + std::to_string(params.size() + 2) + " WHERE id = 1";
  params.insert(params.end(), {seq, prev});
  if (dialect.dataModifyingCte()) {
    // One round trip for the records and the head, while the head's lock is held.
    tx.execute("WITH appended AS (" + sql + ") " + moveHead, params);
  } else {
    tx.execute(sql, params);
    tx.execute(moveHead, params);
  }
  if (tAppended != nullptr) tAppended->insert(tAppended->end(), records.begin(), records.end());
  return records;
}

std::optional<Bag> selectBag(SqlTx& tx, BagId id, const char* lock) {
  const auto rows = tx.query(std::string("SELECT ") + kBagColumns + " FROM bags WHERE id = $1" + lock, {id});
  if (rows.empty()) return std::nullopt;
  return rowToBag(rows[0]);
}

// The locked bag row and its lease token; unknown ids are an error.
std::pair<Bag, std::string> lockBag(SqlTx& tx, const Dialect& dialect, BagId id) {
  const auto rows =
      tx.query(std::string("SELECT ") + kBagColumns + " FROM bags WHERE id = $1" + dialect.lockRow(), {id});
  if (rows.empty()) throw StoreError(StoreErrorCode::kUnknownBag, "there is no bag " + std::to_string(id));
  return {rowToBag(rows[0]), rows[0].getOptionalText(kLeaseTokenColumn).value_or("")};
}

// Throws unless the actor holds the bag's live lease with this token.
void requireHolder(const Bag& bag, const std::string& storedToken, const Actor& actor, std::string_view token,
                   TimeMs nowMs) {
  const std::string id = std::to_string(bag.id);
  switch (bag.status) {
    case BagStatus::kDecided:
      throw StoreError(StoreErrorCode::kAlreadyDecided,
                       "bag " + id + " is already decided (" + std::string(toString(*bag.finalVerdict)) + ")");
    case BagStatus::kRejected:
      throw StoreError(StoreErrorCode::kBagRejected,
                       "bag " + id + " was rejected by the loader: " + bag.rejectReason.value_or(""));
    case BagStatus::kQueued:
      throw StoreError(StoreErrorCode::kLeaseLost, "you do not hold bag " + id + ": it is back in the level-" +
                                                       std::to_string(bag.level) + " queue");
    case BagStatus::kAssigned:
      break;
  }
  if (bag.holder->user != actor.user) {
    throw StoreError(StoreErrorCode::kLeaseLost, "you do not hold bag " + id + ": another screener does");
  }
  if (!sameToken(storedToken, token)) {
    throw StoreError(StoreErrorCode::kLeaseLost,
                     "the lease token does not match bag " + id + "'s current lease (it was replaced)");
  }
  if (bag.holder->leaseExpiresMs <= nowMs) {
    throw StoreError(StoreErrorCode::kLeaseExpired,
                     "your lease on bag " + id + " expired at " + formatUtcMs(bag.holder->leaseExpiresMs));
  }
}

// An assigned bag whose lease ran out goes back to its queue, in its old place. Audit: lease.expired (user and role:
// the former holder's).
void requeueExpired(SqlTx& tx, const Bag& bag, TimeMs nowMs, std::vector<PendingAudit>& audit) {
  tx.execute(std::string("UPDATE bags SET status = 'queued', ") + kClearHolder + " WHERE id = $1", {bag.id});
  audit.push_back(pending(
      {bag.holder->user, bag.holder->role}, bag.id, kActionLeaseExpired,
      {{"level", bag.level}, {"assignedMs", bag.holder->assignedMs}, {"leaseExpiresMs", bag.holder->leaseExpiresMs}},
      nowMs));
}

// Returns expired leases to their queue (at most kMaxLeasesSweptPerCall); rows other transactions hold are left
// to them.
int expireLeases(SqlTx& tx, const Dialect& dialect, TimeMs nowMs, std::vector<PendingAudit>& audit) {
  const auto rows =
      tx.query(std::string("SELECT ") + kBagColumns +
                   " FROM bags WHERE status = 'assigned' AND lease_expires_ms <= $1 ORDER BY id LIMIT $2" +
                   dialect.lockRowSkipLocked(),
               {nowMs, std::int64_t{kMaxLeasesSweptPerCall}});
  for (const SqlRow& row : rows) requeueExpired(tx, rowToBag(row), nowMs, audit);
  return static_cast<int>(rows.size());
}

// The bag the user holds on a live lease (locked), with its token. The user's own lease that ran out goes back to
// its queue first (it is locked here, so the sweep would skip it).
std::optional<std::pair<Bag, std::string>> liveHolding(SqlTx& tx, const Dialect& dialect, const Actor& actor,
                                                       TimeMs nowMs, std::vector<PendingAudit>& audit) {
  const auto held = tx.query(std::string("SELECT ") + kBagColumns +
                                 " FROM bags WHERE status = 'assigned' AND holder = $1" + dialect.lockRow(),
                             {actor.user});
  if (held.empty()) return std::nullopt;
  const Bag bag = rowToBag(held[0]);
  if (bag.holder->leaseExpiresMs > nowMs) return std::pair{bag, held[0].getText(kLeaseTokenColumn)};
  requeueExpired(tx, bag, nowMs, audit);
  return std::nullopt;
}

std::vector<Decision> selectDecisions(SqlTx& tx, const std::string& sql, const SqlParams& params) {
  std::vector<Decision> decisions;
  for (const SqlRow& row : tx.query(sql, params)) decisions.push_back(rowToDecision(row));
  if (decisions.empty()) return decisions;
  std::string in;
  SqlParams ids;
  for (const Decision& d : decisions) {
    ids.push_back(d.id);
    in += (in.empty() ? "$" : ", $") + std::to_string(ids.size());
  }
  const auto marks =
      tx.query("SELECT decision_id, idx, x_mm, y_mm, z_mm, label, note FROM marks WHERE decision_id IN (" + in +
                   ") ORDER BY decision_id, idx",
               ids);
  std::size_t k = 0;
  for (Decision& d : decisions) {
    for (; k < marks.size() && marks[k].getInt(0) == d.id; ++k) {
      Mark m;
      m.pointMm = {marks[k].getDouble(2), marks[k].getDouble(3), marks[k].getDouble(4)};
      if (const auto label = marks[k].getOptionalText(5)) m.label = parseStored(parseMarkLabel, *label, "mark label");
      m.note = marks[k].getOptionalText(6);
      d.marks.push_back(std::move(m));
    }
  }
  // Decisions come in id order, and the marks too; anything left over would be a mark of no listed decision.
  if (k != marks.size()) corrupt("marks out of order");
  return decisions;
}

void checkOptionalTime(const std::optional<TimeMs>& t, const char* field) {
  if (t) detail::checkTime(*t, field);
}

[[noreturn]] void rethrowAsStoreError(const SqlError& e) {
  switch (e.kind()) {
    case SqlErrorKind::kConnectionLost:
      throw StoreError(StoreErrorCode::kUnavailable, std::string("the database is unreachable: ") + e.what());
    case SqlErrorKind::kConnectionLostInCommit:
      throw StoreError(StoreErrorCode::kUnavailable,
                       std::string("the connection broke during a commit, whose outcome is unknown: ") + e.what());
    case SqlErrorKind::kCorrupt:
      throw StoreError(StoreErrorCode::kStoreCorrupt, std::string("the store is damaged: ") + e.what());
    default:
      throw StoreError(StoreErrorCode::kBackend, std::string("database error: ") + e.what());
  }
}

template <typename Body>
void runRead(detail::SqlBackend& backend, Body&& body) {
  try {
    backend.read(body);
  } catch (const SqlError& e) {
    rethrowAsStoreError(e);
  }
}

}  // namespace

struct SqlScreeningStore::AppendRequest {
  PendingAudit record;
  std::optional<AuditRecord> written;
  std::exception_ptr error;
  bool done = false;
};

struct SqlScreeningStore::AppendQueue {
  std::mutex mutex;
  std::condition_variable finished;
  std::deque<AppendRequest*> waiting;
  bool committing = false;
};

template <typename Body>
void SqlScreeningStore::writeSql(Body&& body) {
  std::vector<AuditRecord> appended;
  std::vector<AuditRecord>* const outer = std::exchange(tAppended, &appended);
  try {
    backend_->write([&](SqlTx& tx) {
      appended.clear();  // an attempt run again (a busy database, a serialisation failure) starts afresh
      body(tx);
    });
  } catch (...) {
    tAppended = outer;
    throw;
  }
  tAppended = outer;
  notifyCommitted(appended);
}

template <typename Body>
void SqlScreeningStore::write(Body&& body) {
  try {
    writeSql(std::forward<Body>(body));
  } catch (const SqlError& e) {
    rethrowAsStoreError(e);
  }
}

SqlScreeningStore::SqlScreeningStore(std::unique_ptr<detail::SqlBackend> backend)
    : backend_(std::move(backend)), appendQueue_(std::make_unique<AppendQueue>()) {}
SqlScreeningStore::~SqlScreeningStore() = default;

std::string SqlScreeningStore::describe() const { return backend_->describe(); }
int SqlScreeningStore::schemaVersion() const { return backend_->schemaVersion(); }

Bag SqlScreeningStore::insertBag(const NewBag& nb, const std::optional<std::string>& rejectReason, const Actor& actor,
                                 TimeMs nowMs) {
  detail::checkActor(actor);
  detail::checkTime(nowMs, "time");
  detail::checkNewBag(nb);
  if (rejectReason) detail::checkText(*rejectReason, "reason", kMaxRejectReasonBytes, detail::TextKind::kFreeText);
  const std::string extra =
      detail::compactJsonObject(nb.metadata.extra, "metadata.extra", kMaxMetadataExtraBytes, false);
  const Dialect dialect(backend_->dialect());
  nlohmann::json metadata = nlohmann::json::object();
  if (nb.metadata.scanner) metadata["scanner"] = *nb.metadata.scanner;
  if (nb.metadata.flight) metadata["flight"] = *nb.metadata.flight;
  if (nb.metadata.scanTimeMs) metadata["scanTimeMs"] = *nb.metadata.scanTimeMs;
  if (!extra.empty()) metadata["extra"] = nb.metadata.extra;
  nlohmann::json addedPayload{
      {"source", toString(nb.source)}, {"filePath", nb.filePath}, {"format", nb.format}, {"metadata", metadata}};
  if (nb.contentSha256) addedPayload["contentSha256"] = *nb.contentSha256;
  Bag result;
  const auto duplicate = [&] {
    return StoreError(StoreErrorCode::kDuplicateBag,
                      "a bag with file path " + detail::quoteForMessage(nb.filePath) + " is already in the store");
  };
  // A rejected bag may share its content with another (a copy kept as rejected says which).
  const bool oneOfItsContent = nb.contentSha256 && !rejectReason;
  try {
    writeSql([&](SqlTx& tx) {
      if (!tx.query("SELECT id FROM bags WHERE file_path = $1", {nb.filePath}).empty()) throw duplicate();
      if (oneOfItsContent) {
        const auto same = tx.query(std::string("SELECT ") + kBagColumns + " FROM bags WHERE content_sha256 = $1 AND " +
                                       "status <> 'rejected' ORDER BY id LIMIT 1",
                                   {*nb.contentSha256});
        if (!same.empty()) throw StoreError(StoreErrorCode::kDuplicateBag, duplicateScanMessage(rowToBag(same[0])));
      }
      const auto rows = tx.query(
          std::string("INSERT INTO bags (created_ms, source, file_path, format, scanner, flight, scan_time_ms, "
                      "extra_json, status, level, queued_ms, reject_reason, content_sha256) "
                      "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, 1, $1, $10, $11) RETURNING ") +
              kBagColumns,
          {nowMs, std::string(toString(nb.source)), nb.filePath, nb.format, detail::sqlOptional(nb.metadata.scanner),
           detail::sqlOptional(nb.metadata.flight), detail::sqlOptional(nb.metadata.scanTimeMs),
           extra.empty() ? SqlValue{} : SqlValue{extra}, std::string(rejectReason ? "rejected" : "queued"),
           detail::sqlOptional(rejectReason), detail::sqlOptional(nb.contentSha256)});
      result = rowToBag(rows.at(0));
      std::vector<PendingAudit> audit{pending(actor, result.id, kActionBagAdded, addedPayload, nowMs)};
      if (rejectReason) {
        audit.push_back(pending(actor, result.id, kActionBagRejected,
                                {{"reason", *rejectReason}, {"previousStatus", "new"}}, nowMs));
      }
      appendChained(tx, dialect, audit);
    });
  } catch (const SqlError& e) {
    // Two servers adding the same path (or the same scan) at once: a unique index answers for the second.
    if (e.kind() == SqlErrorKind::kUniqueViolation) {
      if (oneOfItsContent) {
        if (const auto earlier = findBagByContent(*nb.contentSha256)) {
          throw StoreError(StoreErrorCode::kDuplicateBag, duplicateScanMessage(*earlier));
        }
      }
      throw duplicate();
    }
    rethrowAsStoreError(e);
  }
  return result;
}

Bag SqlScreeningStore::addBag(const NewBag& bag, const Actor& actor, TimeMs nowMs) {
  return insertBag(bag, std::nullopt, actor, nowMs);
}

Bag SqlScreeningStore::addRejectedBag(const NewBag& bag, std::string_view reason, const Actor& actor, TimeMs nowMs) {
  return insertBag(bag, std::string(reason), actor, nowMs);
}

Bag SqlScreeningStore::rejectBag(BagId id, std::string_view reason, const Actor& actor, TimeMs nowMs) {
  detail::checkActor(actor);
  detail::checkTime(nowMs, "time");
  detail::checkText(reason, "reason", kMaxRejectReasonBytes, detail::TextKind::kFreeText);
  if (actor.role != Role::kSystem && actor.role != Role::kSupervisor) {
    throw StoreError(StoreErrorCode::kNotPermitted, "only the system or a supervisor may reject a bag");
  }
  const Dialect dialect(backend_->dialect());
  Bag result;
  write([&](SqlTx& tx) {
    const auto [bag, token] = lockBag(tx, dialect, id);
    if (bag.status == BagStatus::kDecided) {
      throw StoreError(StoreErrorCode::kAlreadyDecided, "bag " + std::to_string(id) + " is already decided");
    }
    if (bag.status == BagStatus::kRejected) {
      throw StoreError(StoreErrorCode::kBagRejected, "bag " + std::to_string(id) + " is already rejected");
    }
    result = rowToBag(tx.query(std::string("UPDATE bags SET status = 'rejected', reject_reason = $2, ") + kClearHolder +
                                   " WHERE id = $1 RETURNING " + kBagColumns,
                               {id, std::string(reason)})
                          .at(0));
    nlohmann::json payload{{"reason", reason}, {"previousStatus", toString(bag.status)}, {"level", bag.level}};
    if (bag.holder) payload["holder"] = bag.holder->user;
    appendChained(tx, dialect, {pending(actor, id, kActionBagRejected, payload, nowMs)});
  });
  return result;
}

std::optional<Bag> SqlScreeningStore::getBag(BagId id) {
  std::optional<Bag> bag;
  runRead(*backend_, [&](SqlTx& tx) { bag = selectBag(tx, id, ""); });
  return bag;
}

std::optional<Bag> SqlScreeningStore::findBagByContent(std::string_view contentSha256) {
  if (!detail::isSha256Hex(contentSha256)) {
    throw StoreError(StoreErrorCode::kInvalidInput, "contentSha256 is not 64 lowercase hex digits");
  }
  std::optional<Bag> bag;
  runRead(*backend_, [&](SqlTx& tx) {
    bag.reset();
    const auto rows = tx.query(std::string("SELECT ") + kBagColumns +
                                   " FROM bags WHERE content_sha256 = $1 AND status <> 'rejected' ORDER BY id LIMIT 1",
                               {std::string(contentSha256)});
    if (!rows.empty()) bag = rowToBag(rows[0]);
  });
  return bag;
}

std::optional<Bag> SqlScreeningStore::findBagByPath(std::string_view filePath) {
  detail::checkText(filePath, "filePath", kMaxFilePathBytes, detail::TextKind::kName);
  std::optional<Bag> bag;
  runRead(*backend_, [&](SqlTx& tx) {
    const auto rows =
        tx.query(std::string("SELECT ") + kBagColumns + " FROM bags WHERE file_path = $1", {std::string(filePath)});
    if (!rows.empty()) bag = rowToBag(rows[0]);
  });
  return bag;
}

BagPage SqlScreeningStore::listBags(const BagFilter& filter) {
  detail::checkPageLimit(filter.limit);
  if (filter.level) detail::checkLevel(*filter.level);
  Where where;
  if (filter.status) where.add("status = ?", std::string(toString(*filter.status)));
  if (filter.level) where.add("level = ?", std::int64_t{*filter.level});
  if (filter.afterId) where.add("id > ?", *filter.afterId);
  const std::string limit = where.param(std::int64_t{filter.limit});
  BagPage page;
  runRead(*backend_, [&](SqlTx& tx) {
    page.bags.clear();
    for (const SqlRow& row :
         tx.query(std::string("SELECT ") + kBagColumns + " FROM bags" + where.sql() + " ORDER BY id LIMIT " + limit,
                  where.params())) {
      page.bags.push_back(rowToBag(row));
    }
  });
  if (static_cast<int>(page.bags.size()) == filter.limit) page.nextAfterId = page.bags.back().id;
  return page;
}

std::optional<Claim> SqlScreeningStore::claimNext(const Actor& actor, int level, std::int64_t leaseMs, TimeMs nowMs) {
  detail::checkActor(actor);
  detail::checkLevel(level);
  detail::checkLeaseMs(leaseMs);
  detail::checkTime(nowMs, "time");
  if (!mayScreenLevel(actor.role, level)) {
    throw StoreError(StoreErrorCode::kNotPermitted, "the role " + std::string(toString(actor.role)) +
                                                        " may not screen level " + std::to_string(level));
  }
  const Dialect dialect(backend_->dialect());
  std::optional<Claim> claim;
  write([&](SqlTx& tx) {
    claim.reset();
    std::vector<PendingAudit> audit;
    dialect.lockUser(tx, actor.user);
    if (const auto held = liveHolding(tx, dialect, actor, nowMs, audit)) {
      const Bag& bag = held->first;
      if (bag.level != level) {
        throw StoreError(StoreErrorCode::kAlreadyHolding,
                         "you hold bag " + std::to_string(bag.id) + " at level " + std::to_string(bag.level) +
                             "; decide or release it before taking a level-" + std::to_string(level) + " bag");
      }
      claim = Claim{bag, {bag.id, held->second, bag.holder->leaseExpiresMs}, true};
      return;
    }
    expireLeases(tx, dialect, nowMs, audit);
    const auto candidates =
        tx.query(std::string("SELECT id FROM bags WHERE status = 'queued' AND level = $1 AND NOT EXISTS "
                             "(SELECT 1 FROM decisions d WHERE d.bag_id = bags.id AND d.user_name = $2) "
                             "ORDER BY queued_ms, id LIMIT 1") +
                     dialect.lockRowSkipLocked(),
                 {std::int64_t{level}, actor.user});
    if (!candidates.empty()) {
      const BagId id = candidates[0].getInt(0);
      const std::string token = newLeaseToken();
      const TimeMs expiresMs = nowMs + leaseMs;
      const auto assigned = tx.query(
          std::string("UPDATE bags SET status = 'assigned', holder = $2, holder_role = $3, lease_token = $4, "
                      "assigned_ms = $5, lease_expires_ms = $6 WHERE id = $1 AND status = 'queued' RETURNING ") +
              kBagColumns,
          {id, actor.user, std::string(toString(actor.role)), token, nowMs, expiresMs});
      if (assigned.size() != 1) throw SqlError(SqlErrorKind::kRetryable, "the chosen bag changed under the claim");
      audit.push_back(pending(actor, id, kActionBagAssigned, {{"level", level}, {"leaseExpiresMs", expiresMs}}, nowMs));
      claim = Claim{rowToBag(assigned[0]), {id, token, expiresMs}, false};
    }
    appendChained(tx, dialect, audit);
  });
  return claim;
}

Claim SqlScreeningStore::claimBag(BagId id, const Actor& actor, int level, std::int64_t leaseMs, TimeMs nowMs) {
  detail::checkActor(actor);
  detail::checkLevel(level);
  detail::checkLeaseMs(leaseMs);
  detail::checkTime(nowMs, "time");
  if (id <= 0) throw StoreError(StoreErrorCode::kInvalidInput, "bagId must be a positive integer");
  if (!mayScreenLevel(actor.role, level)) {
    throw StoreError(StoreErrorCode::kNotPermitted, "the role " + std::string(toString(actor.role)) +
                                                        " may not screen level " + std::to_string(level));
  }
  if (level != 2) {
    // Level-1 bags go out in queue order only: no screener picks which bags they screen (or skip).
    throw StoreError(StoreErrorCode::kNotPermitted, "only a level-2 bag is taken by its id; level 1 goes in queue order");
  }
  const Dialect dialect(backend_->dialect());
  const std::string name = "bag " + std::to_string(id);
  Claim claim;
  write([&](SqlTx& tx) {
    std::vector<PendingAudit> audit;
    dialect.lockUser(tx, actor.user);
    // Waits for a claim of the same bag in flight (never skips it): the second of two claims sees it taken.
    auto [bag, token] = lockBag(tx, dialect, id);
    if (bag.status == BagStatus::kAssigned && bag.holder->leaseExpiresMs <= nowMs) {
      requeueExpired(tx, bag, nowMs, audit);
      bag.status = BagStatus::kQueued;
      bag.holder.reset();
    }
    if (bag.status == BagStatus::kAssigned && bag.holder->user == actor.user && bag.level == level) {
      claim = Claim{bag, {bag.id, token, bag.holder->leaseExpiresMs}, true};
      return;
    }
    if (bag.status == BagStatus::kDecided) {
      throw StoreError(StoreErrorCode::kAlreadyDecided,
                       name + " is already decided (" + std::string(toString(*bag.finalVerdict)) + ")");
    }
    if (bag.status == BagStatus::kRejected) {
      throw StoreError(StoreErrorCode::kBagRejected, name + " was rejected by the loader: " + bag.rejectReason.value_or(""));
    }
    if (const auto held = liveHolding(tx, dialect, actor, nowMs, audit)) {
      throw StoreError(StoreErrorCode::kAlreadyHolding,
                       "you hold bag " + std::to_string(held->first.id) + " at level " +
                           std::to_string(held->first.level) + "; decide or release it before taking " + name);
    }
    if (bag.status == BagStatus::kAssigned) {
      throw StoreError(StoreErrorCode::kBagUnavailable,
                       name + " is held by " + bag.holder->user + " until " + formatUtcMs(bag.holder->leaseExpiresMs));
    }
    if (bag.level != level) {
      throw StoreError(StoreErrorCode::kBagUnavailable, name + " waits at level " + std::to_string(bag.level) +
                                                            ", not level " + std::to_string(level));
    }
    if (!tx.query("SELECT 1 FROM decisions WHERE bag_id = $1 AND user_name = $2", {id, actor.user}).empty()) {
      throw StoreError(StoreErrorCode::kNotPermitted,
                       "you decided " + name + " at level 1; another screener decides it at level 2");
    }
    expireLeases(tx, dialect, nowMs, audit);
    const std::string newToken = newLeaseToken();
    const TimeMs expiresMs = nowMs + leaseMs;
    const auto assigned = tx.query(
        std::string("UPDATE bags SET status = 'assigned', holder = $2, holder_role = $3, lease_token = $4, "
                    "assigned_ms = $5, lease_expires_ms = $6 WHERE id = $1 AND status = 'queued' RETURNING ") +
            kBagColumns,
        {id, actor.user, std::string(toString(actor.role)), newToken, nowMs, expiresMs});
    if (assigned.size() != 1) throw SqlError(SqlErrorKind::kRetryable, "the named bag changed under the claim");
    audit.push_back(pending(actor, id, kActionBagAssigned,
                            {{"level", level}, {"leaseExpiresMs", expiresMs}, {"byId", true}}, nowMs));
    claim = Claim{rowToBag(assigned[0]), {id, newToken, expiresMs}, false};
    appendChained(tx, dialect, audit);
  });
  return claim;
}

Lease SqlScreeningStore::renewLease(BagId id, const Actor& actor, std::string_view leaseToken, std::int64_t leaseMs,
                                    TimeMs nowMs) {
  detail::checkActor(actor);
  detail::checkLeaseMs(leaseMs);
  detail::checkTime(nowMs, "time");
  const Dialect dialect(backend_->dialect());
  Lease lease;
  write([&](SqlTx& tx) {
    const auto [bag, token] = lockBag(tx, dialect, id);
    requireHolder(bag, token, actor, leaseToken, nowMs);
    const TimeMs expiresMs = nowMs + leaseMs;
    tx.execute("UPDATE bags SET lease_expires_ms = $2 WHERE id = $1", {id, expiresMs});
    appendChained(
        tx, dialect,
        {pending(actor, id, kActionLeaseRenewed, {{"level", bag.level}, {"leaseExpiresMs", expiresMs}}, nowMs)});
    lease = {id, token, expiresMs};
  });
  return lease;
}

void SqlScreeningStore::release(BagId id, const Actor& actor, std::string_view leaseToken, TimeMs nowMs) {
  detail::checkActor(actor);
  detail::checkTime(nowMs, "time");
  const Dialect dialect(backend_->dialect());
  write([&](SqlTx& tx) {
    const auto [bag, token] = lockBag(tx, dialect, id);
    requireHolder(bag, token, actor, leaseToken, nowMs);
    tx.execute(std::string("UPDATE bags SET status = 'queued', ") + kClearHolder + " WHERE id = $1", {id});
    appendChained(tx, dialect,
                  {pending(actor, id, kActionLeaseReleased,
                           {{"level", bag.level}, {"heldMs", nowMs - bag.holder->assignedMs}}, nowMs)});
  });
}

int SqlScreeningStore::sweepExpiredLeases(TimeMs nowMs) {
  detail::checkTime(nowMs, "time");
  const Dialect dialect(backend_->dialect());
  int count = 0;
  write([&](SqlTx& tx) {
    std::vector<PendingAudit> audit;
    count = expireLeases(tx, dialect, nowMs, audit);
    appendChained(tx, dialect, audit);
  });
  return count;
}

DecisionOutcome SqlScreeningStore::decide(BagId id, const Actor& actor, std::string_view leaseToken, Verdict verdict,
                                          const std::vector<Mark>& marks, TimeMs nowMs,
                                          const std::optional<Viewing>& viewing,
                                          std::optional<TimeMs> timeOnBagStoppedMs) {
  detail::checkActor(actor);
  detail::checkTime(nowMs, "time");
  detail::checkMarks(verdict, marks);
  const Dialect dialect(backend_->dialect());
  nlohmann::json marksJson = nlohmann::json::array();
  for (const Mark& m : marks) marksJson.push_back(markToJson(m));
  DecisionOutcome outcome;
  write([&](SqlTx& tx) {
    const auto [bag, token] = lockBag(tx, dialect, id);
    if (bag.level == 2 && (!bag.holder || bag.holder->user != actor.user)) {
      // A screener coming back to a bag they decided: at level 1 (it went on, or has been decided since), or at
      // level 2 (the final verdict). The message names the level of their own decision, the latest first.
      const auto mine = tx.query(
          "SELECT level, verdict FROM decisions WHERE bag_id = $1 AND user_name = $2 ORDER BY level DESC", {id, actor.user});
      if (!mine.empty()) {
        const std::int64_t level = mine[0].getInt(0);
        const std::string next = bag.status == BagStatus::kDecided
                                     ? "it is decided (" + std::string(toString(*bag.finalVerdict)) + ")"
                                     : "it went on to level 2";
        throw StoreError(StoreErrorCode::kAlreadyDecided, "you decided bag " + std::to_string(id) + " at level " +
                                                              std::to_string(level) + " (" + mine[0].getText(1) +
                                                              "); " + next);
      }
    }
    requireHolder(bag, token, actor, leaseToken, nowMs);
    if (!mayScreenLevel(actor.role, bag.level)) {
      throw StoreError(StoreErrorCode::kNotPermitted, "the role " + std::string(toString(actor.role)) +
                                                          " may not decide at level " + std::to_string(bag.level));
    }
    Decision d;
    d.bagId = id;
    d.level = bag.level;
    d.user = actor.user;
    d.role = actor.role;
    d.verdict = verdict;
    d.assignedMs = bag.holder->assignedMs;
    d.decidedMs = nowMs;
    d.durationMs = std::max<std::int64_t>(0, std::min(nowMs, timeOnBagStoppedMs.value_or(nowMs)) - d.assignedMs);
    d.marks = marks;
    d.id = tx.query(
                 "INSERT INTO decisions (bag_id, level, user_name, role, verdict, assigned_ms, decided_ms, "
                 "duration_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, $8) RETURNING id",
                 {id, std::int64_t{d.level}, d.user, std::string(toString(d.role)), std::string(toString(verdict)),
                  d.assignedMs, d.decidedMs, d.durationMs})
               .at(0)
               .getInt(0);
    if (!marks.empty()) {
      std::string sql = "INSERT INTO marks (decision_id, idx, x_mm, y_mm, z_mm, label, note) VALUES ";
      SqlParams params;
      for (std::size_t i = 0; i < marks.size(); ++i) {
        const std::size_t base = params.size();
        sql += i == 0 ? "(" : ", (";
        for (std::size_t k = 1; k <= 7; ++k) sql += (k == 1 ? "$" : ", $") + std::to_string(base + k);
        sql += ")";
        const Mark& m = marks[i];
        params.insert(params.end(),
                      {d.id, static_cast<std::int64_t>(i), m.pointMm[0], m.pointMm[1], m.pointMm[2],
                       m.label ? SqlValue{std::string(toString(*m.label))} : SqlValue{}, detail::sqlOptional(m.note)});
      }
      tx.execute(sql, params);
    }
    const bool toLevel2 = bag.level == 1 && verdict == Verdict::kSuspect;
    const auto after =
        toLevel2 ? tx.query(std::string("UPDATE bags SET status = 'queued', level = 2, queued_ms = $2, ") +
                                kClearHolder + " WHERE id = $1 RETURNING " + kBagColumns,
                            {id, nowMs})
                 : tx.query(std::string("UPDATE bags SET status = 'decided', final_verdict = $2, decided_ms = $3, ") +
                                kClearHolder + " WHERE id = $1 RETURNING " + kBagColumns,
                            {id, std::string(toString(verdict)), nowMs});
    nlohmann::json payload{{"decisionId", d.id},
                           {"level", d.level},
                           {"verdict", toString(verdict)},
                           {"durationMs", d.durationMs},
                           {"marks", marksJson},
                           {"next", toLevel2 ? "level2" : "final"}};
    if (viewing) {
      payload["viewing"] = {{"frames", viewing->frames},
                            {"lensFrames", viewing->lensFrames},
                            {"viewedMs", viewing->viewedMs},
                            {"lensUsed", viewing->lensFrames > 0}};
    }
    appendChained(tx, dialect, {pending(actor, id, kActionBagDecided, payload, nowMs)});
    outcome = {d, rowToBag(after.at(0))};
  });
  return outcome;
}

QueueCounts SqlScreeningStore::queueCounts() {
  QueueCounts counts;
  runRead(*backend_, [&](SqlTx& tx) {
    counts = {};
    for (const SqlRow& row : tx.query("SELECT status, level, final_verdict, COUNT(*), MIN(queued_ms) FROM bags "
                                      "GROUP BY status, level, final_verdict")) {
      const BagStatus status = parseStored(parseBagStatus, row.getText(0), "bag status");
      LevelCounts& level = row.getInt(1) == 2 ? counts.level2 : counts.level1;
      const std::int64_t n = row.getInt(3);
      switch (status) {
        case BagStatus::kQueued:
          level.queued += n;
          level.oldestQueuedMs = row.getOptionalInt(4);
          break;
        case BagStatus::kAssigned:
          level.assigned += n;
          break;
        case BagStatus::kDecided:
          (row.getOptionalText(2).value_or("") == "suspect" ? counts.decidedSuspect : counts.decidedClear) += n;
          break;
        case BagStatus::kRejected:
          counts.rejected += n;
          break;
      }
    }
  });
  return counts;
}

std::vector<Holding> SqlScreeningStore::listHoldings() {
  std::vector<Holding> holdings;
  runRead(*backend_, [&](SqlTx& tx) {
    holdings.clear();
    for (const SqlRow& row : tx.query("SELECT id, level, holder, holder_role, assigned_ms, lease_expires_ms FROM bags "
                                      "WHERE status = 'assigned' ORDER BY assigned_ms, id LIMIT $1",
                                      {std::int64_t{kMaxHoldingsListed}})) {
      Holding h;
      h.bagId = row.getInt(0);
      h.level = static_cast<int>(row.getInt(1));
      h.holder.user = row.getText(2);
      h.holder.role = parseStored(parseRole, row.getText(3), "holder role");
      h.holder.assignedMs = row.getInt(4);
      h.holder.leaseExpiresMs = row.getInt(5);
      holdings.push_back(std::move(h));
    }
  });
  return holdings;
}

DecisionPage SqlScreeningStore::listDecisions(const DecisionFilter& filter) {
  detail::checkPageLimit(filter.limit);
  if (filter.level) detail::checkLevel(*filter.level);
  if (filter.user) detail::checkText(*filter.user, "user", kMaxUserBytes, detail::TextKind::kName);
  checkOptionalTime(filter.fromMs, "from");
  checkOptionalTime(filter.toMs, "to");
  Where where;
  if (filter.bagId) where.add("bag_id = ?", *filter.bagId);
  if (filter.user) where.add("user_name = ?", *filter.user);
  if (filter.level) where.add("level = ?", std::int64_t{*filter.level});
  if (filter.verdict) where.add("verdict = ?", std::string(toString(*filter.verdict)));
  if (filter.fromMs) where.add("decided_ms >= ?", *filter.fromMs);
  if (filter.toMs) where.add("decided_ms < ?", *filter.toMs);
  if (filter.afterId) where.add("id > ?", *filter.afterId);
  const std::string limit = where.param(std::int64_t{filter.limit});
  DecisionPage page;
  runRead(*backend_, [&](SqlTx& tx) {
    page.decisions = selectDecisions(
        tx, std::string("SELECT ") + kDecisionColumns + " FROM decisions" + where.sql() + " ORDER BY id LIMIT " + limit,
        where.params());
  });
  if (static_cast<int>(page.decisions.size()) == filter.limit) page.nextAfterId = page.decisions.back().id;
  return page;
}

std::optional<BagHistory> SqlScreeningStore::bagHistory(BagId id) {
  std::optional<BagHistory> history;
  runRead(*backend_, [&](SqlTx& tx) {
    history.reset();
    const auto bag = selectBag(tx, id, "");
    if (!bag) return;
    BagHistory h;
    h.bag = *bag;
    h.decisions = selectDecisions(
        tx, std::string("SELECT ") + kDecisionColumns + " FROM decisions WHERE bag_id = $1 ORDER BY id", {id});
    for (const SqlRow& row :
         tx.query(std::string("SELECT ") + kAuditColumns + " FROM audit WHERE bag_id = $1 ORDER BY seq LIMIT $2",
                  {id, std::int64_t{kMaxHistoryAuditRecords + 1}})) {
      h.audit.push_back(rowToAudit(row));
    }
    if (h.audit.size() > static_cast<std::size_t>(kMaxHistoryAuditRecords)) {
      h.audit.pop_back();
      h.auditTruncated = true;
    }
    history = std::move(h);
  });
  return history;
}

std::vector<ScreenerFigures> SqlScreeningStore::screenerFigures(TimeMs fromMs, TimeMs toMs) {
  detail::checkTime(fromMs, "from");
  detail::checkTime(toMs, "to");
  std::vector<ScreenerFigures> figures;
  runRead(*backend_, [&](SqlTx& tx) {
    figures.clear();
    for (const SqlRow& row :
         tx.query("SELECT user_name, level, COUNT(*), SUM(CASE WHEN verdict = 'clear' THEN 1 ELSE 0 END), "
                  "SUM(CASE WHEN verdict = 'suspect' THEN 1 ELSE 0 END), SUM(duration_ms), MAX(duration_ms) "
                  "FROM decisions WHERE decided_ms >= $1 AND decided_ms < $2 GROUP BY user_name, level",
                  {fromMs, toMs})) {
      ScreenerFigures f;
      f.user = row.getText(0);
      f.level = static_cast<int>(row.getInt(1));
      f.decisions = row.getInt(2);
      f.clear = row.getInt(3);
      f.suspect = row.getInt(4);
      f.totalDurationMs = row.getInt(5);
      f.maxDurationMs = row.getInt(6);
      figures.push_back(std::move(f));
    }
  });
  // Byte order of names, the same on both databases whatever their collation.
  std::sort(figures.begin(), figures.end(), [](const ScreenerFigures& a, const ScreenerFigures& b) {
    return a.user != b.user ? a.user < b.user : a.level < b.level;
  });
  return figures;
}

AuditRecord SqlScreeningStore::appendAudit(const AuditEntry& entry, TimeMs nowMs) {
  detail::checkActor(entry.actor);
  detail::checkTime(nowMs, "time");
  detail::checkAuditAction(entry.action);
  if (isStoreAction(entry.action)) {
    throw StoreError(StoreErrorCode::kNotPermitted,
                     "the action " + entry.action + " is written by the store itself, with its state change");
  }
  AppendRequest request{{nowMs, entry.actor.user, std::string(toString(entry.actor.role)), entry.bagId, entry.action,
                         detail::compactJsonObject(entry.payload, "payload", kMaxAuditPayloadBytes, true)},
                        std::nullopt,
                        nullptr,
                        false};
  // The first caller to find no commit under way commits everything waiting (its own request among them, in
  // arrival order); the others wait for the outcome of theirs.
  AppendQueue& q = *appendQueue_;
  std::unique_lock lock(q.mutex);
  q.waiting.push_back(&request);
  while (!request.done) {
    if (q.committing) {
      q.finished.wait(lock);
      continue;
    }
    q.committing = true;
    std::vector<AppendRequest*> batch;
    while (!q.waiting.empty() && batch.size() < kMaxAppendsPerCommit) {
      batch.push_back(q.waiting.front());
      q.waiting.pop_front();
    }
    lock.unlock();
    appendBatch(batch);
    lock.lock();
    for (AppendRequest* r : batch) r->done = true;
    q.committing = false;
    q.finished.notify_all();
  }
  if (request.error) std::rethrow_exception(request.error);
  return *request.written;
}

// One transaction for the batch; a request naming an unknown bag fails alone, a failed commit fails them all.
void SqlScreeningStore::appendBatch(const std::vector<AppendRequest*>& batch) {
  const Dialect dialect(backend_->dialect());
  std::vector<std::optional<AuditRecord>> written;
  std::set<BagId> known;
  try {
    write([&](SqlTx& tx) {
      std::string in;
      SqlParams ids;
      for (const AppendRequest* r : batch) {
        if (!r->record.bagId) continue;
        ids.push_back(*r->record.bagId);
        in += (in.empty() ? "$" : ", $") + std::to_string(ids.size());
      }
      known.clear();
      if (!ids.empty()) {
        for (const SqlRow& row : tx.query("SELECT id FROM bags WHERE id IN (" + in + ")", ids)) {
          known.insert(row.getInt(0));
        }
      }
      std::vector<PendingAudit> records;
      for (const AppendRequest* r : batch) {
        if (!r->record.bagId || known.count(*r->record.bagId)) records.push_back(r->record);
      }
      const std::vector<AuditRecord> chained = appendChained(tx, dialect, records);
      written.assign(batch.size(), std::nullopt);
      std::size_t k = 0;
      for (std::size_t i = 0; i < batch.size(); ++i) {
        if (!batch[i]->record.bagId || known.count(*batch[i]->record.bagId)) written[i] = chained.at(k++);
      }
    });
  } catch (...) {
    for (AppendRequest* r : batch) r->error = std::current_exception();
    return;
  }
  for (std::size_t i = 0; i < batch.size(); ++i) {
    if (written[i]) {
      batch[i]->written = std::move(written[i]);
    } else {
      batch[i]->error = std::make_exception_ptr(
          StoreError(StoreErrorCode::kUnknownBag, "there is no bag " + std::to_string(*batch[i]->record.bagId)));
    }
  }
}

std::vector<AuditRecord> SqlScreeningStore::listAudit(const AuditFilter& filter) {
  detail::checkPageLimit(filter.limit);
  if (filter.user) detail::checkText(*filter.user, "user", kMaxUserBytes, detail::TextKind::kName);
  if (filter.actionPrefix) detail::checkText(*filter.actionPrefix, "action", kMaxAuditActionBytes, detail::TextKind::kName);
  checkOptionalTime(filter.fromMs, "from");
  checkOptionalTime(filter.toMs, "to");
  Where where;
  if (filter.bagId) where.add("bag_id = ?", *filter.bagId);
  if (filter.user) where.add("user_name = ?", *filter.user);
  // substr, not LIKE: '_' in an action is no wildcard. Both SQLite and PostgreSQL count from 1.
  if (filter.actionPrefix) {
    where.add("substr(action, 1, " + std::to_string(filter.actionPrefix->size()) + ") = ?", *filter.actionPrefix);
  }
  if (filter.fromMs) where.add("time_ms >= ?", *filter.fromMs);
  if (filter.toMs) where.add("time_ms < ?", *filter.toMs);
  if (filter.afterSeq) where.add("seq > ?", *filter.afterSeq);
  const std::string limit = where.param(std::int64_t{filter.limit});
  std::vector<AuditRecord> records;
  runRead(*backend_, [&](SqlTx& tx) {
    records.clear();
    for (const SqlRow& row :
         tx.query(std::string("SELECT ") + kAuditColumns + " FROM audit" + where.sql() + " ORDER BY seq LIMIT " + limit,
                  where.params())) {
      records.push_back(rowToAudit(row));
    }
  });
  return records;
}

AuditVerification SqlScreeningStore::verifyAudit() {
  AuditVerification v;
  runRead(*backend_, [&](SqlTx& tx) {
    const auto head = tx.query("SELECT last_seq, last_hash FROM audit_head WHERE id = 1");
    v.headSeq = head.empty() ? -1 : head[0].getInt(0);
    v.headHash = head.empty() ? "" : head[0].getText(1);
  });
  if (v.headSeq < 0) {
    v.reason = "the audit head row is missing";
    return v;
  }
  // Records up to the head read above are committed and fixed; later appends are beyond what is checked here.
  std::int64_t expected = 1;
  std::string prev(kGenesisHash);
  auto fail = [&](std::int64_t seq, std::string reason) {
    v.badSeq = seq;
    v.reason = std::move(reason);
    return v;
  };
  for (;;) {
    std::vector<AuditRecord> page;
    runRead(*backend_, [&](SqlTx& tx) {
      page.clear();
      for (const SqlRow& row :
           tx.query(std::string("SELECT ") + kAuditColumns + " FROM audit WHERE seq >= $1 ORDER BY seq LIMIT $2",
                    {expected, std::int64_t{kVerifyPageRecords}})) {
        page.push_back(rowToAudit(row));
      }
    });
    for (const AuditRecord& r : page) {
      if (r.seq > v.headSeq) break;
      if (r.seq != expected) {
        return fail(expected, "record " + std::to_string(expected) + " is missing (the next stored record is " +
                                  std::to_string(r.seq) + ")");
      }
      if (r.prevHash != prev) {
        return fail(r.seq, "record " + std::to_string(r.seq) + " does not chain: its prev_hash " + r.prevHash +
                               " is not record " + std::to_string(r.seq - 1) + "'s hash " + prev);
      }
      const std::string hash = auditRecordHash(r);
      if (hash != r.hash) {
        return fail(r.seq, "record " + std::to_string(r.seq) +
                               " was changed after it was written: its content hashes to " + hash +
                               ", its stored hash is " + r.hash);
      }
      prev = r.hash;
      ++expected;
      ++v.records;
    }
    if (page.empty() || page.back().seq >= v.headSeq || static_cast<int>(page.size()) < kVerifyPageRecords) break;
  }
  if (expected - 1 != v.headSeq) {
    return fail(expected, "the chain ends at record " + std::to_string(expected - 1) + " but its head says " +
                              std::to_string(v.headSeq) + ": records from " + std::to_string(expected) +
                              " on were deleted");
  }
  if (prev != v.headHash) {
    return fail(v.headSeq, "the last record's hash " + prev + " is not the head's " + v.headHash);
  }
  try {
    verifyTables(v);
  } catch (const StoreError& e) {
    // A value no store writes (a verdict column holding 'maybe'): damage, reported as the verification's outcome.
    if (e.code() != StoreErrorCode::kStoreCorrupt) throw;
    v.reason = std::string("the tables cannot be read back: ") + e.what();
    return v;
  }
  v.ok = !v.badSeq && !v.difference;
  return v;
}

namespace {

// The store's own actions as an SQL list: the table pass reads only these (the others change no row).
const std::string& storeActionsSql() {
  static const std::string kList = [] {
    std::string list;
    for (const std::string_view a : {kActionBagAdded, kActionBagRejected, kActionBagAssigned, kActionLeaseRenewed,
                                     kActionLeaseReleased, kActionLeaseExpired, kActionBagDecided}) {
      list += (list.empty() ? "'" : ", '") + std::string(a) + "'";
    }
    return list;
  }();
  return kList;
}

template <typename Rows>
void checkPageRows(const Rows& rows, const char* table, BagId lo, BagId hi) {
  if (rows.size() > static_cast<std::size_t>(kMaxVerifyRowsPerPage)) {
    corrupt("more than " + std::to_string(kMaxVerifyRowsPerPage) + " rows of " + table + " for the bags after " +
            std::to_string(lo) + " up to " + std::to_string(hi) + ", far beyond what the store writes");
  }
}

}  // namespace

// Pages through the bags by id; each page is one read transaction holding the bags, the decisions and marks that
// name them, and the store's records of them up to that snapshot's head, so that a server writing meanwhile is
// seen consistently. Records past the head that the chain pass verified are checked against their own hash.
void SqlScreeningStore::verifyTables(AuditVerification& v) {
  const std::int64_t verifiedSeq = v.headSeq;
  const std::string limit = std::to_string(kMaxVerifyRowsPerPage + 1);
  const std::string maxIdx = std::to_string(kMaxMarksPerDecision);
  BagId after = 0;
  for (;;) {
    std::vector<detail::BagRows> bags;
    std::map<BagId, std::vector<AuditRecord>> records;
    BagId hi = 0;
    std::int64_t pageBags = 0, pageDecisions = 0, pageMarks = 0;
    runRead(*backend_, [&](SqlTx& tx) {
      bags.clear();
      records.clear();
      pageBags = pageDecisions = pageMarks = 0;
      const auto head = tx.query("SELECT last_seq FROM audit_head WHERE id = 1");
      if (head.empty()) corrupt("the audit head row is missing");
      const std::int64_t snapshotSeq = head[0].getInt(0);
      const auto bagRows =
          tx.query(std::string("SELECT ") + kBagColumns + " FROM bags WHERE id > $1 ORDER BY id LIMIT $2",
                   {after, std::int64_t{kVerifyPageBags}});
      if (bagRows.empty()) return;
      hi = bagRows.back().getInt(0);
      std::map<BagId, detail::BagRows> byId;
      for (const SqlRow& row : bagRows) {
        Bag bag = rowToBag(row);
        detail::BagRows& r = byId[bag.id];
        r.id = bag.id;
        r.bag = std::move(bag);
        ++pageBags;
      }
      const SqlParams range{after, hi};
      const auto decisionRows = tx.query(std::string("SELECT ") + kDecisionColumns +
                                             " FROM decisions WHERE bag_id > $1 AND bag_id <= $2 ORDER BY id LIMIT " +
                                             limit,
                                         range);
      checkPageRows(decisionRows, "decisions", after, hi);
      std::map<DecisionId, detail::StoredDecision*> decisionsById;
      for (const SqlRow& row : decisionRows) {
        Decision d = rowToDecision(row);
        detail::BagRows& r = byId[d.bagId];
        r.id = d.bagId;
        r.decisions.push_back({std::move(d), {}});
        ++pageDecisions;
      }
      for (auto& [id, r] : byId) {
        for (detail::StoredDecision& d : r.decisions) decisionsById[d.decision.id] = &d;
      }
      // idx beyond the largest a decision may hold is left to the pass over rows of no bag below.
      const auto markRows = tx.query(
          "SELECT decision_id, idx, x_mm, y_mm, z_mm, label, note FROM marks WHERE decision_id IN "
          "(SELECT id FROM decisions WHERE bag_id > $1 AND bag_id <= $2) AND idx >= 0 AND idx <= " +
              maxIdx + " ORDER BY decision_id, idx LIMIT " + limit,
          range);
      checkPageRows(markRows, "marks", after, hi);
      for (const SqlRow& row : markRows) {
        detail::StoredMark m;
        m.idx = row.getInt(1);
        m.mark.pointMm = {row.getDouble(2), row.getDouble(3), row.getDouble(4)};
        if (const auto label = row.getOptionalText(5)) m.mark.label = parseStored(parseMarkLabel, *label, "mark label");
        m.mark.note = row.getOptionalText(6);
        const auto owner = decisionsById.find(row.getInt(0));
        if (owner == decisionsById.end()) corrupt("a mark of no decision read in the same snapshot");
        owner->second->marks.push_back(std::move(m));
        ++pageMarks;
      }
      const auto auditRows =
          tx.query(std::string("SELECT ") + kAuditColumns +
                       " FROM audit WHERE bag_id > $1 AND bag_id <= $2 AND seq <= $3 AND action IN (" +
                       storeActionsSql() + ") ORDER BY bag_id, seq LIMIT " + limit,
                   {after, hi, snapshotSeq});
      checkPageRows(auditRows, "audit records", after, hi);
      for (const SqlRow& row : auditRows) {
        AuditRecord r = rowToAudit(row);
        const BagId id = *r.bagId;
        byId[id].id = id;
        records[id].push_back(std::move(r));
      }
      for (auto& [id, r] : byId) bags.push_back(std::move(r));
    });
    if (bags.empty()) break;
    v.bags += pageBags;
    v.decisions += pageDecisions;
    v.marks += pageMarks;
    const detail::DecisionLookup findDecision = [this](DecisionId id) {
      std::optional<Decision> found;
      runRead(*backend_, [&](SqlTx& tx) {
        const auto rows = tx.query(std::string("SELECT ") + kDecisionColumns + " FROM decisions WHERE id = $1", {id});
        found = rows.empty() ? std::nullopt : std::optional<Decision>(rowToDecision(rows[0]));
      });
      return found;
    };
    static const std::vector<AuditRecord> kNone;
    for (const detail::BagRows& r : bags) {
      const auto it = records.find(r.id);
      const std::vector<AuditRecord>& own = it == records.end() ? kNone : it->second;
      for (const AuditRecord& record : own) {
        // Appended after the chain pass read the head: its own hash at least must hold.
        if (record.seq > verifiedSeq && auditRecordHash(record) != record.hash) {
          v.badSeq = record.seq;
          v.reason = "record " + std::to_string(record.seq) + " was changed after it was written";
          return;
        }
      }
      if (auto d = detail::compareBagWithChain(r, own, findDecision)) {
        v.reason = detail::describeDifference(*d);
        v.difference = std::move(d);
        return;
      }
    }
    after = hi;
  }
  // Rows that name no bag at all, and records of bags whose row is gone (any action: appendAudit checks the bag).
  std::optional<RowDifference> orphan;
  runRead(*backend_, [&](SqlTx& tx) {
    orphan.reset();
    const auto decision = tx.query(std::string("SELECT ") + kDecisionColumns +
                                   " FROM decisions d WHERE NOT EXISTS (SELECT 1 FROM bags b WHERE b.id = d.bag_id) "
                                   "ORDER BY id LIMIT 1");
    if (!decision.empty()) {
      const Decision d = rowToDecision(decision[0]);
      const nlohmann::json row{
          {"bag_id", d.bagId}, {"level", d.level}, {"user_name", d.user}, {"verdict", toString(d.verdict)}};
      orphan = RowDifference{"decisions", "id " + std::to_string(d.id), "(row)", row.dump(), "(no record)",
                             std::nullopt};
      return;
    }
    const auto mark = tx.query(
        "SELECT decision_id, idx FROM marks m WHERE idx < 0 OR idx > " + maxIdx +
        " OR NOT EXISTS (SELECT 1 FROM decisions d WHERE d.id = m.decision_id) ORDER BY decision_id, idx LIMIT 1");
    if (!mark.empty()) {
      const std::int64_t decisionId = mark[0].getInt(0);
      const std::int64_t idx = mark[0].getInt(1);
      orphan = RowDifference{"marks", "decision_id " + std::to_string(decisionId) + ", idx " + std::to_string(idx),
                             "(row)", nlohmann::json{{"decision_id", decisionId}, {"idx", idx}}.dump(),
                             "(no record)", std::nullopt};
      return;
    }
    const auto record =
        tx.query(std::string("SELECT ") + kAuditColumns +
                     " FROM audit a WHERE bag_id IS NOT NULL AND seq <= $1 AND NOT EXISTS "
                     "(SELECT 1 FROM bags b WHERE b.id = a.bag_id) ORDER BY seq LIMIT 1",
                 {verifiedSeq});
    if (!record.empty()) {
      const AuditRecord r = rowToAudit(record[0]);
      orphan = RowDifference{"bags", "id " + std::to_string(*r.bagId), "(row)", "(no row)",
                             nlohmann::json{{"action", r.action}}.dump(), r.seq};
    }
  });
  if (orphan) {
    v.reason = detail::describeDifference(*orphan);
    v.difference = std::move(orphan);
  }
}

AuditHead SqlScreeningStore::auditHead() {
  AuditHead head;
  runRead(*backend_, [&](SqlTx& tx) {
    const auto rows = tx.query("SELECT last_seq, last_hash FROM audit_head WHERE id = 1");
    if (rows.empty()) corrupt("the audit head row is missing");
    head.seq = rows[0].getInt(0);
    head.hash = rows[0].getText(1);
    head.timeMs.reset();
    if (head.seq > 0) {
      const auto last = tx.query("SELECT time_ms FROM audit WHERE seq = $1", {head.seq});
      if (!last.empty()) head.timeMs = last[0].getInt(0);
    }
  });
  return head;
}

}  // namespace unveil::screening

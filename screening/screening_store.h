// The screening store: bags, leases, decisions and the chained audit trail behind remote screening.
#pragma once

#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "screening/types.h"

namespace unveil::screening {

// How a store is opened (both backends).
struct StoreOptions {
  static constexpr int kDefaultPoolSize = 4;
  static constexpr int kMaxPoolSize = 64;
  static constexpr int kDefaultBusyTimeoutMs = 10'000;
  static constexpr int kMaxBusyTimeoutMs = 600'000;

  // SQLite: create a missing file (and its folder); PostgreSQL: create the schema in an empty database.
  bool createIfMissing = true;
  // Apply the migrations an older store lacks; when false such a store is refused (kSchemaTooOld).
  bool migrate = true;
  // Migrate no further than this version (0: the latest). For tests of upgrades only: the operations expect the
  // latest schema.
  int schemaVersionLimit = 0;
  // PostgreSQL: connections kept open; SQLite: reading connections beside the one writer.
  int poolSize = kDefaultPoolSize;
  // How long to wait for a lock held by another process (SQLite) or for a free pooled connection (PostgreSQL).
  int busyTimeoutMs = kDefaultBusyTimeoutMs;
};

// Every method may be called from any thread at any time; each state change is one transaction together with its
// audit record. Times are passed in by the caller (the server's clock), so that tests and replays control them.
// Errors are StoreError with a code (types.h) and a message fit for the user.
class ScreeningStore {
 public:
  virtual ~ScreeningStore() = default;

  // "sqlite:/path/screening.db" or "postgresql: host=... port=... dbname=... user=..." (never a password).
  virtual std::string describe() const = 0;
  virtual int schemaVersion() const = 0;

  // --- Bags
  // A new bag, queued at level 1. Audit: bag.added.
  virtual Bag addBag(const NewBag& bag, const Actor& actor, TimeMs nowMs) = 0;
  // A bag the loader could not read, kept with the loader's reason and never queued. Audit: bag.added, bag.rejected.
  virtual Bag addRejectedBag(const NewBag& bag, std::string_view reason, const Actor& actor, TimeMs nowMs) = 0;
  // Rejects a queued or assigned bag (the loader failed on it later); system and supervisor only. Audit: bag.rejected.
  virtual Bag rejectBag(BagId id, std::string_view reason, const Actor& actor, TimeMs nowMs) = 0;
  virtual std::optional<Bag> getBag(BagId id) = 0;
  virtual std::optional<Bag> findBagByPath(std::string_view filePath) = 0;
  // The bag, not rejected, whose scan has this SHA-256 (NewBag::contentSha256); nullopt when there is none.
  virtual std::optional<Bag> findBagByContent(std::string_view contentSha256) = 0;
  virtual BagPage listBags(const BagFilter& filter) = 0;

  // --- Assignment
  // The bag the user holds at this level (resumed, same lease), else the oldest queued bag of the level that the
  // user did not decide at level 1 (four eyes), leased for leaseMs; nullopt when there is none. Returns expired
  // leases to the queue first. Audit: lease.expired for each, bag.assigned.
  virtual std::optional<Claim> claimNext(const Actor& actor, int level, std::int64_t leaseMs, TimeMs nowMs) = 0;
  // That bag, leased for leaseMs, when it waits at this level (2 only: level-1 bags go out in queue order) and the
  // user did not decide it at level 1; the bag the user holds already comes back resumed (same lease). Refused with
  // kAlreadyHolding (the user holds another bag), kUnknownBag, kAlreadyDecided, kBagRejected, kBagUnavailable (held
  // by someone else on a live lease, or queued at another level) and kNotPermitted (level 1, the role, four eyes).
  // An expired lease on it is returned first. Atomic as claimNext: of two claims of one bag, one gets it.
  // Audit: lease.expired for each, bag.assigned with byId true.
  virtual Claim claimBag(BagId id, const Actor& actor, int level, std::int64_t leaseMs, TimeMs nowMs) = 0;
  // Extends the holder's lease to nowMs + leaseMs. Audit: lease.renewed.
  virtual Lease renewLease(BagId id, const Actor& actor, std::string_view leaseToken, std::int64_t leaseMs,
                           TimeMs nowMs) = 0;
  // Gives the bag back to its queue, in its old place. Audit: lease.released.
  virtual void release(BagId id, const Actor& actor, std::string_view leaseToken, TimeMs nowMs) = 0;
  // Returns bags whose lease ended at or before nowMs to their queue (at most kMaxLeasesSweptPerCall a call);
  // returns how many. Audit: lease.expired for each (user and role: the former holder's).
  virtual int sweepExpiredLeases(TimeMs nowMs) = 0;

  // --- Decisions
  // The holder's verdict: clear (no marks) or suspect (1 to kMaxMarksPerDecision marks). A level-1 suspect sends the
  // bag to the level-2 queue; every other decision is final. The time on the bag (durationMs) runs from the
  // assignment to nowMs, or to `timeOnBagStoppedMs` when given (a bag with a projected threat: its scored decision;
  // never before the assignment nor after nowMs). Audit: bag.decided (with the marks).
  virtual DecisionOutcome decide(BagId id, const Actor& actor, std::string_view leaseToken, Verdict verdict,
                                 const std::vector<Mark>& marks, TimeMs nowMs,
                                 const std::optional<Viewing>& viewing = std::nullopt,
                                 std::optional<TimeMs> timeOnBagStoppedMs = std::nullopt) = 0;

  // --- Supervisor queries
  virtual QueueCounts queueCounts() = 0;
  // Every assigned bag, longest held first.
  virtual std::vector<Holding> listHoldings() = 0;
  virtual DecisionPage listDecisions(const DecisionFilter& filter) = 0;
  virtual std::optional<BagHistory> bagHistory(BagId id) = 0;
  // Decisions in [fromMs, toMs) per user and level, by user then level.
  virtual std::vector<ScreenerFigures> screenerFigures(TimeMs fromMs, TimeMs toMs) = 0;

  // --- Audit trail
  // Any other action (session commands, still frames with their pixel hash, logins). Calls from several threads
  // share commits (the SQL stores batch them), each still answered with its own record or error.
  virtual AuditRecord appendAudit(const AuditEntry& entry, TimeMs nowMs) = 0;
  virtual std::vector<AuditRecord> listAudit(const AuditFilter& filter) = 0;
  // Checks the whole chain against its stored head, then every row of bags, decisions and marks against the
  // chain's records of that bag (docs/screening-store.md, "The tables against the chain"): the first bad record
  // or the first row that differs is named. Memory stays bounded whatever the length.
  virtual AuditVerification verifyAudit() = 0;
  // The head as stored now, without verifying anything.
  virtual AuditHead auditHead() = 0;

  // --- Observing
  // Told of every audit record this store object writes, once the transaction that wrote it committed, on the
  // committing thread, in chain order within a transaction (the server's counters follow events by it). One
  // observer; it must be quick and must not call the store.
  using AuditObserver = std::function<void(const AuditRecord&)>;
  void setAuditObserver(AuditObserver observer) {
    const std::lock_guard lock(observerMutex_);
    observer_ = std::move(observer);
  }

 protected:
  void notifyCommitted(const std::vector<AuditRecord>& records) const {
    if (records.empty()) return;
    const std::lock_guard lock(observerMutex_);
    if (!observer_) return;
    for (const AuditRecord& r : records) observer_(r);
  }

 private:
  mutable std::mutex observerMutex_;
  AuditObserver observer_;
};

}  // namespace unveil::screening

// The store's operations written once over SQL; SqliteStore and PostgresStore supply the database.
#pragma once

#include <memory>

#include "screening/screening_store.h"

namespace unveil::screening {

namespace detail {
class SqlBackend;
}

class SqlScreeningStore : public ScreeningStore {
 public:
  ~SqlScreeningStore() override;
  SqlScreeningStore(const SqlScreeningStore&) = delete;
  SqlScreeningStore& operator=(const SqlScreeningStore&) = delete;

  std::string describe() const override;
  int schemaVersion() const override;

  Bag addBag(const NewBag& bag, const Actor& actor, TimeMs nowMs) override;
  Bag addRejectedBag(const NewBag& bag, std::string_view reason, const Actor& actor, TimeMs nowMs) override;
  Bag rejectBag(BagId id, std::string_view reason, const Actor& actor, TimeMs nowMs) override;
  std::optional<Bag> getBag(BagId id) override;
  std::optional<Bag> findBagByPath(std::string_view filePath) override;
  std::optional<Bag> findBagByContent(std::string_view contentSha256) override;
  BagPage listBags(const BagFilter& filter) override;

  std::optional<Claim> claimNext(const Actor& actor, int level, std::int64_t leaseMs, TimeMs nowMs) override;
  Claim claimBag(BagId id, const Actor& actor, int level, std::int64_t leaseMs, TimeMs nowMs) override;
  Lease renewLease(BagId id, const Actor& actor, std::string_view leaseToken, std::int64_t leaseMs,
                   TimeMs nowMs) override;
  void release(BagId id, const Actor& actor, std::string_view leaseToken, TimeMs nowMs) override;
  int sweepExpiredLeases(TimeMs nowMs) override;

  DecisionOutcome decide(BagId id, const Actor& actor, std::string_view leaseToken, Verdict verdict,
                         const std::vector<Mark>& marks, TimeMs nowMs,
                         const std::optional<Viewing>& viewing = std::nullopt,
                         std::optional<TimeMs> timeOnBagStoppedMs = std::nullopt) override;

  QueueCounts queueCounts() override;
  std::vector<Holding> listHoldings() override;
  DecisionPage listDecisions(const DecisionFilter& filter) override;
  std::optional<BagHistory> bagHistory(BagId id) override;
  std::vector<ScreenerFigures> screenerFigures(TimeMs fromMs, TimeMs toMs) override;

  AuditRecord appendAudit(const AuditEntry& entry, TimeMs nowMs) override;
  std::vector<AuditRecord> listAudit(const AuditFilter& filter) override;
  AuditVerification verifyAudit() override;
  AuditHead auditHead() override;

 protected:
  explicit SqlScreeningStore(std::unique_ptr<detail::SqlBackend> backend);

 private:
  Bag insertBag(const NewBag& bag, const std::optional<std::string>& rejectReason, const Actor& actor, TimeMs nowMs);
  // A write transaction; once it commits, the audit observer is told of the records it appended. writeSql lets the
  // backend's SqlError through, write turns it into a StoreError.
  template <typename Body>
  void writeSql(Body&& body);
  template <typename Body>
  void write(Body&& body);
  struct AppendRequest;
  struct AppendQueue;
  void appendBatch(const std::vector<AppendRequest*>& batch);
  // verifyAudit's second half: the tables against the chain verified up to verifiedSeq.
  void verifyTables(AuditVerification& v);

  std::unique_ptr<detail::SqlBackend> backend_;
  // appendAudit calls waiting together share one transaction (group commit).
  std::unique_ptr<AppendQueue> appendQueue_;
};

}  // namespace unveil::screening

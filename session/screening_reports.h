// The supervisor's reports from the screening store: the queues, the audit trail, who screens what, a bag's
// history, and the screeners' statistics as JSON and CSV.
#pragma once

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "screening/screening_store.h"

namespace unveil::session {

// Reads only: every call throws ApiError for the store's errors (PROTOCOL.md section 6).
class ScreeningReports {
 public:
  explicit ScreeningReports(screening::ScreeningStore& store) : store_(store) {}

  // GET /api/v1/bags: the counts per queue, and a page of bags (optionally of one status).
  nlohmann::json queueSummary(std::optional<screening::BagStatus> status, std::optional<screening::BagId> afterId,
                              int limit);
  // GET /api/v1/audit.
  nlohmann::json audit(const screening::AuditFilter& filter);
  // GET /api/v1/screeners: who holds which bag, and each screener's decisions in [fromMs, toMs).
  nlohmann::json screeners(screening::TimeMs fromMs, screening::TimeMs toMs);
  // GET /api/v1/bags/{id}: the bag, its decisions with marks, its audit records.
  nlohmann::json bagHistory(screening::BagId id);
  // GET /api/v1/stats: per screener in [fromMs, toMs); ScreeningSettings::kMaxStatsDecisions,
  // kMaxStatsAuditRecords and kMaxStatsBagLookups bound what it reads.
  nlohmann::json stats(screening::TimeMs fromMs, screening::TimeMs toMs);
  // The same as CSV, one line per screener.
  std::string statsCsv(screening::TimeMs fromMs, screening::TimeMs toMs);

 private:
  nlohmann::json statsJson(screening::TimeMs fromMs, screening::TimeMs toMs);

  screening::ScreeningStore& store_;
};

}  // namespace unveil::session

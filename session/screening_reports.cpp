// The supervisor's reports: pages of the store's bags, records and decisions as the typed replies, and the
// screeners' statistics computed from the decisions and the audit trail of a period.
#include "session/screening_reports.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include "protocol/screening_messages.h"
#include "screening/limits.h"
#include "session/api_services.h"
#include "session/screening_conversion.h"
#include "session/screening_settings.h"
#include "session/screening_terms.h"

namespace unveil::session {

using nlohmann::json;
using screening::BagId;
using screening::StoreError;
using screening::StoreErrorCode;
using screening::TimeMs;

json ScreeningReports::queueSummary(std::optional<screening::BagStatus> status, std::optional<BagId> afterId,
                                    int limit) {
  try {
    screening::BagFilter filter;
    filter.status = status;
    filter.afterId = afterId;
    filter.limit = limit;
    const screening::BagPage page = store_.listBags(filter);
    protocol::QueueSummaryReply reply;
    reply.bags = toMessages(page.bags);
    reply.queues = toMessage(store_.queueCounts());
    reply.nextAfter = page.nextAfterId;
    return protocol::toJson(reply);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

json ScreeningReports::audit(const screening::AuditFilter& filter) {
  try {
    const auto records = store_.listAudit(filter);
    protocol::AuditPageReply reply;
    reply.records = toMessages(records);
    const bool full = static_cast<int>(records.size()) >= filter.limit && !records.empty();
    if (full) reply.nextAfter = records.back().seq;
    return protocol::toJson(reply);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

json ScreeningReports::screeners(TimeMs fromMs, TimeMs toMs) {
  try {
    protocol::ScreenersReply reply;
    reply.holdings = toMessages(store_.listHoldings());
    reply.figures = toMessages(store_.screenerFigures(fromMs, toMs));
    screening::DecisionFilter recent;
    recent.fromMs = fromMs;
    recent.toMs = toMs;
    recent.limit = screening::kMaxPageLimit;
    reply.decisions = toMessages(store_.listDecisions(recent).decisions);
    reply.queues = toMessage(store_.queueCounts());
    reply.fromMs = fromMs;
    reply.toMs = toMs;
    return protocol::toJson(reply);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

json ScreeningReports::bagHistory(BagId id) {
  try {
    const auto history = store_.bagHistory(id);
    if (!history) throw ApiError(404, screening::toString(StoreErrorCode::kUnknownBag), "no bag " + std::to_string(id));
    return protocol::toJson(protocol::BagHistoryReply{toMessage(history->bag), toMessages(history->decisions),
                                                      toMessages(history->audit), history->auditTruncated});
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

namespace {

// The p-th quantile (0..1) of sorted values, nearest rank.
std::int64_t quantile(const std::vector<std::int64_t>& sorted, double p) {
  if (sorted.empty()) return 0;
  const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(sorted.size())));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

// Wilson's 95 % score interval of a proportion: honest for the few TIP events a screener sees in a shift.
std::pair<double, double> wilsonInterval(std::int64_t hits, std::int64_t trials) {
  if (trials == 0) return {0.0, 1.0};
  constexpr double kZ = 1.959963984540054;
  const double n = static_cast<double>(trials);
  const double p = static_cast<double>(hits) / n;
  const double centre = (p + kZ * kZ / (2 * n)) / (1 + kZ * kZ / n);
  const double half = kZ * std::sqrt(p * (1 - p) / n + kZ * kZ / (4 * n * n)) / (1 + kZ * kZ / n);
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

bool hasLensCommand(const json& payload) {
  if (!payload.is_object() || !payload.contains("commands") || !payload["commands"].is_array()) return false;
  for (const auto& command : payload["commands"]) {
    if (command.is_object() && command.contains("type") && command["type"].is_string() &&
        command["type"].get<std::string>().starts_with("lens.")) {
      return true;
    }
  }
  return false;
}

// A point [x, y, z] of a record's payload.
std::optional<std::array<double, 3>> pointOf(const json& payload, const char* key) {
  if (!payload.is_object() || !payload.contains(key)) return std::nullopt;
  const json& p = payload[key];
  if (!p.is_array() || p.size() != 3 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number()) {
    return std::nullopt;
  }
  return std::array<double, 3>{p[0].get<double>(), p[1].get<double>(), p[2].get<double>()};
}

// The mark a decision carried is the point bag.candidate gave: the same numbers come back, give or take the
// client's rounding of them.
constexpr double kSameMarkMm = 0.01;
bool samePoint(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return std::fabs(a[0] - b[0]) <= kSameMarkMm && std::fabs(a[1] - b[1]) <= kSameMarkMm &&
         std::fabs(a[2] - b[2]) <= kSameMarkMm;
}

}  // namespace

json ScreeningReports::statsJson(TimeMs fromMs, TimeMs toMs) {
  struct Figures {
    std::vector<std::int64_t> durationsMs;
    TimeMs firstMs = 0, lastMs = 0;
    std::int64_t level1 = 0, level1Suspect = 0, falseAlarms = 0;
    std::int64_t tipEvents = 0, tipHits = 0, lensBeforeHit = 0;
    std::vector<std::int64_t> viewedMs;
    std::int64_t lensDecisions = 0, briefClears = 0;
    std::int64_t candidatesShown = 0, threatFoundThroughTour = 0;
  };
  std::map<std::string, Figures> byUser;
  bool truncated = false;
  // Decisions in the period, and the level-2 verdict of each bag decided at level 2.
  std::vector<screening::Decision> decisions;
  std::map<BagId, screening::Verdict> secondLook;
  screening::DecisionFilter filter;
  filter.fromMs = fromMs;
  filter.toMs = toMs;
  filter.limit = screening::kMaxPageLimit;
  for (;;) {
    const screening::DecisionPage page = store_.listDecisions(filter);
    for (const auto& d : page.decisions) {
      if (d.level == 2) secondLook[d.bagId] = d.verdict;
      decisions.push_back(d);
    }
    if (!page.nextAfterId || page.decisions.empty()) break;
    if (decisions.size() >= ScreeningSettings::kMaxStatsDecisions) {
      truncated = true;
      break;
    }
    filter.afterId = page.nextAfterId;
  }
  int lookups = 0;
  for (const auto& d : decisions) {
    Figures& f = byUser[d.user];
    f.durationsMs.push_back(d.durationMs);
    f.firstMs = f.firstMs == 0 ? d.assignedMs : std::min(f.firstMs, d.assignedMs);
    f.lastMs = std::max(f.lastMs, d.decidedMs);
    if (d.level != 1) continue;
    ++f.level1;
    if (d.verdict != screening::Verdict::kSuspect) continue;
    ++f.level1Suspect;
    auto second = secondLook.find(d.bagId);
    if (second == secondLook.end() && lookups < ScreeningSettings::kMaxStatsBagLookups) {
      // Decided at level 2 after the period: looked up by bag.
      ++lookups;
      screening::DecisionFilter ofBag;
      ofBag.bagId = d.bagId;
      ofBag.level = 2;
      ofBag.limit = 1;
      const auto page = store_.listDecisions(ofBag);
      if (!page.decisions.empty()) second = secondLook.emplace(d.bagId, page.decisions.front().verdict).first;
    }
    if (second != secondLook.end() && second->second == screening::Verdict::kClear) ++f.falseAlarms;
  }
  // TIP events, and whether the lens was used on the bag between the projection and a hit.
  std::map<std::pair<std::string, BagId>, bool> lensUsed;
  // The points the candidate tour marked on a TIP bag since its projection (candidate.marked), by screener.
  std::map<std::pair<std::string, BagId>, std::vector<std::array<double, 3>>> tourMarks;
  screening::AuditFilter audit;
  audit.fromMs = fromMs;
  audit.toMs = toMs;
  audit.limit = screening::kMaxPageLimit;
  std::size_t seen = 0;
  for (;;) {
    const auto records = store_.listAudit(audit);
    for (const auto& r : records) {
      if (!r.bagId) continue;
      if (r.action == "tip.projected") {
        const json payload = json::parse(r.payload, nullptr, false);
        if (payload.is_object() && payload.contains("for") && payload["for"].is_string()) {
          lensUsed[{payload["for"].get<std::string>(), *r.bagId}] = false;
          tourMarks[{payload["for"].get<std::string>(), *r.bagId}].clear();
        }
      } else if (r.action == "candidate.shown") {
        ++byUser[r.user].candidatesShown;
      } else if (r.action == "candidate.marked") {
        const auto it = tourMarks.find({r.user, *r.bagId});
        if (it != tourMarks.end()) {
          if (const auto point = pointOf(json::parse(r.payload, nullptr, false), "anchorMm")) it->second.push_back(*point);
        }
      } else if (r.action == "session.command") {
        const auto it = lensUsed.find({r.user, *r.bagId});
        if (it != lensUsed.end() && !it->second && hasLensCommand(json::parse(r.payload, nullptr, false))) {
          it->second = true;
        }
      } else if (r.action == "bag.decided") {
        const json payload = json::parse(r.payload, nullptr, false);
        if (!payload.is_object() || !payload.contains("viewing") || !payload["viewing"].is_object()) continue;
        const json& viewing = payload["viewing"];
        const std::int64_t viewedMs = viewing.value("viewedMs", std::int64_t{0});
        Figures& f = byUser[r.user];
        f.viewedMs.push_back(viewedMs);
        if (viewing.value("lensUsed", false)) ++f.lensDecisions;
        if (payload.value("verdict", "") == "clear" && viewedMs < ScreeningSettings::kBriefClearMs) ++f.briefClears;
      } else if (r.action == "tip.scored") {
        const json payload = json::parse(r.payload, nullptr, false);
        const bool hit = payload.is_object() && payload.value("hit", false);
        Figures& f = byUser[r.user];
        ++f.tipEvents;
        if (hit) ++f.tipHits;
        const auto it = lensUsed.find({r.user, *r.bagId});
        if (hit && it != lensUsed.end() && it->second) ++f.lensBeforeHit;
        if (it != lensUsed.end()) lensUsed.erase(it);
        const auto marks = tourMarks.find({r.user, *r.bagId});
        if (marks != tourMarks.end()) {
          const auto hitPoint = pointOf(payload, "nearestMarkPointMm");
          if (hit && hitPoint && std::any_of(marks->second.begin(), marks->second.end(), [&](const auto& p) {
                return samePoint(p, *hitPoint);
              })) {
            ++f.threatFoundThroughTour;
          }
          tourMarks.erase(marks);
        }
      }
    }
    seen += records.size();
    if (static_cast<int>(records.size()) < audit.limit) break;
    if (seen >= ScreeningSettings::kMaxStatsAuditRecords) {
      truncated = true;
      break;
    }
    audit.afterSeq = records.back().seq;
  }
  protocol::StatisticsReply reply{fromMs, toMs, {}, truncated};
  for (auto& [user, f] : byUser) {
    std::sort(f.durationsMs.begin(), f.durationsMs.end());
    const std::int64_t bags = static_cast<std::int64_t>(f.durationsMs.size());
    // Per hour of the screener's span in the period: from the first assignment to the last decision.
    const double spanHours = std::max<double>(static_cast<double>(f.lastMs - f.firstMs), 60'000.0) / 3'600'000.0;
    const auto [low, high] = wilsonInterval(f.tipHits, f.tipEvents);
    protocol::ScreenerStatisticsMessage row;
    row.user = user;
    row.bags = bags;
    row.bagsPerHour = bags == 0 ? 0.0 : static_cast<double>(bags) / spanHours;
    row.medianMsPerBag = quantile(f.durationsMs, 0.5);
    row.p90MsPerBag = quantile(f.durationsMs, 0.9);
    row.level1Decisions = f.level1;
    row.falseAlarms = f.falseAlarms;
    if (f.level1 != 0) row.falseAlarmRate = static_cast<double>(f.falseAlarms) / static_cast<double>(f.level1);
    row.tipEvents = f.tipEvents;
    row.tipHits = f.tipHits;
    if (f.tipEvents != 0) {
      row.tipHitRate = static_cast<double>(f.tipHits) / static_cast<double>(f.tipEvents);
      row.tipHitRate95 = std::array<double, 2>{low, high};
    }
    row.lensBeforeHit = f.lensBeforeHit;
    std::sort(f.viewedMs.begin(), f.viewedMs.end());
    row.viewedDecisions = static_cast<std::int64_t>(f.viewedMs.size());
    if (!f.viewedMs.empty()) row.medianViewedMs = quantile(f.viewedMs, 0.5);
    row.lensDecisions = f.lensDecisions;
    row.briefClears = f.briefClears;
    row.candidatesShown = f.candidatesShown;
    row.threatFoundThroughTour = f.threatFoundThroughTour;
    reply.screeners.push_back(std::move(row));
  }
  return protocol::toJson(reply);
}

json ScreeningReports::stats(TimeMs fromMs, TimeMs toMs) {
  try {
    return statsJson(fromMs, toMs);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

std::string ScreeningReports::statsCsv(TimeMs fromMs, TimeMs toMs) {
  const json figures = stats(fromMs, toMs);
  static const char* kColumns[] = {"user",           "bags",       "bagsPerHour", "medianMsPerBag", "p90MsPerBag",
                                   "level1Decisions", "falseAlarms", "falseAlarmRate", "tipEvents", "tipHits",
                                   "tipHitRate",     "lensBeforeHit", "viewedDecisions", "medianViewedMs",
                                   "lensDecisions",  "briefClears", "candidatesShown", "threatFoundThroughTour"};
  std::string out;
  for (const char* c : kColumns) out += std::string(out.empty() ? "" : ",") + c;
  out += ",tipHitRateLow95,tipHitRateHigh95\n";
  for (const auto& row : figures["screeners"]) {
    std::string line;
    bool first = true;
    for (const char* c : kColumns) {
      const json& v = row[c];
      std::string cell;
      if (v.is_string()) {
        // A user name is the one text: quoted, quotes doubled, and never read as a formula by a spreadsheet.
        std::string text = v.get<std::string>();
        if (!text.empty() && std::string_view("=+-@").find(text.front()) != std::string_view::npos) text = "'" + text;
        cell = "\"";
        for (char ch : text) cell += ch == '"' ? std::string("\"\"") : std::string(1, ch);
        cell += "\"";
      } else if (!v.is_null()) {
        cell = v.dump();
      }
      line += (first ? "" : ",") + cell;
      first = false;
    }
    const json& interval = row["tipHitRate95"];
    line += interval.is_array() ? "," + interval[0].dump() + "," + interval[1].dump() : ",,";
    out += line + "\n";
  }
  return out;
}

}  // namespace unveil::session

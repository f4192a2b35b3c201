// A bag's rows replayed from its chained records and compared column by column, naming the first difference.
#include "screening/audit_tables.h"

#include <algorithm>
#include <charconv>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "screening/audit_chain.h"

namespace unveil::screening::detail {

namespace {

using nlohmann::json;

constexpr const char* kNoRow = "(no row)";
constexpr const char* kNoRecord = "(no record)";
constexpr const char* kWholeRow = "(row)";

// A record the replay cannot use: written by something other than the store, or a chain forged whole.
struct Unreadable {
  std::int64_t seq;
  std::string what;
};

std::string jsonText(const json& value) { return value.dump(-1, ' ', false, json::error_handler_t::replace); }
std::string textValue(const std::string& s) { return jsonText(json(s)); }
std::string textValue(const std::optional<std::string>& s) { return s ? textValue(*s) : "null"; }
std::string intValue(std::int64_t n) { return std::to_string(n); }
std::string intValue(const std::optional<std::int64_t>& n) { return n ? intValue(*n) : "null"; }
std::string doubleValue(double d) {
  char buffer[32];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, d);
  return ec == std::errc() ? std::string(buffer, end) : "?";
}

template <typename Enum>
std::string enumValue(const std::optional<Enum>& e) {
  return e ? textValue(std::string(toString(*e))) : "null";
}

// What the records say the bag is, and which record said it last.
struct ExpectedDecision {
  Decision decision;
  std::int64_t seq = 0;
};

struct Expected {
  bool added = false;
  std::int64_t addedSeq = 0;
  // The record that last changed the status, level, queue time, holder, verdict or reason.
  std::int64_t stateSeq = 0;
  Bag bag;
  std::vector<ExpectedDecision> decisions;
};

const json& field(const json& payload, const char* name, std::int64_t seq) {
  const auto it = payload.find(name);
  if (it == payload.end()) throw Unreadable{seq, std::string("its payload has no ") + name};
  return *it;
}

std::int64_t intField(const json& payload, const char* name, std::int64_t seq) {
  const json& v = field(payload, name, seq);
  if (!v.is_number_integer()) throw Unreadable{seq, std::string("its ") + name + " is not an integer"};
  return v.get<std::int64_t>();
}

std::string textField(const json& payload, const char* name, std::int64_t seq) {
  const json& v = field(payload, name, seq);
  if (!v.is_string()) throw Unreadable{seq, std::string("its ") + name + " is not text"};
  return v.get<std::string>();
}

std::optional<std::string> optionalText(const json& object, const char* name, std::int64_t seq) {
  const auto it = object.find(name);
  if (it == object.end()) return std::nullopt;
  if (!it->is_string()) throw Unreadable{seq, std::string("its ") + name + " is not text"};
  return it->get<std::string>();
}

template <typename T>
T parsed(std::optional<T> (*parse)(std::string_view), const std::string& text, const char* what, std::int64_t seq) {
  const auto value = parse(text);
  if (!value) throw Unreadable{seq, std::string("its ") + what + " '" + text + "' is not one the store writes"};
  return *value;
}

std::vector<Mark> marksOf(const json& payload, std::int64_t seq) {
  const json& list = field(payload, "marks", seq);
  if (!list.is_array()) throw Unreadable{seq, "its marks are not a list"};
  std::vector<Mark> marks;
  for (const json& m : list) {
    if (!m.is_object()) throw Unreadable{seq, "a mark is not an object"};
    const json& point = field(m, "pointMm", seq);
    if (!point.is_array() || point.size() != 3) throw Unreadable{seq, "a mark's pointMm is not three numbers"};
    Mark mark;
    for (std::size_t a = 0; a < 3; ++a) {
      if (!point[a].is_number()) throw Unreadable{seq, "a mark's pointMm is not three numbers"};
      mark.pointMm[a] = point[a].get<double>();
    }
    if (const auto label = optionalText(m, "label", seq)) mark.label = parsed(parseMarkLabel, *label, "label", seq);
    mark.note = optionalText(m, "note", seq);
    marks.push_back(std::move(mark));
  }
  return marks;
}

// The replay: each store record moves the bag as the store's operation did (sql_store.cpp) in its transaction.
Expected replay(BagId id, const std::vector<AuditRecord>& records) {
  Expected e;
  e.bag.id = id;
  for (const AuditRecord& r : records) {
    if (!isStoreAction(r.action)) continue;
    const json payload = json::parse(r.payload, nullptr, false);
    if (!payload.is_object()) throw Unreadable{r.seq, "its payload is not a JSON object"};
    Bag& bag = e.bag;
    if (r.action == kActionBagAdded) {
      if (e.added) throw Unreadable{r.seq, "the bag was added before, at record " + std::to_string(e.addedSeq)};
      e.added = true;
      e.addedSeq = e.stateSeq = r.seq;
      bag.createdMs = bag.queuedMs = r.timeMs;
      bag.source = parsed(parseBagSource, textField(payload, "source", r.seq), "source", r.seq);
      bag.filePath = textField(payload, "filePath", r.seq);
      bag.format = textField(payload, "format", r.seq);
      const json& metadata = field(payload, "metadata", r.seq);
      if (!metadata.is_object()) throw Unreadable{r.seq, "its metadata is not an object"};
      bag.metadata.scanner = optionalText(metadata, "scanner", r.seq);
      bag.metadata.flight = optionalText(metadata, "flight", r.seq);
      if (metadata.contains("scanTimeMs")) bag.metadata.scanTimeMs = intField(metadata, "scanTimeMs", r.seq);
      bag.metadata.extra = metadata.contains("extra") ? metadata.at("extra") : json();
      // Records written before the store kept it have none, and neither have their rows.
      bag.contentSha256 = optionalText(payload, "contentSha256", r.seq);
      bag.status = BagStatus::kQueued;
      bag.level = 1;
      continue;
    }
    if (!e.added) throw Unreadable{r.seq, "it comes before the bag's bag.added record"};
    e.stateSeq = r.seq;
    if (r.action == kActionBagRejected) {
      bag.status = BagStatus::kRejected;
      bag.rejectReason = textField(payload, "reason", r.seq);
      bag.holder.reset();
    } else if (r.action == kActionBagAssigned) {
      BagHolder holder;
      holder.user = r.user;
      holder.role = parsed(parseRole, r.role, "role", r.seq);
      holder.assignedMs = r.timeMs;
      holder.leaseExpiresMs = intField(payload, "leaseExpiresMs", r.seq);
      bag.status = BagStatus::kAssigned;
      bag.holder = holder;
    } else if (r.action == kActionLeaseRenewed) {
      if (!bag.holder) throw Unreadable{r.seq, "it renews a lease that no record gave"};
      bag.holder->leaseExpiresMs = intField(payload, "leaseExpiresMs", r.seq);
    } else if (r.action == kActionLeaseReleased || r.action == kActionLeaseExpired) {
      bag.status = BagStatus::kQueued;
      bag.holder.reset();
    } else if (r.action == kActionBagDecided) {
      if (!bag.holder) throw Unreadable{r.seq, "it decides a bag that no record assigned"};
      ExpectedDecision d;
      d.seq = r.seq;
      d.decision.id = intField(payload, "decisionId", r.seq);
      d.decision.bagId = id;
      d.decision.level = static_cast<int>(intField(payload, "level", r.seq));
      d.decision.user = r.user;
      d.decision.role = parsed(parseRole, r.role, "role", r.seq);
      d.decision.verdict = parsed(parseVerdict, textField(payload, "verdict", r.seq), "verdict", r.seq);
      d.decision.assignedMs = bag.holder->assignedMs;
      d.decision.decidedMs = r.timeMs;
      d.decision.durationMs = intField(payload, "durationMs", r.seq);
      d.decision.marks = marksOf(payload, r.seq);
      const std::string next = textField(payload, "next", r.seq);
      bag.holder.reset();
      if (next == "level2") {
        bag.status = BagStatus::kQueued;
        bag.level = 2;
        bag.queuedMs = r.timeMs;
      } else if (next == "final") {
        bag.status = BagStatus::kDecided;
        bag.finalVerdict = d.decision.verdict;
        bag.decidedMs = r.timeMs;
      } else {
        throw Unreadable{r.seq, "its next '" + next + "' is neither level2 nor final"};
      }
      e.decisions.push_back(std::move(d));
    }
  }
  return e;
}

class Comparison {
 public:
  Comparison(std::string table, std::string row) : table_(std::move(table)), row_(std::move(row)) {}

  // Records the first column whose values differ.
  void column(const char* name, const std::string& tableValue, const std::string& chainValue, std::int64_t seq) {
    if (found_ || tableValue == chainValue) return;
    found_ = RowDifference{table_, row_, name, tableValue, chainValue, seq};
  }
  // Doubles compare as numbers (SQLite may read back a stored -0.0 as 0.0), exactly: no tolerance.
  void number(const char* name, double tableValue, double chainValue, std::int64_t seq) {
    if (found_ || tableValue == chainValue) return;
    found_ = RowDifference{table_, row_, name, doubleValue(tableValue), doubleValue(chainValue), seq};
  }
  std::optional<RowDifference>& found() { return found_; }

 private:
  std::string table_;
  std::string row_;
  std::optional<RowDifference> found_;
};

json bagSummary(const Bag& b) {
  json j{{"file_path", b.filePath}, {"status", toString(b.status)}, {"level", b.level}};
  if (b.finalVerdict) j["final_verdict"] = toString(*b.finalVerdict);
  return j;
}

json decisionSummary(const Decision& d) {
  return {{"bag_id", d.bagId}, {"level", d.level}, {"user_name", d.user}, {"verdict", toString(d.verdict)}};
}

json markSummary(const Mark& m) {
  json j{{"x_mm", m.pointMm[0]}, {"y_mm", m.pointMm[1]}, {"z_mm", m.pointMm[2]}};
  if (m.label) j["label"] = toString(*m.label);
  return j;
}

std::optional<RowDifference> compareBagRow(const Bag& t, const Expected& e) {
  Comparison c("bags", "id " + std::to_string(t.id));
  const Bag& x = e.bag;
  const std::int64_t added = e.addedSeq;
  const std::int64_t state = e.stateSeq;
  c.column("created_ms", intValue(t.createdMs), intValue(x.createdMs), added);
  c.column("source", enumValue(std::optional(t.source)), enumValue(std::optional(x.source)), added);
  c.column("file_path", textValue(t.filePath), textValue(x.filePath), added);
  c.column("format", textValue(t.format), textValue(x.format), added);
  c.column("scanner", textValue(t.metadata.scanner), textValue(x.metadata.scanner), added);
  c.column("flight", textValue(t.metadata.flight), textValue(x.metadata.flight), added);
  c.column("scan_time_ms", intValue(t.metadata.scanTimeMs), intValue(x.metadata.scanTimeMs), added);
  c.column("extra_json", jsonText(t.metadata.extra), jsonText(x.metadata.extra), added);
  c.column("content_sha256", textValue(t.contentSha256), textValue(x.contentSha256), added);
  c.column("status", enumValue(std::optional(t.status)), enumValue(std::optional(x.status)), state);
  c.column("level", intValue(t.level), intValue(x.level), state);
  c.column("queued_ms", intValue(t.queuedMs), intValue(x.queuedMs), state);
  c.column("reject_reason", textValue(t.rejectReason), textValue(x.rejectReason), state);
  const auto holderText = [](const std::optional<BagHolder>& h, auto get) { return h ? get(*h) : std::string("null"); };
  c.column("holder", holderText(t.holder, [](const BagHolder& h) { return textValue(h.user); }),
           holderText(x.holder, [](const BagHolder& h) { return textValue(h.user); }), state);
  c.column("holder_role", holderText(t.holder, [](const BagHolder& h) { return enumValue(std::optional(h.role)); }),
           holderText(x.holder, [](const BagHolder& h) { return enumValue(std::optional(h.role)); }), state);
  c.column("assigned_ms", holderText(t.holder, [](const BagHolder& h) { return intValue(h.assignedMs); }),
           holderText(x.holder, [](const BagHolder& h) { return intValue(h.assignedMs); }), state);
  c.column("lease_expires_ms", holderText(t.holder, [](const BagHolder& h) { return intValue(h.leaseExpiresMs); }),
           holderText(x.holder, [](const BagHolder& h) { return intValue(h.leaseExpiresMs); }), state);
  c.column("final_verdict", enumValue(t.finalVerdict), enumValue(x.finalVerdict), state);
  c.column("decided_ms", intValue(t.decidedMs), intValue(x.decidedMs), state);
  return std::move(c.found());
}

std::optional<RowDifference> compareMarks(const StoredDecision& t, const ExpectedDecision& x) {
  std::map<std::int64_t, const Mark*> stored;
  for (const StoredMark& m : t.marks) stored.emplace(m.idx, &m.mark);
  std::set<std::int64_t> indexes;
  for (const auto& [idx, mark] : stored) indexes.insert(idx);
  for (std::size_t i = 0; i < x.decision.marks.size(); ++i) indexes.insert(static_cast<std::int64_t>(i));
  for (const std::int64_t idx : indexes) {
    const std::string row = "decision_id " + std::to_string(t.decision.id) + ", idx " + std::to_string(idx);
    const auto it = stored.find(idx);
    const Mark* chain = idx >= 0 && idx < static_cast<std::int64_t>(x.decision.marks.size())
                            ? &x.decision.marks[static_cast<std::size_t>(idx)]
                            : nullptr;
    if (it == stored.end()) return RowDifference{"marks", row, kWholeRow, kNoRow, jsonText(markSummary(*chain)), x.seq};
    if (!chain) return RowDifference{"marks", row, kWholeRow, jsonText(markSummary(*it->second)), kNoRecord, x.seq};
    Comparison c("marks", row);
    const Mark& m = *it->second;
    c.number("x_mm", m.pointMm[0], chain->pointMm[0], x.seq);
    c.number("y_mm", m.pointMm[1], chain->pointMm[1], x.seq);
    c.number("z_mm", m.pointMm[2], chain->pointMm[2], x.seq);
    c.column("label", enumValue(m.label), enumValue(chain->label), x.seq);
    c.column("note", textValue(m.note), textValue(chain->note), x.seq);
    if (c.found()) return std::move(c.found());
  }
  return std::nullopt;
}

std::optional<RowDifference> compareDecisions(const BagRows& rows, const Expected& e, const DecisionLookup& find) {
  std::map<DecisionId, const StoredDecision*> stored;
  for (const StoredDecision& d : rows.decisions) stored.emplace(d.decision.id, &d);
  std::map<DecisionId, const ExpectedDecision*> chain;
  for (const ExpectedDecision& d : e.decisions) {
    if (!chain.emplace(d.decision.id, &d).second) {
      return RowDifference{"decisions", "id " + std::to_string(d.decision.id), "(record)", kNoRow,
                           "(unreadable: record " + std::to_string(d.seq) + " names a decision given before)", d.seq};
    }
  }
  std::set<DecisionId> ids;
  for (const auto& [id, d] : stored) ids.insert(id);
  for (const auto& [id, d] : chain) ids.insert(id);
  for (const DecisionId id : ids) {
    const std::string row = "id " + std::to_string(id);
    const auto s = stored.find(id);
    const auto x = chain.find(id);
    if (s == stored.end()) {
      const ExpectedDecision& want = *x->second;
      // Moved to another bag, or gone.
      if (const auto elsewhere = find ? find(id) : std::nullopt) {
        return RowDifference{"decisions", row, "bag_id", intValue(elsewhere->bagId), intValue(rows.id), want.seq};
      }
      return RowDifference{"decisions", row, kWholeRow, kNoRow, jsonText(decisionSummary(want.decision)), want.seq};
    }
    if (x == chain.end()) {
      return RowDifference{"decisions", row, kWholeRow, jsonText(decisionSummary(s->second->decision)), kNoRecord,
                           std::nullopt};
    }
    const Decision& t = s->second->decision;
    const Decision& w = x->second->decision;
    const std::int64_t seq = x->second->seq;
    Comparison c("decisions", row);
    c.column("bag_id", intValue(t.bagId), intValue(w.bagId), seq);
    c.column("level", intValue(t.level), intValue(w.level), seq);
    c.column("user_name", textValue(t.user), textValue(w.user), seq);
    c.column("role", enumValue(std::optional(t.role)), enumValue(std::optional(w.role)), seq);
    c.column("verdict", enumValue(std::optional(t.verdict)), enumValue(std::optional(w.verdict)), seq);
    c.column("assigned_ms", intValue(t.assignedMs), intValue(w.assignedMs), seq);
    c.column("decided_ms", intValue(t.decidedMs), intValue(w.decidedMs), seq);
    c.column("duration_ms", intValue(t.durationMs), intValue(w.durationMs), seq);
    if (c.found()) return std::move(c.found());
    if (auto d = compareMarks(*s->second, *x->second)) return d;
  }
  return std::nullopt;
}

}  // namespace

std::optional<RowDifference> compareBagWithChain(const BagRows& rows, const std::vector<AuditRecord>& records,
                                                 const DecisionLookup& findDecision) {
  const std::string row = "id " + std::to_string(rows.id);
  Expected e;
  try {
    e = replay(rows.id, records);
  } catch (const Unreadable& u) {
    return RowDifference{"bags", row, "(record)", rows.bag ? jsonText(bagSummary(*rows.bag)) : kNoRow,
                         "(unreadable: record " + std::to_string(u.seq) + ": " + u.what + ")", u.seq};
  }
  if (!e.added && rows.bag) {
    return RowDifference{"bags", row, kWholeRow, jsonText(bagSummary(*rows.bag)), kNoRecord, std::nullopt};
  }
  if (e.added && !rows.bag) {
    return RowDifference{"bags", row, kWholeRow, kNoRow, jsonText(bagSummary(e.bag)), e.addedSeq};
  }
  if (rows.bag) {
    if (auto d = compareBagRow(*rows.bag, e)) return d;
  }
  // Without a row and a record (decisions naming a bag id that neither has) the decisions are compared all the same.
  return compareDecisions(rows, e, findDecision);
}

std::string describeDifference(const RowDifference& d) {
  std::string text = d.table + " row " + d.row;
  const std::string record = d.seq ? " (record " + std::to_string(*d.seq) + ")" : std::string();
  if (d.column == kWholeRow && d.tableValue == kNoRow) {
    return text + " is missing from the table; the chain" + record + " has it: " + d.chainValue;
  }
  if (d.column == kWholeRow && d.chainValue == kNoRecord) {
    return text + " is in the table but in no record of the chain: " + d.tableValue;
  }
  if (d.column == "(record)") return text + ": the chain's record cannot be read back into it: " + d.chainValue;
  return text + ", column " + d.column + ": the table holds " + d.tableValue + ", the chain holds " + d.chainValue +
         record;
}

}  // namespace unveil::screening::detail

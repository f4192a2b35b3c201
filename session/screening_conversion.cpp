// Conversions between the screening store's model and the screening messages, field by field.
#include "session/screening_conversion.h"

#include <filesystem>

#include "screening/audit_chain.h"

namespace unveil::session {

using nlohmann::json;

protocol::BagMessage toMessage(const screening::Bag& bag) {
  protocol::BagMessage out;
  out.id = bag.id;
  out.createdMs = bag.createdMs;
  out.source = bag.source;
  out.fileName = std::filesystem::path(bag.filePath).filename().string();
  out.format = bag.format;
  out.metadata = protocol::BagMetadataMessage{bag.metadata.scanner, bag.metadata.flight, bag.metadata.scanTimeMs,
                                              bag.metadata.extra};
  out.status = bag.status;
  out.level = bag.level;
  out.queuedMs = bag.queuedMs;
  out.rejectReason = bag.rejectReason;
  if (bag.holder) {
    out.holder = protocol::BagHolderMessage{bag.holder->user, std::string(screening::toString(bag.holder->role)),
                                            bag.holder->assignedMs, bag.holder->leaseExpiresMs};
  }
  out.finalVerdict = bag.finalVerdict;
  out.decidedMs = bag.decidedMs;
  return out;
}

protocol::ScreeningMark toMessage(const screening::Mark& mark) {
  return protocol::ScreeningMark{mark.pointMm, mark.label, mark.note};
}

protocol::DecisionMessage toMessage(const screening::Decision& d) {
  protocol::DecisionMessage out;
  out.id = d.id;
  out.bag = d.bagId;
  out.level = d.level;
  out.user = d.user;
  out.role = std::string(screening::toString(d.role));
  out.verdict = d.verdict;
  out.assignedMs = d.assignedMs;
  out.decidedMs = d.decidedMs;
  out.durationMs = d.durationMs;
  out.marks = toMessages(d.marks);
  return out;
}

protocol::QueueCountsMessage toMessage(const screening::QueueCounts& c) {
  const auto level = [](const screening::LevelCounts& l) {
    return protocol::LevelCountsMessage{l.queued, l.assigned, l.oldestQueuedMs};
  };
  return protocol::QueueCountsMessage{level(c.level1), level(c.level2), c.decidedClear, c.decidedSuspect, c.rejected};
}

protocol::AuditRecordMessage toMessage(const screening::AuditRecord& r) {
  json payload = json::parse(r.payload, nullptr, false);
  if (payload.is_discarded()) payload = r.payload;
  return protocol::AuditRecordMessage{r.seq,    r.timeMs,  screening::formatUtcMs(r.timeMs), r.user, r.role, r.bagId,
                                      r.action, std::move(payload), r.prevHash, r.hash};
}

protocol::HoldingMessage toMessage(const screening::Holding& h) {
  return protocol::HoldingMessage{h.holder.user, std::string(screening::toString(h.holder.role)), h.bagId, h.level,
                                  h.holder.assignedMs, h.holder.leaseExpiresMs};
}

protocol::ScreenerFiguresMessage toMessage(const screening::ScreenerFigures& f) {
  return protocol::ScreenerFiguresMessage{f.user,    f.level,           f.decisions,    f.clear,
                                          f.suspect, f.totalDurationMs, f.maxDurationMs};
}

screening::Mark toStoreMark(const protocol::ScreeningMark& mark) {
  return screening::Mark{mark.pointMm, mark.label, mark.note};
}

std::vector<screening::Mark> toStoreMarks(const std::vector<protocol::ScreeningMark>& marks) {
  std::vector<screening::Mark> out;
  out.reserve(marks.size());
  for (const auto& mark : marks) out.push_back(toStoreMark(mark));
  return out;
}

}  // namespace unveil::session

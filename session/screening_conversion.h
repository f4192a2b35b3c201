// The store's records as the wire's screening messages, and the wire's marks as the store's: the one place where
// screening/ and protocol/ meet (their verdicts, labels, sources and statuses are one vocabulary already:
// protocol/screening_vocabulary.h).
#pragma once

#include <vector>

#include "protocol/screening_messages.h"
#include "screening/types.h"

namespace unveil::session {

// fileName is the last part of the bag's stored path: the server's folders never reach a client.
protocol::BagMessage toMessage(const screening::Bag& bag);
protocol::DecisionMessage toMessage(const screening::Decision& decision);
protocol::ScreeningMark toMessage(const screening::Mark& mark);
protocol::QueueCountsMessage toMessage(const screening::QueueCounts& counts);
// payload: the record's JSON text parsed, or the text itself when it is not JSON.
protocol::AuditRecordMessage toMessage(const screening::AuditRecord& record);
protocol::HoldingMessage toMessage(const screening::Holding& holding);
protocol::ScreenerFiguresMessage toMessage(const screening::ScreenerFigures& figures);

screening::Mark toStoreMark(const protocol::ScreeningMark& mark);
std::vector<screening::Mark> toStoreMarks(const std::vector<protocol::ScreeningMark>& marks);

template <typename Stored>
auto toMessages(const std::vector<Stored>& items) {
  std::vector<decltype(toMessage(items.front()))> out;
  out.reserve(items.size());
  for (const auto& item : items) out.push_back(toMessage(item));
  return out;
}

}  // namespace unveil::session

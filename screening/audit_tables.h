// The tables against the chain: one bag's rows (bags, decisions, marks) compared with what its records say.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "screening/types.h"

namespace unveil::screening::detail {

// A mark as the table holds it, with its position (marks are keyed by decision and idx).
struct StoredMark {
  std::int64_t idx = 0;
  Mark mark;
};

struct StoredDecision {
  // Decision::marks stays empty: the marks are below, with their idx.
  Decision decision;
  std::vector<StoredMark> marks;
};

// What the tables hold under one bag id: its row (absent when the table has none) and the decisions naming it,
// in id order, each with its marks in idx order.
struct BagRows {
  BagId id = 0;
  std::optional<Bag> bag;
  std::vector<StoredDecision> decisions;
};

// Finds a decision by id wherever it is (for a decision that the chain gives this bag and the bag's rows lack).
using DecisionLookup = std::function<std::optional<Decision>(DecisionId)>;

// Replays the store's own records of the bag (bag.added, bag.rejected, bag.assigned, lease.*, bag.decided; others
// are skipped), in seq order, into the row, decisions and marks they imply, and compares that with the tables.
// Returns the first difference in this order: the bags row (column by column), then its decisions by id (column by
// column, then their marks by idx); nullopt when the rows are what the chain says. The lease token, a secret never
// written to the chain, is not compared. A record the replay cannot read is a difference too (column "(record)").
std::optional<RowDifference> compareBagWithChain(const BagRows& rows, const std::vector<AuditRecord>& records,
                                                 const DecisionLookup& findDecision);

// "decisions row id 4, column verdict: the table holds "clear", the chain holds "suspect" (record 12)".
std::string describeDifference(const RowDifference& difference);

}  // namespace unveil::screening::detail

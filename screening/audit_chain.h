// The audit chain's canonical record form and hash, JSON-lines export, and UTC time text (from protocol/).
#pragma once

#include <cstdint>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>

#include "protocol/utc_time.h"
#include "screening/screening_store.h"
#include "screening/types.h"

namespace unveil::screening {

// The action names the store writes itself; appendAudit refuses them so that no caller can forge one.
inline constexpr std::string_view kActionBagAdded = "bag.added";
inline constexpr std::string_view kActionBagRejected = "bag.rejected";
inline constexpr std::string_view kActionBagAssigned = "bag.assigned";
inline constexpr std::string_view kActionLeaseRenewed = "lease.renewed";
inline constexpr std::string_view kActionLeaseReleased = "lease.released";
inline constexpr std::string_view kActionLeaseExpired = "lease.expired";
inline constexpr std::string_view kActionBagDecided = "bag.decided";
bool isStoreAction(std::string_view action);

// prev_hash of the first record.
inline constexpr std::string_view kGenesisHash = "0000000000000000000000000000000000000000000000000000000000000000";
// The first line of every canonical form; a new layout would get a new tag.
inline constexpr std::string_view kCanonicalTag = "unveil-audit-v1";

// The bytes that a record's hash covers (docs/screening-store.md, "Audit trail"): the tag line, then for each of
// seq, time_ms, user, role, bag, action, payload, prev in this order: NAME, a space, the value's length in bytes
// (decimal), a line feed, the value's bytes, a line feed. Integers are decimal without sign or leading zeros; bag is
// empty for none. The record's own hash is not part of it.
std::string auditCanonicalForm(const AuditRecord& record);
// Lowercase hex SHA-256 of auditCanonicalForm.
std::string auditRecordHash(const AuditRecord& record);
std::string sha256Hex(std::string_view bytes);

// One JSON object on one line (no line feed): seq, time (ISO 8601), timeMs, user, role, bag, action, payload (the
// stored text, byte for byte), prevHash, hash.
std::string auditRecordJsonLine(const AuditRecord& record);
// Writes every record matching the filter (its afterSeq and limit ignored) as JSON lines, in order, paging through
// the store; returns how many.
std::int64_t exportAuditJsonLines(ScreeningStore& store, AuditFilter filter, std::ostream& out);

// UTC time text, as the wire writes and reads it (protocol/utc_time.h).
using protocol::formatUtcMs;
using protocol::parseUtcMs;

}  // namespace unveil::screening

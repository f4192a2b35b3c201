// Every bound the screening store puts on what callers hand it; docs/screening-store.md lists them. Those the wire
// states as well are defined in protocol/screening_vocabulary.h and only brought into this namespace here.
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocol/screening_vocabulary.h"
#include "protocol/utc_time.h"

namespace unveil::screening {

// User names come from the server's authentication; a login name or an e-mail address fits.
inline constexpr std::size_t kMaxUserBytes = 128;
// Stored bag files live under the server's state folder; PATH_MAX on Linux.
inline constexpr std::size_t kMaxFilePathBytes = 4096;
// A loader name such as "nrrd", "dicom", "nifti".
inline constexpr std::size_t kMaxFormatBytes = 32;
inline constexpr std::size_t kMaxScannerBytes = 128;
// IATA flight designators are at most 8 characters; room for a date suffix or a local code.
inline constexpr std::size_t kMaxFlightBytes = 32;
// The free part of a bag's metadata, as compact JSON text; it travels in the bag.added audit record too.
inline constexpr std::size_t kMaxMetadataExtraBytes = 8 * 1024;
// Nesting depth of any JSON handed to the store (metadata, audit payloads); the outermost value is depth 1.
inline constexpr int kMaxJsonDepth = 16;
// A loader's error message, kept with a rejected bag.
inline constexpr std::size_t kMaxRejectReasonBytes = 2048;

// Marks per decision, a mark's note and coordinates: the wire's bounds, checked here again
// (protocol/screening_vocabulary.h).
using protocol::kMaxMarkCoordinateMm;
using protocol::kMaxMarkNoteBytes;
using protocol::kMaxMarksPerDecision;

// appendAudit's payload as compact JSON text. The store's own records are bounded by the input limits above.
inline constexpr std::size_t kMaxAuditPayloadBytes = 16 * 1024;
inline constexpr std::size_t kMaxAuditActionBytes = 64;

// Lease durations and the lease token's random bytes, as the wire states them (protocol/screening_vocabulary.h).
using protocol::kLeaseTokenBytes;
using protocol::kMaxLeaseMs;
using protocol::kMinLeaseMs;

// Rows a listing returns a page, as the wire states them (protocol/screening_vocabulary.h).
using protocol::kDefaultPageLimit;
using protocol::kMaxPageLimit;
// A bag's history lists at most this many audit records (renewals dominate a long session).
inline constexpr int kMaxHistoryAuditRecords = 1000;
// Expired leases returned to the queue in one transaction; the rest go in the next sweep or claim.
inline constexpr int kMaxLeasesSweptPerCall = 256;

// Times are UTC milliseconds since 1970, up to the year 9999 (protocol/utc_time.h).
using protocol::kMaxTimeMs;

}  // namespace unveil::screening

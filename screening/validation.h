// Checks on everything a caller hands the store, each failure a StoreError naming the field and the limit.
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "screening/screening_store.h"
#include "screening/types.h"

namespace unveil::screening::detail {

bool isValidUtf8(std::string_view text);
// A short, printable rendering of untrusted text for an error message.
std::string quoteForMessage(std::string_view text);

enum class TextKind {
  kName,      // one line: no control characters at all
  kFreeText,  // may hold line feeds and tabs, no other control characters
};
// Valid UTF-8, 1..maxBytes bytes (0..maxBytes when allowEmpty), no NUL or other control characters per kind.
void checkText(std::string_view value, std::string_view field, std::size_t maxBytes, TextKind kind,
               bool allowEmpty = false);

void checkTime(TimeMs timeMs, std::string_view field);
void checkStoreOptions(const StoreOptions& options);
void checkActor(const Actor& actor);
void checkLevel(int level);
void checkLeaseMs(std::int64_t leaseMs);
void checkPageLimit(int limit);
void checkNewBag(const NewBag& bag);
// A SHA-256 as the store keeps it: 64 lowercase hex digits.
bool isSha256Hex(std::string_view text);
void checkMarks(Verdict verdict, const std::vector<Mark>& marks);
// Dotted lower-case words: [a-z][a-z0-9_]* joined by '.', at most kMaxAuditActionBytes.
void checkAuditAction(std::string_view action);

// Compact JSON text of an object (null gives "{}" when nullAsEmptyObject, else ""), after checking depth and size
// without ever building a text larger than a small multiple of maxBytes.
std::string compactJsonObject(const nlohmann::json& value, std::string_view field, std::size_t maxBytes,
                              bool nullAsEmptyObject);

}  // namespace unveil::screening::detail

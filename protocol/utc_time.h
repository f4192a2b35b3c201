// UTC times as text, the one form the wire, the audit trail and the command line write and read.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace unveil::protocol {

// Times are UTC milliseconds since 1970; the year 9999 bounds them so that every time prints as ISO 8601.
inline constexpr std::int64_t kMaxTimeMs = 253'402'300'799'999;

// "2026-12-14T09:30:00.125Z".
std::string formatUtcMs(std::int64_t timeMs);
// The UTC times people type: "2026-12-14", "2026-12-14T09:30:00Z", "2026-12-14T09:30:00.250Z", or milliseconds since
// 1970; nullopt for anything else (or beyond kMaxTimeMs).
std::optional<std::int64_t> parseUtcMs(std::string_view text);

}  // namespace unveil::protocol

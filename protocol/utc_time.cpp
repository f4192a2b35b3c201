// UTC times as text: ISO 8601 with milliseconds out, the dates and times people type (or plain milliseconds) in.
#include "protocol/utc_time.h"

#include <cctype>
#include <charconv>
#include <cstdio>
#include <ctime>

namespace unveil::protocol {

std::string formatUtcMs(std::int64_t timeMs) {
  if (timeMs < 0 || timeMs > kMaxTimeMs) return "invalid-time(" + std::to_string(timeMs) + ")";
  const std::time_t seconds = static_cast<std::time_t>(timeMs / 1000);
  std::tm tm{};
  gmtime_r(&seconds, &tm);
  char text[64];
  std::snprintf(text, sizeof text, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(timeMs % 1000));
  return text;
}

namespace {

bool readDigits(const std::string& text, std::size_t& pos, std::size_t digits, int& value) {
  if (pos + digits > text.size()) return false;
  value = 0;
  for (std::size_t i = 0; i < digits; ++i) {
    const char c = text[pos + i];
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
    value = value * 10 + (c - '0');
  }
  pos += digits;
  return true;
}

bool expectChar(const std::string& text, std::size_t& pos, char c) {
  if (pos >= text.size() || text[pos] != c) return false;
  ++pos;
  return true;
}

}  // namespace

std::optional<std::int64_t> parseUtcMs(std::string_view view) {
  const std::string text(view);
  if (!text.empty() && text.find_first_not_of("0123456789") == std::string::npos) {
    std::int64_t ms = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), ms);
    if (ec != std::errc() || end != text.data() + text.size() || ms > kMaxTimeMs) return std::nullopt;
    return ms;
  }
  std::size_t pos = 0;
  int year = 0, month = 0, day = 0, hour = 0, minute = 0, second = 0, milli = 0;
  if (!readDigits(text, pos, 4, year) || !expectChar(text, pos, '-') || !readDigits(text, pos, 2, month) ||
      !expectChar(text, pos, '-') || !readDigits(text, pos, 2, day)) {
    return std::nullopt;
  }
  if (pos < text.size()) {
    if (!expectChar(text, pos, 'T') || !readDigits(text, pos, 2, hour) || !expectChar(text, pos, ':') ||
        !readDigits(text, pos, 2, minute) || !expectChar(text, pos, ':') || !readDigits(text, pos, 2, second)) {
      return std::nullopt;
    }
    if (pos < text.size() && text[pos] == '.') {
      ++pos;
      if (!readDigits(text, pos, 3, milli)) return std::nullopt;
    }
    if (!expectChar(text, pos, 'Z') || pos != text.size()) return std::nullopt;
  }
  static constexpr int kDaysInMonth[] = {31, 29, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  const bool leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
  if (year < 1970 || month < 1 || month > 12 || day < 1 || day > kDaysInMonth[month - 1] ||
      (month == 2 && day == 29 && !leap) || hour > 23 || minute > 59 || second > 59) {
    return std::nullopt;
  }
  std::tm tm{};
  tm.tm_year = year - 1900;
  tm.tm_mon = month - 1;
  tm.tm_mday = day;
  tm.tm_hour = hour;
  tm.tm_min = minute;
  tm.tm_sec = second;
  return static_cast<std::int64_t>(timegm(&tm)) * 1000 + milli;
}

}  // namespace unveil::protocol

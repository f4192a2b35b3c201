// Canonical form and SHA-256 of audit records, their JSON-lines form, and UTC time text.
#include "screening/audit_chain.h"

#include <openssl/evp.h>

#include <array>
#include <cctype>
#include <charconv>
#include <optional>
#include <cstdio>
#include <ctime>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace unveil::screening {

namespace {

void appendField(std::string& out, std::string_view name, std::string_view value) {
  out.append(name);
  out.push_back(' ');
  out.append(std::to_string(value.size()));
  out.push_back('\n');
  out.append(value);
  out.push_back('\n');
}

}  // namespace

bool isStoreAction(std::string_view action) {
  for (const std::string_view reserved : {kActionBagAdded, kActionBagRejected, kActionBagAssigned, kActionLeaseRenewed,
                                          kActionLeaseReleased, kActionLeaseExpired, kActionBagDecided}) {
    if (action == reserved) return true;
  }
  return false;
}

std::string auditCanonicalForm(const AuditRecord& record) {
  std::string out;
  out.reserve(256 + record.payload.size() + record.user.size());
  out.append(kCanonicalTag);
  out.push_back('\n');
  appendField(out, "seq", std::to_string(record.seq));
  appendField(out, "time_ms", std::to_string(record.timeMs));
  appendField(out, "user", record.user);
  appendField(out, "role", record.role);
  appendField(out, "bag", record.bagId ? std::to_string(*record.bagId) : std::string());
  appendField(out, "action", record.action);
  appendField(out, "payload", record.payload);
  appendField(out, "prev", record.prevHash);
  return out;
}

std::string sha256Hex(std::string_view bytes) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int length = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), digest.data(), &length, EVP_sha256(), nullptr) != 1 || length != 32) {
    throw std::runtime_error("SHA-256 failed (libcrypto)");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex(2 * length, '0');
  for (unsigned int i = 0; i < length; ++i) {
    hex[2 * i] = kHex[digest[i] >> 4];
    hex[2 * i + 1] = kHex[digest[i] & 0xf];
  }
  return hex;
}

std::string auditRecordHash(const AuditRecord& record) { return sha256Hex(auditCanonicalForm(record)); }

std::string auditRecordJsonLine(const AuditRecord& record) {
  auto quoted = [](const std::string& s) { return nlohmann::json(s).dump(); };
  std::string line = "{\"seq\":" + std::to_string(record.seq);
  line += ",\"time\":" + quoted(formatUtcMs(record.timeMs));
  line += ",\"timeMs\":" + std::to_string(record.timeMs);
  line += ",\"user\":" + quoted(record.user);
  line += ",\"role\":" + quoted(record.role);
  line += ",\"bag\":" + (record.bagId ? std::to_string(*record.bagId) : std::string("null"));
  line += ",\"action\":" + quoted(record.action);
  // Spliced in as stored, so that the line carries exactly the bytes the hash covers.
  line += ",\"payload\":" + record.payload;
  line += ",\"prevHash\":" + quoted(record.prevHash);
  line += ",\"hash\":" + quoted(record.hash) + "}";
  return line;
}

std::int64_t exportAuditJsonLines(ScreeningStore& store, AuditFilter filter, std::ostream& out) {
  filter.afterSeq.reset();
  filter.limit = kMaxPageLimit;
  std::int64_t count = 0;
  for (;;) {
    const std::vector<AuditRecord> page = store.listAudit(filter);
    for (const AuditRecord& record : page) {
      out << auditRecordJsonLine(record) << '\n';
      ++count;
    }
    if (!out) throw std::runtime_error("writing the audit export failed");
    if (static_cast<int>(page.size()) < filter.limit) break;
    filter.afterSeq = page.back().seq;
  }
  return count;
}

std::string formatUtcMs(TimeMs timeMs) {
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

std::optional<TimeMs> parseUtcMs(std::string_view view) {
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
  return static_cast<TimeMs>(timegm(&tm)) * 1000 + milli;
}

}  // namespace unveil::screening

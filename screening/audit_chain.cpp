// Canonical form and SHA-256 of audit records, and their JSON-lines form.
#include "screening/audit_chain.h"

#include <openssl/evp.h>

#include <array>
#include <optional>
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

}  // namespace unveil::screening

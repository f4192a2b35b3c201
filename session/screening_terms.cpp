// The roles, volume ids, errors, clock and escapes of untrusted text the screening service's parts share.
#include "session/screening_terms.h"

#include <chrono>
#include <charconv>

#include "protocol/text_escape.h"
#include "screening/limits.h"
#include "session/api_services.h"

namespace unveil::session {

using screening::BagId;
using screening::StoreErrorCode;

namespace {

int statusFor(StoreErrorCode code) {
  switch (code) {
    case StoreErrorCode::kInvalidInput:
    case StoreErrorCode::kInvalidMark:
      return 400;
    case StoreErrorCode::kNotPermitted:
      return 403;
    case StoreErrorCode::kUnknownBag:
      return 404;
    case StoreErrorCode::kDuplicateBag:
    case StoreErrorCode::kLeaseLost:
    case StoreErrorCode::kLeaseExpired:
    case StoreErrorCode::kAlreadyDecided:
    case StoreErrorCode::kBagRejected:
    case StoreErrorCode::kAlreadyHolding:
    case StoreErrorCode::kBagUnavailable:
      return 409;
    case StoreErrorCode::kUnavailable:
      return 503;
    default:
      return 500;
  }
}

}  // namespace

screening::Role storeRole(Role role) {
  switch (role) {
    case Role::kScreener:
      return screening::Role::kScreener;
    case Role::kSupervisor:
    case Role::kAdmin:
      return screening::Role::kSupervisor;
    case Role::kAutomation:
      return screening::Role::kSystem;
  }
  return screening::Role::kScreener;
}

screening::Actor storeActor(const Identity& identity) { return screening::Actor{identity.user, storeRole(identity.role)}; }

std::string volumeIdOfBag(BagId id) { return "bag-" + std::to_string(id); }

std::optional<BagId> bagIdOfVolume(std::string_view volumeId) {
  if (!volumeId.starts_with("bag-")) return std::nullopt;
  const std::string_view digits = volumeId.substr(4);
  BagId id = 0;
  const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), id);
  if (digits.empty() || digits.front() == '0' || error != std::errc() || end != digits.data() + digits.size()) {
    return std::nullopt;
  }
  return id;
}

screening::Actor systemActor() { return screening::Actor{"unveil", screening::Role::kSystem}; }

screening::TimeMs screeningNowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

void throwApiError(const screening::StoreError& e) {
  throw ApiError(statusFor(e.code()), screening::toString(e.code()), e.what());
}

std::string rejectReason(const std::string& text) {
  std::string message = protocol::escapeLogText(text);
  if (message.empty()) message = "the scan does not load";
  if (message.size() > screening::kMaxRejectReasonBytes) {
    std::size_t cut = screening::kMaxRejectReasonBytes;
    while (cut > 0 && (static_cast<unsigned char>(message[cut]) & 0xC0) == 0x80) --cut;
    message.resize(cut);
  }
  return message;
}

std::string recordedText(std::string_view text, std::size_t maxBytes) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    const bool plain = c >= 0x20 && c < 0x7f && c != '\\';
    if (out.size() + (plain ? 1 : 4) > maxBytes) break;
    if (plain) {
      out.push_back(ch);
    } else {
      out += {'\\', 'x', kHex[c >> 4], kHex[c & 0xf]};
    }
  }
  return out;
}

}  // namespace unveil::session

// Input checks of the screening store: sizes, encodings, ranges and enumerations, before any database work.
#include "screening/validation.h"

#include <algorithm>
#include <cmath>

#include "screening/limits.h"

namespace unveil::screening::detail {

namespace {

[[noreturn]] void invalid(const std::string& message) { throw StoreError(StoreErrorCode::kInvalidInput, message); }
[[noreturn]] void invalidMark(const std::string& message) { throw StoreError(StoreErrorCode::kInvalidMark, message); }

// A lower bound of the compact text's size, walked with early exit: false when deeper than maxDepth or when the
// bound passes maxBytes. Every value prints as at least one byte, so a passing value has at most maxBytes scalars.
bool withinBounds(const nlohmann::json& value, int depth, std::size_t maxBytes, std::size_t& bytes) {
  if (depth > kMaxJsonDepth) return false;
  switch (value.type()) {
    case nlohmann::json::value_t::object:
      bytes += 2;
      for (const auto& [key, item] : value.items()) {
        bytes += key.size() + 4;
        if (bytes > maxBytes || !withinBounds(item, depth + 1, maxBytes, bytes)) return false;
      }
      break;
    case nlohmann::json::value_t::array:
      bytes += 2;
      for (const auto& item : value) {
        bytes += 1;
        if (bytes > maxBytes || !withinBounds(item, depth + 1, maxBytes, bytes)) return false;
      }
      break;
    case nlohmann::json::value_t::string:
      bytes += value.get_ref<const std::string&>().size() + 2;
      break;
    default:
      bytes += 1;
      break;
  }
  return bytes <= maxBytes;
}

}  // namespace

bool isValidUtf8(std::string_view text) {
  std::size_t i = 0;
  while (i < text.size()) {
    const auto c = static_cast<unsigned char>(text[i]);
    std::size_t extra = 0;
    std::uint32_t code = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if (c >= 0xc2 && c <= 0xdf) {
      extra = 1;
      code = c & 0x1f;
    } else if (c >= 0xe0 && c <= 0xef) {
      extra = 2;
      code = c & 0x0f;
    } else if (c >= 0xf0 && c <= 0xf4) {
      extra = 3;
      code = c & 0x07;
    } else {
      return false;
    }
    if (i + extra >= text.size()) return false;
    for (std::size_t k = 1; k <= extra; ++k) {
      const auto cc = static_cast<unsigned char>(text[i + k]);
      if ((cc & 0xc0) != 0x80) return false;
      code = (code << 6) | (cc & 0x3f);
    }
    // Overlong forms, UTF-16 surrogates and code points past U+10FFFF.
    if ((extra == 2 && code < 0x800) || (extra == 3 && code < 0x10000) || (code >= 0xd800 && code <= 0xdfff) ||
        code > 0x10ffff) {
      return false;
    }
    i += extra + 1;
  }
  return true;
}

std::string quoteForMessage(std::string_view text) {
  constexpr std::size_t kShownBytes = 40;
  std::string out = "'";
  for (std::size_t i = 0; i < text.size() && i < kShownBytes; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
  }
  out += text.size() > kShownBytes ? "...'" : "'";
  return out;
}

void checkText(std::string_view value, std::string_view field, std::size_t maxBytes, TextKind kind, bool allowEmpty) {
  const std::string name(field);
  if (value.empty() && !allowEmpty) invalid(name + " is empty");
  if (value.size() > maxBytes) {
    invalid(name + " is " + std::to_string(value.size()) + " bytes long; at most " + std::to_string(maxBytes) +
            " are allowed");
  }
  if (!isValidUtf8(value)) invalid(name + " is not valid UTF-8");
  for (const char ch : value) {
    const auto c = static_cast<unsigned char>(ch);
    const bool lineBreakOrTab = c == '\n' || c == '\t';
    if ((c < 0x20 || c == 0x7f) && !(kind == TextKind::kFreeText && lineBreakOrTab)) {
      invalid(name + " contains a control character");
    }
  }
}

void checkTime(TimeMs timeMs, std::string_view field) {
  if (timeMs < 0 || timeMs > kMaxTimeMs) {
    invalid(std::string(field) + " " + std::to_string(timeMs) + " is not a time in [1970, 9999] (UTC milliseconds)");
  }
}

void checkStoreOptions(const StoreOptions& options) {
  if (options.poolSize < 1 || options.poolSize > StoreOptions::kMaxPoolSize) {
    invalid("poolSize must be in [1, " + std::to_string(StoreOptions::kMaxPoolSize) + "]");
  }
  if (options.busyTimeoutMs < 0 || options.busyTimeoutMs > StoreOptions::kMaxBusyTimeoutMs) {
    invalid("busyTimeoutMs must be in [0, " + std::to_string(StoreOptions::kMaxBusyTimeoutMs) + "]");
  }
}

void checkActor(const Actor& actor) {
  checkText(actor.user, "user", kMaxUserBytes, TextKind::kName);
  if (!parseRole(toString(actor.role))) invalid("role is not one of screener, level2, supervisor, system");
}

void checkLevel(int level) {
  if (level != 1 && level != 2) invalid("level must be 1 or 2 (got " + std::to_string(level) + ")");
}

void checkLeaseMs(std::int64_t leaseMs) {
  if (leaseMs < kMinLeaseMs || leaseMs > kMaxLeaseMs) {
    invalid("lease duration must be in [" + std::to_string(kMinLeaseMs) + ", " + std::to_string(kMaxLeaseMs) +
            "] ms (got " + std::to_string(leaseMs) + ")");
  }
}

void checkPageLimit(int limit) {
  if (limit < 1 || limit > kMaxPageLimit) {
    invalid("limit must be in [1, " + std::to_string(kMaxPageLimit) + "] (got " + std::to_string(limit) + ")");
  }
}

void checkNewBag(const NewBag& bag) {
  checkText(bag.filePath, "filePath", kMaxFilePathBytes, TextKind::kName);
  checkText(bag.format, "format", kMaxFormatBytes, TextKind::kName);
  for (const char c : bag.format) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.';
    if (!ok) invalid("format " + quoteForMessage(bag.format) + " may hold only a-z, 0-9, '-', '_' and '.'");
  }
  if (!parseBagSource(toString(bag.source))) {
    invalid("source is not " + protocol::joinedNames(protocol::kBagSourceNames, " or "));
  }
  if (bag.metadata.scanner) checkText(*bag.metadata.scanner, "metadata.scanner", kMaxScannerBytes, TextKind::kName);
  if (bag.metadata.flight) checkText(*bag.metadata.flight, "metadata.flight", kMaxFlightBytes, TextKind::kName);
  if (bag.metadata.scanTimeMs) checkTime(*bag.metadata.scanTimeMs, "metadata.scanTimeMs");
  compactJsonObject(bag.metadata.extra, "metadata.extra", kMaxMetadataExtraBytes, false);
  if (bag.contentSha256 && !isSha256Hex(*bag.contentSha256)) invalid("contentSha256 is not 64 lowercase hex digits");
}

bool isSha256Hex(std::string_view text) {
  return text.size() == 64 &&
         std::all_of(text.begin(), text.end(), [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}

void checkMarks(Verdict verdict, const std::vector<Mark>& marks) {
  if (verdict != Verdict::kClear && verdict != Verdict::kSuspect) {
    invalid("verdict is not " + protocol::joinedNames(protocol::kVerdictNames, " or "));
  }
  if (verdict == Verdict::kClear && !marks.empty()) invalidMark("a clear decision has no marks");
  if (verdict == Verdict::kSuspect && marks.empty()) invalidMark("a suspect decision needs at least one mark");
  if (marks.size() > kMaxMarksPerDecision) {
    invalidMark(std::to_string(marks.size()) + " marks; at most " + std::to_string(kMaxMarksPerDecision) +
                " are allowed in one decision");
  }
  for (std::size_t i = 0; i < marks.size(); ++i) {
    const Mark& mark = marks[i];
    const std::string where = "mark " + std::to_string(i);
    static constexpr const char* kAxes[] = {"x", "y", "z"};
    for (std::size_t a = 0; a < 3; ++a) {
      const double v = mark.pointMm[a];
      if (!std::isfinite(v)) invalidMark(where + ": " + kAxes[a] + " is not a finite number");
      if (std::fabs(v) > kMaxMarkCoordinateMm) {
        invalidMark(where + ": " + kAxes[a] + " = " + std::to_string(v) + " mm is outside [-" +
                    std::to_string(static_cast<int>(kMaxMarkCoordinateMm)) + ", " +
                    std::to_string(static_cast<int>(kMaxMarkCoordinateMm)) + "] mm");
      }
    }
    if (mark.label && !parseMarkLabel(toString(*mark.label))) {
      invalidMark(where + ": label is not one of " + protocol::joinedNames(protocol::kMarkLabelNames));
    }
    if (mark.note) {
      try {
        checkText(*mark.note, where + " note", kMaxMarkNoteBytes, TextKind::kFreeText, true);
      } catch (const StoreError& e) {
        invalidMark(e.what());
      }
    }
  }
}

void checkAuditAction(std::string_view action) {
  checkText(action, "action", kMaxAuditActionBytes, TextKind::kName);
  bool wordStart = true;
  for (const char c : action) {
    const bool letter = c >= 'a' && c <= 'z';
    const bool ok = wordStart ? letter : (letter || (c >= '0' && c <= '9') || c == '_' || c == '.');
    if (!ok) {
      invalid("action " + quoteForMessage(action) +
              " must be dotted lower-case words (a-z first, then a-z, 0-9, '_'), e.g. session.opened");
    }
    wordStart = c == '.';
  }
  if (wordStart) invalid("action " + quoteForMessage(action) + " ends with '.'");
}

std::string compactJsonObject(const nlohmann::json& value, std::string_view field, std::size_t maxBytes,
                              bool nullAsEmptyObject) {
  const std::string name(field);
  if (value.is_null()) return nullAsEmptyObject ? "{}" : "";
  if (!value.is_object()) invalid(name + " must be a JSON object");
  std::size_t bound = 0;
  if (!withinBounds(value, 1, maxBytes, bound)) {
    invalid(name + " is larger than " + std::to_string(maxBytes) + " bytes as JSON or nested deeper than " +
            std::to_string(kMaxJsonDepth));
  }
  std::string text;
  try {
    text = value.dump(-1, ' ', false, nlohmann::json::error_handler_t::strict);
  } catch (const nlohmann::json::exception&) {
    invalid(name + " holds a string that is not valid UTF-8");
  }
  if (text.size() > maxBytes) {
    invalid(name + " is " + std::to_string(text.size()) + " bytes as JSON; at most " + std::to_string(maxBytes) +
            " are allowed");
  }
  return text;
}

}  // namespace unveil::screening::detail

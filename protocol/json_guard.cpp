// Size and depth checks on raw JSON text, then a strict parse whose failures become ProtocolErrors.
#include "protocol/json_guard.h"

#include <set>
#include <vector>

#include "protocol/errors.h"

namespace unveil::protocol {
namespace {

constexpr std::size_t kMaxQuotedBytes = 64;
constexpr std::size_t kMaxParserMessageBytes = 200;

// nlohmann's parser, dump, copy and destructor recurse once per nesting level, so a deep enough message would
// overflow the stack; the depth must therefore be known before parsing. Brackets inside strings do not nest.
void checkDepth(std::string_view text, int maxDepth) {
  int depth = 0;
  bool inString = false;
  bool escaped = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (inString) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        inString = false;
      }
      continue;
    }
    switch (c) {
      case '"':
        inString = true;
        break;
      case '[':
      case '{':
        if (++depth > maxDepth) {
          throw ProtocolError(error_code::kTooDeep,
                              "JSON nesting deeper than " + std::to_string(maxDepth) + " levels (at byte " +
                                  std::to_string(i) + ")");
        }
        break;
      case ']':
      case '}':
        // A close without an open: the text is not JSON, and letting the count go negative would let later opens
        // hide from the depth limit.
        if (--depth < 0) {
          throw ProtocolError(error_code::kInvalidJson,
                              "malformed JSON: unmatched '" + std::string(1, c) + "' at byte " + std::to_string(i));
        }
        break;
      default:
        break;
    }
  }
}

// nlohmann quotes the bytes it stopped at, which may be invalid UTF-8 or control characters; the message must
// survive being dumped into an error body and written to a log.
std::string sanitizeParserMessage(std::string_view message) {
  const std::size_t prefixEnd = message.find("] ");
  if (message.starts_with("[json.exception.") && prefixEnd != std::string_view::npos) {
    message.remove_prefix(prefixEnd + 2);
  }
  std::string result;
  for (const char c : message.substr(0, kMaxParserMessageBytes)) {
    const auto byte = static_cast<unsigned char>(c);
    result.push_back(byte >= 0x20 && byte < 0x7f ? c : '?');
  }
  if (message.size() > kMaxParserMessageBytes) {
    result += "...";
  }
  return result;
}

}  // namespace

std::string quoteForMessage(std::string_view text) {
  std::size_t end = text.size();
  bool cut = false;
  if (end > kMaxQuotedBytes) {
    end = kMaxQuotedBytes;
    // Back up over UTF-8 continuation bytes so the cut falls between characters.
    while (end > 0 && (static_cast<unsigned char>(text[end]) & 0xC0) == 0x80) {
      --end;
    }
    cut = true;
  }
  std::string result = "\"";
  for (const char c : text.substr(0, end)) {
    const auto byte = static_cast<unsigned char>(c);
    result.push_back(byte < 0x20 || byte == 0x7f ? '?' : c);
  }
  result += cut ? "...\"" : "\"";
  return result;
}

nlohmann::json parseJsonLimited(std::string_view text, const ProtocolLimits& limits, std::size_t maxBytes) {
  if (text.size() > maxBytes) {
    throw ProtocolError(error_code::kTooLarge, "message of " + std::to_string(text.size()) +
                                                   " bytes exceeds the limit of " + std::to_string(maxBytes) +
                                                   " bytes");
  }
  checkDepth(text, limits.maxJsonDepth);

  // One key set per open object; std::set rather than a hash set so that crafted keys cannot force collisions.
  std::vector<std::set<std::string>> openObjects;
  const nlohmann::json::parser_callback_t rejectDuplicateKeys =
      [&openObjects](int /*depth*/, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
        switch (event) {
          case nlohmann::json::parse_event_t::object_start:
            openObjects.emplace_back();
            break;
          case nlohmann::json::parse_event_t::object_end:
            if (!openObjects.empty()) {
              openObjects.pop_back();
            }
            break;
          case nlohmann::json::parse_event_t::key:
            if (!openObjects.empty() && !openObjects.back().insert(parsed.get<std::string>()).second) {
              throw ProtocolError(error_code::kInvalidJson,
                                  "malformed JSON: key " + quoteForMessage(parsed.get<std::string>()) +
                                      " appears twice in one object");
            }
            break;
          default:
            break;
        }
        return true;
      };

  try {
    return nlohmann::json::parse(text.begin(), text.end(), rejectDuplicateKeys, /*allow_exceptions=*/true,
                                 /*ignore_comments=*/false);
  } catch (const nlohmann::json::exception& e) {
    throw ProtocolError(error_code::kInvalidJson, "malformed JSON: " + sanitizeParserMessage(e.what()));
  }
}

nlohmann::json parseJsonLimited(std::string_view text, const ProtocolLimits& limits) {
  return parseJsonLimited(text, limits, limits.maxRestBodyBytes);
}

}  // namespace unveil::protocol

// Fuzz target: untrusted names as the inbox and the logs handle them (protocol/text_escape.h): a name is escaped
// to printable UTF-8 that no reader can take for another name (it unescapes to the same bytes), log text never
// holds a line break or a byte that is not printable UTF-8, and a name judged printable is kept as it is.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz/protocol_checks.h"
#include "protocol/text_escape.h"

namespace {

void appendUtf8(std::string& out, std::uint32_t code) {
  if (code < 0x80) {
    out += static_cast<char>(code);
  } else if (code < 0x800) {
    out += static_cast<char>(0xC0 | (code >> 6));
    out += static_cast<char>(0x80 | (code & 0x3F));
  } else {
    out += static_cast<char>(0xE0 | (code >> 12));
    out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (code & 0x3F));
  }
}

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

// The inverse of escapeBytes, as a reader of a log would apply it; traps on a sequence escapeBytes never writes.
std::string unescape(std::string_view text) {
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '\\') {
      out += text[i];
      continue;
    }
    if (++i >= text.size()) unveil::fuzz::invariantBroken();
    switch (text[i]) {
      case '\\': out += '\\'; break;
      case 'n': out += '\n'; break;
      case 'r': out += '\r'; break;
      case 't': out += '\t'; break;
      case 'x': {
        if (i + 2 >= text.size()) unveil::fuzz::invariantBroken();
        const int hi = hexValue(text[i + 1]), lo = hexValue(text[i + 2]);
        if (hi < 0 || lo < 0) unveil::fuzz::invariantBroken();
        out += static_cast<char>(hi * 16 + lo);
        i += 2;
        break;
      }
      case 'u': {
        if (i + 6 >= text.size() || text[i + 1] != '{' || text[i + 6] != '}') unveil::fuzz::invariantBroken();
        std::uint32_t code = 0;
        for (std::size_t k = 2; k <= 5; ++k) {
          const int v = hexValue(text[i + k]);
          if (v < 0) unveil::fuzz::invariantBroken();
          code = code * 16 + static_cast<std::uint32_t>(v);
        }
        appendUtf8(out, code);
        i += 6;
        break;
      }
      default:
        unveil::fuzz::invariantBroken();
    }
  }
  return out;
}

bool printableLine(std::string_view text) {
  return unveil::protocol::unprintableReason(text) == std::nullopt && text.find('\n') == std::string_view::npos;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil;
  const std::string_view name(reinterpret_cast<const char*>(data), size);
  const std::string escaped = protocol::escapeBytes(name);
  if (!printableLine(escaped)) fuzz::invariantBroken();
  if (unescape(escaped) != name) fuzz::invariantBroken();
  const std::string quoted = protocol::quoteBytes(name);
  if (!printableLine(quoted) || quoted.size() < 2 || quoted.front() != '"' || quoted.back() != '"') {
    fuzz::invariantBroken();
  }
  if (!printableLine(protocol::escapeLogText(name))) fuzz::invariantBroken();
  // Printable names need no escape but the backslash's.
  if (!protocol::unprintableReason(name) && name.find('\\') == std::string_view::npos && escaped != name) {
    fuzz::invariantBroken();
  }
  return 0;
}

// Escaping untrusted bytes for text: one UTF-8 walk that keeps printable characters and escapes the rest.
#include "protocol/text_escape.h"

#include <cstdint>

namespace unveil::protocol {

namespace {

enum class Kind { kPrintable, kControl, kInvisible, kInvalid };

struct Unit {
  Kind kind = Kind::kPrintable;
  std::uint32_t code = 0;  // the code point (kInvalid: the byte)
  std::size_t size = 1;    // bytes taken
};

// Characters that change what a reader sees without being seen: line and paragraph separators, and the
// bidirectional marks, embeddings, overrides and isolates.
bool invisible(std::uint32_t code) {
  return code == 0x061C || code == 0x200E || code == 0x200F || code == 0x2028 || code == 0x2029 ||
         (code >= 0x202A && code <= 0x202E) || (code >= 0x2066 && code <= 0x2069);
}

// The character at `at`: a well-formed UTF-8 sequence (no overlong forms, surrogates or code points past
// U+10FFFF), or one invalid byte.
Unit next(std::string_view text, std::size_t at) {
  const auto c = static_cast<unsigned char>(text[at]);
  if (c < 0x80) {
    return Unit{c < 0x20 || c == 0x7F ? Kind::kControl : Kind::kPrintable, c, 1};
  }
  std::size_t extra = 0;
  std::uint32_t code = 0;
  if (c >= 0xC2 && c <= 0xDF) {
    extra = 1;
    code = c & 0x1F;
  } else if (c >= 0xE0 && c <= 0xEF) {
    extra = 2;
    code = c & 0x0F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    extra = 3;
    code = c & 0x07;
  } else {
    return Unit{Kind::kInvalid, c, 1};
  }
  if (at + extra >= text.size()) return Unit{Kind::kInvalid, c, 1};
  for (std::size_t k = 1; k <= extra; ++k) {
    const auto cc = static_cast<unsigned char>(text[at + k]);
    if ((cc & 0xC0) != 0x80) return Unit{Kind::kInvalid, c, 1};
    code = (code << 6) | (cc & 0x3F);
  }
  if ((extra == 2 && code < 0x800) || (extra == 3 && code < 0x10000) || (code >= 0xD800 && code <= 0xDFFF) ||
      code > 0x10FFFF) {
    return Unit{Kind::kInvalid, c, 1};
  }
  if (code >= 0x80 && code <= 0x9F) return Unit{Kind::kControl, code, extra + 1};
  return Unit{invisible(code) ? Kind::kInvisible : Kind::kPrintable, code, extra + 1};
}

constexpr char kHex[] = "0123456789abcdef";

void appendHexByte(std::string& out, unsigned byte) {
  out += "\\x";
  out += kHex[(byte >> 4) & 15];
  out += kHex[byte & 15];
}

void appendCodePoint(std::string& out, std::uint32_t code) {
  out += "\\u{";
  for (int shift = 12; shift >= 0; shift -= 4) out += kHex[(code >> shift) & 15];
  out += '}';
}

struct Style {
  bool doubleBackslash = true;
  bool escapeQuote = false;
};

std::string escape(std::string_view text, Style style) {
  std::string out;
  out.reserve(text.size() + 8);
  for (std::size_t at = 0; at < text.size();) {
    const Unit unit = next(text, at);
    switch (unit.kind) {
      case Kind::kPrintable:
        if (unit.code == '\\' && style.doubleBackslash) {
          out += "\\\\";
        } else if (unit.code == '"' && style.escapeQuote) {
          out += "\\\"";
        } else {
          out.append(text.substr(at, unit.size));
        }
        break;
      case Kind::kControl:
        if (unit.code == '\n') {
          out += "\\n";
        } else if (unit.code == '\r') {
          out += "\\r";
        } else if (unit.code == '\t') {
          out += "\\t";
        } else if (unit.code < 0x80) {
          appendHexByte(out, unit.code);
        } else {
          appendCodePoint(out, unit.code);
        }
        break;
      case Kind::kInvisible:
        appendCodePoint(out, unit.code);
        break;
      case Kind::kInvalid:
        appendHexByte(out, unit.code);
        break;
    }
    at += unit.size;
  }
  return out;
}

}  // namespace

std::string escapeBytes(std::string_view bytes) { return escape(bytes, Style{true, false}); }

std::string quoteBytes(std::string_view bytes) { return "\"" + escape(bytes, Style{true, true}) + "\""; }

std::string escapeLogText(std::string_view text) { return escape(text, Style{false, false}); }

std::optional<std::string> unprintableReason(std::string_view bytes) {
  for (std::size_t at = 0; at < bytes.size();) {
    const Unit unit = next(bytes, at);
    switch (unit.kind) {
      case Kind::kPrintable:
        break;
      case Kind::kControl:
        return unit.code == '\n' || unit.code == '\r' ? "holds a line break" : "holds a control character";
      case Kind::kInvisible:
        return "holds a line separator or a bidirectional control character";
      case Kind::kInvalid:
        return "is not valid UTF-8";
    }
    at += unit.size;
  }
  return std::nullopt;
}

}  // namespace unveil::protocol

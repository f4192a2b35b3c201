// Invariants the protocol fuzz targets check on every input: error replies serialise, parsers round-trip.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"
#include "protocol/session_messages.h"

namespace unveil::fuzz {

// A violated invariant: the fuzzer reports it as a crash, with the input that caused it.
[[noreturn]] inline void invariantBroken() { __builtin_trap(); }

inline bool isValidUtf8(std::string_view text) {
  std::size_t i = 0;
  while (i < text.size()) {
    const auto c = static_cast<unsigned char>(text[i]);
    std::size_t length = 0;
    std::uint32_t code = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      length = 2;
      code = c & 0x1F;
    } else if ((c & 0xF0) == 0xE0) {
      length = 3;
      code = c & 0x0F;
    } else if ((c & 0xF8) == 0xF0) {
      length = 4;
      code = c & 0x07;
    } else {
      return false;
    }
    if (i + length > text.size()) return false;
    for (std::size_t k = 1; k < length; ++k) {
      const auto next = static_cast<unsigned char>(text[i + k]);
      if ((next & 0xC0) != 0x80) return false;
      code = (code << 6) | (next & 0x3F);
    }
    const bool overlong = (length == 2 && code < 0x80) || (length == 3 && code < 0x800) || (length == 4 && code < 0x10000);
    if (overlong || code > 0x10FFFF || (code >= 0xD800 && code <= 0xDFFF)) return false;
    i += length;
  }
  return true;
}

// What a client gets back for an error must be well formed: a known code, and, for text the client could send
// (WebSocket text messages and JSON bodies are UTF-8), a body that serialises without replacement.
inline void checkErrorReply(const protocol::ProtocolError& error, std::string_view input) {
  namespace code = protocol::error_code;
  // The codes PROTOCOL.md section 2 lists for parsers, and the one a session command of unknown type gets.
  static const std::string_view kCodes[] = {code::kInvalidJson,  code::kTooLarge,   code::kTooDeep,
                                           code::kUnknownField, code::kMissingField, code::kWrongType,
                                           code::kOutOfRange,   code::kInvalidField, code::kUnknownType};
  bool known = false;
  for (const std::string_view c : kCodes) known = known || error.code() == c;
  if (!known) invariantBroken();
  if (!isValidUtf8(input)) return;
  try {
    const std::string body = protocol::toJson(error).dump();
    if (!isValidUtf8(body)) invariantBroken();
  } catch (const nlohmann::json::exception&) {
    invariantBroken();
  }
}

}  // namespace unveil::fuzz

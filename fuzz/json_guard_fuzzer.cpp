// Fuzz target: the guard in front of every untrusted JSON text (protocol/json_guard.h): size and depth limits, no
// repeated keys, and quoteForMessage's bounded, printable, UTF-8-preserving quotes.
#include <cstddef>
#include <cstdint>
#include <set>
#include <string>
#include <string_view>

#include "fuzz/protocol_checks.h"
#include "protocol/json_guard.h"

namespace {

// Depth as the guard counts it: arrays and objects nest, the outermost is 1; a number or string inside the
// deepest one adds no level (PROTOCOL.md section 1.2).
int depthOf(const nlohmann::json& value) {
  if (!value.is_array() && !value.is_object()) return 0;
  int deepest = 0;
  for (const auto& child : value) deepest = std::max(deepest, depthOf(child));
  return deepest + 1;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  protocol::ProtocolLimits limits;
  limits.maxJsonDepth = 8;
  const std::size_t maxBytes = 4096;
  try {
    const nlohmann::json doc = protocol::parseJsonLimited(text, limits, maxBytes);
    if (text.size() > maxBytes) fuzz::invariantBroken();
    if (depthOf(doc) > limits.maxJsonDepth) fuzz::invariantBroken();
    // What was accepted is accepted again in its own serialisation (no key can repeat in a parsed object).
    const std::string dumped = doc.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    if (!(protocol::parseJsonLimited(dumped, limits, dumped.size()) == doc)) fuzz::invariantBroken();
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, text);
  }
  // Quotes are short, hold no control characters, and keep valid UTF-8 valid.
  const std::string quoted = protocol::quoteForMessage(text);
  if (quoted.size() > 200) fuzz::invariantBroken();
  for (const char c : quoted) {
    const auto byte = static_cast<unsigned char>(c);
    if (byte < 0x20 || byte == 0x7f) fuzz::invariantBroken();
  }
  if (fuzz::isValidUtf8(text) && !fuzz::isValidUtf8(quoted)) fuzz::invariantBroken();
  return 0;
}

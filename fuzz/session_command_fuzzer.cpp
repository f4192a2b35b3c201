// Fuzz target: every session command (protocol/session_messages.h) from a text message, the id an error reply
// names, the error reply itself, and the round trip of an accepted command through toJson.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz/protocol_checks.h"
#include "protocol/json_guard.h"
#include "protocol/session_messages.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const protocol::ProtocolLimits limits;
  try {
    const protocol::SessionCommand command = protocol::parseSessionCommandText(text, limits);
    const nlohmann::json again = protocol::toJson(command);
    if (!(protocol::parseSessionCommand(again, limits) == command)) fuzz::invariantBroken();
    const nlohmann::json reread = protocol::parseJsonLimited(again.dump(), limits, limits.maxCommandBytes);
    if (!(protocol::parseSessionCommand(reread, limits) == command)) fuzz::invariantBroken();
    if (protocol::commandTypeName(command.body).empty()) fuzz::invariantBroken();
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, text);
    // The reply names the command when its id can be read; the whole reply must serialise too.
    std::optional<std::uint64_t> id;
    try {
      id = protocol::peekCommandId(protocol::parseJsonLimited(text, limits, limits.maxCommandBytes));
    } catch (const protocol::ProtocolError&) {
    }
    if (fuzz::isValidUtf8(text)) {
      try {
        (void)protocol::errorMessageJson(error, id).dump();
      } catch (const nlohmann::json::exception&) {
        fuzz::invariantBroken();
      }
    }
  }
  return 0;
}

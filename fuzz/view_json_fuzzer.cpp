// Fuzz target: the view description (protocol/view_json.h) from JSON text, and its round trip through toJson.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz/protocol_checks.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const protocol::ProtocolLimits limits;
  try {
    const nlohmann::json doc = protocol::parseJsonLimited(text, limits);
    const protocol::ViewDescription view = protocol::parseViewDescription(doc, limits);
    // The explicit form reads back to the same view, as a value and through its text.
    const nlohmann::json again = protocol::toJson(view);
    if (!(protocol::parseViewDescription(again, limits) == view)) fuzz::invariantBroken();
    const nlohmann::json reread = protocol::parseJsonLimited(again.dump(), limits);
    if (!(protocol::parseViewDescription(reread, limits) == view)) fuzz::invariantBroken();
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, text);
  }
  return 0;
}

// Fuzz target: the REST bodies (protocol/rest_messages.h): render, pick and volume-load requests, the first byte
// choosing which, with the round trip of accepted render and pick requests through toJson.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz/protocol_checks.h"
#include "protocol/json_guard.h"
#include "protocol/rest_messages.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil;
  if (size == 0) return 0;
  const int kind = data[0] % 3;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  const protocol::ProtocolLimits limits;
  try {
    const nlohmann::json doc = protocol::parseJsonLimited(text, limits);
    if (kind == 0) {
      const protocol::RenderRequest request = protocol::parseRenderRequest(doc, limits);
      if (!protocol::isValidVolumeId(request.volume)) fuzz::invariantBroken();
      if (!(protocol::parseRenderRequest(protocol::toJson(request), limits) == request)) fuzz::invariantBroken();
    } else if (kind == 1) {
      const protocol::PickRequest request = protocol::parsePickRequest(doc, limits);
      if (!(protocol::parsePickRequest(protocol::toJson(request), limits) == request)) fuzz::invariantBroken();
    } else {
      const protocol::VolumeLoadRequest request = protocol::parseVolumeLoadRequest(doc, limits);
      if (request.path.size() > protocol::kMaxVolumePathBytes) fuzz::invariantBroken();
      if (request.id && !protocol::isValidVolumeId(*request.id)) fuzz::invariantBroken();
      // An id made from the path's name is always valid.
      if (!protocol::isValidVolumeId(protocol::volumeIdFromName(request.path))) fuzz::invariantBroken();
    }
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, text);
  }
  return 0;
}

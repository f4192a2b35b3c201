// The only entry point for untrusted JSON text: size and depth limits enforced before nlohmann sees the text.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/limits.h"

namespace unveil::protocol {

// Parses text that is at most maxBytes long and nested at most limits.maxJsonDepth deep. Objects must not repeat a
// key (nlohmann would silently keep the last one, so two readers of the same message could disagree).
// Throws ProtocolError: too_large, too_deep (both checked before parsing), invalid_json.
nlohmann::json parseJsonLimited(std::string_view text, const ProtocolLimits& limits, std::size_t maxBytes);

// Same, with limits.maxRestBodyBytes as the size limit (REST bodies and files); session messages pass
// limits.maxCommandBytes to the overload above.
nlohmann::json parseJsonLimited(std::string_view text, const ProtocolLimits& limits);

// Quotes a string from a message for use inside an error message: cut to a readable length on a UTF-8 character
// boundary, so that the error body stays valid UTF-8 and small whatever the client sent.
std::string quoteForMessage(std::string_view text);

}  // namespace unveil::protocol

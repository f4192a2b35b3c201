// ProtocolError and its JSON form.
#include "protocol/errors.h"

#include <utility>

namespace unveil::protocol {

ProtocolError::ProtocolError(std::string_view code, const std::string& message, std::string field)
    : std::runtime_error(message), code_(code), field_(std::move(field)) {}

nlohmann::json toJson(const ProtocolError& error) {
  nlohmann::json body = nlohmann::json::object();
  body["code"] = error.code();
  body["message"] = error.message();
  body["field"] = error.field().empty() ? nlohmann::json(nullptr) : nlohmann::json(error.field());
  return nlohmann::json{{"error", std::move(body)}};
}

}  // namespace unveil::protocol

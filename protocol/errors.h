// The one error type of the protocol layer: a machine-readable code, the offending field and a readable message.
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace unveil::protocol {

// Clients branch on these strings, so they are part of the wire format (see PROTOCOL.md, "Errors").
namespace error_code {
inline constexpr std::string_view kInvalidJson = "invalid_json";    // not JSON, or a key repeated in an object
inline constexpr std::string_view kTooLarge = "too_large";          // the message exceeds the byte limit
inline constexpr std::string_view kTooDeep = "too_deep";            // arrays/objects nested beyond the depth limit
inline constexpr std::string_view kUnknownField = "unknown_field";  // a key the schema does not have
inline constexpr std::string_view kMissingField = "missing_field";  // a required key is absent
inline constexpr std::string_view kWrongType = "wrong_type";        // e.g. a string where a number belongs
inline constexpr std::string_view kOutOfRange = "out_of_range";     // a number or a count outside its range
inline constexpr std::string_view kInvalidField = "invalid_field";  // any other invalid value (unknown enum value...)
}  // namespace error_code

class ProtocolError : public std::runtime_error {
 public:
  // field: the JSON path of the offending value ("lens.radiusPx", "transferFunction.points[2].rgba[3]"); empty when
  // the error concerns the message as a whole.
  ProtocolError(std::string_view code, const std::string& message, std::string field = {});

  const std::string& code() const noexcept { return code_; }
  const std::string& field() const noexcept { return field_; }
  std::string message() const { return what(); }

 private:
  std::string code_;
  std::string field_;
};

// The error body of REST replies and session error messages: {"error": {"code", "message", "field"}}, with
// "field" null when the error concerns the whole message.
nlohmann::json toJson(const ProtocolError& error);

}  // namespace unveil::protocol

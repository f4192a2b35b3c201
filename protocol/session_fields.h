// Strict field readers for session commands and REST bodies: the view description's rules, reusable.
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"

namespace unveil::protocol::fields {

// Largest integer a JavaScript client can hold exactly; command ids stay below it.
inline constexpr std::uint64_t kMaxSafeInteger = (std::uint64_t{1} << 53) - 1;

std::string child(const std::string& path, std::string_view key);
std::string element(const std::string& path, std::size_t index);

// Throws ProtocolError(code, "<field> <problem>", field); an empty field stands for the whole message.
[[noreturn]] void fail(std::string_view code, const std::string& field, const std::string& problem);

// The value must be an object whose keys are all in `allowed`.
void expectObject(const nlohmann::json& j, const std::string& path, std::initializer_list<std::string_view> allowed);
const nlohmann::json* find(const nlohmann::json& object, std::string_view key);
const nlohmann::json& require(const nlohmann::json& object, const std::string& path, std::string_view key);

struct Range {
  double lo;
  double hi;
  bool loOpen = false;
  bool hiOpen = false;
  bool contains(double v) const;
  std::string describe() const;
};

double readNumber(const nlohmann::json& j, const std::string& path, const Range& range);
int readInteger(const nlohmann::json& j, const std::string& path, int lo, int hi);
std::uint64_t readUnsigned(const nlohmann::json& j, const std::string& path, std::uint64_t hi);
bool readBool(const nlohmann::json& j, const std::string& path);
// A string of 1 to maxBytes bytes.
std::string readString(const nlohmann::json& j, const std::string& path, std::size_t maxBytes);

template <std::size_t N>
std::array<double, N> readNumbers(const nlohmann::json& j, const std::string& path, const Range& range) {
  if (!j.is_array() || j.size() != N) {
    const std::string got = j.is_array() ? "an array of " + std::to_string(j.size()) : std::string(j.type_name());
    fail(error_code::kWrongType, path, "must be an array of " + std::to_string(N) + " numbers, got " + got);
  }
  std::array<double, N> result{};
  for (std::size_t i = 0; i < N; ++i) {
    result[i] = readNumber(j[i], element(path, i), range);
  }
  return result;
}

// A copy of `object` without the given keys (used to hand the rest of a message to another parser).
nlohmann::json without(const nlohmann::json& object, std::initializer_list<std::string_view> keys);

}  // namespace unveil::protocol::fields

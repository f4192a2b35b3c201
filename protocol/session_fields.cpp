// Field readers shared by the session and REST parsers; messages and paths follow the view description's style.
#include "protocol/session_fields.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "protocol/json_guard.h"

namespace unveil::protocol::fields {

using nlohmann::json;

namespace {

std::string formatBound(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

// Keys are echoed into the error's field; a client-chosen key must not make it huge or unprintable.
std::string keyForPath(std::string_view key) {
  const std::string quoted = quoteForMessage(key);
  return quoted.substr(1, quoted.size() - 2);
}

std::string joinNames(std::initializer_list<std::string_view> names) {
  std::string result;
  for (const auto name : names) {
    if (!result.empty()) {
      result += ", ";
    }
    result += name;
  }
  return result;
}

}  // namespace

bool Range::contains(double v) const { return (loOpen ? v > lo : v >= lo) && (hiOpen ? v < hi : v <= hi); }

std::string Range::describe() const {
  return (loOpen ? "(" : "[") + formatBound(lo) + ", " + formatBound(hi) + (hiOpen ? ")" : "]");
}

std::string child(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}

std::string element(const std::string& path, std::size_t index) { return path + "[" + std::to_string(index) + "]"; }

void fail(std::string_view code, const std::string& field, const std::string& problem) {
  throw ProtocolError(code, (field.empty() ? std::string("the message") : field) + " " + problem, field);
}

void expectObject(const json& j, const std::string& path, std::initializer_list<std::string_view> allowed) {
  if (!j.is_object()) {
    fail(error_code::kWrongType, path, std::string("must be an object, got ") + j.type_name());
  }
  for (const auto& item : j.items()) {
    if (std::find(allowed.begin(), allowed.end(), item.key()) == allowed.end()) {
      fail(error_code::kUnknownField, child(path, keyForPath(item.key())),
           "is not a known field; allowed here: " + joinNames(allowed));
    }
  }
}

const json* find(const json& object, std::string_view key) {
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

const json& require(const json& object, const std::string& path, std::string_view key) {
  const json* value = find(object, key);
  if (value == nullptr) {
    fail(error_code::kMissingField, child(path, key), "is required");
  }
  return *value;
}

double readNumber(const json& j, const std::string& path, const Range& range) {
  if (!j.is_number()) {
    fail(error_code::kWrongType, path, std::string("must be a number, got ") + j.type_name());
  }
  const double v = j.get<double>();
  if (!std::isfinite(v)) {
    fail(error_code::kOutOfRange, path, "must be a finite number in " + range.describe());
  }
  if (!range.contains(v)) {
    fail(error_code::kOutOfRange, path, "must be in " + range.describe() + ", got " + json(v).dump());
  }
  return v;
}

int readInteger(const json& j, const std::string& path, int lo, int hi) {
  const std::string rangeText = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  if (!j.is_number_integer()) {
    const std::string got = j.is_number() ? json(j.get<double>()).dump() : std::string(j.type_name());
    fail(error_code::kWrongType, path, "must be an integer in " + rangeText + ", got " + got);
  }
  bool inRange = false;
  if (j.is_number_unsigned()) {
    const auto v = j.get<std::uint64_t>();
    inRange = hi >= 0 && v <= static_cast<std::uint64_t>(hi) && static_cast<std::int64_t>(v) >= lo;
  } else {
    const auto v = j.get<std::int64_t>();
    inRange = v >= lo && v <= hi;
  }
  if (!inRange) {
    fail(error_code::kOutOfRange, path, "must be in " + rangeText + ", got " + j.dump());
  }
  return static_cast<int>(j.get<std::int64_t>());
}

std::uint64_t readUnsigned(const json& j, const std::string& path, std::uint64_t hi) {
  const std::string rangeText = "[0, " + std::to_string(hi) + "]";
  if (!j.is_number_integer()) {
    const std::string got = j.is_number() ? json(j.get<double>()).dump() : std::string(j.type_name());
    fail(error_code::kWrongType, path, "must be an integer in " + rangeText + ", got " + got);
  }
  if (!j.is_number_unsigned() || j.get<std::uint64_t>() > hi) {
    fail(error_code::kOutOfRange, path, "must be in " + rangeText + ", got " + j.dump());
  }
  return j.get<std::uint64_t>();
}

bool readBool(const json& j, const std::string& path) {
  if (!j.is_boolean()) {
    fail(error_code::kWrongType, path, std::string("must be a boolean, got ") + j.type_name());
  }
  return j.get<bool>();
}

std::string readString(const json& j, const std::string& path, std::size_t maxBytes) {
  if (!j.is_string()) {
    fail(error_code::kWrongType, path, std::string("must be a string, got ") + j.type_name());
  }
  const auto& text = j.get_ref<const std::string&>();
  if (text.empty() || text.size() > maxBytes) {
    fail(error_code::kOutOfRange, path,
         "must be a string of 1 to " + std::to_string(maxBytes) + " bytes, got " + std::to_string(text.size()));
  }
  return text;
}

json without(const json& object, std::initializer_list<std::string_view> keys) {
  json rest = object;
  for (const auto key : keys) {
    rest.erase(std::string(key));
  }
  return rest;
}

}  // namespace unveil::protocol::fields

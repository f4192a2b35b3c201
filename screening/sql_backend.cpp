// Result rows: typed values from SQLite, text from PostgreSQL, read through one set of getters.
#include "screening/sql_backend.h"

#include <charconv>
#include <cstdlib>

#include "screening/types.h"

namespace unveil::screening::detail {

namespace {

[[noreturn]] void badColumn(std::size_t i, const char* want) {
  throw StoreError(StoreErrorCode::kStoreCorrupt,
                   "the store holds an invalid value: column " + std::to_string(i) + " is not " + want);
}

}  // namespace

const SqlValue& SqlRow::at(std::size_t i) const {
  if (i >= values_.size()) {
    throw StoreError(StoreErrorCode::kBackend, "query result has no column " + std::to_string(i));
  }
  return values_[i];
}

bool SqlRow::isNull(std::size_t i) const { return std::holds_alternative<std::monostate>(at(i)); }

std::int64_t SqlRow::getInt(std::size_t i) const {
  const SqlValue& v = at(i);
  if (const auto* n = std::get_if<std::int64_t>(&v)) return *n;
  if (const auto* s = std::get_if<std::string>(&v)) {
    std::int64_t n = 0;
    const auto [end, ec] = std::from_chars(s->data(), s->data() + s->size(), n);
    if (ec == std::errc() && end == s->data() + s->size()) return n;
  }
  badColumn(i, "an integer");
}

double SqlRow::getDouble(std::size_t i) const {
  const SqlValue& v = at(i);
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* n = std::get_if<std::int64_t>(&v)) return static_cast<double>(*n);
  if (const auto* s = std::get_if<std::string>(&v)) {
    double d = 0;
    const auto [end, ec] = std::from_chars(s->data(), s->data() + s->size(), d);
    if (ec == std::errc() && end == s->data() + s->size()) return d;
  }
  badColumn(i, "a number");
}

std::string SqlRow::getText(std::size_t i) const {
  const SqlValue& v = at(i);
  if (const auto* s = std::get_if<std::string>(&v)) return *s;
  if (const auto* n = std::get_if<std::int64_t>(&v)) return std::to_string(*n);
  badColumn(i, "text");
}

std::optional<std::int64_t> SqlRow::getOptionalInt(std::size_t i) const {
  if (isNull(i)) return std::nullopt;
  return getInt(i);
}

std::optional<std::string> SqlRow::getOptionalText(std::size_t i) const {
  if (isNull(i)) return std::nullopt;
  return getText(i);
}

}  // namespace unveil::screening::detail

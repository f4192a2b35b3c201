// What the store's shared logic needs of a database: parameterised statements inside transactions.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace unveil::screening::detail {

// Statements write parameters as $1, $2, ... for both backends (SQLite binds them as named parameters).
using SqlValue = std::variant<std::monostate, std::int64_t, double, std::string>;
using SqlParams = std::vector<SqlValue>;

template <typename T>
SqlValue sqlOptional(const std::optional<T>& value) {
  if (!value) return std::monostate{};
  return SqlValue(*value);
}

// One result row. PostgreSQL hands back text and SQLite typed values; the getters convert either.
class SqlRow {
 public:
  explicit SqlRow(std::vector<SqlValue> values) : values_(std::move(values)) {}
  std::size_t size() const { return values_.size(); }
  bool isNull(std::size_t i) const;
  std::int64_t getInt(std::size_t i) const;
  double getDouble(std::size_t i) const;
  std::string getText(std::size_t i) const;
  std::optional<std::int64_t> getOptionalInt(std::size_t i) const;
  std::optional<std::string> getOptionalText(std::size_t i) const;

 private:
  const SqlValue& at(std::size_t i) const;
  std::vector<SqlValue> values_;
};

enum class SqlErrorKind {
  kOther,
  kUniqueViolation,
  kRetryable,               // serialisation failure or deadlock: run the transaction again
  kConnectionLost,          // before the commit: safe to run again on a fresh connection
  kConnectionLostInCommit,  // the commit's outcome is unknown
  kCorrupt,
};

class SqlError : public std::runtime_error {
 public:
  SqlError(SqlErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  SqlErrorKind kind() const noexcept { return kind_; }

 private:
  SqlErrorKind kind_;
};

class SqlTx {
 public:
  virtual ~SqlTx() = default;
  virtual std::vector<SqlRow> query(std::string_view sql, const SqlParams& params = {}) = 0;
  // Returns the number of rows changed.
  virtual std::int64_t execute(std::string_view sql, const SqlParams& params = {}) = 0;
};

// A transaction's statements on one connection of a backend, whose run(sql, params, changes) returns the rows and,
// when `changes` is given, stores the number of rows changed.
template <typename Connection>
class ConnectionTx final : public SqlTx {
 public:
  explicit ConnectionTx(Connection& connection) : connection_(connection) {}
  std::vector<SqlRow> query(std::string_view sql, const SqlParams& params) override {
    return connection_.run(sql, params, nullptr);
  }
  std::int64_t execute(std::string_view sql, const SqlParams& params) override {
    std::int64_t changes = 0;
    connection_.run(sql, params, &changes);
    return changes;
  }

 private:
  Connection& connection_;
};

enum class SqlDialect { kSqlite, kPostgres };

// PostgreSQL advisory locks of the store are (kPostgresLockClass, object): object 0 serialises migrations, and
// hashtext(user) one user's claims.
inline constexpr int kPostgresLockClass = 74205;

class SqlBackend {
 public:
  virtual ~SqlBackend() = default;
  virtual SqlDialect dialect() const = 0;
  virtual std::string describe() const = 0;
  virtual int schemaVersion() const = 0;
  // Runs body in one read-write transaction: committed when body returns, rolled back when it throws. A backend may
  // run body again after a transient conflict, so body must keep no effects outside the transaction until it ends.
  virtual void write(const std::function<void(SqlTx&)>& body) = 0;
  // A read-only transaction over one consistent snapshot.
  virtual void read(const std::function<void(SqlTx&)>& body) = 0;
};

}  // namespace unveil::screening::detail

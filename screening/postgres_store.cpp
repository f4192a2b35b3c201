// PostgreSQL behind the screening store: a small libpq connection pool, retried transactions, locked migrations.
#include "screening/postgres_store.h"

#include <libpq-fe.h>

#include <charconv>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <memory>
#include <mutex>
#include <random>
#include <thread>

#include "screening/migrations.h"
#include "screening/sql_backend.h"
#include "screening/validation.h"

namespace unveil::screening {

using detail::SqlError;
using detail::SqlErrorKind;
using detail::SqlParams;
using detail::SqlRow;
using detail::SqlTx;
using detail::SqlValue;

namespace {

// Deadlocks and serialisation failures resolve on a second try; a broken connection gets a fresh one.
constexpr int kMaxTxAttempts = 10;
constexpr int kConnectTimeoutSeconds = 10;
// The oldest server with everything the schema uses (identity columns, EXECUTE FUNCTION in triggers).
constexpr int kMinServerVersion = 110000;
// Waits between attempts: 2^attempt ms (at most 2^kMaxBackOffShift) plus up to kBackOffJitterMs, so that
// transactions that collided do not collide again in step.
constexpr int kMaxBackOffShift = 6;
constexpr unsigned kBackOffJitterMs = 8;

constexpr const char* kSchemaVersionTable =
    "CREATE TABLE schema_version (version INTEGER PRIMARY KEY, applied_ms BIGINT NOT NULL, description TEXT NOT NULL)";

std::int64_t wallClockMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

struct ResultDeleter {
  void operator()(PGresult* r) const { PQclear(r); }
};
using Result = std::unique_ptr<PGresult, ResultDeleter>;

std::string trimmed(const char* text) {
  std::string s = text ? text : "";
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

class PgConnection {
 public:
  explicit PgConnection(const std::string& conninfo) {
    const std::string timeout = std::to_string(kConnectTimeoutSeconds);
    // dbname is expanded as the whole conninfo or URL; what it sets overrides the defaults before it.
    const char* keywords[] = {"connect_timeout", "application_name", "dbname", nullptr};
    const char* values[] = {timeout.c_str(), "unveil", conninfo.c_str(), nullptr};
    conn_ = PQconnectdbParams(keywords, values, 1);
    if (!conn_ || PQstatus(conn_) != CONNECTION_OK) {
      const std::string message = conn_ ? trimmed(PQerrorMessage(conn_)) : "out of memory";
      PQfinish(conn_);
      conn_ = nullptr;
      throw SqlError(SqlErrorKind::kConnectionLost, "cannot connect to PostgreSQL: " + message);
    }
    PQsetNoticeProcessor(
        conn_, [](void*, const char*) {}, nullptr);
    // Doubles as text that reads back to the same double (the shortest such text from PostgreSQL 12 on, 17 digits
    // before): verifyAudit compares marks read back with the chain's, exactly.
    Result result(PQexec(conn_, "SET extra_float_digits = 3"));
    if (!result || PQresultStatus(result.get()) != PGRES_COMMAND_OK) {
      const std::string message = trimmed(PQerrorMessage(conn_));
      PQfinish(conn_);
      conn_ = nullptr;
      throw SqlError(SqlErrorKind::kConnectionLost, "cannot set up the PostgreSQL connection: " + message);
    }
  }
  ~PgConnection() { PQfinish(conn_); }
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  bool healthy() const { return PQstatus(conn_) == CONNECTION_OK; }
  PGconn* raw() const { return conn_; }

  void rollbackQuietly() {
    if (healthy()) Result(PQexec(conn_, "ROLLBACK"));
  }

  // Several statements without parameters (migrations, transaction control).
  void exec(const char* sql) { check(Result(PQexec(conn_, sql)), sql); }

  std::vector<SqlRow> run(std::string_view sql, const SqlParams& params, std::int64_t* changes) {
    std::vector<std::string> texts(params.size());
    std::vector<const char*> values(params.size(), nullptr);
    for (std::size_t i = 0; i < params.size(); ++i) {
      const SqlValue& v = params[i];
      if (const auto* n = std::get_if<std::int64_t>(&v)) {
        texts[i] = std::to_string(*n);
      } else if (const auto* d = std::get_if<double>(&v)) {
        char buffer[32];
        const auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, *d);
        texts[i].assign(buffer, ec == std::errc() ? end : buffer);
      } else if (const auto* s = std::get_if<std::string>(&v)) {
        texts[i] = *s;
      } else {
        continue;
      }
      values[i] = texts[i].c_str();
    }
    const std::string text(sql);
    Result result(PQexecParams(conn_, text.c_str(), static_cast<int>(params.size()), nullptr, values.data(), nullptr,
                               nullptr, 0));
    check(result, text.c_str());
    std::vector<SqlRow> rows;
    const int rowCount = PQntuples(result.get());
    const int columns = PQnfields(result.get());
    rows.reserve(static_cast<std::size_t>(rowCount));
    for (int r = 0; r < rowCount; ++r) {
      std::vector<SqlValue> row;
      row.reserve(static_cast<std::size_t>(columns));
      for (int c = 0; c < columns; ++c) {
        if (PQgetisnull(result.get(), r, c)) {
          row.emplace_back(std::monostate{});
        } else {
          row.emplace_back(
              std::string(PQgetvalue(result.get(), r, c), static_cast<std::size_t>(PQgetlength(result.get(), r, c))));
        }
      }
      rows.emplace_back(std::move(row));
    }
    if (changes) {
      const char* tuples = PQcmdTuples(result.get());
      *changes = tuples && *tuples ? std::atoll(tuples) : 0;
    }
    return rows;
  }

 private:
  void check(const Result& result, const char* sql) const {
    const ExecStatusType status = result ? PQresultStatus(result.get()) : PGRES_FATAL_ERROR;
    if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) return;
    const char* state = result ? PQresultErrorField(result.get(), PG_DIAG_SQLSTATE) : nullptr;
    const std::string code = state ? state : "";
    std::string message = trimmed(result ? PQresultErrorMessage(result.get()) : PQerrorMessage(conn_));
    if (message.empty()) message = trimmed(PQerrorMessage(conn_));
    SqlErrorKind kind = SqlErrorKind::kOther;
    if (!healthy() || code.rfind("08", 0) == 0 || code == "57P01" || code == "57P02" || code == "57P03") {
      kind = SqlErrorKind::kConnectionLost;
    } else if (code == "40001" || code == "40P01") {
      kind = SqlErrorKind::kRetryable;
    } else if (code == "23505") {
      kind = SqlErrorKind::kUniqueViolation;
    } else if (code == "XX001" || code == "XX002") {
      kind = SqlErrorKind::kCorrupt;
    }
    std::string statement(sql);
    constexpr std::size_t kShownSqlBytes = 80;
    if (statement.size() > kShownSqlBytes) statement = statement.substr(0, kShownSqlBytes) + "...";
    throw SqlError(
        kind, "PostgreSQL" + (code.empty() ? std::string() : " " + code) + ": " + message + " (in: " + statement + ")");
  }

  PGconn* conn_ = nullptr;
};

using PgTx = detail::ConnectionTx<PgConnection>;

std::string describeConnection(PGconn* conn) {
  auto field = [](const char* v) { return std::string(v && *v ? v : "(default)"); };
  std::string host = field(PQhost(conn));
  return "postgresql: host=" + host + " port=" + field(PQport(conn)) + " dbname=" + field(PQdb(conn)) +
         " user=" + field(PQuser(conn));
}

void backOff(int attempt) {
  thread_local std::minstd_rand random(static_cast<unsigned>(std::hash<std::thread::id>{}(std::this_thread::get_id())));
  const int shift = attempt < kMaxBackOffShift ? attempt : kMaxBackOffShift;
  const int ms = (1 << shift) + static_cast<int>(random() % kBackOffJitterMs);
  std::this_thread::sleep_for(std::chrono::milliseconds(ms));
}

class PgBackend final : public detail::SqlBackend {
 public:
  PgBackend(const std::string& conninfo, const StoreOptions& options) : conninfo_(conninfo), options_(options) {
    detail::checkStoreOptions(options);
    std::unique_ptr<PgConnection> first;
    try {
      first = std::make_unique<PgConnection>(conninfo_);
    } catch (const SqlError& e) {
      throw StoreError(StoreErrorCode::kUnavailable, e.what());
    }
    describe_ = describeConnection(first->raw());
    if (PQserverVersion(first->raw()) < kMinServerVersion) {
      throw StoreError(StoreErrorCode::kBackend, describe_ + ": PostgreSQL " +
                                                     std::to_string(PQserverVersion(first->raw())) +
                                                     " is too old; the store needs 11 or later");
    }
    try {
      setUpSchema(*first);
    } catch (const SqlError& e) {
      first->rollbackQuietly();
      throw StoreError(
          e.kind() == SqlErrorKind::kConnectionLost ? StoreErrorCode::kUnavailable : StoreErrorCode::kBackend,
          describe_ + ": " + e.what());
    } catch (...) {
      first->rollbackQuietly();
      throw;
    }
    open_ = 1;
    idle_.push_back(std::move(first));
  }

  detail::SqlDialect dialect() const override { return detail::SqlDialect::kPostgres; }
  std::string describe() const override { return describe_; }
  int schemaVersion() const override { return version_; }

  void write(const std::function<void(SqlTx&)>& body) override { run(body, "BEGIN", true); }
  void read(const std::function<void(SqlTx&)>& body) override {
    run(body, "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", false);
  }

 private:
  void run(const std::function<void(SqlTx&)>& body, const char* begin, bool writes) {
    for (int attempt = 1;; ++attempt) {
      std::unique_ptr<PgConnection> c = acquire();
      bool committing = false;
      try {
        c->exec(begin);
        PgTx tx(*c);
        body(tx);
        committing = true;
        c->exec("COMMIT");
        release(std::move(c));
        return;
      } catch (const SqlError& e) {
        if (e.kind() == SqlErrorKind::kConnectionLost) {
          discard(std::move(c));
          if (committing && writes) throw SqlError(SqlErrorKind::kConnectionLostInCommit, e.what());
          if (attempt < kMaxTxAttempts) {
            backOff(attempt);
            continue;
          }
          throw;
        }
        rollback(std::move(c));
        if (e.kind() == SqlErrorKind::kRetryable && attempt < kMaxTxAttempts) {
          backOff(attempt);
          continue;
        }
        throw;
      } catch (...) {
        rollback(std::move(c));
        throw;
      }
    }
  }

  void setUpSchema(PgConnection& c) {
    c.exec("BEGIN");
    c.run("SELECT pg_advisory_xact_lock($1, 0)", {std::int64_t{detail::kPostgresLockClass}}, nullptr);
    const auto count = [&](const char* sql) { return c.run(sql, {}, nullptr).at(0).getInt(0); };
    if (count("SELECT COUNT(*) FROM information_schema.tables WHERE table_schema = current_schema() "
              "AND table_name = 'schema_version'") == 0) {
      if (count("SELECT COUNT(*) FROM information_schema.tables WHERE table_schema = current_schema()") > 0) {
        throw StoreError(StoreErrorCode::kNotAStore, describe_ +
                                                         ": not a screening store: the database has tables but no "
                                                         "schema_version table");
      }
      if (!options_.createIfMissing) {
        throw StoreError(StoreErrorCode::kStoreMissing, describe_ + ": the database holds no screening store");
      }
      c.exec(kSchemaVersionTable);
    }
    version_ = static_cast<int>(count("SELECT COALESCE(MAX(version), 0) FROM schema_version"));
    const int latest = detail::latestSchemaVersion();
    if (version_ > latest) {
      throw StoreError(StoreErrorCode::kSchemaTooNew,
                       describe_ + ": the store has schema version " + std::to_string(version_) +
                           ", newer than this unveil's " + std::to_string(latest) +
                           ": open it with the unveil release that wrote it or a later one");
    }
    const int target =
        options_.schemaVersionLimit > 0 && options_.schemaVersionLimit < latest ? options_.schemaVersionLimit : latest;
    if (version_ < target && !options_.migrate) {
      throw StoreError(StoreErrorCode::kSchemaTooOld, describe_ + ": the store has schema version " +
                                                          std::to_string(version_) + "; this unveil needs " +
                                                          std::to_string(target) +
                                                          " (the server migrates it when it opens the store)");
    }
    for (const detail::Migration& m : detail::postgresMigrations()) {
      if (m.version <= version_ || m.version > target) continue;
      c.exec(m.sql);
      c.run("INSERT INTO schema_version (version, applied_ms, description) VALUES ($1, $2, $3)",
            {std::int64_t{m.version}, wallClockMs(), std::string(m.description)}, nullptr);
      version_ = m.version;
    }
    if (count("SELECT COUNT(*) FROM audit_head WHERE id = 1") != 1) {
      throw StoreError(StoreErrorCode::kStoreCorrupt, describe_ + ": the store is damaged: its audit head is missing");
    }
    c.exec("COMMIT");
  }

  std::unique_ptr<PgConnection> acquire() {
    std::unique_lock lock(mutex_);
    const bool ready = available_.wait_for(lock, std::chrono::milliseconds(options_.busyTimeoutMs),
                                           [&] { return !idle_.empty() || open_ < options_.poolSize; });
    if (!ready) {
      throw StoreError(StoreErrorCode::kUnavailable,
                       "no free PostgreSQL connection within " + std::to_string(options_.busyTimeoutMs) + " ms");
    }
    if (!idle_.empty()) {
      auto c = std::move(idle_.back());
      idle_.pop_back();
      if (c->healthy()) return c;
      --open_;
    }
    ++open_;
    lock.unlock();
    try {
      return std::make_unique<PgConnection>(conninfo_);
    } catch (...) {
      const std::lock_guard again(mutex_);
      --open_;
      available_.notify_one();
      throw;
    }
  }

  void release(std::unique_ptr<PgConnection> c) {
    const std::lock_guard lock(mutex_);
    idle_.push_back(std::move(c));
    available_.notify_one();
  }

  void discard(std::unique_ptr<PgConnection> c) {
    c.reset();
    const std::lock_guard lock(mutex_);
    --open_;
    available_.notify_one();
  }

  // A connection goes back to the pool only with its transaction closed.
  void rollback(std::unique_ptr<PgConnection> c) {
    try {
      c->exec("ROLLBACK");
    } catch (const SqlError&) {
      discard(std::move(c));
      return;
    }
    release(std::move(c));
  }

  std::string conninfo_;
  StoreOptions options_;
  std::string describe_;
  int version_ = 0;
  std::mutex mutex_;
  std::condition_variable available_;
  std::vector<std::unique_ptr<PgConnection>> idle_;
  int open_ = 0;
};

}  // namespace

PostgresStore::PostgresStore(const std::string& conninfo, const StoreOptions& options)
    : SqlScreeningStore(std::make_unique<PgBackend>(conninfo, options)) {}

}  // namespace unveil::screening

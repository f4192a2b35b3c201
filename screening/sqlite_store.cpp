// SQLite behind the screening store: file checks at open, creation by rename, migrations, one writer, pooled readers.
#include "screening/sqlite_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <mutex>
#include <unordered_map>

#include "screening/migrations.h"
#include "screening/sql_backend.h"
#include "screening/validation.h"

namespace unveil::screening {

namespace fs = std::filesystem;
using detail::SqlError;
using detail::SqlErrorKind;
using detail::SqlParams;
using detail::SqlRow;
using detail::SqlTx;
using detail::SqlValue;

namespace {

// Prepared statements kept per connection; the store's statements are a few dozen texts (filters vary them).
constexpr std::size_t kMaxCachedStatements = 128;
// A rollback after a failure must not fail in turn; a transient conflict is tried again this often.
constexpr int kMaxWriteAttempts = 5;
constexpr std::size_t kSqliteHeaderBytes = 100;
// The largest text SQLite will hold for the store: far beyond the store's own limits (a few KiB a cell), so only
// a damaged or hostile file reaches it.
constexpr int kMaxCellBytes = 16 * 1024 * 1024;

constexpr const char* kSchemaVersionTable =
    "CREATE TABLE schema_version (version INTEGER PRIMARY KEY, applied_ms INTEGER NOT NULL, "
    "description TEXT NOT NULL)";

std::int64_t wallClockMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

SqlError sqliteError(sqlite3* db, int rc, const std::string& context) {
  const int extended = db ? sqlite3_extended_errcode(db) : rc;
  const std::string message = context + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  if (extended == SQLITE_CONSTRAINT_UNIQUE || extended == SQLITE_CONSTRAINT_PRIMARYKEY) {
    return SqlError(SqlErrorKind::kUniqueViolation, message);
  }
  if ((rc & 0xff) == SQLITE_CORRUPT || (rc & 0xff) == SQLITE_NOTADB) return SqlError(SqlErrorKind::kCorrupt, message);
  if ((rc & 0xff) == SQLITE_BUSY) {
    return SqlError(SqlErrorKind::kOther, message + " (another process holds the store's lock)");
  }
  return SqlError(SqlErrorKind::kOther, message);
}

class SqliteConnection {
 public:
  SqliteConnection(const fs::path& path, int flags, int busyTimeoutMs) : path_(path.string()) {
    const int rc = sqlite3_open_v2(path_.c_str(), &db_, flags | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
      const SqlError e = sqliteError(db_, rc, "cannot open " + path_);
      sqlite3_close_v2(db_);
      db_ = nullptr;
      throw e;
    }
    sqlite3_extended_result_codes(db_, 1);
    sqlite3_busy_timeout(db_, busyTimeoutMs);
    sqlite3_limit(db_, SQLITE_LIMIT_LENGTH, kMaxCellBytes);
  }
  ~SqliteConnection() {
    for (auto& [sql, stmt] : statements_) sqlite3_finalize(stmt);
    sqlite3_close_v2(db_);
  }
  SqliteConnection(const SqliteConnection&) = delete;
  SqliteConnection& operator=(const SqliteConnection&) = delete;

  void exec(const char* sql) {
    char* error = nullptr;
    const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &error);
    if (rc != SQLITE_OK) {
      const std::string text = error ? error : sqlite3_errstr(rc);
      sqlite3_free(error);
      SqlError e = sqliteError(db_, rc, path_);
      throw SqlError(e.kind(), path_ + ": " + text);
    }
  }

  std::vector<SqlRow> run(std::string_view sql, const SqlParams& params, std::int64_t* changes) {
    sqlite3_stmt* stmt = prepare(sql);
    sqlite3_reset(stmt);
    sqlite3_clear_bindings(stmt);
    const int count = sqlite3_bind_parameter_count(stmt);
    for (int i = 1; i <= count; ++i) {
      const char* name = sqlite3_bind_parameter_name(stmt, i);
      const int number = name && name[0] == '$' ? std::atoi(name + 1) : 0;
      if (number < 1 || static_cast<std::size_t>(number) > params.size()) {
        throw SqlError(SqlErrorKind::kOther, "statement parameter " + std::string(name ? name : "?") + " has no value");
      }
      const SqlValue& v = params[static_cast<std::size_t>(number - 1)];
      int rc = SQLITE_OK;
      if (const auto* n = std::get_if<std::int64_t>(&v)) {
        rc = sqlite3_bind_int64(stmt, i, *n);
      } else if (const auto* d = std::get_if<double>(&v)) {
        rc = sqlite3_bind_double(stmt, i, *d);
      } else if (const auto* s = std::get_if<std::string>(&v)) {
        rc = sqlite3_bind_text(stmt, i, s->data(), static_cast<int>(s->size()), SQLITE_TRANSIENT);
      } else {
        rc = sqlite3_bind_null(stmt, i);
      }
      if (rc != SQLITE_OK) throw sqliteError(db_, rc, path_);
    }
    std::vector<SqlRow> rows;
    for (;;) {
      const int rc = sqlite3_step(stmt);
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) {
        const SqlError e = sqliteError(db_, rc, path_);
        sqlite3_reset(stmt);
        throw e;
      }
      const int columns = sqlite3_column_count(stmt);
      std::vector<SqlValue> values;
      values.reserve(static_cast<std::size_t>(columns));
      for (int c = 0; c < columns; ++c) {
        switch (sqlite3_column_type(stmt, c)) {
          case SQLITE_INTEGER:
            values.emplace_back(static_cast<std::int64_t>(sqlite3_column_int64(stmt, c)));
            break;
          case SQLITE_FLOAT:
            values.emplace_back(sqlite3_column_double(stmt, c));
            break;
          case SQLITE_NULL:
            values.emplace_back(std::monostate{});
            break;
          default: {
            const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt, c));
            values.emplace_back(std::string(text ? text : "", static_cast<std::size_t>(sqlite3_column_bytes(stmt, c))));
          }
        }
      }
      rows.emplace_back(std::move(values));
    }
    if (changes) *changes = sqlite3_changes64(db_);
    sqlite3_reset(stmt);
    return rows;
  }

  bool inTransaction() const { return sqlite3_get_autocommit(db_) == 0; }
  void rollbackQuietly() {
    if (inTransaction()) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }

 private:
  sqlite3_stmt* prepare(std::string_view sql) {
    std::string key(sql);
    if (const auto it = statements_.find(key); it != statements_.end()) return it->second;
    if (statements_.size() >= kMaxCachedStatements) {
      for (auto& [text, stmt] : statements_) sqlite3_finalize(stmt);
      statements_.clear();
    }
    sqlite3_stmt* stmt = nullptr;
    const int rc =
        sqlite3_prepare_v3(db_, key.c_str(), static_cast<int>(key.size()), SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
    if (rc != SQLITE_OK) throw sqliteError(db_, rc, path_);
    statements_.emplace(std::move(key), stmt);
    return stmt;
  }

  std::string path_;
  sqlite3* db_ = nullptr;
  std::unordered_map<std::string, sqlite3_stmt*> statements_;
};

using SqliteTx = detail::ConnectionTx<SqliteConnection>;

[[noreturn]] void refuse(StoreErrorCode code, const fs::path& path, const std::string& why) {
  throw StoreError(code, path.string() + ": " + why);
}

std::uint32_t bigEndian32(const unsigned char* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) | std::uint32_t{p[3]};
}

std::uintmax_t sizeOrZero(const fs::path& path) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  return ec ? 0 : size;
}

fs::path withSuffix(const fs::path& path, const char* suffix) { return fs::path(path.string() + suffix); }

// What the file itself says before SQLite reads it: an SQLite header, whole pages, as many as the header counts.
void checkFileHeader(const fs::path& path) {
  const std::uintmax_t size = sizeOrZero(path);
  if (size == 0) {
    refuse(StoreErrorCode::kNotAStore, path,
           "the file is empty, not a screening store (a missing file would be created; an empty one is not touched)");
  }
  std::array<unsigned char, kSqliteHeaderBytes> header{};
  std::ifstream in(path, std::ios::binary);
  in.read(reinterpret_cast<char*>(header.data()), header.size());
  const auto got = static_cast<std::size_t>(in.gcount());
  static constexpr char kMagic[] = "SQLite format 3";  // with its NUL: 16 bytes
  if (got < sizeof kMagic || std::memcmp(header.data(), kMagic, sizeof kMagic) != 0) {
    refuse(StoreErrorCode::kNotAStore, path, "not a screening store: the file is not an SQLite database");
  }
  if (got < kSqliteHeaderBytes) {
    refuse(StoreErrorCode::kStoreCorrupt, path,
           "the store is truncated: " + std::to_string(size) + " bytes, less than an SQLite header");
  }
  std::uint32_t pageSize = (std::uint32_t{header[16]} << 8) | header[17];
  if (pageSize == 1) pageSize = 65536;
  if (pageSize < 512 || pageSize > 65536 || (pageSize & (pageSize - 1)) != 0) {
    refuse(StoreErrorCode::kStoreCorrupt, path,
           "the store is damaged: its header gives a page size of " + std::to_string(pageSize));
  }
  // With a write-ahead log present, the log holds newer pages and SQLite's recovery decides; without one the file
  // must be complete.
  if (sizeOrZero(withSuffix(path, "-wal")) > 0) return;
  if (size % pageSize != 0) {
    refuse(StoreErrorCode::kStoreCorrupt, path,
           "the store is truncated: " + std::to_string(size) + " bytes is not a whole number of " +
               std::to_string(pageSize) + "-byte pages");
  }
  const std::uint32_t changeCounter = bigEndian32(&header[24]);
  const std::uint32_t pageCount = bigEndian32(&header[28]);
  const std::uint32_t validFor = bigEndian32(&header[92]);
  if (changeCounter == validFor && std::uintmax_t{pageCount} * pageSize > size) {
    refuse(StoreErrorCode::kStoreCorrupt, path,
           "the store is truncated: its header counts " + std::to_string(pageCount) + " pages of " +
               std::to_string(pageSize) + " bytes, the file has " + std::to_string(size) + " bytes");
  }
}

int readSchemaVersion(SqliteConnection& c) {
  const auto rows = c.run("SELECT COALESCE(MAX(version), 0) FROM schema_version", {}, nullptr);
  return static_cast<int>(rows.at(0).getInt(0));
}

// Applies migrations after `from` up to `target` in one transaction (re-reading the version under the write lock,
// since another process may have migrated meanwhile).
void migrate(SqliteConnection& c, int target) {
  c.exec("BEGIN IMMEDIATE");
  try {
    const int from = readSchemaVersion(c);
    for (const detail::Migration& m : detail::sqliteMigrations()) {
      if (m.version <= from || m.version > target) continue;
      c.exec(m.sql);
      c.run("INSERT INTO schema_version (version, applied_ms, description) VALUES ($1, $2, $3)",
            {std::int64_t{m.version}, wallClockMs(), std::string(m.description)}, nullptr);
    }
    c.exec("COMMIT");
  } catch (...) {
    c.rollbackQuietly();
    throw;
  }
}

int targetVersion(const StoreOptions& options) {
  const int latest = detail::latestSchemaVersion();
  return options.schemaVersionLimit > 0 && options.schemaVersionLimit < latest ? options.schemaVersionLimit : latest;
}

void syncPath(const fs::path& path, int flags) {
  const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

// Builds a complete store under a temporary name and links it into place: either the whole store appears or none.
void createStore(const fs::path& path, const StoreOptions& options) {
  std::error_code ec;
  if (!path.parent_path().empty()) {
    fs::create_directories(path.parent_path(), ec);
    if (ec) refuse(StoreErrorCode::kBackend, path, "cannot create its folder: " + ec.message());
  }
  const fs::path temp = withSuffix(path, (".new-" + std::to_string(::getpid())).c_str());
  for (const char* suffix : {"", "-wal", "-shm", "-journal"}) fs::remove(withSuffix(temp, suffix), ec);
  try {
    SqliteConnection c(temp, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, options.busyTimeoutMs);
    c.exec(("PRAGMA application_id = " + std::to_string(detail::kSqliteApplicationId)).c_str());
    c.exec("PRAGMA journal_mode = WAL");
    c.exec("BEGIN IMMEDIATE");
    c.exec(kSchemaVersionTable);
    c.exec("COMMIT");
    migrate(c, targetVersion(options));
  } catch (const SqlError& e) {
    fs::remove(temp, ec);
    refuse(StoreErrorCode::kBackend, path, std::string("cannot create the store: ") + e.what());
  }
  // Closing the last connection checkpointed the log into the file.
  for (const char* suffix : {"-wal", "-shm"}) fs::remove(withSuffix(temp, suffix), ec);
  syncPath(temp, O_RDONLY);
  if (::link(temp.c_str(), path.c_str()) != 0 && errno != EEXIST) {
    const int error = errno;
    fs::remove(temp, ec);
    refuse(StoreErrorCode::kBackend, path, std::string("cannot put the new store in place: ") + std::strerror(error));
  }
  // EEXIST: another process created it first; its store is the one opened.
  fs::remove(temp, ec);
  syncPath(path.parent_path().empty() ? fs::path(".") : path.parent_path(), O_RDONLY | O_DIRECTORY);
}

class SqliteBackend final : public detail::SqlBackend {
 public:
  SqliteBackend(const fs::path& path, const StoreOptions& options) : path_(path), options_(options) {
    detail::checkStoreOptions(options);
    if (!fs::exists(path)) {
      if (sizeOrZero(withSuffix(path, "-wal")) > 0) {
        refuse(StoreErrorCode::kStoreCorrupt, path,
               "the store file is missing but its write-ahead log is there: the file was moved or deleted; "
               "restore it instead of starting a new store");
      }
      if (!options.createIfMissing) refuse(StoreErrorCode::kStoreMissing, path, "there is no screening store here");
      createStore(path, options);
    }
    if (fs::is_directory(path)) refuse(StoreErrorCode::kNotAStore, path, "this is a folder, not a store file");
    checkFileHeader(path);
    try {
      writer_ = std::make_unique<SqliteConnection>(path, SQLITE_OPEN_READWRITE, options.busyTimeoutMs);
      checkContents(*writer_);
      writer_->exec("PRAGMA foreign_keys = ON");
      writer_->exec("PRAGMA synchronous = FULL");
      const auto mode = writer_->run("PRAGMA journal_mode = WAL", {}, nullptr);
      if (mode.empty() || mode[0].getText(0) != "wal") {
        refuse(StoreErrorCode::kBackend, path, "cannot switch the store to WAL mode");
      }
    } catch (const SqlError& e) {
      if (e.kind() == SqlErrorKind::kCorrupt) {
        refuse(StoreErrorCode::kStoreCorrupt, path, std::string("the store is damaged: ") + e.what());
      }
      refuse(StoreErrorCode::kBackend, path, e.what());
    }
  }

  detail::SqlDialect dialect() const override { return detail::SqlDialect::kSqlite; }
  std::string describe() const override { return "sqlite:" + path_.string(); }
  int schemaVersion() const override { return version_; }

  void write(const std::function<void(SqlTx&)>& body) override {
    const std::lock_guard lock(writeMutex_);
    for (int attempt = 1;; ++attempt) {
      try {
        writer_->exec("BEGIN IMMEDIATE");
        SqliteTx tx(*writer_);
        body(tx);
        writer_->exec("COMMIT");
        return;
      } catch (const SqlError& e) {
        writer_->rollbackQuietly();
        if (e.kind() != SqlErrorKind::kRetryable || attempt == kMaxWriteAttempts) throw;
      } catch (...) {
        writer_->rollbackQuietly();
        throw;
      }
    }
  }

  void read(const std::function<void(SqlTx&)>& body) override {
    std::unique_ptr<SqliteConnection> connection = acquireReader();
    try {
      connection->exec("BEGIN");
      SqliteTx tx(*connection);
      body(tx);
      connection->exec("COMMIT");
    } catch (...) {
      connection->rollbackQuietly();
      releaseReader(std::move(connection));
      throw;
    }
    releaseReader(std::move(connection));
  }

 private:
  // Integrity, identity and version, then migrations when allowed.
  void checkContents(SqliteConnection& c) {
    const auto check = c.run("PRAGMA quick_check", {}, nullptr);
    if (check.empty() || check[0].getText(0) != "ok") {
      refuse(StoreErrorCode::kStoreCorrupt, path_,
             "the store is damaged (SQLite quick_check: " + (check.empty() ? "no answer" : check[0].getText(0)) + ")");
    }
    const std::int64_t applicationId = c.run("PRAGMA application_id", {}, nullptr).at(0).getInt(0);
    if (applicationId != detail::kSqliteApplicationId) {
      refuse(StoreErrorCode::kNotAStore, path_,
             "not a screening store: an SQLite database of another application (application_id " +
                 std::to_string(applicationId) + ")");
    }
    const auto tables =
        c.run("SELECT COUNT(*) FROM sqlite_schema WHERE type = 'table' AND name = 'schema_version'", {}, nullptr);
    if (tables.at(0).getInt(0) != 1) {
      refuse(StoreErrorCode::kStoreCorrupt, path_, "the store is damaged: it has no schema_version table");
    }
    version_ = readSchemaVersion(c);
    const int latest = detail::latestSchemaVersion();
    if (version_ > latest) {
      refuse(StoreErrorCode::kSchemaTooNew, path_,
             "the store has schema version " + std::to_string(version_) + ", newer than this unveil's " +
                 std::to_string(latest) + ": open it with the unveil release that wrote it or a later one");
    }
    const int target = targetVersion(options_);
    if (version_ < target) {
      if (!options_.migrate) {
        refuse(StoreErrorCode::kSchemaTooOld, path_,
               "the store has schema version " + std::to_string(version_) + "; this unveil needs " +
                   std::to_string(target) + " (the server migrates it when it opens the store)");
      }
      migrate(c, target);
      version_ = readSchemaVersion(c);
    }
  }

  std::unique_ptr<SqliteConnection> acquireReader() {
    std::unique_lock lock(poolMutex_);
    poolReady_.wait(lock, [&] { return !idle_.empty() || readers_ < options_.poolSize; });
    if (!idle_.empty()) {
      auto c = std::move(idle_.back());
      idle_.pop_back();
      return c;
    }
    ++readers_;
    lock.unlock();
    try {
      auto c = std::make_unique<SqliteConnection>(path_, SQLITE_OPEN_READWRITE, options_.busyTimeoutMs);
      c->exec("PRAGMA query_only = ON");
      return c;
    } catch (...) {
      const std::lock_guard again(poolMutex_);
      --readers_;
      poolReady_.notify_one();
      throw;
    }
  }

  void releaseReader(std::unique_ptr<SqliteConnection> connection) {
    const std::lock_guard lock(poolMutex_);
    idle_.push_back(std::move(connection));
    poolReady_.notify_one();
  }

  fs::path path_;
  StoreOptions options_;
  int version_ = 0;
  std::mutex writeMutex_;
  std::unique_ptr<SqliteConnection> writer_;
  std::mutex poolMutex_;
  std::condition_variable poolReady_;
  std::vector<std::unique_ptr<SqliteConnection>> idle_;
  int readers_ = 0;
};

}  // namespace

SqliteStore::SqliteStore(const fs::path& path, const StoreOptions& options)
    : SqlScreeningStore(std::make_unique<SqliteBackend>(path, options)) {}

}  // namespace unveil::screening

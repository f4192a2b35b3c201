// The two-backend fixture: a temporary SQLite folder or a new database on the process's PostgreSQL server.
#include "tests/screening/store_test_util.h"

#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <stdexcept>

#include "screening/sqlite_store.h"
#include "screening/store_factory.h"

namespace unveil::screening::testing {

namespace {

std::unique_ptr<unveil::testing::TempPostgres> gPostgres;
std::string gPostgresError;

class PostgresEnvironment : public ::testing::Environment {
 public:
  void TearDown() override { gPostgres.reset(); }
};

[[maybe_unused]] const auto* const kEnvironment = ::testing::AddGlobalTestEnvironment(new PostgresEnvironment);

std::atomic<int> gStoreCounter{0};

}  // namespace

std::string backendName(const ::testing::TestParamInfo<Backend>& info) {
  return info.param == Backend::kSqlite ? "Sqlite" : "Postgres";
}

unveil::testing::TempPostgres& sharedPostgres() {
  if (!gPostgres) {
    if (!gPostgresError.empty()) throw std::runtime_error(gPostgresError);
    try {
      gPostgres = std::make_unique<unveil::testing::TempPostgres>();
    } catch (const std::exception& e) {
      gPostgresError = e.what();
      throw;
    }
  }
  return *gPostgres;
}

void StoreTest::SetUp() {
  const std::string id = std::to_string(getpid()) + "_" + std::to_string(gStoreCounter++);
  if (postgres()) {
    try {
      database_ = "store_" + id;
      spec_ = sharedPostgres().createDatabase(database_);
    } catch (const std::exception& e) {
      GTEST_FAIL() << "the PostgreSQL tests need a PostgreSQL server: " << e.what();
    }
  } else {
    folder_ = std::filesystem::path(::testing::TempDir()) / ("unveil-screening-" + id);
    std::filesystem::remove_all(folder_);
    spec_ = "sqlite:" + (folder_ / kSqliteStoreFileName).string();
  }
  store_ = openStore();
}

void StoreTest::TearDown() {
  if (store_ && !tampered_ && !HasFatalFailure()) {
    const AuditVerification v = store_->verifyAudit();
    EXPECT_TRUE(v.ok) << "the store a test leaves must verify: " << v.reason;
  }
  store_.reset();
  if (!folder_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(folder_, ec);
  }
}

std::unique_ptr<ScreeningStore> StoreTest::openStore(const StoreOptions& options) const {
  return ::unveil::screening::openStore(spec_, options);
}

void StoreTest::reopen(const StoreOptions& options) {
  store_.reset();
  store_ = openStore(options);
}

void StoreTest::rawSql(const std::string& sql) const {
  tampered_ = true;
  if (postgres()) {
    sharedPostgres().exec(database_, sql);
    return;
  }
  sqlite3* db = nullptr;
  const std::string path = (folder_ / kSqliteStoreFileName).string();
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    sqlite3_close(db);
    throw std::runtime_error("cannot open " + path);
  }
  sqlite3_busy_timeout(db, 10'000);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  const std::string message = error ? error : "";
  sqlite3_free(error);
  sqlite3_close(db);
  if (rc != SQLITE_OK) throw std::runtime_error("SQLite: " + message);
}

void StoreTest::removeAppendOnlyGuards() const {
  if (postgres()) {
    rawSql(
        "ALTER TABLE audit DISABLE TRIGGER USER; ALTER TABLE audit_head DISABLE TRIGGER USER; "
        "ALTER TABLE decisions DISABLE TRIGGER USER; ALTER TABLE marks DISABLE TRIGGER USER;");
  } else {
    rawSql(
        "DROP TRIGGER audit_no_update; DROP TRIGGER audit_no_delete; DROP TRIGGER audit_head_no_delete; "
        "DROP TRIGGER decisions_no_update; DROP TRIGGER decisions_no_delete; DROP TRIGGER marks_no_update; "
        "DROP TRIGGER marks_no_delete;");
  }
}

Actor screener(const std::string& name) { return {name, Role::kScreener}; }
Actor level2(const std::string& name) { return {name, Role::kLevel2}; }
Actor supervisor(const std::string& name) { return {name, Role::kSupervisor}; }
Actor systemActor() { return {"loader", Role::kSystem}; }

NewBag newBag(const std::string& path) {
  NewBag bag;
  bag.source = BagSource::kInbox;
  bag.filePath = "/var/lib/unveil/bags/" + path;
  bag.format = "nrrd";
  return bag;
}

Mark mark(double x, double y, double z, std::optional<MarkLabel> label, std::optional<std::string> note) {
  Mark m;
  m.pointMm = {x, y, z};
  m.label = label;
  m.note = std::move(note);
  return m;
}

std::string expectStoreError(StoreErrorCode code, const std::function<void()>& f, const std::string& contains) {
  try {
    f();
  } catch (const StoreError& e) {
    EXPECT_EQ(toString(e.code()), toString(code)) << e.what();
    EXPECT_NE(std::string(e.what()).find(contains), std::string::npos)
        << "message '" << e.what() << "' lacks '" << contains << "'";
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected StoreError " << toString(code) << ", got another exception: " << e.what();
    return e.what();
  }
  ADD_FAILURE() << "expected StoreError " << toString(code) << ", nothing was thrown";
  return {};
}

std::vector<std::string> auditActions(ScreeningStore& store) {
  std::vector<std::string> actions;
  AuditFilter filter;
  filter.limit = kMaxPageLimit;
  for (;;) {
    const auto page = store.listAudit(filter);
    for (const auto& r : page) actions.push_back(r.action);
    if (static_cast<int>(page.size()) < filter.limit) break;
    filter.afterSeq = page.back().seq;
  }
  return actions;
}

std::int64_t auditCount(ScreeningStore& store) { return static_cast<std::int64_t>(auditActions(store).size()); }

}  // namespace unveil::screening::testing

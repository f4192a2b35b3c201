// Opening stores: migrations from empty and from an older version, newer versions refused, and files that are not
// an intact store (truncated, damaged, empty, foreign) refused without being touched; store specs.
#include <sqlite3.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <random>
#include <string>

#include "screening/audit_chain.h"
#include "screening/migrations.h"
#include "screening/sqlite_store.h"
#include "screening/store_factory.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

namespace fs = std::filesystem;

using OpenStoreTest = StoreTest;
UNVEIL_STORE_SUITE(OpenStoreTest);

TEST_P(OpenStoreTest, AnEmptyPlaceGetsTheLatestSchema) {
  EXPECT_EQ(store_->schemaVersion(), detail::latestSchemaVersion());
  EXPECT_GE(detail::latestSchemaVersion(), 2);
  EXPECT_EQ(store_->describe().rfind(postgres() ? "postgresql: " : "sqlite:", 0), 0u) << store_->describe();
  EXPECT_EQ(store_->describe().find("password"), std::string::npos);
  const AuditVerification v = store_->verifyAudit();
  EXPECT_TRUE(v.ok);
  EXPECT_EQ(v.records, 0);
  EXPECT_EQ(v.headHash, kGenesisHash);
  // Opening again applies nothing and keeps the version.
  reopen();
  EXPECT_EQ(store_->schemaVersion(), detail::latestSchemaVersion());
}

TEST_P(OpenStoreTest, AnOlderStoreIsMigratedKeepingItsData) {
  // Start again from an empty place, opened at version 1 only.
  store_.reset();
  if (postgres()) {
    database_ += "_v1";
    spec_ = sharedPostgres().createDatabase(database_);
  } else {
    fs::remove_all(folder_);
  }
  StoreOptions v1;
  v1.schemaVersionLimit = 1;
  store_ = openStore(v1);
  ASSERT_EQ(store_->schemaVersion(), 1);
  store_.reset();
  // A bag and its record as an unveil of version 1 wrote them (the operations of this one expect the latest schema).
  Bag a;
  a.id = 1;
  a.filePath = "a.nrrd";
  AuditRecord added;
  added.seq = 1;
  added.timeMs = kT0;
  added.user = "loader";
  added.role = "system";
  added.bagId = a.id;
  added.action = std::string(kActionBagAdded);
  const nlohmann::json payload{
      {"source", "inbox"}, {"filePath", a.filePath}, {"format", "nrrd"}, {"metadata", nlohmann::json::object()}};
  added.payload = payload.dump();
  added.prevHash = std::string(kGenesisHash);
  added.hash = auditRecordHash(added);
  const std::string t0 = std::to_string(kT0);
  rawSql("INSERT INTO bags (created_ms, source, file_path, format, status, level, queued_ms) VALUES (" + t0 +
         ", 'inbox', 'a.nrrd', 'nrrd', 'queued', 1, " + t0 + ")");
  rawSql("INSERT INTO audit (seq, time_ms, user_name, role, bag_id, action, payload, prev_hash, hash) VALUES (1, " +
         t0 + ", 'loader', 'system', 1, 'bag.added', '" + added.payload + "', '" + added.prevHash + "', '" +
         added.hash + "')");
  rawSql("UPDATE audit_head SET last_seq = 1, last_hash = '" + added.hash + "' WHERE id = 1");

  StoreOptions noMigration;
  noMigration.migrate = false;
  expectStoreError(
      StoreErrorCode::kSchemaTooOld, [&] { openStore(noMigration); }, "schema version 1");

  reopen();
  EXPECT_EQ(store_->schemaVersion(), detail::latestSchemaVersion());
  ASSERT_TRUE(store_->getBag(a.id));
  EXPECT_EQ(store_->getBag(a.id)->filePath, a.filePath);
  EXPECT_TRUE(store_->verifyAudit().ok);
  EXPECT_FALSE(store_->getBag(a.id)->contentSha256) << "older bags keep none";
  NewBag b = newBag("b.nrrd");
  b.contentSha256 = std::string(64, 'b');
  store_->addBag(b, systemActor(), kT0 + 1);
  const AuditVerification v = store_->verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.records, 2);
}

TEST_P(OpenStoreTest, AStoreFromANewerUnveilIsRefused) {
  store_.reset();
  rawSql("INSERT INTO schema_version (version, applied_ms, description) VALUES (99, 0, 'from the future')");
  expectStoreError(
      StoreErrorCode::kSchemaTooNew, [&] { openStore(); }, "99");
}

TEST_P(OpenStoreTest, AMissingStoreIsCreatedOnlyWhenAllowed) {
  store_.reset();
  StoreOptions noCreate;
  noCreate.createIfMissing = false;
  EXPECT_NO_THROW(openStore(noCreate));  // it exists now
  if (postgres()) {
    const std::string empty = sharedPostgres().createDatabase(database_ + "_empty");
    expectStoreError(
        StoreErrorCode::kStoreMissing, [&] { ::unveil::screening::openStore(empty, noCreate); }, "no screening store");
    // Nothing was created: a normal open now creates the schema.
    EXPECT_EQ(::unveil::screening::openStore(empty)->schemaVersion(), detail::latestSchemaVersion());
  } else {
    const fs::path elsewhere = folder_ / "sub" / "dir" / "screening.db";
    expectStoreError(
        StoreErrorCode::kStoreMissing,
        [&] { ::unveil::screening::openStore("sqlite:" + elsewhere.string(), noCreate); }, "no screening store");
    EXPECT_FALSE(fs::exists(elsewhere));
    EXPECT_FALSE(fs::exists(elsewhere.parent_path()));
    EXPECT_EQ(::unveil::screening::openStore("sqlite:" + elsewhere.string())->schemaVersion(),
              detail::latestSchemaVersion());
    EXPECT_TRUE(fs::exists(elsewhere));
  }
}

TEST_P(OpenStoreTest, AForeignDatabaseIsRefusedAndLeftAlone) {
  store_.reset();
  if (postgres()) {
    const std::string name = database_ + "_foreign";
    sharedPostgres().createDatabase(name);
    sharedPostgres().exec(name, "CREATE TABLE invoices (id INT); INSERT INTO invoices VALUES (1)");
    expectStoreError(
        StoreErrorCode::kNotAStore, [&] { ::unveil::screening::openStore(sharedPostgres().conninfo(name)); },
        "not a screening store");
    EXPECT_NO_THROW(sharedPostgres().exec(name, "SELECT id FROM invoices"));
    EXPECT_THROW(sharedPostgres().exec(name, "SELECT 1 FROM schema_version"), std::runtime_error);
  } else {
    const fs::path other = folder_ / "other.db";
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(other.c_str(), &db), SQLITE_OK);
    sqlite3_exec(db, "CREATE TABLE invoices (id INT)", nullptr, nullptr, nullptr);
    sqlite3_close(db);
    const auto size = fs::file_size(other);
    expectStoreError(
        StoreErrorCode::kNotAStore, [&] { SqliteStore s(other); }, "another application");
    EXPECT_EQ(fs::file_size(other), size);
  }
}

TEST_P(OpenStoreTest, TwoInstancesShareOneStore) {
  auto other = openStore();
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = other->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 1);
  ASSERT_TRUE(claim);
  EXPECT_EQ(claim->bag.id, a.id);
  EXPECT_EQ(store_->getBag(a.id)->status, BagStatus::kAssigned);
  store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 2);
  EXPECT_EQ(other->getBag(a.id)->status, BagStatus::kDecided);
  EXPECT_TRUE(other->verifyAudit().ok);
  EXPECT_EQ(other->verifyAudit().records, 3);
}

// --- SQLite files that are not an intact store.

class SqliteFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    folder_ = fs::path(::testing::TempDir()) / ("unveil-sqlite-files-" + std::to_string(::getpid()));
    fs::remove_all(folder_);
    fs::create_directories(folder_);
    path_ = folder_ / kSqliteStoreFileName;
  }
  void TearDown() override { fs::remove_all(folder_); }

  // A store with enough records to span many pages, closed (so its log is folded into the file).
  void writeStore(int bags) {
    SqliteStore store(path_);
    for (int i = 0; i < bags; ++i) {
      NewBag nb = newBag("bag-" + std::to_string(i) + ".nrrd");
      nb.metadata.extra = {{"padding", std::string(500, 'p')}};
      store.addBag(nb, systemActor(), kT0 + i);
    }
  }
  std::string refusal(StoreErrorCode code, const std::string& contains) {
    return expectStoreError(
        code, [&] { SqliteStore s(path_); }, contains);
  }

  fs::path folder_;
  fs::path path_;
};

TEST_F(SqliteFileTest, ATextFileIsNotAStore) {
  std::ofstream(path_) << "bag,verdict\n1,clear\n";
  refusal(StoreErrorCode::kNotAStore, "not an SQLite database");
  std::ifstream in(path_);
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first, "bag,verdict");
}

TEST_F(SqliteFileTest, AnEmptyFileIsRefusedNotFilled) {
  std::ofstream(path_).close();
  refusal(StoreErrorCode::kNotAStore, "empty");
  EXPECT_EQ(fs::file_size(path_), 0u);
}

TEST_F(SqliteFileTest, ATruncatedStoreIsRefused) {
  writeStore(200);
  const auto size = fs::file_size(path_);
  ASSERT_GT(size, 40u * 4096u);
  fs::resize_file(path_, size / 2);
  refusal(StoreErrorCode::kStoreCorrupt, "truncated");
  fs::resize_file(path_, 60);  // not even a header
  refusal(StoreErrorCode::kStoreCorrupt, "truncated");
  fs::resize_file(path_, size / 2 + 100);  // not whole pages
  refusal(StoreErrorCode::kStoreCorrupt, "truncated");
}

TEST_F(SqliteFileTest, ADamagedStoreIsRefused) {
  writeStore(200);
  const auto size = fs::file_size(path_);
  {
    // Random bytes over pages 3 to 10: b-tree pages of the bags table.
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    std::mt19937 random(7);
    f.seekp(2 * 4096);
    for (int i = 0; i < 8 * 4096; ++i) f.put(static_cast<char>(random() & 0xff));
  }
  EXPECT_EQ(fs::file_size(path_), size);
  refusal(StoreErrorCode::kStoreCorrupt, "damaged");
}

TEST_F(SqliteFileTest, ADamagedHeaderIsRefused) {
  writeStore(5);
  {
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(16);
    f.put(static_cast<char>(0x03));  // page size 0x0300 = 768: not a power of two
  }
  refusal(StoreErrorCode::kStoreCorrupt, "page size");
}

TEST_F(SqliteFileTest, AStoreWithoutItsFileButWithItsLogIsNotRecreated) {
  writeStore(1);
  fs::rename(path_, folder_ / "moved.db");
  std::ofstream(fs::path(path_.string() + "-wal")) << std::string(4096, 'w');
  refusal(StoreErrorCode::kStoreCorrupt, "write-ahead log");
  EXPECT_FALSE(fs::exists(path_));
}

TEST_F(SqliteFileTest, AMissingStoreAppearsComplete) {
  SqliteStore store(path_);
  EXPECT_TRUE(fs::exists(path_));
  for (const auto& entry : fs::directory_iterator(folder_)) {
    EXPECT_EQ(entry.path().string().find(".new-"), std::string::npos) << entry.path();
  }
}

TEST(StoreSpec, NamesItsBackend) {
  EXPECT_EQ(storeKindOf("sqlite:/var/lib/unveil/screening.db"), StoreKind::kSqlite);
  EXPECT_EQ(storeKindOf("postgresql://unveil@db.example:5432/screening"), StoreKind::kPostgres);
  EXPECT_EQ(storeKindOf("postgres://db/screening?sslmode=require"), StoreKind::kPostgres);
  EXPECT_EQ(storeKindOf("host=db dbname=screening"), StoreKind::kPostgres);
  for (const std::string bad : {"", "sqlite:", "mysql://db", "/var/lib/unveil/screening.db", "password"}) {
    const std::string message = expectStoreError(
        StoreErrorCode::kInvalidInput, [&] { storeKindOf(bad); }, "sqlite:PATH");
    if (bad.size() > std::string("sqlite:").size()) {
      EXPECT_EQ(message.find(bad), std::string::npos) << "the spec is not repeated";
    }
  }
  expectStoreError(
      StoreErrorCode::kUnavailable, [&] { openStore("host=/nonexistent-folder port=1 dbname=x connect_timeout=2"); },
      "connect");
}

TEST(StoreSpec, TheDefaultStateFolderFollowsXdgThenHome) {
  const char* savedState = std::getenv("XDG_STATE_HOME");
  const char* savedHome = std::getenv("HOME");
  const std::string state = savedState ? savedState : "";
  const std::string home = savedHome ? savedHome : "";
  setenv("XDG_STATE_HOME", "/srv/state", 1);
  EXPECT_EQ(defaultStateDir(), fs::path("/srv/state/unveil"));
  unsetenv("XDG_STATE_HOME");
  setenv("HOME", "/home/screener", 1);
  EXPECT_EQ(defaultStateDir(), fs::path("/home/screener/.local/state/unveil"));
  EXPECT_EQ(sqliteSpecForStateDir("/srv/x"), "sqlite:/srv/x/screening.db");
  unsetenv("HOME");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [] { defaultStateDir(); }, "HOME");
  if (savedState) setenv("XDG_STATE_HOME", state.c_str(), 1);
  if (savedHome) setenv("HOME", home.c_str(), 1);
}

}  // namespace
}  // namespace unveil::screening::testing

// The two-backend fixture of the store tests (SQLite and a real PostgreSQL server) and the functions they share.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "screening/screening_store.h"
#include "tests/screening/temp_postgres.h"

namespace unveil::screening::testing {

enum class Backend { kSqlite, kPostgres };
std::string backendName(const ::testing::TestParamInfo<Backend>& info);

// One PostgreSQL server per test process, started on first use and stopped when the process's tests end.
// Throws std::runtime_error when it cannot be started (the binaries missing, say).
unveil::testing::TempPostgres& sharedPostgres();

// A fresh, empty store for each test: a new SQLite file or a new PostgreSQL database.
class StoreTest : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override;
  void TearDown() override;

  bool postgres() const { return GetParam() == Backend::kPostgres; }
  // Opens another instance on the same store (a second server, a reopened one).
  std::unique_ptr<ScreeningStore> openStore(const StoreOptions& options = {}) const;
  void reopen(const StoreOptions& options = {});
  // SQL straight on the store's database, past the store (for tampering); throws with the database's message.
  void rawSql(const std::string& sql) const;
  // Drops (SQLite) or disables (PostgreSQL) the triggers that keep audit records, decisions and marks unchanged,
  // so that a test can tamper with them.
  void removeAppendOnlyGuards() const;

  std::string spec_;
  std::string database_;
  // Set by rawSql: the tables may then differ from the chain on purpose. Otherwise every test's store ends with its
  // chain and tables verifying (TearDown checks), whatever the test did through the store.
  mutable bool tampered_ = false;
  std::filesystem::path folder_;
  std::unique_ptr<ScreeningStore> store_;
};

#define UNVEIL_STORE_SUITE(Suite)                                                               \
  INSTANTIATE_TEST_SUITE_P(Backends, Suite,                                                     \
                           ::testing::Values(::unveil::screening::testing::Backend::kSqlite,    \
                                             ::unveil::screening::testing::Backend::kPostgres), \
                           ::unveil::screening::testing::backendName)

// 2025-12-06T05:46:40Z: the tests' clock starts here and moves only as they say.
inline constexpr TimeMs kT0 = 1'765'000'000'000;
inline constexpr std::int64_t kLeaseMs = 60'000;

Actor screener(const std::string& name);
Actor level2(const std::string& name);
Actor supervisor(const std::string& name);
Actor systemActor();
NewBag newBag(const std::string& path);
Mark mark(double x, double y, double z, std::optional<MarkLabel> label = std::nullopt,
          std::optional<std::string> note = std::nullopt);

// Runs f, expecting a StoreError with this code whose message contains `contains`; returns the message.
std::string expectStoreError(StoreErrorCode code, const std::function<void()>& f, const std::string& contains = "");

std::vector<std::string> auditActions(ScreeningStore& store);
std::int64_t auditCount(ScreeningStore& store);

}  // namespace unveil::screening::testing

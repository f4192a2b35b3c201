// The audit writer on its own, over a real SQLite store: records are written in the order they were handed over
// and a flush waits for them; a flood of sign-ins beyond the bound is refused, counted and told in one
// access.dropped record after the last sign-in, while the session records still get through.
#include "session/audit_writer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "screening/limits.h"
#include "screening/store_factory.h"
#include "session/screening_settings.h"

namespace unveil::session {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

class AuditWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("unveil-audit-writer-" + std::to_string(std::random_device{}()));
    fs::create_directories(dir_);
    store_ = screening::openStore("sqlite:" + (dir_ / "store.db").string(), {});
    screening::NewBag bag;
    bag.filePath = (dir_ / "bag.nrrd").string();
    bag.format = "nrrd";
    bagId_ = store_->addBag(bag, screening::Actor{"inbox", screening::Role::kSystem}, 1'797'000'000'000).id;
  }
  void TearDown() override {
    store_.reset();
    std::error_code error;
    fs::remove_all(dir_, error);
  }
  // Every record of the trail after the bag's own, in order.
  std::vector<screening::AuditRecord> written() {
    std::vector<screening::AuditRecord> out;
    screening::AuditFilter filter;
    filter.limit = screening::kMaxPageLimit;
    for (;;) {
      const auto page = store_->listAudit(filter);
      for (const auto& record : page) {
        if (record.action != "bag.added") out.push_back(record);
      }
      if (static_cast<int>(page.size()) < filter.limit) return out;
      filter.afterSeq = page.back().seq;
    }
  }
  static Identity screener(const std::string& user) {
    Identity identity;
    identity.user = user;
    identity.role = Role::kScreener;
    return identity;
  }
  static AccessEvent failedSignIn(const std::string& claimed) {
    return AccessEvent{false, SignInMethod::kToken, std::nullopt, claimed, "10.0.0.1", "wrong secret"};
  }

  fs::path dir_;
  std::unique_ptr<screening::ScreeningStore> store_;
  screening::BagId bagId_ = 0;
  const Identity sam_ = screener("sam");
};

TEST_F(AuditWriterTest, RecordsAreWrittenInTheOrderHandedOverOnceFlushed) {
  AuditWriter writer(*store_, false);
  writer.verifyAtStart();
  ASSERT_FALSE(writer.readOnly());
  // Handed over before the writer runs: they wait for it, in order, sign-ins among them.
  writer.recordLater(sam_, bagId_, "session.command", json{{"n", 1}});
  EXPECT_TRUE(writer.recordAccess(failedSignIn("k1")));
  writer.recordLater(sam_, bagId_, "session.command", json{{"n", 2}});
  EXPECT_TRUE(written().empty());
  writer.start();
  for (int n = 3; n <= 40; ++n) writer.recordLater(sam_, bagId_, "session.command", json{{"n", n}});
  writer.flush();
  const auto records = written();
  ASSERT_EQ(records.size(), 41u);
  EXPECT_EQ(json::parse(records[0].payload)["n"], 1);
  EXPECT_EQ(records[1].action, "access.sign_in");
  EXPECT_EQ(records[1].user, "unveil");
  EXPECT_EQ(json::parse(records[1].payload)["claimed"], "k1");
  for (std::size_t i = 2; i < records.size(); ++i) {
    EXPECT_EQ(records[i].action, "session.command");
    EXPECT_EQ(records[i].user, "sam");
    EXPECT_EQ(records[i].bagId, bagId_);
    EXPECT_EQ(json::parse(records[i].payload)["n"], static_cast<int>(i)) << "record " << i;
  }
  EXPECT_TRUE(store_->verifyAudit().ok);
}

TEST_F(AuditWriterTest, SignInsBeyondTheBoundAreCountedInOneRecordAfterTheLastSignIn) {
  AuditWriter writer(*store_, false);
  writer.verifyAtStart();
  // The writer does not run yet, so that nothing drains the queue: the bound is met exactly.
  for (std::size_t i = 0; i < ScreeningSettings::kMaxPendingAccessRecords; ++i) {
    ASSERT_TRUE(writer.recordAccess(failedSignIn("t" + std::to_string(i)))) << i;
  }
  constexpr int kRefused = 5;
  for (int i = 0; i < kRefused; ++i) EXPECT_FALSE(writer.recordAccess(failedSignIn("late")));
  // The session's records are not crowded out by the sign-ins waiting.
  writer.recordLater(sam_, bagId_, "session.command", json{{"n", 1}});
  writer.start();
  writer.flush();
  // The count is queued once no sign-in waits; an orderly stop writes everything handed over.
  writer.stop();
  EXPECT_FALSE(writer.recordAccess(failedSignIn("after")));

  const auto records = written();
  std::size_t signIns = 0;
  std::int64_t lastSignInSeq = 0;
  std::vector<screening::AuditRecord> dropped;
  bool session = false;
  for (const auto& record : records) {
    if (record.action == "access.sign_in") {
      ++signIns;
      lastSignInSeq = record.seq;
      EXPECT_NE(json::parse(record.payload)["claimed"], "late");
    } else if (record.action == "access.dropped") {
      dropped.push_back(record);
    } else if (record.action == "session.command") {
      session = true;
    }
  }
  EXPECT_EQ(signIns, ScreeningSettings::kMaxPendingAccessRecords);
  EXPECT_TRUE(session);
  ASSERT_EQ(dropped.size(), 1u);
  EXPECT_EQ(json::parse(dropped[0].payload)["count"], kRefused);
  EXPECT_EQ(dropped[0].user, "unveil");
  EXPECT_GT(dropped[0].seq, lastSignInSeq);
  EXPECT_EQ(records.size(), ScreeningSettings::kMaxPendingAccessRecords + 2);
}

}  // namespace
}  // namespace unveil::session

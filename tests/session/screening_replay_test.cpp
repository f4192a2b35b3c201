// Reading still frame records back for replay: a good record gives its view and hash; a damaged or hostile one
// (no view, a view the protocol refuses, a hash that is not 64 lowercase hex digits) is refused with the seq named.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "protocol/view_json.h"
#include "session/screening_replay.h"

namespace unveil::session {
namespace {

using nlohmann::json;

const std::string kHash(64, 'a');

screening::AuditRecord stillRecord(const json& payload, std::int64_t seq = 7) {
  screening::AuditRecord record;
  record.seq = seq;
  record.timeMs = 1'797'000'000'000;
  record.user = "sam";
  record.bagId = 3;
  record.action = "frame.still";
  record.payload = payload.dump();
  return record;
}

json goodView() { return {{"width", 64}, {"height", 48}, {"camera", {{"eye", {0, -100, 0}}, {"center", {0, 0, 0}}}}}; }

TEST(RecordedStill, AGoodRecordGivesItsViewAndHash) {
  const auto still = recordedStill(stillRecord({{"view", goodView()}, {"pixelSha256", kHash}, {"frameId", 12}}), {});
  ASSERT_TRUE(still);
  EXPECT_EQ(still->seq, 7);
  EXPECT_EQ(still->user, "sam");
  EXPECT_EQ(still->frameId, 12u);
  EXPECT_EQ(still->pixelSha256, kHash);
  EXPECT_EQ(still->view, protocol::parseViewDescription(goodView(), {}));
  EXPECT_EQ(still->view.width, 64);
}

TEST(RecordedStill, OtherActionsAreNotStillFrames) {
  screening::AuditRecord record = stillRecord({{"view", goodView()}, {"pixelSha256", kHash}});
  record.action = "session.command";
  EXPECT_FALSE(recordedStill(record, {}));
}

TEST(RecordedStill, DamagedOrHostileRecordsAreRefusedNamingTheirSeq) {
  json badView = goodView();
  badView["width"] = 1e12;
  const std::vector<std::string> payloads{
      "not json",
      json::array().dump(),
      json{{"pixelSha256", kHash}}.dump(),
      json{{"view", goodView()}}.dump(),
      json{{"view", goodView()}, {"pixelSha256", 42}}.dump(),
      json{{"view", goodView()}, {"pixelSha256", std::string(63, 'a')}}.dump(),
      json{{"view", goodView()}, {"pixelSha256", std::string(64, 'A')}}.dump(),
      json{{"view", goodView()}, {"pixelSha256", std::string(62, 'a') + "\r\n"}}.dump(),
      json{{"view", badView}, {"pixelSha256", kHash}}.dump(),
      json{{"view", "camera"}, {"pixelSha256", kHash}}.dump(),
  };
  for (const std::string& payload : payloads) {
    screening::AuditRecord record = stillRecord({}, 41);
    record.payload = payload;
    try {
      (void)recordedStill(record, {});
      ADD_FAILURE() << "accepted: " << payload;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("record 41"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace unveil::session

// Reading still frame records back for replay: a good record gives its view and hash; a damaged or hostile one
// (no view, a view the protocol refuses, a hash that is not 64 lowercase hex digits) is refused with the seq named.
// A tip.projected record is enough to project the same threat again, and one that no longer comes out the same
// says why.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "protocol/view_json.h"
#include "render/tip/threat_model.h"
#include "session/screening_replay.h"
#include "tests/tip/tip_test_util.h"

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

// What the residency records with tip.projected (session/bag_residency.cpp), for a projection.
json projectedRecord(const Projection& p, std::uint32_t seed) {
  const auto vec = [](Vec3f v) { return json::array({v.x, v.y, v.z}); };
  return json{{"threat", p.threatName}, {"for", "sam"},  {"seed", seed}, {"towardsViewer", vec(p.towardsViewer)},
              {"centerMm", vec(p.sphereCenterMm)}, {"digest", projectionDigest(p)}};
}

TEST(RecordedTip, TheRecordProjectsTheSameThreatAgain) {
  const Volume bag = test::shelfBag(100, 2.f, true);
  const Projection original = projectThreat(bag, *calibrationFromProvenance(bag), *findThreat("shuriken"), 11);
  std::string whyNot;
  const auto again = projectRecordedTip(bag, projectedRecord(original, 11).dump(), whyNot);
  ASSERT_TRUE(again) << whyNot;
  EXPECT_EQ(again->values, original.values);
  EXPECT_EQ(again->coverage, original.coverage);
  EXPECT_EQ(again->originVoxel.x, original.originVoxel.x);
  EXPECT_EQ(again->originVoxel.z, original.originVoxel.z);
}

TEST(RecordedTip, ARecordThatNoLongerComesOutTheSameSaysWhy) {
  const Volume bag = test::shelfBag(100, 2.f, true);
  const Projection original = projectThreat(bag, *calibrationFromProvenance(bag), *findThreat("shuriken"), 11);
  std::string whyNot;
  json record = projectedRecord(original, 11);
  record["digest"] = "0123456789abcdef";
  EXPECT_FALSE(projectRecordedTip(bag, record.dump(), whyNot));
  EXPECT_NE(whyNot.find("does not come out as recorded"), std::string::npos) << whyNot;
  // A record from before the digest: the centre decides.
  record.erase("digest");
  record["seed"] = 12;
  whyNot.clear();
  EXPECT_FALSE(projectRecordedTip(bag, record.dump(), whyNot));
  EXPECT_NE(whyNot.find("lands elsewhere"), std::string::npos) << whyNot;
  record["seed"] = 11;
  whyNot.clear();
  EXPECT_TRUE(projectRecordedTip(bag, record.dump(), whyNot)) << whyNot;
  // Hostile or foreign records.
  for (const std::string& text : {std::string("not json"), json{{"threat", "shuriken"}}.dump(),
                                  json{{"threat", "shuriken"}, {"seed", -3}}.dump(),
                                  json{{"threat", "shuriken"}, {"seed", 11}, {"towardsViewer", "up"}}.dump()}) {
    whyNot.clear();
    EXPECT_FALSE(projectRecordedTip(bag, text, whyNot)) << text;
    EXPECT_FALSE(whyNot.empty()) << text;
  }
  record["threat"] = "crossbow";
  whyNot.clear();
  EXPECT_FALSE(projectRecordedTip(bag, record.dump(), whyNot));
  EXPECT_NE(whyNot.find("no 'crossbow'"), std::string::npos) << whyNot;
  // A scan without a calibration, and none recorded: it cannot be projected again.
  Volume raw = test::shelfBag(100, 2.f, true);
  raw.provenance.format = "raw";
  record["threat"] = "shuriken";
  whyNot.clear();
  EXPECT_FALSE(projectRecordedTip(raw, record.dump(), whyNot));
  EXPECT_NE(whyNot.find("--material-scale"), std::string::npos) << whyNot;
}

TEST(RecordedTip, TheFramesBetweenProjectionAndRemovalHoldTheThreat) {
  EXPECT_TRUE(tipEntersVolume("tip.projected"));
  EXPECT_FALSE(tipEntersVolume("tip.scored"));
  EXPECT_TRUE(tipLeavesVolume("tip.removed"));
  EXPECT_TRUE(tipLeavesVolume("bag.decided"));
  EXPECT_FALSE(tipLeavesVolume("tip.scored"));  // the reveal still shows it
}

}  // namespace
}  // namespace unveil::session

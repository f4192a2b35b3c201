// Machine alarms through a real server on loopback: a packed bag with a steel blade gets an alarm of source machine
// from its candidate search, handed out with the bag; the decision is refused until it is answered, a confirmed one
// makes the bag suspect, and the bag's machine alarms export as a DICOS TDR of type MACHINE that reads back. A clean
// bag has no candidate above the alarm score: no alarm, and a CLEAR machine report. A decision while the search has
// not finished is refused as alarms_pending.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/io/dicos.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/bag_candidates.h"
#include "session/screening_service.h"
#include "test_client.h"

namespace unveil::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::as;
using testing::Headers;
using testing::httpRequest;

constexpr int kSize = 96;
constexpr float kSpacingMm = 2.f;
// A steel blade 150 x 24 x 4 mm lying on the clothes.
const Vec3f kBladeLo{20.f, 60.f, 60.f};
const Vec3f kBladeHi{170.f, 84.f, 64.f};

// A suitcase in the packer's scale, marked as packed (so its materials are known): a plastic shell and a fabric
// floor, and the blade when asked.
std::string packedBagNrrd(bool blade) {
  Volume v(VoxelType::kUint16, {kSize, kSize, kSize}, Vec3f{kSpacingMm, kSpacingMm, kSpacingMm});
  BagWriter w(v);
  const float e = static_cast<float>(kSize) * kSpacingMm;
  paintShell(w, {2, 2, 2}, {e - 2, e - 2, e - 2}, 3.f, DemoMaterials::kPlastic);
  paintBox(w, {5, 5, 5}, {e - 5, e - 5, 0.25f * e}, DemoMaterials::kFabric);
  if (blade) paintBox(w, kBladeLo, kBladeHi, DemoMaterials::kMetal);
  std::string text = "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 96 96 96\nspacings: 2 2 2\n"
                     "encoding: raw\nendian: little\nunveil_pack_description:=a machine alarm bag\n\n";
  const auto bytes = v.bytes();
  text.append(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  return text;
}

class MachineAlarms : public ::testing::Test {
 protected:
  MachineAlarms() : dir_("machine-alarms") {}
  // A budget far above the search's time, however slow the machine: the claim's wait for candidates (twice the
  // budget) is not what the tests here are about.
  void start(double budgetMs = 30'000.0) {
    ServerConfig c = testing::screeningServerConfig(dir_.path() / "state");
    c.candidates.search.budgetMs = budgetMs;
    c.candidates.machineAlarms = true;
    // The flow, not the score, is under test: the hand-chosen weights make the lone blade an alarm (the built-in,
    // fitted ones score a lone flat steel strip below 0.5; tests/render/candidates_test.cpp).
    c.candidates.search.weights = CandidateWeights::handChosen();
    c.candidates.weightsSource = "hand-chosen";
    server_ = std::make_unique<Server>(std::move(c));
    server_->start();
  }
  session::ScreeningService& screening() { return *server_->screening(); }
  json call(const std::string& method, const std::string& target, const Headers& who, const std::string& body = {},
            unsigned expected = 200, const std::string& type = "application/json") {
    const auto result = httpRequest(server_->port(), method, target, body, type, who);
    EXPECT_EQ(result.status, expected) << method << " " << target << ": " << result.body;
    return result.body.empty() || result.body[0] != '{' ? json() : json::parse(result.body);
  }
  std::int64_t upload(bool blade) {
    return call("POST", "/api/v1/bags?format=nrrd", as("belt", "automation"), packedBagNrrd(blade), 201,
                "application/octet-stream")["id"];
  }
  void look(std::int64_t bag, const Headers& who) {
    const json body{{"volume", "bag-" + std::to_string(bag)},
                    {"width", 32},
                    {"height", 24},
                    {"camera", {{"eye", {96, -300, 96}}, {"center", {96, 96, 96}}}}};
    const auto shown = httpRequest(server_->port(), "POST", "/api/v1/render", body.dump(), "application/json", who);
    EXPECT_EQ(shown.status, 200u) << shown.body;
  }
  std::vector<screening::AuditRecord> records(std::int64_t bag, const std::string& action) {
    screening().flushAudit();
    screening::AuditFilter filter;
    filter.bagId = bag;
    filter.actionPrefix = action;
    filter.limit = screening::kMaxPageLimit;
    std::vector<screening::AuditRecord> out;
    for (auto& r : screening().store().listAudit(filter)) {
      if (r.action == action) out.push_back(std::move(r));
    }
    return out;
  }
  // The bag's machine report, exported and read back against its grid.
  ThreatDetectionReport machineReport(std::int64_t bag) {
    const auto tdr = httpRequest(server_->port(), "GET", "/api/v1/bags/" + std::to_string(bag) + "/tdr?type=machine", "",
                                 "application/json", as("sue", "supervisor"));
    EXPECT_EQ(tdr.status, 200u) << tdr.body;
    const fs::path file = dir_.path() / ("machine-" + std::to_string(bag) + ".dcs");
    testing::writeFile(file, tdr.body);
    DicosScanGeometry grid;
    grid.dims = {kSize, kSize, kSize};
    grid.spacingMm = {kSpacingMm, kSpacingMm, kSpacingMm};
    return readThreatDetectionReport(file, grid);
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
};

TEST_F(MachineAlarms, ABladeIsAMachineAlarmAnsweredBeforeTheDecisionAndExportedAsAMachineReport) {
  start();
  const Headers sam = as("sam", "screener");
  const std::int64_t id = upload(true);
  const std::string path = "/api/v1/bags/" + std::to_string(id);

  // The alarm comes with the bag: the blade's box, its score, marked as the machine's.
  const json next = call("POST", "/api/v1/bags/next", sam);
  ASSERT_EQ(next["bag"]["id"], id);
  ASSERT_TRUE(next.contains("alarms")) << next.dump();
  const Vec3f bladeMm = (kBladeLo + kBladeHi) * 0.5f;
  json blade;
  for (const json& a : next["alarms"]) {
    EXPECT_EQ(a["source"], "machine");
    const bool holds = a["boxMinMm"][0] <= bladeMm.x && bladeMm.x <= a["boxMaxMm"][0] && a["boxMinMm"][1] <= bladeMm.y &&
                       bladeMm.y <= a["boxMaxMm"][1] && a["boxMinMm"][2] <= bladeMm.z && bladeMm.z <= a["boxMaxMm"][2];
    if (holds) blade = a;
  }
  ASSERT_TRUE(blade.is_object()) << "no machine alarm holds the blade: " << next.dump();
  EXPECT_GE(blade["probability"].get<double>(), 0.5);
  EXPECT_LE(blade["probability"].get<double>(), 1.0);
  EXPECT_NEAR(blade["boxMaxMm"][0].get<double>() - blade["boxMinMm"][0].get<double>(), 150.0, 6.0);
  EXPECT_NE(blade["description"].get<std::string>().find("metal"), std::string::npos) << blade.dump();
  const int alarmCount = static_cast<int>(next["alarms"].size());
  const std::string token = next["lease"]["token"];

  const json listed = call("GET", path + "/alarms", sam);
  EXPECT_EQ(listed["open"], alarmCount);
  ASSERT_EQ(listed["reports"].size(), 1u);
  EXPECT_EQ(listed["reports"][0]["source"], "machine");
  EXPECT_EQ(listed["reports"][0]["alarmDecision"], "ALARM");
  EXPECT_EQ(listed["reports"][0]["algorithm"], "unveil candidates hand-chosen");

  // Recorded once, as alarm.reported of source machine: asking again, or taking the bag again, adds nothing.
  EXPECT_EQ(call("POST", "/api/v1/bags/next", sam)["bag"]["id"], id);
  call("GET", path + "/alarms", sam);
  const auto reported = records(id, "alarm.reported");
  ASSERT_EQ(reported.size(), 1u);
  const json payload = json::parse(reported[0].payload);
  EXPECT_EQ(payload["report"]["source"], "machine");
  EXPECT_EQ(payload["report"]["tdrType"], "MACHINE");
  EXPECT_EQ(payload["alarms"].size(), static_cast<std::size_t>(alarmCount));
  EXPECT_EQ(reported[0].user, "unveil");

  // The decision waits for every answer; a confirmed machine alarm makes the bag suspect.
  look(id, sam);
  const json clear{{"leaseToken", token}, {"verdict", "clear"}};
  const json open = call("POST", path + "/decision", sam, clear.dump(), 409);
  EXPECT_EQ(open["error"]["code"], "alarms_open");
  EXPECT_NE(open["error"]["message"].get<std::string>().find("(machine, ANOMALY)"), std::string::npos) << open.dump();
  for (const json& a : next["alarms"]) {
    const bool isBlade = a["id"] == blade["id"];
    const json answer{{"leaseToken", token}, {"alarm", a["id"]}, {"answer", isBlade ? "confirmed" : "rejected"}};
    const json answered = call("POST", path + "/alarms", sam, answer.dump());
    EXPECT_EQ(answered["alarm"]["source"], "machine");
  }
  EXPECT_EQ(call("POST", path + "/decision", sam, clear.dump(), 409)["error"]["code"], "alarm_confirmed");
  // The mark the browser puts at a confirmed alarm's centre.
  const json suspect{{"leaseToken", token},
                     {"verdict", "suspect"},
                     {"marks", {{{"pointMm", {bladeMm.x, bladeMm.y, bladeMm.z}}, {"label", "knife"}}}}};
  EXPECT_EQ(call("POST", path + "/decision", sam, suspect.dump())["bag"]["level"], 2);
  const auto confirms = records(id, "alarm.confirmed");
  ASSERT_EQ(confirms.size(), 1u);
  EXPECT_EQ(json::parse(confirms[0].payload)["alarm"], blade["id"]);

  // The machine report: TDR Type MACHINE, ALARM, each machine alarm a threat object with its box and score.
  call("GET", path + "/tdr?type=machine", sam, {}, 403);
  EXPECT_EQ(call("GET", path + "/tdr?type=robot", as("sue", "supervisor"), {}, 400)["error"]["field"], "type");
  const ThreatDetectionReport r = machineReport(id);
  EXPECT_EQ(r.tdrType, "MACHINE");
  EXPECT_EQ(r.alarmDecision, "ALARM");
  EXPECT_EQ(r.algorithm, "unveil candidates hand-chosen");
  ASSERT_EQ(r.threats.size(), static_cast<std::size_t>(alarmCount));
  const auto it = std::find_if(r.threats.begin(), r.threats.end(), [&](const ScannerThreat& t) { return t.id == blade["pto"]; });
  ASSERT_NE(it, r.threats.end());
  EXPECT_EQ(it->assessment, "THREAT");
  EXPECT_EQ(it->category, "ANOMALY");
  ASSERT_TRUE(it->probability.has_value());
  EXPECT_NEAR(*it->probability, blade["probability"].get<double>(), 1e-5);
  EXPECT_NEAR(it->boxMinMm.x, blade["boxMinMm"][0].get<double>(), 1e-3);
  EXPECT_NEAR(it->boxMaxMm.y, blade["boxMaxMm"][1].get<double>(), 1e-3);
  EXPECT_NEAR(it->boxMaxMm.z, blade["boxMaxMm"][2].get<double>(), 1e-3);
  EXPECT_TRUE(screening().store().verifyAudit().ok);
}

TEST_F(MachineAlarms, ACleanBagHasNoMachineAlarmAndAClearMachineReport) {
  start();
  const Headers sam = as("sam", "screener");
  const std::int64_t id = upload(false);
  const json next = call("POST", "/api/v1/bags/next", sam);
  ASSERT_EQ(next["bag"]["id"], id);
  EXPECT_FALSE(next.contains("alarms")) << next.dump();
  const json listed = call("GET", "/api/v1/bags/" + std::to_string(id) + "/alarms", sam);
  EXPECT_EQ(listed["open"], 0);
  ASSERT_EQ(listed["reports"].size(), 1u) << "the machine looked and found nothing: " << listed.dump();
  EXPECT_EQ(listed["reports"][0]["alarmDecision"], "CLEAR");
  look(id, sam);
  call("POST", "/api/v1/bags/" + std::to_string(id) + "/decision", sam,
       json{{"leaseToken", next["lease"]["token"]}, {"verdict", "clear"}}.dump());
  const ThreatDetectionReport r = machineReport(id);
  EXPECT_EQ(r.tdrType, "MACHINE");
  EXPECT_EQ(r.alarmDecision, "CLEAR");
  EXPECT_TRUE(r.threats.empty());
}

// A search that has not finished: the bag is handed out at the wait's bound, and its decision is refused saying the
// machine's alarms may still come (the search thread is stopped, so the blade's search never runs).
TEST_F(MachineAlarms, ADecisionWhileTheSearchRunsIsRefusedAsPending) {
  start(session::CandidateCacheSettings::kMinBudgetMs);
  server_->candidates().stop();
  const Headers sam = as("sam", "screener");
  const std::int64_t id = upload(true);
  const json next = call("POST", "/api/v1/bags/next", sam);
  ASSERT_EQ(next["bag"]["id"], id);
  EXPECT_FALSE(next.contains("alarms")) << next.dump();
  look(id, sam);
  const json refused = call("POST", "/api/v1/bags/" + std::to_string(id) + "/decision", sam,
                            json{{"leaseToken", next["lease"]["token"]}, {"verdict", "clear"}}.dump(), 409);
  EXPECT_EQ(refused["error"]["code"], "alarms_pending");
  EXPECT_TRUE(records(id, "alarm.reported").empty());
  EXPECT_EQ(call("GET", "/api/v1/bags/" + std::to_string(id) + "/tdr?type=machine", as("sue", "supervisor"), {}, 409)
                ["error"]["code"],
            "no_machine_report");
}

}  // namespace
}  // namespace unveil::server

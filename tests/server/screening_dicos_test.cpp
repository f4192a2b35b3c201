// DICOS end to end through a real server on loopback with a SQLite store: uploads of a multi-frame DICOS file, of
// single frames as a zip or multipart body (and hostile zips refused), scanners' Threat Detection Reports that come
// with the scan, before it or after it becoming the bag's alarms, answered by the holder and required by the
// decision, every answer in the audit trail, and the decision exported as an operator report. Files are written
// with GDCM (tests/io/dicos_test_util.h) and byte by byte as another library lays them out (tests/io/dicom_bytes.h).
#include <gtest/gtest.h>
#include <zlib.h>

#include "render/io/dicos.h"
#include "render/io/volume_loader.h"
#include "screening/audit_chain.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/screening_service.h"
#include "test_client.h"
#include "tests/io/dicom_bytes.h"
#include "tests/io/dicos_test_util.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::as;
using testing::Headers;
namespace fs = std::filesystem;

const Headers kScanner = as("scanner", "automation");
const Headers kSam = as("sam", "screener");
const Headers kSue = as("sue", "supervisor");

// Positions 2.5 mm apart, stored from the top down: the loader turns them around.
test::DicosCt ctOfFrames() {
  test::DicosCt ct;
  ct.positions = {{0, 0, 7.5}, {0, 0, 5.0}, {0, 0, 2.5}, {0, 0, 0.0}};
  return ct;
}

// A zip of stored entries (what a scanner's software or `zip -0` writes).
std::string storedZip(const std::vector<std::pair<std::string, std::string>>& files) {
  auto le16 = [](std::uint32_t v) { return std::string{static_cast<char>(v & 0xff), static_cast<char>((v >> 8) & 0xff)}; };
  auto le32 = [&](std::uint32_t v) { return le16(v & 0xffff) + le16(v >> 16); };
  std::string out, directory;
  for (const auto& [name, data] : files) {
    const auto crc = static_cast<std::uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
    const auto size = static_cast<std::uint32_t>(data.size());
    const auto offset = static_cast<std::uint32_t>(out.size());
    out += le32(0x04034b50) + le16(10) + le16(0) + le16(0) + le16(0) + le16(0) + le32(crc) + le32(size) + le32(size) +
           le16(static_cast<std::uint32_t>(name.size())) + le16(0) + name + data;
    directory += le32(0x02014b50) + le16(0x031e) + le16(10) + le16(0) + le16(0) + le16(0) + le16(0) + le32(crc) +
                 le32(size) + le32(size) + le16(static_cast<std::uint32_t>(name.size())) + le16(0) + le16(0) + le16(0) +
                 le16(0) + le32(0100644u << 16) + le32(offset) + name;
  }
  const auto count = static_cast<std::uint32_t>(files.size());
  return out + directory + le32(0x06054b50) + le16(0) + le16(0) + le16(count) + le16(count) +
         le32(static_cast<std::uint32_t>(directory.size())) + le32(static_cast<std::uint32_t>(out.size())) + le16(0);
}

std::string multipart(const std::vector<std::pair<std::string, std::string>>& files, const std::string& boundary) {
  std::string body;
  for (const auto& [name, data] : files) {
    body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"files\"; filename=\"" + name +
            "\"\r\nContent-Type: application/dicom\r\n\r\n" + data + "\r\n";
  }
  return body + "--" + boundary + "--\r\n";
}

class ScreeningDicosTest : public ::testing::Test {
 protected:
  ScreeningDicosTest() : dir_("screening-dicos") { fs::create_directories(scratch()); }

  ServerConfig config() {
    return testing::screeningServerConfig(dir_.path() / "state");
  }
  void start(ServerConfig c) {
    server_ = std::make_unique<Server>(std::move(c));
    server_->start();
  }
  session::ScreeningService& screening() { return *server_->screening(); }
  fs::path scratch() const { return dir_.path() / "files"; }

  json call(const std::string& method, const std::string& target, const Headers& who, const std::string& body = {},
            unsigned expected = 200, const std::string& type = "application/json") {
    const auto result = httpRequest(port(), method, target, body, type, who);
    EXPECT_EQ(result.status, expected) << method << " " << target << ": " << result.body;
    const json parsed = json::parse(result.body, nullptr, false);
    return parsed.is_discarded() ? json(result.body) : parsed;
  }
  std::uint16_t port() const { return server_->port(); }
  void look(std::int64_t bagId, const Headers& who) {
    const json body{{"volume", "bag-" + std::to_string(bagId)},
                    {"width", 32},
                    {"height", 24},
                    {"camera", {{"eye", {2, -40, 5}}, {"center", {2, 1.5, 5}}}}};
    const auto shown = httpRequest(port(), "POST", "/api/v1/render", body.dump(), "application/json", who);
    EXPECT_EQ(shown.status, 200u) << shown.body;
  }
  // A GDCM-written file's bytes.
  std::string ctBytes(const test::DicosCt& ct) {
    const fs::path p = scratch() / ("ct-" + std::to_string(files_++) + ".dcs");
    test::writeDicosCt(p, ct);
    return testing::readFile(p);
  }
  std::string reportBytes(const std::string& scanInstance, const std::vector<test::MachineThreat>& threats,
                          const std::string& instance = "1.2.826.0.1.3680043.10.1001.9") {
    const fs::path p = scratch() / ("tdr-" + std::to_string(files_++) + ".dcs");
    test::writeDataSet(p, test::machineReport(scanInstance, threats, instance));
    return testing::readFile(p);
  }
  std::size_t uploadEntries() const {
    std::error_code error;
    return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir_.path() / "state" / "bags", error),
                                                  fs::directory_iterator()));
  }
  std::vector<screening::AuditRecord> records(const std::string& action) {
    screening::AuditFilter filter;
    filter.limit = screening::kMaxPageLimit;
    std::vector<screening::AuditRecord> out;
    for (const auto& r : screening().store().listAudit(filter)) {
      if (r.action == action) out.push_back(r);
    }
    return out;
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
  int files_ = 0;
};

TEST_F(ScreeningDicosTest, UploadsTakeADicosFileOrItsFramesAsAZipOrMultipartAndRefusalsListTheFormats) {
  start(config());
  const test::DicosCt ct = ctOfFrames();
  // A multi-frame DICOS file.
  const json one = call("POST", "/api/v1/bags?format=dicos&scanner=CT-9", kScanner, ctBytes(ct), 201, "application/octet-stream");
  EXPECT_EQ(one["format"], "dicos");
  EXPECT_EQ(one["metadata"]["scanner"], "CT-9");
  EXPECT_EQ(one["metadata"]["extra"]["dicos"]["studyInstanceUid"], "1.2.826.0.1.3680043.10.1001.2");
  EXPECT_EQ(one["metadata"]["extra"]["dicos"]["dims"], json({6, 5, 4}));
  EXPECT_EQ(one["metadata"]["extra"]["dicos"]["frameOrder"], "reversed");
  // The same frames as single-frame files, in a zip (inside a folder, in reverse order, with a macOS fork).
  std::vector<std::pair<std::string, std::string>> frames;
  for (int f = 3; f >= 0; --f) {
    test::DicosCt single;
    single.functionalGroups = false;
    single.frames = 1;
    single.sopInstance = "1.2.826.0.1.3680043.10.1001.1" + std::to_string(f);
    single.positions = {{0, 0, 2.5 * f}};
    single.value = [f](int x, int y, int) { return 1000 + x + 10 * y + 100 * f; };
    frames.emplace_back("scan/frame" + std::to_string(f) + ".dcs", ctBytes(single));
  }
  std::vector<std::pair<std::string, std::string>> zipped = frames;
  zipped.emplace_back("__MACOSX/scan/._frame0.dcs", "fork");
  const json series = call("POST", "/api/v1/bags", kScanner, storedZip(zipped), 201, "application/zip");
  EXPECT_EQ(series["format"], "dicos");
  EXPECT_EQ(series["metadata"]["extra"]["dicos"]["dims"], json({6, 5, 4}));
  // And as multipart/form-data (another scan: a byte-identical one would be refused as a copy).
  for (auto& frame : frames) frame.second[frame.second.size() - 1] ^= 1;
  const json parts = call("POST", "/api/v1/bags", kScanner, multipart(frames, "b0undary"), 201,
                          "multipart/form-data; boundary=b0undary");
  EXPECT_EQ(parts["format"], "dicos");
  // A DICOM multi-frame CT (Enhanced CT Image Storage), as one file.
  test::OtherLibraryCt enhanced;
  enhanced.sopClass = std::string(kEnhancedCtImageStorage);
  const json dicom = call("POST", "/api/v1/bags?format=dicom", kScanner, test::otherLibraryCt(enhanced).part10(), 201,
                          "application/dicom");
  EXPECT_EQ(dicom["metadata"]["extra"]["dicos"]["dims"], json({8, 6, 5}));
  const json next = call("POST", "/api/v1/bags/next", kSam);
  ASSERT_EQ(next["bag"]["id"], one["id"]);

  // Refused: what is taken is listed.
  const json unknown = call("POST", "/api/v1/bags?format=exe", kScanner, "MZ", 415, "application/octet-stream");
  const std::string listed = unknown["error"]["message"];
  for (const char* name : {"nrrd", "nii.gz", "dicos", "dicom", "zip", "multipart/form-data"}) {
    EXPECT_NE(listed.find(name), std::string::npos) << listed;
  }
  const json wrongType = call("POST", "/api/v1/bags", kScanner, "x", 415, "text/plain");
  EXPECT_NE(std::string(wrongType["error"]["message"]).find("application/zip"), std::string::npos);
  call("POST", "/api/v1/bags", kScanner, "x", 415, "multipart/form-data");  // no boundary

  // Hostile archives: refused with the reason, nothing kept.
  const std::size_t before = uploadEntries();
  const json climbing = call("POST", "/api/v1/bags", kScanner, storedZip({{"../../evil.dcs", frames[0].second}}), 400,
                             "application/zip");
  EXPECT_EQ(climbing["error"]["code"], "invalid_upload");
  EXPECT_NE(std::string(climbing["error"]["message"]).find("climbs out"), std::string::npos);
  const json twice = call("POST", "/api/v1/bags", kScanner,
                          storedZip({{"a/frame.dcs", frames[0].second}, {"b/frame.dcs", frames[1].second}}), 400,
                          "application/zip");
  EXPECT_NE(std::string(twice["error"]["message"]).find("both be written as 'frame.dcs'"), std::string::npos);
  const json notZip = call("POST", "/api/v1/bags?format=zip", kScanner, "not a zip", 400, "application/octet-stream");
  EXPECT_EQ(notZip["error"]["code"], "invalid_upload");
  const json badParts = call("POST", "/api/v1/bags", kScanner, "--b\r\nContent-Type: x\r\n\r\ny\r\n--b--", 400,
                             "multipart/form-data; boundary=b");
  EXPECT_NE(std::string(badParts["error"]["message"]).find("no Content-Disposition"), std::string::npos);
  const json noDicom = call("POST", "/api/v1/bags", kScanner, storedZip({{"notes.txt", "hello"}}), 415, "application/zip");
  EXPECT_NE(std::string(noDicom["error"]["message"]).find("DICOM or DICOS"), std::string::npos);
  EXPECT_EQ(uploadEntries(), before);
  EXPECT_TRUE(screening().store().verifyAudit().ok);
}

TEST_F(ScreeningDicosTest, TooManyFilesAndTooManyBytesAreRefusedAsTheSettingsSay) {
  ServerConfig c = config();
  c.screening.uploadArchive.maxFiles = 3;
  c.screening.uploadArchive.maxExpandedBytes = 1000;
  start(c);
  const json many = call("POST", "/api/v1/bags", kScanner, storedZip({{"1", "a"}, {"2", "b"}, {"3", "c"}, {"4", "d"}}), 400,
                         "application/zip");
  EXPECT_NE(std::string(many["error"]["message"]).find("holds 4 entries, more than the 3"), std::string::npos);
  const json big = call("POST", "/api/v1/bags", kScanner, storedZip({{"1.dcs", std::string(1200, 'x')}}), 400,
                        "application/zip");
  EXPECT_NE(std::string(big["error"]["message"]).find("more than the 1000 bytes"), std::string::npos);
  const json parts = call("POST", "/api/v1/bags", kScanner, multipart({{"1", "a"}, {"2", "b"}, {"3", "c"}, {"4", "d"}}, "zz"),
                          400, "multipart/form-data; boundary=zz");
  EXPECT_NE(std::string(parts["error"]["message"]).find("more than 3 parts"), std::string::npos);
}

TEST_F(ScreeningDicosTest, AReportWithItsScanBecomesAlarmsTheHolderAnswersBeforeDecidingAndTheDecisionIsExported) {
  start(config());
  const test::DicosCt ct = ctOfFrames();
  test::MachineThreat sheet;  // voxels x 1-3, y 1-3, stored frames 0-2: the top slices once turned around
  test::MachineThreat cleared;
  cleared.id = 7;
  cleared.flag = "NO_THREAT";  // the scanner cleared it itself: no alarm
  test::MachineThreat low;
  low.id = 2;
  low.base = {3, 2, 2};
  low.extents = {2, 2, 1};
  low.category = "ANOMALY";
  low.probability = 0.3f;
  const json bag = call("POST", "/api/v1/bags", kScanner,
                        storedZip({{"scan.dcs", ctBytes(ct)}, {"scan-tdr.dcs", reportBytes(ct.sopInstance, {low, cleared, sheet})}}),
                        201, "application/zip");
  const std::int64_t id = bag["id"];
  const std::string path = "/api/v1/bags/" + std::to_string(id);

  // The holder sees the alarms with the bag: the most probable first, boxes in the bag volume's millimetres.
  const json next = call("POST", "/api/v1/bags/next", kSam);
  ASSERT_EQ(next["bag"]["id"], id);
  ASSERT_EQ(next["alarms"].size(), 2u) << next.dump();
  const json first = next["alarms"][0];
  EXPECT_EQ(first["id"], 1);
  EXPECT_EQ(first["pto"], 1);
  EXPECT_EQ(first["category"], "EXPLOSIVE");
  EXPECT_NEAR(first["probability"].get<double>(), 0.8, 1e-6);
  EXPECT_NEAR(first["boxMinMm"][0].get<double>(), 0.8, 1e-4);
  EXPECT_NEAR(first["boxMaxMm"][1].get<double>(), 1.8, 1e-4);
  EXPECT_NEAR(first["boxMinMm"][2].get<double>(), 5.0, 1e-4);
  EXPECT_NEAR(first["boxMaxMm"][2].get<double>(), 10.0, 1e-4);
  EXPECT_TRUE(first["answer"].is_null());
  EXPECT_EQ(next["alarms"][1]["pto"], 2);
  const std::string token = next["lease"]["token"];
  const json alarms = call("GET", path + "/alarms", kSam);
  EXPECT_EQ(alarms["open"], 2);
  ASSERT_EQ(alarms["reports"].size(), 1u);
  EXPECT_EQ(alarms["reports"][0]["source"], "scanner");
  EXPECT_EQ(alarms["reports"][0]["threats"], 3);
  EXPECT_EQ(alarms["reports"][0]["alarms"], 2);
  EXPECT_EQ(alarms["reports"][0]["algorithm"], "test-atr 1.0");
  // Nobody else sees them; a supervisor does.
  call("GET", path + "/alarms", as("tom", "screener"), {}, 403);
  EXPECT_EQ(call("GET", path + "/alarms", kSue)["open"], 2);

  // Answers and decisions need the bag seen; a decision needs every alarm answered.
  const json answer1{{"leaseToken", token}, {"alarm", 1}, {"answer", "confirmed"}};
  EXPECT_EQ(call("POST", path + "/alarms", kSam, answer1.dump(), 409)["error"]["code"], "not_seen");
  look(id, kSam);
  const json clear{{"leaseToken", token}, {"verdict", "clear"}};
  const json open = call("POST", path + "/decision", kSam, clear.dump(), 409);
  EXPECT_EQ(open["error"]["code"], "alarms_open");
  EXPECT_NE(std::string(open["error"]["message"]).find("alarm 1 (EXPLOSIVE), alarm 2 (ANOMALY)"), std::string::npos);
  const json confirmed = call("POST", path + "/alarms", kSam, answer1.dump());
  EXPECT_EQ(confirmed["alarm"]["answer"]["answer"], "confirmed");
  EXPECT_EQ(confirmed["alarm"]["answer"]["user"], "sam");
  EXPECT_EQ(confirmed["open"], 1);
  call("POST", path + "/alarms", kSam, json{{"leaseToken", token}, {"alarm", 9}, {"answer", "rejected"}}.dump(), 404);
  call("POST", path + "/alarms", kSam, json{{"leaseToken", "wrong"}, {"alarm", 2}, {"answer", "rejected"}}.dump(), 409);
  call("POST", path + "/alarms", kSam, json{{"leaseToken", token}, {"alarm", 2}, {"answer", "maybe"}}.dump(), 400);
  EXPECT_EQ(call("POST", path + "/alarms", kSam, json{{"leaseToken", token}, {"alarm", 2}, {"answer", "rejected"}}.dump())["open"], 0);
  // A confirmed alarm makes the bag suspect.
  EXPECT_EQ(call("POST", path + "/decision", kSam, clear.dump(), 409)["error"]["code"], "alarm_confirmed");
  const json suspect{{"leaseToken", token}, {"verdict", "suspect"}, {"marks", {{{"pointMm", {1.6, 1.2, 7.5}}, {"label", "ied"}}}}};
  const json decided = call("POST", path + "/decision", kSam, suspect.dump());
  EXPECT_EQ(decided["bag"]["level"], 2);

  // Every answer is in the trail, with its user, level and what was seen; the trail verifies.
  const auto confirms = records("alarm.confirmed");
  ASSERT_EQ(confirms.size(), 1u);
  EXPECT_EQ(confirms[0].user, "sam");
  EXPECT_EQ(confirms[0].bagId, id);
  const json payload = json::parse(confirms[0].payload);
  EXPECT_EQ(payload["alarm"], 1);
  EXPECT_EQ(payload["pto"], 1);
  EXPECT_EQ(payload["level"], 1);
  EXPECT_GT(payload["viewing"]["frames"].get<int>(), 0);
  EXPECT_EQ(records("alarm.rejected").size(), 1u);
  ASSERT_EQ(records("alarm.reported").size(), 1u);
  EXPECT_TRUE(screening().store().verifyAudit().ok);

  // Level 2: the answers stand, the supervisor decides; then the decision is exported as an operator report.
  call("GET", path + "/tdr", kSue, {}, 409);  // not decided yet
  const json level2 = call("POST", "/api/v1/bags/next", kSue, json{{"level", 2}}.dump());
  ASSERT_EQ(level2["bag"]["id"], id);
  EXPECT_EQ(level2["alarms"][0]["answer"]["answer"], "confirmed");
  look(id, kSue);
  const json final{{"leaseToken", level2["lease"]["token"]}, {"verdict", "suspect"},
                   {"marks", {{{"pointMm", {1.6, 1.2, 7.5}}, {"label", "ied"}}}}};
  call("POST", path + "/decision", kSue, final.dump());
  call("GET", path + "/tdr", kSam, {}, 403);
  const auto tdr = httpRequest(port(), "GET", path + "/tdr", "", "application/json", kSue);
  ASSERT_EQ(tdr.status, 200u) << tdr.body;
  const fs::path exported = scratch() / "exported.dcs";
  testing::writeFile(exported, tdr.body);
  const DicosScanGeometry scan = dicosScanGeometry(loadVolume([&] {
    const fs::path p = scratch() / "scan-again.dcs";
    test::writeDicosCt(p, ct);
    return p;
  }()));
  const ThreatDetectionReport r = readThreatDetectionReport(exported, scan);
  EXPECT_EQ(r.tdrType, "OPERATOR");
  EXPECT_EQ(r.alarmDecision, "ALARM");
  EXPECT_EQ(r.algorithm, "screener:sue");
  EXPECT_EQ(r.studyInstanceUid, "1.2.826.0.1.3680043.10.1001.2");
  ASSERT_EQ(r.threats.size(), 3u);  // the two answered alarms and the supervisor's mark
  EXPECT_EQ(r.threats[0].id, 1);
  EXPECT_EQ(r.threats[0].assessment, "THREAT");
  EXPECT_NEAR(r.threats[0].boxMinMm.z, 5.0f, 1e-3f);  // the machine's own box, back in the scan's voxels and out again
  EXPECT_NEAR(r.threats[0].boxMaxMm.x, 2.4f, 1e-3f);
  EXPECT_EQ(r.threats[1].id, 2);
  EXPECT_EQ(r.threats[1].assessment, "NO_THREAT");
  EXPECT_EQ(r.threats[2].category, "EXPLOSIVE");
  EXPECT_EQ(r.threats[2].description, "improvised explosive device");
  // The mark's cube as far as it lies in the scan (this one is 10 mm deep): it holds the marked point.
  EXPECT_LE(r.threats[2].boxMinMm.z, 7.5f);
  EXPECT_GE(r.threats[2].boxMaxMm.z, 7.5f);
  EXPECT_LE(r.threats[2].boxMinMm.x, 1.6f);
  EXPECT_GE(r.threats[2].boxMaxMm.x, 1.6f);
  // A bag that is not DICOS has no such report.
  const json nrrd = call("POST", "/api/v1/bags?format=nrrd", kScanner, testing::makeNrrdBytes(8), 201, "application/octet-stream");
  EXPECT_EQ(call("GET", "/api/v1/bags/" + std::to_string(nrrd["id"].get<int>()) + "/tdr", kSue, {}, 409)["error"]["code"],
            "not_decided");
}

TEST_F(ScreeningDicosTest, AReportAloneWaitsForItsScanOrAttachesToIt) {
  ServerConfig c = config();
  // Long enough that a slow machine's scan upload still comes within it; the giving up is the next test's.
  c.screening.reportWaitMs = 60000;
  c.screening.sweepInterval = 50ms;
  start(c);
  // Another library's layout: a report that comes before its scan waits (202), then attaches when the scan comes.
  const test::OtherLibraryCt other;
  test::OtherLibraryThreat knife;
  knife.category = "WEAPON";
  knife.description = "knife";
  const json waiting = call("POST", "/api/v1/bags?format=dicos", kScanner, test::otherLibraryReport(other, {knife}).part10(), 202,
                            "application/octet-stream");
  ASSERT_EQ(waiting["reports"].size(), 1u);
  EXPECT_EQ(waiting["reports"][0]["status"], "waiting");
  EXPECT_EQ(waiting["reports"][0]["studyInstanceUid"], other.study);
  // The scan, as multipart.
  const json bag = call("POST", "/api/v1/bags", kScanner, multipart({{"ct.dcm", test::otherLibraryCt(other).part10()}}, "q"),
                        201, "multipart/form-data; boundary=q");
  const std::int64_t id = bag["id"];
  const json alarms = call("GET", "/api/v1/bags/" + std::to_string(id) + "/alarms", kSue);
  ASSERT_EQ(alarms["alarms"].size(), 1u) << alarms.dump();
  EXPECT_EQ(alarms["alarms"][0]["category"], "WEAPON");
  // base (1, 1, 1) extents (3, 2, 2) in stored frames of 5, turned around: z from 5 - 3 = 2 to 4 slices of 1.5 mm.
  EXPECT_NEAR(alarms["alarms"][0]["boxMinMm"][0].get<double>(), 0.7, 1e-4);
  EXPECT_NEAR(alarms["alarms"][0]["boxMinMm"][2].get<double>(), 3.0, 1e-4);
  EXPECT_NEAR(alarms["alarms"][0]["boxMaxMm"][2].get<double>(), 6.0, 1e-4);
  // A second report for a scan already queued attaches at once; the same report again is not attached twice.
  test::OtherLibraryThreat second;
  second.id = 4;
  const std::string secondReport = test::otherLibraryReport(other, {second}, "1.2.826.0.1.3680043.10.1001.80").part10();
  const json attached = call("POST", "/api/v1/bags?format=dicos", kScanner, secondReport, 202, "application/octet-stream");
  EXPECT_EQ(attached["reports"][0]["status"], "attached");
  EXPECT_EQ(attached["reports"][0]["bag"], id);
  call("POST", "/api/v1/bags?format=dicos", kScanner, secondReport, 202, "application/octet-stream");
  const json both = call("GET", "/api/v1/bags/" + std::to_string(id) + "/alarms", kSue);
  EXPECT_EQ(both["alarms"].size(), 2u);
  EXPECT_EQ(both["alarms"][1]["id"], 2);
  EXPECT_EQ(both["reports"].size(), 2u);
  EXPECT_TRUE(records("report.unmatched").empty());
  EXPECT_TRUE(screening().store().verifyAudit().ok);
}

TEST_F(ScreeningDicosTest, AReportWhoseScanNeverComesIsGivenUpInTimeAndADamagedOneIsARejectedScan) {
  ServerConfig c = config();
  c.screening.reportWaitMs = 300;
  c.screening.sweepInterval = 50ms;
  start(c);
  test::OtherLibraryThreat knife;
  knife.category = "WEAPON";
  // A report whose scan never comes is not a bag: it is given up after --report-wait-s, recorded.
  test::OtherLibraryCt stranger;
  stranger.study = "1.2.826.0.1.3680043.10.1001.99";
  stranger.sopInstance = "1.2.826.0.1.3680043.10.1001.98";
  call("POST", "/api/v1/bags?format=dicos", kScanner,
       test::otherLibraryReport(stranger, {knife}, "1.2.826.0.1.3680043.10.1001.97").part10(), 202, "application/octet-stream");
  ASSERT_TRUE(testing::waitUntil([&] { return !records("report.unmatched").empty(); }, 10s));
  const json given = json::parse(records("report.unmatched")[0].payload);
  EXPECT_EQ(given["studyInstanceUid"], stranger.study);
  EXPECT_NE(given["reason"].get<std::string>().find("--report-wait-s"), std::string::npos);
  EXPECT_EQ(call("GET", "/api/v1/bags", kSue)["queues"]["rejected"], 0);
  // A damaged file tells nothing of being a report: it is a scan that does not load, kept as rejected.
  const std::string report = test::otherLibraryReport(stranger, {knife}, "1.2.826.0.1.3680043.10.1001.80").part10();
  const json broken = call("POST", "/api/v1/bags?format=dicos", kScanner, report.substr(0, report.size() - 7),
                           400, "application/octet-stream");
  EXPECT_EQ(broken["error"]["code"], "invalid_volume");
  EXPECT_TRUE(screening().store().verifyAudit().ok);
}

TEST_F(ScreeningDicosTest, TheInboxTakesAReportAloneAsNoBagAndASeriesFolderWithItsReport) {
  const fs::path inbox = dir_.path() / "inbox";
  fs::create_directories(inbox);
  ServerConfig c = config();
  c.screening.inboxDir = inbox;
  start(c);
  const test::DicosCt ct = ctOfFrames();
  // A folder with the scan and its report; a report alone whose scan comes in a later listing.
  fs::create_directories(inbox / "bag-17");
  testing::writeFile(inbox / "bag-17" / "scan.dcs", ctBytes(ct));
  testing::writeFile(inbox / "bag-17" / "tdr.dcs", reportBytes(ct.sopInstance, {test::MachineThreat{}}));
  test::DicosCt later = ctOfFrames();
  later.sopInstance = "1.2.826.0.1.3680043.10.1001.55";
  testing::writeFile(inbox / "bag-18-tdr.dcs", reportBytes(later.sopInstance, {test::MachineThreat{}}, "1.2.826.0.1.3680043.10.1001.56"));
  for (int i = 0; i < 3; ++i) screening().scanInbox();
  json summary;
  ASSERT_TRUE(testing::waitUntil([&] {
    summary = call("GET", "/api/v1/bags", kSue);
    return summary["queues"]["level1"]["queued"] == 1;
  }, 10s)) << summary.dump();
  EXPECT_EQ(summary["queues"]["rejected"], 0) << "a report alone is no rejected bag";
  const std::int64_t folderBag = summary["bags"][0]["id"];
  EXPECT_EQ(call("GET", "/api/v1/bags/" + std::to_string(folderBag) + "/alarms", kSue)["alarms"].size(), 1u);
  testing::writeFile(inbox / "bag-18.dcs", ctBytes(later));
  for (int i = 0; i < 3; ++i) screening().scanInbox();
  ASSERT_TRUE(testing::waitUntil([&] { return call("GET", "/api/v1/bags", kSue)["queues"]["level1"]["queued"] == 2; }, 10s));
  const json bags = call("GET", "/api/v1/bags?status=queued", kSue);
  const std::int64_t laterBag = bags["bags"][1]["id"];
  EXPECT_EQ(bags["bags"][1]["fileName"], "bag-18.dcs");
  const json alarms = call("GET", "/api/v1/bags/" + std::to_string(laterBag) + "/alarms", kSue);
  ASSERT_EQ(alarms["alarms"].size(), 1u) << alarms.dump();
  EXPECT_EQ(alarms["reports"][0]["fileName"], "bag-18-tdr.dcs");
}

}  // namespace
}  // namespace unveil::server

// Scanners' reports: the index of DICOS scans by their UIDs, the reports waiting for theirs, the alarm records a
// report becomes, the answers, and the operator report written from a decided bag.
#include "session/scanner_reports.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>
#include <set>
#include <tuple>

#include <spdlog/spdlog.h>

#include "protocol/errors.h"
#include "protocol/session_messages.h"
#include "protocol/text_escape.h"
#include "render/io/volume_loader.h"
#include "session/api_services.h"
#include "session/screening_terms.h"

namespace unveil::session {

namespace fs = std::filesystem;
using nlohmann::json;
using screening::BagId;
using screening::TimeMs;

namespace {

constexpr std::string_view kActionReported = "alarm.reported";
constexpr std::string_view kActionConfirmed = "alarm.confirmed";
constexpr std::string_view kActionRejected = "alarm.rejected";
constexpr std::string_view kAlarmPrefix = "alarm.";
constexpr std::string_view kActionUnmatched = "report.unmatched";
// Texts of a report kept in its records: escaped (they are a hostile file's bytes) and cut to this many bytes.
constexpr std::size_t kMaxCategoryBytes = 32;
constexpr std::size_t kMaxDescriptionBytes = 100;
constexpr std::size_t kMaxAlgorithmBytes = 128;
constexpr std::size_t kMaxReasonBytes = 400;
// A decision's own marks are written as cubes of this half size (a mark is a point).
constexpr float kMarkHalfSizeMm = 10.f;
constexpr std::string_view kSourceScanner = "scanner";
constexpr std::string_view kSourceMachine = "machine";
// A machine alarm is the same as an earlier one when its class and box agree to this step (a search of the same
// scan finds the same boxes; a neighbour of a projected threat may move by a voxel's rounding).
constexpr float kMachineKeyStepMm = 0.5f;
// Threat Detection Algorithm and Version is a DICOM LO: 64 characters.
constexpr std::size_t kMaxDicomLoBytes = 64;

// A DICOM UID: digits and dots, at most 64 characters; anything else is no UID and is not kept.
std::string uidOrEmpty(const std::string& text) {
  if (text.empty() || text.size() > 64) return {};
  for (const char c : text) {
    if (!(c == '.' || (c >= '0' && c <= '9'))) return {};
  }
  return text;
}

std::string cut(std::string text, std::size_t bytes) {
  text = protocol::escapeBytes(text);
  if (text.size() <= bytes) return text;
  std::size_t at = bytes;
  while (at > 0 && (static_cast<unsigned char>(text[at]) & 0xC0) == 0x80) --at;
  text.resize(at);
  return text;
}

json vec(Vec3f v) { return json::array({v.x, v.y, v.z}); }

std::optional<std::array<double, 3>> readVec(const json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_array() || it->size() != 3) return std::nullopt;
  std::array<double, 3> out{};
  for (std::size_t i = 0; i < 3; ++i) {
    if (!(*it)[i].is_number()) return std::nullopt;
    out[i] = (*it)[i].get<double>();
  }
  return out;
}

std::string textOf(const json& j, const char* key) {
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

std::int64_t intOf(const json& j, const char* key, std::int64_t fallback = 0) {
  const auto it = j.find(key);
  return it != j.end() && it->is_number_integer() ? it->get<std::int64_t>() : fallback;
}

ReportIdentity cleaned(ReportIdentity id) {
  id.sopInstanceUid = uidOrEmpty(id.sopInstanceUid);
  id.studyInstanceUid = uidOrEmpty(id.studyInstanceUid);
  std::vector<std::string> refs;
  for (const std::string& uid : id.referencedScanUids) {
    if (const std::string u = uidOrEmpty(uid); !u.empty()) refs.push_back(u);
  }
  id.referencedScanUids = std::move(refs);
  id.tdrType = cut(id.tdrType, kMaxCategoryBytes);
  id.algorithm = cut(id.algorithm, kMaxAlgorithmBytes);
  return id;
}

bool isAbout(const ReportIdentity& report, const DicosScanGeometry& scan) {
  const auto& refs = report.referencedScanUids;
  if (!scan.sopInstanceUid.empty() && std::find(refs.begin(), refs.end(), scan.sopInstanceUid) != refs.end()) return true;
  return !report.studyInstanceUid.empty() && report.studyInstanceUid == scan.studyInstanceUid;
}

// DICOM DT (YYYYMMDDHHMMSS) of a UTC time.
std::string dicomDateTime(TimeMs ms) {
  const std::time_t seconds = static_cast<std::time_t>(ms / 1000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y%m%d%H%M%S", &utc);
  return text;
}

// A mark's label as a DICOS threat category and description.
std::pair<std::string, std::string> categoryOf(const screening::Mark& mark) {
  if (!mark.label) return {"ANOMALY", "marked by the screener"};
  switch (*mark.label) {
    case screening::MarkLabel::kKnife: return {"WEAPON", "knife"};
    case screening::MarkLabel::kGun: return {"WEAPON", "gun"};
    case screening::MarkLabel::kIed: return {"EXPLOSIVE", "improvised explosive device"};
    case screening::MarkLabel::kLiquid: return {"ANOMALY", "liquid"};
    case screening::MarkLabel::kOther: break;
  }
  return {"ANOMALY", "other"};
}

std::string seconds(std::int64_t ms) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", static_cast<double>(ms) / 1000.0);
  return text;
}

// A machine alarm's identity: its class and its box, rounded.
std::string machineKey(CandidateClass materialClass, Vec3f lo, Vec3f hi) {
  std::string key = candidateClassName(materialClass);
  for (const float v : {lo.x, lo.y, lo.z, hi.x, hi.y, hi.z}) {
    key += ':' + std::to_string(static_cast<long long>(std::lround(std::isfinite(v) ? v / kMachineKeyStepMm : 0.f)));
  }
  return key;
}

bool meetsSphere(Vec3f lo, Vec3f hi, Vec3f center, float radiusMm) {
  const Vec3f nearest = minVec(maxVec(center, lo), hi);
  return length(nearest - center) <= radiusMm;
}

// The TDR's bytes, written through a file of the temporary folder (GDCM writes files).
std::string reportBytes(BagId bag, const ScreenerDecision& decision, const DicosScanGeometry& scan) {
  static std::atomic<unsigned> counter{0};
  const fs::path file = fs::temp_directory_path() /
                        ("unveil-tdr-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + "-" +
                         std::to_string(bag) + ".dcs");
  try {
    writeThreatDetectionReport(file, decision, scan);
  } catch (const VolumeError& e) {
    std::error_code error;
    fs::remove(file, error);
    throw ApiError(500, protocol::error_code::kInternal,
                   "cannot write the " + std::string(decision.tdrType == "MACHINE" ? "machine" : "operator") +
                       " report: " + e.what());
  }
  std::ifstream in(file, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  std::error_code error;
  fs::remove(file, error);
  return bytes.str();
}

json viewingJson(const std::optional<screening::Viewing>& viewing) {
  if (!viewing) return nullptr;
  return json{{"frames", viewing->frames}, {"lensFrames", viewing->lensFrames}, {"viewedMs", viewing->viewedMs}};
}

}  // namespace

json dicosScanJson(const DicosScanGeometry& g) {
  json out{{"dims", json::array({g.dims.x, g.dims.y, g.dims.z})},
           {"spacingMm", vec(g.spacingMm)},
           {"frameOrder", g.framesPermuted ? "sorted" : g.framesReversed ? "reversed" : "stored"}};
  for (const auto& [key, value] : {std::pair{"sopInstanceUid", &g.sopInstanceUid}, std::pair{"studyInstanceUid", &g.studyInstanceUid},
                                   std::pair{"seriesInstanceUid", &g.seriesInstanceUid},
                                   std::pair{"frameOfReferenceUid", &g.frameOfReferenceUid}}) {
    if (const std::string uid = uidOrEmpty(*value); !uid.empty()) out[key] = uid;
  }
  return out;
}

std::optional<DicosScanGeometry> dicosScanOf(const screening::Bag& bag) {
  const json& extra = bag.metadata.extra;
  if (!extra.is_object() || !extra.contains("dicos") || !extra.at("dicos").is_object()) return std::nullopt;
  const json& d = extra.at("dicos");
  const auto dims = readVec(d, "dims");
  const auto spacing = readVec(d, "spacingMm");
  if (!dims || !spacing) return std::nullopt;
  DicosScanGeometry g;
  g.dims = {static_cast<int>((*dims)[0]), static_cast<int>((*dims)[1]), static_cast<int>((*dims)[2])};
  g.spacingMm = {static_cast<float>((*spacing)[0]), static_cast<float>((*spacing)[1]), static_cast<float>((*spacing)[2])};
  if (g.dims.x < 1 || g.dims.y < 1 || g.dims.z < 1 || !(g.spacingMm.x > 0) || !(g.spacingMm.y > 0) || !(g.spacingMm.z > 0)) {
    return std::nullopt;
  }
  const std::string order = textOf(d, "frameOrder");
  g.framesReversed = order == "reversed";
  g.framesPermuted = order == "sorted";
  g.sopInstanceUid = uidOrEmpty(textOf(d, "sopInstanceUid"));
  g.studyInstanceUid = uidOrEmpty(textOf(d, "studyInstanceUid"));
  g.seriesInstanceUid = uidOrEmpty(textOf(d, "seriesInstanceUid"));
  g.frameOfReferenceUid = uidOrEmpty(textOf(d, "frameOfReferenceUid"));
  return g;
}

ScannerReports::ScannerReports(const ScreeningSettings& settings, screening::ScreeningStore& store)
    : settings_(settings), store_(store) {}

bool ScannerReports::isReport(const fs::path& file) {
  const std::string ext = [&] {
    std::string e = file.extension().string();
    std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return e;
  }();
  if (ext != ".dcs" && ext != ".dcm" && !ext.empty()) return false;
  return peekSopClassUid(file) == kDicosThreatDetectionReportStorage;
}

ScannerReports::FolderFiles ScannerReports::sortFolder(const fs::path& folder) {
  FolderFiles out;
  std::error_code error;
  std::size_t seen = 0;
  for (fs::directory_iterator it(folder, error), end; !error && it != end && seen < ScreeningSettings::kMaxFolderFiles;
       it.increment(error), ++seen) {
    if (!it->is_regular_file(error) || it->is_symlink(error)) continue;
    if (it->path().filename().string().starts_with(".")) continue;
    (isReport(it->path()) ? out.reports : out.images).push_back(it->path());
  }
  std::sort(out.images.begin(), out.images.end());
  std::sort(out.reports.begin(), out.reports.end());
  return out;
}

void ScannerReports::index(BagId bag, const DicosScanGeometry& scan) {
  // Under mutex_.
  auto add = [&](std::map<std::string, BagId>& by, const std::string& uid, char kind) {
    if (uid.empty()) return;
    by[uid] = bag;
    indexed_.emplace_back(std::string(1, kind) + ":" + uid, bag);
  };
  add(bySop_, scan.sopInstanceUid, 's');
  add(byStudy_, scan.studyInstanceUid, 't');
  while (indexed_.size() > 2 * ScreeningSettings::kMaxIndexedScans) {
    const auto& [key, id] = indexed_.front();
    auto& by = key[0] == 's' ? bySop_ : byStudy_;
    if (const auto it = by.find(key.substr(2)); it != by.end() && it->second == id) by.erase(it);
    indexed_.pop_front();
  }
}

std::optional<BagId> ScannerReports::match(const ReportIdentity& report) const {
  // Under mutex_. A referenced scan first; the study when no reference is known (the newest bag of it).
  for (const std::string& uid : report.referencedScanUids) {
    if (const auto it = bySop_.find(uid); it != bySop_.end()) return it->second;
  }
  if (!report.studyInstanceUid.empty()) {
    if (const auto it = byStudy_.find(report.studyInstanceUid); it != byStudy_.end()) return it->second;
  }
  return std::nullopt;
}

void ScannerReports::indexStore() {
  std::size_t indexedScans = 0;
  for (const screening::BagStatus status : {screening::BagStatus::kQueued, screening::BagStatus::kAssigned}) {
    screening::BagFilter filter;
    filter.status = status;
    filter.limit = screening::kMaxPageLimit;
    while (indexedScans < ScreeningSettings::kMaxIndexedScans) {
      const screening::BagPage page = store_.listBags(filter);
      for (const screening::Bag& bag : page.bags) {
        if (const auto scan = dicosScanOf(bag)) {
          std::lock_guard lock(mutex_);
          index(bag.id, *scan);
          ++indexedScans;
        }
      }
      if (!page.nextAfterId) break;
      filter.afterId = page.nextAfterId;
    }
  }
  if (indexedScans > 0) spdlog::info("scanner reports: {} DICOS scan(s) of queued bags indexed", indexedScans);
}

std::size_t ScannerReports::waitingReports() const {
  std::lock_guard lock(mutex_);
  return waiting_.size();
}

void ScannerReports::giveUp(const fs::path& report, const ReportIdentity& identity, const screening::Actor& actor,
                               const std::string& reason) {
  json payload{{"file", cut(report.filename().string(), screening::kMaxFilePathBytes / 4)},
               {"sopInstanceUid", identity.sopInstanceUid},
               {"studyInstanceUid", identity.studyInstanceUid},
               {"reason", cut(reason, kMaxReasonBytes)}};
  try {
    store_.appendAudit(screening::AuditEntry{actor, std::nullopt, std::string(kActionUnmatched), payload}, screeningNowMs());
  } catch (const screening::StoreError& e) {
    spdlog::warn("scanner reports: the report {} is given up, but its record failed: {}",
                 protocol::quoteBytes(report.filename().native()), e.what());
  }
  spdlog::warn("scanner reports: {} given up: {}", protocol::quoteBytes(report.filename().native()), reason);
}

std::vector<screening::AuditRecord> ScannerReports::alarmRecords(BagId bag) {
  std::vector<screening::AuditRecord> records;
  screening::AuditFilter filter;
  filter.bagId = bag;
  filter.actionPrefix = std::string(kAlarmPrefix);
  filter.limit = screening::kMaxPageLimit;
  while (records.size() < ScreeningSettings::kMaxAlarmRecords) {
    const std::vector<screening::AuditRecord> page = store_.listAudit(filter);
    records.insert(records.end(), page.begin(), page.end());
    if (static_cast<int>(page.size()) < filter.limit) break;
    filter.afterSeq = page.back().seq;
  }
  if (records.size() > ScreeningSettings::kMaxAlarmRecords) records.resize(ScreeningSettings::kMaxAlarmRecords);
  return records;
}

protocol::BagAlarmsReply ScannerReports::alarms(BagId bag) {
  protocol::BagAlarmsReply reply;
  reply.bag = bag;
  for (const screening::AuditRecord& r : alarmRecords(bag)) {
    const json payload = json::parse(r.payload, nullptr, false);
    if (!payload.is_object()) continue;
    if (r.action == kActionReported) {
      const json report = payload.value("report", json::object());
      protocol::ScannerReportMessage m;
      m.fileName = textOf(report, "file");
      m.sopInstanceUid = textOf(report, "sopInstanceUid");
      m.algorithm = textOf(report, "algorithm");
      m.alarmDecision = textOf(report, "alarmDecision");
      m.threats = intOf(report, "threats");
      m.alarms = intOf(report, "alarms");
      if (const std::string error = textOf(report, "error"); !error.empty()) m.error = error;
      const bool machine = textOf(report, "source") == kSourceMachine;
      m.source = std::string(machine ? kSourceMachine : kSourceScanner);
      reply.reports.push_back(m);
      for (const json& a : payload.value("alarms", json::array())) {
        protocol::AlarmMessage alarm;
        alarm.id = intOf(a, "id");
        alarm.pto = intOf(a, "pto");
        alarm.report = m.sopInstanceUid;
        alarm.category = textOf(a, "category");
        alarm.description = textOf(a, "description");
        if (const auto p = a.find("probability"); p != a.end() && p->is_number()) alarm.probability = p->get<double>();
        const auto lo = readVec(a, "boxMinMm"), hi = readVec(a, "boxMaxMm");
        if (alarm.id < 1 || !lo || !hi) continue;
        alarm.boxMinMm = *lo;
        alarm.boxMaxMm = *hi;
        alarm.source = m.source;
        reply.alarms.push_back(alarm);
      }
    } else if (r.action == kActionConfirmed || r.action == kActionRejected) {
      const std::int64_t id = intOf(payload, "alarm");
      for (protocol::AlarmMessage& alarm : reply.alarms) {
        if (alarm.id != id) continue;
        alarm.answer = protocol::AlarmAnswerMessage{
            r.action == kActionConfirmed ? protocol::AlarmAnswer::kConfirmed : protocol::AlarmAnswer::kRejected, r.user,
            static_cast<int>(intOf(payload, "level", 1)), r.timeMs};
      }
    }
  }
  reply.open = std::count_if(reply.alarms.begin(), reply.alarms.end(), [](const auto& a) { return !a.answer; });
  return reply;
}

bool ScannerReports::attach(BagId bag, const DicosScanGeometry& scan, const fs::path& report, const fs::path& confineTo,
                            const screening::Actor& actor) {
  std::lock_guard lock(recordMutex_);
  LoadOptions options;
  options.confineTo = confineTo;
  const std::string file = cut(report.filename().string(), screening::kMaxFilePathBytes / 4);
  json reportJson{{"file", file}};
  json alarmList = json::array();
  std::vector<const ScannerThreat*> shown;
  std::optional<ThreatDetectionReport> read;
  try {
    read = readThreatDetectionReport(report, scan, options);
  } catch (const VolumeError& e) {
    // The screener is told that the scanner's report came and could not be read.
    std::string message = e.what();
    for (std::size_t at; (at = message.find(report.string())) != std::string::npos;) {
      message.replace(at, report.string().size(), report.filename().string());
    }
    reportJson["error"] = cut(message, kMaxReasonBytes);
  }
  const std::string sop = read ? uidOrEmpty(read->sopInstanceUid) : std::string();
  // A report comes once: the same SOP instance (or, without one, the same file) again is not attached again.
  const protocol::BagAlarmsReply before = alarms(bag);
  for (const auto& earlier : before.reports) {
    if (earlier.source != kSourceScanner) continue;
    if (sop.empty() ? earlier.sopInstanceUid.empty() && earlier.fileName == file : earlier.sopInstanceUid == sop) return false;
  }
  reportJson["sopInstanceUid"] = sop;
  if (read) {
    reportJson["studyInstanceUid"] = uidOrEmpty(read->studyInstanceUid);
    reportJson["tdrType"] = cut(read->tdrType, kMaxCategoryBytes);
    reportJson["algorithm"] = cut(read->algorithm, kMaxAlgorithmBytes);
    reportJson["alarmDecision"] = cut(read->alarmDecision, kMaxCategoryBytes);
    // Threat objects the scanner itself cleared are no alarms; the rest, the most probable first (one without a
    // probability counts as certain), as many as the bag has room for.
    for (const ScannerThreat& t : read->threats) {
      if (t.assessment != "NO_THREAT") shown.push_back(&t);
    }
    std::stable_sort(shown.begin(), shown.end(), [](const ScannerThreat* a, const ScannerThreat* b) {
      return a->probability.value_or(1.f) > b->probability.value_or(1.f);
    });
    const std::size_t room = protocol::kMaxAlarmsPerBag - std::min(before.alarms.size(), protocol::kMaxAlarmsPerBag);
    if (shown.size() > room) shown.resize(room);
  }
  std::int64_t next = 1;
  for (const auto& a : before.alarms) next = std::max(next, a.id + 1);
  for (const ScannerThreat* t : shown) {
    json a{{"id", next++},
           {"pto", t->id},
           {"category", cut(t->category, kMaxCategoryBytes)},
           {"description", cut(t->description, kMaxDescriptionBytes)},
           {"boxMinMm", vec(t->boxMinMm)},
           {"boxMaxMm", vec(t->boxMaxMm)}};
    if (t->probability) a["probability"] = *t->probability;
    alarmList.push_back(std::move(a));
  }
  reportJson["threats"] = read ? read->threats.size() : 0;
  reportJson["alarms"] = alarmList.size();
  store_.appendAudit(screening::AuditEntry{actor, bag, std::string(kActionReported),
                                           json{{"report", reportJson}, {"alarms", alarmList}}},
                     screeningNowMs());
  spdlog::info("scanner reports: {} attached to bag {} ({} alarm(s){})", protocol::quoteBytes(report.filename().native()),
               bag, alarmList.size(), read ? "" : ", unreadable");
  return true;
}

void ScannerReports::scanAdded(const screening::Bag& bag, const DicosScanGeometry& scan, const std::vector<fs::path>& beside,
                               const fs::path& confineTo, const screening::Actor& actor) {
  std::vector<Waiting> found;
  {
    std::lock_guard lock(mutex_);
    index(bag.id, scan);
    for (auto it = waiting_.begin(); it != waiting_.end();) {
      if (isAbout(it->identity, scan)) {
        found.push_back(std::move(*it));
        it = waiting_.erase(it);
      } else {
        ++it;
      }
    }
  }
  for (const fs::path& report : beside) {
    ReportIdentity identity;
    try {
      LoadOptions options;
      options.confineTo = confineTo;
      identity = cleaned(peekThreatDetectionReport(report, options));
    } catch (const VolumeError&) {
      // Read again by attach, which records why it does not read.
      attach(bag.id, scan, report, confineTo, actor);
      continue;
    }
    const bool anonymous = identity.referencedScanUids.empty() && identity.studyInstanceUid.empty();
    if (anonymous || isAbout(identity, scan)) {
      attach(bag.id, scan, report, confineTo, actor);
    } else {
      giveUp(report, identity, actor,
                "it came with bag " + std::to_string(bag.id) + " but is about another scan (study " +
                    (identity.studyInstanceUid.empty() ? std::string("unknown") : identity.studyInstanceUid) + ")");
    }
  }
  for (const Waiting& w : found) attach(bag.id, scan, w.path, w.confineTo, w.actor);
}

ScannerReports::Receipt ScannerReports::reportArrived(const fs::path& path, const fs::path& confineTo,
                                                      const screening::Actor& actor, const std::optional<fs::path>& folder) {
  LoadOptions options;
  options.confineTo = confineTo;
  const ReportIdentity identity = cleaned(peekThreatDetectionReport(path, options));
  Receipt receipt;
  receipt.message.fileName = path.filename().string();
  receipt.message.sopInstanceUid = identity.sopInstanceUid;
  receipt.message.studyInstanceUid = identity.studyInstanceUid;
  std::optional<BagId> bag;
  {
    std::lock_guard lock(mutex_);
    bag = match(identity);
    if (!bag) {
      if (waiting_.size() >= ScreeningSettings::kMaxWaitingReports) {
        receipt.arrival = Arrival::kFull;
        return receipt;
      }
      const TimeMs now = screeningNowMs();
      waiting_.push_back(Waiting{path, confineTo, folder, identity, actor, now, now + settings_.reportWaitMs});
      receipt.arrival = Arrival::kWaiting;
      receipt.message.waitUntilMs = now + settings_.reportWaitMs;
      spdlog::info("scanner reports: {} waits for its scan (study {})", protocol::quoteBytes(path.filename().native()),
                   identity.studyInstanceUid.empty() ? "unknown" : identity.studyInstanceUid);
      return receipt;
    }
  }
  const std::optional<screening::Bag> stored = store_.getBag(*bag);
  const std::optional<DicosScanGeometry> scan = stored ? dicosScanOf(*stored) : std::nullopt;
  if (!scan) throw VolumeError(path.filename().string() + ": the bag of its scan is gone from the store");
  attach(*bag, *scan, path, confineTo, actor);
  receipt.arrival = Arrival::kAttached;
  receipt.message.attached = true;
  receipt.message.bag = *bag;
  return receipt;
}

int ScannerReports::expire(TimeMs nowMs) {
  std::vector<Waiting> expired;
  {
    std::lock_guard lock(mutex_);
    for (auto it = waiting_.begin(); it != waiting_.end();) {
      if (it->untilMs <= nowMs) {
        expired.push_back(std::move(*it));
        it = waiting_.erase(it);
      } else {
        ++it;
      }
    }
  }
  for (const Waiting& w : expired) {
    giveUp(w.path, w.identity, w.actor,
              "no scan of it (study " + (w.identity.studyInstanceUid.empty() ? std::string("unknown") : w.identity.studyInstanceUid) +
                  ") came within " + seconds(settings_.reportWaitMs) + " s (--report-wait-s)");
    if (w.folder) {
      std::error_code error;
      fs::remove_all(*w.folder, error);
    }
  }
  return static_cast<int>(expired.size());
}

protocol::AlarmAnswerReply ScannerReports::answer(const screening::Bag& bag, const screening::Actor& actor,
                                                  const protocol::AlarmAnswerRequest& request,
                                                  const std::optional<screening::Viewing>& viewing) {
  std::lock_guard lock(recordMutex_);
  const std::vector<screening::AuditRecord> records = alarmRecords(bag.id);
  if (records.size() >= ScreeningSettings::kMaxAlarmRecords) {
    throw ApiError(409, "too_many_answers",
                   "bag " + std::to_string(bag.id) + " has " + std::to_string(records.size()) +
                       " alarm records; no more answers are taken");
  }
  protocol::BagAlarmsReply now = alarms(bag.id);
  const auto it = std::find_if(now.alarms.begin(), now.alarms.end(), [&](const auto& a) { return a.id == request.alarm; });
  if (it == now.alarms.end()) {
    throw ApiError(404, "unknown_alarm",
                   "bag " + std::to_string(bag.id) + " has no alarm " + std::to_string(request.alarm) + " (it has " +
                       std::to_string(now.alarms.size()) + ")",
                   "alarm");
  }
  const bool confirmed = request.answer == protocol::AlarmAnswer::kConfirmed;
  const screening::AuditRecord record = store_.appendAudit(
      screening::AuditEntry{actor, bag.id, std::string(confirmed ? kActionConfirmed : kActionRejected),
                            json{{"alarm", it->id},
                                 {"pto", it->pto},
                                 {"report", it->report},
                                 {"category", it->category},
                                 {"level", bag.level},
                                 {"viewing", viewingJson(viewing)}}},
      screeningNowMs());
  const bool wasOpen = !it->answer;
  it->answer = protocol::AlarmAnswerMessage{request.answer, actor.user, bag.level, record.timeMs};
  return protocol::AlarmAnswerReply{bag.id, *it, now.open - (wasOpen ? 1 : 0)};
}

void ScannerReports::checkDecision(BagId bag, screening::Verdict verdict) {
  const protocol::BagAlarmsReply now = alarms(bag);
  std::string open, confirmed;
  for (const auto& a : now.alarms) {
    // The server's own alarms say so; a scanner's name its category alone.
    const std::string what = (a.source == kSourceMachine ? std::string("machine") : std::string()) +
                             (a.source == kSourceMachine && !a.category.empty() ? ", " : "") + a.category;
    const std::string name = "alarm " + std::to_string(a.id) + (what.empty() ? "" : " (" + what + ")");
    if (!a.answer) open += (open.empty() ? "" : ", ") + name;
    if (a.answer && a.answer->answer == protocol::AlarmAnswer::kConfirmed) confirmed += (confirmed.empty() ? "" : ", ") + name;
  }
  if (!open.empty()) {
    throw ApiError(409, "alarms_open",
                   "bag " + std::to_string(bag) + " has " + std::to_string(now.open) + " alarm(s) without an answer (" +
                       open + "); confirm or reject each before deciding");
  }
  if (verdict == screening::Verdict::kClear && !confirmed.empty()) {
    throw ApiError(409, "alarm_confirmed",
                   "a bag with a confirmed alarm is suspect: " + confirmed +
                       " confirmed; reject the alarm, or mark the bag suspect");
  }
}

std::string ScannerReports::operatorReport(const screening::Bag& bag, const std::vector<screening::Decision>& decisions) {
  if (bag.status != screening::BagStatus::kDecided || decisions.empty() || !bag.finalVerdict) {
    throw ApiError(409, "not_decided", "bag " + std::to_string(bag.id) + " has no final verdict yet");
  }
  const std::optional<DicosScanGeometry> scan = dicosScanOf(bag);
  if (!scan) {
    throw ApiError(409, "not_dicos",
                   "bag " + std::to_string(bag.id) + "'s scan is not DICOS (format " + bag.format +
                       "): an operator report counts its regions in a DICOS scan's voxels");
  }
  const screening::Decision& final = decisions.back();
  ScreenerDecision decision;
  decision.alarm = *bag.finalVerdict == screening::Verdict::kSuspect;
  decision.screener = final.user;
  decision.decisionDateTime = dicomDateTime(final.decidedMs);
  const protocol::BagAlarmsReply answered = alarms(bag.id);
  for (const auto& r : answered.reports) {
    if (r.source == kSourceScanner && !r.sopInstanceUid.empty()) {
      decision.machineReportUid = r.sopInstanceUid;
      break;
    }
  }
  // Scanner alarms keep their report's PTO ids; the server's own alarms and the marks are numbered after them.
  std::int64_t nextPto = 0;
  for (const auto& a : answered.alarms) {
    if (a.source == kSourceScanner) nextPto = std::max(nextPto, a.pto + 1);
  }
  for (const auto& a : answered.alarms) {
    if (!a.answer) continue;
    ScreenerMark m;
    const Vec3f lo{static_cast<float>(a.boxMinMm[0]), static_cast<float>(a.boxMinMm[1]), static_cast<float>(a.boxMinMm[2])};
    const Vec3f hi{static_cast<float>(a.boxMaxMm[0]), static_cast<float>(a.boxMaxMm[1]), static_cast<float>(a.boxMaxMm[2])};
    m.centerMm = (lo + hi) * 0.5f;
    m.radiusMm = 0.5f * length(hi - lo);
    m.boxMm = std::pair{lo, hi};
    m.threat = a.answer->answer == protocol::AlarmAnswer::kConfirmed;
    m.category = a.category.empty() ? "ANOMALY" : a.category;
    m.description = a.description;
    m.scannerThreatId = static_cast<int>(
        a.source == kSourceScanner ? a.pto : std::min<std::int64_t>(nextPto++, 0xffff));
    decision.marks.push_back(m);
  }
  for (const screening::Mark& mark : final.marks) {
    ScreenerMark m;
    m.centerMm = {static_cast<float>(mark.pointMm[0]), static_cast<float>(mark.pointMm[1]), static_cast<float>(mark.pointMm[2])};
    m.radiusMm = kMarkHalfSizeMm;
    // The cube around the point, as far as it lies in the scan.
    const Vec3f scanMaxMm{static_cast<float>(scan->dims.x) * scan->spacingMm.x, static_cast<float>(scan->dims.y) * scan->spacingMm.y,
                          static_cast<float>(scan->dims.z) * scan->spacingMm.z};
    const Vec3f half{kMarkHalfSizeMm, kMarkHalfSizeMm, kMarkHalfSizeMm};
    m.boxMm = std::pair{minVec(maxVec(m.centerMm - half, Vec3f{0.f, 0.f, 0.f}), scanMaxMm),
                        minVec(maxVec(m.centerMm + half, Vec3f{0.f, 0.f, 0.f}), scanMaxMm)};
    m.threat = true;
    std::tie(m.category, m.description) = categoryOf(mark);
    m.scannerThreatId = static_cast<int>(std::min<std::int64_t>(nextPto++, 0xffff));
    decision.marks.push_back(m);
  }
  return reportBytes(bag.id, decision, *scan);
}

bool ScannerReports::machineReported(BagId bag) {
  const protocol::BagAlarmsReply now = alarms(bag);
  return std::any_of(now.reports.begin(), now.reports.end(), [](const auto& r) { return r.source == kSourceMachine; });
}

bool ScannerReports::attachMachine(BagId bag, const MachineFindings& findings, const screening::Actor& actor) {
  if (!findings.search) return false;
  std::lock_guard lock(recordMutex_);
  const std::vector<screening::AuditRecord> records = alarmRecords(bag);
  if (records.size() >= ScreeningSettings::kMaxAlarmRecords) return false;
  // The machine's alarms the bag has had, by key, and the ids taken.
  std::set<std::string> had;
  bool reported = false;
  std::int64_t next = 1;
  std::size_t alarmCount = 0;
  for (const screening::AuditRecord& r : records) {
    if (r.action != kActionReported) continue;
    const json payload = json::parse(r.payload, nullptr, false);
    if (!payload.is_object()) continue;
    const bool machine = textOf(payload.value("report", json::object()), "source") == kSourceMachine;
    reported = reported || machine;
    for (const json& a : payload.value("alarms", json::array())) {
      next = std::max(next, intOf(a, "id") + 1);
      ++alarmCount;
      if (machine) had.insert(textOf(a, "key"));
    }
  }
  json alarmList = json::array();
  std::int64_t above = 0;
  for (const Candidate& c : findings.search->candidates) {
    if (!(c.score >= findings.alarmScore)) continue;
    if (findings.projectedSphereMm &&
        meetsSphere(c.boundsMinMm, c.boundsMaxMm, findings.projectedSphereMm->first, findings.projectedSphereMm->second)) {
      continue;
    }
    ++above;
    const std::string key = machineKey(c.materialClass, c.boundsMinMm, c.boundsMaxMm);
    if (!had.insert(key).second) continue;
    if (alarmCount >= protocol::kMaxAlarmsPerBag) break;
    ++alarmCount;
    const std::string name = candidateClassName(c.materialClass);
    alarmList.push_back(json{{"id", next},
                             {"pto", next},
                             {"candidate", c.id},
                             {"key", key},
                             {"category", "ANOMALY"},
                             {"description", cut(name + ": " + c.why, kMaxDescriptionBytes)},
                             {"probability", std::clamp(static_cast<double>(c.score), 0.0, 1.0)},
                             {"boxMinMm", vec(c.boundsMinMm)},
                             {"boxMaxMm", vec(c.boundsMaxMm)}});
    ++next;
  }
  if (reported && alarmList.empty()) return false;
  json report{{"source", kSourceMachine},
              {"file", ""},
              {"sopInstanceUid", ""},
              {"tdrType", "MACHINE"},
              {"algorithm", cut(findings.algorithm, kMaxDicomLoBytes)},
              {"alarmDecision", above > 0 ? "ALARM" : "CLEAR"},
              {"calibration", cut(findings.calibration, kMaxAlgorithmBytes)},
              {"alarmScore", findings.alarmScore},
              {"budgetExceeded", findings.search->budgetExceeded || findings.search->runsLimited},
              {"grid", json{{"dims", json::array({findings.dims.x, findings.dims.y, findings.dims.z})},
                            {"spacingMm", vec(findings.spacingMm)}}},
              {"threats", findings.search->candidates.size()},
              {"alarms", alarmList.size()}};
  store_.appendAudit(screening::AuditEntry{actor, bag, std::string(kActionReported),
                                           json{{"report", report}, {"alarms", alarmList}}},
                     screeningNowMs());
  spdlog::info("bag {}: {} machine alarm(s) from its candidates ({} at or above {})", bag, alarmList.size(), above,
               findings.alarmScore);
  return true;
}

std::string ScannerReports::machineReport(const screening::Bag& bag) {
  json last;
  TimeMs lastMs = 0;
  for (const screening::AuditRecord& r : alarmRecords(bag.id)) {
    if (r.action != kActionReported) continue;
    const json payload = json::parse(r.payload, nullptr, false);
    if (!payload.is_object()) continue;
    const json report = payload.value("report", json::object());
    if (textOf(report, "source") != kSourceMachine) continue;
    last = report;
    lastMs = r.timeMs;
  }
  if (last.is_null()) {
    throw ApiError(409, "no_machine_report",
                   "bag " + std::to_string(bag.id) +
                       " has no machine report: its candidate search has not finished while the bag was resident, or "
                       "its scan has no material calibration (serve --material-scale)");
  }
  // A DICOS scan's own grid and UIDs; any other scan's grid as the search saw it.
  std::optional<DicosScanGeometry> scan = dicosScanOf(bag);
  if (!scan) {
    const json grid = last.value("grid", json::object());
    const auto dims = readVec(grid, "dims");
    const auto spacing = readVec(grid, "spacingMm");
    if (!dims || !spacing || !((*dims)[0] >= 1 && (*dims)[1] >= 1 && (*dims)[2] >= 1) ||
        !((*spacing)[0] > 0 && (*spacing)[1] > 0 && (*spacing)[2] > 0)) {
      throw ApiError(409, "no_machine_report", "bag " + std::to_string(bag.id) + "'s machine report has no grid");
    }
    scan.emplace();
    scan->dims = {static_cast<int>((*dims)[0]), static_cast<int>((*dims)[1]), static_cast<int>((*dims)[2])};
    scan->spacingMm = {static_cast<float>((*spacing)[0]), static_cast<float>((*spacing)[1]),
                       static_cast<float>((*spacing)[2])};
  }
  ScreenerDecision report;
  report.tdrType = "MACHINE";
  report.algorithm = textOf(last, "algorithm");
  report.decisionDateTime = dicomDateTime(lastMs);
  for (const auto& a : alarms(bag.id).alarms) {
    if (a.source != kSourceMachine) continue;
    ScreenerMark m;
    const Vec3f lo{static_cast<float>(a.boxMinMm[0]), static_cast<float>(a.boxMinMm[1]), static_cast<float>(a.boxMinMm[2])};
    const Vec3f hi{static_cast<float>(a.boxMaxMm[0]), static_cast<float>(a.boxMaxMm[1]), static_cast<float>(a.boxMaxMm[2])};
    m.centerMm = (lo + hi) * 0.5f;
    m.radiusMm = 0.5f * length(hi - lo);
    m.boxMm = std::pair{lo, hi};
    m.threat = true;
    m.category = a.category.empty() ? "ANOMALY" : a.category;
    m.description = a.description;
    m.probability = static_cast<float>(a.probability.value_or(1.0));
    m.scannerThreatId = static_cast<int>(std::min<std::int64_t>(a.pto, 0xffff));
    report.marks.push_back(m);
  }
  report.alarm = !report.marks.empty();
  return reportBytes(bag.id, report, *scan);
}

}  // namespace unveil::session

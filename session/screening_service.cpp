// The screening service: store errors turned into API errors, the inbox watcher, uploads, residency of the bags
// being screened, and the JSON of bags, decisions and audit records (PROTOCOL.md section 6).
#include "session/screening_service.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <random>

#include <spdlog/spdlog.h>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_messages.h"
#include "render/io/volume_loader.h"
#include "screening/audit_chain.h"
#include "screening/store_factory.h"
#include "session/api_services.h"
#include "session/services.h"

namespace unveil::session {

namespace fs = std::filesystem;
namespace ec = protocol::error_code;
using nlohmann::json;
using screening::BagId;
using screening::StoreError;
using screening::StoreErrorCode;
using screening::TimeMs;

namespace {

TimeMs nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The server itself, as the store's records name it: intake from the inbox and rejections of scans that stopped
// loading.
screening::Actor systemActor() { return screening::Actor{"unveil", screening::Role::kSystem}; }

// The HTTP status of each store error; the wire code is the store's own name (docs/screening-store.md, "Errors").
int statusFor(StoreErrorCode code) {
  switch (code) {
    case StoreErrorCode::kInvalidInput:
    case StoreErrorCode::kInvalidMark:
      return 400;
    case StoreErrorCode::kNotPermitted:
      return 403;
    case StoreErrorCode::kUnknownBag:
      return 404;
    case StoreErrorCode::kDuplicateBag:
    case StoreErrorCode::kLeaseLost:
    case StoreErrorCode::kLeaseExpired:
    case StoreErrorCode::kAlreadyDecided:
    case StoreErrorCode::kBagRejected:
    case StoreErrorCode::kAlreadyHolding:
      return 409;
    case StoreErrorCode::kUnavailable:
      return 503;
    default:
      return 500;
  }
}

[[noreturn]] void throwApi(const StoreError& e) {
  throw ApiError(statusFor(e.code()), screening::toString(e.code()), e.what());
}

// The loader's message as a rejected bag keeps it: within the store's bound, cut on a UTF-8 boundary.
std::string rejectReason(std::string message) {
  if (message.empty()) message = "the scan does not load";
  if (message.size() > screening::kMaxRejectReasonBytes) {
    std::size_t cut = screening::kMaxRejectReasonBytes;
    while (cut > 0 && (static_cast<unsigned char>(message[cut]) & 0xC0) == 0x80) --cut;
    message.resize(cut);
  }
  return message;
}

std::string randomHex(std::size_t bytes) {
  static thread_local std::mt19937_64 random{std::random_device{}()};
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < bytes; ++i) {
    const auto b = static_cast<unsigned>(random() & 0xFF);
    out += kHex[b >> 4];
    out += kHex[b & 15];
  }
  return out;
}

json metadataJson(const screening::BagMetadata& m) {
  json out = json::object();
  if (m.scanner) out["scanner"] = *m.scanner;
  if (m.flight) out["flight"] = *m.flight;
  if (m.scanTimeMs) out["scanTimeMs"] = *m.scanTimeMs;
  if (!m.extra.is_null()) out["extra"] = m.extra;
  return out;
}

json bagJson(const screening::Bag& bag) {
  json out{{"id", bag.id},
           {"createdMs", bag.createdMs},
           {"source", screening::toString(bag.source)},
           {"fileName", fs::path(bag.filePath).filename().string()},
           {"format", bag.format},
           {"metadata", metadataJson(bag.metadata)},
           {"status", screening::toString(bag.status)},
           {"level", bag.level},
           {"queuedMs", bag.queuedMs}};
  if (bag.rejectReason) out["rejectReason"] = *bag.rejectReason;
  if (bag.holder) {
    out["holder"] = json{{"user", bag.holder->user},
                         {"role", screening::toString(bag.holder->role)},
                         {"assignedMs", bag.holder->assignedMs},
                         {"leaseExpiresMs", bag.holder->leaseExpiresMs}};
  }
  if (bag.finalVerdict) out["finalVerdict"] = screening::toString(*bag.finalVerdict);
  if (bag.decidedMs) out["decidedMs"] = *bag.decidedMs;
  return out;
}

json markJson(const screening::Mark& mark) {
  json out{{"pointMm", json::array({mark.pointMm[0], mark.pointMm[1], mark.pointMm[2]})}};
  if (mark.label) out["label"] = screening::toString(*mark.label);
  if (mark.note) out["note"] = *mark.note;
  return out;
}

json decisionJson(const screening::Decision& d) {
  json marks = json::array();
  for (const auto& mark : d.marks) marks.push_back(markJson(mark));
  return json{{"id", d.id},
              {"bag", d.bagId},
              {"level", d.level},
              {"user", d.user},
              {"role", screening::toString(d.role)},
              {"verdict", screening::toString(d.verdict)},
              {"assignedMs", d.assignedMs},
              {"decidedMs", d.decidedMs},
              {"durationMs", d.durationMs},
              {"marks", std::move(marks)}};
}

json auditJson(const screening::AuditRecord& r) {
  json payload = json::parse(r.payload, nullptr, false);
  if (payload.is_discarded()) payload = r.payload;
  return json{{"seq", r.seq},
              {"timeMs", r.timeMs},
              {"time", screening::formatUtcMs(r.timeMs)},
              {"user", r.user},
              {"role", r.role},
              {"bag", r.bagId ? json(*r.bagId) : json(nullptr)},
              {"action", r.action},
              {"payload", std::move(payload)},
              {"prevHash", r.prevHash},
              {"hash", r.hash}};
}

json levelJson(const screening::LevelCounts& c) {
  json out{{"queued", c.queued}, {"assigned", c.assigned}};
  out["oldestQueuedMs"] = c.oldestQueuedMs ? json(*c.oldestQueuedMs) : json(nullptr);
  return out;
}

json countsJson(const screening::QueueCounts& c) {
  return json{{"level1", levelJson(c.level1)},
              {"level2", levelJson(c.level2)},
              {"decidedClear", c.decidedClear},
              {"decidedSuspect", c.decidedSuspect},
              {"rejected", c.rejected}};
}

std::vector<screening::Mark> storeMarks(const std::vector<protocol::ScreeningMark>& marks) {
  std::vector<screening::Mark> out;
  for (const auto& m : marks) {
    screening::Mark mark;
    mark.pointMm = m.pointMm;
    if (m.label) mark.label = screening::parseMarkLabel(*m.label);
    mark.note = m.note;
    out.push_back(std::move(mark));
  }
  return out;
}

}  // namespace

screening::Role storeRole(Role role) {
  switch (role) {
    case Role::kScreener:
      return screening::Role::kScreener;
    case Role::kSupervisor:
    case Role::kAdmin:
      return screening::Role::kSupervisor;
    case Role::kAutomation:
      return screening::Role::kSystem;
  }
  return screening::Role::kScreener;
}

screening::Actor storeActor(const Identity& identity) { return screening::Actor{identity.user, storeRole(identity.role)}; }

std::string ScreeningService::volumeIdFor(BagId id) { return "bag-" + std::to_string(id); }

std::optional<BagId> bagIdOfVolume(std::string_view volumeId) {
  if (!volumeId.starts_with("bag-")) return std::nullopt;
  const std::string_view digits = volumeId.substr(4);
  BagId id = 0;
  const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), id);
  if (digits.empty() || digits.front() == '0' || error != std::errc() || end != digits.data() + digits.size()) {
    return std::nullopt;
  }
  return id;
}

ScreeningService::ScreeningService(ScreeningSettings settings, Services& services)
    : settings_(std::move(settings)), services_(services) {
  store_ = screening::openStore(settings_.storeSpec, settings_.storeOptions);
  std::error_code error;
  if (!settings_.uploadDir.empty()) {
    fs::create_directories(settings_.uploadDir, error);
    if (error) {
      throw StoreError(StoreErrorCode::kUnavailable,
                       "cannot create the upload folder " + settings_.uploadDir.string() + ": " + error.message());
    }
  }
  if (!settings_.inboxDir.empty()) {
    inboxRoot_ = fs::canonical(settings_.inboxDir, error);
    if (error || !fs::is_directory(inboxRoot_, error)) {
      throw StoreError(StoreErrorCode::kInvalidInput, "the inbox " + settings_.inboxDir.string() + " is not a folder");
    }
  }
  spdlog::info("screening store: {} (schema {}), lease {} s, at most {} bag(s) resident{}", store_->describe(),
               store_->schemaVersion(), settings_.leaseMs / 1000, settings_.maxResidentBags,
               inboxRoot_.empty() ? std::string() : ", inbox " + inboxRoot_.string());
}

ScreeningService::~ScreeningService() { stop(); }

void ScreeningService::start() {
  std::lock_guard lock(runMutex_);
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { run(); });
  {
    std::lock_guard auditLock(auditMutex_);
    auditStopping_ = false;
  }
  auditThread_ = std::thread([this] { writeAudit(); });
}

void ScreeningService::stop() {
  {
    std::lock_guard lock(runMutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  {
    std::lock_guard lock(auditMutex_);
    auditStopping_ = true;
  }
  auditChanged_.notify_all();
  // The writer empties its queue before it ends: records handed over are not dropped by an orderly stop.
  if (auditThread_.joinable()) auditThread_.join();
}

void ScreeningService::recordLater(const Identity& caller, BagId bag, std::string action, json payload) {
  std::unique_lock lock(auditMutex_);
  auditChanged_.wait(lock, [this] { return auditQueue_.size() < ScreeningSettings::kMaxPendingAuditRecords || auditStopping_; });
  if (auditStopping_) {
    spdlog::warn("audit: {} on bag {} by {} arrived while the server stops; not recorded", action, bag, caller.user);
    return;
  }
  auditQueue_.push_back(PendingRecord{caller, bag, std::move(action), std::move(payload)});
  ++auditQueued_;
  auditChanged_.notify_all();
}

void ScreeningService::flushAudit() {
  std::unique_lock lock(auditMutex_);
  const std::uint64_t target = auditQueued_;
  auditChanged_.wait(lock, [&] { return auditWritten_ >= target || (auditStopping_ && auditQueue_.empty()); });
}

void ScreeningService::writeAudit() {
  std::unique_lock lock(auditMutex_);
  for (;;) {
    auditChanged_.wait(lock, [this] { return !auditQueue_.empty() || auditStopping_; });
    if (auditQueue_.empty()) return;
    PendingRecord record = std::move(auditQueue_.front());
    auditQueue_.pop_front();
    auditChanged_.notify_all();
    lock.unlock();
    try {
      store_->appendAudit(screening::AuditEntry{storeActor(record.caller), record.bag, record.action,
                                                std::move(record.payload)},
                          nowMs());
    } catch (const std::exception& e) {
      spdlog::warn("audit: {} on bag {} by {} not recorded: {}", record.action, record.bag, record.caller.user, e.what());
    }
    lock.lock();
    ++auditWritten_;
    auditChanged_.notify_all();
  }
}

void ScreeningService::run() {
  auto nextSweep = std::chrono::steady_clock::now();
  const auto interval = inboxRoot_.empty() ? settings_.sweepInterval : std::min(settings_.inboxPoll, settings_.sweepInterval);
  std::unique_lock lock(runMutex_);
  while (!stopping_) {
    lock.unlock();
    // A store that cannot be reached for a moment costs a listing, never the thread.
    try {
      if (!inboxRoot_.empty()) scanInbox();
      if (std::chrono::steady_clock::now() >= nextSweep) {
        const int returned = store_->sweepExpiredLeases(nowMs());
        if (returned > 0) spdlog::info("screening: {} expired lease(s) returned to the queue", returned);
        nextSweep = std::chrono::steady_clock::now() + settings_.sweepInterval;
      }
    } catch (const std::exception& e) {
      spdlog::warn("screening: {}", e.what());
    }
    lock.lock();
    wake_.wait_for(lock, interval, [this] { return stopping_; });
  }
}

std::size_t ScreeningService::residentBags() const {
  std::lock_guard lock(residentMutex_);
  return resident_.size();
}

int ScreeningService::scanInbox() {
  if (inboxRoot_.empty()) return 0;
  std::lock_guard lock(inboxMutex_);
  std::error_code error;
  fs::directory_iterator it(inboxRoot_, fs::directory_options::skip_permission_denied, error);
  if (error) {
    spdlog::warn("inbox {}: {}", inboxRoot_.string(), error.message());
    return 0;
  }
  std::map<std::string, InboxFile> seen;
  std::vector<fs::path> ready;
  std::size_t entries = 0;
  for (const fs::directory_iterator end; it != end; it.increment(error)) {
    if (error) break;
    if (++entries > ScreeningSettings::kMaxInboxEntriesPerScan) {
      spdlog::warn("inbox {}: more than {} entries; the rest waits for a later listing", inboxRoot_.string(),
                   ScreeningSettings::kMaxInboxEntriesPerScan);
      break;
    }
    const fs::path& p = it->path();
    // Names starting with a dot are files being written under a temporary name (rename them into place).
    if (p.filename().string().starts_with(".")) continue;
    if (!it->is_regular_file(error)) continue;
    if (findVolumeFormat(p) == nullptr || isSidecarOfRaw(p)) continue;
    if (it->is_symlink(error) && !isWithinConfinement(p, inboxRoot_)) continue;
    const std::string key = p.string();
    if (inboxTaken_.count(key) != 0) {
      seen[key] = InboxFile{};
      continue;
    }
    InboxFile now{it->file_size(error), it->last_write_time(error), 1};
    if (error) continue;
    if (const auto previous = inboxSeen_.find(key);
        previous != inboxSeen_.end() && previous->second.size == now.size && previous->second.time == now.time) {
      now.stableScans = previous->second.stableScans + 1;
    }
    if (now.stableScans >= settings_.inboxStableScans) ready.push_back(p);
    seen[key] = now;
  }
  // Files that left the inbox are forgotten; one put back under the same name is a bag already in the store.
  for (auto taken = inboxTaken_.begin(); taken != inboxTaken_.end();) {
    taken = seen.count(taken->first) == 0 ? inboxTaken_.erase(taken) : std::next(taken);
  }
  int added = 0;
  for (const fs::path& p : ready) {
    const std::string key = p.string();
    try {
      if (!store_->findBagByPath(key)) {
        intake(p);
        ++added;
      }
      inboxTaken_[key] = true;
      seen.erase(key);
    } catch (const StoreError& e) {
      // Not taken: the next listing tries again (the store may be back by then).
      spdlog::warn("inbox {}: {}", key, e.what());
    } catch (const VolumeMemoryError& e) {
      // Not taken either: the memory of the volumes being screened is freed as bags are decided.
      spdlog::warn("inbox {}: not taken yet, {}", key, e.what());
    }
  }
  for (auto& [key, file] : seen) {
    if (inboxTaken_.count(key) == 0) inboxSeen_[key] = file;
  }
  for (auto s = inboxSeen_.begin(); s != inboxSeen_.end();) {
    s = seen.count(s->first) == 0 ? inboxSeen_.erase(s) : std::next(s);
  }
  return added;
}

void ScreeningService::intake(const fs::path& path) {
  const VolumeFormat* format = findVolumeFormat(path);
  screening::NewBag bag;
  bag.source = screening::BagSource::kInbox;
  bag.filePath = path.string();
  bag.format = format != nullptr ? format->name : "unknown";
  const screening::Actor inbox{"inbox", screening::Role::kSystem};
  std::string reason;
  try {
    // Decoded once (in the decode child, like every file the server is given) to know that it loads; the volume
    // is dropped until a screener takes the bag.
    std::shared_ptr<VolumeMemory::Reservation> reservation;
    (void)services_.decodeFile(path, inboxRoot_, reservation);
  } catch (const VolumeMemoryError&) {
    throw;  // the file may be fine, the server is full: the scan tries it again later
  } catch (const std::exception& e) {
    reason = rejectReason(e.what());
  }
  if (reason.empty()) {
    const screening::Bag added = store_->addBag(bag, inbox, nowMs());
    spdlog::info("inbox: {} queued as bag {}", path.filename().string(), added.id);
  } else {
    const screening::Bag added = store_->addRejectedBag(bag, reason, inbox, nowMs());
    spdlog::warn("inbox: {} rejected as bag {}: {}", path.filename().string(), added.id, reason);
  }
}

fs::path ScreeningService::confinementFor(const screening::Bag& bag) const {
  const fs::path file(bag.filePath);
  if (bag.source == screening::BagSource::kUpload) return file;
  if (!inboxRoot_.empty() && isWithinConfinement(file, inboxRoot_)) return inboxRoot_;
  // A bag taken from an inbox this server no longer watches: its own folder.
  return file.parent_path();
}

void ScreeningService::makeResident(const screening::Bag& bag) {
  const std::string volumeId = volumeIdFor(bag.id);
  std::vector<BagId> evict;
  {
    std::lock_guard lock(residentMutex_);
    const auto at = std::find(resident_.begin(), resident_.end(), bag.id);
    if (at != resident_.end() && services_.volumes().find(volumeId)) return;
    if (at != resident_.end()) resident_.erase(at);
    // Room for one more: the oldest bags that nobody holds any more leave first.
    const TimeMs now = nowMs();
    std::size_t count = resident_.size();
    for (const BagId id : resident_) {
      if (count < static_cast<std::size_t>(settings_.maxResidentBags)) break;
      const auto stored = store_->getBag(id);
      const bool held = stored && stored->holder && stored->holder->leaseExpiresMs > now;
      if (!held) {
        evict.push_back(id);
        --count;
      }
    }
    if (count >= static_cast<std::size_t>(settings_.maxResidentBags)) {
      throw ApiError(503, ec::kBusy,
                     "all " + std::to_string(settings_.maxResidentBags) +
                         " resident bags are being screened (--max-resident-bags); retry shortly");
    }
  }
  for (const BagId id : evict) unload(id);
  std::shared_ptr<VolumeMemory::Reservation> reservation;
  Volume volume = services_.decodeFile(bag.filePath, confinementFor(bag), reservation);
  volume.name = "bag " + std::to_string(bag.id);
  volume.provenance.source = std::string(screening::toString(bag.source));
  const std::string name = volume.name;
  try {
    services_.registerVolume(volumeId, std::move(volume), false, std::move(reservation));
  } catch (const ApiError& e) {
    // Another request for the same bag registered it first; a volume of another origin under the id is an error.
    const VolumeHandle taken = services_.volumes().find(volumeId);
    if (e.status() != 409 || !taken || taken->loaded.volume.name != name) {
      throw ApiError(500, ec::kInternal, "the volume id " + volumeId + " is taken by another volume");
    }
  }
  std::lock_guard lock(residentMutex_);
  if (std::find(resident_.begin(), resident_.end(), bag.id) == resident_.end()) resident_.push_back(bag.id);
}

void ScreeningService::unload(BagId id) {
  {
    std::lock_guard lock(residentMutex_);
    const auto at = std::find(resident_.begin(), resident_.end(), id);
    if (at == resident_.end()) return;
    resident_.erase(at);
  }
  try {
    services_.deleteVolume(volumeIdFor(id));
  } catch (const ApiError&) {
    // Deleted already (DELETE /api/v1/volumes by an administrator).
  }
}

json ScreeningService::uploadBag(std::string_view bytes, const std::string& format,
                                 const screening::BagMetadata& metadata, const Identity& caller) {
  const auto& formats = uploadFormats();
  const auto it = std::find_if(formats.begin(), formats.end(), [&](const UploadFormat& u) { return u.name == format; });
  if (it == formats.end()) {
    throw ApiError(415, ec::kUnsupportedMediaType, "unknown upload format " + protocol::quoteForMessage(format), "format");
  }
  if (bytes.size() > services_.limits().maxUploadBytes) {
    throw ApiError(413, ec::kTooLarge, "upload exceeds " + std::to_string(services_.limits().maxUploadBytes) + " bytes");
  }
  if (bytes.empty()) throw ApiError(400, ec::kInvalidVolume, "the upload is empty");
  const fs::path path = settings_.uploadDir / ("upload-" + std::to_string(nowMs()) + "-" + randomHex(8) +
                                               std::string(it->extension));
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0640);
  if (fd < 0) throw ApiError(500, ec::kInternal, std::string("cannot store the upload: ") + std::strerror(errno));
  if (!writeAll(fd, bytes)) {
    const int writeError = errno;
    ::close(fd);
    std::error_code error;
    fs::remove(path, error);
    throw ApiError(500, ec::kInternal, std::string("cannot store the upload: ") + std::strerror(writeError));
  }
  // The bag's scan must survive a crash once the bag is in the store.
  const bool synced = ::fsync(fd) == 0;
  ::close(fd);
  if (!synced) throw ApiError(500, ec::kInternal, "cannot store the upload: " + std::string(std::strerror(errno)));
  screening::NewBag bag;
  bag.source = screening::BagSource::kUpload;
  bag.filePath = path.string();
  bag.format = std::string(it->name);
  bag.metadata = metadata;
  std::string reason;
  try {
    std::shared_ptr<VolumeMemory::Reservation> reservation;
    (void)services_.decodeFile(path, path, reservation);
  } catch (const VolumeMemoryError&) {
    std::error_code error;
    fs::remove(path, error);
    throw ApiError(507, ec::kBusy, "the server has no memory left to check the scan (--max-volume-memory); retry later");
  } catch (const std::exception& e) {
    std::string message = e.what();
    // The message names the server's file, which means nothing to the client.
    for (std::size_t at; (at = message.find(path.string())) != std::string::npos;) message.replace(at, path.string().size(), "upload");
    reason = rejectReason(message);
  }
  const screening::Actor actor = storeActor(caller);
  try {
    if (!reason.empty()) {
      const screening::Bag rejected = store_->addRejectedBag(bag, reason, actor, nowMs());
      throw ApiError(400, ec::kInvalidVolume,
                     "the scan does not load (kept as rejected bag " + std::to_string(rejected.id) + "): " + reason);
    }
    const screening::Bag added = store_->addBag(bag, actor, nowMs());
    spdlog::info("upload by {}: bag {} ({} bytes)", caller.user, added.id, bytes.size());
    return bagJson(added);
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::queueSummary(std::optional<screening::BagStatus> status, std::optional<BagId> afterId,
                                    int limit) {
  try {
    screening::BagFilter filter;
    filter.status = status;
    filter.afterId = afterId;
    filter.limit = limit;
    const screening::BagPage page = store_->listBags(filter);
    json bags = json::array();
    for (const auto& bag : page.bags) bags.push_back(bagJson(bag));
    return json{{"queues", countsJson(store_->queueCounts())},
                {"bags", std::move(bags)},
                {"nextAfter", page.nextAfterId ? json(*page.nextAfterId) : json(nullptr)}};
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::nextBag(const Identity& caller, const protocol::NextBagRequest& request) {
  const screening::Actor actor = storeActor(caller);
  try {
    for (int attempt = 0; attempt < ScreeningSettings::kMaxLoadAttemptsPerClaim; ++attempt) {
      const auto claim = store_->claimNext(actor, request.level, settings_.leaseMs, nowMs());
      if (!claim) return json{{"bag", nullptr}, {"queues", countsJson(store_->queueCounts())}};
      try {
        makeResident(claim->bag);
      } catch (const ApiError&) {
        // No room: the bag goes back to its place in the queue for someone else.
        store_->release(claim->bag.id, actor, claim->lease.token, nowMs());
        throw;
      } catch (const VolumeMemoryError&) {
        store_->release(claim->bag.id, actor, claim->lease.token, nowMs());
        throw ApiError(507, ec::kBusy, "no memory is left for the next bag's volume (--max-volume-memory); retry shortly");
      } catch (const std::exception& e) {
        const std::string reason = rejectReason(std::string("the scan no longer loads: ") + e.what());
        store_->rejectBag(claim->bag.id, reason, systemActor(), nowMs());
        spdlog::warn("bag {} rejected at assignment: {}", claim->bag.id, reason);
        continue;
      }
      return json{{"bag", bagJson(claim->bag)},
                  {"volume", volumeIdFor(claim->bag.id)},
                  {"lease", {{"token", claim->lease.token}, {"expiresMs", claim->lease.expiresMs}}},
                  {"resumed", claim->resumed},
                  {"queues", countsJson(store_->queueCounts())}};
    }
    throw ApiError(503, ec::kBusy, "the next bags in the queue do not load; they were rejected, retry");
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::decide(BagId id, const Identity& caller, const protocol::DecisionRequest& request) {
  const screening::Verdict verdict =
      request.verdict == protocol::ScreeningVerdict::kClear ? screening::Verdict::kClear : screening::Verdict::kSuspect;
  try {
    const screening::DecisionOutcome out =
        store_->decide(id, storeActor(caller), request.leaseToken, verdict, storeMarks(request.marks), nowMs());
    // Decided here: the next eyes (level 2) load it again when they take it.
    unload(id);
    return json{{"decision", decisionJson(out.decision)}, {"bag", bagJson(out.bag)}};
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::renewLease(BagId id, const Identity& caller, const std::string& token) {
  try {
    const screening::Lease lease = store_->renewLease(id, storeActor(caller), token, settings_.leaseMs, nowMs());
    return json{{"bag", lease.bagId}, {"expiresMs", lease.expiresMs}};
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::audit(const screening::AuditFilter& filter) {
  try {
    const auto records = store_->listAudit(filter);
    json out = json::array();
    for (const auto& record : records) out.push_back(auditJson(record));
    const bool full = static_cast<int>(records.size()) >= filter.limit && !records.empty();
    return json{{"records", std::move(out)}, {"nextAfter", full ? json(records.back().seq) : json(nullptr)}};
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::screeners(TimeMs fromMs, TimeMs toMs) {
  try {
    json holdings = json::array();
    for (const auto& h : store_->listHoldings()) {
      holdings.push_back(json{{"user", h.holder.user},
                              {"role", screening::toString(h.holder.role)},
                              {"bag", h.bagId},
                              {"level", h.level},
                              {"assignedMs", h.holder.assignedMs},
                              {"leaseExpiresMs", h.holder.leaseExpiresMs}});
    }
    json figures = json::array();
    for (const auto& f : store_->screenerFigures(fromMs, toMs)) {
      figures.push_back(json{{"user", f.user},
                             {"level", f.level},
                             {"decisions", f.decisions},
                             {"clear", f.clear},
                             {"suspect", f.suspect},
                             {"totalDurationMs", f.totalDurationMs},
                             {"maxDurationMs", f.maxDurationMs}});
    }
    screening::DecisionFilter recent;
    recent.fromMs = fromMs;
    recent.toMs = toMs;
    recent.limit = screening::kMaxPageLimit;
    json decisions = json::array();
    for (const auto& d : store_->listDecisions(recent).decisions) decisions.push_back(decisionJson(d));
    return json{{"holdings", std::move(holdings)},
                {"figures", std::move(figures)},
                {"decisions", std::move(decisions)},
                {"queues", countsJson(store_->queueCounts())},
                {"fromMs", fromMs},
                {"toMs", toMs}};
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

json ScreeningService::bagHistory(BagId id) {
  try {
    const auto history = store_->bagHistory(id);
    if (!history) throw ApiError(404, screening::toString(StoreErrorCode::kUnknownBag), "no bag " + std::to_string(id));
    json decisions = json::array();
    for (const auto& d : history->decisions) decisions.push_back(decisionJson(d));
    json audit = json::array();
    for (const auto& r : history->audit) audit.push_back(auditJson(r));
    return json{{"bag", bagJson(history->bag)},
                {"decisions", std::move(decisions)},
                {"audit", std::move(audit)},
                {"auditTruncated", history->auditTruncated}};
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

void ScreeningService::appendAudit(const Identity& caller, std::optional<BagId> bag, const std::string& action,
                                   json payload) {
  try {
    store_->appendAudit(screening::AuditEntry{storeActor(caller), bag, action, std::move(payload)}, nowMs());
  } catch (const StoreError& e) {
    throwApi(e);
  }
}

}  // namespace unveil::session

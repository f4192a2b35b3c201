// The audit writer's queue and thread, the sign-in records and the verification of the store at start.
#include "session/audit_writer.h"

#include <spdlog/spdlog.h>

#include "screening/audit_chain.h"
#include "session/api_services.h"
#include "session/screening_settings.h"
#include "session/screening_terms.h"

namespace unveil::session {

using nlohmann::json;
using screening::BagId;
using screening::StoreError;
using screening::StoreErrorCode;

namespace {

// The actions of sign-in and sign-out records (recordAccess).
constexpr std::string_view kActionAccessSignIn = "access.sign_in";
constexpr std::string_view kActionAccessSignOut = "access.sign_out";
constexpr std::string_view kActionAccessDropped = "access.dropped";
// What a sign-in record keeps of text the client chose (a claimed name, a reason quoting it), as recordedText
// writes it: at most this many bytes.
constexpr std::size_t kMaxRecordedTextBytes = 256;

}  // namespace

std::string_view signInMethodName(SignInMethod method) {
  switch (method) {
    case SignInMethod::kToken:
      return "token";
    case SignInMethod::kLogin:
      return "login";
    case SignInMethod::kCookie:
      return "cookie";
    case SignInMethod::kProxy:
      return "proxy";
  }
  return "unknown";
}

AuditWriter::AuditWriter(screening::ScreeningStore& store, bool allowBrokenAudit)
    : store_(store), allowBrokenAudit_(allowBrokenAudit) {}

AuditWriter::~AuditWriter() { stop(); }

void AuditWriter::start() {
  if (thread_.joinable()) return;
  {
    std::lock_guard lock(mutex_);
    stopping_ = false;
  }
  thread_ = std::thread([this] { write(); });
}

void AuditWriter::stop() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  // The writer empties its queue before it ends: records handed over are not dropped by an orderly stop.
  if (thread_.joinable()) thread_.join();
}

void AuditWriter::recordLater(const Identity& caller, BagId bag, std::string action, json payload) {
  if (readOnly()) {
    spdlog::warn("audit: {} on bag {} by {} not recorded: the store is read-only", action, bag, caller.user);
    return;
  }
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [this] { return queue_.size() < ScreeningSettings::kMaxPendingAuditRecords || stopping_; });
  if (stopping_) {
    spdlog::warn("audit: {} on bag {} by {} arrived while the server stops; not recorded", action, bag, caller.user);
    return;
  }
  queue_.push_back(PendingRecord{storeActor(caller), bag, std::move(action), std::move(payload), false});
  ++queued_;
  changed_.notify_all();
}

void AuditWriter::flush() {
  std::unique_lock lock(mutex_);
  const std::uint64_t target = queued_;
  changed_.wait(lock, [&] { return written_ >= target || (stopping_ && queue_.empty()); });
}

void AuditWriter::write() {
  std::unique_lock lock(mutex_);
  for (;;) {
    changed_.wait(lock, [this] { return !queue_.empty() || stopping_ || accessDropped_ > 0; });
    if (accessDropped_ > 0 && accessPending_ == 0) {
      // The flood is over (no sign-in record waits): one record says how many went unrecorded.
      queue_.push_back(PendingRecord{
          systemActor(), std::nullopt, std::string(kActionAccessDropped), json{{"count", accessDropped_}}, false});
      ++queued_;
      accessDropped_ = 0;
    }
    if (queue_.empty()) return;
    PendingRecord record = std::move(queue_.front());
    queue_.pop_front();
    if (record.access) --accessPending_;
    changed_.notify_all();
    lock.unlock();
    try {
      store_.appendAudit(screening::AuditEntry{record.actor, record.bag, record.action, std::move(record.payload)},
                         screeningNowMs());
    } catch (const std::exception& e) {
      spdlog::warn("audit: {} on bag {} by {} not recorded: {}", record.action,
                   record.bag ? std::to_string(*record.bag) : std::string("-"), record.actor.user, e.what());
    }
    lock.lock();
    ++written_;
    changed_.notify_all();
  }
}

bool AuditWriter::recordAccess(const AccessEvent& event) {
  const bool signOut = event.kind == AccessEvent::Kind::kSignOut;
  try {
    json payload{{"source", recordedText(event.source, kMaxRecordedTextBytes)}};
    screening::Actor actor = systemActor();
    if (signOut) {
      if (!event.identity) return false;  // a sign-out that names no login's holder is no record
      actor = storeActor(*event.identity);
      payload["user"] = event.identity->user;
      payload["role"] = roleName(event.identity->role);
      payload["sessionsClosed"] = event.sessionsClosed;
    } else {
      payload["outcome"] = event.success ? "success" : "failure";
      payload["method"] = signInMethodName(event.method);
      if (!event.claimed.empty()) payload["claimed"] = recordedText(event.claimed, kMaxRecordedTextBytes);
      if (event.success && event.identity) {
        actor = storeActor(*event.identity);
        payload["user"] = event.identity->user;
        payload["role"] = roleName(event.identity->role);
      } else if (!event.success) {
        payload["reason"] =
            recordedText(event.reason.empty() ? std::string("not given") : event.reason, kMaxRecordedTextBytes);
      }
    }
    bool queued = false;
    std::string why;
    {
      std::lock_guard lock(mutex_);
      if (readOnly()) {
        why = "the store is read-only";
      } else if (stopping_) {
        why = "the server stops";
      } else if (accessPending_ >= ScreeningSettings::kMaxPendingAccessRecords ||
                 queue_.size() >= ScreeningSettings::kMaxPendingAuditRecords) {
        why = "too many sign-in records wait for the audit writer";
        ++accessDropped_;
      } else {
        queue_.push_back(PendingRecord{std::move(actor), std::nullopt,
                                       std::string(signOut ? kActionAccessSignOut : kActionAccessSignIn),
                                       std::move(payload), true});
        ++accessPending_;
        ++queued_;
        queued = true;
      }
    }
    changed_.notify_all();
    if (!queued) {
      // One line per kAccessDropLogInterval at most: a flood must not become a flood of log lines too.
      const auto now = std::chrono::steady_clock::now();
      std::lock_guard lock(accessLogMutex_);
      if (now - lastAccessDropLog_ >= kAccessDropLogInterval) {
        lastAccessDropLog_ = now;
        if (signOut) {
          spdlog::warn("audit: a sign-out (from {}) not recorded: {}", recordedText(event.source, kMaxRecordedTextBytes),
                       why);
        } else {
          spdlog::warn("audit: a sign-in ({}, {}, from {}) not recorded: {}", event.success ? "success" : "failure",
                       signInMethodName(event.method), recordedText(event.source, kMaxRecordedTextBytes), why);
        }
      }
    }
    return queued;
  } catch (const std::exception& e) {
    spdlog::warn("audit: a sign-in not recorded: {}", e.what());
    return false;
  }
}

void AuditWriter::verifyAtStart() {
  const auto started = std::chrono::steady_clock::now();
  const screening::AuditVerification v = store_.verifyAudit();
  AuditAtStart& a = atStart_;
  a.verified = v.ok;
  a.readOnly = !v.ok;
  a.reason = v.ok ? std::string() : v.reason;
  a.records = v.records;
  a.headSeq = v.headSeq;
  a.headHash = v.headHash;
  a.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (v.ok) {
    spdlog::info("audit trail verified in {:.2f} s: {} records (head {}:{}), {} bags, {} decisions, {} marks as the "
                 "chain says",
                 a.seconds, v.records, v.headSeq, v.headHash, v.bags, v.decisions, v.marks);
    return;
  }
  if (!allowBrokenAudit_) {
    throw StoreError(StoreErrorCode::kStoreCorrupt,
                     store_.describe() + ": the audit trail does not verify: " + v.reason +
                         ". `unveil audit verify` shows it; restore the store from a backup, or start with "
                         "--allow-broken-audit to open it read-only and look into it");
  }
  spdlog::error("AUDIT TRAIL BROKEN: {}: {}", store_.describe(), v.reason);
  spdlog::error("the screening store is open READ-ONLY (--allow-broken-audit): no scan is taken, no bag handed out "
                "or decided, nothing recorded, until the store is restored and the server restarted");
}

void AuditWriter::requireWritable() const {
  if (!readOnly()) return;
  throw ApiError(503, "store_read_only",
                 "the screening store is open read-only: its audit trail did not verify at start (" +
                     atStart_.reason + ")");
}

void AuditWriter::append(const Identity& caller, std::optional<BagId> bag, const std::string& action,
                         json payload) {
  requireWritable();
  try {
    store_.appendAudit(screening::AuditEntry{storeActor(caller), bag, action, std::move(payload)}, screeningNowMs());
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

json AuditWriter::head() {
  try {
    const screening::AuditHead head = store_.auditHead();
    json out{{"seq", head.seq}, {"hash", head.hash}, {"timeMs", nullptr}, {"time", nullptr}};
    if (head.timeMs) {
      out["timeMs"] = *head.timeMs;
      out["time"] = screening::formatUtcMs(*head.timeMs);
    }
    const AuditAtStart& a = atStart_;
    out["atStart"] = json{{"verified", a.verified}, {"readOnly", a.readOnly}, {"records", a.records},
                          {"headSeq", a.headSeq}, {"headHash", a.headHash}, {"seconds", a.seconds}};
    if (!a.verified) out["atStart"]["reason"] = a.reason;
    return out;
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

json AuditWriter::health() const { return json{{"verified", atStart_.verified}, {"readOnly", atStart_.readOnly}}; }

}  // namespace unveil::session

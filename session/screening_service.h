// Remote screening in the server, as the REST routes and sessions call it: the store and the parts that own its
// work (intake, residency, the audit writer, reports, replay), handing out bags and taking decisions.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include <nlohmann/json.hpp>

#include "protocol/screening_messages.h"
#include "screening/screening_store.h"
#include "session/access.h"
#include "session/api_services.h"
#include "session/audit_writer.h"
#include "session/bag_residency.h"
#include "session/bag_viewing.h"
#include "session/scanner_reports.h"
#include "session/screening_intake.h"
#include "session/screening_replay.h"
#include "session/screening_reports.h"
#include "session/screening_settings.h"
#include "session/screening_terms.h"

namespace unveil::session {

class Services;

class ScreeningService {
 public:
  // Opens the store (throws screening::StoreError with a message fit for the operator: a corrupt store is refused,
  // never recreated) and creates the upload folder.
  ScreeningService(ScreeningSettings settings, Services& services);
  ~ScreeningService();
  ScreeningService(const ScreeningService&) = delete;
  ScreeningService& operator=(const ScreeningService&) = delete;

  // The watcher thread: inbox listings and lease sweeps. stop() joins it; the destructor calls stop().
  void start();
  void stop();
  // The first step of the server's shutdown: no more inbox listings, prefetches or uploads (503 busy) from now on;
  // the watcher ends its round. A decode in progress is stopped by the server's DecodeCancellation (its
  // DecodeCancelled is never taken for the file's fault: no bag is rejected for it). Decisions go on until stop().
  void stopIntake();

  screening::ScreeningStore& store() { return *store_; }
  const ScreeningSettings& settings() const { return settings_; }
  static std::string volumeIdFor(screening::BagId id);
  std::size_t residentBags() const;

  // One listing of the inbox: files that stopped growing are loaded once and queued, or kept as rejected with
  // the loader's reason. Returns how many bags it added (queued or rejected).
  int scanInbox();
  std::uint64_t inboxListings() const { return intake_.inboxListings(); }

  // Every call below throws ApiError (the store's errors with their HTTP status, PROTOCOL.md section 6).
  // POST /api/v1/bags: the scan's bytes, its upload format name, and its metadata; or (uploadBagFiles) the files of
  // a multipart body. 201 with the bag, or 202 for scanners' reports that came without their scan.
  UploadReply uploadBag(std::string_view bytes, const std::string& format, const screening::BagMetadata& metadata,
                        const Identity& caller);
  UploadReply uploadBagFiles(const std::vector<UploadedFile>& files, const screening::BagMetadata& metadata,
                             const Identity& caller);
  // GET /api/v1/bags/{id}/alarms: the scanners' reports of the bag and their alarms with the answers, for the
  // screener holding it and supervisors (403 for anyone else).
  protocol::BagAlarmsReply bagAlarms(screening::BagId id, const Identity& caller);
  // POST /api/v1/bags/{id}/alarms and bag.alarm: the holder's answer to one alarm (its lease checked and renewed).
  // A decision needs every alarm answered, and none confirmed for a clear verdict (409 alarms_open,
  // alarm_confirmed).
  protocol::AlarmAnswerReply answerAlarm(screening::BagId id, const Identity& caller,
                                         const protocol::AlarmAnswerRequest& request,
                                         const std::optional<screening::Viewing>& viewing);
  // GET /api/v1/bags/{id}/tdr: the final decision on a DICOS bag as an operator Threat Detection Report.
  std::string operatorReport(screening::BagId id);
  // GET /api/v1/bags/{id}/tdr?type=machine: the server's own alarms on the bag as a MACHINE Threat Detection Report
  // (ApiError 409 no_machine_report before its candidate search was recorded).
  std::string machineReport(screening::BagId id);
  // GET /api/v1/bags: the counts per queue, and a page of bags (optionally of one status).
  nlohmann::json queueSummary(std::optional<screening::BagStatus> status, std::optional<screening::BagId> afterId,
                              int limit);
  // POST /api/v1/bags/next: the caller's bag (held already, or the next of the level), its volume resident, and
  // the lease; {"bag": null} when the queue is empty.
  protocol::NextBagReply nextBag(const Identity& caller, const protocol::NextBagRequest& request);
  // POST /api/v1/bags/{id}/decision. The token is the lease's (REST) or the session's. On a bag whose volume carries
  // a projected threat the decision is scored instead (a TIP hit: a suspect mark within the threat's sphere plus
  // Projection::kHitMarginMm) and answered with "tip" (what, where, hit) and "rescreen": true; the bag stays the
  // caller's, and the next bag.next gives it back without the threat, to be decided for real.
  // `viewing`: what the caller was shown of the bag (session::decideBag requires and passes it), kept in the
  // decision's audit record.
  protocol::DecisionReply decide(screening::BagId id, const Identity& caller, const protocol::DecisionRequest& request,
                                 const std::optional<screening::Viewing>& viewing = std::nullopt);
  // POST /api/v1/bags/{id}/lease: the lease extended by the lease time.
  protocol::LeaseRenewalReply renewLease(screening::BagId id, const Identity& caller, const std::string& token);
  // GET /api/v1/audit.
  nlohmann::json audit(const screening::AuditFilter& filter);
  // GET /api/v1/screeners: who holds which bag, and each screener's decisions in [fromMs, toMs).
  nlohmann::json screeners(screening::TimeMs fromMs, screening::TimeMs toMs);
  // GET /api/v1/bags/{id}: the bag, its decisions with marks, its audit records.
  nlohmann::json bagHistory(screening::BagId id);
  // GET /api/v1/stats: per screener in [fromMs, toMs): bags per hour, median and p90 time per bag, TIP hit rate
  // with its 95 % interval, false alarm rate, and how often the lens was used on TIP bags before a hit.
  nlohmann::json stats(screening::TimeMs fromMs, screening::TimeMs toMs);
  // The same as CSV, one line per screener.
  std::string statsCsv(screening::TimeMs fromMs, screening::TimeMs toMs);
  // GET /api/v1/bags/{id}/replay: the bag's still frames as the audit trail recorded them (of one user, or of all),
  // in order: seq, time, user, frame id, size, pixel hash; a record that cannot be read is listed with its error.
  nlohmann::json replayFrames(screening::BagId id, const std::optional<std::string>& user);
  // GET /api/v1/bags/{id}/replay/frame?seq=N: that still frame rendered again from the bag's scan (made resident
  // if it is not) through Services::render, as PNG, with the hash of the replayed pixels. The hashes match on the
  // backend that rendered the session (the CPU backend's frames are the same on every machine); a frame rendered
  // while a projected threat was in the volume matches only while it is.
  using ReplayedFrame = session::ReplayedFrame;
  ReplayedFrame replayFrame(screening::BagId id, std::int64_t seq, const CallContext& call);
  // Whether the caller may see a volume (Services' volume gate): a bag's volume is seen by the screener who holds
  // the bag and by supervisors (and administrators), by nobody else; other volumes by everyone.
  bool maySee(const Identity& caller, std::string_view volumeId) const;
  // The threats projected into volumes now resident (tests, the supervisor's view); never sent to screeners.
  std::size_t activeTips() const;
  // What REST callers were shown of each bag (POST /api/v1/render), for their decisions over REST.
  ShownBags& shownOverRest() { return shownOverRest_; }

  // A record of the caller's own (a session command and the view after it, a still frame's pixel hash).
  void appendAudit(const Identity& caller, std::optional<screening::BagId> bag, const std::string& action,
                   nlohmann::json payload);
  // The same, written in order by the service's audit writer, so that render workers and I/O threads never wait
  // for a commit; blocks only while kMaxPendingAuditRecords wait already. A record the store refuses is logged.
  void recordLater(const Identity& caller, screening::BagId bag, std::string action, nlohmann::json payload);
  // Returns once every record handed to recordLater or recordAccess before the call is written (or refused).
  void flushAudit();
  // A sign-in success or failure, appended to the audit chain as an access.sign_in record by the audit writer:
  // payload outcome ("success" or "failure"), method, source, user (the identity, on success), claimed (the token
  // id or claimed name, when given), reason (on failure). A success is recorded under the identity (its store
  // role), a failure under the server itself (user "unveil", role system). Never blocks and never throws: returns
  // false when the record was not queued (kMaxPendingAccessRecords waiting, the server stopping, a read-only
  // store), in which case it is counted and logged instead. A sign-out (AccessEvent::Kind::kSignOut) is an
  // access.sign_out record the same way.
  bool recordAccess(const AccessEvent& event);

  // What the verification at start found (ScreeningSettings::allowBrokenAudit).
  using AuditAtStart = session::AuditAtStart;
  const AuditAtStart& auditAtStart() const { return audit_.atStart(); }
  bool readOnly() const { return audit_.readOnly(); }
  // GET /api/v1/audit/head: the head as stored now (seq, hash, timeMs, time) and the start's verification.
  nlohmann::json auditHead();
  // The store's part of GET /api/v1/health, for anyone: {"verified": bool, "readOnly": bool}; the reason stays
  // in the log and in GET /api/v1/audit/head.
  nlohmann::json auditHealth() const;

 private:
  ShownBags shownOverRest_;
  // The watcher thread: inbox listings, lease sweeps and prefetch rounds.
  void run();
  // Wakes the watcher thread for a prefetch round (the queue's head moved or grew).
  void wantPrefetch();
  // The candidate search of the bag's resident volume (Services::candidates), waited for at most `wait`, recorded
  // as the bag's machine alarms once it is done (ScannerReports::attachMachine). True while it has not finished.
  bool settleMachineAlarms(screening::BagId id, std::chrono::milliseconds wait);

  ScreeningSettings settings_;
  Services& services_;
  std::unique_ptr<screening::ScreeningStore> store_;
  ScannerReports scannerReports_;
  // The parts, made in this order: intake checks its folders and finds the inbox that residency confines the
  // inbox's scans to; replay loads bags through residency. None knows the service or another part beyond that.
  ScreeningIntake intake_;
  BagResidency residency_;
  AuditWriter audit_;
  ScreeningReports reports_;
  ScreeningReplay replay_;

  std::mutex runMutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool prefetchWanted_ = false;
  std::thread thread_;
};

}  // namespace unveil::session

// Scanners' Threat Detection Reports (DICOS TDR) in remote screening: each report matched to the bag of its scan
// (a referenced SOP instance, or the same study), waiting a bounded time for a scan not yet in; its threat objects
// kept in the audit trail as the bag's alarms; the screener's answer to each; and a decided bag written back as an
// operator report. PROTOCOL.md section 6.10 and docs/tip.md ("DICOS") describe it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/screening_messages.h"
#include "render/assist/candidates.h"
#include "render/io/dicos.h"
#include "screening/screening_store.h"
#include "session/screening_settings.h"

namespace unveil::session {

// What the store keeps of a DICOS scan in its bag's metadata (extra "dicos"): the UIDs that match reports to it
// and the voxel grid their regions count in; UIDs that are not UIDs (digits and dots, at most 64) are left out.
nlohmann::json dicosScanJson(const DicosScanGeometry& scan);
// The scan of a bag whose metadata holds one.
std::optional<DicosScanGeometry> dicosScanOf(const screening::Bag& bag);

class ScannerReports {
 public:
  ScannerReports(const ScreeningSettings& settings, screening::ScreeningStore& store);

  // The DICOS files of a folder, told apart by their SOP class: CT images and Threat Detection Reports (at most
  // kMaxFolderFiles looked at).
  struct FolderFiles {
    std::vector<std::filesystem::path> images;
    std::vector<std::filesystem::path> reports;
  };
  static FolderFiles sortFolder(const std::filesystem::path& folder);
  // True for a file that is a DICOS Threat Detection Report (read up to its SOP class only).
  static bool isReport(const std::filesystem::path& file);

  // A DICOS scan became `bag`: it is indexed for the reports still to come, the reports waiting for it are
  // attached, and so are `beside` (the reports that came with it in its folder) when they are about it; one that
  // is about another scan is recorded as report.unmatched. `confineTo` bounds what the reads may open.
  void scanAdded(const screening::Bag& bag, const DicosScanGeometry& scan, const std::vector<std::filesystem::path>& beside,
                 const std::filesystem::path& confineTo, const screening::Actor& actor);

  // A report on its own (an inbox file, an upload): attached to the bag of its scan when that is known, else kept
  // waiting until reportWaitMs has passed. kFull: kMaxWaitingReports wait already and it is not taken. Throws
  // VolumeError when it is no readable report; `folder`, when set, is removed with the report once it is given up.
  enum class Arrival { kAttached, kWaiting, kFull };
  struct Receipt {
    Arrival arrival = Arrival::kWaiting;
    protocol::ReportReceiptMessage message;
  };
  Receipt reportArrived(const std::filesystem::path& path, const std::filesystem::path& confineTo,
                        const screening::Actor& actor, const std::optional<std::filesystem::path>& folder);
  // Waiting reports past their time are given up: a report.unmatched record each, their uploaded folders removed.
  // Returns how many.
  int expire(screening::TimeMs nowMs);
  // A report that is not taken (it does not read, or came with a scan it is not about): a report.unmatched record
  // saying why, and a log line.
  void giveUp(const std::filesystem::path& report, const ReportIdentity& identity, const screening::Actor& actor,
              const std::string& reason);
  // At start: the queued and assigned bags' scans are indexed (at most kMaxIndexedScans).
  void indexStore();
  std::size_t waitingReports() const;

  // The bag's reports and alarms, each with its latest answer, from the audit trail (StoreError).
  protocol::BagAlarmsReply alarms(screening::BagId bag);
  // The holder's answer to one alarm (the caller checked the lease), recorded as alarm.confirmed or
  // alarm.rejected with the bag's level and what was seen. ApiError 404 unknown_alarm.
  protocol::AlarmAnswerReply answer(const screening::Bag& bag, const screening::Actor& actor,
                                    const protocol::AlarmAnswerRequest& request,
                                    const std::optional<screening::Viewing>& viewing);
  // Refuses a verdict on a bag with an alarm unanswered (409 alarms_open), or a clear one on a bag with an alarm
  // confirmed (409 alarm_confirmed).
  void checkDecision(screening::BagId bag, screening::Verdict verdict);
  // The operator report of a decided DICOS bag (the bytes of a DICOS TDR file): its final verdict, each answered
  // alarm as its PTO with the machine's box, and the final decision's marks. ApiError 409 not_decided, not_dicos.
  std::string operatorReport(const screening::Bag& bag, const std::vector<screening::Decision>& decisions);

  // The server's own search of a bag (render/assist/candidates.h) as a machine report: the candidates scoring at
  // least alarmScore are alarms of the bag with source "machine", answered like a scanner's.
  struct MachineFindings {
    std::string algorithm;  // "unveil candidates <weights source>"
    std::string calibration;
    std::shared_ptr<const CandidateSearch> search;
    float alarmScore = 0.5f;
    Vec3i dims{0, 0, 0};  // the searched volume's grid: what the report's regions count in
    Vec3f spacingMm{0.f, 0.f, 0.f};
    // A threat projected into the searched volume (threat image projection, its sphere): the machine screens the
    // scan as it was scanned, so a candidate whose box meets the sphere is left out.
    std::optional<std::pair<Vec3f, float>> projectedSphereMm;
  };
  // Records the findings as an alarm.reported record (report source "machine") when they bring an alarm the bag has
  // not had from the machine (one keyed by the candidate's class and box: a volume searched again, made resident
  // again or at level 2, adds nothing), or when the machine never reported on the bag (a first search that found
  // nothing above the score is recorded too, with no alarm). Returns whether it appended a record.
  bool attachMachine(screening::BagId bag, const MachineFindings& findings, const screening::Actor& actor);
  // Whether the machine reported on the bag already.
  bool machineReported(screening::BagId bag);
  // The bag's machine alarms as a DICOS TDR of type MACHINE (PROTOCOL.md 6.10): each alarm a threat object with
  // its box and score, ALARM when there is one, else CLEAR. ApiError 409 no_machine_report.
  std::string machineReport(const screening::Bag& bag);

 private:
  struct Waiting {
    std::filesystem::path path;
    std::filesystem::path confineTo;
    std::optional<std::filesystem::path> folder;
    ReportIdentity identity;
    screening::Actor actor;
    screening::TimeMs arrivedMs = 0;
    screening::TimeMs untilMs = 0;
  };

  void index(screening::BagId bag, const DicosScanGeometry& scan);
  std::optional<screening::BagId> match(const ReportIdentity& report) const;
  // Reads the report against the bag's scan and appends its alarm.reported record (an unreadable report is
  // recorded with its error and no alarm); a report already attached to the bag (its SOP instance, or its file)
  // is not attached again. Returns false for that case.
  bool attach(screening::BagId bag, const DicosScanGeometry& scan, const std::filesystem::path& report,
              const std::filesystem::path& confineTo, const screening::Actor& actor);
  // The bag's alarm records, in order, at most kMaxAlarmRecords.
  std::vector<screening::AuditRecord> alarmRecords(screening::BagId bag);

  const ScreeningSettings& settings_;
  screening::ScreeningStore& store_;

  mutable std::mutex mutex_;
  std::map<std::string, screening::BagId> bySop_, byStudy_;
  std::deque<std::pair<std::string, screening::BagId>> indexed_;  // "s:" or "t:" + UID, oldest first
  std::vector<Waiting> waiting_;
  // One attach or answer at a time: a bag's alarm ids follow each other.
  std::mutex recordMutex_;
};

}  // namespace unveil::session

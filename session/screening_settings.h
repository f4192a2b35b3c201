// The screening service's settings (the serve flags of remote screening) and its fixed bounds.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

#include "render/io/upload_archive.h"
#include "screening/limits.h"
#include "screening/screening_store.h"

namespace unveil::session {

struct ScreeningSettings {
  static constexpr std::int64_t kDefaultLeaseMs = 120'000;
  static constexpr int kDefaultMaxResidentBags = 8;
  static constexpr int kMaxResidentBags = 1024;
  static constexpr int kDefaultPrefetchBags = 2;
  static constexpr std::chrono::milliseconds kDefaultInboxPoll{500};
  static constexpr int kDefaultInboxStableScans = 2;
  static constexpr std::size_t kMaxInboxEntriesPerScan = 10'000;
  // A name in the inbox is a bag's file only as printable UTF-8 of at most this many bytes; any other name (a
  // line break or another control character, bytes that are not UTF-8, a longer name) becomes a rejected bag
  // under its escaped name (protocol::escapeBytes), once, without its scan being read.
  static constexpr std::size_t kMaxInboxNameBytes = 200;
  // The escaped name kept for such a bag is cut to this many bytes (four for each byte of the longest name a
  // Linux file system holds); the inbox's own path may be at most kMaxInboxRootBytes long so that it fits the
  // store's bound on a bag's path.
  static constexpr std::size_t kMaxEscapedInboxNameBytes = 4 * 255;
  static constexpr std::size_t kMaxInboxRootBytes = screening::kMaxFilePathBytes - 1 - kMaxEscapedInboxNameBytes;
  static constexpr std::chrono::milliseconds kDefaultSweepInterval{1000};
  // Bags whose scan no longer loads (the file went away) are rejected and the next one taken, this many a claim.
  static constexpr int kMaxLoadAttemptsPerClaim = 8;
  // GET /api/v1/stats reads at most this many decisions and audit records of its period (beyond: "truncated"),
  // and looks up the level-2 verdict of at most this many bags decided at level 2 after the period.
  static constexpr std::size_t kMaxStatsDecisions = 100'000;
  // GET /api/v1/stats counts a clear verdict given after the bag was shown for less than this as a brief clear.
  static constexpr std::int64_t kBriefClearMs = 3000;
  static constexpr std::size_t kMaxStatsAuditRecords = 500'000;
  static constexpr int kMaxStatsBagLookups = 1000;
  // GET /api/v1/bags/{id}/replay lists at most this many still frames, reading at most this many of the bag's
  // audit records (beyond either: "truncated").
  static constexpr std::size_t kMaxReplayFrames = 2000;
  static constexpr std::size_t kMaxReplayAuditRecords = 100'000;
  // Session records waiting for the audit writer; beyond it the sessions producing them wait.
  static constexpr std::size_t kMaxPendingAuditRecords = 4096;

  // openStore's spec: "sqlite:PATH", a postgresql:// URL or a libpq conninfo.
  std::string storeSpec;
  // Where uploaded scans are kept (STATE_DIR/bags); created when missing.
  std::filesystem::path uploadDir;
  // The inbox folder watched for scans; empty: none.
  std::filesystem::path inboxDir;
  // How long a screener holds a bag without renewing (--lease-s).
  std::int64_t leaseMs = kDefaultLeaseMs;
  // Bags whose volume stays loaded at once (--max-resident-bags); a decided bag leaves at once, the others when a
  // new bag needs the room.
  int maxResidentBags = kDefaultMaxResidentBags;
  // The first queued level-1 bags made resident before anyone asks (--prefetch-bags), with the CPU's tables of their
  // default view (RenderBackend::prepareTables), so that the next screener's bag opens without waiting for its scan
  // or its tables; only into free room (one place stays free for a claim), never
  // evicting, never past the memory budget. 0 is off; at most maxResidentBags - 1.
  int prefetchBags = kDefaultPrefetchBags;
  // Bags whose prefetch failed (their claim loads them again and rejects them) are remembered, up to this many.
  static constexpr std::size_t kMaxPrefetchFailures = 10'000;
  // The inbox is listed this often; a file is taken once its size and time are unchanged for inboxStableScans
  // listings in a row (it has stopped growing).
  std::chrono::milliseconds inboxPoll = kDefaultInboxPoll;
  int inboxStableScans = kDefaultInboxStableScans;
  // Expired leases go back to the queue this often even when nobody claims.
  std::chrono::milliseconds sweepInterval = kDefaultSweepInterval;
  // Threat image projection (--tip-rate): the share of level-1 assignments whose volume gets a threat from the
  // library, placed by projectThreat (render/tip/projection.h); 0 is off. The bag in the store is unchanged.
  double tipRate = 0;
  // Seed of the draws (--tip-seed): which assignments get a threat, which threat, where. 0: from the clock.
  std::uint32_t tipSeed = 0;
  // The material scale of scans that carry none of their own (--material-scale, render/tip/material_calibration.h
  // parseMaterialScale: "air=V,organic=V,water=V,aluminium=V,steel=V" in the scans' own units): an operator's
  // NRRD, raw or NIfTI scans get TIP through it. Packed bags and DICOM/DICOS CT keep their own. Empty: none.
  std::string tipMaterialScale;
  // Threats tried, in a drawn order, before a bag is screened without one (each costs a placement search).
  static constexpr std::size_t kMaxTipThreatsTried = 3;
  screening::StoreOptions storeOptions;
  // At start the store's audit chain, its head and its tables are verified (ScreeningStore::verifyAudit); a store
  // that does not verify is refused, naming the first bad record or row. With allowBrokenAudit
  // (--allow-broken-audit) it is opened read-only instead: every change is refused (503 store_read_only), nothing
  // is written to the store, the first difference is logged as an error and /api/v1/health says so.
  bool allowBrokenAudit = false;
  // A scan whose content (its SHA-256, session/scan_content.h) is already a bag's that is not rejected is refused as
  // a copy: from the inbox it is kept as a rejected bag naming that bag, an upload gets 409 duplicate_bag. With
  // allowCopies (--allow-copies: drills that screen the same bags again) it is screened again, and bags keep no hash.
  bool allowCopies = false;
  // Scanners' Threat Detection Reports (session/scanner_reports.h). A report that comes without its scan waits
  // this long for it (--report-wait-s), then is given up (a report.unmatched record).
  static constexpr std::int64_t kDefaultReportWaitMs = 600'000;
  std::int64_t reportWaitMs = kDefaultReportWaitMs;
  // Reports waiting for their scans at once; beyond, an upload of one is refused (503) and an inbox file is left
  // for a later listing.
  static constexpr std::size_t kMaxWaitingReports = 256;
  // DICOS scans whose UIDs are kept to match the reports that come after them (the newest so many).
  static constexpr std::size_t kMaxIndexedScans = 10'000;
  // A bag's alarm records (its reports and the answers) read at most; beyond, no more answers are taken.
  static constexpr std::size_t kMaxAlarmRecords = 10'000;
  // Files of one folder looked at to tell a scan's images from its reports.
  static constexpr std::size_t kMaxFolderFiles = 10'000;
  // Uploads of several files, a zip archive or a multipart body (--upload-max-files, --upload-max-expanded-mb).
  UploadArchiveLimits uploadArchive;
  // Sign-in records (recordAccess) waiting for the audit writer; beyond it they are dropped and counted (an
  // access.dropped record says how many), so that a flood of failed sign-ins never blocks the transport nor
  // crowds out the session records.
  static constexpr std::size_t kMaxPendingAccessRecords = 1024;
};

}  // namespace unveil::session

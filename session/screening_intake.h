// Scans coming into the screening store: the inbox folder listed until each file stops growing (a folder of
// slices as one scan, a name that cannot be a bag's kept as a rejected bag), and uploads stored and checked (one
// file, or DICOM and DICOS files together as a zip or multipart body); scanners' reports handed to ScannerReports.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "render/io/upload_archive.h"
#include "screening/screening_store.h"
#include "session/access.h"
#include "session/scanner_reports.h"
#include "session/screening_settings.h"

namespace unveil::session {

class Services;

// An upload's answer: 201 with the bag, or 202 with the receipts of reports that came without their scan.
struct UploadReply {
  unsigned status = 201;
  nlohmann::json body;
};

class ScreeningIntake {
 public:
  // Creates the upload folder and checks the inbox (throws StoreError with a message fit for the operator).
  // `uploadQueued` is called after each upload that became a queued bag.
  ScreeningIntake(const ScreeningSettings& settings, screening::ScreeningStore& store, Services& services,
                  ScannerReports& reports, std::function<void()> uploadQueued);

  // The inbox, canonical; empty when none is watched.
  const std::filesystem::path& inboxRoot() const { return inboxRoot_; }

  // One listing of the inbox: files that stopped growing are loaded once and queued, or kept as rejected with
  // the loader's reason. Returns how many bags it added (queued or rejected).
  int scanInbox();
  // Listings of the inbox since the server started, the watcher's and any other (unveil_screening_inbox_listings_total:
  // an operator sees that the inbox is watched).
  std::uint64_t inboxListings() const { return inboxListings_.load(); }
  // POST /api/v1/bags: the scan's bytes, its upload format name (uploadFormatNames()), and its metadata (ApiError
  // for what is refused). A DICOS or DICOM file, or a zip of them, is kept as a folder of its own, as a series.
  UploadReply uploadBag(std::string_view bytes, const std::string& format, const screening::BagMetadata& metadata,
                        const Identity& caller);
  // POST /api/v1/bags as multipart/form-data: DICOM or DICOS files, kept together as one folder.
  UploadReply uploadBagFiles(const std::vector<UploadedFile>& files, const screening::BagMetadata& metadata,
                             const Identity& caller);
  // What a 415 lists: "nrrd, vdb, ..., dicos, dicom, zip".
  static std::string uploadFormatNames();
  // Uploads are refused (503 busy) from now on: the server is shutting down.
  void stop() { stopped_ = true; }

 private:
  struct InboxFile {
    std::uintmax_t size = 0;
    std::filesystem::file_time_type time;
    int stableScans = 0;
  };

  // A file or folder that stopped growing: its bag added (true), or its reports handed on (false).
  bool intake(const std::filesystem::path& path);
  // The reports of a DICOS scan's new bag attached; a store that fails meanwhile has the bag rejected (ApiError
  // 503, saying so), never screened without its scanner's alarms.
  void attachReports(const screening::Bag& bag, const DicosScanGeometry& scan,
                     const std::vector<std::filesystem::path>& reports, const std::filesystem::path& confineTo,
                     const screening::Actor& actor);
  // Reports alone in the inbox (a file, or a folder of reports only); false when they are not taken yet (too many
  // wait already).
  bool intakeReports(const std::vector<std::filesystem::path>& reports);
  // A folder upload: `write` fills the new folder; then reports alone wait or attach (202), a series becomes a bag.
  UploadReply uploadFolder(const std::function<void(const std::filesystem::path&)>& write,
                           const screening::BagMetadata& metadata, const Identity& caller);
  // Decodes the stored scan once and adds its bag, queued or rejected (the scan's reports attached to a queued
  // DICOS bag); the ApiError names what the client sent, never the server's file.
  UploadReply addUploaded(const std::filesystem::path& path, screening::NewBag bag, const Identity& caller,
                          const std::vector<std::filesystem::path>& reports, std::size_t bytes);
  // A scan whose name cannot be a bag's file: kept as rejected under `storedPath` (the inbox and the escaped
  // name), saying why and what to do.
  void rejectName(const std::filesystem::path& path, const std::string& storedPath, const std::string& problem);
  // A folder of DICOM or DICOS slices in the inbox, as one scan: its file count and sizes, its newest time; nullopt
  // for a folder without slices or with a file still being written (a name starting with a dot).
  std::optional<InboxFile> seriesFolderState(const std::filesystem::path& folder) const;

  const ScreeningSettings& settings_;
  screening::ScreeningStore& store_;
  Services& services_;
  ScannerReports& reports_;
  std::function<void()> uploadQueued_;
  std::filesystem::path inboxRoot_;  // canonical
  std::atomic<bool> stopped_{false};

  std::mutex inboxMutex_;  // one listing at a time
  std::atomic<std::uint64_t> inboxListings_{0};
  std::map<std::string, InboxFile> inboxSeen_;
  std::map<std::string, bool> inboxTaken_;  // files already in the store, while they stay in the inbox
};

}  // namespace unveil::session

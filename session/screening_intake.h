// Scans coming into the screening store: the inbox folder listed until each file stops growing (a folder of
// slices as one scan, a name that cannot be a bag's kept as a rejected bag), and uploads stored and checked.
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

#include <nlohmann/json.hpp>

#include "screening/screening_store.h"
#include "session/access.h"
#include "session/screening_settings.h"

namespace unveil::session {

class Services;

class ScreeningIntake {
 public:
  // Creates the upload folder and checks the inbox (throws StoreError with a message fit for the operator).
  // `uploadQueued` is called after each upload that became a queued bag.
  ScreeningIntake(const ScreeningSettings& settings, screening::ScreeningStore& store, Services& services,
                  std::function<void()> uploadQueued);

  // The inbox, canonical; empty when none is watched.
  const std::filesystem::path& inboxRoot() const { return inboxRoot_; }

  // One listing of the inbox: files that stopped growing are loaded once and queued, or kept as rejected with
  // the loader's reason. Returns how many bags it added (queued or rejected).
  int scanInbox();
  // POST /api/v1/bags: the scan's bytes, its upload format name, and its metadata (ApiError for what is refused).
  nlohmann::json uploadBag(std::string_view bytes, const std::string& format, const screening::BagMetadata& metadata,
                           const Identity& caller);
  // Uploads are refused (503 busy) from now on: the server is shutting down.
  void stop() { stopped_ = true; }

 private:
  struct InboxFile {
    std::uintmax_t size = 0;
    std::filesystem::file_time_type time;
    int stableScans = 0;
  };

  void intake(const std::filesystem::path& path);
  // A scan whose name cannot be a bag's file: kept as rejected under `storedPath` (the inbox and the escaped
  // name), saying why and what to do.
  void rejectName(const std::filesystem::path& path, const std::string& storedPath, const std::string& problem);
  // A folder of DICOM or DICOS slices in the inbox, as one scan: its file count and sizes, its newest time; nullopt
  // for a folder without slices or with a file still being written (a name starting with a dot).
  std::optional<InboxFile> seriesFolderState(const std::filesystem::path& folder) const;

  const ScreeningSettings& settings_;
  screening::ScreeningStore& store_;
  Services& services_;
  std::function<void()> uploadQueued_;
  std::filesystem::path inboxRoot_;  // canonical
  std::atomic<bool> stopped_{false};

  std::mutex inboxMutex_;  // one listing at a time
  std::map<std::string, InboxFile> inboxSeen_;
  std::map<std::string, bool> inboxTaken_;  // files already in the store, while they stay in the inbox
};

}  // namespace unveil::session

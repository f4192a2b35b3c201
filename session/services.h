// The REST services over the real volume registry, render service, metrics and sessions.
#pragma once

#include <atomic>
#include <filesystem>
#include <string>

#include "render/io/volume_loader.h"
#include "session/api_services.h"
#include "session/metrics.h"
#include "session/render_service.h"
#include "session/session_hub.h"
#include "session/volume_registry.h"

namespace unveil::session {

class CandidateCache;

// Upload formats: the name in ?format= and the file extension the loaders recognise it by.
struct UploadFormat {
  std::string_view name;
  std::string_view extension;
};
const std::vector<UploadFormat>& uploadFormats();
// A raw file and its JSON sidecar both look like the raw format; listings take the raw file and skip the sidecar.
bool isSidecarOfRaw(const std::filesystem::path& path);
// Writes all of `bytes` to `fd` (an upload being stored); false, with errno set, when a write fails.
bool writeAll(int fd, std::string_view bytes);

class Services final : public ApiServices {
 public:
  // dataDir may be empty (then loading by path is refused).
  Services(ServiceLimits limits, std::filesystem::path dataDir, VolumeRegistry& volumes, RenderService& render,
                 Metrics& metrics, SessionHub& sessions);

  const ServiceLimits& limits() const override { return limits_; }
  nlohmann::json health() override;
  // Each device group (a GPU, or the CPU): workers, sessions, resident volumes and memory.
  nlohmann::json devices();
  nlohmann::json listVolumes(const CallContext& call) override;
  nlohmann::json volumeDetails(const std::string& id, const CallContext& call) override;
  nlohmann::json loadVolume(const protocol::VolumeLoadRequest& request) override;
  nlohmann::json uploadVolume(std::string_view bytes, const std::string& format,
                              const std::optional<std::string>& id) override;
  void deleteVolume(const std::string& id) override;
  // Through the frame pipeline (session/frame_pipeline.h): prepared on a worker, refused beyond
  // limits().restRender.maxSamples, then rendered band by band (bands of at most limits().restBandSamples, each a
  // bulk turn on a worker, so that waiting session frames go first) and encoded on the calling thread; stopped at
  // its deadline or when the client goes.
  EncodedImage render(const protocol::RenderRequest& request, const CallContext& call) override;
  nlohmann::json pick(const protocol::PickRequest& request, const CallContext& call) override;
  std::string metricsText() override;

  // Registers a volume with the registry and every backend (startup, data directory scan, REST loads).
  // Throws ApiError (409 for a taken id with uniqueSuffix off, 507 when a backend cannot hold it).
  // `memory` is the load's reservation (from loadOptions); without one the volume's bytes are reserved here, and a
  // volume beyond what is left of the budget is refused (507).
  std::shared_ptr<VolumeRecord> registerVolume(const std::string& preferredId, Volume volume, bool uniqueSuffix,
                                               std::shared_ptr<VolumeMemory::Reservation> memory = nullptr);
  const VolumeMemory& volumeMemory() const { return memory_; }
  // Request bodies held in memory count against the volumes' budget (--max-volume-memory): null when the bytes do
  // not fit in what is left.
  std::shared_ptr<VolumeMemory::Reservation> reserveRequestBody(std::uint64_t bytes) { return memory_.tryReserve(bytes); }
  // Decodes `path`, confined to `confineTo`, as the server decodes every file it is given: in the decode child
  // (limits().decode) within what is left of the memory budget. The load's reservation lands in `reservation`
  // (pass it to registerVolume); throws VolumeError, VolumeMemoryError when the budget refuses it.
  Volume decodeFile(const std::filesystem::path& path, const std::filesystem::path& confineTo,
                    std::shared_ptr<VolumeMemory::Reservation>& reservation);
  // Builds, on this thread, the tables the volume's default view renders with (RenderService::prepareTables): for
  // a bag loaded ahead of its screener. False when no volume has the id.
  bool prepareTables(const std::string& volumeId);
  // Loads every volume file under dir (a bad file is logged and skipped). Returns how many were added.
  int loadDirectory(const std::filesystem::path& dir);
  VolumeRegistry& volumes() { return volumes_; }
  // Whether a caller may see a volume (REST calls, sessions opening one); without a gate every volume is seen.
  // Set once, before the server serves (the screening service: a bag's volume is its holder's and supervisors').
  using VolumeGate = std::function<bool(const Identity& caller, const std::string& volumeId)>;
  void setVolumeGate(VolumeGate gate) { volumeGate_ = std::move(gate); }
  bool maySee(const Identity& caller, const std::string& volumeId) const {
    return !volumeGate_ || volumeGate_(caller, volumeId);
  }
  // The candidate search (session/bag_candidates.h) of every volume registered from now on, dropped with it. Set
  // once, before the server registers its volumes; null: no search.
  void setCandidates(CandidateCache* candidates) { candidates_ = candidates; }
  CandidateCache* candidates() const { return candidates_; }

 private:
  // Counts a render or pick for the busy limit; 503 beyond it.
  class BusyGuard;
  // The volume, or 404 unknown_volume: also for one the caller may not see, so that its existence stays hidden.
  VolumeHandle requireVolume(const std::string& id, const CallContext& call) const;
  // Options for a load confined to `confineTo` within what is left of the memory budget; the load's reservation
  // lands in `reservation`.
  LoadOptions loadOptions(const std::filesystem::path& confineTo,
                          std::shared_ptr<VolumeMemory::Reservation>& reservation);
  // A load that failed, as the API's error: 507 when the memory budget refused it, else 400 invalid_volume.
  [[noreturn]] static void throwLoadError(const std::exception& e, const std::string& message, std::string field);
  std::filesystem::path resolveDataPath(const std::string& relative) const;

  ServiceLimits limits_;
  std::filesystem::path dataDir_;
  VolumeRegistry& volumes_;
  RenderService& render_;
  Metrics& metrics_;
  SessionHub& sessions_;
  VolumeMemory memory_;
  std::atomic<int> restInFlight_{0};
  VolumeGate volumeGate_;
  CandidateCache* candidates_ = nullptr;
};

nlohmann::json volumeSummaryJson(const VolumeRecord& record);
nlohmann::json volumeDetailsJson(const VolumeRecord& record);

}  // namespace unveil::session

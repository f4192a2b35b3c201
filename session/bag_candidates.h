// The candidates of every loaded volume that has a material calibration (render/assist/candidates.h): searched once
// per volume, on the cache's own thread, as the volume is registered (a file loaded, a bag made resident), never
// on a render worker; kept while the volume is, shared by every session that tours them.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"
#include "render/assist/candidates.h"
#include "render/tip/material_calibration.h"
#include "session/volume_registry.h"

namespace unveil::session {

// The search as serve sets it: its budget per volume (--candidate-budget-ms), the score's weights
// (--candidate-weights FILE) and the machine alarm threshold (--candidate-alarm-score); PROTOCOL.md 6.9.
struct CandidateCacheSettings {
  static constexpr double kMinBudgetMs = 10.0;
  static constexpr double kMaxBudgetMs = 600'000.0;
  // A weights file (`unveil assist fit` writes one) is read whole; a larger file is not one.
  static constexpr std::size_t kMaxWeightsFileBytes = 64 * 1024;
  // Searches run one at a time and the one a session waits for goes next: a waiter allows for the search under way,
  // its own, and this much more (the queue's hand-over, a loaded machine's scheduling).
  static constexpr double kWaitSlackMs = 250.0;

  CandidateSettings search;
  std::string weightsSource = "built-in";  // the weights file, as the log names it
  // --machine-alarms: a screening bag's candidates at or above search.alarmScore are alarms of the bag (PROTOCOL.md
  // 6.10). Off, the candidates serve the tour only and no decision waits for them.
  bool machineAlarms = false;

  // How long lens.candidates, lens.candidate and bag.candidate wait for a volume's search: twice the budget plus
  // kWaitSlackMs. Past it they answer candidates_pending.
  std::chrono::milliseconds waitBound() const;
};

// Reads a weights file (--candidate-weights): at most kMaxWeightsFileBytes of JSON, parseCandidateWeights' form.
// Throws std::runtime_error naming the option, the file and what is wrong with it.
CandidateWeights readCandidateWeightsFile(const std::filesystem::path& file,
                                          std::string_view option = "--candidate-weights");
// A weights setting: a set's name (namedCandidateWeights: "built-in", "hand-chosen") or else a weights file, read
// as readCandidateWeightsFile does ("./built-in" for a file of that name).
CandidateWeights candidateWeightsSetting(const std::string& nameOrFile, std::string_view option = "--candidate-weights");

// What the cache knows of one volume's candidates.
struct CandidateAnswer {
  enum class Status {
    kReady,          // `search` holds them (an empty list: the search found nothing)
    kPending,        // queued or running
    kNoCalibration,  // `whyNot` says what the volume lacks and how to give it a calibration
    kFailed,         // the search stopped with an error (`whyNot`)
    kUnknownVolume,  // never registered here, or gone
  };
  Status status = Status::kUnknownVolume;
  std::shared_ptr<const CandidateSearch> search;
  std::string calibrationSource;  // MaterialCalibration::source() of a calibrated volume
  std::string whyNot;
  // The searched volume's grid (a known volume): what a machine report's regions count in.
  Vec3i dims{0, 0, 0};
  Vec3f spacingMm{0.f, 0.f, 0.f};
};

class CandidateCache {
 public:
  // `materialProfile`: serve's --material-scale (parseMaterialScale's text; empty: none), the calibration of scans
  // whose files carry none (threat image projection takes it the same way: the scan's own calibration first, then
  // the profile). Throws TipError for a malformed one.
  CandidateCache(CandidateCacheSettings settings, std::string_view materialProfile = {});
  ~CandidateCache();
  CandidateCache(const CandidateCache&) = delete;
  CandidateCache& operator=(const CandidateCache&) = delete;

  // A volume was registered: its search is queued (a volume without calibration is kept as such). A volume
  // registered again under the same id replaces the earlier one's candidates.
  void volumeAdded(VolumeHandle volume);
  // The volume went: its candidates go, and its search, queued or under way (a search under way keeps the volume's
  // memory until it stops, within the budget).
  void volumeRemoved(const std::string& id);
  // Never waits. A search still queued moves to the head of the queue: someone wants it now.
  CandidateAnswer find(const std::string& id);
  // Waits until the volume's search is done, at most `timeout` (then kPending).
  CandidateAnswer wait(const std::string& id, std::chrono::milliseconds timeout);
  // Ends the search thread (after the search under way); volumes added later are not searched.
  void stop();

  const CandidateCacheSettings& settings() const { return settings_; }
  std::uint64_t searchesRun() const;

 private:
  struct Entry {
    VolumeHandle volume;
    std::optional<MaterialCalibration> calibration;
    std::string whyNot;
    bool failed = false;
    std::shared_ptr<const CandidateSearch> search;
  };
  void run();
  CandidateAnswer answerLocked(const std::string& id) const;

  const CandidateCacheSettings settings_;
  const std::optional<MaterialScale> profile_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::map<std::string, Entry> entries_;
  std::deque<std::string> queue_;  // ids whose search waits, the next first
  bool stopping_ = false;
  std::uint64_t searchesRun_ = 0;
  std::thread thread_;
};

// A candidate as the wire shows it (lens.candidates, lens.candidate).
protocol::CandidateDescription toProtocol(const Candidate& candidate);
// The mark bag.candidate "marked" gives the client for the decision: at the candidate's anchor, labelled liquid for
// a liquid, ied for wires beside a power source or a dense organic mass, other for the rest, with a note naming it
// ("candidate 2 (metal)"), which the screener may change before deciding.
protocol::ScreeningMark candidateMark(const Candidate& candidate);

}  // namespace unveil::session

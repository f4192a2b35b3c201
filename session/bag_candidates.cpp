// The candidate cache: one search thread, the queue of volumes waiting for it, and the answers sessions wait on.
#include "session/bag_candidates.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <utility>

#include <spdlog/spdlog.h>

namespace unveil::session {

std::chrono::milliseconds CandidateCacheSettings::waitBound() const {
  return std::chrono::milliseconds(static_cast<std::int64_t>(2.0 * search.budgetMs + kWaitSlackMs));
}

CandidateWeights readCandidateWeightsFile(const std::filesystem::path& file, std::string_view option) {
  const std::string named = std::string(option) + " " + file.string() + ": ";
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(named + "cannot be read");
  std::string text;
  text.resize(CandidateCacheSettings::kMaxWeightsFileBytes + 1);
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (text.size() > CandidateCacheSettings::kMaxWeightsFileBytes) {
    throw std::runtime_error(named + "larger than " + std::to_string(CandidateCacheSettings::kMaxWeightsFileBytes) +
                             " bytes, which no weights file is");
  }
  try {
    return parseCandidateWeights(text);
  } catch (const std::exception& e) {
    throw std::runtime_error(named + e.what());
  }
}

CandidateWeights candidateWeightsSetting(const std::string& nameOrFile, std::string_view option) {
  if (const auto named = namedCandidateWeights(nameOrFile)) return *named;
  return readCandidateWeightsFile(nameOrFile, option);
}

namespace {

std::optional<MaterialScale> profileOf(std::string_view text) {
  if (text.empty()) return std::nullopt;
  return parseMaterialScale(text);
}

}  // namespace

CandidateCache::CandidateCache(CandidateCacheSettings settings, std::string_view materialProfile)
    : settings_(std::move(settings)), profile_(profileOf(materialProfile)), thread_([this] { run(); }) {}

CandidateCache::~CandidateCache() { stop(); }

void CandidateCache::stop() {
  {
    const std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void CandidateCache::volumeAdded(VolumeHandle volume) {
  if (!volume) return;
  Entry entry;
  entry.volume = volume;
  // As threat image projection takes it (BagResidency::calibrationOf): the scan's own, else the profile.
  const Volume& v = volume->loaded.volume;
  std::string whyNot;
  if (auto own = calibrationFromProvenance(v, &whyNot)) {
    entry.calibration = std::move(*own);
  } else if (profile_) {
    try {
      entry.calibration = calibrationFor(v, profile_);
    } catch (const TipError& e) {
      entry.whyNot = e.what();
    }
  } else {
    entry.whyNot = "volume " + volume->id + " has no material calibration (" + whyNot +
                   "); give serve one with --material-scale air=...,organic=...,water=...,aluminium=...,steel=... "
                   "in the scan's own values";
  }
  const bool search = entry.calibration.has_value();
  {
    const std::lock_guard lock(mutex_);
    const std::string id = volume->id;
    entries_[id] = std::move(entry);
    std::erase(queue_, id);
    if (search && !stopping_) queue_.push_back(id);
  }
  changed_.notify_all();
}

void CandidateCache::volumeRemoved(const std::string& id) {
  {
    const std::lock_guard lock(mutex_);
    entries_.erase(id);
    std::erase(queue_, id);
  }
  changed_.notify_all();
}

CandidateAnswer CandidateCache::answerLocked(const std::string& id) const {
  CandidateAnswer answer;
  const auto it = entries_.find(id);
  if (it == entries_.end()) return answer;
  const Entry& entry = it->second;
  if (entry.volume) {
    answer.dims = entry.volume->loaded.volume.dims();
    answer.spacingMm = entry.volume->loaded.volume.spacingMm();
  }
  if (entry.calibration) answer.calibrationSource = entry.calibration->source();
  if (!entry.calibration) {
    answer.status = CandidateAnswer::Status::kNoCalibration;
    answer.whyNot = entry.whyNot;
  } else if (entry.failed) {
    answer.status = CandidateAnswer::Status::kFailed;
    answer.whyNot = entry.whyNot;
  } else if (entry.search) {
    answer.status = CandidateAnswer::Status::kReady;
    answer.search = entry.search;
  } else {
    answer.status = CandidateAnswer::Status::kPending;
  }
  return answer;
}

CandidateAnswer CandidateCache::find(const std::string& id) {
  const std::lock_guard lock(mutex_);
  CandidateAnswer answer = answerLocked(id);
  if (answer.status == CandidateAnswer::Status::kPending) {
    const auto at = std::find(queue_.begin(), queue_.end(), id);
    if (at != queue_.end() && at != queue_.begin()) {
      queue_.erase(at);
      queue_.push_front(id);
    }
  }
  return answer;
}

CandidateAnswer CandidateCache::wait(const std::string& id, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  CandidateAnswer answer = find(id);
  std::unique_lock lock(mutex_);
  while (true) {
    answer = answerLocked(id);
    if (answer.status != CandidateAnswer::Status::kPending) return answer;
    if (changed_.wait_until(lock, deadline) == std::cv_status::timeout) return answerLocked(id);
  }
}

std::uint64_t CandidateCache::searchesRun() const {
  const std::lock_guard lock(mutex_);
  return searchesRun_;
}

void CandidateCache::run() {
  std::unique_lock lock(mutex_);
  while (true) {
    changed_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (stopping_) return;
    const std::string id = queue_.front();
    queue_.pop_front();
    const auto it = entries_.find(id);
    if (it == entries_.end() || !it->second.calibration) continue;
    // The volume and its calibration travel with the search: the entry may go (or be replaced) meanwhile.
    const VolumeHandle volume = it->second.volume;
    const MaterialCalibration calibration = *it->second.calibration;
    lock.unlock();
    std::shared_ptr<const CandidateSearch> found;
    std::string failure;
    try {
      found = std::make_shared<const CandidateSearch>(
          findCandidates(volume->loaded.volume, calibration, settings_.search));
    } catch (const std::exception& e) {
      failure = e.what();
    }
    if (found) {
      spdlog::info("volume {}: {} candidate(s) in {:.1f} ms{} ({})", id, found->candidates.size(), found->elapsedMs,
                   found->budgetExceeded ? ", stopped at the budget" : "", calibration.source());
    } else {
      spdlog::warn("volume {}: the candidate search failed: {}", id, failure);
    }
    lock.lock();
    ++searchesRun_;
    const auto now = entries_.find(id);
    if (now != entries_.end() && now->second.volume == volume) {
      if (found) {
        now->second.search = std::move(found);
      } else {
        now->second.failed = true;
        now->second.whyNot = "the candidate search of volume " + id + " failed: " + failure;
      }
    }
    changed_.notify_all();
  }
}

namespace {

// A figure the wire can carry: a search's non-finite or negative length reads as 0.
double figure(float v) { return std::isfinite(v) && v > 0.f ? static_cast<double>(v) : 0.0; }
double coordinate(float v) { return std::isfinite(v) ? static_cast<double>(v) : 0.0; }

}  // namespace

protocol::CandidateDescription toProtocol(const Candidate& c) {
  auto vec = [](Vec3f v) { return protocol::Vec3{coordinate(v.x), coordinate(v.y), coordinate(v.z)}; };
  protocol::CandidateDescription d;
  d.index = c.id;
  d.materialClass = candidateClassName(c.materialClass);
  d.score = std::isfinite(c.score) ? std::clamp(static_cast<double>(c.score), 0.0, 1.0) : 0.0;
  d.centerMm = vec(c.centerMm);
  d.anchorMm = vec(c.anchorMm);
  d.radiusMm = figure(c.radiusMm);
  for (std::size_t i = 0; i < c.outlineMm.size(); ++i) d.outlineMm[i] = vec(c.outlineMm[i]);
  d.lengthMm = figure(c.features.lengthMm);
  d.thicknessMm = figure(c.features.thicknessMm);
  d.massG = figure(c.features.massG);
  d.volumeCm3 = figure(c.features.volumeCm3);
  d.elongation = figure(c.features.elongation);
  d.wiresAndPower = c.features.wiresAndPower;
  d.why = c.why.substr(0, protocol::kMaxCandidateWhyBytes);
  return d;
}

protocol::ScreeningMark candidateMark(const Candidate& c) {
  protocol::ScreeningMark mark;
  mark.pointMm = {c.anchorMm.x, c.anchorMm.y, c.anchorMm.z};
  if (c.materialClass == CandidateClass::kLiquid) {
    mark.label = protocol::MarkLabel::kLiquid;
  } else if (c.features.wiresAndPower || c.materialClass == CandidateClass::kDenseOrganic) {
    mark.label = protocol::MarkLabel::kIed;
  } else {
    mark.label = protocol::MarkLabel::kOther;
  }
  mark.note = "candidate " + std::to_string(c.id) + " (" + candidateClassName(c.materialClass) + ")";
  return mark;
}

}  // namespace unveil::session

// The tallies of frames shown of a bag, for a decision's record.
#include "session/bag_viewing.h"

#include <algorithm>

namespace unveil::session {

void ViewingTally::frame(bool lensOpen, std::int64_t nowMs) {
  if (stoppedMs_ != 0) return;
  if (frames_ == 0) firstMs_ = nowMs;
  ++frames_;
  if (lensOpen) ++lensFrames_;
}

screening::Viewing ViewingTally::at(std::int64_t nowMs) const {
  const std::int64_t endMs = stoppedMs_ != 0 ? std::min(nowMs, stoppedMs_) : nowMs;
  return screening::Viewing{frames_, lensFrames_, frames_ > 0 ? std::max<std::int64_t>(0, endMs - firstMs_) : 0};
}

void ViewingTally::stop(std::int64_t nowMs) {
  if (stoppedMs_ == 0) stoppedMs_ = std::max<std::int64_t>(nowMs, 1);
}

void ShownBags::stop(std::int64_t bagId, const std::string& user, std::int64_t nowMs) {
  std::lock_guard lock(mutex_);
  if (const auto it = tallies_.find(std::make_pair(bagId, user)); it != tallies_.end()) it->second.stop(nowMs);
}

void ShownBags::frame(std::int64_t bagId, const std::string& user, bool lensOpen, std::int64_t nowMs) {
  std::lock_guard lock(mutex_);
  auto key = std::make_pair(bagId, user);
  auto it = tallies_.find(key);
  if (it == tallies_.end()) {
    while (tallies_.size() >= kMaxTallies && !order_.empty()) {
      tallies_.erase(order_.front());
      order_.pop_front();
    }
    it = tallies_.emplace(key, ViewingTally{}).first;
    order_.push_back(std::move(key));
  }
  it->second.frame(lensOpen, nowMs);
}

std::optional<screening::Viewing> ShownBags::shownTo(std::int64_t bagId, const std::string& user,
                                                     std::int64_t nowMs) const {
  std::lock_guard lock(mutex_);
  const auto it = tallies_.find(std::make_pair(bagId, user));
  if (it == tallies_.end()) return std::nullopt;
  return it->second.at(nowMs);
}

void ShownBags::forget(std::int64_t bagId) {
  std::lock_guard lock(mutex_);
  for (auto it = tallies_.lower_bound(std::make_pair(bagId, std::string()));
       it != tallies_.end() && it->first.first == bagId;) {
    it = tallies_.erase(it);
  }
  std::erase_if(order_, [bagId](const auto& key) { return key.first == bagId; });
}

}  // namespace unveil::session

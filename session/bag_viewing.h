// What a decider was shown of a bag before deciding: a tally of its frames, kept by a session or for REST callers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <utility>

#include "screening/types.h"

namespace unveil::session {

// What a decider was shown of one bag, counted as its frames are delivered: a session's own, or a REST caller's.
class ViewingTally {
 public:
  // A frame of the bag's volume was delivered at nowMs (not counted once stopped).
  void frame(bool lensOpen, std::int64_t nowMs);
  bool seen() const { return frames_ > 0; }
  // The tally as a decision at nowMs records it.
  screening::Viewing at(std::int64_t nowMs) const;
  // The bag's time ends at nowMs (a decision scored on a projected threat): later frames and time do not count.
  void stop(std::int64_t nowMs);

 private:
  std::int64_t frames_ = 0;
  std::int64_t lensFrames_ = 0;
  std::int64_t firstMs_ = 0;
  std::int64_t stoppedMs_ = 0;  // 0: running
};

// What each REST caller was shown of each bag (POST /api/v1/render of a bag's volume), for their decisions over
// REST; thread-safe. At most kMaxTallies (bag, user) pairs are kept, the oldest dropped first (its decider must
// render the bag again).
class ShownBags {
 public:
  static constexpr std::size_t kMaxTallies = 10'000;
  void frame(std::int64_t bagId, const std::string& user, bool lensOpen, std::int64_t nowMs);
  std::optional<screening::Viewing> shownTo(std::int64_t bagId, const std::string& user, std::int64_t nowMs) const;
  // The user's decision on the bag was scored on a projected threat: their tally stops (ViewingTally::stop).
  void stop(std::int64_t bagId, const std::string& user, std::int64_t nowMs);
  // The bag was decided or went back to the queue: its tallies go.
  void forget(std::int64_t bagId);

 private:
  mutable std::mutex mutex_;
  std::map<std::pair<std::int64_t, std::string>, ViewingTally> tallies_;
  std::deque<std::pair<std::int64_t, std::string>> order_;  // first frame first
};

}  // namespace unveil::session

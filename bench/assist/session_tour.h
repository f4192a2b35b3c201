// The lens tour as the server runs it: a session (session/session_controller.h) on the bag, its candidates from the
// server's cache (session/bag_candidates.h), lens.candidate on the threat's candidate from the default view, then a
// camera orbit; the still frames' views, lens resolved, measured with tour_share.h.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/assist/tour_share.h"
#include "render/assist/candidates.h"
#include "render/tip/projection.h"
#include "render/view/render_view.h"
#include "render/volume/loaded_volume.h"
#include "session/bag_candidates.h"
#include "session/session_controller.h"

namespace unveil::assist_bench {

struct SessionTourSettings {
  static constexpr float kOrbitYawDegrees = 20.f;
  // How long the bench waits for the session cache's search of one bag.
  static constexpr int kSearchWaitS = 120;
};

// A session on one volume stepped on its own clock until it has nothing more to do: commands in, replies, the
// state and the still frames' views out (no sockets, no rendering).
class SessionDriver {
 public:
  SessionDriver(std::shared_ptr<session::VolumeRecord> volume, session::CandidateCache* cache);
  std::uint64_t send(nlohmann::json command);
  // Steps until the session waits for nothing; false when it never settles.
  bool settle();
  std::optional<nlohmann::json> replyTo(std::uint64_t id) const;
  const nlohmann::json& state() const { return state_; }
  const std::optional<RenderView>& still() const { return still_; }
  void forgetStill() { still_.reset(); }
  // The session's clock: it moves on only as the session asks to be woken (animations, the still frame's delay).
  session::Clock::time_point now() const { return now_; }
  int framesPlanned() const { return frames_; }

 private:
  std::shared_ptr<session::VolumeRecord> volume_;
  session::SessionController controller_;
  session::Clock::time_point now_ = session::Clock::now();
  std::uint64_t id_ = 0;
  int frames_ = 0;
  nlohmann::json state_;
  std::optional<RenderView> still_;
  std::vector<nlohmann::json> replies_;
};

// The server's candidate cache on one volume record, its search waited for (SessionTourSettings::kSearchWaitS).
struct TourCandidates {
  std::unique_ptr<session::CandidateCache> cache;
  std::shared_ptr<const CandidateSearch> search;  // null: it did not finish
};
TourCandidates searchTourCandidates(const std::shared_ptr<session::VolumeRecord>& record, const CandidateWeights& weights);

struct SessionTour {
  int index = 0;  // the candidate the tour opened (1-based in the session's list); 0: the threat is none of them
  int count = 0;  // candidates in the session's list
  TourShare atDefault, afterOrbit;
  std::string error;  // the session refused or the search did not finish
};

// `with` is the bag with its threat (moved into the session's volume record), `without` the same bag without it,
// `threat` the projection; `isThreat` tells the threat's candidates. The session opens at `view`'s size, takes its
// camera, transfer function and shading, then tours.
SessionTour measureSessionTour(RenderBackend& backend, Volume with, const LoadedVolume& without, const Projection& threat,
                               const RenderView& view, const CandidateWeights& weights,
                               const std::function<bool(const Candidate&)>& isThreat, int threads);

}  // namespace unveil::assist_bench

// The lens tour as the server runs it: a session (session/session_controller.h) on the bag, its candidates from the
// server's cache (session/bag_candidates.h), lens.candidate on the threat's candidate from the default view, then a
// camera orbit; the still frames' views, lens resolved, measured with tour_share.h.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "bench/assist/tour_share.h"
#include "render/assist/candidates.h"
#include "render/tip/projection.h"
#include "render/view/render_view.h"
#include "render/volume/loaded_volume.h"

namespace unveil::assist_bench {

struct SessionTourSettings {
  static constexpr float kOrbitYawDegrees = 20.f;
  // How long the bench waits for the session cache's search of one bag.
  static constexpr int kSearchWaitS = 120;
};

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

// The server's lens tour driven without sockets: commands in, still frames' views out.
#include "bench/assist/session_tour.h"

#include <algorithm>
#include <chrono>
#include <optional>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/session_messages.h"
#include "session/bag_candidates.h"
#include "session/session_controller.h"
#include "session/volume_registry.h"

namespace unveil::assist_bench {

namespace {

using nlohmann::json;

json vec(Vec3f v) { return json::array({v.x, v.y, v.z}); }

}  // namespace

SessionDriver::SessionDriver(std::shared_ptr<session::VolumeRecord> volume, session::CandidateCache* cache)
    : volume_(std::move(volume)),
      controller_([this](const std::string& id) { return id == volume_->id ? volume_ : nullptr; },
                  protocol::ProtocolLimits{}, session::SessionTiming{}) {
  controller_.useCandidates(cache);
}

std::uint64_t SessionDriver::send(json command) {
  const std::uint64_t id = ++id_;
  command["id"] = id;
  controller_.enqueue(protocol::parseSessionCommandText(command.dump(), protocol::ProtocolLimits{}), now_);
  return id;
}

bool SessionDriver::settle() {
  constexpr int kMaxSteps = 20000;
  for (int i = 0; i < kMaxSteps; ++i) {
    session::StepOutput out = controller_.step(now_);
    if (out.state) state_ = json::parse(*out.state);
    if (out.frame) {
      ++frames_;
      if ((out.frame->flags & protocol::FrameHeader::kStill) != 0) still_ = out.frame->view;
    }
    for (const auto& r : out.replies) replies_.push_back(json::parse(r));
    if (!out.wakeAt) return true;
    now_ = std::max(now_, *out.wakeAt);
  }
  return false;
}

std::optional<json> SessionDriver::replyTo(std::uint64_t id) const {
  for (auto it = replies_.rbegin(); it != replies_.rend(); ++it) {
    if (it->contains("id") && (*it)["id"] == id) return *it;
  }
  return std::nullopt;
}

TourCandidates searchTourCandidates(const std::shared_ptr<session::VolumeRecord>& record, const CandidateWeights& weights) {
  session::CandidateCacheSettings cacheSettings;
  cacheSettings.search.weights = weights;
  cacheSettings.weightsSource = "the bench's";
  TourCandidates out;
  out.cache = std::make_unique<session::CandidateCache>(cacheSettings);
  out.cache->volumeAdded(record);
  out.search = out.cache->wait(record->id, std::chrono::seconds(SessionTourSettings::kSearchWaitS)).search;
  return out;
}

SessionTour measureSessionTour(RenderBackend& backend, Volume with, const LoadedVolume& without, const Projection& threat,
                               const RenderView& view, const CandidateWeights& weights,
                               const std::function<bool(const Candidate&)>& isThreat, int threads) {
  SessionTour out;
  auto record = std::make_shared<session::VolumeRecord>("bag", std::move(with));
  const TourCandidates candidates = searchTourCandidates(record, weights);
  if (!candidates.search) {
    out.error = "the session's search did not finish";
    return out;
  }
  out.count = static_cast<int>(candidates.search->candidates.size());
  for (std::size_t i = 0; i < candidates.search->candidates.size() && out.index == 0; ++i) {
    if (isThreat(candidates.search->candidates[i])) out.index = static_cast<int>(i) + 1;
  }
  if (out.index == 0) return out;

  SessionDriver session(record, candidates.cache.get());
  session.send({{"type", "open"}, {"volume", record->id}, {"width", view.width}, {"height", view.height}});
  session.send({{"type", "camera"}, {"eye", vec(view.camera.eye)}, {"center", vec(view.camera.center)},
                {"up", vec(view.camera.up)}, {"fovYDegrees", view.camera.fovYDegrees}});
  session.send({{"type", "transferFunction"}, {"preset", view.transferFunction.preset}});
  session.send({{"type", "shading"}, {"enabled", view.shading.enabled != 0}});
  if (!session.settle()) {
    out.error = "the session never settled after opening";
    return out;
  }
  const ThreatRenders renders(without, threat, threads);
  auto measureStill = [&](TourShare& share) {
    if (!session.settle() || !session.still() || !session.still()->lens) {
      out.error = "no still frame with the lens";
      return false;
    }
    share = shareInView(backend, record->loaded, without, renders, *session.still());
    if (session.state().contains("lens") && session.state()["lens"].contains("path")) {
      share.path = session.state()["lens"]["path"].value("kind", std::string());
    }
    return true;
  };
  session.forgetStill();
  const std::uint64_t open = session.send({{"type", "lens.candidate"}, {"index", out.index}});
  if (!measureStill(out.atDefault)) return out;
  const auto reply = session.replyTo(open);
  if (!reply || (*reply)["type"] != "candidate") {
    out.error = "lens.candidate answered " + (reply ? reply->dump() : std::string("nothing"));
    return out;
  }
  session.forgetStill();
  session.send({{"type", "camera"}, {"orbit", {SessionTourSettings::kOrbitYawDegrees, 0.f}}});
  measureStill(out.afterOrbit);
  return out;
}

}  // namespace unveil::assist_bench

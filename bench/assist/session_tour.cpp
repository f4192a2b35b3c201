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

// A session stepped on its own clock until it has nothing more to do.
class Driver {
 public:
  Driver(std::shared_ptr<session::VolumeRecord> volume, session::CandidateCache* cache)
      : volume_(std::move(volume)),
        controller_([this](const std::string& id) { return id == volume_->id ? volume_ : nullptr; },
                    protocol::ProtocolLimits{}, session::SessionTiming{}) {
    controller_.useCandidates(cache);
  }

  std::uint64_t send(json command) {
    const std::uint64_t id = ++id_;
    command["id"] = id;
    controller_.enqueue(protocol::parseSessionCommandText(command.dump(), protocol::ProtocolLimits{}), now_);
    return id;
  }

  // Steps until the session waits for nothing; false when it never settles.
  bool settle() {
    constexpr int kMaxSteps = 20000;
    for (int i = 0; i < kMaxSteps; ++i) {
      session::StepOutput out = controller_.step(now_);
      if (out.state) state_ = json::parse(*out.state);
      if (out.frame && (out.frame->flags & protocol::FrameHeader::kStill) != 0) still_ = out.frame->view;
      for (const auto& r : out.replies) replies_.push_back(json::parse(r));
      if (!out.wakeAt) return true;
      now_ = std::max(now_, *out.wakeAt);
    }
    return false;
  }

  std::optional<json> replyTo(std::uint64_t id) const {
    for (auto it = replies_.rbegin(); it != replies_.rend(); ++it) {
      if (it->contains("id") && (*it)["id"] == id) return *it;
    }
    return std::nullopt;
  }
  const json& state() const { return state_; }
  const std::optional<RenderView>& still() const { return still_; }
  void forgetStill() { still_.reset(); }

 private:
  std::shared_ptr<session::VolumeRecord> volume_;
  session::SessionController controller_;
  session::Clock::time_point now_ = session::Clock::now();
  std::uint64_t id_ = 0;
  json state_;
  std::optional<RenderView> still_;
  std::vector<json> replies_;
};

json vec(Vec3f v) { return json::array({v.x, v.y, v.z}); }

}  // namespace

SessionTour measureSessionTour(RenderBackend& backend, Volume with, const LoadedVolume& without, const Projection& threat,
                               const RenderView& view, const CandidateWeights& weights,
                               const std::function<bool(const Candidate&)>& isThreat, int threads) {
  SessionTour out;
  auto record = std::make_shared<session::VolumeRecord>("bag", std::move(with));
  session::CandidateCacheSettings cacheSettings;
  cacheSettings.search.weights = weights;
  cacheSettings.weightsSource = "the bench's";
  session::CandidateCache cache(cacheSettings);
  cache.volumeAdded(record);
  const session::CandidateAnswer answer = cache.wait(record->id, std::chrono::seconds(SessionTourSettings::kSearchWaitS));
  if (!answer.search) {
    out.error = "the session's search did not finish";
    return out;
  }
  out.count = static_cast<int>(answer.search->candidates.size());
  for (std::size_t i = 0; i < answer.search->candidates.size() && out.index == 0; ++i) {
    if (isThreat(answer.search->candidates[i])) out.index = static_cast<int>(i) + 1;
  }
  if (out.index == 0) return out;

  Driver session(record, &cache);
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

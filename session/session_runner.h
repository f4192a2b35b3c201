// A live session's work on a render worker, without sockets: one step of its controller, its placement on the GPU
// that holds its volume, and the frame rendered behind its header. The transport only moves what comes out.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "session/metrics.h"
#include "session/render_service.h"
#include "session/service_limits.h"
#include "session/session_controller.h"

namespace unveil::session {

// An audit record a session on a bag produced (session/screening_service.h records it): the commands applied and
// the view after them ("session.command"), a still frame's view and pixel hash ("frame.still"), or a candidate the
// tour opened the lens on ("candidate.shown").
struct SessionAuditNote {
  std::int64_t bag = 0;
  std::string action;
  nlohmann::json payload;
};

// What one turn on a worker produced, for the transport to send in this order: replies, the state, the frame.
struct SessionDelivery {
  std::vector<std::string> replies;
  std::optional<std::string> state;
  std::shared_ptr<const std::vector<std::uint8_t>> frame;  // header + JPEG, or null
  std::string frameVolume;     // with a frame: the volume it shows
  bool frameLensOpen = false;  // with a frame: the lens was open in it
  std::optional<Clock::time_point> wakeAt;                 // schedule the session again then
  bool runAgain = false;  // the frame waits for a worker of another device group: schedule the session now
  double renderMs = 0.0;
  std::vector<SessionAuditNote> audit;
};

class SessionRunner {
 public:
  // `frameBudget` bounds each frame (ServiceLimits::sessionFrame): a frame beyond its work is answered with a
  // too_much_work error, one past its deadline with deadline_exceeded.
  // `mayOpen`, when given, says whether the session's user may see a volume: one it may not is opened as unknown.
  SessionRunner(VolumeRegistry& volumes, RenderService& render, Metrics& metrics, protocol::ProtocolLimits limits,
                SessionTiming timing, FrameBudget frameBudget = {},
                std::function<bool(const std::string& volumeId)> mayOpen = {});

  // Thread-safe, as SessionController::enqueue.
  SessionController& controller() { return controller_; }

  // Runs on a worker (never on two at once for one session); `client` is the render client the session is
  // scheduled as, so that the render service can place it.
  SessionDelivery runOnWorker(WorkerContext& worker, RenderClient& client);

 private:
  RenderService& render_;
  Metrics& metrics_;
  FrameBudget frameBudget_;
  SessionController controller_;
  std::optional<FramePlan> deferredPlan_;  // touched only on workers, one at a time
};

}  // namespace unveil::session

// One turn of a live session on a render worker: step, placement, frame, metrics.
#include "session/session_runner.h"

#include "protocol/session_messages.h"
#include "session/frame_pipeline.h"

namespace unveil::session {

namespace ec = protocol::error_code;

SessionRunner::SessionRunner(VolumeRegistry& volumes, RenderService& render, Metrics& metrics,
                             protocol::ProtocolLimits limits, SessionTiming timing, FrameBudget frameBudget)
    : render_(render),
      metrics_(metrics),
      frameBudget_(frameBudget),
      controller_([&volumes](const std::string& id) { return volumes.find(id); }, limits, timing) {}

SessionDelivery SessionRunner::runOnWorker(WorkerContext& worker, RenderClient& client) {
  // The lens path search runs where the session's volume is resident: on this worker's backend when the session
  // is bound to this worker's device group (the card, for CUDA), else on the CPU.
  const SessionController::LensPathSolverFor solverFor = [&](const VolumeRecord& volume) -> LensPathGridSolver {
    if (render_.bindSession(client, volume.loaded) != worker.groupIndex) return {};
    return lensPathGridSolverOn(worker.backend, volume.loaded);
  };
  StepOutput step = controller_.step(Clock::now(), solverFor);
  SessionDelivery out;
  if (deferredPlan_) {
    // A frame planned on another group's worker; a newer plan replaces it but keeps its oldest input.
    if (!step.frame) {
      step.frame = std::move(deferredPlan_);
    } else if (deferredPlan_->oldestInputAt &&
               (!step.frame->oldestInputAt || *deferredPlan_->oldestInputAt < *step.frame->oldestInputAt)) {
      step.frame->oldestInputAt = deferredPlan_->oldestInputAt;
    }
    deferredPlan_.reset();
  }
  if (step.frame) {
    // The session renders on the GPU that holds its volume (chosen when it opens one, least loaded first).
    try {
      if (render_.bindSession(client, step.frame->volume->loaded) != worker.groupIndex) {
        deferredPlan_ = std::move(step.frame);
        step.frame.reset();
        out.runAgain = true;
      }
    } catch (const BackendError& e) {
      step.replies.push_back(protocol::errorMessageJson(protocol::ProtocolError(ec::kRenderFailed, e.what()),
                                                        step.frame->lastCommandId)
                                 .dump());
      ++step.commandErrors;
      step.frame.reset();
    }
  }
  if (step.frame) {
    const FramePlan& plan = *step.frame;
    try {
      SessionFrame frame = renderSessionFrame(worker, plan, frameBudget_);
      out.frame = std::move(frame.message);
      out.renderMs = frame.renderMs;
      metrics_.sessionFrames++;
      metrics_.renderMs.observe(frame.renderMs);
      metrics_.encodeMs.observe(frame.encodeMs);
      if (plan.oldestInputAt) {
        metrics_.commandToFrameMs.observe(
            std::chrono::duration<double, std::milli>(Clock::now() - *plan.oldestInputAt).count());
      }
    } catch (const FrameWorkError& e) {
      metrics_.rendersRefused++;
      step.replies.push_back(
          protocol::errorMessageJson(protocol::ProtocolError(ec::kTooMuchWork, e.what()), plan.lastCommandId).dump());
      ++step.commandErrors;
    } catch (const RenderCancelled&) {
      metrics_.rendersStopped++;
      const std::string message = "the frame passed its deadline of " + std::to_string(frameBudget_.deadline.count()) +
                                  " ms: make the view smaller, or the step larger";
      step.replies.push_back(
          protocol::errorMessageJson(protocol::ProtocolError(ec::kDeadlineExceeded, message), plan.lastCommandId).dump());
      ++step.commandErrors;
    } catch (const std::exception& e) {
      step.replies.push_back(
          protocol::errorMessageJson(protocol::ProtocolError(ec::kRenderFailed, e.what()), plan.lastCommandId).dump());
      ++step.commandErrors;
    }
  }
  metrics_.commandErrors += step.commandErrors;
  out.replies = std::move(step.replies);
  out.state = std::move(step.state);
  out.wakeAt = step.wakeAt;
  return out;
}

}  // namespace unveil::session

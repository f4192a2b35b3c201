// One turn of a live session on a render worker: step, placement, frame, metrics.
#include "session/session_runner.h"

#include "protocol/session_messages.h"
#include "protocol/view_json.h"
#include "session/frame_pipeline.h"
#include "session/screening_service.h"
#include "session/view_conversion.h"

namespace unveil::session {

namespace ec = protocol::error_code;
using nlohmann::json;

namespace {

// A session.command record stays well inside the store's payload bound; a burst of coalesced commands beyond it
// keeps its count and its last command.
constexpr std::size_t kMaxCommandRecordBytes = 12 * 1024;

// The commands a step applied and the view after them, as its state reply describes it (the typed state the
// reply was written from).
std::optional<SessionAuditNote> commandNote(const StepOutput& step) {
  if (step.applied.empty() || !step.stateMessage) return std::nullopt;
  const protocol::StateMessage& state = *step.stateMessage;
  const auto bag = bagIdOfVolume(state.volume);
  if (!bag) return std::nullopt;
  json commands = json::array();
  for (const auto& command : step.applied) commands.push_back(protocol::toJson(command));
  json payload{{"commands", commands}, {"lastCommandId", state.id}, {"view", protocol::toJson(state.view)}};
  if (payload.dump().size() > kMaxCommandRecordBytes) {
    payload["commands"] = json::array({commands.back()});
    payload["coalesced"] = step.applied.size();
  }
  return SessionAuditNote{*bag, "session.command", std::move(payload)};
}

}  // namespace

SessionRunner::SessionRunner(VolumeRegistry& volumes, RenderService& render, Metrics& metrics,
                             protocol::ProtocolLimits limits, SessionTiming timing, FrameBudget frameBudget,
                             std::function<bool(const std::string& volumeId)> mayOpen)
    : render_(render),
      metrics_(metrics),
      frameBudget_(frameBudget),
      controller_(
          [&volumes, mayOpen = std::move(mayOpen)](const std::string& id) {
            return mayOpen && !mayOpen(id) ? VolumeHandle{} : volumes.find(id);
          },
          limits, timing) {
  if (timing.lensPathWorkers != 0) controller_.useLensPathService(render.lensPaths(lensPathServiceSettings(timing)));
}

SessionDelivery SessionRunner::runOnWorker(WorkerContext& worker, RenderClient& client) {
  // The lens path search runs where the session's volume is resident: on this worker's backend when the session
  // is bound to this worker's device group (the card, for CUDA), else on the CPU.
  const SessionController::LensPathSolverFor solverFor = [&](const VolumeRecord& volume) -> LensPathGridSolver {
    if (render_.bindSession(client, volume.loaded) != worker.groupIndex) return {};
    return lensPathGridSolverOn(worker.backend, volume.loaded);
  };
  // On the path workers, the search runs on the card of the session's group, with the path workers' own contexts.
  const SessionController::LensPathGroupFor groupFor = [&](const VolumeRecord& volume) {
    return render_.bindSession(client, volume.loaded);
  };
  const Clock::time_point stepStart = Clock::now();
  StepOutput step = controller_.step(stepStart, solverFor, groupFor);
  metrics_.sessionStepMs.observe(std::chrono::duration<double, std::milli>(Clock::now() - stepStart).count());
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
  if (auto note = commandNote(step)) out.audit.push_back(std::move(*note));
  // The tour's candidates shown on a bag, after the commands that showed them.
  for (const StepOutput::ShownCandidate& shown : step.candidatesShown) {
    if (const auto bag = bagIdOfVolume(shown.volumeId)) {
      out.audit.push_back(SessionAuditNote{
          *bag, "candidate.shown",
          json{{"index", shown.index},
               {"class", shown.materialClass},
               {"score", shown.score},
               {"anchorMm", json::array({shown.anchorMm.x, shown.anchorMm.y, shown.anchorMm.z})}}});
    }
  }
  if (step.frame) {
    FramePlan& plan = *step.frame;
    const auto bag = bagIdOfVolume(plan.volume->id);
    plan.hashPixels = bag.has_value() && (plan.flags & protocol::FrameHeader::kStill) != 0;
    try {
      SessionFrame frame = renderSessionFrame(worker, plan, frameBudget_);
      if (plan.hashPixels) {
        out.audit.push_back(SessionAuditNote{*bag, "frame.still",
                                             json{{"frameId", plan.frameId},
                                                  {"lastCommandId", plan.lastCommandId},
                                                  {"width", plan.view.width},
                                                  {"height", plan.view.height},
                                                  {"jpegQuality", plan.jpegQuality},
                                                  {"view", viewJson(plan.view)},
                                                  {"pixelSha256", frame.pixelSha256}}});
      }
      out.frame = std::move(frame.message);
      out.frameVolume = plan.volume->id;
      out.frameLensOpen = plan.view.lens.has_value();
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

// Applying session commands to the view state, the lens animation, and the choice of the next frame.
#include "session/session_controller.h"

#include <algorithm>
#include <cmath>

#include "render/core/camera.h"
#include "session/camera_moves.h"
#include "session/lens_select.h"
#include "session/view_conversion.h"

namespace unveil::session {

namespace {

namespace ec = protocol::error_code;

template <class... Ts>
struct Overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;

float f(double v) { return toRender(v); }

float wrapDegrees(float degrees) {
  float d = std::fmod(degrees + 180.f, 360.f);
  if (d < 0.f) d += 360.f;
  return d - 180.f;
}

}  // namespace

float SessionController::Animation::at(Clock::time_point now) const {
  const double total = std::chrono::duration<double>(duration).count();
  const double t = total <= 0.0 ? 1.0 : std::clamp(std::chrono::duration<double>(now - start).count() / total, 0.0, 1.0);
  return from + (to - from) * static_cast<float>(t);
}

SessionController::SessionController(VolumeLookup lookup, protocol::ProtocolLimits limits, SessionTiming timing)
    : lookup_(std::move(lookup)), limits_(limits), timing_(timing) {}

void SessionController::enqueue(protocol::SessionCommand command, Clock::time_point arrivedAt) {
  const std::lock_guard lock(queueMutex_);
  queue_.push_back({std::move(command), arrivedAt});
}

void SessionController::volumeRemoved(const std::string& id) {
  const std::lock_guard lock(queueMutex_);
  removedVolumes_.push_back(id);
}

bool SessionController::hasQueuedInput() const {
  const std::lock_guard lock(queueMutex_);
  return !queue_.empty() || !removedVolumes_.empty();
}

void SessionController::requireOpen() const {
  if (!volume_) throw protocol::ProtocolError(ec::kNotOpen, "no volume is open; send \"open\" first");
}

SessionController::LensState& SessionController::requireLens() {
  requireOpen();
  if (!lens_ || lens_->closing) {
    throw protocol::ProtocolError(ec::kNoLens, "no lens is open; double-click (lens.select) on an object first");
  }
  return *lens_;
}

RenderView SessionController::fullView(bool withLens) const {
  RenderView v = view_;
  if (withLens && lens_) {
    v.lens = lens_->settings;
    v.lens->progress = progress_;
  }
  return v;
}

void SessionController::clampLensRadius() {
  if (!lens_) return;
  lens_->settings.radiusPx = clampLensRadiusPx(lens_->settings.radiusPx, view_.width, view_.height);
}

LensSettings SessionController::lensChoices() const {
  LensSettings choices = lens_ ? lens_->settings : LensSettings{};
  choices.standoffMm.reset();
  if (lens_ && lens_->fovAuto) choices.fovDegrees.reset();
  return choices;
}

// The automatic standoff (always) and field of view (when chosen) depend on the camera, the target, the
// rotation and the transfer function; they are resolved again whenever one of those changed.
void SessionController::resolveLensNow(Clock::time_point now) {
  lensNeedsResolve_ = false;
  lastResolveAt_ = now;
  if (!lens_ || !volume_) return;
  RenderView v = fullView(false);
  v.lens = lensChoices();
  v.lens->progress = 1.f;
  lens_->settings = resolveLens(volume_->loaded.volume, v).settings;
}

// Keeps the lens on its object when the camera moves: its centre goes where the target now projects.
void SessionController::followTarget() {
  if (!lens_ || !lens_->settings.target) return;
  const CameraSettings& camera = view_.camera;
  const CameraFrame frame =
      makeCameraFrame(camera.eye, camera.center, camera.up, camera.fovYDegrees, view_.width, view_.height);
  Vec2f px;
  if (projectToScreen(frame, *lens_->settings.target, px)) {
    const float limit = f(limits_.maxScreenCoordinate);
    lens_->settings.centerPx = {std::clamp(px.x, -limit, limit), std::clamp(px.y, -limit, limit)};
  }
}

void SessionController::applyCamera(const protocol::CameraCommand& c) {
  CameraSettings& camera = view_.camera;
  switch (c.kind) {
    case protocol::CameraCommand::Kind::kOrbit:
      camera = orbitCamera(camera, f(c.orbitDegrees[0]), f(c.orbitDegrees[1]));
      break;
    case protocol::CameraCommand::Kind::kPan:
      camera = panCamera(camera, f(c.panPx[0]), f(c.panPx[1]), view_.height);
      break;
    case protocol::CameraCommand::Kind::kZoom:
      camera = zoomCamera(camera, f(c.zoomFactor));
      break;
    case protocol::CameraCommand::Kind::kSet:
      camera = toRender(c.camera);
      break;
  }
}

void SessionController::applyLensSelect(std::uint64_t id, const protocol::LensSelectCommand& c,
                                        Clock::time_point now, StepOutput& out) {
  requireOpen();
  if (lensNeedsResolve_) resolveLensNow(now);
  const LensSelection selection = selectLens(volume_->loaded.volume, &volume_->loaded.ranges, fullView(true),
                                             Vec2f{f(c.px[0]), f(c.px[1])}, lensChoices());
  protocol::PickedMessage picked;
  picked.id = id;
  picked.hit = selection.hit;
  if (selection.hit) {
    const bool fovAuto = lens_ && lens_->fovAuto;
    lens_ = LensState{selection.lens->settings, fovAuto, false};
    lastResolveAt_ = now;
    lensNeedsResolve_ = false;
    progress_ = 0.f;
    animation_ = Animation{true, 0.f, 1.f, now, timing_.lensOpenDuration};
    nextAnimationFrameAt_ = now;
    picked.point = toProtocol(selection.point);
    picked.lens = toProtocol(selection.lens->settings);
  }
  out.replies.push_back(protocol::toJson(picked).dump());
}

void SessionController::apply(const protocol::SessionCommand& command, Clock::time_point now, StepOutput& out) {
  using namespace protocol;
  std::visit(
      Overloaded{
          [&](const OpenCommand& c) {
            VolumeHandle handle = lookup_(c.volume);
            if (!handle) throw ProtocolError(ec::kUnknownVolume, "no volume " + c.volume + " on this server", "volume");
            volume_ = std::move(handle);
            view_ = defaultView(volume_->loaded.volume, c.width, c.height);
            lens_.reset();
            animation_ = {};
            progress_ = 1.f;
          },
          [&](const CameraCommand& c) {
            requireOpen();
            applyCamera(c);
            followTarget();
            lensNeedsResolve_ = lens_.has_value();
          },
          [&](const TransferFunctionCommand& c) {
            requireOpen();
            view_.transferFunction = toRender(c.transferFunction);
            lensNeedsResolve_ = lens_.has_value();
          },
          [&](const ShadingCommand& c) {
            requireOpen();
            view_.shading = toRender(c.shading);
          },
          [&](const LensSelectCommand& c) { applyLensSelect(command.id, c, now, out); },
          [&](const LensRadiusCommand& c) {
            LensState& lens = requireLens();
            lens.settings.radiusPx = c.radiusPx ? f(*c.radiusPx) : lens.settings.radiusPx + f(c.deltaPx.value_or(0.0));
            clampLensRadius();
            lensNeedsResolve_ = true;
          },
          [&](const LensAttractionCommand& c) {
            LensState& lens = requireLens();
            const float value = c.value ? f(*c.value) : lens.settings.attraction + f(c.delta.value_or(0.0));
            lens.settings.attraction = std::clamp(value, 0.f, 1.f);
          },
          [&](const LensFovCommand& c) {
            LensState& lens = requireLens();
            if (c.degrees && c.degrees->isAuto) {
              lens.fovAuto = true;
            } else {
              const float current = lens.settings.fovDegrees.value_or(120.f);
              lens.fovAuto = false;
              lens.settings.fovDegrees =
                  std::clamp(c.degrees ? f(c.degrees->value) : current + f(c.delta.value_or(0.0)), 1.f, 180.f);
            }
            lensNeedsResolve_ = true;
          },
          [&](const LensRotateCommand& c) {
            LensState& lens = requireLens();
            lens.settings.yawDegrees = wrapDegrees(lens.settings.yawDegrees + f(c.dYawDegrees));
            lens.settings.pitchDegrees = std::clamp(lens.settings.pitchDegrees + f(c.dPitchDegrees), -89.f, 89.f);
            lensNeedsResolve_ = true;
          },
          [&](const LensFocusCommand& c) {
            LensState& lens = requireLens();
            const Vec3f target = lens.settings.target.value_or(Vec3f{});
            const Vec3f moved =
                moveFocalPoint(view_.camera, view_.height, target, f(c.dxPx), f(c.dyPx), f(c.dDepthMm));
            const float limit = f(limits_.maxWorldCoordinate);
            lens.settings.target = Vec3f{std::clamp(moved.x, -limit, limit), std::clamp(moved.y, -limit, limit),
                                         std::clamp(moved.z, -limit, limit)};
            lensNeedsResolve_ = true;
          },
          [&](const LensPathCommand& c) {
            LensState& lens = requireLens();
            lens.settings.path.clear();
            for (const auto& p : c.waypoints) lens.settings.path.push_back(toRender(p));
          },
          [&](const LensFocusTransferFunctionCommand& c) {
            LensState& lens = requireLens();
            if (c.transferFunction) {
              lens.settings.focusTransferFunction = toRender(*c.transferFunction);
            } else {
              lens.settings.focusTransferFunction.reset();
            }
          },
          [&](const LensCloseCommand&) {
            requireLens().closing = true;
            const double fraction = std::clamp(static_cast<double>(progress_), 0.0, 1.0);
            const auto duration = std::chrono::duration_cast<Clock::duration>(timing_.lensCloseDuration * fraction);
            animation_ = Animation{true, progress_, 0.f, now, duration};
            nextAnimationFrameAt_ = now;
          },
          [&](const ResizeCommand& c) {
            requireOpen();
            if (lens_) {
              const float sx = static_cast<float>(c.width) / static_cast<float>(view_.width);
              const float sy = static_cast<float>(c.height) / static_cast<float>(view_.height);
              lens_->settings.centerPx = {lens_->settings.centerPx.x * sx, lens_->settings.centerPx.y * sy};
            }
            view_.width = c.width;
            view_.height = c.height;
            clampLensRadius();
            lensNeedsResolve_ = lens_.has_value();
          },
          [&](const QualityCommand& c) {
            if (c.interactiveJpegQuality) quality_.interactiveJpegQuality = *c.interactiveJpegQuality;
            if (c.interactiveScale) quality_.interactiveScale = *c.interactiveScale;
            if (c.stillJpegQuality) quality_.stillJpegQuality = *c.stillJpegQuality;
          },
      },
      command.body);
}

void SessionController::dropVolume(StepOutput& out) {
  const protocol::ProtocolError error(ec::kVolumeRemoved,
                                      "volume " + volume_->id + " was deleted from the server; open another one",
                                      "volume");
  out.replies.push_back(protocol::errorMessageJson(error, std::nullopt).dump());
  volume_.reset();
  lens_.reset();
  animation_ = {};
  dirty_ = false;
  stillPending_ = false;
  sendState_ = false;
}

std::string SessionController::stateJson() const {
  protocol::StateMessage state;
  state.id = lastCommandId_;
  state.volume = volume_ ? volume_->id : std::string();
  state.view = toProtocol(view_);
  state.view.lens.reset();
  if (lens_ && !lens_->closing) {
    LensSettings shown = lens_->settings;
    shown.progress = 1.f;
    state.view.lens = toProtocol(shown);
    state.lensFovAuto = lens_->fovAuto;
  }
  state.lensAnimating = animation_.active;
  state.lensRadiusRangePx = {clampLensRadiusPx(0.f, view_.width, view_.height),
                             clampLensRadiusPx(INFINITY, view_.width, view_.height)};
  state.quality = quality_;
  return protocol::toJson(state).dump();
}

FramePlan SessionController::plan(bool interactive, Clock::time_point now) {
  FramePlan p;
  p.volume = volume_;
  p.view = fullView(true);
  const double scale = interactive ? quality_.interactiveScale : 1.0;
  const int width = std::max(limits_.minImageWidth, static_cast<int>(std::lround(view_.width * scale)));
  const int height = std::max(limits_.minImageHeight, static_cast<int>(std::lround(view_.height * scale)));
  if (p.view.lens) {
    const float sx = static_cast<float>(width) / static_cast<float>(view_.width);
    const float sy = static_cast<float>(height) / static_cast<float>(view_.height);
    p.view.lens->centerPx = {p.view.lens->centerPx.x * sx, p.view.lens->centerPx.y * sy};
    // prepareFrame clamps the scaled radius to the reduced image.
    p.view.lens->radiusPx *= 0.5f * (sx + sy);
  }
  p.view.width = width;
  p.view.height = height;
  p.jpegQuality = interactive ? quality_.interactiveJpegQuality : quality_.stillJpegQuality;
  using H = protocol::FrameHeader;
  p.flags = static_cast<std::uint16_t>((interactive ? H::kInteractive : H::kStill) |
                                       (animation_.active ? H::kLensAnimating : 0) | (lens_ ? H::kLensOpen : 0));
  p.frameId = ++frameId_;
  p.lastCommandId = lastCommandId_;
  p.viewWidth = view_.width;
  p.viewHeight = view_.height;
  p.oldestInputAt = oldestUnshownInput_;
  oldestUnshownInput_.reset();
  (void)now;
  return p;
}

StepOutput SessionController::step(Clock::time_point now) {
  StepOutput out;
  std::vector<Queued> queued;
  std::vector<std::string> removed;
  {
    const std::lock_guard lock(queueMutex_);
    queued.swap(queue_);
    removed.swap(removedVolumes_);
  }
  for (const std::string& id : removed) {
    if (volume_ && volume_->id == id) dropVolume(out);
  }
  if (volume_ && volume_->removed) dropVolume(out);

  bool applied = false;
  for (const Queued& q : queued) {
    try {
      apply(q.command, now, out);
      lastCommandId_ = q.command.id;
      applied = true;
      out.applied.push_back(q.command);
      if (!oldestUnshownInput_) oldestUnshownInput_ = q.arrivedAt;
    } catch (const protocol::ProtocolError& e) {
      out.replies.push_back(protocol::errorMessageJson(e, q.command.id).dump());
      ++out.commandErrors;
    } catch (const std::exception& e) {
      // FrameError from picking or lens resolution: the view cannot do what was asked, the session goes on.
      const protocol::ProtocolError error(ec::kRenderFailed, e.what());
      out.replies.push_back(protocol::errorMessageJson(error, q.command.id).dump());
      ++out.commandErrors;
    }
  }
  if (applied) {
    dirty_ = true;
    sendState_ = true;
    lastActivity_ = now;
  }

  bool animationFrame = false;
  if (animation_.active) {
    const bool finished = animation_.doneAt(now);
    if (finished || now >= nextAnimationFrameAt_) {
      progress_ = animation_.at(now);
      animationFrame = true;
      if (finished) {
        animation_.active = false;
        progress_ = animation_.to;
        if (lens_ && lens_->closing) lens_.reset();
        sendState_ = true;
      }
    }
  }

  if (!volume_) return out;
  enum class FrameKind { kNone, kInteractive, kStill };
  FrameKind kind = FrameKind::kNone;
  if (dirty_ || animationFrame) {
    kind = FrameKind::kInteractive;
  } else if (stillPending_ && !animation_.active && now >= lastActivity_ + timing_.stillDelay) {
    kind = FrameKind::kStill;
  }

  // The automatic standoff and field of view cost a search on the CPU. While the user moves the camera or steers
  // the lens they are refreshed at most every lensResolveInterval (frames in between keep the last values), and
  // always before the still frame, so that the settled image is exact.
  if (lensNeedsResolve_ && kind != FrameKind::kNone &&
      (kind == FrameKind::kStill || now - lastResolveAt_ >= timing_.lensResolveInterval)) {
    try {
      resolveLensNow(now);
      sendState_ = true;
    } catch (const std::exception& e) {
      lensNeedsResolve_ = false;
      out.replies.push_back(
          protocol::errorMessageJson(protocol::ProtocolError(ec::kRenderFailed, e.what()), lastCommandId_).dump());
    }
  }
  if (sendState_) {
    out.state = stateJson();
    sendState_ = false;
  }

  if (kind == FrameKind::kInteractive) {
    out.frame = plan(true, now);
    dirty_ = false;
    stillPending_ = true;
    lastActivity_ = now;
    if (animation_.active) {
      nextAnimationFrameAt_ = now + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(1.0 / timing_.maxAnimationFps));
    }
  } else if (kind == FrameKind::kStill) {
    out.frame = plan(false, now);
    stillPending_ = false;
  }

  if (animation_.active) {
    out.wakeAt = std::min(nextAnimationFrameAt_, animation_.start + animation_.duration);
    if (*out.wakeAt < now) out.wakeAt = now;
  } else if (stillPending_) {
    out.wakeAt = lastActivity_ + timing_.stillDelay;
  }
  return out;
}

}  // namespace unveil::session

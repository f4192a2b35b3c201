// Applying session commands to the view state, the lens animation, and the choice of the next frame.
#include "session/session_controller.h"

#include <algorithm>
#include <cmath>

#include "render/core/camera.h"
#include "session/bag_candidates.h"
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

bool samePath(const std::vector<Vec3f>& a, const std::vector<Vec3f>& b) {
  return std::equal(a.begin(), a.end(), b.begin(), b.end(),
                    [](Vec3f p, Vec3f q) { return p.x == q.x && p.y == q.y && p.z == q.z; });
}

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
  lens_->settings = resolveLens(volume_->loaded.volume, v, &volume_->targetRegions).settings;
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

std::optional<LensPathKind> SessionController::lensPathKind() const {
  if (!lens_ || lens_->closing) return std::nullopt;
  return lens_->path.kind;
}

void SessionController::rememberGap() {
  if (!lens_ || !volume_ || !lens_->settings.target) return;
  try {
    lens_->path.gap = findLensGap(volume_->loaded.volume, view_.transferFunction, view_.camera.eye,
                                  *lens_->settings.target, lens_->settings.targetBoundsMm, &volume_->targetRegions);
  } catch (const LensPathError&) {
    lens_->path.gap = LensGap{};  // a target outside the volume keeps no gap; the choice then reports the error
  }
}

bool SessionController::lensPathFading() const {
  return lens_ && !lens_->closing && lens_->path.fade.progress < 1.f;
}

void SessionController::setLensPathGoal(LensPathKind kind, const std::vector<Vec3f>& waypoints,
                                        Clock::time_point now) {
  LensPathMemory& path = lens_->path;
  const bool moved = !samePath(waypoints, path.goal);
  const bool changed = kind != path.kind || moved;
  path.kind = kind;
  if (kind != LensPathKind::kNoFreePath) path.lastFree = waypoints;
  if (moved) {
    path.goal = waypoints;
    path.fade.retarget(view_.camera.eye, *lens_->settings.target, waypoints);
    path.fadeAdvancedAt = now;
    nextFadeFrameAt_ = now;
    lensNeedsResolve_ = true;  // the standoff lies on the last leg, which the new path may turn
  }
  if (changed) sendState_ = true;
}

void SessionController::useCandidates(CandidateCache* candidates) { candidates_ = candidates; }

std::optional<int> SessionController::lensCandidate() const {
  if (!lens_ || lens_->closing) return std::nullopt;
  return lens_->candidate;
}

namespace {

bool isCandidateCommand(const protocol::SessionCommand& command) {
  return std::holds_alternative<protocol::LensCandidatesCommand>(command.body) ||
         std::holds_alternative<protocol::LensCandidateCommand>(command.body);
}

}  // namespace

bool SessionController::mustWaitForCandidates(const protocol::SessionCommand& command) {
  if (!isCandidateCommand(command)) return false;
  if (!waitingCandidateCommands_.empty()) return true;  // in order behind the one waiting
  if (!candidates_ || !volume_) return false;
  return candidates_->find(volume_->id).status == CandidateAnswer::Status::kPending;
}

bool SessionController::applyWaitingCandidateCommands(Clock::time_point now, StepOutput& out) {
  bool applied = false;
  while (!waitingCandidateCommands_.empty()) {
    const WaitingCandidateCommand& front = waitingCandidateCommands_.front();
    const bool pending = candidates_ && volume_ &&
                         candidates_->find(volume_->id).status == CandidateAnswer::Status::kPending;
    if (pending && now < front.deadline) break;
    // Done, or waited long enough (the command then answers candidates_pending), or the volume went.
    const Queued queued = front.queued;
    waitingCandidateCommands_.pop_front();
    applied = applyQueued(queued, now, out) || applied;
  }
  return applied;
}

namespace {

// The open volume's candidates, or the error that says why there are none to show.
std::shared_ptr<const CandidateSearch> requireCandidates(CandidateCache* candidates, const VolumeRecord& volume) {
  using Status = CandidateAnswer::Status;
  if (!candidates) throw protocol::ProtocolError(ec::kCandidatesUnavailable, "this server searches no candidates");
  const CandidateAnswer answer = candidates->find(volume.id);
  switch (answer.status) {
    case Status::kReady:
      return answer.search;
    case Status::kPending:
      throw protocol::ProtocolError(
          ec::kCandidatesPending,
          "the candidate search of volume " + volume.id + " has not finished within " +
              std::to_string(candidates->settings().waitBound().count()) + " ms; ask again shortly");
    case Status::kNoCalibration:
      throw protocol::ProtocolError(ec::kNoCalibration, answer.whyNot);
    case Status::kFailed:
      throw protocol::ProtocolError(ec::kInternal, answer.whyNot);
    case Status::kUnknownVolume:
      break;
  }
  throw protocol::ProtocolError(ec::kCandidatesUnavailable, "volume " + volume.id + " has no candidate search");
}

// The list as the wire shows it: each candidate's index is its rank.
protocol::CandidateDescription describe(const Candidate& candidate, int index) {
  protocol::CandidateDescription d = toProtocol(candidate);
  d.index = index;
  return d;
}

}  // namespace

void SessionController::applyLensCandidates(std::uint64_t id, StepOutput& out) {
  requireOpen();
  const std::shared_ptr<const CandidateSearch> search = requireCandidates(candidates_, *volume_);
  protocol::CandidatesMessage reply;
  reply.id = id;
  reply.volumeId = volume_->id;
  reply.alarmScore = candidates_->settings().search.alarmScore;
  reply.elapsedMs = search->elapsedMs;
  reply.budgetExceeded = search->budgetExceeded;
  const std::size_t shown = std::min<std::size_t>(search->candidates.size(), protocol::kMaxCandidateIndex);
  for (std::size_t i = 0; i < shown; ++i) {
    reply.candidates.push_back(describe(search->candidates[i], static_cast<int>(i) + 1));
  }
  out.replies.push_back(protocol::toJson(reply).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

void SessionController::applyLensCandidate(std::uint64_t id, const protocol::LensCandidateCommand& c,
                                           Clock::time_point now, StepOutput& out) {
  using Step = protocol::LensCandidateCommand::Step;
  requireOpen();
  const std::shared_ptr<const CandidateSearch> search = requireCandidates(candidates_, *volume_);
  const int count =
      static_cast<int>(std::min<std::size_t>(search->candidates.size(), protocol::kMaxCandidateIndex));
  if (count == 0) {
    throw protocol::ProtocolError(ec::kInvalidField,
                                  "the search found no candidate in volume " + volume_->id +
                                      (search->budgetExceeded ? " before it stopped at its budget" : ""),
                                  "index");
  }
  const int last = lastCandidateVolume_ == volume_->id && lastCandidate_ <= count ? lastCandidate_ : 0;
  int index = c.index;
  if (c.step == Step::kNext) index = last % count + 1;
  if (c.step == Step::kPrevious) index = last <= 1 ? count : last - 1;
  if (index < 1 || index > count) {
    throw protocol::ProtocolError(ec::kInvalidField,
                                  "volume " + volume_->id + " has " + std::to_string(count) +
                                      " candidate(s): index must lie in [1, " + std::to_string(count) + "]",
                                  "index");
  }
  const Candidate& candidate = search->candidates[static_cast<std::size_t>(index) - 1];

  // Where the anchor projects in the current camera (kept inside the image), and the candidate's sphere there, never
  // narrower than a double-click's lens.
  const CameraSettings& camera = view_.camera;
  const CameraFrame frame =
      makeCameraFrame(camera.eye, camera.center, camera.up, camera.fovYDegrees, view_.width, view_.height);
  const float w = static_cast<float>(view_.width), h = static_cast<float>(view_.height);
  Vec2f px{0.5f * w, 0.5f * h};
  if (!projectToScreen(frame, candidate.anchorMm, px)) px = Vec2f{0.5f * w, 0.5f * h};
  px = Vec2f{std::clamp(px.x, 0.f, w), std::clamp(px.y, 0.f, h)};
  const float depthMm = dot(candidate.anchorMm - camera.eye, normalize(camera.center - camera.eye));
  const float pixelsPerMm =
      depthMm > 0.f ? 0.5f * h / (depthMm * std::tan(0.5f * camera.fovYDegrees * 3.14159265f / 180.f)) : 0.f;
  float radiusPx = candidate.radiusMm * pixelsPerMm * kCandidateLensMargin;
  if (!std::isfinite(radiusPx) || radiusPx <= 0.f) radiusPx = LensSettings::kDefaultRadiusPx;
  radiusPx = std::max(radiusPx, kCandidateMinLensRadiusPx);

  // The user's own choices stay (attraction, falloff, focus transfer function and shading); the rest is automatic:
  // field of view, standoff, and the path through free space, which reaches a target no part of which shows.
  LensSettings lens = lensChoices();
  lens.centerPx = px;
  lens.radiusPx = clampLensRadiusPx(radiusPx, view_.width, view_.height);
  lens.target = candidate.anchorMm;
  // The candidate's own matter only: an item of its material that it touches (a plate it leans on) is an occluder
  // to see past, not part of the target to stand in. Padded by a voxel: the finder leaves out the partial-volume
  // rim, and the lens's samples reach a voxel around.
  const float padMm = maxComponent(volume_->loaded.volume.spacingMm());
  lens.targetBoundsMm = BoxMm{candidate.boundsMinMm - Vec3f{padMm, padMm, padMm},
                              candidate.boundsMaxMm + Vec3f{padMm, padMm, padMm}};
  lens.fovDegrees.reset();
  lens.standoffMm.reset();
  lens.yawDegrees = 0.f;
  lens.pitchDegrees = 0.f;
  lens.path.clear();
  lens.progress = 1.f;
  RenderView opened = fullView(false);
  opened.lens = lens;
  const ResolvedLens resolved = resolveLens(volume_->loaded.volume, opened, &volume_->targetRegions);

  lens_ = LensState{resolved.settings, true, false, {}, index};
  rememberGap();
  lensPathNeedsChoice_ = true;
  lensPathStillDue_ = false;
  forgetLensPathAnswers();
  lastResolveAt_ = now;
  lensNeedsResolve_ = false;
  progress_ = 0.f;
  animation_ = Animation{true, 0.f, 1.f, now, timing_.lensOpenDuration};
  nextAnimationFrameAt_ = now;
  lastCandidateVolume_ = volume_->id;
  lastCandidate_ = index;

  protocol::CandidateMessage reply;
  reply.id = id;
  reply.volumeId = volume_->id;
  reply.count = count;
  reply.candidate = describe(candidate, index);
  reply.lens = toProtocol(resolved.settings);
  out.replies.push_back(protocol::toJson(reply).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
  out.candidatesShown.push_back(StepOutput::ShownCandidate{volume_->id, index,
                                                           candidateClassName(candidate.materialClass),
                                                           candidate.score, candidate.anchorMm});
}

void SessionController::useLensPathService(LensPathService* service) {
  lensPathService_ = service;
  lensPathSlot_ = service ? service->openSlot() : nullptr;
}

std::optional<LensPathJob> SessionController::lensPathJob(bool exactEye, bool allowSearch,
                                                          const LensPathGroupFor& groupFor) const {
  if (!lens_ || lens_->closing || !volume_ || !lens_->settings.target) return std::nullopt;
  LensPathJob job;
  job.volume = volume_;
  LensPathKey& key = job.key;
  key.volume = volume_.get();
  key.eyeMm = exactEye ? view_.camera.eye : lensPathEye(volume_->loaded.volume, view_.camera.eye);
  key.targetMm = *lens_->settings.target;
  key.targetBoundsMm = lens_->settings.targetBoundsMm;
  key.transferFunction = view_.transferFunction.points;
  key.gap = lens_->path.gap;
  key.allowSearch = allowSearch;
  if (groupFor) {
    try {
      job.group = groupFor(*volume_);
    } catch (const std::exception&) {
      job.group = -1;  // no placement yet (or none possible): the search runs on the CPU
    }
  }
  return job;
}

bool SessionController::lensPathSearchAllowed(Clock::time_point now) const {
  return !lastLensPathSearchAt_ || now - *lastLensPathSearchAt_ >= timing_.lensPathSearchInterval;
}

void SessionController::useLensPath(const LensPath& path, Clock::time_point now) {
  if (path.search.ran) {
    ++lensPathSearches_;
    lastLensPathSearchAt_ = now;
  }
  if (path.searchDeferred) {
    // Neither the straight axis nor the gap is free and the last search was too recent: keep the path in use
    // and search on a later frame (at the latest before the still frame).
    lensPathNeedsChoice_ = true;
    return;
  }
  setLensPathGoal(path.kind, path.kind == LensPathKind::kNoFreePath ? lens_->path.lastFree : path.waypoints, now);
}

void SessionController::chooseLensPathNow(Clock::time_point now, bool allowSearch,
                                          const LensPathSolverFor& solverFor) {
  lensPathNeedsChoice_ = false;
  if (!lens_ || lens_->closing || !volume_ || !lens_->settings.target) return;
  if (lens_->path.userChose) {
    setLensPathGoal(LensPathKind::kUser, lens_->path.userPath, now);
    return;
  }
  LensPathGridSolver solver;
  if (allowSearch && solverFor) {
    try {
      solver = solverFor(*volume_);
    } catch (const std::exception&) {
      solver = {};  // no placement yet (or none possible): the search runs on the CPU
    }
  }
  LensPath path;
  try {
    path = computeLensPath(*lensPathJob(true, allowSearch, {}), solver);
  } catch (const LensPathError&) {
    // A target the user moved outside the volume (or onto the eye): nothing to go round, the straight axis.
    setLensPathGoal(LensPathKind::kStraight, {}, now);
    return;
  }
  useLensPath(path, now);
}

void SessionController::takeLensPathAnswer(Clock::time_point now) {
  std::optional<LensPathAnswer> answer = lensPathService_->takeAnswer(*lensPathSlot_);
  if (!answer || answer->sequence <= lensPathShownSequence_) return;
  const std::optional<LensPathJob> current = lensPathJob(true, true, {});
  // An answer for another target, transfer function or gap is of no use; one for an earlier eye is the best
  // there is until the next.
  if (!current || lens_->path.userChose || !answer->key.sameLensAs(current->key)) return;
  lensPathShownSequence_ = answer->sequence;
  if (answer->error) {
    try {
      std::rethrow_exception(answer->error);
    } catch (const LensPathError&) {
      setLensPathGoal(LensPathKind::kStraight, {}, now);
      return;
    }
  }
  useLensPath(answer->path, now);
}

void SessionController::requestLensPath(Clock::time_point now, const LensPathGroupFor& groupFor) {
  lensPathNeedsChoice_ = false;
  if (!lens_ || lens_->closing || !volume_ || !lens_->settings.target) return;
  if (lens_->path.userChose) {
    setLensPathGoal(LensPathKind::kUser, lens_->path.userPath, now);
    return;
  }
  std::optional<LensPathJob> job = lensPathJob(false, lensPathSearchAllowed(now), groupFor);
  const bool maySearch = job->key.allowSearch;
  lensPathStillDue_ = true;
  const std::uint64_t sequence = ++lensPathSequence_;
  if (const std::optional<LensPath> cached = lensPathService_->request(*lensPathSlot_, std::move(*job), sequence)) {
    lensPathShownSequence_ = sequence;
    useLensPath(*cached, now);
  } else if (maySearch) {
    // The search interval holds from the request on: while it waits or runs, the next moves ask for the checks
    // alone, so that a session searches no more often than in the frame.
    lastLensPathSearchAt_ = now;
  }
}

void SessionController::resolveLensPathForStill(Clock::time_point now, const LensPathSolverFor& solverFor,
                                                const LensPathGroupFor& groupFor) {
  lensPathNeedsChoice_ = false;
  lensPathStillDue_ = false;
  if (!lens_ || lens_->closing || !volume_ || !lens_->settings.target) return;
  if (lens_->path.userChose) {
    setLensPathGoal(LensPathKind::kUser, lens_->path.userPath, now);
    return;
  }
  const LensPathJob job = *lensPathJob(true, true, groupFor);
  forgetLensPathAnswers();
  LensPath path;
  try {
    path = lensPathService_->resolveNow(*lensPathSlot_, job, [&](const LensPathJob& j) {
      LensPathGridSolver solver;
      if (solverFor) {
        try {
          solver = solverFor(*j.volume);
        } catch (const std::exception&) {
          solver = {};
        }
      }
      return computeLensPath(j, solver);
    });
  } catch (const LensPathError&) {
    setLensPathGoal(LensPathKind::kStraight, {}, now);
    return;
  }
  useLensPath(path, now);
}

void SessionController::advanceLensPathFade(Clock::time_point now) {
  if (!lens_ || !lens_->settings.target) return;
  LensPathMemory& memory = lens_->path;
  if (memory.fade.progress < 1.f) {
    const double seconds = std::chrono::duration<double>(now - memory.fadeAdvancedAt).count();
    memory.fade.progress =
        std::min(1.f, memory.fade.progress + static_cast<float>(seconds / LensPathLimits::kFadeSeconds));
    if (memory.fade.progress >= 1.f) lensNeedsResolve_ = true;  // the still frame's standoff for the final path
  }
  memory.fadeAdvancedAt = now;
  lens_->settings.path = memory.fade.shown(view_.camera.eye, *lens_->settings.target);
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
                                             Vec2f{f(c.px[0]), f(c.px[1])}, lensChoices(),
                                             &volume_->targetRegions);
  protocol::PickedMessage picked;
  picked.id = id;
  picked.hit = selection.hit;
  if (selection.hit) {
    const bool fovAuto = lens_ && lens_->fovAuto;
    lens_ = LensState{selection.lens->settings, fovAuto, false, {}, std::nullopt};
    rememberGap();
    lensPathNeedsChoice_ = false;  // the pick's axis: straight, and free up to the target
    lensPathStillDue_ = false;
    forgetLensPathAnswers();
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
            volumeJustOpened_ = true;
            view_ = defaultView(*volume_, c.width, c.height);
            lens_.reset();
            animation_ = {};
            progress_ = 1.f;
          },
          [&](const CameraCommand& c) {
            requireOpen();
            applyCamera(c);
            followTarget();
            lensNeedsResolve_ = lens_.has_value();
            lensPathNeedsChoice_ = lens_.has_value();
          },
          [&](const TransferFunctionCommand& c) {
            requireOpen();
            view_.transferFunction = toRender(c.transferFunction);
            lensNeedsResolve_ = lens_.has_value();
            lensPathNeedsChoice_ = lens_.has_value();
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
            lens.settings.targetBoundsMm.reset();
            // An explicit target: its own gap, seen from here; no longer the candidate's.
            lens.candidate.reset();
            rememberGap();
            lensNeedsResolve_ = true;
            lensPathNeedsChoice_ = true;
          },
          [&](const LensPathCommand& c) {
            LensState& lens = requireLens();
            lens.path.userChose = !c.path.isAuto;
            lens.path.userPath.clear();
            for (const auto& p : c.path.waypoints) lens.path.userPath.push_back(toRender(p));
            forgetLensPathAnswers();
            if (lens.path.userChose) {
              // The user's own path shows at once, as given.
              lens.path.kind = LensPathKind::kUser;
              lens.path.goal = lens.path.userPath;
              lens.path.fade = LensPathFade{lens.path.userPath, lens.path.userPath, 1.f};
              lens.settings.path = lens.path.userPath;
              lensNeedsResolve_ = true;
            } else {
              lensPathNeedsChoice_ = true;
            }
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
          [&](const QualityCommand& c) { quality_ = protocol::applyQuality(quality_, c); },
          [&](const LensCandidatesCommand&) { applyLensCandidates(command.id, out); },
          [&](const LensCandidateCommand& c) { applyLensCandidate(command.id, c, now, out); },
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

protocol::StateMessage SessionController::stateMessage() const {
  protocol::StateMessage state;
  state.id = lastCommandId_;
  state.volume = volume_ ? volume_->id : std::string();
  state.view = toProtocol(view_);
  state.view.lens.reset();
  if (lens_ && !lens_->closing) {
    LensSettings shown = lens_->settings;
    shown.progress = 1.f;
    state.view.lens = toProtocol(shown);
    // The user's choice ("auto" or their waypoints); the path in use is lensPath.
    state.view.lens->path = protocol::LensPathChoice{};
    if (lens_->path.userChose) {
      state.view.lens->path.isAuto = false;
      for (const Vec3f& p : lens_->path.userPath) state.view.lens->path.waypoints.push_back(toProtocol(p));
    }
    state.lensPath = toProtocol(lens_->path.kind, lens_->path.goal);
    state.lensFovAuto = lens_->fovAuto;
    state.lensCandidate = lens_->candidate;
  }
  state.lensAnimating = animation_.active;
  state.lensRadiusRangePx = {clampLensRadiusPx(0.f, view_.width, view_.height),
                             clampLensRadiusPx(INFINITY, view_.width, view_.height)};
  state.quality = quality_;
  return state;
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
  // The first frame of a volume just opened (an interactive one) shows the bag without waiting for its tables; a
  // still frame always waits, so that the picture settled on is the same either way.
  p.waitsForTables = !(interactive && volumeJustOpened_);
  volumeJustOpened_ = false;
  (void)now;
  return p;
}

StepOutput SessionController::step(Clock::time_point now, const LensPathSolverFor& solverFor,
                                   const LensPathGroupFor& groupFor) {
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
    if (mustWaitForCandidates(q.command)) {
      if (waitingCandidateCommands_.size() >= kMaxWaitingCandidateCommands) {
        const protocol::ProtocolError error(ec::kBusy, "too many candidate commands wait for the search already");
        out.replies.push_back(protocol::errorMessageJson(error, q.command.id).dump());
        ++out.commandErrors;
      } else {
        waitingCandidateCommands_.push_back({q, now + candidates_->settings().waitBound()});
      }
      continue;
    }
    applied = applyQueued(q, now, out) || applied;
  }
  applied = applyWaitingCandidateCommands(now, out) || applied;
  // A waiting candidate command looks at its search again soon, however quiet the session is.
  auto wakeForCandidates = [&] {
    if (waitingCandidateCommands_.empty()) return;
    const Clock::time_point at = std::max(now, std::min(now + kCandidatePollInterval,
                                                        waitingCandidateCommands_.front().deadline));
    out.wakeAt = out.wakeAt ? std::min(*out.wakeAt, at) : at;
  };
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

  if (!volume_) {
    wakeForCandidates();
    return out;
  }
  // A fade between two paths renders frames of its own, at the animation's rate.
  const bool fadeFrame = lensPathFading() && now >= nextFadeFrameAt_;
  enum class FrameKind { kNone, kInteractive, kStill };
  FrameKind kind = FrameKind::kNone;
  if (dirty_ || animationFrame || fadeFrame) {
    kind = FrameKind::kInteractive;
  } else if (stillPending_ && !animation_.active && !lensPathFading() && now >= lastActivity_ + timing_.stillDelay) {
    kind = FrameKind::kStill;
  }

  // The automatic path follows the camera, the target and the transfer function on every frame; its grid search
  // runs at most every lensPathSearchInterval while input continues (the frames in between keep the last path),
  // and may always run before the still frame. With a path service the choice runs on its path workers: the
  // frame shows the path in use and a later one the answer; the still frame has the path for its own eye.
  if (kind != FrameKind::kNone) {
    try {
      if (!lensPathService_) {
        if (lensPathNeedsChoice_) {
          chooseLensPathNow(now, kind == FrameKind::kStill || lensPathSearchAllowed(now), solverFor);
        }
      } else if (lens_ && !lens_->closing) {
        takeLensPathAnswer(now);
        if (kind == FrameKind::kStill && (lensPathNeedsChoice_ || lensPathStillDue_)) {
          resolveLensPathForStill(now, solverFor, groupFor);
        } else if (lensPathNeedsChoice_) {
          requestLensPath(now, groupFor);
        }
      }
    } catch (const std::exception& e) {
      lensPathNeedsChoice_ = false;
      lensPathStillDue_ = false;
      out.replies.push_back(
          protocol::errorMessageJson(protocol::ProtocolError(ec::kRenderFailed, e.what()), lastCommandId_).dump());
    }
  }
  // A still frame is what the session settles on (and what a bag's audit trail records): when its path changed,
  // the fade runs first and the still frame follows it.
  if (kind == FrameKind::kStill && lensPathFading()) kind = FrameKind::kInteractive;
  if (kind != FrameKind::kNone && lens_ && !lens_->closing) advanceLensPathFade(now);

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
    out.stateMessage = stateMessage();
    out.state = protocol::toJson(*out.stateMessage).dump();
    sendState_ = false;
  }

  const auto animationFrameTime =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / timing_.maxAnimationFps));
  if (kind == FrameKind::kInteractive) {
    out.frame = plan(true, now);
    dirty_ = false;
    stillPending_ = true;
    lastActivity_ = now;
    if (animation_.active) nextAnimationFrameAt_ = now + animationFrameTime;
    if (lensPathFading()) nextFadeFrameAt_ = now + animationFrameTime;
  } else if (kind == FrameKind::kStill) {
    out.frame = plan(false, now);
    stillPending_ = false;
  }

  // The still frame waits for the lens animation and for a path's fade.
  if (animation_.active) out.wakeAt = std::min(nextAnimationFrameAt_, animation_.start + animation_.duration);
  if (lensPathFading()) out.wakeAt = out.wakeAt ? std::min(*out.wakeAt, nextFadeFrameAt_) : nextFadeFrameAt_;
  if (!out.wakeAt && stillPending_) out.wakeAt = lastActivity_ + timing_.stillDelay;
  if (out.wakeAt && *out.wakeAt < now) out.wakeAt = now;
  wakeForCandidates();
  return out;
}

bool SessionController::applyQueued(const Queued& q, Clock::time_point now, StepOutput& out) {
  try {
    apply(q.command, now, out);
    lastCommandId_ = q.command.id;
    out.applied.push_back(q.command);
    if (!oldestUnshownInput_) oldestUnshownInput_ = q.arrivedAt;
    return true;
  } catch (const protocol::ProtocolError& e) {
    out.replies.push_back(protocol::errorMessageJson(e, q.command.id).dump());
    ++out.commandErrors;
  } catch (const std::exception& e) {
    // FrameError from picking or lens resolution: the view cannot do what was asked, the session goes on.
    const protocol::ProtocolError error(ec::kRenderFailed, e.what());
    out.replies.push_back(protocol::errorMessageJson(error, q.command.id).dump());
    ++out.commandErrors;
  }
  return false;
}

}  // namespace unveil::session

// A session's view state and pacing, without sockets: commands in, replies and frame plans out.
// The transport queues commands from its I/O thread; a render worker calls step(), which applies every queued
// command at once (coalescing), advances the lens animation and decides whether a frame is due and at what quality.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "protocol/session_messages.h"
#include "render/frame.h"
#include "render/lens/lens_path.h"
#include "render/view/render_view.h"
#include "session/lens_path_service.h"
#include "session/service_limits.h"
#include "session/volume_registry.h"

namespace unveil::session {

using Clock = std::chrono::steady_clock;

class CandidateCache;

// A frame the worker is to render now.
struct FramePlan {
  VolumeHandle volume;
  RenderView view;  // at the size to render (reduced while interacting); its lens, if any, fully resolved
  int jpegQuality = 0;
  std::uint16_t flags = 0;  // protocol::FrameHeader::Flags
  std::uint64_t frameId = 0;
  std::uint64_t lastCommandId = 0;
  int viewWidth = 0;
  int viewHeight = 0;
  std::optional<Clock::time_point> oldestInputAt;  // the earliest command this frame is the first to show
  // Also hash the frame's pixels (SHA-256 of the RGBA bytes before encoding), for the audit trail of a bag.
  bool hashPixels = false;
  // False for the first frame after a volume opens: it renders with the backend's per-volume tables built already
  // (PreparedFrame::waitsForTables), so that the bag shows at once; the frames after it build them.
  bool waitsForTables = true;
};

struct StepOutput {
  std::vector<std::string> replies;  // text messages, in order
  std::optional<std::string> state;  // the state reply; a newer one may replace it while it waits to be sent
  // What `state` was written from, typed: the audit trail of a bag takes its view from here.
  std::optional<protocol::StateMessage> stateMessage;
  std::optional<FramePlan> frame;
  std::optional<Clock::time_point> wakeAt;  // call step() again then (animation frame, or the still frame)
  std::uint64_t commandErrors = 0;
  // The commands applied in this step, in order (those refused are not), for the audit trail of a bag.
  std::vector<protocol::SessionCommand> applied;
  // The candidates lens.candidate opened the lens on in this step, for the audit trail of a bag
  // (candidate.shown).
  struct ShownCandidate {
    std::string volumeId;
    int index = 0;
    std::string materialClass;
    float score = 0.f;
    Vec3f anchorMm;
  };
  std::vector<ShownCandidate> candidatesShown;
};

class SessionController {
 public:
  using VolumeLookup = std::function<VolumeHandle(const std::string&)>;
  // The solver of the lens path search for a volume: the backend's where the volume is resident (on the card for
  // CUDA); an empty solver means the CPU's.
  using LensPathSolverFor = std::function<LensPathGridSolver(const VolumeRecord&)>;
  // The device group whose card may solve the session's lens path searches on a path worker (-1: the host).
  using LensPathGroupFor = std::function<int(const VolumeRecord&)>;

  SessionController(VolumeLookup lookup, protocol::ProtocolLimits limits, SessionTiming timing);

  // Thread-safe; cheap. The command is applied at the next step().
  void enqueue(protocol::SessionCommand command, Clock::time_point arrivedAt);
  void volumeRemoved(const std::string& id);
  bool hasQueuedInput() const;

  // The automatic lens path is computed on `service`'s path workers instead of in the frame (null, the
  // default: in the frame, on the caller's thread). Call before the first step; the service outlives the steps.
  void useLensPathService(LensPathService* service);
  // lens.candidates and lens.candidate take the open volume's candidates from `candidates` (null, the default:
  // they answer candidates_unavailable). A command that comes while the volume's search runs waits for it, in the
  // session's steps (never blocking a worker), at most CandidateCacheSettings::waitBound(); view commands sent
  // after it are not held up. Call before the first step; the cache outlives the steps.
  void useCandidates(CandidateCache* candidates);
  // Candidate commands waiting for their volume's search at once; beyond it: busy.
  static constexpr std::size_t kMaxWaitingCandidateCommands = 8;
  // While one waits, the session looks at the search this often.
  static constexpr std::chrono::milliseconds kCandidatePollInterval{20};
  // lens.candidate's lens is this much wider than the candidate's bounding sphere where the anchor lies, and at
  // least kCandidateMinLensRadiusPx (both within the lens's radius range).
  static constexpr float kCandidateLensMargin = 1.25f;
  // A thin item is often found in parts, the rest of it too faint to be a candidate at all (a blade's rim at
  // coarse voxels): a lens sized by the part that ranked leaves the rest of the item outside, where the occluder
  // in front still hides it (bench/RESULTS.md, the tour). The lens opens at least as wide as a double-click's.
  static constexpr float kCandidateMinLensRadiusPx = LensSettings::kDefaultRadiusPx;

  // Not thread-safe with itself (the render service never runs a client twice at once). `solverFor` is called
  // only when a lens path search may run in the call (in the frame, or the still frame's own), `groupFor` when a
  // request goes to the path workers; both during the call.
  StepOutput step(Clock::time_point now, const LensPathSolverFor& solverFor = {},
                  const LensPathGroupFor& groupFor = {});

  // For tests and stats; call only between steps.
  bool isOpen() const { return volume_ != nullptr; }
  bool lensOpen() const { return lens_.has_value(); }
  bool animating() const { return animation_.active; }
  float lensProgress() const { return progress_; }
  // The open lens's path: what it uses (the fade's goal), and how many grid searches the paths it took came from
  // (with a path service, a search shared with other sessions counts for each).
  std::optional<LensPathKind> lensPathKind() const;
  std::uint64_t lensPathSearches() const { return lensPathSearches_; }
  // With a path service: whether the path in use is the one for the current eye exactly (the still frame's).
  bool lensPathExact() const { return !lensPathStillDue_ && !lensPathNeedsChoice_; }
  // The candidate the open lens was opened on by lens.candidate (its target not moved since).
  std::optional<int> lensCandidate() const;

 private:
  struct Queued {
    protocol::SessionCommand command;
    Clock::time_point arrivedAt;
  };
  // The lens's centre line: the user's choice, the gap kept when the lens opened (or its target was moved), the
  // path chosen last and the fade towards it. The path shown goes in LensState::settings.path.
  struct LensPathMemory {
    bool userChose = false;        // the user's waypoints ([] included) win over the automatic path
    std::vector<Vec3f> userPath;
    LensGap gap;
    LensPathKind kind = LensPathKind::kStraight;
    std::vector<Vec3f> goal;       // waypoints of the path in use, which the fade reaches
    std::vector<Vec3f> lastFree;   // of the last free choice; kept when nothing is free
    LensPathFade fade;
    Clock::time_point fadeAdvancedAt{};
  };
  struct LensState {
    LensSettings settings;  // target, standoffMm and fovDegrees resolved (lensIsExplicit)
    bool fovAuto = false;
    bool closing = false;
    LensPathMemory path;
    std::optional<int> candidate;  // opened by lens.candidate on this candidate
  };
  // A candidate command waiting for its volume's search, until `deadline`.
  struct WaitingCandidateCommand {
    Queued queued;
    Clock::time_point deadline;
  };
  struct Animation {
    bool active = false;
    float from = 0.f;
    float to = 1.f;
    Clock::time_point start;
    Clock::duration duration{};
    float at(Clock::time_point now) const;
    bool doneAt(Clock::time_point now) const { return now - start >= duration; }
  };

  void apply(const protocol::SessionCommand& command, Clock::time_point now, StepOutput& out);
  // apply() with its errors as replies; true when the command was applied.
  bool applyQueued(const Queued& queued, Clock::time_point now, StepOutput& out);
  // A candidate command that must wait: its volume's search runs, or an earlier candidate command waits.
  bool mustWaitForCandidates(const protocol::SessionCommand& command);
  // The waiting candidate commands whose search is done (or whose wait is over), in order.
  bool applyWaitingCandidateCommands(Clock::time_point now, StepOutput& out);
  void applyLensCandidates(std::uint64_t id, StepOutput& out);
  void applyLensCandidate(std::uint64_t id, const protocol::LensCandidateCommand& command, Clock::time_point now,
                          StepOutput& out);
  void applyCamera(const protocol::CameraCommand& command);
  void applyLensSelect(std::uint64_t id, const protocol::LensSelectCommand& command, Clock::time_point now,
                       StepOutput& out);
  LensState& requireLens();
  void requireOpen() const;
  void resolveLensNow(Clock::time_point now);
  // Gap memory for the lens's target seen from the current eye (on opening and when the target moves).
  void rememberGap();
  // The automatic path for the current eye, target and transfer function; the grid search only when allowed.
  void chooseLensPathNow(Clock::time_point now, bool allowSearch, const LensPathSolverFor& solverFor);
  // What the path is for now: the eye exact or rounded (lensPathEye). Null without an automatic path to choose.
  std::optional<LensPathJob> lensPathJob(bool exactEye, bool allowSearch, const LensPathGroupFor& groupFor) const;
  bool lensPathSearchAllowed(Clock::time_point now) const;
  // Takes a chosen path into use: the search's count, a deferred search kept for later, else the goal (a
  // kNoFreePath answer keeps the last free path).
  void useLensPath(const LensPath& path, Clock::time_point now);
  // With a path service: the newest answer for the lens as it is, taken into use; a request for the current eye
  // (never waits); the still frame's path for its own eye (waits for it, or computes it here).
  void takeLensPathAnswer(Clock::time_point now);
  void requestLensPath(Clock::time_point now, const LensPathGroupFor& groupFor);
  void resolveLensPathForStill(Clock::time_point now, const LensPathSolverFor& solverFor,
                               const LensPathGroupFor& groupFor);
  // A path the user chose, or one no answer still under way may replace.
  void forgetLensPathAnswers() { lensPathShownSequence_ = ++lensPathSequence_; }
  void setLensPathGoal(LensPathKind kind, const std::vector<Vec3f>& waypoints, Clock::time_point now);
  bool lensPathFading() const;
  void advanceLensPathFade(Clock::time_point now);
  void followTarget();
  void clampLensRadius();
  // The lens as a new pick would keep it: the user's choices, with the automatic values automatic again.
  LensSettings lensChoices() const;
  void dropVolume(StepOutput& out);
  RenderView fullView(bool withLens) const;
  FramePlan plan(bool interactive, Clock::time_point now);
  protocol::StateMessage stateMessage() const;

  VolumeLookup lookup_;
  protocol::ProtocolLimits limits_;
  SessionTiming timing_;

  mutable std::mutex queueMutex_;
  std::vector<Queued> queue_;
  std::vector<std::string> removedVolumes_;

  VolumeHandle volume_;
  RenderView view_;  // everything but the lens, in the renderer's form; converted only when a state is written
  std::optional<LensState> lens_;
  bool lensNeedsResolve_ = false;
  bool lensPathNeedsChoice_ = false;
  LensPathService* lensPathService_ = nullptr;
  CandidateCache* candidates_ = nullptr;
  std::deque<WaitingCandidateCommand> waitingCandidateCommands_;
  // The candidate this session showed last, of which volume: where "next" and "previous" go on from.
  std::string lastCandidateVolume_;
  int lastCandidate_ = 0;
  std::shared_ptr<LensPathService::Slot> lensPathSlot_;
  std::uint64_t lensPathSequence_ = 0;       // of the newest request
  std::uint64_t lensPathShownSequence_ = 0;  // of the answer in use: older ones are dropped
  bool lensPathStillDue_ = false;            // the path in use was chosen for a rounded eye
  std::optional<Clock::time_point> lastLensPathSearchAt_;
  std::uint64_t lensPathSearches_ = 0;
  Clock::time_point nextFadeFrameAt_{};
  float progress_ = 1.f;
  Animation animation_;
  protocol::QualitySettings quality_;
  bool dirty_ = false;
  bool stillPending_ = false;
  bool volumeJustOpened_ = false;  // the next frame is the first of the volume opened: it waits for no table
  bool sendState_ = false;
  std::uint64_t lastCommandId_ = 0;
  std::uint64_t frameId_ = 0;
  Clock::time_point lastActivity_{};
  Clock::time_point lastResolveAt_{};
  Clock::time_point nextAnimationFrameAt_{};
  std::optional<Clock::time_point> oldestUnshownInput_;
};

}  // namespace unveil::session

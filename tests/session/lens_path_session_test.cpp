// A session's automatic lens path: the gap kept when the lens opens, the path chosen while the camera orbits and
// reported in `state`, the user's path winning, no free path, and the search's throttle (an injected clock); with
// path workers, frames that keep the path in use while its search runs, the still frame's own path, searches
// shared between sessions and a waiting search replaced (searches held at a gate: orders, not timings).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>

#include "protocol/json_guard.h"
#include "protocol/view_json.h"
#include "render/core/camera.h"
#include "render/demo/gap_scenes.h"
#include "session/frame_pipeline.h"
#include "session/lens_path_service.h"
#include "session/session_controller.h"
#include "session/view_conversion.h"

namespace unveil::session {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

constexpr int kSizePx = 128;
constexpr float kLensRadiusPx = 36.f;  // the lens path tests' geometry (GapOrbitSettings)

json transferFunctionCommand(const TransferFunction& tf, std::uint64_t id) {
  json j = protocol::toJson(toProtocol(tf));
  j["type"] = "transferFunction";
  j["id"] = id;
  return j;
}

json cameraSetCommand(const CameraSettings& camera, std::uint64_t id) {
  json j = protocol::toJson(toProtocol(camera));
  j["type"] = "camera";
  j["id"] = id;
  return j;
}

// A session on one volume, stepped with its own clock.
class LensPathSession {
 public:
  LensPathSession(std::shared_ptr<VolumeRecord> volume, SessionTiming timing = {},
                  LensPathService* paths = nullptr)
      : volume_(std::move(volume)),
        controller_([this](const std::string& id) { return id == volume_->id ? volume_ : nullptr; },
                    protocol::ProtocolLimits{}, timing) {
    controller_.useLensPathService(paths);
  }

  void send(const json& command) {
    // As a client sends it: text (the parser reads integers as JSON text gives them).
    controller_.enqueue(protocol::parseSessionCommandText(command.dump(), protocol::ProtocolLimits{}), now_);
  }
  std::uint64_t nextId() { return ++id_; }

  // One step at `now`, keeping the last state, the last full-size (still) frame and the replies.
  StepOutput step() {
    StepOutput out = controller_.step(now_);
    if (out.frame) lastFrame_ = out.frame;
    if (out.state) lastState_ = json::parse(*out.state);
    if (out.frame && out.frame->view.width == kSizePx) lastStill_ = out.frame;
    if (out.frame && out.frame->view.lens) framePaths_.push_back(out.frame->view.lens->path);
    for (const auto& r : out.replies) replies_.push_back(json::parse(r));
    return out;
  }

  // Steps at the wake times until nothing more is due (the still frame included).
  void settle() {
    for (int i = 0; i < 2000; ++i) {
      const StepOutput out = step();
      if (!out.wakeAt) return;
      now_ = std::max(now_, *out.wakeAt);
    }
    ADD_FAILURE() << "the session never settled";
  }

  void advance(Clock::duration d) { now_ += d; }

  void open(const CameraSettings& camera, const TransferFunction& tf) {
    send({{"type", "open"}, {"id", nextId()}, {"volume", volume_->id}, {"width", kSizePx}, {"height", kSizePx}});
    send(cameraSetCommand(camera, nextId()));
    send(transferFunctionCommand(tf, nextId()));
    settle();
  }

  // A double-click where `point` projects, then the lens radius of the lens path tests.
  void pickAt(Vec3f point) {
    const CameraSettings& c = lastCamera();
    const CameraFrame frame = makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, kSizePx, kSizePx);
    Vec2f px{0.5f * kSizePx, 0.5f * kSizePx};
    ASSERT_TRUE(projectToScreen(frame, point, px));
    send({{"type", "lens.select"}, {"id", nextId()}, {"px", {px.x, px.y}}});
    send({{"type", "lens.radius"}, {"id", nextId()}, {"radiusPx", kLensRadiusPx}});
    settle();
  }

  CameraSettings lastCamera() const {
    return toRender(protocol::parseCameraDescription(lastState_.at("view").at("camera"), protocol::ProtocolLimits{}));
  }
  std::string pathKind() const { return lastState_.at("lens").at("path").at("kind").get<std::string>(); }
  json pathWaypoints() const { return lastState_.at("lens").at("path").at("waypoints"); }

  SessionController& controller() { return controller_; }
  const json& state() const { return lastState_; }
  const std::optional<FramePlan>& still() const { return lastStill_; }
  const std::optional<FramePlan>& lastFrame() const { return lastFrame_; }
  const std::vector<json>& replies() const { return replies_; }
  std::vector<std::vector<Vec3f>>& framePaths() { return framePaths_; }

 private:
  std::shared_ptr<VolumeRecord> volume_;
  SessionController controller_;
  Clock::time_point now_ = Clock::now();
  std::uint64_t id_ = 0;
  json lastState_;
  std::optional<FramePlan> lastStill_;
  std::optional<FramePlan> lastFrame_;
  std::vector<json> replies_;
  std::vector<std::vector<Vec3f>> framePaths_;
};

class GapSceneSession : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    GapSceneSpec spec;
    spec.kind = GapSceneKind::kCylindersAroundStar;
    spec.layers = 2;
    scene_ = std::make_unique<GapScene>(makeGapScene(spec));
    volume_ = std::make_shared<VolumeRecord>("gap-scene", scene_->withTarget);
  }
  static void TearDownTestSuite() {
    volume_.reset();
    scene_.reset();
  }

  // The lens's share of the target in the session's last still frame, and the straight axis's share with the
  // same lens (its standoff resolved for the straight axis).
  static LensShare shareOf(const FramePlan& still) { return lensVisibleShare(*scene_, still.view); }
  static LensShare straightShareOf(const FramePlan& still) {
    RenderView view = still.view;
    view.lens->path.clear();
    view.lens->standoffMm.reset();
    view.lens = resolveLens(scene_->withTarget, view).settings;
    return lensVisibleShare(*scene_, view);
  }

  static inline std::unique_ptr<GapScene> scene_;
  static inline std::shared_ptr<VolumeRecord> volume_;
};

// The walk-through: open the lens through the gap, orbit in 5 degree steps up to 20. The state's path
// leaves the straight axis once the axis is blocked, and the lens keeps showing the target; the straight axis
// with the same lens loses it (so the test could fail).
TEST_F(GapSceneSession, OrbitingKeepsTheTargetInTheLensThroughTheGap) {
  LensPathSession session(volume_);
  session.open(scene_->camera, scene_->transferFunction);
  session.pickAt(scene_->targetCenterMm);
  ASSERT_TRUE(session.controller().lensOpen());
  EXPECT_EQ(session.pathKind(), "straight");
  EXPECT_TRUE(session.pathWaypoints().empty());
  EXPECT_EQ(session.state().at("view").at("lens").at("path"), "auto") << "the automatic path is the default";
  ASSERT_TRUE(session.still().has_value());
  EXPECT_GE(shareOf(*session.still()).share, 0.85f);

  bool leftTheAxis = false;
  float straightAt20 = 1.f;
  for (int degrees = 5; degrees <= 20; degrees += 5) {
    session.send({{"type", "camera"}, {"id", session.nextId()}, {"orbit", {5, 0}}});
    session.settle();
    const std::string kind = session.pathKind();
    ASSERT_TRUE(kind == "straight" || kind == "through-gap" || kind == "searched") << kind << " at " << degrees;
    if (kind != "straight") {
      leftTheAxis = true;
      EXPECT_FALSE(session.pathWaypoints().empty()) << degrees;
      // The frames carry the path reported (the fade has reached it by the still frame).
      ASSERT_TRUE(session.still().has_value());
      const std::vector<Vec3f>& shown = session.still()->view.lens->path;
      ASSERT_EQ(shown.size(), session.pathWaypoints().size());
      for (std::size_t i = 0; i < shown.size(); ++i) {
        for (int c = 0; c < 3; ++c) {
          EXPECT_NEAR(session.pathWaypoints()[i][c].get<double>(), (&shown[i].x)[c], 1e-3);
        }
      }
    }
    const LensShare share = shareOf(*session.still());
    EXPECT_GT(share.targetPixels, 50) << degrees;
    EXPECT_GE(share.share, 0.85f) << "orbit " << degrees << " degrees, path " << kind;
    if (degrees == 20) straightAt20 = straightShareOf(*session.still()).share;
  }
  EXPECT_TRUE(leftTheAxis) << "20 degrees of orbit block the straight axis of this scene";
  EXPECT_EQ(session.controller().lensPathKind() != LensPathKind::kStraight, true);
  EXPECT_LT(straightAt20, 0.5f) << "the straight axis loses the target";
  // No search was needed: the kept gap served.
  EXPECT_EQ(session.pathKind(), "through-gap");
}

// The fade: a new path comes in over several frames, never in one jump.
TEST_F(GapSceneSession, ANewPathFadesInOverSeveralFrames) {
  LensPathSession session(volume_);
  session.open(scene_->camera, scene_->transferFunction);
  session.pickAt(scene_->targetCenterMm);
  session.framePaths().clear();
  session.send({{"type", "camera"}, {"id", session.nextId()}, {"orbit", {15, 0}}});
  session.settle();
  ASSERT_EQ(session.pathKind(), "through-gap");
  const auto& paths = session.framePaths();
  std::set<std::vector<float>> distinct;
  for (const auto& path : paths) {
    std::vector<float> flat;
    for (const Vec3f& p : path) flat.insert(flat.end(), {p.x, p.y, p.z});
    distinct.insert(flat);
  }
  // The straight axis, the goal, and frames in between.
  EXPECT_GE(distinct.size(), 4u) << "frames rendered: " << paths.size();
}

// A user's lens.path wins over the automatic one until "auto" gives it back.
TEST_F(GapSceneSession, TheUsersPathWinsUntilAutoIsAskedFor) {
  LensPathSession session(volume_);
  session.open(scene_->camera, scene_->transferFunction);
  session.pickAt(scene_->targetCenterMm);
  const Vec3f waypoint = scene_->targetCenterMm + Vec3f{0.f, 0.f, 30.f};
  session.send({{"type", "lens.path"}, {"id", session.nextId()}, {"waypoints", {{waypoint.x, waypoint.y, waypoint.z}}}});
  session.settle();
  EXPECT_EQ(session.pathKind(), "user");
  ASSERT_EQ(session.pathWaypoints().size(), 1u);
  EXPECT_EQ(session.state().at("view").at("lens").at("path").size(), 1u);
  const std::uint64_t searches = session.controller().lensPathSearches();
  for (int i = 0; i < 4; ++i) {
    session.send({{"type", "camera"}, {"id", session.nextId()}, {"orbit", {5, 0}}});
    session.settle();
    EXPECT_EQ(session.pathKind(), "user");
    ASSERT_TRUE(session.still().has_value());
    ASSERT_EQ(session.still()->view.lens->path.size(), 1u);
    EXPECT_EQ(length(session.still()->view.lens->path[0] - waypoint), 0.f) << "the user's waypoint as given";
  }
  EXPECT_EQ(session.controller().lensPathSearches(), searches) << "a user's path needs no search";

  // An explicit [] is the user's straight axis: it stays even where the automatic path would bend.
  session.send({{"type", "lens.path"}, {"id", session.nextId()}, {"waypoints", json::array()}});
  session.settle();
  EXPECT_EQ(session.pathKind(), "user");
  EXPECT_TRUE(session.still()->view.lens->path.empty());
  EXPECT_EQ(session.state().at("view").at("lens").at("path"), json::array());

  session.send({{"type", "lens.path"}, {"id", session.nextId()}, {"waypoints", "auto"}});
  session.settle();
  EXPECT_EQ(session.pathKind(), "through-gap") << "20 degrees from the pick: the kept gap again";
  EXPECT_EQ(session.state().at("view").at("lens").at("path"), "auto");
}

TEST_F(GapSceneSession, HostileLensPathCommandsAreRefused) {
  LensPathSession session(volume_);
  session.open(scene_->camera, scene_->transferFunction);
  const protocol::ProtocolLimits limits;
  auto codeOf = [&](const json& command) -> std::string {
    try {
      protocol::parseSessionCommandText(command.dump(), limits);
    } catch (const protocol::ProtocolError& e) {
      return e.code();
    }
    return "accepted";
  };
  EXPECT_EQ(codeOf({{"type", "lens.path"}, {"id", 1}, {"waypoints", "straight"}}), "invalid_field");
  EXPECT_EQ(codeOf({{"type", "lens.path"}, {"id", 1}, {"waypoints", 4}}), "wrong_type");
  EXPECT_EQ(codeOf({{"type", "lens.path"}, {"id", 1}, {"waypoints", {{1, 2, 1e30}}}}), "out_of_range");
  // Valid, but no lens is open: the session answers no_lens and goes on.
  session.send({{"type", "lens.path"}, {"id", 99}, {"waypoints", "auto"}});
  session.settle();
  ASSERT_FALSE(session.replies().empty());
  EXPECT_EQ(session.replies().back().at("error").at("code"), "no_lens");
}

// A sphere sealed in a box of its own density, 48^3 voxels of 1 mm; the box's face towards the eye has one hole
// off the axis, filled with material of a lower value: a transfer function from kClearBelow leaves it open, one
// from kWallFrom closes it.
constexpr float kWallValue = 0.8f;
constexpr float kHoleFillValue = 0.5f;
constexpr float kClearBelow = 0.6f;
constexpr float kWallFrom = 0.4f;
const Vec3f kSphereCenter{24, 32, 24};

std::shared_ptr<VolumeRecord> sealedScene() {
  constexpr int n = 48;
  Volume v(VoxelType::kFloat32, Vec3i{n, n, n}, Vec3f{1, 1, 1});
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f};
        const Vec3f d = p - kSphereCenter;
        const float box = std::max({std::fabs(d.x), std::fabs(d.y), std::fabs(d.z)});
        float value = 0.f;
        if (length(d) < 5.f || (box > 9.f && box < 12.f)) value = kWallValue;
        if (d.y < -9.f && d.y > -12.f && std::hypot(d.x - 6.f, d.z) < 3.f) value = kHoleFillValue;
        v.setRaw(x, y, z, value);
      }
  v.setValueRange(0.f, 1.f);
  return std::make_shared<VolumeRecord>("sealed", std::move(v));
}

TransferFunction opaqueFrom(float threshold) {
  const Vec4f rgba{1.f, 0.8f, 0.5f, 0.9f};
  TransferFunction tf;
  tf.points = {{0.f, Vec4f{0, 0, 0, 0}}, {threshold - 1e-3f, Vec4f{0, 0, 0, 0}}, {threshold, rgba}, {1.f, rgba}};
  return tf;
}

const CameraSettings kSealedCamera{Vec3f{24, -120, 24}, Vec3f{24, 24, 24}, Vec3f{0, 0, 1}, 30.f};

// The lens opened on the box's front, then its focal point pushed through it onto the sphere: an explicit target
// behind a wall, with no gap on its axis. Only a search finds the hole.
void openBehindTheWall(LensPathSession& session) {
  session.open(kSealedCamera, opaqueFrom(kClearBelow));
  session.pickAt(Vec3f{24, 20.5f, 24});
  ASSERT_TRUE(session.controller().lensOpen());
  const float wallDepth = session.state().at("view").at("lens").at("target")[1].get<float>();
  ASSERT_LT(wallDepth, 23.f) << "the pick lands on the box's front";
  session.send({{"type", "lens.focus"}, {"id", session.nextId()}, {"dDepthMm", kSphereCenter.y - wallDepth}});
  session.settle();
}

TEST(LensPathSessionSearch, AnExplicitTargetBehindAWallIsReachedBySearchAndNoFreePathKeepsTheLast) {
  LensPathSession session(sealedScene());
  openBehindTheWall(session);
  ASSERT_EQ(session.pathKind(), "searched");
  const json searched = session.pathWaypoints();
  ASSERT_FALSE(searched.empty());
  EXPECT_GE(session.controller().lensPathSearches(), 1u);

  // The hole's filling becomes a wall: nothing free reaches the target; the state says so and the last free path
  // stays in use.
  session.send(transferFunctionCommand(opaqueFrom(kWallFrom), session.nextId()));
  session.settle();
  EXPECT_EQ(session.pathKind(), "no-free-path");
  EXPECT_EQ(session.pathWaypoints(), searched);
  ASSERT_TRUE(session.still().has_value());
  EXPECT_EQ(session.still()->view.lens->path.size(), searched.size());

  // Open again: a free path is found and reported.
  session.send(transferFunctionCommand(opaqueFrom(kClearBelow), session.nextId()));
  session.settle();
  EXPECT_EQ(session.pathKind(), "searched");
}

// The throttle: a burst of camera moves 20 ms apart searches at most once per lensPathSearchInterval (frames in
// between keep the last path), and the still frame after it once more at most. With an interval of zero, every
// move searches: the setting is what limits them.
TEST(LensPathSessionSearch, SearchesAreThrottledWhileTheCameraMoves) {
  auto burst = [](std::chrono::milliseconds interval, std::uint64_t& inBurst, std::uint64_t& afterBurst) {
    SessionTiming timing;
    timing.lensPathSearchInterval = interval;
    LensPathSession session(sealedScene(), timing);
    openBehindTheWall(session);
    ASSERT_EQ(session.pathKind(), "searched");
    session.advance(1s);
    const std::uint64_t before = session.controller().lensPathSearches();
    constexpr int kMoves = 10;
    for (int i = 0; i < kMoves; ++i) {
      session.send({{"type", "camera"}, {"id", session.nextId()}, {"orbit", {0.5, 0}}});
      const StepOutput out = session.step();
      EXPECT_TRUE(out.frame.has_value()) << "every move renders a frame";
      session.advance(20ms);
    }
    inBurst = session.controller().lensPathSearches() - before;
    session.settle();
    afterBurst = session.controller().lensPathSearches() - before - inBurst;
  };
  std::uint64_t inBurst = 0, afterBurst = 0;
  burst(100ms, inBurst, afterBurst);
  // Moves at 0, 20, ..., 180 ms: searches at 0 and 100 ms.
  EXPECT_EQ(inBurst, 2u);
  EXPECT_LE(afterBurst, 1u);
  burst(0ms, inBurst, afterBurst);
  EXPECT_EQ(inBurst, 10u);
  EXPECT_EQ(SessionTiming{}.lensPathSearchInterval, 100ms) << "the documented default";
}

// Path workers whose computations wait at a gate while it is closed (it starts closed); each then computes the
// real path. The eyes they were asked for are recorded in order.
class GatedPaths {
 public:
  explicit GatedPaths(std::size_t cacheEntries = 64)
      : service_({.workers = 1, .cacheEntries = cacheEntries}, [this](const LensPathJob& job, int) {
          {
            std::unique_lock lock(mutex_);
            eyes_.push_back(job.key.eyeMm);
            searches_.push_back(job.key.allowSearch);
            changed_.notify_all();
            changed_.wait(lock, [&] { return open_; });
          }
          LensPath path = computeLensPath(job);
          const std::lock_guard lock(mutex_);
          ++finished_;
          changed_.notify_all();
          return path;
        }) {}
  ~GatedPaths() { open(); }  // before the service joins its worker

  LensPathService& service() { return service_; }
  void open() {
    const std::lock_guard lock(mutex_);
    open_ = true;
    changed_.notify_all();
  }
  // Closes the gate once every computation that started has finished and been counted.
  bool closeWhenIdle() {
    for (int i = 0; i < 60'000; ++i) {
      const LensPathService::Counters counters = service_.counters();
      {
        const std::lock_guard lock(mutex_);
        if (finished_ == eyes_.size() && counters.computed - counters.computedHere == eyes_.size()) {
          open_ = false;
          return true;
        }
      }
      std::this_thread::sleep_for(1ms);
    }
    return false;
  }
  // A bound of a minute only guards against a hang.
  bool waitStarted(std::size_t n) {
    std::unique_lock lock(mutex_);
    return changed_.wait_for(lock, 60s, [&] { return eyes_.size() >= n; });
  }
  bool waitComputed(std::uint64_t n) {
    for (int i = 0; i < 60'000; ++i) {
      if (service_.counters().computed >= n) return true;
      std::this_thread::sleep_for(1ms);
    }
    return false;
  }
  std::vector<Vec3f> eyes() {
    const std::lock_guard lock(mutex_);
    return eyes_;
  }
  // Whether each computation asked for may search.
  std::vector<bool> searches() {
    const std::lock_guard lock(mutex_);
    return searches_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  bool open_ = false;
  std::vector<Vec3f> eyes_;
  std::vector<bool> searches_;
  std::size_t finished_ = 0;
  LensPathService service_;  // last: destroyed first, after the destructor opened the gate
};

bool sameEye(Vec3f a, Vec3f b) { return a.x == b.x && a.y == b.y && a.z == b.z; }

json orbit(LensPathSession& session, double degrees) {
  return {{"type", "camera"}, {"id", session.nextId()}, {"orbit", {degrees, 0}}};
}

// The frame after a camera move renders with the path in use (the straight axis of the pick) while the search for
// its eye is held; once that search is done, the next frame takes its answer.
TEST_F(GapSceneSession, AFrameShowsThePathInUseWhileTheSearchForItsEyeRuns) {
  GatedPaths paths;
  LensPathSession session(volume_, {}, &paths.service());
  session.open(scene_->camera, scene_->transferFunction);
  session.pickAt(scene_->targetCenterMm);
  ASSERT_EQ(session.pathKind(), "straight");
  EXPECT_TRUE(paths.eyes().empty()) << "the pick's axis needs no search";

  session.send(orbit(session, 15));
  const StepOutput moved = session.step();
  ASSERT_TRUE(moved.frame.has_value()) << "the frame does not wait for the search";
  ASSERT_TRUE(moved.frame->view.lens.has_value());
  EXPECT_TRUE(moved.frame->view.lens->path.empty()) << "the path in use: the straight axis";
  ASSERT_TRUE(paths.waitStarted(1));
  EXPECT_EQ(session.controller().lensPathKind(), LensPathKind::kStraight);
  EXPECT_FALSE(session.controller().lensPathExact());

  paths.open();
  ASSERT_TRUE(paths.waitComputed(1));
  session.advance(20ms);
  session.send(orbit(session, 0.1));
  const StepOutput next = session.step();
  ASSERT_TRUE(next.frame.has_value());
  EXPECT_EQ(session.pathKind(), "through-gap") << "15 degrees from the pick: the kept gap, from the search's answer";
  session.settle();
  EXPECT_EQ(session.pathKind(), "through-gap");
  EXPECT_TRUE(session.controller().lensPathExact());
}

// The still frame shows the path for its own eye, exactly: computed in its turn (the interactive requests were
// for rounded eyes) and kept where another session may find it.
TEST_F(GapSceneSession, TheStillFrameHasThePathForItsOwnEye) {
  GatedPaths paths;
  LensPathSession session(volume_, {}, &paths.service());
  session.open(scene_->camera, scene_->transferFunction);
  session.pickAt(scene_->targetCenterMm);
  ASSERT_TRUE(session.still().has_value());
  const Vec3f eyeAtPick = session.still()->view.camera.eye;
  const Vec3f target = *session.still()->view.lens->target;
  paths.open();
  session.send(orbit(session, 15));
  session.settle();
  ASSERT_TRUE(session.still().has_value());
  const FramePlan& still = *session.still();
  ASSERT_TRUE((still.flags & protocol::FrameHeader::kStill) != 0);
  const Vec3f eye = still.view.camera.eye;
  ASSERT_FALSE(sameEye(eye, lensPathEye(volume_->loaded.volume, eye)))
      << "the test needs an eye that rounding moves, or it could not tell the two apart";

  // The still frame's key, rebuilt from outside: its exact eye, the pick's gap.
  LensPathJob job;
  job.volume = volume_;
  job.key.volume = volume_.get();
  job.key.eyeMm = eye;
  job.key.targetMm = target;
  job.key.transferFunction = still.view.transferFunction.points;
  job.key.gap = findLensGap(volume_->loaded, still.view.transferFunction, eyeAtPick, target);
  const auto probe = paths.service().openSlot();
  const std::optional<LensPath> kept = paths.service().request(*probe, job, 1);
  ASSERT_TRUE(kept.has_value()) << "the still frame computed the path for its exact eye";
  EXPECT_GE(paths.service().counters().computedHere, 1u);
  const LensPath expected = computeLensPath(job);
  ASSERT_EQ(still.view.lens->path.size(), expected.waypoints.size());
  for (std::size_t i = 0; i < expected.waypoints.size(); ++i) {
    EXPECT_TRUE(sameEye(still.view.lens->path[i], expected.waypoints[i])) << i;
  }
  EXPECT_EQ(session.pathKind(), lensPathKindName(expected.kind));
}

// Two sessions on one bag that move the same way: the second joins the first's search (held at the gate) and finds
// the first's still frame path kept: two computations in all, as many as one session alone makes.
TEST_F(GapSceneSession, TwoSessionsLookingAtOneBagTheSameWayShareTheirSearches) {
  GatedPaths paths;
  LensPathSession a(volume_, {}, &paths.service());
  LensPathSession b(volume_, {}, &paths.service());
  for (LensPathSession* s : {&a, &b}) {
    s->open(scene_->camera, scene_->transferFunction);
    s->pickAt(scene_->targetCenterMm);
  }
  a.send(orbit(a, 15));
  a.step();
  ASSERT_TRUE(paths.waitStarted(1));
  b.send(orbit(b, 15));
  b.step();
  EXPECT_EQ(paths.service().counters().joined, 1u) << "the same bag, eye, target and gap: one search";
  a.settle();
  b.settle();
  const LensPathService::Counters counters = paths.service().counters();
  EXPECT_EQ(counters.computedHere, 1u) << "a's still frame; b's found it kept";
  EXPECT_EQ(counters.cacheHits, 1u);
  paths.open();
  ASSERT_TRUE(paths.waitComputed(2));
  EXPECT_EQ(paths.service().counters().computed, 2u);
  EXPECT_EQ(paths.eyes().size(), 1u) << "one search went to the path worker";
  ASSERT_TRUE(a.still().has_value() && b.still().has_value());
  EXPECT_EQ(a.still()->view.lens->path.size(), b.still()->view.lens->path.size());
  EXPECT_EQ(a.pathKind(), b.pathKind());
}

// While a session's search is held, its next moves wait, each replacing the one before: only the newest runs.
TEST_F(GapSceneSession, ANewerMoveReplacesTheWaitingSearch) {
  GatedPaths paths;
  LensPathSession session(volume_, {}, &paths.service());
  session.open(scene_->camera, scene_->transferFunction);
  session.pickAt(scene_->targetCenterMm);
  session.send(orbit(session, 15));
  session.step();
  ASSERT_TRUE(paths.waitStarted(1));
  std::vector<Vec3f> eyes;
  for (int i = 0; i < 2; ++i) {
    session.advance(20ms);
    session.send(orbit(session, 1));
    const StepOutput out = session.step();
    ASSERT_TRUE(out.frame.has_value()) << "every move renders, the search held or not";
    eyes.push_back(lensPathEye(volume_->loaded.volume, out.frame->view.camera.eye));
  }
  EXPECT_EQ(paths.service().counters().replaced, 1u);
  paths.open();
  ASSERT_TRUE(paths.waitComputed(2));
  const std::vector<Vec3f> asked = paths.eyes();
  ASSERT_EQ(asked.size(), 2u);
  EXPECT_TRUE(sameEye(asked[1], eyes[1])) << "the newest move's eye";
  EXPECT_FALSE(sameEye(asked[1], eyes[0]));
  session.settle();
  EXPECT_EQ(session.pathKind(), "through-gap");
}

// The search interval holds with path workers too, from the request on: behind the wall every move needs a
// search, but while the first is held the moves within 100 ms of it ask for the checks alone, and so does the
// newest (180 ms: 80 after the one at 100).
TEST(LensPathSessionSearch, PathWorkersKeepTheSearchInterval) {
  GatedPaths paths;
  LensPathSession session(sealedScene(), {}, &paths.service());
  // The scene's eye lies on the voxel grid, so its still frames ask for the keys of its moves: open while the
  // gate is open, or a still frame would wait on a held search of its own key.
  paths.open();
  openBehindTheWall(session);
  ASSERT_EQ(session.pathKind(), "searched");
  ASSERT_TRUE(paths.closeWhenIdle());
  const std::size_t before = paths.searches().size();
  const std::uint64_t computedBefore = paths.service().counters().computed;
  session.advance(1s);
  for (int i = 0; i < 10; ++i) {
    session.send({{"type", "camera"}, {"id", session.nextId()}, {"orbit", {0.5, 0}}});
    ASSERT_TRUE(session.step().frame.has_value()) << "every move renders a frame";
    if (i == 0) {
      ASSERT_TRUE(paths.waitStarted(before + 1));
    }
    session.advance(20ms);
  }
  paths.open();
  ASSERT_TRUE(paths.waitComputed(computedBefore + 2));
  const std::vector<bool> all = paths.searches();
  const std::vector<bool> searches(all.begin() + static_cast<std::ptrdiff_t>(before), all.end());
  ASSERT_EQ(searches.size(), 2u) << "the first request, then the newest of those that waited";
  EXPECT_TRUE(searches[0]);
  EXPECT_FALSE(searches[1]);
  session.settle();
  EXPECT_EQ(session.pathKind(), "searched") << "the still frame searches for its own eye";
}

}  // namespace
}  // namespace unveil::session

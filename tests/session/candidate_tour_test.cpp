// The candidate tour in a session, without sockets: a calibrated bag whose ceramic disc hides wholly behind a ceramic
// plate of its own density from the volume's first view; lens.candidate opens the lens on it through free space and
// the lens shows it (docs/tip.md's measure: the share of the target's pixels in the lens that the target changes).
// Also the list, next and previous, the refusals (no calibration, a bad index, no search), a command that waits for
// its search while view commands go on, and the cache's life with its volumes.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "protocol/json_guard.h"
#include "protocol/session_messages.h"
#include "protocol/view_json.h"
#include "render/demo/bag_painter.h"
#include "render/demo/gap_scenes.h"
#include "render/frame.h"
#include "render/tip/material_calibration.h"
#include "session/bag_candidates.h"
#include "session/session_controller.h"
#include "session/view_conversion.h"

namespace unveil::session {
namespace {

// A search budget no machine reaches: the tests here are about the tour and the cache, not the budget's cut.
CandidateCacheSettings unhurried() {
  CandidateCacheSettings settings;
  settings.search.budgetMs = 30'000.0;
  return settings;
}


using nlohmann::json;
using namespace std::chrono_literals;

constexpr int kEdgeVoxels = 96;  // of 1 mm
constexpr int kSizePx = 160;
const Vec3f kTargetMm{48.f, 48.f, 48.f};
constexpr float kTargetRadiusMm = 14.f, kTargetThicknessMm = 4.f;
// The plate lies between the target and the eye, 30 mm nearer, wide and thick enough to hide all of it. The room
// between them is where the lens's path comes in: with the plate 20 mm away the automatic standoff falls to 3 mm,
// the field of view to 180 degrees, the disc overfills the lens and its smooth rim (innerRadius 0.8) leaves a share
// of 0.82; from 26 mm on the lens frames the disc (0.89 here).
constexpr float kPlateRadiusMm = 26.f, kPlateThicknessMm = 10.f, kPlateDistanceMm = 30.f;
constexpr float kMinShare = 0.85f;  // the bar for the tour

// Towards the eye of every volume's first view but the demo's (session/view_conversion.cpp).
Vec3f towardsEye() { return normalize(Vec3f{0.4f, -1.f, 0.5f}); }

// A packed bag's scale (the calibration comes from the provenance, as a packed bag's does).
Volume emptyBag() {
  Volume v(VoxelType::kUint16, Vec3i{kEdgeVoxels, kEdgeVoxels, kEdgeVoxels}, Vec3f{1.f, 1.f, 1.f});
  v.provenance.format = "pack";
  v.setValueRange(0.f, kBagValueScale);
  return v;
}

float valueOf(Material material) { return calibrationFromProvenance(emptyBag())->value(material); }

// A disc about `center` facing `normal`.
void paintDisc(Volume& v, Vec3f center, Vec3f normal, float radiusMm, float thicknessMm, float value) {
  const int n = kEdgeVoxels;
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f};
        const Vec3f d = p - center;
        const float along = dot(d, normal);
        if (std::fabs(along) <= 0.5f * thicknessMm && length(d - normal * along) <= radiusMm) v.setRaw(x, y, z, value);
      }
}

// Fabric in the corners: the bag's framed box is its whole grid, so its first camera is known here.
void paintCorners(Volume& v) {
  const float fabric = valueOf(Material::kFabric);
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 3; ++x)
        for (int c = 0; c < 8; ++c) {
          const int n = kEdgeVoxels - 1;
          v.setRaw(c & 1 ? n - x : x, c & 2 ? n - y : y, c & 4 ? n - z : z, fabric);
        }
}

// The bag three times, for the measure: everything, without the target, the target alone.
struct TourBag {
  Volume withTarget, withoutTarget, targetOnly;
};

TourBag makeTourBag() {
  const float ceramic = valueOf(Material::kCeramic);
  const Vec3f plateMm = kTargetMm + towardsEye() * kPlateDistanceMm;
  TourBag bag{emptyBag(), emptyBag(), emptyBag()};
  for (Volume* v : {&bag.withTarget, &bag.withoutTarget, &bag.targetOnly}) paintCorners(*v);
  for (Volume* v : {&bag.withTarget, &bag.targetOnly}) {
    paintDisc(*v, kTargetMm, towardsEye(), kTargetRadiusMm, kTargetThicknessMm, ceramic);
  }
  for (Volume* v : {&bag.withTarget, &bag.withoutTarget}) {
    paintDisc(*v, plateMm, towardsEye(), kPlateRadiusMm, kPlateThicknessMm, ceramic);
  }
  return bag;
}

// docs/tip.md's measure through lensVisibleShare: the three volumes rendered with the same, resolved lens.
LensShare shareIn(const TourBag& bag, const RenderView& view) {
  GapScene scene{GapSceneSpec{}, bag.withTarget, bag.withoutTarget, bag.targetOnly, kTargetMm, Vec3f{0, 0, 1},
                 view.camera, view.transferFunction};
  return lensVisibleShare(scene, view);
}

// The same over the whole image, without a lens (one that covers the frame and has not begun to open).
LensShare shareWithoutLens(const TourBag& bag, RenderView view) {
  LensSettings none;
  none.centerPx = {0.5f * static_cast<float>(view.width), 0.5f * static_cast<float>(view.height)};
  none.radiusPx = 1e4f;
  none.target = kTargetMm;
  none.fovDegrees = 120.f;
  none.standoffMm = 5.f;
  none.progress = 0.f;
  view.lens = none;
  return shareIn(bag, view);
}

// A session on one volume, stepped with its own clock (or the wall clock, for a search that runs meanwhile).
class TourSession {
 public:
  TourSession(std::shared_ptr<VolumeRecord> volume, CandidateCache* candidates, bool wallClock = false)
      : volume_(std::move(volume)),
        controller_([this](const std::string& id) { return id == volume_->id ? volume_ : nullptr; },
                    protocol::ProtocolLimits{}, SessionTiming{}),
        wallClock_(wallClock) {
    controller_.useCandidates(candidates);
  }

  std::uint64_t send(json command) {
    const std::uint64_t id = ++id_;
    command["id"] = id;
    // As a client sends it: text.
    controller_.enqueue(protocol::parseSessionCommandText(command.dump(), protocol::ProtocolLimits{}), now_);
    return id;
  }

  StepOutput step() {
    StepOutput out = controller_.step(now_);
    if (out.state) state_ = json::parse(*out.state);
    if (out.frame && (out.frame->flags & protocol::FrameHeader::kStill) != 0) still_ = out.frame;
    if (out.frame && (out.frame->flags & protocol::FrameHeader::kLensAnimating) != 0) ++animatingFrames_;
    for (const auto& r : out.replies) replies_.push_back(json::parse(r));
    for (const auto& shown : out.candidatesShown) shown_.push_back(shown);
    return out;
  }

  void settle() {
    for (int i = 0; i < 5000; ++i) {
      const StepOutput out = step();
      if (!out.wakeAt) return;
      if (wallClock_) std::this_thread::sleep_until(*out.wakeAt);
      now_ = std::max(now_, *out.wakeAt);
    }
    ADD_FAILURE() << "the session never settled";
  }
  void advance(Clock::duration d) { now_ += d; }
  Clock::time_point now() const { return now_; }

  void open() {
    send({{"type", "open"}, {"volume", volume_->id}, {"width", kSizePx}, {"height", kSizePx}});
    settle();
  }

  // The reply to command `id` (the last one, when several).
  std::optional<json> replyTo(std::uint64_t id) const {
    for (auto it = replies_.rbegin(); it != replies_.rend(); ++it) {
      if (it->contains("id") && (*it)["id"] == id) return *it;
    }
    return std::nullopt;
  }
  std::string errorCodeOf(std::uint64_t id) const {
    const auto reply = replyTo(id);
    if (!reply || (*reply)["type"] != "error") return "no error";
    return (*reply)["error"]["code"].get<std::string>();
  }

  SessionController& controller() { return controller_; }
  const json& state() const { return state_; }
  const std::optional<FramePlan>& still() const { return still_; }
  int animatingFrames() const { return animatingFrames_; }
  const std::vector<StepOutput::ShownCandidate>& shown() const { return shown_; }

 private:
  std::shared_ptr<VolumeRecord> volume_;
  SessionController controller_;
  bool wallClock_;
  Clock::time_point now_ = Clock::now();
  std::uint64_t id_ = 0;
  json state_;
  std::optional<FramePlan> still_;
  int animatingFrames_ = 0;
  std::vector<json> replies_;
  std::vector<StepOutput::ShownCandidate> shown_;
};

class CandidateTour : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    bag_ = std::make_unique<TourBag>(makeTourBag());
    volume_ = std::make_shared<VolumeRecord>("tour-bag", bag_->withTarget);
    cache_ = std::make_unique<CandidateCache>(unhurried());
    cache_->volumeAdded(volume_);
    search_ = cache_->wait(volume_->id, 60s).search;
  }
  static void TearDownTestSuite() {
    cache_.reset();
    volume_.reset();
    bag_.reset();
  }

  // The candidate of the hidden disc, by its centre.
  static int targetIndex() {
    for (std::size_t i = 0; i < search_->candidates.size(); ++i) {
      if (length(search_->candidates[i].centerMm - kTargetMm) < 4.f) return static_cast<int>(i) + 1;
    }
    return 0;
  }

  static inline std::unique_ptr<TourBag> bag_;
  static inline std::shared_ptr<VolumeRecord> volume_;
  static inline std::unique_ptr<CandidateCache> cache_;
  static inline std::shared_ptr<const CandidateSearch> search_;
};

TEST_F(CandidateTour, TheLensOpensOnAWhollyHiddenTargetAndShowsIt) {
  ASSERT_TRUE(search_) << "the search did not finish";
  const int index = targetIndex();
  ASSERT_GT(index, 0) << "the disc is no candidate; candidates: " << search_->candidates.size();
  // From the first view no part of the disc shows: the plate of its density hides it.
  const RenderView first = defaultView(*volume_, kSizePx, kSizePx);
  const LensShare unaided = shareWithoutLens(*bag_, first);
  ASSERT_GT(unaided.targetPixels, 200) << "the disc is in the frame";
  ASSERT_LT(unaided.share, 0.02f) << "the disc must be wholly hidden from the first view";

  TourSession session(volume_, cache_.get());
  session.open();
  const std::uint64_t list = session.send({{"type", "lens.candidates"}});
  session.settle();
  const auto candidates = session.replyTo(list);
  ASSERT_TRUE(candidates.has_value());
  ASSERT_EQ((*candidates)["type"], "candidates") << candidates->dump();
  EXPECT_EQ(protocol::validateReply(*candidates, protocol::ProtocolLimits{}), "candidates");
  EXPECT_EQ((*candidates)["volumeId"], "tour-bag");
  ASSERT_EQ((*candidates)["candidates"].size(), search_->candidates.size());
  EXPECT_EQ((*candidates)["candidates"][index - 1]["class"], "ceramic-glass");

  const std::uint64_t open = session.send({{"type", "lens.candidate"}, {"index", index}});
  session.step();
  const auto shown = session.replyTo(open);
  ASSERT_TRUE(shown.has_value());
  ASSERT_EQ((*shown)["type"], "candidate") << shown->dump();
  EXPECT_EQ(protocol::validateReply(*shown, protocol::ProtocolLimits{}), "candidate");
  EXPECT_EQ((*shown)["candidate"]["index"], index);
  EXPECT_EQ((*shown)["count"], search_->candidates.size());
  // The lens's target is the anchor, where it projects now; the opening is animated as lens.select's.
  const Candidate& target = search_->candidates[static_cast<std::size_t>(index) - 1];
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR((*shown)["lens"]["target"][i].get<double>(), (&target.anchorMm.x)[i], 1e-3);
  }
  EXPECT_TRUE(session.controller().animating());
  EXPECT_EQ(session.controller().lensCandidate(), index);
  session.settle();
  EXPECT_GT(session.animatingFrames(), 1) << "the opening is animated";
  ASSERT_EQ(session.shown().size(), 1u);
  EXPECT_EQ(session.shown()[0].index, index);
  EXPECT_EQ(session.shown()[0].materialClass, "ceramic-glass");
  EXPECT_EQ(session.state()["lens"]["candidate"], index);
  EXPECT_EQ(session.state()["lens"]["fovAuto"], true);
  const std::string kind = session.state()["lens"]["path"]["kind"];
  EXPECT_TRUE(kind == "searched" || kind == "through-gap") << "the straight axis is blocked: " << kind;

  // The still frame's lens shows the disc; the same lens on the straight axis shows the plate.
  ASSERT_TRUE(session.still().has_value());
  ASSERT_TRUE(session.still()->view.lens.has_value());
  const LensShare tour = shareIn(*bag_, session.still()->view);
  RenderView straight = session.still()->view;
  straight.lens->path.clear();
  straight.lens->standoffMm.reset();
  straight.lens = resolveLens(bag_->withTarget, straight).settings;
  const LensShare axis = shareIn(*bag_, straight);
  RecordProperty("unaidedShare", std::to_string(unaided.share));
  RecordProperty("tourShare", std::to_string(tour.share));
  RecordProperty("straightShare", std::to_string(axis.share));
  EXPECT_GT(tour.targetPixels, 100);
  EXPECT_GE(tour.share, kMinShare) << "path " << kind << ", " << tour.visiblePixels << " of " << tour.targetPixels;
  EXPECT_LT(axis.share, 0.5f) << "the straight axis runs through the plate";

  // The target moved by hand is no longer the candidate's.
  session.send({{"type", "lens.focus"}, {"dDepthMm", 5}});
  session.settle();
  EXPECT_FALSE(session.state()["lens"].contains("candidate"));
}

TEST_F(CandidateTour, NextAndPreviousWrapAroundAndABadIndexIsRefused) {
  ASSERT_TRUE(search_);
  const int count = static_cast<int>(search_->candidates.size());
  ASSERT_GE(count, 2) << "the disc and the plate";
  TourSession session(volume_, cache_.get());
  session.open();
  auto indexOf = [&](const json& step) {
    const std::uint64_t id = session.send({{"type", "lens.candidate"}, {"index", step}});
    session.settle();
    const auto reply = session.replyTo(id);
    return reply && (*reply)["type"] == "candidate" ? (*reply)["candidate"]["index"].get<int>() : -1;
  };
  EXPECT_EQ(indexOf("next"), 1) << "the tour starts at the best";
  EXPECT_EQ(indexOf("previous"), count) << "before the first: the last";
  EXPECT_EQ(indexOf("next"), 1) << "after the last: the first";
  EXPECT_EQ(indexOf("next"), 2);
  EXPECT_EQ(indexOf(count), count);
  EXPECT_EQ(indexOf("previous"), count - 1);

  const std::uint64_t beyond = session.send({{"type", "lens.candidate"}, {"index", count + 1}});
  session.settle();
  EXPECT_EQ(session.errorCodeOf(beyond), "invalid_field");
  EXPECT_EQ((*session.replyTo(beyond))["error"]["field"], "index");
  EXPECT_NE((*session.replyTo(beyond))["error"]["message"].get<std::string>().find(std::to_string(count)),
            std::string::npos);
  EXPECT_EQ(session.controller().lensCandidate(), count - 1) << "a refused command leaves the lens as it was";
}

TEST_F(CandidateTour, TheLensIsNeverNarrowerThanADoubleClicksWhereTheImageAllows) {
  ASSERT_TRUE(search_);
  const int index = targetIndex();
  ASSERT_GT(index, 0);
  const Candidate& target = search_->candidates[static_cast<std::size_t>(index) - 1];
  for (const int sizePx : {kSizePx, 480}) {
    TourSession session(volume_, cache_.get());
    session.send({{"type", "open"}, {"volume", volume_->id}, {"width", sizePx}, {"height", sizePx}});
    session.settle();
    const std::uint64_t open = session.send({{"type", "lens.candidate"}, {"index", index}});
    session.settle();
    const auto reply = session.replyTo(open);
    ASSERT_TRUE(reply && (*reply)["type"] == "candidate");
    const float radiusPx = (*reply)["lens"]["radiusPx"].get<float>();
    // The disc's sphere with its margin, at the anchor's depth in the first view (about 490 mm away at 30 degrees).
    const RenderView first = defaultView(*volume_, sizePx, sizePx);
    const float depthMm = length(target.anchorMm - first.camera.eye);
    const float sphereRadiusPx = target.radiusMm * SessionController::kCandidateLensMargin * 0.5f *
                                 static_cast<float>(sizePx) /
                                 (depthMm * std::tan(radiansFromDegrees(0.5f * first.camera.fovYDegrees)));
    ASSERT_LT(sphereRadiusPx, SessionController::kCandidateMinLensRadiusPx) << "the disc alone would want a small lens";
    EXPECT_NEAR(radiusPx, std::min(SessionController::kCandidateMinLensRadiusPx, 0.5f * static_cast<float>(sizePx)), 1e-3)
        << "at " << sizePx << " px";
  }
}

TEST(CandidateTourRefusals, AVolumeWithoutCalibrationNamesTheMaterialScaleAndAProfileGivesOne) {
  Volume raw(VoxelType::kUint16, Vec3i{24, 24, 24}, Vec3f{1, 1, 1});
  raw.provenance.format = "raw";
  raw.computeValueRange();
  const auto volume = std::make_shared<VolumeRecord>("raw-scan", raw);
  CandidateCache plain(unhurried());
  plain.volumeAdded(volume);
  EXPECT_EQ(plain.find("raw-scan").status, CandidateAnswer::Status::kNoCalibration);
  TourSession session(volume, &plain);
  session.open();
  const std::uint64_t list = session.send({{"type", "lens.candidates"}});
  const std::uint64_t one = session.send({{"type", "lens.candidate"}, {"index", 1}});
  session.settle();
  EXPECT_EQ(session.errorCodeOf(list), "no_calibration");
  EXPECT_EQ(session.errorCodeOf(one), "no_calibration");
  EXPECT_NE((*session.replyTo(list))["error"]["message"].get<std::string>().find("--material-scale"),
            std::string::npos);
  EXPECT_FALSE(session.controller().lensOpen());

  // serve's --material-scale calibrates it, as it does for threat image projection.
  CandidateCache profiled(unhurried(), "air=0,water=1000,steel=20000");
  profiled.volumeAdded(volume);
  const CandidateAnswer answer = profiled.wait("raw-scan", 60s);
  EXPECT_EQ(answer.status, CandidateAnswer::Status::kReady);
  EXPECT_EQ(answer.calibrationSource, kMaterialScaleSource);

  // A session without a search says so.
  TourSession unserved(volume, nullptr);
  unserved.open();
  const std::uint64_t none = unserved.send({{"type", "lens.candidates"}});
  unserved.settle();
  EXPECT_EQ(unserved.errorCodeOf(none), "candidates_unavailable");
}

// A search that never finishes (its cache stopped before the volume came): the command waits in the session's steps
// while view commands sent after it are applied, answers candidates_pending at its bound, and waiting commands are
// bounded.
TEST(CandidateTourWaiting, ACommandWaitsForItsSearchWithoutHoldingUpTheView) {
  const auto volume = std::make_shared<VolumeRecord>("tour-bag", makeTourBag().withTarget);
  CandidateCache stopped(CandidateCacheSettings{});
  stopped.stop();
  stopped.volumeAdded(volume);
  ASSERT_EQ(stopped.find("tour-bag").status, CandidateAnswer::Status::kPending);
  TourSession session(volume, &stopped);
  session.open();
  const std::uint64_t list = session.send({{"type", "lens.candidates"}});
  const std::uint64_t orbit = session.send({{"type", "camera"}, {"orbit", {10, 0}}});
  const StepOutput first = session.step();
  EXPECT_FALSE(session.replyTo(list).has_value()) << "it waits";
  EXPECT_EQ(session.state()["id"], orbit) << "the orbit after it was applied";
  ASSERT_TRUE(first.wakeAt.has_value()) << "the session looks again soon";
  EXPECT_LE(*first.wakeAt - session.now(), SessionController::kCandidatePollInterval);
  std::vector<std::uint64_t> more;
  for (std::size_t i = 1; i <= SessionController::kMaxWaitingCandidateCommands; ++i) {
    more.push_back(session.send({{"type", "lens.candidate"}, {"index", "next"}}));
  }
  session.step();
  EXPECT_EQ(session.errorCodeOf(more.back()), "busy") << "one more than may wait";
  session.advance(stopped.settings().waitBound());
  session.settle();
  EXPECT_EQ(session.errorCodeOf(list), "candidates_pending");
  EXPECT_EQ(session.errorCodeOf(more.front()), "candidates_pending");
}

// A search under way: the answer is the list once it is done, never an empty one meaning "none".
TEST(CandidateTourWaiting, ACommandSentAsTheVolumeLoadsGetsTheList) {
  const auto volume = std::make_shared<VolumeRecord>("tour-bag", makeTourBag().withTarget);
  CandidateCache cache(unhurried());
  TourSession session(volume, &cache, true);
  session.open();
  cache.volumeAdded(volume);
  const std::uint64_t list = session.send({{"type", "lens.candidates"}});
  session.settle();
  const auto reply = session.replyTo(list);
  ASSERT_TRUE(reply.has_value());
  ASSERT_EQ((*reply)["type"], "candidates") << reply->dump();
  EXPECT_FALSE((*reply)["candidates"].empty());
}

// The cache's candidates live as long as their volume: a volume gone is unknown, one registered again under its id
// is searched again.
TEST(CandidateCacheLife, CandidatesGoWithTheirVolumeAndComeBackWithIt) {
  const auto volume = std::make_shared<VolumeRecord>("tour-bag", makeTourBag().withTarget);
  CandidateCache cache(unhurried());
  EXPECT_EQ(cache.find("tour-bag").status, CandidateAnswer::Status::kUnknownVolume);
  cache.volumeAdded(volume);
  const CandidateAnswer first = cache.wait("tour-bag", 60s);
  ASSERT_EQ(first.status, CandidateAnswer::Status::kReady);
  EXPECT_EQ(cache.searchesRun(), 1u);
  EXPECT_EQ(cache.find("tour-bag").search, first.search) << "searched once, shared";
  cache.volumeRemoved("tour-bag");
  EXPECT_EQ(cache.find("tour-bag").status, CandidateAnswer::Status::kUnknownVolume);
  const auto again = std::make_shared<VolumeRecord>("tour-bag", makeTourBag().withoutTarget);
  cache.volumeAdded(again);
  const CandidateAnswer second = cache.wait("tour-bag", 60s);
  ASSERT_EQ(second.status, CandidateAnswer::Status::kReady);
  EXPECT_NE(second.search, first.search);
  EXPECT_EQ(cache.searchesRun(), 2u);
  EXPECT_LT(second.search->candidates.size(), first.search->candidates.size()) << "the disc went with the volume";
}

// The operator's weights file (--candidate-weights) is hostile like any input: each refusal names the file and why.
TEST(CandidateWeightsFile, ABadFileIsRefusedNamingItAndAGoodOneIsRead) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "unveil-candidate-weights-test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name, std::ios::binary) << text;
    return dir / name;
  };
  const auto refusal = [](const std::filesystem::path& file) {
    try {
      (void)readCandidateWeightsFile(file);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("read");
  };
  CandidateWeights fitted = CandidateWeights::builtIn();
  fitted.bias = -3.25f;
  const std::string good = candidateWeightsJson(fitted);
  EXPECT_FLOAT_EQ(readCandidateWeightsFile(write("good.json", good)).bias, -3.25f);
  EXPECT_NE(refusal(dir / "missing.json").find("cannot be read"), std::string::npos);
  EXPECT_NE(refusal(dir).find(dir.string()), std::string::npos) << "a folder is no weights file";
  const std::string huge(CandidateCacheSettings::kMaxWeightsFileBytes + 1, ' ');
  EXPECT_NE(refusal(write("huge.json", huge)).find("larger than"), std::string::npos);
  // Exactly at the bound it is read as JSON (and refused as such, being blank).
  EXPECT_EQ(refusal(write("blank.json", std::string(CandidateCacheSettings::kMaxWeightsFileBytes, ' '))).find("larger"),
            std::string::npos);
  EXPECT_NE(refusal(write("nan.json", std::string(good).replace(good.find("-3.25"), 5, "NaN"))), "read");
  EXPECT_NE(refusal(write("truncated.json", good.substr(0, good.size() / 2))), "read");
  EXPECT_NE(refusal(write("binary.json", std::string("\xff\x00\x7f{", 4))), "read");
  std::filesystem::create_symlink(dir / "huge.json", dir / "link.json");
  EXPECT_NE(refusal(dir / "link.json").find("larger than"), std::string::npos) << "a link is read as its target";
  // A setting names a set in code or a file; a file named like a set is read by its path; anything else is a file
  // that cannot be read, and the refusal names the option it came from.
  EXPECT_EQ(candidateWeightsJson(candidateWeightsSetting("hand-chosen")),
            candidateWeightsJson(CandidateWeights::handChosen()));
  EXPECT_EQ(candidateWeightsJson(candidateWeightsSetting("built-in")),
            candidateWeightsJson(CandidateWeights::builtIn()));
  EXPECT_FLOAT_EQ(candidateWeightsSetting(write("built-in", good).string()).bias, -3.25f);
  try {
    (void)candidateWeightsSetting("Hand-Chosen", "--weights");
    ADD_FAILURE() << "a name in other letters is no set";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("--weights Hand-Chosen: cannot be read", 0), 0u) << e.what();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace unveil::session

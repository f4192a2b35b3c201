// The lens path workers on their own: one computation per key shared by the sessions that ask for it, a newer
// request replacing a waiting one, one request in flight per session, the still frame's own computation, the
// cache's bound. Computations are held at a gate, so that every test orders its events without timing.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include "session/lens_path_service.h"

namespace unveil::session {
namespace {

using namespace std::chrono_literals;

// Holds every computation until opened (or released one at a time); records the eyes it computed for.
class Gate {
 public:
  LensPath compute(const LensPathJob& job) {
    std::unique_lock lock(mutex_);
    started_.push_back(job.key.eyeMm.x);
    changed_.notify_all();
    changed_.wait(lock, [&] { return open_ || releases_ > 0; });
    if (!open_) --releases_;
    LensPath path;
    path.kind = LensPathKind::kSearched;
    path.waypoints = {job.key.eyeMm};  // the answer names the eye it was computed for
    return path;
  }
  void open() {
    const std::lock_guard lock(mutex_);
    open_ = true;
    changed_.notify_all();
  }
  void release() {
    const std::lock_guard lock(mutex_);
    ++releases_;
    changed_.notify_all();
  }
  // Waits until `n` computations have started (a bound of a minute only guards against a hang).
  bool waitStarted(std::size_t n) {
    std::unique_lock lock(mutex_);
    return changed_.wait_for(lock, 60s, [&] { return started_.size() >= n; });
  }
  std::vector<float> started() {
    const std::lock_guard lock(mutex_);
    return started_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  bool open_ = false;
  int releases_ = 0;
  std::vector<float> started_;
};

// Opens the gate when it goes out of scope: declared after the service, so that the service's workers can finish
// before it joins them.
struct OpenAtExit {
  Gate& gate;
  ~OpenAtExit() { gate.open(); }
};

std::shared_ptr<VolumeRecord> smallVolume() {
  Volume v(VoxelType::kUint8, Vec3i{8, 8, 8}, Vec3f{1, 1, 1});
  return std::make_shared<VolumeRecord>("small", std::move(v));
}

LensPathJob jobFor(const std::shared_ptr<VolumeRecord>& volume, float eyeX) {
  LensPathJob job;
  job.volume = volume;
  job.key.volume = volume.get();
  job.key.eyeMm = {eyeX, -40.f, 4.f};
  job.key.targetMm = {4.f, 4.f, 4.f};
  job.key.transferFunction = {{0.f, Vec4f{0, 0, 0, 0}}, {1.f, Vec4f{1, 1, 1, 1}}};
  return job;
}

// The newest answer of a slot, waiting for it (a bound of a minute only guards against a hang).
LensPathAnswer waitForAnswer(LensPathService& service, LensPathService::Slot& slot, std::uint64_t sequence) {
  LensPathAnswer newest;
  for (int i = 0; i < 60'000 && newest.sequence < sequence; ++i) {
    if (auto answer = service.takeAnswer(slot)) newest = std::move(*answer);
    if (newest.sequence < sequence) std::this_thread::sleep_for(1ms);
  }
  return newest;
}

TEST(LensPathService, TwoSessionsAskingForOneKeyShareOneComputation) {
  Gate gate;
  LensPathService service({.workers = 2, .cacheEntries = 16},
                          [&](const LensPathJob& job, int) { return gate.compute(job); });
  OpenAtExit guard{gate};
  const auto volume = smallVolume();
  auto a = service.openSlot();
  auto b = service.openSlot();
  EXPECT_FALSE(service.request(*a, jobFor(volume, 1.f), 1).has_value());
  ASSERT_TRUE(gate.waitStarted(1));
  EXPECT_FALSE(service.request(*b, jobFor(volume, 1.f), 7).has_value()) << "under way: joined, not answered yet";
  gate.open();
  const LensPathAnswer forA = waitForAnswer(service, *a, 1);
  const LensPathAnswer forB = waitForAnswer(service, *b, 7);
  ASSERT_EQ(forA.sequence, 1u);
  ASSERT_EQ(forB.sequence, 7u) << "each session's answer carries its own request's number";
  ASSERT_EQ(forB.path.waypoints.size(), 1u);
  EXPECT_EQ(forB.path.waypoints[0].x, 1.f);
  const LensPathService::Counters counters = service.counters();
  EXPECT_EQ(counters.computed, 1u);
  EXPECT_EQ(counters.joined, 1u);
  EXPECT_EQ(gate.started().size(), 1u) << "the second session's request never computed";

  // A third session asking afterwards gets the kept path at once.
  auto c = service.openSlot();
  const std::optional<LensPath> cached = service.request(*c, jobFor(volume, 1.f), 1);
  ASSERT_TRUE(cached.has_value());
  EXPECT_EQ(cached->waypoints[0].x, 1.f);
  EXPECT_EQ(service.counters().cacheHits, 1u);
  EXPECT_EQ(service.counters().computed, 1u);
}

TEST(LensPathService, ANewerRequestReplacesTheOneWaitingAndOneIsInFlightPerSession) {
  Gate gate;
  LensPathService service({.workers = 2, .cacheEntries = 16},
                          [&](const LensPathJob& job, int) { return gate.compute(job); });
  OpenAtExit guard{gate};
  const auto volume = smallVolume();
  auto a = service.openSlot();
  auto b = service.openSlot();
  service.request(*a, jobFor(volume, 1.f), 1);
  ASSERT_TRUE(gate.waitStarted(1));
  // The session's first request is in flight: the next ones wait, the newest replacing the one before.
  service.request(*a, jobFor(volume, 2.f), 2);
  service.request(*a, jobFor(volume, 3.f), 3);
  EXPECT_EQ(service.counters().replaced, 1u);
  // The second worker is free, but session a has its one request in flight: it takes b's.
  service.request(*b, jobFor(volume, 9.f), 1);
  ASSERT_TRUE(gate.waitStarted(2));
  EXPECT_EQ(gate.started(), (std::vector<float>{1.f, 9.f}));
  gate.open();
  const LensPathAnswer last = waitForAnswer(service, *a, 3);
  ASSERT_EQ(last.sequence, 3u);
  EXPECT_EQ(last.path.waypoints[0].x, 3.f);
  ASSERT_EQ(waitForAnswer(service, *b, 1).sequence, 1u);
  const std::vector<float> started = gate.started();
  EXPECT_EQ(std::count(started.begin(), started.end(), 2.f), 0) << "the replaced request never ran";
  EXPECT_EQ(service.counters().computed, 3u);
}

TEST(LensPathService, TheStillFrameWaitsForItsKeyUnderWayOrComputesItHere) {
  Gate gate;
  LensPathService service({.workers = 1, .cacheEntries = 16},
                          [&](const LensPathJob& job, int) { return gate.compute(job); });
  OpenAtExit guard{gate};
  const auto volume = smallVolume();
  auto a = service.openSlot();
  auto still = service.openSlot();
  int computedHere = 0;
  const auto here = [&](const LensPathJob& job) {
    ++computedHere;
    LensPath path;
    path.kind = LensPathKind::kThroughGap;
    path.waypoints = {job.key.eyeMm};
    return path;
  };

  // Nothing under way for this key: computed in the caller's turn, and kept for others.
  const LensPath own = service.resolveNow(*still, jobFor(volume, 5.f), here);
  EXPECT_EQ(computedHere, 1);
  EXPECT_EQ(own.kind, LensPathKind::kThroughGap);
  EXPECT_TRUE(service.request(*a, jobFor(volume, 5.f), 1).has_value());

  // The same key under way on a worker: waited for, not computed twice.
  service.request(*a, jobFor(volume, 6.f), 2);
  ASSERT_TRUE(gate.waitStarted(1));
  LensPath waited;
  std::thread stillFrame([&] { waited = service.resolveNow(*still, jobFor(volume, 6.f), here); });
  gate.open();
  stillFrame.join();
  EXPECT_EQ(computedHere, 1);
  EXPECT_EQ(waited.kind, LensPathKind::kSearched) << "the worker's answer";
  EXPECT_EQ(waited.waypoints[0].x, 6.f);
  EXPECT_EQ(service.counters().computed, 2u);
  EXPECT_EQ(service.counters().computedHere, 1u);
}

TEST(LensPathService, TheCacheKeepsAtMostItsEntriesAndNothingOfARemovedVolume) {
  LensPathService service({.workers = 1, .cacheEntries = 2}, [](const LensPathJob& job, int) {
    LensPath path;
    path.waypoints = {job.key.eyeMm};
    return path;
  });
  const auto volume = smallVolume();
  auto slot = service.openSlot();
  const auto here = [](const LensPathJob& job) {
    LensPath path;
    path.waypoints = {job.key.eyeMm};
    return path;
  };
  for (float eye : {1.f, 2.f, 3.f}) service.resolveNow(*slot, jobFor(volume, eye), here);
  EXPECT_EQ(service.cacheSize(), 2u);
  EXPECT_FALSE(service.request(*slot, jobFor(volume, 1.f), 1).has_value()) << "the oldest went first";
  EXPECT_TRUE(service.request(*slot, jobFor(volume, 3.f), 2).has_value());
  volume->removed = true;
  EXPECT_FALSE(service.request(*slot, jobFor(volume, 3.f), 3).has_value()) << "a deleted volume's paths are gone";
  volume->removed = false;
  // Another target, transfer function or gap is another key.
  LensPathJob other = jobFor(volume, 3.f);
  other.key.targetMm.x += 1.f;
  EXPECT_FALSE(service.request(*slot, other, 4).has_value());
  other = jobFor(volume, 3.f);
  other.key.transferFunction[1].rgba.w = 0.5f;
  EXPECT_FALSE(service.request(*slot, other, 5).has_value());
  other = jobFor(volume, 3.f);
  other.key.gap.found = true;
  EXPECT_FALSE(service.request(*slot, other, 6).has_value());
}

TEST(LensPathService, SettingsOutOfRangeAreRefused) {
  const auto compute = [](const LensPathJob&, int) { return LensPath{}; };
  EXPECT_THROW(LensPathService({.workers = 0}, compute), std::invalid_argument);
  EXPECT_THROW(LensPathService({.workers = LensPathServiceLimits::kMaxWorkers + 1}, compute), std::invalid_argument);
  EXPECT_THROW(LensPathService({.workers = 1, .cacheEntries = LensPathServiceLimits::kMaxCacheEntries + 1}, compute),
               std::invalid_argument);
  SessionTiming timing;
  EXPECT_GE(lensPathServiceSettings(timing).workers, 1) << "automatic: at least one";
  timing.lensPathWorkers = 3;
  timing.lensPathCacheEntries = 7;
  EXPECT_EQ(lensPathServiceSettings(timing).workers, 3);
  EXPECT_EQ(lensPathServiceSettings(timing).cacheEntries, 7u);
}

TEST(LensPathService, AnInteractiveEyeIsRoundedToTheVolumesVoxels) {
  Volume v(VoxelType::kUint8, Vec3i{8, 8, 8}, Vec3f{0.5f, 2.f, 1.f});
  const Vec3f eye = lensPathEye(v, {10.3f, -20.2f, 0.26f});
  EXPECT_FLOAT_EQ(eye.x, 10.5f);
  EXPECT_FLOAT_EQ(eye.y, -20.f);
  EXPECT_FLOAT_EQ(eye.z, 0.5f);
}

}  // namespace
}  // namespace unveil::session

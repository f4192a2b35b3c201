// The render service's fairness: clients take turns, a client that always has work cannot starve the others, and
// scheduling a running client gives it exactly one more turn; its lens path workers.
#include "session/render_service.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "session/backend_selection.h"

namespace unveil::session {
namespace {

struct Log {
  std::mutex mutex;
  std::condition_variable changed;
  std::vector<std::string> runs;

  void add(const std::string& name) {
    const std::lock_guard lock(mutex);
    runs.push_back(name);
    changed.notify_all();
  }
  bool waitFor(std::size_t count) {
    std::unique_lock lock(mutex);
    return changed.wait_for(lock, std::chrono::seconds(10), [&] { return runs.size() >= count; });
  }
};

// Runs `turns` times, asking for another turn each time (a session whose user never stops).
class GreedyClient final : public RenderClient, public std::enable_shared_from_this<GreedyClient> {
 public:
  GreedyClient(std::string name, RenderService& service, Log& log, int turns,
               RenderPriority priority = RenderPriority::kInteractive)
      : RenderClient(priority), name_(std::move(name)), service_(service), log_(log), turns_(turns) {}
  void runOnWorker(WorkerContext&) override {
    log_.add(name_);
    if (--turns_ > 0) service_.schedule(shared_from_this());
  }

 private:
  std::string name_;
  RenderService& service_;
  Log& log_;
  int turns_;
};

// Holds the single worker until released, so that the clients queue up in a known order.
class GateClient final : public RenderClient {
 public:
  void runOnWorker(WorkerContext&) override {
    std::unique_lock lock(mutex_);
    entered_ = true;
    changed_.notify_all();
    changed_.wait(lock, [&] { return open_; });
  }
  void waitEntered() {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return entered_; });
  }
  void open() {
    const std::lock_guard lock(mutex_);
    open_ = true;
    changed_.notify_all();
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  bool entered_ = false;
  bool open_ = false;
};

TEST(RenderService, BusyClientDoesNotStarveOthers) {
  RenderService service(makeBackends({.backend = "cpu", .cpuThreads = 1}));
  Log log;
  auto gate = std::make_shared<GateClient>();
  service.schedule(gate);
  gate->waitEntered();
  auto greedy = std::make_shared<GreedyClient>("A", service, log, 50);
  auto b = std::make_shared<GreedyClient>("B", service, log, 3);
  auto c = std::make_shared<GreedyClient>("C", service, log, 3);
  service.schedule(greedy);
  service.schedule(b);
  service.schedule(c);
  gate->open();
  ASSERT_TRUE(log.waitFor(56));
  // Round robin: B and C each run once between two turns of A while they have work.
  const std::vector<std::string> expected{"A", "B", "C", "A", "B", "C", "A", "B", "C", "A", "A"};
  const std::lock_guard lock(log.mutex);
  EXPECT_EQ(std::vector<std::string>(log.runs.begin(), log.runs.begin() + 11), expected);
}

TEST(RenderService, InteractiveWorkGoesBeforeBulkWork) {
  RenderService service(makeBackends({.backend = "cpu", .cpuThreads = 1}));
  Log log;
  auto gate = std::make_shared<GateClient>();
  service.schedule(gate);
  gate->waitEntered();
  // The REST bands queue first, the session frames after them: the session still goes first.
  auto rest = std::make_shared<GreedyClient>("R", service, log, 3, RenderPriority::kBulk);
  auto other = std::make_shared<GreedyClient>("Q", service, log, 2, RenderPriority::kBulk);
  auto session = std::make_shared<GreedyClient>("S", service, log, 2);
  service.schedule(rest);
  service.schedule(other);
  service.schedule(session);
  gate->open();
  ASSERT_TRUE(log.waitFor(7));
  const std::vector<std::string> expected{"S", "S", "R", "Q", "R", "Q", "R"};
  const std::lock_guard lock(log.mutex);
  EXPECT_EQ(log.runs, expected);
}

TEST(RenderService, LongestBusyIsTheCurrentTurnsAge) {
  RenderService service(makeBackends({.backend = "cpu", .cpuThreads = 1}));
  EXPECT_EQ(service.longestBusy().count(), 0);
  auto gate = std::make_shared<GateClient>();
  service.schedule(gate);
  gate->waitEntered();
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  EXPECT_GE(service.longestBusy().count(), 30);
  gate->open();
  service.runNow([](WorkerContext&) {});  // after the gate's turn
  // runNow's caller is answered just before its worker counts itself idle.
  const auto giveUpAt = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (service.longestBusy().count() >= 30 && std::chrono::steady_clock::now() < giveUpAt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_LT(service.longestBusy().count(), 30);
}

TEST(RenderService, RescheduleWhileRunningGivesOneMoreTurn) {
  RenderService service(makeBackends({.backend = "cpu", .cpuThreads = 1}));
  Log log;
  struct Client final : RenderClient, std::enable_shared_from_this<Client> {
    RenderService* service;
    Log* log;
    int runs = 0;
    void runOnWorker(WorkerContext&) override {
      if (runs++ == 0) {
        for (int i = 0; i < 5; ++i) service->schedule(shared_from_this());
      }
      log->add("X");
    }
  };
  auto client = std::make_shared<Client>();
  client->service = &service;
  client->log = &log;
  // The worker is held so that both calls find the client queued, not already run.
  auto gate = std::make_shared<GateClient>();
  service.schedule(gate);
  gate->waitEntered();
  service.schedule(client);
  service.schedule(client);  // already queued: no second entry
  gate->open();
  ASSERT_TRUE(log.waitFor(2));
  // A last one-shot job runs after anything the client might still have had queued.
  service.runNow([](WorkerContext&) {});
  const std::lock_guard lock(log.mutex);
  EXPECT_EQ(log.runs.size(), 2u);
}

TEST(RenderService, RunNowReturnsValuesAndExceptions) {
  RenderService service(makeBackends({.backend = "cpu", .cpuThreads = 1}));
  EXPECT_EQ(service.runNow([](WorkerContext& context) { return context.backend.name(); }), "cpu");
  EXPECT_THROW(service.runNow([](WorkerContext&) -> int { throw std::runtime_error("no"); }), std::runtime_error);
}

// One set of lens path workers per service, whose answers are the path chooseLensPath gives (here on the host:
// the volume is resident on the CPU group); none once stopped.
TEST(RenderService, LensPathWorkersAreStartedOnceAndAnswerAsChooseLensPath) {
  RenderService service(makeBackends({.backend = "cpu", .cpuThreads = 1}));
  Volume volume(VoxelType::kUint8, Vec3i{16, 16, 16}, Vec3f{1, 1, 1});
  for (int z = 6; z < 10; ++z)
    for (int y = 6; y < 10; ++y)
      for (int x = 6; x < 10; ++x) volume.setRaw(x, y, z, 255.f);
  const auto record = std::make_shared<VolumeRecord>("block", std::move(volume));
  service.addVolume(record->loaded);
  LensPathService* paths = service.lensPaths({.workers = 2, .cacheEntries = 8});
  ASSERT_NE(paths, nullptr);
  EXPECT_EQ(service.lensPaths({.workers = 5, .cacheEntries = 1}), paths) << "the first call's service";
  EXPECT_EQ(paths->workerCount(), 2);

  LensPathJob job;
  job.volume = record;
  job.group = 0;
  job.key.volume = record.get();
  job.key.eyeMm = {8.f, -60.f, 8.f};
  job.key.targetMm = {8.f, 7.f, 8.f};
  job.key.transferFunction = transferFunctionPreset("baggage").points;
  const auto slot = paths->openSlot();
  ASSERT_FALSE(paths->request(*slot, job, 1).has_value());
  std::optional<LensPathAnswer> answer;
  for (int i = 0; i < 60'000 && !answer; ++i) {
    answer = paths->takeAnswer(*slot);
    if (!answer) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_TRUE(answer.has_value());
  ASSERT_FALSE(answer->error);
  const LensPath expected = computeLensPath(job);
  EXPECT_EQ(answer->path.kind, expected.kind);
  EXPECT_EQ(answer->path.waypoints.size(), expected.waypoints.size());
  EXPECT_FLOAT_EQ(answer->path.opacity, expected.opacity);

  service.stop();
  EXPECT_EQ(service.lensPaths({.workers = 1}), nullptr);
}

}  // namespace
}  // namespace unveil::session

// The render service: one worker thread per backend, shared round-robin by the clients (sessions, REST calls)
// that have work. Backends of one memory domain (the render contexts of one GPU) form a device group that shares
// its resident volumes; a client bound to a group runs only on that group's workers. Workers never touch sockets;
// clients hand results back to their own executors.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <future>
#include <map>
#include <optional>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "render/backend.h"
#include "render/image/image.h"
#include "session/frame_pipeline.h"
#include "session/lens_path_service.h"

namespace unveil::session {

// What a client's work may use on the worker that runs it: the worker's frame tools, and where it runs. Valid
// only during the call.
struct WorkerContext : FrameTools {
  int workerIndex = 0;
  int groupIndex = 0;  // the device group of the worker
};

// Interactive work (session frames) is taken before bulk work (REST renders and picks) whenever both wait; among
// one priority, clients take turns in the order they became ready.
enum class RenderPriority { kInteractive, kBulk };

class RenderClient {
 public:
  static constexpr int kAnyGroup = -1;
  explicit RenderClient(RenderPriority priority = RenderPriority::kInteractive) : priority_(priority) {}
  virtual ~RenderClient() = default;
  RenderPriority priority() const { return priority_; }
  // Does the client's pending work (typically: one frame). Runs on a worker, never on two at once.
  virtual void runOnWorker(WorkerContext& context) = 0;

 private:
  friend class RenderService;
  enum class State { kIdle, kQueued, kRunning, kRunningAgain };
  // Guarded by the service's mutex.
  State state_ = State::kIdle;
  RenderPriority priority_;
  int group_ = kAnyGroup;
  bool countedAsSession_ = false;
  bool sessionEnded_ = false;  // after releaseSession: never counted again
};

// What one device group holds and serves, for /metrics and placement.
struct DeviceGroupStatus {
  std::string name;  // the memory domain: "cuda:0", "cpu"
  std::size_t workers = 0;
  std::size_t sessions = 0;  // sessions bound to the group
  std::size_t volumes = 0;
  std::uint64_t residentBytes = 0;
  std::uint64_t freeBytes = 0;  // the device's free memory; 0 where not applicable
};

// Where a new session goes: among the groups holding its volume, the one with the fewest sessions, then the most
// free memory, then the lowest index. Returns RenderClient::kAnyGroup when no group holds the volume.
int chooseDeviceGroup(const std::vector<DeviceGroupStatus>& groups, const std::vector<bool>& holdsVolume);

class RenderService {
 public:
  explicit RenderService(std::vector<std::unique_ptr<RenderBackend>> backends);
  ~RenderService();
  RenderService(const RenderService&) = delete;
  RenderService& operator=(const RenderService&) = delete;

  // Queues the client at the back unless it is already waiting; a client that is running gets one more turn
  // after it finishes (at the back again, so that every waiting client runs first).
  void schedule(std::shared_ptr<RenderClient> client);

  // Runs fn on a worker in turn with everyone else and waits for it; exceptions come back to the caller. With a
  // volume, on a worker of a group that holds it (the least loaded).
  template <typename Fn>
  auto runNow(Fn fn, const LoadedVolume* volume = nullptr, RenderPriority priority = RenderPriority::kBulk)
      -> std::invoke_result_t<Fn, WorkerContext&>;

  // Binds a session to the least loaded group holding the volume, unless its group holds it already; returns the
  // group. Throws BackendError when no group holds the volume.
  int bindSession(RenderClient& client, const LoadedVolume& volume);
  // The session ended: its group serves one session less. Call it when the session closes, not from a
  // destructor (the last reference to a client may drop inside the service).
  void releaseSession(RenderClient& client);

  // On every device group where it fits; throws BackendError when it fits on none (the first group's reason).
  void addVolume(const LoadedVolume& volume);
  void removeVolume(const LoadedVolume& volume);
  // On the calling thread, every group holding the volume builds the tables `frame` renders with
  // (RenderBackend::prepareTables): for a volume loaded ahead of its user, so that its first frame does not wait.
  void prepareTables(const LoadedVolume& volume, const PreparedFrame& frame);
  // Summed over the groups holding the volume.
  std::uint64_t residentBytes(const LoadedVolume& volume);
  std::vector<DeviceGroupStatus> groupStatus() const;
  // The groups' names ("cuda:0,cuda:1"), and the JPEG encoder of each ("nvjpeg" or "turbojpeg") in the same order.
  std::string backendName() const;
  std::string jpegEncoderName() const;
  std::size_t queueDepth() const;
  // The longest time any worker has spent in its current client, zero when all are idle: a worker busy far
  // beyond the longest bounded turn (a REST band, a session frame within its deadline) is stuck.
  std::chrono::milliseconds longestBusy() const;
  std::size_t workerCount() const { return workers_.size(); }
  std::size_t groupCount() const { return groups_.size(); }
  // The lens path workers of this service's sessions (session/lens_path_service.h), started by the first call
  // with its settings; later calls get the same service (one server passes the same settings). Each path worker
  // solves a job's grid on the card of the job's device group while the volume is resident there, with a context
  // of its own (RenderBackend::makeLensPathContext, never a render worker's backend), else on the host. Null
  // once the service is stopped.
  LensPathService* lensPaths(const LensPathServiceSettings& settings);
  // Stops the workers after their current client, then the lens path workers; waiting clients are dropped.
  void stop();

 private:
  struct Worker {
    std::unique_ptr<RenderBackend> backend;
    std::mutex backendMutex;  // backends take one call at a time
    std::thread thread;
    int group = 0;
    std::optional<std::chrono::steady_clock::time_point> busySince;  // guarded by the service's mutex_
  };
  struct Group {
    std::string domain;
    std::vector<Worker*> workers;  // workers[0] adds and removes the group's volumes
    std::size_t sessions = 0;      // guarded by mutex_
  };

  void workerLoop(Worker& worker, int index);
  LensPath computeOnPathWorker(const LensPathJob& job, int pathWorker);
  // Call with mutex_ held.
  std::shared_ptr<RenderClient> takeClientFor(int group);
  std::vector<DeviceGroupStatus> groupStatusLocked() const;
  std::vector<bool> holdersLocked(const LoadedVolume& volume) const;

  std::vector<std::unique_ptr<Worker>> workers_;
  std::vector<Group> groups_;
  // For each resident volume, which groups hold it. Guarded by mutex_.
  std::map<const LoadedVolume*, std::vector<bool>> residentOn_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  // Ready clients by priority: ready_[0] interactive, ready_[1] bulk.
  std::deque<std::shared_ptr<RenderClient>> ready_[2];
  bool stopping_ = false;

  std::mutex lensPathsMutex_;
  bool lensPathsStopped_ = false;  // guarded by lensPathsMutex_
  // Per path worker, per group: its solver context, made on its first job there (touched only by that worker).
  std::vector<std::vector<std::unique_ptr<LensPathContext>>> pathContexts_;
  std::unique_ptr<LensPathService> lensPaths_;
};

namespace detail {
template <typename Fn, typename Result>
class OneShotClient final : public RenderClient {
 public:
  OneShotClient(Fn fn, RenderPriority priority) : RenderClient(priority), fn_(std::move(fn)) {}
  void runOnWorker(WorkerContext& context) override {
    try {
      if constexpr (std::is_void_v<Result>) {
        fn_(context);
        promise_.set_value();
      } else {
        promise_.set_value(fn_(context));
      }
    } catch (...) {
      promise_.set_exception(std::current_exception());
    }
  }
  std::future<Result> future() { return promise_.get_future(); }

 private:
  Fn fn_;
  std::promise<Result> promise_;
};
}  // namespace detail

template <typename Fn>
auto RenderService::runNow(Fn fn, const LoadedVolume* volume, RenderPriority priority)
    -> std::invoke_result_t<Fn, WorkerContext&> {
  using Result = std::invoke_result_t<Fn, WorkerContext&>;
  auto client = std::make_shared<detail::OneShotClient<Fn, Result>>(std::move(fn), priority);
  if (volume) {
    const std::lock_guard lock(mutex_);
    client->group_ = chooseDeviceGroup(groupStatusLocked(), holdersLocked(*volume));
  }
  auto future = client->future();
  schedule(client);
  return future.get();
}

}  // namespace unveil::session

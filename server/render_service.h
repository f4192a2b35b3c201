// The render service: one worker thread per backend, shared round-robin by the clients (sessions, REST calls)
// that have work. Workers never touch sockets; clients hand results back to their own executors.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "protocol/rest_messages.h"
#include "render/backend.h"
#include "render/image/image.h"

namespace unveil::server {

// What a client's work may use on the worker that runs it. Valid only during the call.
struct WorkerContext {
  RenderBackend& backend;
  JpegEncoder& jpeg;
  ImageRgba8& image;  // reused between frames to avoid reallocating
  int workerIndex = 0;
};

struct EncodedImage {
  std::vector<std::uint8_t> bytes;
  int width = 0;
  int height = 0;
  double renderMs = 0.0;
  double encodeMs = 0.0;
};

// Renders a prepared frame and encodes it with the worker's encoder.
EncodedImage renderAndEncode(WorkerContext& context, const LoadedVolume& volume, const PreparedFrame& frame,
                             protocol::ImageFormat format, int jpegQuality);

class RenderClient {
 public:
  virtual ~RenderClient() = default;
  // Does the client's pending work (typically: one frame). Runs on a worker, never on two at once.
  virtual void runOnWorker(WorkerContext& context) = 0;

 private:
  friend class RenderService;
  enum class State { kIdle, kQueued, kRunning, kRunningAgain };
  State state_ = State::kIdle;  // guarded by the service's mutex
};

class RenderService {
 public:
  explicit RenderService(std::vector<std::unique_ptr<RenderBackend>> backends);
  ~RenderService();
  RenderService(const RenderService&) = delete;
  RenderService& operator=(const RenderService&) = delete;

  // Queues the client at the back unless it is already waiting; a client that is running gets one more turn
  // after it finishes (at the back again, so that every waiting client runs first).
  void schedule(std::shared_ptr<RenderClient> client);

  // Runs fn on a worker in turn with everyone else and waits for it; exceptions come back to the caller.
  template <typename Fn>
  auto runNow(Fn fn) -> std::invoke_result_t<Fn, WorkerContext&>;

  // On every backend; throws BackendError (after undoing what was done) when one cannot take the volume.
  void addVolume(const LoadedVolume& volume);
  void removeVolume(const LoadedVolume& volume);
  // Waits for the backends to be free: call it after addVolume, not per request.
  std::uint64_t residentBytes(const LoadedVolume& volume);
  std::string backendName() const;
  // The JPEG encoder of each worker's backend ("nvjpeg" or "turbojpeg"), comma-separated like backendName.
  std::string jpegEncoderName() const;
  std::size_t queueDepth() const;
  std::size_t workerCount() const { return workers_.size(); }
  // Stops the workers after their current client; waiting clients are dropped.
  void stop();

 private:
  struct Worker {
    std::unique_ptr<RenderBackend> backend;
    std::mutex backendMutex;  // backends take one call at a time
    std::thread thread;
  };

  void workerLoop(Worker& worker, int index);

  std::vector<std::unique_ptr<Worker>> workers_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::shared_ptr<RenderClient>> ready_;
  bool stopping_ = false;
};

namespace detail {
template <typename Fn, typename Result>
class OneShotClient final : public RenderClient {
 public:
  explicit OneShotClient(Fn fn) : fn_(std::move(fn)) {}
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
auto RenderService::runNow(Fn fn) -> std::invoke_result_t<Fn, WorkerContext&> {
  using Result = std::invoke_result_t<Fn, WorkerContext&>;
  auto client = std::make_shared<detail::OneShotClient<Fn, Result>>(std::move(fn));
  auto future = client->future();
  schedule(client);
  return future.get();
}

}  // namespace unveil::server

// A fixed pool of worker threads running one parallel loop at a time (the caller's thread joins in).
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace unveil {

class ThreadPool {
 public:
  // threadCount 0: one per hardware thread.
  explicit ThreadPool(int threadCount = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int threadCount() const { return static_cast<int>(workers_.size()) + 1; }
  // Runs task(i) for i in [0, count) across the pool and returns when all are done. Calls are serialised.
  void parallelFor(int count, const std::function<void(int)>& task);

 private:
  void workerLoop();
  void runTasks();

  std::vector<std::thread> workers_;
  std::mutex callMutex_;  // one parallelFor at a time
  std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable done_;
  const std::function<void(int)>* task_ = nullptr;
  int count_ = 0;
  int next_ = 0;
  int active_ = 0;
  std::uint64_t generation_ = 0;
  bool stop_ = false;
};

}  // namespace unveil

// Worker pool for the CPU backend.
#include "render/cpu/thread_pool.h"

#include <algorithm>

namespace unveil {

ThreadPool::ThreadPool(int threadCount) {
  int n = threadCount > 0 ? threadCount : static_cast<int>(std::thread::hardware_concurrency());
  n = std::max(n, 1);
  for (int i = 1; i < n; ++i) workers_.emplace_back([this] { workerLoop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& t : workers_) t.join();
}

void ThreadPool::runTasks() {
  for (;;) {
    int i;
    {
      std::lock_guard lock(mutex_);
      if (next_ >= count_) return;
      i = next_++;
    }
    (*task_)(i);
  }
}

void ThreadPool::workerLoop() {
  std::uint64_t seen = 0;
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      ++active_;
    }
    runTasks();
    {
      std::lock_guard lock(mutex_);
      --active_;
    }
    done_.notify_all();
  }
}

void ThreadPool::parallelFor(int count, const std::function<void(int)>& task) {
  std::lock_guard call(callMutex_);
  {
    std::lock_guard lock(mutex_);
    task_ = &task;
    count_ = count;
    next_ = 0;
    ++generation_;
  }
  wake_.notify_all();
  runTasks();
  std::unique_lock lock(mutex_);
  done_.wait(lock, [&] { return next_ >= count_ && active_ == 0; });
  task_ = nullptr;
}

}  // namespace unveil

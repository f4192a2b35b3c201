// Passes over a volume split among threads: the tables derived once per volume (brick ranges, cell maxima and
// distances, normals, the value range and histogram) are built this way, each thread on a part of its own.
#pragma once

#include <atomic>
#include <cstdint>
#include <exception>
#include <thread>
#include <utility>
#include <vector>

namespace unveil {

// The voxels (or cells) a worker of a pass over a volume's table must have before the pass splits by its own choice:
// below it, starting threads and waiting on them costs more than they save, most of all while other sessions'
// renders keep every core busy (bench/loaders/unveil_volume_tables_bench: on two busy cores a 128^3 bag's cell
// maxima took 5 times as long split as on one thread).
constexpr std::int64_t kVoxelsPerPassWorker = std::int64_t{1} << 22;

// The threads a pass over `count` items asks for: `threads` when positive, else one per hardware thread; never
// more than there are items, at least one.
inline int passThreads(int threads, std::int64_t count) {
  std::int64_t n = threads > 0 ? threads : static_cast<std::int64_t>(std::thread::hardware_concurrency());
  if (n > count) n = count;
  return n < 1 ? 1 : static_cast<int>(n);
}

// The same for a pass over `count` items that hold `work` voxels in all: of its own choice (`threads` 0) one thread
// per `workPerThread` voxels at most; `threads` when positive, as tests and benches ask for them.
inline int passThreads(int threads, std::int64_t count, std::int64_t work, std::int64_t workPerThread) {
  if (threads > 0) return passThreads(threads, count);
  const std::int64_t byWork = workPerThread > 0 ? (work + workPerThread - 1) / workPerThread : count;
  return passThreads(0, byWork < count ? byWork : count);
}

// Part `part` of the `parts` contiguous ranges that split [0, count): [begin, end), the first ones one longer
// where it does not divide.
inline std::pair<std::int64_t, std::int64_t> rangeOf(std::int64_t count, int parts, int part) {
  const std::int64_t base = count / parts, extra = count % parts;
  const std::int64_t begin = part * base + (part < extra ? part : extra);
  return {begin, begin + base + (part < extra ? 1 : 0)};
}

// Runs task(worker, workers) for worker 0 to workers - 1 at once, worker 0 on the calling thread and each other on a
// thread of its own, and returns when all have ended; the first exception a task threw is rethrown then. `workers`
// is `wanted`, or fewer where the system gives fewer threads: every worker learns the count before it starts, so
// tasks that wait on each other's progress may split their work by it (and must not throw while others wait).
template <typename Task>
void runWorkers(int wanted, const Task& task) {
  if (wanted <= 1) {
    task(0, 1);
    return;
  }
  std::atomic<int> workers{0};  // 0 until every thread that could be started is
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(wanted));
  auto run = [&](int worker) {
    workers.wait(0, std::memory_order_acquire);
    if (worker >= workers.load(std::memory_order_acquire)) return;
    try {
      task(worker, workers.load(std::memory_order_relaxed));
    } catch (...) {
      errors[static_cast<std::size_t>(worker)] = std::current_exception();
    }
  };
  std::vector<std::thread> threads;
  try {
    threads.reserve(static_cast<std::size_t>(wanted - 1));
    for (int worker = 1; worker < wanted; ++worker) threads.emplace_back(run, worker);
  } catch (...) {
    // Fewer threads than asked for: the work is split among those there are.
  }
  workers.store(static_cast<int>(threads.size()) + 1, std::memory_order_release);
  workers.notify_all();
  run(0);
  for (std::thread& t : threads) t.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

// Calls task(part, begin, end) for the contiguous ranges that split [0, count) among `parts` workers (runWorkers).
template <typename Task>
void forEachRange(std::int64_t count, int parts, const Task& task) {
  if (count <= 0) return;
  runWorkers(passThreads(parts, count), [&](int worker, int workers) {
    const auto [begin, end] = rangeOf(count, workers, worker);
    task(worker, begin, end);
  });
}

}  // namespace unveil

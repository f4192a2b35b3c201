// A watchdog for tests of work that must end: it runs on its own thread, and when it has not finished in time the
// test fails and the process ends, so that a renderer that loops forever fails ctest instead of hanging it.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>

namespace unveil::test {

// Generous: every bounded render in the tests takes well under a second on one core; the limit only has to tell
// "finished" from "never finishes".
constexpr std::chrono::seconds kWatchdogLimit{60};

// Returns fn()'s result (or rethrows its exception). A thread stuck in a loop cannot be stopped from outside, so
// on a timeout the process exits with a failure after saying what did not finish.
template <class Fn>
auto finishesWithin(std::chrono::seconds limit, const std::string& what, Fn&& fn) -> std::invoke_result_t<Fn&> {
  using Result = std::invoke_result_t<Fn&>;
  std::packaged_task<Result()> task(std::forward<Fn>(fn));
  std::future<Result> done = task.get_future();
  std::thread worker(std::move(task));
  if (done.wait_for(limit) != std::future_status::ready) {
    ADD_FAILURE() << what << " did not finish within " << limit.count() << " s";
    std::fprintf(stderr, "watchdog: %s did not finish within %lld s; ending the test process\n", what.c_str(),
                 static_cast<long long>(limit.count()));
    std::fflush(stderr);
    std::fflush(stdout);
    worker.detach();
    std::_Exit(EXIT_FAILURE);
  }
  worker.join();
  return done.get();
}

template <class Fn>
auto finishesInTime(const std::string& what, Fn&& fn) {
  return finishesWithin(kWatchdogLimit, what, std::forward<Fn>(fn));
}

}  // namespace unveil::test

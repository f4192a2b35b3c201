// `unveil serve --scenario`: an unknown name stops the server before it binds, with the known names in the error;
// a small scenario is built into the cache and served under its name.
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <string>
#include <vector>

#include "server_test_util.h"
#include "test_client.h"

extern char** environ;

namespace unveil::server {
namespace {

using namespace std::chrono_literals;

struct Spawned {
  pid_t pid = -1;
  int out = -1;  // stdout and stderr together
};

Spawned spawnServe(std::vector<std::string> args) {
  int pipeFds[2];
  if (pipe(pipeFds) != 0) throw std::runtime_error("pipe");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, pipeFds[1], 1);
  posix_spawn_file_actions_adddup2(&actions, pipeFds[1], 2);
  posix_spawn_file_actions_addclose(&actions, pipeFds[0]);
  args.insert(args.begin(), {UNVEIL_EXECUTABLE, "serve"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  Spawned s;
  if (posix_spawn(&s.pid, UNVEIL_EXECUTABLE, &actions, nullptr, argv.data(), environ) != 0) {
    throw std::runtime_error("cannot start " UNVEIL_EXECUTABLE);
  }
  posix_spawn_file_actions_destroy(&actions);
  close(pipeFds[1]);
  s.out = pipeFds[0];
  return s;
}

// Reads until `pattern` appears, the stream ends or the timeout passes; returns everything read.
std::string readUntil(int fd, const std::string& pattern, std::chrono::milliseconds timeout) {
  std::string text;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (text.find(pattern) == std::string::npos) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char buffer[4096];
    const ssize_t n = read(fd, buffer, sizeof buffer);
    if (n <= 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
  }
  return text;
}

int waitExit(pid_t pid, std::chrono::milliseconds timeout) {
  int status = 0;
  if (!testing::waitUntil([&] { return waitpid(pid, &status, WNOHANG) == pid; }, timeout)) {
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
    return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(ServeScenario, UnknownNameFailsClearly) {
  testing::TempDir cache("scenario-cache-unknown");
  const Spawned s = spawnServe({"--port", "0", "--demo-size", "0", "--scenario", "submarine", "--scenario-cache",
                                cache.path().string()});
  const std::string text = readUntil(s.out, "\n", 20s);
  EXPECT_EQ(waitExit(s.pid, 20s), 2);
  close(s.out);
  EXPECT_NE(text.find("unknown scenario 'submarine'"), std::string::npos) << text;
  EXPECT_NE(text.find("baggage"), std::string::npos) << text;
  EXPECT_EQ(text.find("serving"), std::string::npos) << text;
}

TEST(ServeScenario, SmallScenarioIsBuiltCachedAndServed) {
  testing::TempDir cache("scenario-cache-baggage");
  for (int start = 0; start < 2; ++start) {
    const Spawned s = spawnServe({"--port", "0", "--demo-size", "0", "--scenario", "baggage", "--scenario-grid", "24",
                                  "--scenario-cache", cache.path().string()});
    const std::string text = readUntil(s.out, "unveil: serving", 60s);
    std::smatch match;
    ASSERT_TRUE(std::regex_search(text, match, std::regex(R"(serving http://127\.0\.0\.1:(\d+)/)"))) << text;
    const auto port = static_cast<std::uint16_t>(std::stoi(match[1]));
    const auto volumes = testing::httpRequest(port, "GET", "/api/v1/volumes");
    EXPECT_EQ(volumes.status, 200u);
    EXPECT_NE(volumes.body.find("\"baggage\""), std::string::npos) << volumes.body;
    // The first start builds the volume, the second finds it.
    EXPECT_NE(text.find(start == 0 ? "baggage: wrote" : "baggage: cached"), std::string::npos) << text;
    kill(s.pid, SIGTERM);
    EXPECT_EQ(waitExit(s.pid, 20s), 0);
    close(s.out);
  }
  EXPECT_TRUE(std::filesystem::exists(cache.path() / "baggage-24.nrrd"));
}

}  // namespace
}  // namespace unveil::server

// Helpers shared by the server tests.
#include "server_test_util.h"

#include <fstream>
#include <random>
#include <thread>

namespace unveil::server::testing {

ServerLimits testLimits() {
  ServerLimits limits;
  limits.decode.executable = UNVEIL_EXECUTABLE;
  return limits;
}

ServerConfig smallServerConfig() {
  ServerConfig config;
  config.limits = testLimits();
  config.port = 0;
  config.ioThreads = 2;
  config.backends.cpuThreads = 2;
  config.demoSize = 48;
  config.limits.maxConcurrentRestRequests = 4;
  config.limits.handshakeTimeout = std::chrono::seconds(5);
  config.limits.writeStallTimeout = std::chrono::seconds(5);
  config.timing.lensOpenDuration = std::chrono::milliseconds(300);
  config.timing.lensCloseDuration = std::chrono::milliseconds(150);
  config.timing.stillDelay = std::chrono::milliseconds(60);
  // Most tests upload one small scan many times; those of copies refused (tests/server/operations_test.cpp) turn it
  // off.
  config.screening.allowCopies = true;
  return config;
}

TempDir::TempDir(const std::string& name) {
  std::random_device random;
  path_ = std::filesystem::path(UNVEIL_TEST_OUTPUT_DIR) / ("server-" + name + "-" + std::to_string(random()));
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ignored;
  std::filesystem::remove_all(path_, ignored);
}

std::string makeNrrdBytes(int n) {
  std::string text = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: " + std::to_string(n) + " " + std::to_string(n) +
                     " " + std::to_string(n) + "\nspacings: 2 2 2\nencoding: raw\n\n";
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) text.push_back(static_cast<char>((x * 255) / std::max(1, n - 1)));
    }
  }
  return text;
}

void writeFile(const std::filesystem::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

bool waitUntil(const std::function<bool()>& pred, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!pred()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

}  // namespace unveil::server::testing

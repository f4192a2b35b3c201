// What `unveil serve` is told: where to listen, which backend, which volumes, which limits.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "server/backend_selection.h"
#include "server/server_limits.h"

namespace unveil::server {

struct ServerConfig {
  static constexpr std::uint16_t kDefaultPort = 8080;
  static constexpr int kDefaultDemoSize = 256;
  std::string bindAddress = "127.0.0.1";
  std::uint16_t port = kDefaultPort;  // 0: an ephemeral port, see Server::port()
  int ioThreads = 2;
  BackendSelection backends;
  int demoSize = kDefaultDemoSize;    // 0: no demo volume
  std::filesystem::path dataDir;      // empty: none
  std::filesystem::path webDir;       // empty: none (a placeholder page is served at /)
  ServerLimits limits;
  SessionTiming timing;
};

}  // namespace unveil::server

// What `unveil serve` is told: where to listen, which backend, which volumes, which limits.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "server/server_limits.h"
#include "session/backend_selection.h"

namespace unveil::server {

struct ServerConfig {
  static constexpr std::uint16_t kDefaultPort = 8080;
  static constexpr int kDefaultDemoSize = 256;
  std::string bindAddress = "127.0.0.1";
  std::uint16_t port = kDefaultPort;  // 0: an ephemeral port, see Server::port()
  int ioThreads = 2;
  session::BackendSelection backends;
  int demoSize = kDefaultDemoSize;    // 0: no demo volume
  std::filesystem::path dataDir;      // empty: none
  std::filesystem::path webDir;       // empty: none (a placeholder page is served at /)
  ServerLimits limits;
  session::SessionTiming timing;
};

}  // namespace unveil::server

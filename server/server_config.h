// What `unveil serve` is told: where to listen, which backend, which volumes, which limits.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>

#include "server/access_guard.h"
#include "server/server_limits.h"
#include "session/backend_selection.h"
#include "session/bag_candidates.h"
#include "session/screening_service.h"

namespace unveil::server {

struct ServerConfig {
  static constexpr std::uint16_t kDefaultPort = 8080;
  static constexpr int kDefaultDemoSize = 256;
  std::string bindAddress = "127.0.0.1";
  std::uint16_t port = kDefaultPort;  // 0: an ephemeral port, see Server::port()
  int ioThreads = 2;
  session::BackendSelection backends;
  int demoSize = kDefaultDemoSize;    // 0: no demo volume
  // How long the shutdown may take (--shutdown-grace-s): Server::stop stops intake, prefetch and every decode at
  // once and fits the sessions' close into it; `unveil serve` exits when it has passed, whatever still runs.
  static constexpr std::chrono::seconds kDefaultShutdownGrace{10};
  std::chrono::seconds shutdownGrace = kDefaultShutdownGrace;
  std::filesystem::path dataDir;      // empty: none
  std::filesystem::path webDir;       // empty: none (a placeholder page is served at /)
  ServerLimits limits;
  // Who may call, from which Hosts and Origins (server/access_guard.h).
  AccessConfig access;
  // HTTPS and WSS on the same port when both are given (PEM files).
  std::filesystem::path tlsCertificate;
  std::filesystem::path tlsKey;
  session::SessionTiming timing;
  // Remote screening: on when screening.storeSpec is set (unveil serve always sets it: --state-dir or --store).
  session::ScreeningSettings screening;
  // The candidates of every calibrated volume (--candidate-budget-ms, --candidate-weights, --candidate-alarm-score);
  // scans without a calibration of their own take screening.tipMaterialScale's, as threat image projection does.
  session::CandidateCacheSettings candidates;
};

}  // namespace unveil::server

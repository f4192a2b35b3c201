// The whole server: volumes, render service, REST services and router, the listener and its I/O threads.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "server/metrics.h"
#include "server/server_config.h"
#include "server/session_hub.h"
#include "server/volume_registry.h"

namespace unveil::server {

class RenderService;
class ServerServices;
class Router;
class StaticFiles;
class Listener;
struct ServerContext;

class Server {
 public:
  explicit Server(ServerConfig config);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Creates the backends, loads the demo and the data directory, binds, and starts the I/O threads. Throws when
  // the backend or the endpoint is unavailable.
  void start();
  // Stops accepting, closes sessions with "going away", finishes running requests, joins every thread.
  // Idempotent; the destructor calls it.
  void stop();

  std::uint16_t port() const { return port_; }
  std::string url() const;
  const ServerConfig& config() const { return config_; }
  Metrics& metrics() { return metrics_; }
  VolumeRegistry& volumes() { return volumes_; }
  SessionHub& sessions() { return *sessions_; }
  ServerServices& services() { return *services_; }
  RenderService& renderService() { return *render_; }

 private:
  struct Io;

  ServerConfig config_;
  Metrics metrics_;
  VolumeRegistry volumes_;
  std::unique_ptr<SessionHub> sessions_;
  std::unique_ptr<RenderService> render_;
  std::unique_ptr<ServerServices> services_;
  std::unique_ptr<StaticFiles> files_;
  std::unique_ptr<Router> router_;
  std::unique_ptr<Io> io_;
  std::uint16_t port_ = 0;
  bool started_ = false;
  bool stopped_ = false;
};

}  // namespace unveil::server

// The whole server: volumes, render service, REST services and router, the listener and its I/O threads.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/ssl/context.hpp>

#include "server/server_config.h"
#include "session/metrics.h"
#include "session/session_hub.h"
#include "session/volume_registry.h"

namespace unveil::session {
class RenderService;
class ScreeningService;
class Services;
}  // namespace unveil::session

namespace unveil::server {

class Router;
class AccessGuard;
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
  // Stops intake (inbox, prefetch, uploads) and every decode in progress (its child killed) at once, stops
  // accepting, closes sessions with "going away" (within config().shutdownGrace), finishes running requests (a
  // decision commits), joins every thread. Idempotent; the destructor calls it.
  void stop();
  // SIGHUP: the tokens file (--auth tokens) read again now, changed or not.
  void reloadTokens();

  std::uint16_t port() const { return port_; }
  std::string url() const;
  const ServerConfig& config() const { return config_; }
  session::Metrics& metrics() { return metrics_; }
  session::VolumeRegistry& volumes() { return volumes_; }
  session::SessionHub& sessions() { return *sessions_; }
  session::Services& services() { return *services_; }
  session::RenderService& renderService() { return *render_; }
  // Null without a screening store.
  session::ScreeningService* screening() { return screening_.get(); }
  // The candidates of every calibrated volume the server holds.
  session::CandidateCache& candidates() { return *candidates_; }

 private:
  struct Io;

  ServerConfig config_;
  session::Metrics metrics_;
  session::VolumeRegistry volumes_;
  std::unique_ptr<session::SessionHub> sessions_;
  std::unique_ptr<session::RenderService> render_;
  // Before the services: volumes leave it as the services and the screening service let them go.
  std::unique_ptr<session::CandidateCache> candidates_;
  std::unique_ptr<session::Services> services_;
  std::unique_ptr<session::ScreeningService> screening_;
  std::unique_ptr<StaticFiles> files_;
  std::unique_ptr<Router> router_;
  std::unique_ptr<AccessGuard> access_;
  std::unique_ptr<boost::asio::ssl::context> tlsContext_;
  bool tls_ = false;
  std::unique_ptr<Io> io_;
  std::uint16_t port_ = 0;
  bool started_ = false;
  bool stopped_ = false;
  // Cancels every decode of this server (those its limits start), called by stop().
  std::function<void()> cancelDecodes_;
};

}  // namespace unveil::server

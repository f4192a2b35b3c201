// What every connection needs from the server, bundled so that sessions take one reference.
#pragma once

#include <atomic>
#include <memory>

#include <boost/asio/ssl/context.hpp>
#include <boost/asio/thread_pool.hpp>

#include "server/access_guard.h"
#include "server/router.h"
#include "server/server_limits.h"
#include "session/client_quota.h"
#include "session/metrics.h"
#include "session/render_service.h"
#include "session/screening_service.h"
#include "session/services.h"
#include "session/session_hub.h"
#include "session/volume_registry.h"

namespace unveil::server {

struct ServerContext {
  const ServerLimits& limits;
  const session::SessionTiming& timing;
  session::VolumeRegistry& volumes;
  session::RenderService& render;
  session::Metrics& metrics;
  session::SessionHub& sessions;
  session::Services& services;
  const Router& router;
  AccessGuard& access;
  // TLS for every connection when set (--tls-cert, --tls-key).
  boost::asio::ssl::context* tls = nullptr;
  // Runs REST requests that render, pick or load, so that I/O threads never wait on them.
  boost::asio::thread_pool& restPool;
  // REST requests handed to restPool and not answered yet; bounded so that a flood gets 503, not a queue.
  std::atomic<int> restQueued{0};
  int maxRestQueued = 0;
  // Per-client shares of the sessions and of the REST queue (limits.maxSessionsPerClient, maxRestQueuedPerClient).
  std::unique_ptr<session::ClientQuota> sessionQuota = nullptr;
  std::unique_ptr<session::ClientQuota> restQuota = nullptr;
  // Remote screening; null without a store.
  session::ScreeningService* screening = nullptr;
};

}  // namespace unveil::server

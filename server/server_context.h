// What every connection needs from the server, bundled so that sessions take one reference.
#pragma once

#include <atomic>

#include <boost/asio/thread_pool.hpp>

#include "server/metrics.h"
#include "server/render_service.h"
#include "server/router.h"
#include "server/server_limits.h"
#include "server/server_services.h"
#include "server/session_hub.h"
#include "server/volume_registry.h"

namespace unveil::server {

struct ServerContext {
  const ServerLimits& limits;
  const SessionTiming& timing;
  VolumeRegistry& volumes;
  RenderService& render;
  Metrics& metrics;
  SessionHub& sessions;
  ServerServices& services;
  const Router& router;
  // Runs REST requests that render, pick or load, so that I/O threads never wait on them.
  boost::asio::thread_pool& restPool;
  // REST requests handed to restPool and not answered yet; bounded so that a flood gets 503, not a queue.
  std::atomic<int> restQueued{0};
  int maxRestQueued = 0;
};

}  // namespace unveil::server

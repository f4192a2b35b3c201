// The REST router over real services, a CPU backend and the demo bag, for routing tests without sockets.
#pragma once

#include <string>

#include "server/access_guard.h"
#include "server/router.h"
#include "server/server_limits.h"
#include "server/static_files.h"
#include "server_test_util.h"
#include "session/metrics.h"
#include "session/render_service.h"
#include "session/services.h"
#include "session/session_hub.h"
#include "session/volume_registry.h"

namespace unveil::server::testing {

// Everything a Router stands on, built the way the server builds it: services with `limits` (their volume files
// decoded by the built `unveil decode`), a two-thread CPU backend, the 48^3 demo bag as "demo-bag", fresh data
// and web folders named after `name`, and an anonymous caller on loopback.
struct RouterStack {
  RouterStack(const ServerLimits& limits, const std::string& name);
  HttpResponse handle(HttpRequest& request) { return router.handle(request, caller); }

  ServerLimits limits;
  TempDir data;
  TempDir web;
  session::Metrics metrics;
  session::VolumeRegistry volumes;
  session::RenderService render;
  session::SessionHub hub;
  session::Services services;
  StaticFiles files;
  AccessGuard access;
  Router router;
  Caller caller;
};

}  // namespace unveil::server::testing

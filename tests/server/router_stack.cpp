// The router test stack: services, backend and folders as the server builds them.
#include "router_stack.h"

#include "render/demo/demo_bag.h"

namespace unveil::server::testing {

namespace {

ServerLimits withDecoder(ServerLimits limits) {
  limits.decode.executable = UNVEIL_EXECUTABLE;
  return limits;
}

}  // namespace

RouterStack::RouterStack(const ServerLimits& chosen, const std::string& name)
    : limits(withDecoder(chosen)),
      data(name + "-data"),
      web(name + "-web"),
      render(session::makeBackends({.backend = "cpu", .cpuThreads = 2})),
      hub(8),
      services(limits, data.path(), volumes, render, metrics, hub),
      files(web.path()),
      access(AccessConfig{}, false),
      router(services, files, access),
      caller{session::anonymousIdentity(), "127.0.0.1", {}} {
  services.registerVolume("demo-bag", makeDemoBag(48), false);
}

}  // namespace unveil::server::testing

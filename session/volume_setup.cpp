// The demo bag's registration and the decodes' shared cancellation, for the server's start and stop.
#include "session/volume_setup.h"

#include <memory>
#include <utility>

#include "render/demo/demo_bag.h"
#include "render/io/decode_process.h"

namespace unveil::session {

void registerDemoBag(Services& services, int sizeVoxels) {
  if (sizeVoxels <= 0) return;
  Volume demo = makeDemoBag(sizeVoxels);
  if (demo.name.empty()) demo.name = "demo bag";
  services.registerVolume("demo-bag", std::move(demo), false);
}

std::function<void()> shareDecodeCancellation(ServiceLimits& limits) {
  auto cancellation = std::make_shared<DecodeCancellation>();
  limits.decode.cancellation = cancellation;
  return [cancellation] { cancellation->cancel(); };
}

}  // namespace unveil::session

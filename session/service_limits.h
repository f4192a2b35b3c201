// The limits and pacing of the session library: what a REST call or a session may ask of the renderer.
#pragma once

#include <chrono>
#include <cstdint>

#include "protocol/limits.h"
#include "render/io/decode_process.h"

namespace unveil::session {

struct ServiceLimits {
  static constexpr std::uint64_t kDefaultMaxUploadBytes = 512ull << 20;
  static constexpr int kDefaultMaxConcurrentRestRequests = 8;

  // Message sizes, JSON nesting depth (64), image sizes, coordinate ranges.
  protocol::ProtocolLimits protocol;
  // A raw volume upload (POST /api/v1/volumes with a binary body); beyond it: 413.
  std::uint64_t maxUploadBytes = kDefaultMaxUploadBytes;
  // REST requests that render, pick or load at once; beyond it: 503.
  int maxConcurrentRestRequests = kDefaultMaxConcurrentRestRequests;
  // How uploads, REST loads and the data directory scan decode their files: in a child process (`unveil decode`)
  // under an address space, CPU time and wall-clock limit, or (debugging) in the server itself.
  DecodeSettings decode;
};

// How sessions pace their frames.
struct SessionTiming {
  // After input stops, one full-quality frame follows after this delay.
  std::chrono::milliseconds stillDelay{150};
  std::chrono::milliseconds lensOpenDuration{800};
  std::chrono::milliseconds lensCloseDuration{400};
  double maxAnimationFps = 60.0;
  // While input continues, the lens's automatic standoff and field of view are searched again at most this often
  // (the search runs on the CPU, on the render worker); the still frame always gets fresh values.
  std::chrono::milliseconds lensResolveInterval{250};
  // Stats replies, sent only while a session is active.
  std::chrono::milliseconds statsInterval{1000};
};

}  // namespace unveil::session

// The limits and pacing of the session library: what a REST call or a session may ask of the renderer.
#pragma once

#include <chrono>
#include <cstdint>

#include "protocol/limits.h"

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
  // While input continues, an open lens's automatic path is searched over the volume's occupancy at most this
  // often (frames in between keep the last path; the cheap checks, straight axis and kept gap, run on every
  // frame); the still frame may always search. docs/lens.md gives the search's cost.
  std::chrono::milliseconds lensPathSearchInterval{100};
  // Stats replies, sent only while a session is active.
  std::chrono::milliseconds statsInterval{1000};
};

}  // namespace unveil::session

// The limits and pacing of the session library: what a REST call or a session may ask of the renderer.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>

#include "protocol/limits.h"
#include "render/io/decode_process.h"

namespace unveil::session {

// What one frame may cost: its work bounded from the view before it starts (samples, render/work_estimate.h), and
// how long it may run before it is stopped at its next band (CPU) or launch slice (GPU).
struct FrameBudget {
  std::uint64_t maxSamples = 0;  // 0: no limit
  std::chrono::milliseconds deadline{0};  // 0: none
};

struct ServiceLimits {
  static constexpr std::uint64_t kDefaultMaxUploadBytes = 512ull << 20;
  static constexpr int kDefaultMaxConcurrentRestRequests = 8;
  // 2^36 samples: a 7680x4320 render of a 512^3 bag at the default step fits, the same at a tenth of the step
  // does not.
  static constexpr std::uint64_t kDefaultMaxRenderSamples = 1ull << 36;
  // 2^34 samples: a 3840x2160 session frame of a 512^3 bag at the default step.
  static constexpr std::uint64_t kDefaultMaxSessionFrameSamples = 1ull << 34;
  // 2^26 samples: about the work of one 640x480 session frame of the demo bag.
  static constexpr std::uint64_t kDefaultRestBandSamples = 1ull << 26;
  static constexpr double kDefaultVolumeMemoryShare = 0.6;

  // Message sizes, JSON nesting depth (64), image sizes, coordinate ranges.
  protocol::ProtocolLimits protocol;
  // A raw volume upload (POST /api/v1/volumes with a binary body); beyond it: 413.
  std::uint64_t maxUploadBytes = kDefaultMaxUploadBytes;
  // REST requests that render, pick or load at once; beyond it: 503.
  int maxConcurrentRestRequests = kDefaultMaxConcurrentRestRequests;
  // One REST render or pick: beyond maxSamples 422 too_much_work before it starts; past the deadline 503
  // deadline_exceeded. It is also stopped when its client closes the connection.
  FrameBudget restRender{kDefaultMaxRenderSamples, std::chrono::milliseconds{120'000}};
  // A REST render is cut into bands of at most this work, each one turn on a render worker after any waiting
  // session frame, so that sessions keep their frame rate while large renders run.
  std::uint64_t restBandSamples = kDefaultRestBandSamples;
  // One session frame: beyond maxSamples the session gets a too_much_work error instead of the frame; past the
  // deadline a deadline_exceeded error.
  FrameBudget sessionFrame{kDefaultMaxSessionFrameSamples, std::chrono::milliseconds{30'000}};
  // /api/v1/health answers 503 "unhealthy" while a render worker has been in one turn longer than this (a turn
  // is bounded by the deadlines above: a worker beyond it is stuck and the server should be restarted).
  std::chrono::milliseconds stuckWorkerAfter{180'000};
  // Host memory for all volumes and loads in progress together; a load beyond what is left is refused before it
  // allocates (507). 0: kDefaultVolumeMemoryShare of the machine's physical memory.
  std::uint64_t maxVolumeMemoryBytes = 0;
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
  // While input continues, an open lens's automatic path is searched over the volume's occupancy at most this
  // often (frames in between keep the last path; the cheap checks, straight axis and kept gap, run on every
  // frame); the still frame may always search. docs/lens.md gives the search's cost.
  std::chrono::milliseconds lensPathSearchInterval{100};
  // The automatic path (checks and search) of every session runs on this many path workers, threads beside the
  // render workers (session/lens_path_service.h): a frame renders with the path in use while the path for its eye
  // is computed, the next frame shows the answer, and the still frame waits for (or computes) the path for its
  // own eye. 0: the path is chosen in the frame, on the render worker (the frame waits for it).
  // kAutoLensPathWorkers: a quarter of the machine's cores, at least one.
  static constexpr int kAutoLensPathWorkers = -1;
  int lensPathWorkers = kAutoLensPathWorkers;
  // Paths kept for sessions that look at one bag the same way (volume, eye, target, transfer function, gap);
  // the least recently used goes first. An entry takes at most about 10 KiB (its key holds the transfer
  // function's points, at most ProtocolLimits::maxTransferFunctionPoints).
  static constexpr std::size_t kDefaultLensPathCacheEntries = 1024;
  std::size_t lensPathCacheEntries = kDefaultLensPathCacheEntries;
  // Stats replies, sent only while a session is active.
  std::chrono::milliseconds statsInterval{1000};
};

}  // namespace unveil::session

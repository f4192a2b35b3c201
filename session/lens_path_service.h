// The lens's automatic path off the frame's critical path: a bounded pool of path workers that run the straight
// and through-gap checks and the search for the sessions, one request in flight per session (a newer request
// replaces one still waiting), and a bounded cache through which sessions that look at one bag the same way share
// one search. A frame renders with the path in use; the next frame after an answer uses the new one.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <exception>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <unordered_map>
#include <vector>

#include "render/lens/lens_path.h"
#include "render/view/transfer_function_points.h"
#include "session/service_limits.h"
#include "session/volume_registry.h"

namespace unveil::session {

struct LensPathServiceLimits {
  // An interactive request's eye is rounded to a grid of this many voxels (of the volume's smallest spacing), so
  // that sessions moving the same way meet on one key. The eye lies outside the bag, at least as far from the
  // target as any occluder, so the axis moves by at most half as much where it passes the occluders: below the
  // search's cells (1 to 8 voxels) and its trace step (half a voxel). The still frame's eye is exact.
  static constexpr float kEyeQuantumVoxels = 1.f;
  static constexpr int kMaxWorkers = 64;
  static constexpr std::size_t kMaxCacheEntries = std::size_t{1} << 16;
};

// What one path is for: the cache's and the shared searches' key. Everything chooseLensPath reads, bit for bit;
// not the session's last free path (an answer of kNoFreePath has no waypoints, the session keeps its own).
struct LensPathKey {
  const VolumeRecord* volume = nullptr;  // compared by address; an entry keeps a weak reference to check it
  Vec3f eyeMm;                           // rounded (lensPathEye) for interactive requests, exact for the still frame
  Vec3f targetMm;
  std::optional<BoxMm> targetBoundsMm;  // the lens's (LensSettings::targetBoundsMm)
  std::vector<TransferFunctionPoint> transferFunction;
  LensGap gap;
  bool allowSearch = true;

  bool operator==(const LensPathKey& other) const;
  // Equal but for the eye: an answer for another eye of the same lens is still one to show until the next.
  bool sameLensAs(const LensPathKey& other) const;
};

struct LensPathKeyHash {
  std::size_t operator()(const LensPathKey& key) const;
};

// The eye of an interactive request: `eyeMm` rounded to kEyeQuantumVoxels of the volume's smallest spacing.
Vec3f lensPathEye(const Volume& volume, Vec3f eyeMm);

// One request: the volume (held while the request waits or runs), its key, and the device group whose card may
// solve the grid (-1: none known, the host solves).
struct LensPathJob {
  VolumeHandle volume;
  LensPathKey key;
  int group = -1;
};

// chooseLensPath for the job's key. Throws LensPathError for hostile positions, as chooseLensPath does.
LensPath computeLensPath(const LensPathJob& job, const LensPathGridSolver& solver = {});

// A finished request of one session, with the number it was sent under (newest wins).
struct LensPathAnswer {
  std::uint64_t sequence = 0;
  LensPathKey key;
  LensPath path;
  std::exception_ptr error;  // what the computation threw instead (LensPathError for hostile positions)
};

struct LensPathServiceSettings {
  int workers = 1;  // path worker threads, 1..kMaxWorkers
  // 0..kMaxCacheEntries; 0: nothing is kept (computations under way are still shared).
  std::size_t cacheEntries = SessionTiming::kDefaultLensPathCacheEntries;
};

// The service's settings from a session's timing (SessionTiming::lensPathWorkers, lensPathCacheEntries); the
// automatic worker count resolved for this machine. Only for a timing with path workers (not 0).
LensPathServiceSettings lensPathServiceSettings(const SessionTiming& timing);

class LensPathService {
 public:
  // Runs one job on path worker `worker` (0..workers-1). The server's solves the grid on the card of the job's
  // group where the volume is resident there (RenderService), tests inject their own.
  using Compute = std::function<LensPath(const LensPathJob& job, int worker)>;

  struct Counters {
    std::uint64_t computed = 0;  // paths computed: by the path workers and in the callers' own turn
    std::uint64_t computedHere = 0;  // of which in the caller's turn (resolveNow)
    std::uint64_t cacheHits = 0;
    std::uint64_t joined = 0;    // requests that joined a computation of the same key already under way
    std::uint64_t replaced = 0;  // waiting requests replaced by a newer one of their session
  };

  // A session's place in the service: its waiting request, the computation it waits on, its newest answer.
  // Closing it (or dropping the last reference) drops its waiting request.
  class Slot;

  // Throws std::invalid_argument for settings out of range.
  LensPathService(LensPathServiceSettings settings, Compute compute);
  // Stops the workers after their current job; waiting requests are dropped.
  ~LensPathService();
  LensPathService(const LensPathService&) = delete;
  LensPathService& operator=(const LensPathService&) = delete;

  std::shared_ptr<Slot> openSlot();

  // Never waits for a computation. A cached path comes back at once (and any older request of the slot is
  // dropped); otherwise the job waits in the slot, replacing one waiting there, and its answer comes later
  // through takeAnswer. A key already being computed is joined, when the slot has nothing else in flight.
  std::optional<LensPath> request(Slot& slot, LensPathJob job, std::uint64_t sequence);
  // The newest answer that came for the slot since the last call, if any.
  std::optional<LensPathAnswer> takeAnswer(Slot& slot);
  // For the still frame: the cached path, else the computation of the same key under way (waited for), else
  // `computeHere` on the calling thread (shared with whoever asks for the key meanwhile). The slot's waiting
  // request is dropped (it is older). Rethrows what the computation threw.
  LensPath resolveNow(Slot& slot, const LensPathJob& job, const std::function<LensPath(const LensPathJob&)>& computeHere);

  Counters counters() const;
  int workerCount() const { return static_cast<int>(threads_.size()); }
  std::size_t cacheSize() const;

  struct Core;

 private:
  std::shared_ptr<Core> core_;
  std::vector<std::thread> threads_;
};

}  // namespace unveil::session

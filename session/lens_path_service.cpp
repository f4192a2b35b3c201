// The lens path workers: per-session slots taken in turn, searches of one key shared, answers kept in an LRU cache.
#include "session/lens_path_service.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>
#include <string>

namespace unveil::session {

namespace {

std::uint32_t bits(float v) { return std::bit_cast<std::uint32_t>(v); }
bool same(float a, float b) { return bits(a) == bits(b); }
bool same(Vec3f a, Vec3f b) { return same(a.x, b.x) && same(a.y, b.y) && same(a.z, b.z); }
bool same(Vec4f a, Vec4f b) { return same(a.x, b.x) && same(a.y, b.y) && same(a.z, b.z) && same(a.w, b.w); }

bool same(const std::optional<BoxMm>& a, const std::optional<BoxMm>& b) {
  if (a.has_value() != b.has_value()) return false;
  return !a || (same(a->minMm, b->minMm) && same(a->maxMm, b->maxMm));
}

bool same(const LensGap& a, const LensGap& b) {
  return a.found == b.found && a.axisBlocked == b.axisBlocked && same(a.targetMm, b.targetMm) &&
         same(a.axis, b.axis) && same(a.narrowestMm, b.narrowestMm) &&
         same(a.narrowestRadiusMm, b.narrowestRadiusMm) && same(a.mouthMm, b.mouthMm);
}

bool same(const std::vector<TransferFunctionPoint>& a, const std::vector<TransferFunctionPoint>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!same(a[i].value, b[i].value) || !same(a[i].rgba, b[i].rgba)) return false;
  }
  return true;
}

struct Hasher {
  std::size_t h = 0xcbf29ce484222325ull;
  void add(std::uint64_t v) { h = (h ^ v) * 0x100000001b3ull; }
  void add(float v) { add(static_cast<std::uint64_t>(bits(v))); }
  void add(Vec3f v) {
    add(v.x);
    add(v.y);
    add(v.z);
  }
};

}  // namespace

bool LensPathKey::sameLensAs(const LensPathKey& o) const {
  return volume == o.volume && same(targetMm, o.targetMm) && same(targetBoundsMm, o.targetBoundsMm) &&
         same(transferFunction, o.transferFunction) && same(gap, o.gap);
}

bool LensPathKey::operator==(const LensPathKey& o) const {
  return sameLensAs(o) && same(eyeMm, o.eyeMm) && allowSearch == o.allowSearch;
}

std::size_t LensPathKeyHash::operator()(const LensPathKey& key) const {
  Hasher h;
  h.add(static_cast<std::uint64_t>(reinterpret_cast<std::uintptr_t>(key.volume)));
  h.add(key.eyeMm);
  h.add(key.targetMm);
  if (key.targetBoundsMm) {
    h.add(key.targetBoundsMm->minMm);
    h.add(key.targetBoundsMm->maxMm);
  }
  for (const TransferFunctionPoint& p : key.transferFunction) {
    h.add(p.value);
    h.add(p.rgba.w);
  }
  h.add(key.gap.mouthMm);
  h.add(key.gap.narrowestMm);
  h.add(static_cast<std::uint64_t>(key.gap.found) | static_cast<std::uint64_t>(key.allowSearch) << 1);
  return h.h;
}

LensPathServiceSettings lensPathServiceSettings(const SessionTiming& timing) {
  LensPathServiceSettings settings;
  settings.workers = timing.lensPathWorkers;
  if (settings.workers == SessionTiming::kAutoLensPathWorkers) {
    const int cores = static_cast<int>(std::thread::hardware_concurrency());
    settings.workers = std::clamp(cores / 4, 1, LensPathServiceLimits::kMaxWorkers);
  }
  settings.cacheEntries = timing.lensPathCacheEntries;
  return settings;
}

Vec3f lensPathEye(const Volume& volume, Vec3f eyeMm) {
  const float quantumMm = LensPathServiceLimits::kEyeQuantumVoxels * minComponent(volume.spacingMm());
  if (!(quantumMm > 0.f)) return eyeMm;
  auto round = [quantumMm](float v) {
    const float r = std::round(v / quantumMm) * quantumMm;
    return std::isfinite(r) ? r : v;  // a hostile eye stays as it is: chooseLensPath refuses it
  };
  return {round(eyeMm.x), round(eyeMm.y), round(eyeMm.z)};
}

LensPath computeLensPath(const LensPathJob& job, const LensPathGridSolver& solver) {
  LensPathRequest request;
  request.eyeMm = job.key.eyeMm;
  request.targetMm = job.key.targetMm;
  request.targetBoundsMm = job.key.targetBoundsMm;
  request.gap = job.key.gap;
  request.allowSearch = job.key.allowSearch;
  TransferFunction transferFunction;
  transferFunction.points = job.key.transferFunction;
  const LoadedVolume& loaded = job.volume->loaded;
  return chooseLensPath(loaded.volume, &loaded.ranges, transferFunction, request, solver, &job.volume->targetRegions);
}

// One computation of a key, under way or done; the slots that wait on it, each with its request's number.
struct Flight {
  std::vector<std::pair<std::weak_ptr<LensPathService::Slot>, std::uint64_t>> waiting;
  bool done = false;
  LensPath path;
  std::exception_ptr error;
};

class LensPathService::Slot : public std::enable_shared_from_this<Slot> {
 public:
  // All guarded by the core's mutex.
  std::optional<std::pair<LensPathJob, std::uint64_t>> waiting;
  std::shared_ptr<Flight> flight;  // the computation this slot waits on (its one in flight)
  std::optional<LensPathAnswer> answer;
  bool queued = false;             // in Core::ready
};

struct LensPathService::Core {
  struct Entry {
    LensPathKey key;
    LensPath path;
    std::weak_ptr<const VolumeRecord> volume;
  };

  LensPathServiceSettings settings;
  Compute compute;
  mutable std::mutex mutex;
  std::condition_variable work;  // a slot became ready, or stopping
  std::condition_variable done;  // a flight finished
  bool stopping = false;
  std::deque<std::weak_ptr<Slot>> ready;  // slots with a waiting request and nothing in flight, in turn
  std::unordered_map<LensPathKey, std::shared_ptr<Flight>, LensPathKeyHash> inFlight;
  std::list<Entry> lru;  // most recent first
  std::unordered_map<LensPathKey, std::list<Entry>::iterator, LensPathKeyHash> cache;
  Counters counters;

  // Call with mutex held. A cached path for the key of a live volume; refreshes its place.
  std::optional<LensPath> cached(const LensPathKey& key) {
    const auto it = cache.find(key);
    if (it == cache.end()) return std::nullopt;
    const std::shared_ptr<const VolumeRecord> volume = it->second->volume.lock();
    if (!volume || volume->removed) {
      lru.erase(it->second);
      cache.erase(it);
      return std::nullopt;
    }
    lru.splice(lru.begin(), lru, it->second);
    return it->second->path;
  }

  // Call with mutex held.
  void remember(const LensPathJob& job, const LensPath& path) {
    if (settings.cacheEntries == 0) return;
    const auto it = cache.find(job.key);
    if (it != cache.end()) {
      it->second->path = path;
      lru.splice(lru.begin(), lru, it->second);
      return;
    }
    lru.push_front(Entry{job.key, path, job.volume});
    cache.emplace(job.key, lru.begin());
    while (lru.size() > settings.cacheEntries) {
      cache.erase(lru.back().key);
      lru.pop_back();
    }
  }

  // Call with mutex held: the slot waits for its request's turn.
  void enqueue(Slot& slot) {
    if (slot.queued || slot.flight || !slot.waiting) return;
    slot.queued = true;
    ready.push_back(slot.weak_from_this());
    work.notify_one();
  }

  // Call with mutex held. Sets the answer unless the slot has a newer one.
  static void answer(Slot& slot, std::uint64_t sequence, const LensPathKey& key, const Flight& flight) {
    if (slot.answer && slot.answer->sequence > sequence) return;
    slot.answer = LensPathAnswer{sequence, key, flight.path, flight.error};
  }

  // Call with mutex held: the flight is over, its waiting slots get the answer and their next turn.
  void finish(const LensPathJob& job, const std::shared_ptr<Flight>& flight) {
    inFlight.erase(job.key);
    flight->done = true;
    if (!flight->error) remember(job, flight->path);
    for (const auto& [weak, sequence] : flight->waiting) {
      const std::shared_ptr<Slot> slot = weak.lock();
      if (!slot) continue;
      if (slot->flight == flight) slot->flight.reset();
      answer(*slot, sequence, job.key, *flight);
      enqueue(*slot);
    }
    flight->waiting.clear();
    done.notify_all();
  }

  // Call with mutex held: the slot's request joins a flight of the same key, when the slot has none of its own.
  bool join(Slot& slot, const LensPathKey& key, std::uint64_t sequence) {
    const auto it = inFlight.find(key);
    if (it == inFlight.end()) return false;
    if (slot.flight == it->second) {
      // Already waiting on it: the newer number will be answered.
      for (auto& [weak, s] : it->second->waiting)
        if (weak.lock().get() == &slot) s = std::max(s, sequence);
      return true;
    }
    if (slot.flight) return false;
    it->second->waiting.emplace_back(slot.weak_from_this(), sequence);
    slot.flight = it->second;
    ++counters.joined;
    return true;
  }

  void run(int worker) {
    std::unique_lock lock(mutex);
    while (true) {
      work.wait(lock, [&] { return stopping || !ready.empty(); });
      if (stopping) return;
      const std::shared_ptr<Slot> slot = ready.front().lock();
      ready.pop_front();
      if (!slot) continue;
      slot->queued = false;
      if (!slot->waiting || slot->flight) continue;
      auto [job, sequence] = std::move(*slot->waiting);
      slot->waiting.reset();
      if (job.volume->removed) continue;  // deleted while the request waited: nobody will show its path
      if (const auto path = cached(job.key)) {
        // Computed for another session since this request came.
        ++counters.cacheHits;
        Flight hit;
        hit.path = *path;
        answer(*slot, sequence, job.key, hit);
        continue;
      }
      if (join(*slot, job.key, sequence)) continue;
      auto flight = std::make_shared<Flight>();
      flight->waiting.emplace_back(slot, sequence);
      slot->flight = flight;
      inFlight.emplace(job.key, flight);
      lock.unlock();
      try {
        flight->path = compute(job, worker);
      } catch (...) {
        flight->error = std::current_exception();
      }
      lock.lock();
      ++counters.computed;
      finish(job, flight);
    }
  }
};

LensPathService::LensPathService(LensPathServiceSettings settings, Compute compute)
    : core_(std::make_shared<Core>()) {
  if (settings.workers < 1 || settings.workers > LensPathServiceLimits::kMaxWorkers) {
    throw std::invalid_argument("lens path workers must be in [1, " +
                                std::to_string(LensPathServiceLimits::kMaxWorkers) + "]");
  }
  if (settings.cacheEntries > LensPathServiceLimits::kMaxCacheEntries) {
    throw std::invalid_argument("the lens path cache holds at most " +
                                std::to_string(LensPathServiceLimits::kMaxCacheEntries) + " entries");
  }
  if (!compute) throw std::invalid_argument("a lens path service needs a way to compute paths");
  core_->settings = settings;
  core_->compute = std::move(compute);
  for (int i = 0; i < settings.workers; ++i) {
    threads_.emplace_back([core = core_, i] { core->run(i); });
  }
}

LensPathService::~LensPathService() {
  {
    const std::lock_guard lock(core_->mutex);
    core_->stopping = true;
    core_->ready.clear();
  }
  core_->work.notify_all();
  for (std::thread& t : threads_) t.join();
}

std::shared_ptr<LensPathService::Slot> LensPathService::openSlot() { return std::make_shared<Slot>(); }

std::optional<LensPath> LensPathService::request(Slot& slot, LensPathJob job, std::uint64_t sequence) {
  Core& core = *core_;
  const std::lock_guard lock(core.mutex);
  if (const auto path = core.cached(job.key)) {
    ++core.counters.cacheHits;
    slot.waiting.reset();  // older than this one, which is answered
    return path;
  }
  if (slot.waiting && slot.waiting->first.key == job.key) {
    slot.waiting->second = sequence;
    return std::nullopt;
  }
  if (core.join(slot, job.key, sequence)) {
    slot.waiting.reset();
    return std::nullopt;
  }
  if (slot.waiting) ++core.counters.replaced;
  slot.waiting.emplace(std::move(job), sequence);
  if (!core.stopping) core.enqueue(slot);
  return std::nullopt;
}

std::optional<LensPathAnswer> LensPathService::takeAnswer(Slot& slot) {
  const std::lock_guard lock(core_->mutex);
  std::optional<LensPathAnswer> out = std::move(slot.answer);
  slot.answer.reset();
  return out;
}

LensPath LensPathService::resolveNow(Slot& slot, const LensPathJob& job,
                                     const std::function<LensPath(const LensPathJob&)>& computeHere) {
  Core& core = *core_;
  std::unique_lock lock(core.mutex);
  slot.waiting.reset();
  if (const auto path = core.cached(job.key)) {
    ++core.counters.cacheHits;
    return *path;
  }
  if (const auto it = core.inFlight.find(job.key); it != core.inFlight.end()) {
    const std::shared_ptr<Flight> flight = it->second;
    ++core.counters.joined;
    core.done.wait(lock, [&] { return flight->done; });
    if (flight->error) std::rethrow_exception(flight->error);
    return flight->path;
  }
  auto flight = std::make_shared<Flight>();
  core.inFlight.emplace(job.key, flight);
  lock.unlock();
  try {
    flight->path = computeHere(job);
  } catch (...) {
    flight->error = std::current_exception();
  }
  lock.lock();
  ++core.counters.computed;
  ++core.counters.computedHere;
  core.finish(job, flight);
  if (flight->error) std::rethrow_exception(flight->error);
  return flight->path;
}

LensPathService::Counters LensPathService::counters() const {
  const std::lock_guard lock(core_->mutex);
  return core_->counters;
}

std::size_t LensPathService::cacheSize() const {
  const std::lock_guard lock(core_->mutex);
  return core_->lru.size();
}

}  // namespace unveil::session

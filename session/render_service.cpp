// Worker threads and the fair ready queue of the render service.
#include "session/render_service.h"

#include <algorithm>
#include <chrono>
#include <optional>
#include <future>

#include <spdlog/spdlog.h>

namespace unveil::session {

int chooseDeviceGroup(const std::vector<DeviceGroupStatus>& groups, const std::vector<bool>& holdsVolume) {
  int best = RenderClient::kAnyGroup;
  for (std::size_t i = 0; i < groups.size() && i < holdsVolume.size(); ++i) {
    if (!holdsVolume[i]) continue;
    if (best == RenderClient::kAnyGroup) {
      best = static_cast<int>(i);
      continue;
    }
    const DeviceGroupStatus& a = groups[i];
    const DeviceGroupStatus& b = groups[static_cast<std::size_t>(best)];
    if (a.sessions < b.sessions || (a.sessions == b.sessions && a.freeBytes > b.freeBytes)) best = static_cast<int>(i);
  }
  return best;
}

RenderService::RenderService(std::vector<std::unique_ptr<RenderBackend>> backends) {
  for (auto& backend : backends) {
    auto worker = std::make_unique<Worker>();
    const std::string domain = backend->memoryDomain();
    worker->backend = std::move(backend);
    auto group = std::find_if(groups_.begin(), groups_.end(), [&](const Group& g) { return g.domain == domain; });
    if (group == groups_.end()) group = groups_.insert(groups_.end(), Group{domain, {}, 0});
    worker->group = static_cast<int>(group - groups_.begin());
    group->workers.push_back(worker.get());
    workers_.push_back(std::move(worker));
  }
  for (std::size_t i = 0; i < workers_.size(); ++i) {
    Worker& worker = *workers_[i];
    worker.thread = std::thread([this, &worker, i] { workerLoop(worker, static_cast<int>(i)); });
  }
}

RenderService::~RenderService() { stop(); }

void RenderService::stop() {
  std::deque<std::shared_ptr<RenderClient>> dropped;
  {
    const std::lock_guard lock(mutex_);
    stopping_ = true;
    for (auto& queue : ready_) {
      for (auto& client : queue) client->state_ = RenderClient::State::kIdle;
      for (auto& client : queue) dropped.push_back(std::move(client));
      queue.clear();
    }
  }
  // Outside the lock: the last reference to a client may go here, and its destructor may call back.
  dropped.clear();
  wake_.notify_all();
  for (auto& worker : workers_) {
    if (worker->thread.joinable()) worker->thread.join();
  }
  // After the render workers: a still frame may wait on a path worker's answer until its turn ends.
  std::unique_ptr<LensPathService> paths;
  {
    const std::lock_guard lock(lensPathsMutex_);
    lensPathsStopped_ = true;
    paths = std::move(lensPaths_);
  }
  paths.reset();
  pathContexts_.clear();
}

LensPathService* RenderService::lensPaths(const LensPathServiceSettings& settings) {
  const std::lock_guard lock(lensPathsMutex_);
  if (lensPathsStopped_) return nullptr;
  if (!lensPaths_) {
    pathContexts_.clear();
    pathContexts_.resize(static_cast<std::size_t>(std::max(settings.workers, 0)));
    for (auto& row : pathContexts_) row.resize(groups_.size());
    lensPaths_ = std::make_unique<LensPathService>(
        settings, [this](const LensPathJob& job, int pathWorker) { return computeOnPathWorker(job, pathWorker); });
  }
  return lensPaths_.get();
}

LensPath RenderService::computeOnPathWorker(const LensPathJob& job, int pathWorker) {
  const LoadedVolume& volume = job.volume->loaded;
  LensPathContext* context = nullptr;
  if (job.group >= 0 && static_cast<std::size_t>(job.group) < groups_.size()) {
    bool resident = false;
    {
      const std::lock_guard lock(mutex_);
      const std::vector<bool> holders = holdersLocked(volume);
      resident = holders[static_cast<std::size_t>(job.group)];
    }
    if (resident) {
      std::unique_ptr<LensPathContext>& own =
          pathContexts_[static_cast<std::size_t>(pathWorker)][static_cast<std::size_t>(job.group)];
      if (!own) {
        try {
          own = groups_[static_cast<std::size_t>(job.group)].workers.front()->backend->makeLensPathContext();
        } catch (const std::exception& e) {
          spdlog::warn("lens path worker {}: no solver on {} ({}); solving on the host", pathWorker,
                       groups_[static_cast<std::size_t>(job.group)].domain, e.what());
        }
      }
      context = own.get();
    }
  }
  LensPathGridSolver solver;
  if (context) {
    solver = [context, &volume](const LensPathGridProblem& problem) {
      try {
        return context->solve(volume, problem);
      } catch (const BackendError&) {
        // Removed from the card meanwhile, or a failed device call: the host has the volume too.
        return solveLensPathGridCpu(volume.volume, problem);
      }
    };
  }
  return computeLensPath(job, solver);
}

void RenderService::schedule(std::shared_ptr<RenderClient> client) {
  {
    const std::lock_guard lock(mutex_);
    if (stopping_) return;
    switch (client->state_) {
      case RenderClient::State::kIdle:
        client->state_ = RenderClient::State::kQueued;
        ready_[static_cast<int>(client->priority_)].push_back(std::move(client));
        break;
      case RenderClient::State::kRunning:
        client->state_ = RenderClient::State::kRunningAgain;
        return;
      case RenderClient::State::kQueued:
      case RenderClient::State::kRunningAgain:
        return;
    }
  }
  // With one group any worker may take it; with several, only some may, and notify_one could wake the wrong one.
  if (groups_.size() == 1) {
    wake_.notify_one();
  } else {
    wake_.notify_all();
  }
}

int RenderService::bindSession(RenderClient& client, const LoadedVolume& volume) {
  const std::lock_guard lock(mutex_);
  const std::vector<bool> holders = holdersLocked(volume);
  if (client.sessionEnded_) {
    // A frame planned just before the session closed: render it where it can be, without counting it.
    return chooseDeviceGroup(groupStatusLocked(), holders);
  }
  if (client.group_ != RenderClient::kAnyGroup && static_cast<std::size_t>(client.group_) < holders.size() &&
      holders[static_cast<std::size_t>(client.group_)] && client.countedAsSession_) {
    return client.group_;
  }
  if (client.countedAsSession_ && client.group_ != RenderClient::kAnyGroup) {
    --groups_[static_cast<std::size_t>(client.group_)].sessions;
  }
  const int group = chooseDeviceGroup(groupStatusLocked(), holders);
  if (group == RenderClient::kAnyGroup) {
    client.countedAsSession_ = false;
    client.group_ = RenderClient::kAnyGroup;
    throw BackendError("volume '" + volume.id + "' is resident on no GPU of this server");
  }
  client.group_ = group;
  client.countedAsSession_ = true;
  ++groups_[static_cast<std::size_t>(group)].sessions;
  return group;
}

void RenderService::releaseSession(RenderClient& client) {
  const std::lock_guard lock(mutex_);
  if (client.countedAsSession_ && client.group_ != RenderClient::kAnyGroup) {
    --groups_[static_cast<std::size_t>(client.group_)].sessions;
  }
  client.countedAsSession_ = false;
  client.sessionEnded_ = true;
}

std::vector<bool> RenderService::holdersLocked(const LoadedVolume& volume) const {
  const auto it = residentOn_.find(&volume);
  return it == residentOn_.end() ? std::vector<bool>(groups_.size(), false) : it->second;
}

std::vector<DeviceGroupStatus> RenderService::groupStatusLocked() const {
  std::vector<DeviceGroupStatus> out;
  for (const Group& g : groups_) {
    DeviceGroupStatus status;
    status.name = g.domain;
    status.workers = g.workers.size();
    status.sessions = g.sessions;
    status.freeBytes = g.workers.front()->backend->freeDeviceBytes();
    out.push_back(status);
  }
  for (const auto& [volume, holders] : residentOn_) {
    for (std::size_t i = 0; i < holders.size(); ++i) {
      if (!holders[i]) continue;
      ++out[i].volumes;
      out[i].residentBytes += groups_[i].workers.front()->backend->residentBytes(*volume);
    }
  }
  return out;
}

std::vector<DeviceGroupStatus> RenderService::groupStatus() const {
  const std::lock_guard lock(mutex_);
  return groupStatusLocked();
}

std::shared_ptr<RenderClient> RenderService::takeClientFor(int group) {
  for (auto& queue : ready_) {
    for (auto it = queue.begin(); it != queue.end(); ++it) {
      if ((*it)->group_ == RenderClient::kAnyGroup || (*it)->group_ == group) {
        std::shared_ptr<RenderClient> client = std::move(*it);
        queue.erase(it);
        return client;
      }
    }
  }
  return nullptr;
}

void RenderService::workerLoop(Worker& worker, int index) {
  JpegEncoder jpeg;
  ImageRgba8 image;
  WorkerContext context{{*worker.backend, jpeg, image}, index, worker.group};
  std::unique_lock lock(mutex_);
  while (true) {
    std::shared_ptr<RenderClient> client;
    // Every worker is woken on new work, and the ones whose group it is not for go back to sleep.
    wake_.wait(lock, [&] { return stopping_ || (client = takeClientFor(worker.group)) != nullptr; });
    if (stopping_) {
      lock.unlock();  // a taken client is dropped outside the lock
      return;
    }
    client->state_ = RenderClient::State::kRunning;
    worker.busySince = std::chrono::steady_clock::now();
    lock.unlock();
    try {
      const std::lock_guard backendLock(worker.backendMutex);
      client->runOnWorker(context);
    } catch (const std::exception& e) {
      // Clients report their own failures; anything escaping is a bug, but must not take the worker down.
      spdlog::error("render worker {}: unhandled error: {}", index, e.what());
    }
    lock.lock();
    worker.busySince.reset();
    if (client->state_ == RenderClient::State::kRunningAgain && !stopping_) {
      client->state_ = RenderClient::State::kQueued;
      ready_[static_cast<int>(client->priority_)].push_back(std::move(client));
      wake_.notify_all();
    } else {
      client->state_ = RenderClient::State::kIdle;
      // The last reference may be this one: let it go outside the lock, its destructor may call back.
      lock.unlock();
      client.reset();
      lock.lock();
    }
  }
}

void RenderService::addVolume(const LoadedVolume& volume) {
  std::vector<bool> holders(groups_.size(), false);
  std::optional<BackendError> firstError;
  bool any = false;
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    Worker& owner = *groups_[i].workers.front();
    try {
      const std::lock_guard lock(owner.backendMutex);
      owner.backend->addVolume(volume);
      holders[i] = true;
      any = true;
    } catch (const BackendError& e) {
      if (!firstError) firstError = e;
      if (groups_.size() > 1) spdlog::warn("volume {} does not fit on {}: {}", volume.id, groups_[i].domain, e.what());
    }
  }
  if (!any) throw *firstError;
  const std::lock_guard lock(mutex_);
  residentOn_[&volume] = std::move(holders);
}

void RenderService::prepareTables(const LoadedVolume& volume, const PreparedFrame& frame) {
  std::vector<bool> holders;
  {
    const std::lock_guard lock(mutex_);
    holders = holdersLocked(volume);
  }
  // Not under the backend's lock: the tables are the volume's, built once and safe beside its renders.
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    if (i < holders.size() && holders[i]) groups_[i].workers.front()->backend->prepareTables(volume, frame);
  }
}

void RenderService::removeVolume(const LoadedVolume& volume) {
  std::vector<bool> holders;
  {
    const std::lock_guard lock(mutex_);
    holders = holdersLocked(volume);
    residentOn_.erase(&volume);
  }
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    if (!holders[i]) continue;
    Worker& owner = *groups_[i].workers.front();
    const std::lock_guard lock(owner.backendMutex);
    owner.backend->removeVolume(volume);
  }
}

std::uint64_t RenderService::residentBytes(const LoadedVolume& volume) {
  std::vector<bool> holders;
  {
    const std::lock_guard lock(mutex_);
    holders = holdersLocked(volume);
  }
  std::uint64_t total = 0;
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    if (holders[i]) total += groups_[i].workers.front()->backend->residentBytes(volume);
  }
  return total;
}

std::string RenderService::jpegEncoderName() const {
  std::string name;
  for (const Group& g : groups_) name += (name.empty() ? "" : ",") + g.workers.front()->backend->jpegEncoderName();
  return name;
}

std::string RenderService::backendName() const {
  std::string name;
  for (const Group& g : groups_) name += (name.empty() ? "" : ",") + g.workers.front()->backend->name();
  return name;
}

std::size_t RenderService::queueDepth() const {
  const std::lock_guard lock(mutex_);
  return ready_[0].size() + ready_[1].size();
}

std::chrono::milliseconds RenderService::longestBusy() const {
  const auto now = std::chrono::steady_clock::now();
  std::chrono::milliseconds longest{0};
  const std::lock_guard lock(mutex_);
  for (const auto& worker : workers_) {
    if (worker->busySince) {
      longest = std::max(longest, std::chrono::duration_cast<std::chrono::milliseconds>(now - *worker->busySince));
    }
  }
  return longest;
}

}  // namespace unveil::session

// Worker threads and the fair ready queue of the render service.
#include "server/render_service.h"

#include <chrono>
#include <future>

#include <spdlog/spdlog.h>

namespace unveil::server {

EncodedImage renderAndEncode(WorkerContext& context, const LoadedVolume& volume, const PreparedFrame& frame,
                             protocol::ImageFormat format, int jpegQuality) {
  EncodedImage out;
  if (format != protocol::ImageFormat::kPng) {
    // The backend's JPEG path: on the GPU the frame is encoded there (nvJPEG) and only the bitstream comes back.
    JpegSettings settings;
    settings.quality = jpegQuality;
    EncodedFrame encoded = context.backend.renderJpeg(volume, frame, settings, context.jpeg, context.image);
    out.bytes = std::move(encoded.jpeg);
    out.width = encoded.width;
    out.height = encoded.height;
    out.renderMs = encoded.stats.renderMs;
    out.encodeMs = encoded.encodeMs;
    return out;
  }
  const RenderStats stats = context.backend.render(volume, frame, context.image);
  out.renderMs = stats.renderMs;
  out.width = context.image.width;
  out.height = context.image.height;
  const auto start = std::chrono::steady_clock::now();
  out.bytes = encodePng(context.image);
  out.encodeMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return out;
}

RenderService::RenderService(std::vector<std::unique_ptr<RenderBackend>> backends) {
  for (auto& backend : backends) {
    auto worker = std::make_unique<Worker>();
    worker->backend = std::move(backend);
    workers_.push_back(std::move(worker));
  }
  for (std::size_t i = 0; i < workers_.size(); ++i) {
    Worker& worker = *workers_[i];
    worker.thread = std::thread([this, &worker, i] { workerLoop(worker, static_cast<int>(i)); });
  }
}

RenderService::~RenderService() { stop(); }

void RenderService::stop() {
  {
    const std::lock_guard lock(mutex_);
    stopping_ = true;
    for (auto& client : ready_) client->state_ = RenderClient::State::kIdle;
    ready_.clear();
  }
  wake_.notify_all();
  for (auto& worker : workers_) {
    if (worker->thread.joinable()) worker->thread.join();
  }
}

void RenderService::schedule(std::shared_ptr<RenderClient> client) {
  {
    const std::lock_guard lock(mutex_);
    if (stopping_) return;
    switch (client->state_) {
      case RenderClient::State::kIdle:
        client->state_ = RenderClient::State::kQueued;
        ready_.push_back(std::move(client));
        break;
      case RenderClient::State::kRunning:
        client->state_ = RenderClient::State::kRunningAgain;
        return;
      case RenderClient::State::kQueued:
      case RenderClient::State::kRunningAgain:
        return;
    }
  }
  wake_.notify_one();
}

void RenderService::workerLoop(Worker& worker, int index) {
  JpegEncoder jpeg;
  ImageRgba8 image;
  WorkerContext context{*worker.backend, jpeg, image, index};
  std::unique_lock lock(mutex_);
  while (true) {
    wake_.wait(lock, [this] { return stopping_ || !ready_.empty(); });
    if (stopping_) return;
    std::shared_ptr<RenderClient> client = std::move(ready_.front());
    ready_.pop_front();
    client->state_ = RenderClient::State::kRunning;
    lock.unlock();
    try {
      const std::lock_guard backendLock(worker.backendMutex);
      client->runOnWorker(context);
    } catch (const std::exception& e) {
      // Clients report their own failures; anything escaping is a bug, but must not take the worker down.
      spdlog::error("render worker {}: unhandled error: {}", index, e.what());
    }
    lock.lock();
    if (client->state_ == RenderClient::State::kRunningAgain && !stopping_) {
      client->state_ = RenderClient::State::kQueued;
      ready_.push_back(std::move(client));
    } else {
      client->state_ = RenderClient::State::kIdle;
    }
  }
}

void RenderService::addVolume(const LoadedVolume& volume) {
  std::size_t done = 0;
  try {
    for (; done < workers_.size(); ++done) {
      const std::lock_guard lock(workers_[done]->backendMutex);
      workers_[done]->backend->addVolume(volume);
    }
  } catch (...) {
    for (std::size_t i = 0; i < done; ++i) {
      const std::lock_guard lock(workers_[i]->backendMutex);
      workers_[i]->backend->removeVolume(volume);
    }
    throw;
  }
}

void RenderService::removeVolume(const LoadedVolume& volume) {
  for (auto& worker : workers_) {
    const std::lock_guard lock(worker->backendMutex);
    worker->backend->removeVolume(volume);
  }
}

std::uint64_t RenderService::residentBytes(const LoadedVolume& volume) {
  std::uint64_t total = 0;
  for (auto& worker : workers_) {
    const std::lock_guard lock(worker->backendMutex);
    total += worker->backend->residentBytes(volume);
  }
  return total;
}

std::string RenderService::jpegEncoderName() const {
  std::string name;
  for (const auto& worker : workers_) name += (name.empty() ? "" : ",") + worker->backend->jpegEncoderName();
  return name;
}

std::string RenderService::backendName() const {
  std::string name;
  for (const auto& worker : workers_) name += (name.empty() ? "" : ",") + worker->backend->name();
  return name;
}

std::size_t RenderService::queueDepth() const {
  const std::lock_guard lock(mutex_);
  return ready_.size();
}

}  // namespace unveil::server

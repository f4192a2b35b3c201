// Backend creation from the server's settings, and the --gpus list.
#include "session/backend_selection.h"

#include <algorithm>
#include <charconv>
#include <stdexcept>

namespace unveil::session {

std::vector<int> parseGpuList(const std::string& text, int deviceCount) {
  std::vector<int> gpus;
  if (text == "all") {
    for (int i = 0; i < deviceCount; ++i) gpus.push_back(i);
    if (gpus.empty()) throw std::invalid_argument("--gpus all: no CUDA device is present");
    return gpus;
  }
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    const std::string item = text.substr(start, end - start);
    int index = -1;
    const auto [rest, error] = std::from_chars(item.data(), item.data() + item.size(), index);
    if (item.empty() || error != std::errc() || rest != item.data() + item.size() || index < 0) {
      throw std::invalid_argument("--gpus: '" + item + "' is not a device index (use all, or a list such as 0,1)");
    }
    if (index >= deviceCount) {
      throw std::invalid_argument("--gpus: device " + item + " does not exist (" + std::to_string(deviceCount) +
                                  " CUDA device" + (deviceCount == 1 ? "" : "s") + " present)");
    }
    if (std::find(gpus.begin(), gpus.end(), index) != gpus.end()) {
      throw std::invalid_argument("--gpus: device " + item + " is listed twice");
    }
    gpus.push_back(index);
    start = end + 1;
  }
  return gpus;
}

std::vector<std::unique_ptr<RenderBackend>> makeBackends(const BackendSelection& selection) {
  const std::string& name = selection.backend;
  if (name != "auto" && name != "cpu" && name != "cuda") {
    throw std::invalid_argument("unknown backend '" + name + "' (auto, cpu or cuda)");
  }
  if (selection.workersPerGpu < 1 || selection.workersPerGpu > BackendSelection::kMaxWorkersPerGpu) {
    throw std::invalid_argument("--workers-per-gpu must be in [1, " +
                                std::to_string(BackendSelection::kMaxWorkersPerGpu) + "]");
  }
  std::vector<std::unique_ptr<RenderBackend>> backends;
  if (name == "cuda" || (name == "auto" && cudaBackendAvailable())) {
    if (!cudaBackendAvailable()) {
      // Let the backend say why (no CUDA in this build, or no device).
      backends.push_back(makeCudaBackend(0));
      return backends;
    }
    for (const int gpu : parseGpuList(selection.gpus, cudaDeviceCount())) {
      for (auto& backend : makeCudaBackends(gpu, selection.workersPerGpu)) backends.push_back(std::move(backend));
    }
    return backends;
  }
  backends.push_back(makeCpuBackend(selection.cpuThreads));
  return backends;
}

}  // namespace unveil::session

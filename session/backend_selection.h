// Which render backends a server runs: the CPU, or CUDA on a list of GPUs with several render workers each.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "render/backend.h"

namespace unveil::session {

struct BackendSelection {
  static constexpr int kDefaultWorkersPerGpu = 8;  // bench/RESULTS.md: 8 against 4 and 1 on an H200
  static constexpr int kMaxWorkersPerGpu = 32;
  std::string backend = "auto";  // "auto" (CUDA when a device is present), "cpu" or "cuda"
  std::string gpus = "all";      // "all", or device indices "0,2"
  int workersPerGpu = kDefaultWorkersPerGpu;
  int cpuThreads = 0;            // 0: one per core
};

// Parses "all" or a comma-separated list of distinct device indices below deviceCount; throws
// std::invalid_argument with a message naming the bad entry.
std::vector<int> parseGpuList(const std::string& text, int deviceCount);

// Creates the backends: for CUDA, workersPerGpu render contexts per listed GPU, sharing that GPU's volumes. Throws
// BackendError when "cuda" is asked for and cannot be had, std::invalid_argument for bad settings.
std::vector<std::unique_ptr<RenderBackend>> makeBackends(const BackendSelection& selection);

}  // namespace unveil::session

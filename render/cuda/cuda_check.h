// Every CUDA runtime call goes through this check: a failure becomes a BackendError naming the call.
#pragma once

#include <cuda_runtime.h>

#include <string>

#include "render/backend.h"

namespace unveil {

inline void checkCuda(cudaError_t status, const char* call, const char* file, int line) {
  if (status != cudaSuccess) {
    throw BackendError(std::string(call) + " failed: " + cudaGetErrorString(status) + " (" + file + ":" +
                       std::to_string(line) + ")");
  }
}

}  // namespace unveil

#define UNVEIL_CUDA_CHECK(call) ::unveil::checkCuda((call), #call, __FILE__, __LINE__)

// The one host/device macro: core code is compiled by g++ for the CPU backend and by nvcc for the CUDA backend.
#pragma once

#if defined(__CUDACC__)
#define UNVEIL_HD __host__ __device__ __forceinline__
#define UNVEIL_DEVICE_CODE 1
#else
#define UNVEIL_HD inline
#define UNVEIL_DEVICE_CODE 0
#endif

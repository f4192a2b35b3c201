// Element-wise min and max of arrays in blocks of constant length, which GCC vectorises at -O2 where it leaves
// loops of unknown length scalar: the inner loops of the per-volume table builders.
#pragma once

#include <algorithm>
#include <cstddef>

namespace unveil {

constexpr std::size_t kBlockElements = 64;

// acc[i] = std::min(acc[i], v[i]) for n elements (a NaN in v is passed over, as std::min(acc, NaN) keeps acc).
template <typename T>
void minInto(T* __restrict acc, const T* __restrict v, std::size_t n) {
  std::size_t i = 0;
  for (; i + kBlockElements <= n; i += kBlockElements)
    for (std::size_t k = 0; k < kBlockElements; ++k) acc[i + k] = std::min(acc[i + k], v[i + k]);
  for (; i < n; ++i) acc[i] = std::min(acc[i], v[i]);
}

// acc[i] = std::max(acc[i], v[i]) for n elements (a NaN in v is passed over).
template <typename T>
void maxInto(T* __restrict acc, const T* __restrict v, std::size_t n) {
  std::size_t i = 0;
  for (; i + kBlockElements <= n; i += kBlockElements)
    for (std::size_t k = 0; k < kBlockElements; ++k) acc[i + k] = std::max(acc[i + k], v[i + k]);
  for (; i < n; ++i) acc[i] = std::max(acc[i], v[i]);
}

}  // namespace unveil

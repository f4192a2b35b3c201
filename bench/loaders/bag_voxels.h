// The voxels of a synthetic bag for the loader benches: boxes of random density in air, as the screening load
// script's inbox writes them.
#pragma once

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

namespace unveil::bench {

// An edge^3 uint8 bag (edge at least 64): 12 boxes of one value each, the same for one seed.
inline std::vector<std::uint8_t> bagVoxels(int edge, unsigned seed) {
  std::vector<std::uint8_t> data(static_cast<std::size_t>(edge) * edge * edge, 0);
  std::mt19937 random(seed);
  auto pick = [&](int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi - 1)(random); };
  const int f = std::max(1, edge / 128);
  for (int box = 0; box < 12; ++box) {
    const int x0 = pick(8, edge - 40 * f), y0 = pick(8, edge - 40 * f), z0 = pick(8, edge - 40 * f);
    const int sx = pick(8 * f, 32 * f), sy = pick(8 * f, 32 * f), sz = pick(8 * f, 32 * f);
    const auto value = static_cast<std::uint8_t>(pick(60, 250));
    for (int z = z0; z < z0 + sz; ++z)
      for (int y = y0; y < y0 + sy; ++y) {
        std::uint8_t* row = data.data() + (static_cast<std::size_t>(z) * edge + y) * edge;
        std::fill(row + x0, row + x0 + sx, value);
      }
  }
  return data;
}

}  // namespace unveil::bench

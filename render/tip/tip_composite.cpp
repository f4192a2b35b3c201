// CPU compositing: a parallel copy of the bag, then the threat's box slice by slice across threads.
#include "render/tip/tip_composite.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <thread>
#include <type_traits>

#include "render/tip/composite_voxel.h"

namespace unveil {

namespace {

int resolveThreads(int threadCount) {
  if (threadCount > 0) return threadCount;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// Runs task(begin, end) over [0, count) split into one contiguous range per thread.
template <typename Task>
void parallelRanges(std::uint64_t count, int threads, Task task) {
  const std::uint64_t n = std::max<std::uint64_t>(1, std::min<std::uint64_t>(static_cast<std::uint64_t>(threads), count));
  if (n == 1) {
    task(std::uint64_t{0}, count);
    return;
  }
  std::vector<std::thread> workers;
  workers.reserve(static_cast<std::size_t>(n - 1));
  const std::uint64_t chunk = (count + n - 1) / n;
  for (std::uint64_t i = 1; i < n; ++i) {
    const std::uint64_t begin = std::min(count, i * chunk), end = std::min(count, begin + chunk);
    workers.emplace_back([=] { task(begin, end); });
  }
  task(0, std::min(count, chunk));
  for (auto& w : workers) w.join();
}

template <typename T>
void compositeBox(Volume& volume, const Projection& p, const std::vector<std::uint32_t>& integers, int threads) {
  T* data = volume.voxels<T>();
  const Vec3i o = p.originVoxel, n = p.sizeVoxels;
  parallelRanges(static_cast<std::uint64_t>(n.z), threads, [&](std::uint64_t z0, std::uint64_t z1) {
    for (std::uint64_t z = z0; z < z1; ++z)
      for (int y = 0; y < n.y; ++y) {
        const std::uint64_t row = (z * static_cast<std::uint64_t>(n.y) + static_cast<std::uint64_t>(y)) * static_cast<std::uint64_t>(n.x);
        T* dst = data + volume.index(o.x, o.y + y, o.z + static_cast<int>(z));
        for (int x = 0; x < n.x; ++x) {
          const unsigned c = p.coverage[row + static_cast<std::uint64_t>(x)];
          if constexpr (std::is_same_v<T, float>) {
            dst[x] = compositeFloat(dst[x], p.values[row + static_cast<std::uint64_t>(x)], c);
          } else {
            dst[x] = static_cast<T>(compositeUnsigned(dst[x], integers[row + static_cast<std::uint64_t>(x)], c));
          }
        }
      }
  });
}

}  // namespace

void checkProjectionFits(const Volume& bag, const Projection& p) {
  const Vec3i d = bag.dims(), bd = p.bagDims;
  const Vec3f s = bag.spacingMm(), bs = p.bagSpacingMm;
  if (d.x != bd.x || d.y != bd.y || d.z != bd.z || s.x != bs.x || s.y != bs.y || s.z != bs.z || bag.type() != p.bagType) {
    throw TipError("the projection of '" + p.threatName + "' was made for another bag (" + std::to_string(bd.x) + "x" +
                   std::to_string(bd.y) + "x" + std::to_string(bd.z) + " " + voxelTypeName(p.bagType) + "), not '" +
                   bag.name + "' (" + std::to_string(d.x) + "x" + std::to_string(d.y) + "x" + std::to_string(d.z) + " " +
                   voxelTypeName(bag.type()) + ")");
  }
  const Vec3i o = p.originVoxel, n = p.sizeVoxels;
  if (o.x < 0 || o.y < 0 || o.z < 0 || n.x < 0 || n.y < 0 || n.z < 0 || o.x + n.x > d.x || o.y + n.y > d.y ||
      o.z + n.z > d.z) {
    throw TipError("the projection of '" + p.threatName + "' has a box outside the bag's grid");
  }
  if (p.values.size() != p.voxelCount() || p.coverage.size() != p.voxelCount()) {
    throw TipError("the projection of '" + p.threatName + "' holds " + std::to_string(p.values.size()) + " values and " +
                   std::to_string(p.coverage.size()) + " coverages for a box of " + std::to_string(p.voxelCount()) + " voxels");
  }
}

std::vector<std::uint32_t> projectionIntegerValues(const Projection& p) {
  std::vector<std::uint32_t> out;
  if (p.bagType == VoxelType::kFloat32) return out;
  const float top = p.bagType == VoxelType::kUint8 ? 255.f : 65535.f;
  out.resize(p.values.size());
  for (std::size_t i = 0; i < p.values.size(); ++i) {
    const float v = std::isfinite(p.values[i]) ? p.values[i] : 0.f;
    out[i] = static_cast<std::uint32_t>(std::lround(std::clamp(v, 0.f, top)));
  }
  return out;
}

void compositeThreatInPlace(Volume& volume, const Projection& projection, int threadCount) {
  checkProjectionFits(volume, projection);
  const int threads = resolveThreads(threadCount);
  const std::vector<std::uint32_t> integers = projectionIntegerValues(projection);
  switch (volume.type()) {
    case VoxelType::kUint8: compositeBox<std::uint8_t>(volume, projection, integers, threads); break;
    case VoxelType::kUint16: compositeBox<std::uint16_t>(volume, projection, integers, threads); break;
    case VoxelType::kFloat32: compositeBox<float>(volume, projection, integers, threads); break;
  }
}

Volume compositeThreat(const Volume& bag, const Projection& projection, int threadCount) {
  checkProjectionFits(bag, projection);
  const int threads = resolveThreads(threadCount);
  Volume out(bag.type(), bag.dims(), bag.spacingMm());
  out.name = bag.name;
  out.provenance = bag.provenance;
  out.setValueRange(bag.valueMin(), bag.valueMax());
  // The copy in parallel too: one memcpy per thread's share of the bytes.
  const std::byte* src = bag.bytes().data();
  std::byte* dst = out.bytes().data();
  parallelRanges(bag.bytes().size(), threads, [&](std::uint64_t begin, std::uint64_t end) {
    std::memcpy(dst + begin, src + begin, static_cast<std::size_t>(end - begin));
  });
  compositeThreatInPlace(out, projection, threads);
  return out;
}

}  // namespace unveil

// Dense volume storage, limits and value-range bookkeeping.
#include "render/volume/volume.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <type_traits>

#include "render/volume/huge_pages.h"
#include "render/volume/parallel_ranges.h"

namespace unveil {

VoxelStorage::VoxelStorage(std::size_t bytes) : data_(bytes > 0 ? new std::byte[bytes] : nullptr), size_(bytes) {
  // Advised before the zeroing touches it: the voxels are faulted in as huge pages where the system has them.
  adviseHugePages(data_, size_);
  if (size_ > 0) std::memset(data_, 0, size_);
}

VoxelStorage VoxelStorage::adopt(std::byte* data, std::size_t bytes, Release release) {
  VoxelStorage storage;
  storage.data_ = data;
  storage.size_ = bytes;
  storage.release_ = release;
  return storage;
}

VoxelStorage::VoxelStorage(const VoxelStorage& other)
    : data_(other.size_ > 0 ? new std::byte[other.size_] : nullptr), size_(other.size_) {
  adviseHugePages(data_, size_);
  if (size_ > 0) std::memcpy(data_, other.data_, size_);
}

VoxelStorage& VoxelStorage::operator=(const VoxelStorage& other) {
  if (this != &other) *this = VoxelStorage(other);
  return *this;
}

VoxelStorage::VoxelStorage(VoxelStorage&& other) noexcept
    : data_(std::exchange(other.data_, nullptr)), size_(std::exchange(other.size_, 0)),
      release_(std::exchange(other.release_, nullptr)) {}

VoxelStorage& VoxelStorage::operator=(VoxelStorage&& other) noexcept {
  if (this != &other) {
    reset();
    data_ = std::exchange(other.data_, nullptr);
    size_ = std::exchange(other.size_, 0);
    release_ = std::exchange(other.release_, nullptr);
  }
  return *this;
}

VoxelStorage::~VoxelStorage() { reset(); }

void VoxelStorage::reset() noexcept {
  if (data_ != nullptr) {
    if (release_ != nullptr) {
      release_(data_, size_);
    } else {
      delete[] data_;
    }
  }
  data_ = nullptr;
  size_ = 0;
  release_ = nullptr;
}

const char* voxelTypeName(VoxelType type) {
  switch (type) {
    case VoxelType::kUint8: return "uint8";
    case VoxelType::kUint16: return "uint16";
    case VoxelType::kFloat32: return "float32";
  }
  return "unknown";
}

std::size_t voxelTypeBytes(VoxelType type) {
  switch (type) {
    case VoxelType::kUint8: return 1;
    case VoxelType::kUint16: return 2;
    case VoxelType::kFloat32: return 4;
  }
  return 1;
}

const std::string* VolumeProvenance::metadataValue(std::string_view key) const {
  for (const auto& [k, v] : metadata) {
    if (k == key) return &v;
  }
  return nullptr;
}

std::uint64_t checkedVolumeBytes(VoxelType type, Vec3i dims, const VolumeLimits& limits, const std::string& what) {
  const int d[3] = {dims.x, dims.y, dims.z};
  for (int axis = 0; axis < 3; ++axis) {
    if (d[axis] < 1 || d[axis] > limits.maxDimension) {
      throw VolumeError(what + ": dimension " + std::to_string(d[axis]) + " on axis " + std::to_string(axis) +
                        " is outside [1, " + std::to_string(limits.maxDimension) + "]");
    }
  }
  // Each factor is at most maxDimension (<= 2^31), so the products are checked one at a time.
  std::uint64_t bytes = voxelTypeBytes(type);
  for (int axis = 0; axis < 3; ++axis) {
    if (bytes > limits.maxBytes / static_cast<std::uint64_t>(d[axis])) {
      throw VolumeError(what + ": " + std::to_string(dims.x) + "x" + std::to_string(dims.y) + "x" +
                        std::to_string(dims.z) + " " + voxelTypeName(type) + " exceeds the volume size limit of " +
                        std::to_string(limits.maxBytes) + " bytes");
    }
    bytes *= static_cast<std::uint64_t>(d[axis]);
  }
  return bytes;
}

Volume::Volume(VoxelType type, Vec3i dims, Vec3f spacingMm, const VolumeLimits& limits)
    : type_(type), dims_(dims) {
  const std::uint64_t bytes = checkedVolumeBytes(type, dims, limits, "volume");
  setSpacingMm(spacingMm);
  data_ = VoxelStorage(static_cast<std::size_t>(bytes));
  if (type == VoxelType::kUint8) valueMax_ = 255.f;
  if (type == VoxelType::kUint16) valueMax_ = 65535.f;
}

Volume::Volume(VoxelType type, Vec3i dims, Vec3f spacingMm, const VolumeLimits& limits, VoxelStorage storage)
    : type_(type), dims_(dims) {
  const std::uint64_t bytes = checkedVolumeBytes(type, dims, limits, "volume");
  setSpacingMm(spacingMm);
  if (storage.size() != bytes) {
    throw std::invalid_argument("volume storage of " + std::to_string(storage.size()) + " bytes for a volume of " +
                                std::to_string(bytes));
  }
  data_ = std::move(storage);
  if (type == VoxelType::kUint8) valueMax_ = 255.f;
  if (type == VoxelType::kUint16) valueMax_ = 65535.f;
}

void Volume::setSpacingMm(Vec3f spacingMm) {
  const float s[3] = {spacingMm.x, spacingMm.y, spacingMm.z};
  for (float v : s) {
    if (!(v > 0.f) || !std::isfinite(v) || v > 1e6f) {
      throw VolumeError("volume spacing must be positive and finite, got " + std::to_string(v));
    }
  }
  spacingMm_ = spacingMm;
}

Vec3f Volume::extentMm() const {
  return {static_cast<float>(dims_.x) * spacingMm_.x, static_cast<float>(dims_.y) * spacingMm_.y,
          static_cast<float>(dims_.z) * spacingMm_.z};
}

std::uint64_t Volume::voxelCount() const {
  return static_cast<std::uint64_t>(dims_.x) * static_cast<std::uint64_t>(dims_.y) *
         static_cast<std::uint64_t>(dims_.z);
}

void Volume::setValueRange(float lo, float hi) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || !(hi > lo)) {
    throw VolumeError("volume value range must be finite with max > min, got [" + std::to_string(lo) + ", " +
                      std::to_string(hi) + "]");
  }
  valueMin_ = lo;
  valueMax_ = hi;
}

float Volume::rawAt(int x, int y, int z) const {
  const std::uint64_t i = index(x, y, z);
  switch (type_) {
    case VoxelType::kUint8: return static_cast<float>(voxels<std::uint8_t>()[i]);
    case VoxelType::kUint16: return static_cast<float>(voxels<std::uint16_t>()[i]);
    case VoxelType::kFloat32: return voxels<float>()[i];
  }
  return 0.f;
}

void Volume::setRaw(int x, int y, int z, float value) {
  const std::uint64_t i = index(x, y, z);
  switch (type_) {
    case VoxelType::kUint8:
      voxels<std::uint8_t>()[i] = static_cast<std::uint8_t>(std::clamp(std::lround(value), 0l, 255l));
      break;
    case VoxelType::kUint16:
      voxels<std::uint16_t>()[i] = static_cast<std::uint16_t>(std::clamp(std::lround(value), 0l, 65535l));
      break;
    case VoxelType::kFloat32: voxels<float>()[i] = value; break;
  }
}

float Volume::normalizedAt(int x, int y, int z) const {
  return (rawAt(x, y, z) - valueMin_) / (valueMax_ - valueMin_);
}

namespace {
// The ranges of the value-range and histogram passes: one per kVoxelsPerPassWorker voxels, at most one per hardware
// thread.
int passRanges(std::uint64_t voxels) {
  const auto n = static_cast<std::int64_t>(voxels);
  return passThreads(0, n, n, kVoxelsPerPassWorker);
}

// The smallest and largest finite value. Integers are compared as themselves (their float values order alike and
// are exact); floats as the scan always did, skipping NaN and infinities.
template <typename T>
void scanRange(const T* v, std::uint64_t n, float& lo, float& hi) {
  const int parts = passRanges(n);
  std::vector<std::pair<float, float>> found(static_cast<std::size_t>(parts),
                                             {std::numeric_limits<float>::infinity(),
                                              -std::numeric_limits<float>::infinity()});
  forEachRange(static_cast<std::int64_t>(n), parts, [&](int part, std::int64_t begin, std::int64_t end) {
    if (begin >= end) return;
    if constexpr (std::is_integral_v<T>) {
      // Per lane of a block (vectorised), then over the lanes.
      constexpr std::size_t kBlockElements = 64;
      T mn[kBlockElements], mx[kBlockElements];
      std::fill(mn, mn + kBlockElements, v[begin]);
      std::fill(mx, mx + kBlockElements, v[begin]);
      std::int64_t i = begin;
      for (; i + static_cast<std::int64_t>(kBlockElements) <= end; i += kBlockElements) {
        for (std::size_t k = 0; k < kBlockElements; ++k) {
          const T x = v[i + static_cast<std::int64_t>(k)];
          mn[k] = std::min(mn[k], x);
          mx[k] = std::max(mx[k], x);
        }
      }
      for (; i < end; ++i) {
        mn[0] = std::min(mn[0], v[i]);
        mx[0] = std::max(mx[0], v[i]);
      }
      found[static_cast<std::size_t>(part)] = {static_cast<float>(*std::min_element(mn, mn + kBlockElements)),
                                               static_cast<float>(*std::max_element(mx, mx + kBlockElements))};
    } else {
      float mn = std::numeric_limits<float>::infinity(), mx = -std::numeric_limits<float>::infinity();
      for (std::int64_t i = begin; i < end; ++i) {
        const float f = static_cast<float>(v[i]);
        if (!std::isfinite(f)) continue;
        mn = std::min(mn, f);
        mx = std::max(mx, f);
      }
      found[static_cast<std::size_t>(part)] = {mn, mx};
    }
  });
  float mn = std::numeric_limits<float>::infinity(), mx = -std::numeric_limits<float>::infinity();
  for (const auto& [a, b] : found) {
    mn = std::min(mn, a);
    mx = std::max(mx, b);
  }
  lo = mn;
  hi = mx;
}
}  // namespace

void Volume::computeValueRange() {
  float lo = 0.f, hi = 0.f;
  const std::uint64_t n = voxelCount();
  switch (type_) {
    case VoxelType::kUint8: scanRange(voxels<std::uint8_t>(), n, lo, hi); break;
    case VoxelType::kUint16: scanRange(voxels<std::uint16_t>(), n, lo, hi); break;
    case VoxelType::kFloat32: scanRange(voxels<float>(), n, lo, hi); break;
  }
  if (!std::isfinite(lo) || !std::isfinite(hi)) lo = hi = 0.f;
  if (!(hi > lo)) {
    // A constant volume: a range one unit wide, or one float step where a unit is lost in the value's precision
    // (an empty range would divide by zero wherever values are normalised).
    hi = lo + 1.f;
    if (!(hi > lo) || !std::isfinite(hi)) {
      hi = std::nextafter(lo, std::numeric_limits<float>::infinity());
      if (!std::isfinite(hi)) {
        hi = lo;
        lo = std::nextafter(hi, -std::numeric_limits<float>::infinity());
      }
    }
  }
  valueMin_ = lo;
  valueMax_ = hi;
}

namespace {
// The bin of one value, in double: the range of float values may exceed the float range (from -3e38 to 3e38), and a
// bin must come from a finite number before it becomes an integer.
std::size_t histogramBin(float v, double lo, double scale, double last) {
  return static_cast<std::size_t>(std::clamp((static_cast<double>(v) - lo) * scale, 0.0, last));
}

// Counts into several tables of bins in turn, so that runs of one value (air) do not wait on one counter.
constexpr int kHistogramLanes = 4;

template <typename T>
std::vector<std::uint64_t> histogramTyped(const Volume& volume, std::size_t binCount) {
  const double lo = volume.valueMin();
  const double scale = static_cast<double>(binCount) / (static_cast<double>(volume.valueMax()) - lo);
  const double last = static_cast<double>(binCount - 1);
  const T* data = volume.voxels<T>();
  const std::uint64_t n = volume.voxelCount();
  // Integers: every raw value's bin once, by the same formula, then one lookup per voxel.
  std::vector<std::uint32_t> binOf;
  if constexpr (std::is_integral_v<T>) {
    binOf.resize(static_cast<std::size_t>(std::numeric_limits<T>::max()) + 1);
    for (std::size_t raw = 0; raw < binOf.size(); ++raw) {
      binOf[raw] = static_cast<std::uint32_t>(histogramBin(static_cast<float>(raw), lo, scale, last));
    }
  }
  const int parts = passRanges(n);
  std::vector<std::vector<std::uint64_t>> counts(static_cast<std::size_t>(parts));
  forEachRange(static_cast<std::int64_t>(n), parts, [&](int part, std::int64_t begin, std::int64_t end) {
    std::vector<std::uint64_t> lanes(binCount * kHistogramLanes, 0);
    if constexpr (std::is_same_v<T, std::uint8_t>) {
      // Bytes: each raw value counted, its bin looked up once at the end.
      std::vector<std::uint64_t> raw(256 * kHistogramLanes, 0);
      std::int64_t i = begin;
      for (; i + kHistogramLanes <= end; i += kHistogramLanes) {
        for (int lane = 0; lane < kHistogramLanes; ++lane) ++raw[lane * 256 + data[i + lane]];
      }
      for (; i < end; ++i) ++raw[data[i]];
      for (std::size_t r = 0; r < raw.size(); ++r) lanes[binOf[r % 256]] += raw[r];
    } else if constexpr (std::is_integral_v<T>) {
      std::int64_t i = begin;
      for (; i + kHistogramLanes <= end; i += kHistogramLanes) {
        for (int lane = 0; lane < kHistogramLanes; ++lane) ++lanes[lane * binCount + binOf[data[i + lane]]];
      }
      for (; i < end; ++i) ++lanes[binOf[data[i]]];
    } else {
      for (std::int64_t i = begin; i < end; ++i) {
        const float v = data[i];
        if (!std::isfinite(v)) continue;
        ++lanes[static_cast<std::size_t>(i % kHistogramLanes) * binCount + histogramBin(v, lo, scale, last)];
      }
    }
    std::vector<std::uint64_t>& bins = counts[static_cast<std::size_t>(part)];
    bins.assign(binCount, 0);
    for (int lane = 0; lane < kHistogramLanes; ++lane) {
      for (std::size_t b = 0; b < binCount; ++b) bins[b] += lanes[lane * binCount + b];
    }
  });
  std::vector<std::uint64_t> bins(binCount, 0);
  for (const auto& part : counts) {
    for (std::size_t b = 0; b < part.size(); ++b) bins[b] += part[b];
  }
  return bins;
}
}  // namespace

std::vector<std::uint64_t> volumeHistogram(const Volume& volume, int binCount) {
  const auto count = static_cast<std::size_t>(std::max(binCount, 1));
  if (volume.voxelCount() == 0) return std::vector<std::uint64_t>(count, 0);
  switch (volume.type()) {
    case VoxelType::kUint8: return histogramTyped<std::uint8_t>(volume, count);
    case VoxelType::kUint16: return histogramTyped<std::uint16_t>(volume, count);
    case VoxelType::kFloat32: return histogramTyped<float>(volume, count);
  }
  return std::vector<std::uint64_t>(count, 0);
}

}  // namespace unveil

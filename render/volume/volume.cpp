// Dense volume storage, limits and value-range bookkeeping.
#include "render/volume/volume.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace unveil {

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
  data_.assign(static_cast<std::size_t>(bytes), std::byte{0});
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
template <typename T>
void scanRange(const T* v, std::uint64_t n, float& lo, float& hi) {
  float mn = std::numeric_limits<float>::infinity(), mx = -std::numeric_limits<float>::infinity();
  for (std::uint64_t i = 0; i < n; ++i) {
    const float f = static_cast<float>(v[i]);
    if (!std::isfinite(f)) continue;
    mn = std::min(mn, f);
    mx = std::max(mx, f);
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

std::vector<std::uint64_t> volumeHistogram(const Volume& volume, int binCount) {
  std::vector<std::uint64_t> bins(static_cast<std::size_t>(std::max(binCount, 1)), 0);
  const Vec3i d = volume.dims();
  // In double: the range of float values may exceed the float range (from -3e38 to 3e38), and a bin must come
  // from a finite number before it becomes an integer.
  const double lo = volume.valueMin();
  const double scale = static_cast<double>(bins.size()) / (static_cast<double>(volume.valueMax()) - lo);
  const double last = static_cast<double>(bins.size() - 1);
  for (int z = 0; z < d.z; ++z)
    for (int y = 0; y < d.y; ++y)
      for (int x = 0; x < d.x; ++x) {
        const float v = volume.rawAt(x, y, z);
        if (!std::isfinite(v)) continue;
        const double b = std::clamp((static_cast<double>(v) - lo) * scale, 0.0, last);
        ++bins[static_cast<std::size_t>(b)];
      }
  return bins;
}

}  // namespace unveil

// Dense scalar volumes on the host: voxel type, geometry in millimetres, value range, provenance.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "render/core/vec_math.h"

namespace unveil {

enum class VoxelType { kUint8, kUint16, kFloat32 };

const char* voxelTypeName(VoxelType type);
std::size_t voxelTypeBytes(VoxelType type);

// Every limit a volume must respect, whatever file it comes from.
struct VolumeLimits {
  static constexpr int kDefaultMaxDimension = 8192;
  static constexpr std::uint64_t kDefaultMaxBytes = 8ull << 30;
  int maxDimension = kDefaultMaxDimension;     // per axis
  std::uint64_t maxBytes = kDefaultMaxBytes;   // decoded voxel data
};

// Raised for every malformed, hostile or oversized input; the message names the file and the problem.
class VolumeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Where a volume came from, reported by the server.
struct VolumeProvenance {
  std::string format;        // "nrrd", "raw", "openvdb", "demo", ...
  std::string source;        // file or folder path, or a generator description
  std::string originalType;  // the file's voxel type before conversion, e.g. "int16"
  std::string file;          // the path relative to the server's data directory, when loaded from there
  // What the file says about its values beyond the voxels, for the material calibration (render/tip/): NRRD
  // "key:=value" pairs (the packer's record), and for DICOM and DICOS the attributes that fix the value scale
  // (Modality, RescaleType, RescaleSlope, RescaleIntercept, BitsStored, PixelRepresentation, SOPClassUID...).
  // Bounded by the loaders' header limits.
  std::vector<std::pair<std::string, std::string>> metadata;

  // The first value stored under `key`, or nullptr.
  const std::string* metadataValue(std::string_view key) const;
};

// The bytes of a volume's voxels: zeroed memory of its own, or memory handed over together with the function that
// gives it back (the decoder's memory file, mapped where the voxels were decoded). A copy is always memory of its
// own; a move hands the bytes on.
class VoxelStorage {
 public:
  using Release = void (*)(std::byte* data, std::size_t bytes) noexcept;
  VoxelStorage() = default;
  // Zeroed bytes of its own.
  explicit VoxelStorage(std::size_t bytes);
  // Takes `bytes` at `data`, zeroed or filled by the caller; `release(data, bytes)` gives them back at the end.
  static VoxelStorage adopt(std::byte* data, std::size_t bytes, Release release);
  VoxelStorage(const VoxelStorage& other);
  VoxelStorage& operator=(const VoxelStorage& other);
  VoxelStorage(VoxelStorage&& other) noexcept;
  VoxelStorage& operator=(VoxelStorage&& other) noexcept;
  ~VoxelStorage();

  std::byte* data() { return data_; }
  const std::byte* data() const { return data_; }
  std::size_t size() const { return size_; }
  // Whether the bytes are another's, given back by a Release (adopt), rather than this storage's own.
  bool adopted() const { return release_ != nullptr; }

 private:
  void reset() noexcept;
  std::byte* data_ = nullptr;
  std::size_t size_ = 0;
  Release release_ = nullptr;  // null: memory of its own (new[])
};

class Volume {
 public:
  Volume() = default;
  // Allocates zeroed voxels after checking dims and size against the limits.
  Volume(VoxelType type, Vec3i dims, Vec3f spacingMm, const VolumeLimits& limits = {});
  // The same checks, on voxels already allocated (zeroed or filled): `storage` must hold exactly the volume's bytes.
  Volume(VoxelType type, Vec3i dims, Vec3f spacingMm, const VolumeLimits& limits, VoxelStorage storage);

  VoxelType type() const { return type_; }
  Vec3i dims() const { return dims_; }
  Vec3f spacingMm() const { return spacingMm_; }
  void setSpacingMm(Vec3f spacingMm);
  Vec3f extentMm() const;  // dims * spacing: the world box is [0, extent]
  std::uint64_t voxelCount() const;
  std::uint64_t memoryBytes() const { return data_.size(); }
  // Whether the voxels live in memory handed over (VoxelStorage::adopt), such as the decoder's memory file.
  bool adoptedStorage() const { return data_.adopted(); }

  // Raw values (in the voxel type's own units) that map to normalised 0 and 1 in transfer functions.
  float valueMin() const { return valueMin_; }
  float valueMax() const { return valueMax_; }
  void setValueRange(float lo, float hi);
  // Scans the voxels and sets the range to their min and max (a constant volume gets [v, v + 1]).
  void computeValueRange();

  std::span<std::byte> bytes() { return {data_.data(), data_.size()}; }
  std::span<const std::byte> bytes() const { return {data_.data(), data_.size()}; }
  template <typename T>
  T* voxels() {
    return reinterpret_cast<T*>(data_.data());
  }
  template <typename T>
  const T* voxels() const {
    return reinterpret_cast<const T*>(data_.data());
  }
  std::uint64_t index(int x, int y, int z) const {
    return (static_cast<std::uint64_t>(z) * dims_.y + y) * dims_.x + x;
  }
  float rawAt(int x, int y, int z) const;
  void setRaw(int x, int y, int z, float value);
  // (raw - valueMin) / (valueMax - valueMin), not clamped.
  float normalizedAt(int x, int y, int z) const;

  std::string name;
  VolumeProvenance provenance;

 private:
  VoxelType type_ = VoxelType::kUint8;
  Vec3i dims_{};
  Vec3f spacingMm_{1.f, 1.f, 1.f};
  float valueMin_ = 0.f;
  float valueMax_ = 1.f;
  VoxelStorage data_;
};

// Checks dims and byte size against limits before anything is allocated; throws VolumeError naming `what`.
std::uint64_t checkedVolumeBytes(VoxelType type, Vec3i dims, const VolumeLimits& limits, const std::string& what);

// Value histogram over the normalised range [0, 1], for transfer-function editors.
std::vector<std::uint64_t> volumeHistogram(const Volume& volume, int binCount);

}  // namespace unveil

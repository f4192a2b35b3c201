// NIfTI-1 reader: single-file .nii and .nii.gz, either byte order, with the header's intensity scaling.
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <utility>

#include "render/io/gzip_reader.h"
#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::SampleType;
using detail::throwVolumeError;

constexpr std::size_t kHeaderBytes = 348;

struct RawHeader {
  unsigned char bytes[kHeaderBytes];
  bool swap = false;

  template <typename T>
  T at(std::size_t offset) const {
    unsigned char b[sizeof(T)];
    std::memcpy(b, bytes + offset, sizeof(T));
    if (swap) {
      for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
    }
    T value;
    std::memcpy(&value, b, sizeof(T));
    return value;
  }
};

std::optional<SampleType> niftiType(int datatype) {
  switch (datatype) {
    case 2: return SampleType::kUint8;
    case 4: return SampleType::kInt16;
    case 8: return SampleType::kInt32;
    case 16: return SampleType::kFloat32;
    case 64: return SampleType::kFloat64;
    case 256: return SampleType::kInt8;
    case 512: return SampleType::kUint16;
    case 768: return SampleType::kUint32;
    default: return std::nullopt;
  }
}

bool isGzipName(const std::filesystem::path& path) { return detail::lowercaseExtension(path) == ".gz"; }

}  // namespace

Volume loadNifti(const std::filesystem::path& path, const LoadOptions& options) {
  detail::InputFile file = detail::openInput(path, options);
  const std::uint64_t fileSize = file.size();
  const bool gzip = isGzipName(path);
  RawHeader header;
  {
    std::istream& in = file.stream();
    if (gzip) {
      detail::GzipByteReader reader(in, path, fileSize, kHeaderBytes, options.maxExpansionRatio);
      reader.read(reinterpret_cast<std::byte*>(header.bytes), kHeaderBytes);
    } else {
      detail::FileByteReader reader(in, path, fileSize);
      reader.read(reinterpret_cast<std::byte*>(header.bytes), kHeaderBytes);
    }
  }
  // sizeof_hdr is 348 in the file's byte order: that tells the order.
  if (header.at<std::int32_t>(0) != 348) {
    header.swap = true;
    if (header.at<std::int32_t>(0) != 348) throwVolumeError(path, "not a NIfTI-1 file (sizeof_hdr is not 348)");
  }
  const char* magic = reinterpret_cast<const char*>(header.bytes + 344);
  if (std::memcmp(magic, "ni1\0", 4) == 0) {
    throwVolumeError(path, "a NIfTI header with separate .img data (magic 'ni1') is not supported; use a .nii file");
  }
  if (std::memcmp(magic, "n+1\0", 4) != 0) throwVolumeError(path, "not a NIfTI-1 file (magic is not 'n+1')");

  std::int16_t dim[8];
  for (std::size_t i = 0; i < 8; ++i) dim[i] = header.at<std::int16_t>(40 + 2 * i);
  if (dim[0] < 2 || dim[0] > 7) throwVolumeError(path, "dim[0] " + std::to_string(dim[0]) + " is not 2 to 7");
  for (int i = 4; i <= dim[0]; ++i) {
    if (dim[i] > 1) throwVolumeError(path, "4-D and higher images (dim[" + std::to_string(i) + "] > 1) are not supported");
  }
  Vec3i dims{1, 1, 1};
  int* d[3] = {&dims.x, &dims.y, &dims.z};
  for (int i = 1; i <= 3; ++i) {
    const int n = i <= dim[0] ? dim[i] : 1;
    if (n < 1) throwVolumeError(path, "dim[" + std::to_string(i) + "] " + std::to_string(n) + " is not positive");
    *d[i - 1] = n;
  }
  const int datatype = header.at<std::int16_t>(70);
  const auto type = niftiType(datatype);
  if (!type) throwVolumeError(path, "unsupported datatype " + std::to_string(datatype));
  const int bitpix = header.at<std::int16_t>(72);
  if (static_cast<std::size_t>(bitpix) != 8 * detail::sampleTypeBytes(*type)) {
    throwVolumeError(path, "bitpix " + std::to_string(bitpix) + " does not match datatype " + std::to_string(datatype));
  }
  Vec3f spacing{1.f, 1.f, 1.f};
  float* s[3] = {&spacing.x, &spacing.y, &spacing.z};
  for (std::size_t i = 1; i <= 3; ++i) {
    const float v = header.at<float>(76 + 4 * i);
    if (!std::isfinite(v) || std::abs(v) > 1e6f) throwVolumeError(path, "pixdim[" + std::to_string(i) + "] is not finite");
    // 0 in pixdim means "not given": one millimetre.
    *s[i - 1] = v == 0.f ? 1.f : std::abs(v);
  }
  const float voxOffsetF = header.at<float>(108);
  if (!std::isfinite(voxOffsetF) || voxOffsetF < static_cast<float>(kHeaderBytes) || voxOffsetF > 1e9f ||
      voxOffsetF != std::floor(voxOffsetF)) {
    throwVolumeError(path, "vox_offset " + std::to_string(voxOffsetF) + " must be a whole number of at least 348");
  }
  const std::uint64_t voxOffset = static_cast<std::uint64_t>(voxOffsetF);
  const float slope = header.at<float>(112), intercept = header.at<float>(116);
  if (!std::isfinite(slope) || !std::isfinite(intercept)) throwVolumeError(path, "scl_slope or scl_inter is not finite");
  // A slope of 0 means "no scaling"; otherwise values become slope * stored + intercept, in float32.
  const bool scaled = slope != 0.f && !(slope == 1.f && intercept == 0.f);

  const VoxelType voxelType = scaled ? VoxelType::kFloat32 : detail::voxelTypeFor(*type);
  const std::uint64_t voxels = detail::checkedLoadBytes(path, voxelType, dims, options) / voxelTypeBytes(voxelType);
  const std::uint64_t dataBytes = voxels * detail::sampleTypeBytes(*type);

  const bool bigEndian = (std::endian::native == std::endian::big) != header.swap;
  std::istream& in = file.stream();
  in.clear();
  in.seekg(0);
  Volume volume;
  if (gzip) {
    // Constructing the reader checks the claimed expansion before the volume is allocated.
    detail::GzipByteReader reader(in, path, fileSize, voxOffset + dataBytes, options.maxExpansionRatio);
    volume = detail::allocateVolume(path, voxelType, dims, spacing, options);
    reader.skip(voxOffset);
    detail::readSamplesInto(reader, *type, bigEndian, volume, 0, voxels);
    reader.finish();
  } else {
    if (fileSize < voxOffset || fileSize - voxOffset < dataBytes) {
      throwVolumeError(path, "data is truncated: " + std::to_string(dataBytes) + " bytes needed after byte " +
                                 std::to_string(voxOffset) + ", the file has " + std::to_string(fileSize));
    }
    volume = detail::allocateVolume(path, voxelType, dims, spacing, options);
    in.seekg(static_cast<std::streamoff>(voxOffset));
    detail::FileByteReader reader(in, path, dataBytes);
    detail::readSamplesInto(reader, *type, bigEndian, volume, 0, voxels);
  }
  if (scaled) {
    float* v = volume.voxels<float>();
    for (std::uint64_t i = 0; i < voxels; ++i) v[i] = v[i] * slope + intercept;
  }
  volume.name = path.stem().string();
  volume.provenance.format = "nifti";
  volume.provenance.source = path.string();
  volume.provenance.originalType = detail::sampleTypeName(*type);
  volume.computeValueRange();
  return volume;
}

}  // namespace unveil

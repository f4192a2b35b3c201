// Shared loader helpers: errors naming the file, safe paths, chunked sample conversion with byte swapping.
#include "render/io/io_common.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cstring>
#include <system_error>
#include <utility>
#include <vector>

namespace unveil::detail {

void throwVolumeError(const std::filesystem::path& path, const std::string& problem) {
  throw VolumeError(path.string() + ": " + problem);
}

std::uint64_t regularFileSize(const std::filesystem::path& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) throwVolumeError(path, "file not found");
  if (!std::filesystem::is_regular_file(status)) throwVolumeError(path, "not a regular file");
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throwVolumeError(path, "cannot read the file size: " + ec.message());
  return static_cast<std::uint64_t>(size);
}

std::ifstream openBinaryFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throwVolumeError(path, "cannot open the file for reading");
  return in;
}

std::string lowercaseExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

bool isContainedRelativePath(const std::filesystem::path& path) {
  if (path.empty() || path.is_absolute() || path.has_root_name() || path.has_root_directory()) return false;
  for (const auto& part : path) {
    if (part == "..") return false;
  }
  return true;
}

std::size_t sampleTypeBytes(SampleType type) {
  switch (type) {
    case SampleType::kInt8:
    case SampleType::kUint8: return 1;
    case SampleType::kInt16:
    case SampleType::kUint16: return 2;
    case SampleType::kInt32:
    case SampleType::kUint32:
    case SampleType::kFloat32: return 4;
    case SampleType::kInt64:
    case SampleType::kUint64:
    case SampleType::kFloat64: return 8;
  }
  return 1;
}

const char* sampleTypeName(SampleType type) {
  switch (type) {
    case SampleType::kInt8: return "int8";
    case SampleType::kUint8: return "uint8";
    case SampleType::kInt16: return "int16";
    case SampleType::kUint16: return "uint16";
    case SampleType::kInt32: return "int32";
    case SampleType::kUint32: return "uint32";
    case SampleType::kInt64: return "int64";
    case SampleType::kUint64: return "uint64";
    case SampleType::kFloat32: return "float32";
    case SampleType::kFloat64: return "float64";
  }
  return "unknown";
}

VoxelType voxelTypeFor(SampleType type) {
  if (type == SampleType::kUint8) return VoxelType::kUint8;
  if (type == SampleType::kUint16) return VoxelType::kUint16;
  return VoxelType::kFloat32;
}

FileByteReader::FileByteReader(std::istream& in, std::filesystem::path path, std::uint64_t available)
    : in_(in), path_(std::move(path)), available_(available) {}

void FileByteReader::read(std::byte* dst, std::size_t count) {
  if (count > available_) {
    throwVolumeError(path_, "data is truncated: " + std::to_string(count - available_) + " bytes missing");
  }
  in_.read(reinterpret_cast<char*>(dst), static_cast<std::streamsize>(count));
  if (static_cast<std::size_t>(in_.gcount()) != count) throwVolumeError(path_, "data is truncated (read failed)");
  available_ -= count;
}

void FileByteReader::skip(std::uint64_t count) {
  if (count > available_) throwVolumeError(path_, "data is truncated: cannot skip " + std::to_string(count) + " bytes");
  in_.seekg(static_cast<std::streamoff>(count), std::ios::cur);
  if (!in_) throwVolumeError(path_, "cannot seek in the file");
  available_ -= count;
}

namespace {

constexpr std::size_t kChunkBytes = 1 << 20;

void swapSampleBytes(std::byte* data, std::size_t sampleBytes, std::size_t count) {
  for (std::size_t i = 0; i < count; ++i) {
    std::reverse(data + i * sampleBytes, data + (i + 1) * sampleBytes);
  }
}

template <typename T>
void convertToFloat(const std::byte* src, float* dst, std::size_t count) {
  for (std::size_t i = 0; i < count; ++i) {
    T value;
    std::memcpy(&value, src + i * sizeof(T), sizeof(T));
    dst[i] = static_cast<float>(value);
  }
}

void convertChunk(const std::byte* src, SampleType type, float* dst, std::size_t count) {
  switch (type) {
    case SampleType::kInt8: convertToFloat<std::int8_t>(src, dst, count); break;
    case SampleType::kUint8: convertToFloat<std::uint8_t>(src, dst, count); break;
    case SampleType::kInt16: convertToFloat<std::int16_t>(src, dst, count); break;
    case SampleType::kUint16: convertToFloat<std::uint16_t>(src, dst, count); break;
    case SampleType::kInt32: convertToFloat<std::int32_t>(src, dst, count); break;
    case SampleType::kUint32: convertToFloat<std::uint32_t>(src, dst, count); break;
    case SampleType::kInt64: convertToFloat<std::int64_t>(src, dst, count); break;
    case SampleType::kUint64: convertToFloat<std::uint64_t>(src, dst, count); break;
    case SampleType::kFloat32: convertToFloat<float>(src, dst, count); break;
    case SampleType::kFloat64: convertToFloat<double>(src, dst, count); break;
  }
}

}  // namespace

void readSamplesInto(ByteReader& reader, SampleType type, bool bigEndian, Volume& volume, std::uint64_t firstVoxel,
                     std::uint64_t count) {
  const std::size_t inBytes = sampleTypeBytes(type);
  const std::size_t outBytes = voxelTypeBytes(volume.type());
  if (firstVoxel > volume.voxelCount() || count > volume.voxelCount() - firstVoxel) {
    throw VolumeError("internal error: sample range outside the volume");
  }
  const bool swap = inBytes > 1 && (bigEndian != (std::endian::native == std::endian::big));
  const bool sameType = (type == SampleType::kUint8 && volume.type() == VoxelType::kUint8) ||
                        (type == SampleType::kUint16 && volume.type() == VoxelType::kUint16) ||
                        (type == SampleType::kFloat32 && volume.type() == VoxelType::kFloat32);
  std::byte* out = volume.bytes().data() + firstVoxel * outBytes;
  const std::size_t chunkSamples = kChunkBytes / inBytes;

  if (sameType) {
    // Stored type equals the voxel type: read straight into the volume, then fix the byte order in place.
    std::uint64_t left = count;
    while (left > 0) {
      const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(left, chunkSamples));
      reader.read(out, n * inBytes);
      if (swap) swapSampleBytes(out, inBytes, n);
      out += n * inBytes;
      left -= n;
    }
    return;
  }
  if (volume.type() != VoxelType::kFloat32) throw VolumeError("internal error: only float32 volumes take converted samples");
  std::vector<std::byte> chunk(chunkSamples * inBytes);
  float* dst = reinterpret_cast<float*>(out);
  std::uint64_t left = count;
  while (left > 0) {
    const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(left, chunkSamples));
    reader.read(chunk.data(), n * inBytes);
    if (swap) swapSampleBytes(chunk.data(), inBytes, n);
    convertChunk(chunk.data(), type, dst, n);
    dst += n;
    left -= n;
  }
}

std::string readSmallTextFile(const std::filesystem::path& path, std::size_t maxBytes, const char* what) {
  const std::uint64_t size = regularFileSize(path);
  if (size > maxBytes) {
    throwVolumeError(path, std::string(what) + " is " + std::to_string(size) + " bytes, more than the limit of " +
                               std::to_string(maxBytes) + " bytes");
  }
  std::ifstream in = openBinaryFile(path);
  std::string text(static_cast<std::size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::uint64_t>(in.gcount()) != size) throwVolumeError(path, std::string("cannot read the ") + what);
  return text;
}

}  // namespace unveil::detail

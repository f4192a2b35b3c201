// Private helpers shared by the volume loaders: errors naming the file, file sizes, bounded sample conversion.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "render/volume/volume.h"

namespace unveil::detail {

[[noreturn]] void throwVolumeError(const std::filesystem::path& path, const std::string& problem);

// Size of a regular file; throws VolumeError when it is missing or not a regular file.
std::uint64_t regularFileSize(const std::filesystem::path& path);
// Opens a file for binary reading; throws VolumeError when that fails.
std::ifstream openBinaryFile(const std::filesystem::path& path);

// Lowercased extension including the dot (".nrrd"), or "" when there is none.
std::string lowercaseExtension(const std::filesystem::path& path);

// True for a non-empty relative path without "..", root or drive parts: it stays inside the folder it is
// resolved against (symbolic links aside).
bool isContainedRelativePath(const std::filesystem::path& path);

// Sample types that files store; each converts to one VoxelType (see voxelTypeFor).
enum class SampleType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kInt64, kUint64, kFloat32, kFloat64 };
std::size_t sampleTypeBytes(SampleType type);
const char* sampleTypeName(SampleType type);
// uint8 and uint16 are kept; every other type (signed ones included) becomes float32.
VoxelType voxelTypeFor(SampleType type);

// A source of exactly-sized blocks of bytes; short input is a VolumeError naming the file.
class ByteReader {
 public:
  virtual ~ByteReader() = default;
  virtual void read(std::byte* dst, std::size_t count) = 0;
  virtual void skip(std::uint64_t count) = 0;
  // Called once everything expected has been read: rejects input that goes on where that is an error.
  virtual void finish() = 0;
};

// Reads at most `available` bytes from the stream's current position.
class FileByteReader final : public ByteReader {
 public:
  FileByteReader(std::istream& in, std::filesystem::path path, std::uint64_t available);
  void read(std::byte* dst, std::size_t count) override;
  void skip(std::uint64_t count) override;
  void finish() override {}

 private:
  std::istream& in_;
  std::filesystem::path path_;
  std::uint64_t available_;
};

// Reads `count` samples of `type` (stored big or little endian) and writes them, converted to the volume's
// voxel type, at voxels [firstVoxel, firstVoxel + count). Works in bounded chunks: no second full-size buffer.
void readSamplesInto(ByteReader& reader, SampleType type, bool bigEndian, Volume& volume, std::uint64_t firstVoxel,
                     std::uint64_t count);

// Reads the whole (small) file as text; throws when it is larger than maxBytes.
std::string readSmallTextFile(const std::filesystem::path& path, std::size_t maxBytes, const char* what);

}  // namespace unveil::detail

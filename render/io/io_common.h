// Private helpers shared by the volume loaders: errors naming the file, confined opening, size checks before
// allocation, bounded sample conversion.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <istream>
#include <memory>
#include <string>

#include "render/io/volume_loader.h"
#include "render/volume/volume.h"

namespace unveil::detail {

[[noreturn]] void throwVolumeError(const std::filesystem::path& path, const std::string& problem);
// The same as a VolumeMemoryError: the memory budget refused the load.
[[noreturn]] void throwVolumeMemoryError(const std::filesystem::path& path, const std::string& problem);

// A regular file opened for reading: its size when it was opened and a stream over its descriptor (reads and
// seeks go to that one file, whatever happens to its name afterwards).
class InputFile {
 public:
  InputFile(InputFile&&) noexcept;
  InputFile& operator=(InputFile&&) noexcept;
  ~InputFile();

  const std::filesystem::path& path() const;
  std::uint64_t size() const;
  std::istream& stream();

 private:
  friend InputFile openInput(const std::filesystem::path& path, const LoadOptions& options);
  struct Impl;
  explicit InputFile(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Opens `path` for reading. It must be a regular file (a FIFO or device is refused without blocking) and, when
// options.confineTo is set, the file actually opened (every symbolic link resolved, checked on the open
// descriptor, so a link swapped in meanwhile changes nothing) must lie inside that folder, or be that very file.
// Throws VolumeError naming `path`.
InputFile openInput(const std::filesystem::path& path, const LoadOptions& options);

// Opens the second file that `from` names (a detached data file, a sidecar; `what` says which, for messages):
// `name` must be a relative path without ".." (resolved against from's folder), the load must not be confined to
// a single file (an upload is that one file: its detached data are refused), and the result must pass openInput's
// confinement check. Errors name `from` and `name`.
InputFile openCompanion(const std::filesystem::path& from, const std::string& name, const LoadOptions& options,
                        const char* what);

// Refuses `path` (a folder of slices, or a file before it is probed) when it resolves outside options.confineTo.
void checkConfined(const std::filesystem::path& path, const LoadOptions& options);

// The size checks before a volume is allocated: dims and bytes within options.limits, the volume plus
// `workingBytes` (the loader's own buffers that live beside it) within options.memoryBudgetBytes. Returns the
// volume's bytes. Cheap and side-effect free: loaders call it as soon as the header gives the size.
std::uint64_t checkedLoadBytes(const std::filesystem::path& path, VoxelType type, Vec3i dims,
                               const LoadOptions& options, std::uint64_t workingBytes = 0);
// The one place loaders allocate their volume: checkedLoadBytes again, then options.reserveMemory's consent, then
// the zeroed voxels (from options.allocateVoxels where it is set).
Volume allocateVolume(const std::filesystem::path& path, VoxelType type, Vec3i dims, Vec3f spacingMm,
                      const LoadOptions& options, std::uint64_t workingBytes = 0);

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
// count stored integer samples (8, 16 or 32 bits, native order, unaligned) to floats: value * slope + intercept in
// double, as DICOM's rescale asks. False for any other type (nothing written).
bool rescaleSamples(SampleType type, const char* src, float* dst, std::size_t count, double slope, double intercept);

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
std::string readSmallTextFile(InputFile& file, std::size_t maxBytes, const char* what);

}  // namespace unveil::detail

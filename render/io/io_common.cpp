// Shared loader helpers: errors naming the file, confined opening over descriptors, the size checks before
// allocation, chunked sample conversion with byte swapping.
#include "render/io/io_common.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <optional>
#include <streambuf>
#include <system_error>
#include <utility>
#include <vector>

namespace unveil::detail {

void throwVolumeError(const std::filesystem::path& path, const std::string& problem) {
  throw VolumeError(path.string() + ": " + problem);
}

void throwVolumeMemoryError(const std::filesystem::path& path, const std::string& problem) {
  throw VolumeMemoryError(path.string() + ": " + problem);
}

namespace {

// A read-only stream buffer over a file descriptor it owns: buffered reads, large reads straight into the
// caller's memory, seeks through lseek.
class DescriptorStreamBuf final : public std::streambuf {
 public:
  explicit DescriptorStreamBuf(int fd) : fd_(fd), buffer_(kBufferBytes) {}
  ~DescriptorStreamBuf() override { ::close(fd_); }
  DescriptorStreamBuf(const DescriptorStreamBuf&) = delete;
  DescriptorStreamBuf& operator=(const DescriptorStreamBuf&) = delete;

 protected:
  int_type underflow() override {
    if (gptr() < egptr()) return traits_type::to_int_type(*gptr());
    const std::size_t got = readSome(buffer_.data(), buffer_.size());
    setg(buffer_.data(), buffer_.data(), buffer_.data() + got);
    if (got == 0) return traits_type::eof();
    return traits_type::to_int_type(*gptr());
  }

  std::streamsize xsgetn(char* dst, std::streamsize count) override {
    std::streamsize done = 0;
    while (done < count) {
      const std::streamsize buffered = egptr() - gptr();
      if (buffered > 0) {
        const std::streamsize n = std::min(buffered, count - done);
        std::memcpy(dst + done, gptr(), static_cast<std::size_t>(n));
        gbump(static_cast<int>(n));
        done += n;
        continue;
      }
      const auto left = static_cast<std::size_t>(count - done);
      if (left >= buffer_.size()) {
        // Large reads skip the buffer; the buffer is left empty at the new position.
        const std::size_t got = readSome(dst + done, left);
        setg(buffer_.data(), buffer_.data(), buffer_.data());
        if (got == 0) break;
        done += static_cast<std::streamsize>(got);
      } else if (traits_type::eq_int_type(underflow(), traits_type::eof())) {
        break;
      }
    }
    return done;
  }

  pos_type seekoff(off_type offset, std::ios_base::seekdir dir, std::ios_base::openmode which) override {
    if (!(which & std::ios_base::in)) return pos_type(off_type(-1));
    off_type target = offset;
    if (dir == std::ios_base::cur) {
      target = current() + offset;
    } else if (dir == std::ios_base::end) {
      struct stat info {};
      if (::fstat(fd_, &info) != 0) return pos_type(off_type(-1));
      target = static_cast<off_type>(info.st_size) + offset;
    }
    return seekpos(pos_type(target), which);
  }

  pos_type seekpos(pos_type position, std::ios_base::openmode which) override {
    const off_type target = position;
    if (!(which & std::ios_base::in) || target < 0) return pos_type(off_type(-1));
    const off_type bufferStart = filePosition_ - (egptr() - eback());
    if (eback() != nullptr && target >= bufferStart && target <= filePosition_) {
      setg(eback(), eback() + (target - bufferStart), egptr());
      return position;
    }
    if (::lseek(fd_, static_cast<off_t>(target), SEEK_SET) < 0) return pos_type(off_type(-1));
    filePosition_ = target;
    setg(buffer_.data(), buffer_.data(), buffer_.data());
    return position;
  }

 private:
  static constexpr std::size_t kBufferBytes = 64 * 1024;

  off_type current() const { return filePosition_ - (egptr() - gptr()); }

  std::size_t readSome(char* dst, std::size_t count) {
    for (;;) {
      const ssize_t n = ::read(fd_, dst, count);
      if (n >= 0) {
        filePosition_ += n;
        return static_cast<std::size_t>(n);
      }
      if (errno != EINTR) return 0;
    }
  }

  int fd_;
  std::vector<char> buffer_;
  off_type filePosition_ = 0;  // the descriptor's offset: the file position just past the buffered bytes
};

// The canonical form of options.confineTo, and whether it is a folder (else a single file).
struct Confinement {
  std::filesystem::path root;
  bool folder = false;
};

std::optional<Confinement> confinementOf(const std::filesystem::path& path, const LoadOptions& options) {
  if (options.confineTo.empty()) return std::nullopt;
  std::error_code ec;
  Confinement confinement;
  confinement.root = std::filesystem::canonical(options.confineTo, ec);
  if (ec) throwVolumeError(path, "the place this load is confined to (" + options.confineTo.string() + ") is missing");
  confinement.folder = std::filesystem::is_directory(confinement.root, ec);
  return confinement;
}

bool isInside(const std::filesystem::path& real, const Confinement& confinement) {
  if (!confinement.folder) return real == confinement.root;
  const auto [rootEnd, realPos] =
      std::mismatch(confinement.root.begin(), confinement.root.end(), real.begin(), real.end());
  return rootEnd == confinement.root.end();
}

[[noreturn]] void throwOutside(const std::filesystem::path& path, const Confinement& confinement) {
  if (!confinement.folder) {
    throwVolumeError(path, "refused: this load may read only the one file it was given");
  }
  throwVolumeError(path, "refused: it lies outside the folder this load is confined to (through '..' or a "
                         "symbolic link)");
}

// The path of the file an open descriptor refers to, every link resolved.
std::filesystem::path realPathOf(int fd, const std::filesystem::path& path) {
  std::error_code ec;
  const std::filesystem::path link = "/proc/self/fd/" + std::to_string(fd);
  std::filesystem::path real = std::filesystem::read_symlink(link, ec);
  if (!ec && real.is_absolute()) return real;
  // Without /proc: the canonical name, accepted only when it still names the opened file.
  real = std::filesystem::canonical(path, ec);
  struct stat byName {}, byDescriptor {};
  if (ec || ::stat(real.c_str(), &byName) != 0 || ::fstat(fd, &byDescriptor) != 0 ||
      byName.st_dev != byDescriptor.st_dev || byName.st_ino != byDescriptor.st_ino) {
    throwVolumeError(path, "cannot tell where the opened file lies (it changed while being opened)");
  }
  return real;
}

}  // namespace

struct InputFile::Impl {
  std::filesystem::path path;
  std::uint64_t size = 0;
  DescriptorStreamBuf buffer;
  std::istream stream;

  Impl(std::filesystem::path p, std::uint64_t bytes, int fd)
      : path(std::move(p)), size(bytes), buffer(fd), stream(&buffer) {}
};

InputFile::InputFile(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
InputFile::InputFile(InputFile&&) noexcept = default;
InputFile& InputFile::operator=(InputFile&&) noexcept = default;
InputFile::~InputFile() = default;
const std::filesystem::path& InputFile::path() const { return impl_->path; }
std::uint64_t InputFile::size() const { return impl_->size; }
std::istream& InputFile::stream() { return impl_->stream; }

InputFile openInput(const std::filesystem::path& path, const LoadOptions& options) {
  const auto confinement = confinementOf(path, options);
  // O_NONBLOCK: opening a FIFO must not wait for a writer; the descriptor is refused below anyway.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
  if (fd < 0) {
    const int error = errno;
    if (error == ENOENT || error == ENOTDIR) throwVolumeError(path, "file not found");
    throwVolumeError(path, std::string("cannot open the file for reading: ") + std::strerror(error));
  }
  struct stat info {};
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    ::close(fd);
    throwVolumeError(path, "not a regular file");
  }
  if (confinement) {
    std::filesystem::path real;
    try {
      real = realPathOf(fd, path);
    } catch (...) {
      ::close(fd);
      throw;
    }
    if (!isInside(real, *confinement)) {
      ::close(fd);
      throwOutside(path, *confinement);
    }
  }
  const int flags = ::fcntl(fd, F_GETFL);
  if (flags >= 0) ::fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);
  auto impl = std::make_unique<InputFile::Impl>(path, static_cast<std::uint64_t>(info.st_size), fd);
  return InputFile(std::move(impl));
}

InputFile openCompanion(const std::filesystem::path& from, const std::string& name, const LoadOptions& options,
                        const char* what) {
  const std::filesystem::path relative(name);
  if (!isContainedRelativePath(relative)) {
    throwVolumeError(from, std::string(what) + " '" + name + "' escapes the header's folder (absolute path or '..')");
  }
  if (const auto confinement = confinementOf(from, options); confinement && !confinement->folder) {
    throwVolumeError(from, std::string(what) + " '" + name + "' is refused: this load may read only the one file " +
                               "it was given (an uploaded volume must hold its data itself)");
  }
  const std::filesystem::path path = from.parent_path() / relative;
  try {
    return openInput(path, options);
  } catch (const VolumeError& e) {
    throwVolumeError(from, std::string(what) + " '" + name + "': " + e.what());
  }
}

void checkConfined(const std::filesystem::path& path, const LoadOptions& options) {
  const auto confinement = confinementOf(path, options);
  if (!confinement) return;
  std::error_code ec;
  const std::filesystem::path real = std::filesystem::weakly_canonical(path, ec);
  if (ec || !isInside(real, *confinement)) throwOutside(path, *confinement);
}

std::uint64_t checkedLoadBytes(const std::filesystem::path& path, VoxelType type, Vec3i dims,
                               const LoadOptions& options, std::uint64_t workingBytes) {
  const std::uint64_t bytes = checkedVolumeBytes(type, dims, options.limits, path.string());
  if (options.memoryBudgetBytes) {
    const std::uint64_t budget = *options.memoryBudgetBytes;
    if (bytes > budget || workingBytes > budget - bytes) {
      throwVolumeMemoryError(path, "needs " + std::to_string(bytes) + " bytes for a " + std::to_string(dims.x) + "x" +
                                 std::to_string(dims.y) + "x" + std::to_string(dims.z) + " " + voxelTypeName(type) +
                                 " volume" +
                                 (workingBytes > 0 ? " and " + std::to_string(workingBytes) + " to read it" : "") +
                                 ", more than the " + std::to_string(budget) +
                                 " bytes of memory left for volumes");
    }
  }
  return bytes;
}

Volume allocateVolume(const std::filesystem::path& path, VoxelType type, Vec3i dims, Vec3f spacingMm,
                      const LoadOptions& options, std::uint64_t workingBytes) {
  const std::uint64_t bytes = checkedLoadBytes(path, type, dims, options, workingBytes);
  if (options.reserveMemory && !options.reserveMemory(bytes + workingBytes)) {
    throwVolumeMemoryError(path, "needs " + std::to_string(bytes + workingBytes) +
                               " bytes of memory, which the server cannot give it now");
  }
  if (options.allocateVoxels) {
    return Volume(type, dims, spacingMm, options.limits, options.allocateVoxels(bytes));
  }
  return Volume(type, dims, spacingMm, options.limits);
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

std::string readSmallTextFile(InputFile& file, std::size_t maxBytes, const char* what) {
  const std::uint64_t size = file.size();
  if (size > maxBytes) {
    throwVolumeError(file.path(), std::string(what) + " is " + std::to_string(size) + " bytes, more than the limit of " +
                                      std::to_string(maxBytes) + " bytes");
  }
  std::string text(static_cast<std::size_t>(size), '\0');
  file.stream().read(text.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::uint64_t>(file.stream().gcount()) != size) {
    throwVolumeError(file.path(), std::string("cannot read the ") + what);
  }
  return text;
}

namespace {

template <typename T>
void rescaleInto(const char* src, float* dst, std::size_t count, double slope, double intercept) {
  for (std::size_t i = 0; i < count; ++i) {
    T value;
    std::memcpy(&value, src + i * sizeof(T), sizeof(T));
    dst[i] = static_cast<float>(static_cast<double>(value) * slope + intercept);
  }
}

}  // namespace

bool rescaleSamples(SampleType type, const char* src, float* dst, std::size_t count, double slope, double intercept) {
  switch (type) {
    case SampleType::kUint8: rescaleInto<std::uint8_t>(src, dst, count, slope, intercept); return true;
    case SampleType::kInt8: rescaleInto<std::int8_t>(src, dst, count, slope, intercept); return true;
    case SampleType::kUint16: rescaleInto<std::uint16_t>(src, dst, count, slope, intercept); return true;
    case SampleType::kInt16: rescaleInto<std::int16_t>(src, dst, count, slope, intercept); return true;
    case SampleType::kUint32: rescaleInto<std::uint32_t>(src, dst, count, slope, intercept); return true;
    case SampleType::kInt32: rescaleInto<std::int32_t>(src, dst, count, slope, intercept); return true;
    default: return false;
  }
}

}  // namespace unveil::detail

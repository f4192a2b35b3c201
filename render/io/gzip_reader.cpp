// Bounded incremental inflation with zlib: decodes into the caller's buffers and stops at the first excess byte.
#include "render/io/gzip_reader.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <string>
#include <utility>

namespace unveil::detail {

namespace {
constexpr std::size_t kInputChunk = 64 * 1024;
// zlib's counters are 32-bit: larger requests are split.
constexpr std::size_t kMaxInflateCall = 1u << 30;

std::string formatRatio(double ratio) {
  char text[32];
  std::snprintf(text, sizeof text, "%.0f", ratio);
  return text;
}
}  // namespace

void checkExpansion(const std::filesystem::path& path, std::uint64_t compressedBytes, std::uint64_t expectedBytes,
                    double maxExpansionRatio, const char* what) {
  if (expectedBytes > 0 && compressedBytes == 0) {
    throwVolumeError(path, std::string(what) + " data is missing (no bytes after the header)");
  }
  const double ratio =
      static_cast<double>(expectedBytes) / static_cast<double>(std::max<std::uint64_t>(compressedBytes, 1));
  if (!(ratio <= maxExpansionRatio)) {
    throwVolumeError(path, std::string(what) + " data would expand " + std::to_string(compressedBytes) + " bytes to " +
                               std::to_string(expectedBytes) + " (ratio " + formatRatio(ratio) +
                               "), more than the allowed expansion ratio of " + formatRatio(maxExpansionRatio));
  }
}

struct GzipByteReader::Stream {
  z_stream z{};
};

GzipByteReader::GzipByteReader(std::istream& in, std::filesystem::path path, std::uint64_t compressedBytes,
                               std::uint64_t expectedBytes, double maxExpansionRatio)
    : in_(in), path_(std::move(path)), compressedLeft_(compressedBytes), expected_(expectedBytes) {
  checkExpansion(path_, compressedBytes, expectedBytes, maxExpansionRatio);
  stream_ = std::make_unique<Stream>();
  // 15 + 32: the largest window, with gzip or zlib framing recognised from the header.
  if (inflateInit2(&stream_->z, 15 + 32) != Z_OK) {
    stream_.reset();
    throwVolumeError(path_, "cannot initialise zlib");
  }
  input_.resize(kInputChunk);
}

GzipByteReader::~GzipByteReader() {
  if (stream_) inflateEnd(&stream_->z);
}

bool GzipByteReader::refill() {
  if (compressedLeft_ == 0) return false;
  const std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(compressedLeft_, input_.size()));
  in_.read(reinterpret_cast<char*>(input_.data()), static_cast<std::streamsize>(want));
  const std::size_t got = static_cast<std::size_t>(in_.gcount());
  if (got == 0) throwVolumeError(path_, "gzip data is truncated (read failed)");
  compressedLeft_ -= got;
  stream_->z.next_in = input_.data();
  stream_->z.avail_in = static_cast<uInt>(got);
  return true;
}

std::size_t GzipByteReader::inflateInto(std::byte* dst, std::size_t count) {
  z_stream& z = stream_->z;
  z.next_out = reinterpret_cast<Bytef*>(dst);
  z.avail_out = static_cast<uInt>(count);
  while (z.avail_out > 0) {
    if (z.avail_in == 0 && !refill()) break;
    if (ended_) {
      // Only another gzip member may follow a finished stream; anything else means the data ran short.
      if (z.next_in[0] != 0x1f || (z.avail_in > 1 && z.next_in[1] != 0x8b)) break;
      inflateReset(&z);
      ended_ = false;
    }
    const int ret = inflate(&z, Z_NO_FLUSH);
    if (ret == Z_STREAM_END) {
      ended_ = true;
      continue;
    }
    if (ret == Z_BUF_ERROR && z.avail_in == 0) continue;
    if (ret != Z_OK) {
      throwVolumeError(path_, std::string("corrupt gzip data: ") + (z.msg ? z.msg : "inflate failed"));
    }
  }
  return count - z.avail_out;
}

void GzipByteReader::read(std::byte* dst, std::size_t count) {
  if (count > expected_ - produced_) throw VolumeError("internal error: gzip read past the expected size");
  while (count > 0) {
    const std::size_t part = std::min(count, kMaxInflateCall);
    const std::size_t got = inflateInto(dst, part);
    produced_ += got;
    if (got < part) {
      throwVolumeError(path_, "gzip data is truncated: it decodes to " + std::to_string(produced_) +
                                  " bytes, expected " + std::to_string(expected_));
    }
    dst += part;
    count -= part;
  }
}

void GzipByteReader::skip(std::uint64_t count) {
  std::array<std::byte, 16 * 1024> scratch;
  while (count > 0) {
    const std::size_t part = static_cast<std::size_t>(std::min<std::uint64_t>(count, scratch.size()));
    read(scratch.data(), part);
    count -= part;
  }
}

void GzipByteReader::finish() {
  z_stream& z = stream_->z;
  std::array<unsigned char, 256> probe;
  for (;;) {
    if (z.avail_in == 0 && !refill()) {
      if (ended_) return;
      throwVolumeError(path_, "gzip data is truncated: the stream stops before its end marker");
    }
    if (ended_) {
      // Bytes after the last member are ignored unless they start another member, which must decode to nothing.
      if (z.next_in[0] != 0x1f || (z.avail_in > 1 && z.next_in[1] != 0x8b)) return;
      inflateReset(&z);
      ended_ = false;
    }
    z.next_out = probe.data();
    z.avail_out = static_cast<uInt>(probe.size());
    const int ret = inflate(&z, Z_NO_FLUSH);
    if (z.avail_out != probe.size()) {
      throwVolumeError(path_, "gzip data decodes to more than the expected " + std::to_string(expected_) + " bytes");
    }
    if (ret == Z_STREAM_END) {
      ended_ = true;
      continue;
    }
    if (ret == Z_BUF_ERROR && z.avail_in == 0) continue;
    if (ret != Z_OK) {
      throwVolumeError(path_, std::string("corrupt gzip data: ") + (z.msg ? z.msg : "inflate failed"));
    }
  }
}

}  // namespace unveil::detail

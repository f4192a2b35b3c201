// Private: a gzip/zlib inflater that never decodes more than the caller expects (guards against gzip bombs).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <istream>
#include <memory>
#include <vector>

#include "render/io/io_common.h"

namespace unveil::detail {

// Refuses a compressed stream of `compressedBytes` that claims to decode to `expectedBytes` when that is more than
// maxExpansionRatio times its size (or when bytes are expected from nothing). Loaders call it before they allocate;
// GzipByteReader calls it again before inflating.
void checkExpansion(const std::filesystem::path& path, std::uint64_t compressedBytes, std::uint64_t expectedBytes,
                    double maxExpansionRatio, const char* what = "gzip");

// Inflates the next `compressedBytes` bytes of `in` (gzip or zlib framing, detected from the header).
// Exactly `expectedBytes` decoded bytes must come out: fewer is "truncated", more is rejected as soon as the first
// extra byte appears, so a bomb costs at most one small scratch buffer. Before inflating anything, the claimed
// expansion expectedBytes / compressedBytes is checked against maxExpansionRatio.
class GzipByteReader final : public ByteReader {
 public:
  GzipByteReader(std::istream& in, std::filesystem::path path, std::uint64_t compressedBytes,
                 std::uint64_t expectedBytes, double maxExpansionRatio);
  ~GzipByteReader() override;
  GzipByteReader(const GzipByteReader&) = delete;
  GzipByteReader& operator=(const GzipByteReader&) = delete;

  void read(std::byte* dst, std::size_t count) override;
  void skip(std::uint64_t count) override;
  void finish() override;

 private:
  struct Stream;
  bool refill();
  // Inflates into dst until it is full; returns the bytes produced (fewer only when the input runs out).
  std::size_t inflateInto(std::byte* dst, std::size_t count);

  std::istream& in_;
  std::filesystem::path path_;
  std::uint64_t compressedLeft_;
  std::uint64_t expected_;
  std::uint64_t produced_ = 0;
  bool ended_ = false;
  std::vector<unsigned char> input_;
  std::unique_ptr<Stream> stream_;
};

}  // namespace unveil::detail

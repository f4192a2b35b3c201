// Helpers for the loader tests: scratch folders, whole-file reads and writes, gzip compression.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <source_location>
#include <string>
#include <vector>

#include "render/volume/volume.h"

namespace unveil::test {

// Runs `load` and checks that it throws VolumeError whose message holds every one of `needles`.
// Failures are reported at the caller's line.
template <typename Load>
void expectVolumeError(Load&& load, std::initializer_list<std::string> needles,
                       std::source_location where = std::source_location::current()) {
  const ::testing::ScopedTrace trace(where.file_name(), static_cast<int>(where.line()), "expectVolumeError");
  try {
    load();
    ADD_FAILURE() << "expected a VolumeError";
  } catch (const VolumeError& e) {
    const std::string message = e.what();
    for (const auto& needle : needles) {
      EXPECT_NE(message.find(needle), std::string::npos) << "message '" << message << "' lacks '" << needle << "'";
    }
  }
}

inline std::filesystem::path sharedData(const std::string& relative) {
  return std::filesystem::path(UNVEIL_SHARED_DATA_DIR) / relative;
}

// A fresh folder per test under the system temp dir, removed afterwards.
class ScratchDir {
 public:
  ScratchDir() {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string("unveil_io_") + (info ? info->name() : "test") + "_" +
                       std::to_string(::getpid()) + "_" + std::to_string(counter++);
    path_ = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

inline std::vector<std::uint8_t> readBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<std::uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

inline void writeBytes(const std::filesystem::path& path, const void* data, std::size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  ASSERT_TRUE(out.good()) << path;
}

inline void writeBytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  writeBytes(path, bytes.data(), bytes.size());
}

inline void writeText(const std::filesystem::path& path, const std::string& text) {
  writeBytes(path, text.data(), text.size());
}

// Gzip-frames `size` bytes produced by `fill(chunk, offset)`, one chunk at a time, so huge inputs
// (bomb tests) never exist in memory.
template <typename Fill>
std::vector<std::uint8_t> gzipStream(std::uint64_t size, Fill fill) {
  z_stream z{};
  EXPECT_EQ(deflateInit2(&z, 9, Z_DEFLATED, 15 + 16, 9, Z_DEFAULT_STRATEGY), Z_OK);
  std::vector<std::uint8_t> out;
  std::vector<std::uint8_t> chunk(1 << 20), buffer(1 << 16);
  std::uint64_t done = 0;
  int flush = Z_NO_FLUSH;
  do {
    const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(chunk.size(), size - done));
    fill(chunk.data(), n, done);
    done += n;
    flush = done == size ? Z_FINISH : Z_NO_FLUSH;
    z.next_in = chunk.data();
    z.avail_in = static_cast<uInt>(n);
    do {
      z.next_out = buffer.data();
      z.avail_out = static_cast<uInt>(buffer.size());
      deflate(&z, flush);
      out.insert(out.end(), buffer.data(), buffer.data() + (buffer.size() - z.avail_out));
    } while (z.avail_out == 0);
  } while (flush != Z_FINISH);
  deflateEnd(&z);
  return out;
}

inline std::vector<std::uint8_t> gzipBytes(const std::vector<std::uint8_t>& data) {
  return gzipStream(data.size(), [&](std::uint8_t* dst, std::size_t n, std::uint64_t offset) {
    std::copy(data.begin() + static_cast<std::ptrdiff_t>(offset),
              data.begin() + static_cast<std::ptrdiff_t>(offset + n), dst);
  });
}

inline std::vector<std::uint8_t> gzipZeros(std::uint64_t size) {
  return gzipStream(size, [](std::uint8_t* dst, std::size_t n, std::uint64_t) { std::fill(dst, dst + n, 0); });
}

}  // namespace unveil::test

// Streaming SHA-256 of scan files (libsodium), one buffer at a time.
#include "session/scan_content.h"

#include <sodium.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <stdexcept>

namespace unveil::session {

namespace {

constexpr std::size_t kReadBytes = 1 << 20;

std::string hex(const std::array<unsigned char, crypto_hash_sha256_BYTES>& digest) {
  std::string out(digest.size() * 2 + 1, '\0');
  sodium_bin2hex(out.data(), out.size(), digest.data(), digest.size());
  out.pop_back();
  return out;
}

std::string fileSha256(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + file.filename().string() + " to hash it");
  crypto_hash_sha256_state state;
  crypto_hash_sha256_init(&state);
  std::vector<char> buffer(kReadBytes);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const auto n = in.gcount();
    if (n > 0) crypto_hash_sha256_update(&state, reinterpret_cast<const unsigned char*>(buffer.data()),
                                         static_cast<unsigned long long>(n));
  }
  if (in.bad()) throw std::runtime_error("reading " + file.filename().string() + " failed while hashing it");
  std::array<unsigned char, crypto_hash_sha256_BYTES> digest{};
  crypto_hash_sha256_final(&state, digest.data());
  return hex(digest);
}

}  // namespace

std::string scanContentSha256(const std::vector<std::filesystem::path>& files) {
  if (sodium_init() < 0) throw std::runtime_error("libsodium could not be initialised");
  if (files.empty()) throw std::runtime_error("a scan without files has no content to hash");
  if (files.size() == 1) return fileSha256(files.front());
  std::vector<std::string> digests;
  digests.reserve(files.size());
  for (const auto& file : files) digests.push_back(fileSha256(file));
  std::sort(digests.begin(), digests.end());
  std::string list;
  for (const std::string& d : digests) list += d + "\n";
  std::array<unsigned char, crypto_hash_sha256_BYTES> digest{};
  crypto_hash_sha256(digest.data(), reinterpret_cast<const unsigned char*>(list.data()), list.size());
  return hex(digest);
}

}  // namespace unveil::session

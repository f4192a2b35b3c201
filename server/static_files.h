// Static files of the web client, confined to one directory, with their content types.
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>

namespace unveil::server {

std::string_view contentTypeFor(const std::filesystem::path& path);

class StaticFiles {
 public:
  static constexpr std::size_t kMaxFileBytes = 64u << 20;
  enum class Result { kFound, kNotFound, kForbidden };
  struct File {
    std::string body;
    std::string contentType;
  };

  // root may be empty or missing: then only the placeholder page at "/" exists.
  explicit StaticFiles(std::filesystem::path root);

  // target: the request target (path and optional query). Percent-escapes are decoded; "..", NUL and backslashes
  // are refused, and so is anything whose real path (links followed) is outside the root.
  Result lookup(std::string_view target, File& out) const;
  const std::filesystem::path& root() const { return root_; }

 private:
  std::filesystem::path root_;  // canonical, or empty
};

// Decodes %XX escapes; false for a malformed escape.
bool percentDecode(std::string_view in, std::string& out);

}  // namespace unveil::server

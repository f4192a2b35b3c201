// Path resolution for the web client's files, and the placeholder page shown until a client is installed.
#include "server/static_files.h"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <vector>

namespace unveil::server {

namespace fs = std::filesystem;

namespace {

constexpr const char* kPlaceholderPage = R"(<!doctype html>
<html lang="en">
<head><meta charset="utf-8"><title>unveil</title></head>
<body>
<h1>unveil</h1>
<p>The volume rendering server is running. No web client is installed in its web directory.</p>
<ul>
<li><a href="/api/v1/health">/api/v1/health</a></li>
<li><a href="/api/v1/volumes">/api/v1/volumes</a></li>
<li><a href="/api/v1/openapi.json">/api/v1/openapi.json</a></li>
</ul>
<p>Sessions connect to <code>ws://HOST:PORT/api/v1/session</code>; see PROTOCOL.md.</p>
</body>
</html>
)";

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

bool readFile(const fs::path& path, std::string& out) {
  std::error_code error;
  const auto size = fs::file_size(path, error);
  if (error || size > StaticFiles::kMaxFileBytes) return false;
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream text;
  text << in.rdbuf();
  out = text.str();
  return true;
}

}  // namespace

bool percentDecode(std::string_view in, std::string& out) {
  out.clear();
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i] != '%') {
      out.push_back(in[i]);
      continue;
    }
    if (i + 2 >= in.size()) return false;
    const int hi = hexValue(in[i + 1]);
    const int lo = hexValue(in[i + 2]);
    if (hi < 0 || lo < 0) return false;
    out.push_back(static_cast<char>(hi * 16 + lo));
    i += 2;
  }
  return true;
}

std::string_view contentTypeFor(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const std::vector<std::pair<std::string_view, std::string_view>> types{
      {".html", "text/html; charset=utf-8"},
      {".htm", "text/html; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".json", "application/json"},
      {".map", "application/json"},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"},
      {".gif", "image/gif"},
      {".ico", "image/x-icon"},
      {".webp", "image/webp"},
      {".wasm", "application/wasm"},
      {".txt", "text/plain; charset=utf-8"},
      {".md", "text/markdown; charset=utf-8"},
      {".woff", "font/woff"},
      {".woff2", "font/woff2"},
  };
  for (const auto& [e, type] : types) {
    if (e == ext) return type;
  }
  return "application/octet-stream";
}

StaticFiles::StaticFiles(fs::path root) {
  std::error_code error;
  if (!root.empty() && fs::is_directory(root, error)) root_ = fs::canonical(root, error);
  if (error) root_.clear();
}

StaticFiles::Result StaticFiles::lookup(std::string_view target, File& out) const {
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  std::string decoded;
  if (path.empty() || path.front() != '/' || !percentDecode(path, decoded)) return Result::kNotFound;
  if (decoded.find('\0') != std::string::npos || decoded.find('\\') != std::string::npos) return Result::kForbidden;
  // Segment by segment: ".." anywhere is refused outright rather than normalised away.
  fs::path relative;
  std::size_t start = 1;
  while (start <= decoded.size()) {
    const std::size_t end = std::min(decoded.find('/', start), decoded.size());
    const std::string segment = decoded.substr(start, end - start);
    if (segment == "..") return Result::kForbidden;
    if (!segment.empty() && segment != ".") relative /= segment;
    start = end + 1;
  }

  const bool isRoot = relative.empty();
  if (root_.empty()) {
    if (!isRoot) return Result::kNotFound;
    out = {kPlaceholderPage, "text/html; charset=utf-8"};
    return Result::kFound;
  }
  std::error_code error;
  fs::path full = fs::weakly_canonical(root_ / relative, error);
  if (error) return Result::kNotFound;
  const auto [rootEnd, fullPos] = std::mismatch(root_.begin(), root_.end(), full.begin(), full.end());
  if (rootEnd != root_.end()) return Result::kForbidden;
  if (fs::is_directory(full, error)) full /= "index.html";
  if (!fs::is_regular_file(full, error)) {
    if (isRoot) {
      out = {kPlaceholderPage, "text/html; charset=utf-8"};
      return Result::kFound;
    }
    return Result::kNotFound;
  }
  // index.html may itself be a link out of the root.
  const fs::path real = fs::canonical(full, error);
  if (error) return Result::kNotFound;
  const auto [rootEnd2, realPos] = std::mismatch(root_.begin(), root_.end(), real.begin(), real.end());
  if (rootEnd2 != root_.end()) return Result::kForbidden;
  if (!readFile(real, out.body)) return Result::kNotFound;
  out.contentType = std::string(contentTypeFor(real));
  return Result::kFound;
}

}  // namespace unveil::server

// Shared helpers for server tests: a small server configuration, temporary folders, waiting on conditions.
#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <string>

#include "server/server_config.h"

namespace unveil::server::testing {

// Volume files are decoded by the built `unveil decode` (the test executable cannot play it).
ServerLimits testLimits();

// Demo of 48^3 voxels, ephemeral port, two I/O threads, short timeouts, copies of scans screened again (the tests
// upload one small scan many times); fast on a 2-core machine.
ServerConfig smallServerConfig();

// A fresh folder under the test artefacts, removed with the object.
class TempDir {
 public:
  explicit TempDir(const std::string& name);
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// A minimal attached NRRD volume (uint8, n^3, a ramp) for loading tests.
std::string makeNrrdBytes(int n);
void writeFile(const std::filesystem::path& path, const std::string& bytes);

// Polls pred until it holds or the timeout passes (for state owned by other threads without its own signal).
bool waitUntil(const std::function<bool()>& pred, std::chrono::milliseconds timeout);

// Where the demo bag's battery shows in the default view, as a fraction of the image size: a pick there hits.
inline constexpr double kBatteryX = 0.66;
inline constexpr double kBatteryY = 0.533;

}  // namespace unveil::server::testing

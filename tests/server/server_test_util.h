// Shared helpers for server tests: a small server configuration, temporary folders, files, request headers, tokens
// files, a raw socket to the server, waiting on conditions.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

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

// A screening server's configuration over `stateDir` (its store there, SQLite unless storeSpec names another, and
// the uploaded bags): no demo bag, users named by a proxy on loopback, the inbox listed and leases swept only when
// the test asks (scanInbox, sweep).
ServerConfig screeningServerConfig(const std::filesystem::path& stateDir, const std::string& storeSpec = {});

// A minimal attached NRRD volume (uint8, n^3, a ramp) for loading tests.
std::string makeNrrdBytes(int n);
void writeFile(const std::filesystem::path& path, const std::string& bytes);
// The file's bytes; empty when it cannot be read.
std::string readFile(const std::filesystem::path& path);

// Request headers, as httpRequest and WsClient take them.
using Headers = std::vector<std::pair<std::string, std::string>>;
// What a trusted proxy adds for its user (--auth proxy, and the screening servers of the tests).
Headers as(const std::string& user, const std::string& role);
// Authorization: Bearer TOKEN.
Headers bearer(const std::string& token);

// A token of a tokens file written by a test: the token itself, and who it signs in as what ("screener", ...).
struct TokenHolder {
  std::string token;
  std::string user;
  std::string role;
};
// Writes the tokens file of these holders (their Argon2id hashes) beside `file` and renames it into place, as
// `unveil token new` and editors that save safely do.
void writeTokensFile(const std::filesystem::path& file, const std::vector<TokenHolder>& holders);

// A TCP connection to a server on loopback that sends exactly the bytes it is given: a header announcing a body it
// never sends, a client that goes mid-request.
class RawConnection {
 public:
  explicit RawConnection(std::uint16_t port);
  ~RawConnection();
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;
  bool connected() const { return fd_ >= 0; }

  // Sends all of it, or as much as the peer takes before it closes.
  void send(const std::string& bytes);
  // Everything the server sends until its header is complete or the timeout passes; empty when nothing came.
  std::string readResponseHeader(std::chrono::milliseconds timeout);
  // Closes the connection now, as a client that went.
  void close();

 private:
  int fd_ = -1;
};

// Polls pred until it holds or the timeout passes (for state owned by other threads without its own signal).
bool waitUntil(const std::function<bool()>& pred, std::chrono::milliseconds timeout);

// Where the demo bag's battery shows in the default view, as a fraction of the image size: a pick there hits.
inline constexpr double kBatteryX = 0.66;
inline constexpr double kBatteryY = 0.533;

}  // namespace unveil::server::testing

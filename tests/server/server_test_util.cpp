// Helpers shared by the server tests.
#include "server_test_util.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <iterator>
#include <random>
#include <thread>

#include <nlohmann/json.hpp>

#include "server/access_guard.h"
#include "session/access.h"

namespace unveil::server::testing {

ServerLimits testLimits() {
  ServerLimits limits;
  limits.decode.executable = UNVEIL_EXECUTABLE;
  return limits;
}

ServerConfig smallServerConfig() {
  ServerConfig config;
  config.limits = testLimits();
  config.port = 0;
  config.ioThreads = 2;
  config.backends.cpuThreads = 2;
  config.demoSize = 48;
  config.limits.maxConcurrentRestRequests = 4;
  config.limits.handshakeTimeout = std::chrono::seconds(5);
  config.limits.writeStallTimeout = std::chrono::seconds(5);
  config.timing.lensOpenDuration = std::chrono::milliseconds(300);
  config.timing.lensCloseDuration = std::chrono::milliseconds(150);
  config.timing.stillDelay = std::chrono::milliseconds(60);
  // Most tests upload one small scan many times; those of copies refused (tests/server/operations_test.cpp) turn it
  // off.
  config.screening.allowCopies = true;
  return config;
}

TempDir::TempDir(const std::string& name) {
  std::random_device random;
  path_ = std::filesystem::path(UNVEIL_TEST_OUTPUT_DIR) / ("server-" + name + "-" + std::to_string(random()));
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ignored;
  std::filesystem::remove_all(path_, ignored);
}

std::string makeNrrdBytes(int n) {
  std::string text = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: " + std::to_string(n) + " " + std::to_string(n) +
                     " " + std::to_string(n) + "\nspacings: 2 2 2\nencoding: raw\n\n";
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) text.push_back(static_cast<char>((x * 255) / std::max(1, n - 1)));
    }
  }
  return text;
}

ServerConfig screeningServerConfig(const std::filesystem::path& stateDir, const std::string& storeSpec) {
  ServerConfig c = smallServerConfig();
  c.demoSize = 0;
  c.access.mode = AuthMode::kProxy;
  c.access.trustedProxies = {parseNetwork("127.0.0.0/8")};
  c.screening.storeSpec = storeSpec.empty() ? "sqlite:" + (stateDir / "screening.db").string() : storeSpec;
  c.screening.uploadDir = stateDir / "bags";
  c.screening.inboxPoll = std::chrono::hours(1);
  c.screening.sweepInterval = std::chrono::hours(1);
  return c;
}

void writeFile(const std::filesystem::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

std::string readFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

Headers as(const std::string& user, const std::string& role) {
  return {{"X-Forwarded-User", user}, {"X-Forwarded-Role", role}};
}

Headers bearer(const std::string& token) { return {{"Authorization", "Bearer " + token}}; }

void writeTokensFile(const std::filesystem::path& file, const std::vector<TokenHolder>& holders) {
  nlohmann::json entries = nlohmann::json::array();
  for (const TokenHolder& h : holders) {
    entries.push_back(nlohmann::json{{"id", session::tokenId(h.token)}, {"user", h.user}, {"role", h.role},
                                     {"hash", session::hashToken(h.token)}});
  }
  const std::filesystem::path temporary = file.string() + ".new";
  writeFile(temporary, nlohmann::json{{"tokens", entries}}.dump());
  std::filesystem::rename(temporary, file);
}

RawConnection::RawConnection(std::uint16_t port) {
  fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) close();
}

RawConnection::~RawConnection() { close(); }

void RawConnection::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

void RawConnection::send(const std::string& bytes) {
  std::size_t sent = 0;
  while (fd_ >= 0 && sent < bytes.size()) {
    const ssize_t n = ::send(fd_, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return;
    sent += static_cast<std::size_t>(n);
  }
}

std::string RawConnection::readResponseHeader(std::chrono::milliseconds timeout) {
  std::string in;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (fd_ >= 0 && in.find("\r\n\r\n") == std::string::npos) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
    char buffer[4096];
    const ssize_t n = ::recv(fd_, buffer, sizeof buffer, 0);
    if (n <= 0) break;
    in.append(buffer, static_cast<std::size_t>(n));
  }
  return in;
}

bool waitUntil(const std::function<bool()>& pred, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!pred()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

}  // namespace unveil::server::testing

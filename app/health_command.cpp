// `unveil health`: asks a running server for /api/v1/health, exit 0 when it answers 200 with status "ok".
#include <fcntl.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"

namespace unveil {

namespace {

constexpr const char* kHealthHelp = R"(usage: unveil health [--host ADDR] [--port N] [--timeout-ms N]

Asks a running `unveil serve` for GET /api/v1/health and prints the answer. Exit status 0 when the server answers
200 with "status": "ok", 1 when it does not (or cannot be reached in time), 2 on bad options. Container health
checks use it, so images need no HTTP client.

  --host ADDR          server address (default 127.0.0.1)
  --port N             server port (default $UNVEIL_PORT when set, else 8080)
  --timeout-ms N       give up after this long, connecting and reading included (default 3000)
)";

constexpr const char* kHealthPath = "/api/v1/health";
constexpr int kDefaultPort = 8080;
constexpr int kDefaultTimeoutMs = 3000;
constexpr int kMaxTimeoutMs = 600'000;
// The health answer is a few hundred bytes; anything far larger is not this server.
constexpr std::size_t kMaxResponseBytes = 64 * 1024;

using Clock = std::chrono::steady_clock;

class HealthError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Closes the socket on every path out.
class Socket {
 public:
  explicit Socket(int fd) : fd_(fd) {}
  ~Socket() {
    if (fd_ >= 0) ::close(fd_);
  }
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;
  int fd() const { return fd_; }

 private:
  int fd_;
};

int millisecondsLeft(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  return left > 0 ? static_cast<int>(left) : 0;
}

// Waits for `events` on fd until the deadline; false when the time ran out.
bool waitFor(int fd, short events, Clock::time_point deadline) {
  for (;;) {
    pollfd p{fd, events, 0};
    const int timeoutMs = millisecondsLeft(deadline);
    if (timeoutMs == 0) return false;
    const int n = ::poll(&p, 1, timeoutMs);
    if (n > 0) return true;
    if (n == 0) return false;
    if (errno != EINTR) throw HealthError(std::string("poll: ") + std::strerror(errno));
  }
}

// A non-blocking socket connected to one of the host's addresses, or an error naming the last failure.
int connectTo(const std::string& host, int port, Clock::time_point deadline) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int rc = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &found); rc != 0) {
    throw HealthError("cannot resolve " + host + ": " + ::gai_strerror(rc));
  }
  std::string lastError = "no address";
  int connected = -1;
  for (addrinfo* a = found; a != nullptr && connected < 0; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) {
      lastError = std::strerror(errno);
      continue;
    }
    int rc = ::connect(fd, a->ai_addr, a->ai_addrlen);
    if (rc != 0 && errno == EINPROGRESS) {
      if (!waitFor(fd, POLLOUT, deadline)) {
        ::close(fd);
        lastError = "timed out connecting";
        break;
      }
      int soError = 0;
      socklen_t length = sizeof soError;
      ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &soError, &length);
      rc = soError == 0 ? 0 : -1;
      errno = soError;
    }
    if (rc == 0) {
      connected = fd;
    } else {
      lastError = std::strerror(errno);
      ::close(fd);
    }
  }
  ::freeaddrinfo(found);
  if (connected < 0) throw HealthError("cannot connect to " + host + ":" + service + ": " + lastError);
  return connected;
}

void sendAll(int fd, const std::string& data, Clock::time_point deadline) {
  std::size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n > 0) {
      sent += static_cast<std::size_t>(n);
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
      if (!waitFor(fd, POLLOUT, deadline)) throw HealthError("timed out sending the request");
    } else {
      throw HealthError(std::string("send: ") + std::strerror(errno));
    }
  }
}

// Value of the Content-Length header in `head`, or -1 when there is none.
long long contentLength(const std::string& head) {
  std::string lower = head;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  const std::string key = "\r\ncontent-length:";
  const std::size_t at = lower.find(key);
  if (at == std::string::npos) return -1;
  return std::strtoll(lower.c_str() + at + key.size(), nullptr, 10);
}

// Reads until the peer closes or, when the head names a Content-Length, until the body is complete.
std::string receiveResponse(int fd, Clock::time_point deadline) {
  std::string response;
  char buffer[4096];
  for (;;) {
    const std::size_t headEnd = response.find("\r\n\r\n");
    if (headEnd != std::string::npos) {
      const long long length = contentLength(response.substr(0, headEnd + 2));
      if (length >= 0 && response.size() >= headEnd + 4 + static_cast<std::size_t>(length)) return response;
    }
    const ssize_t n = ::recv(fd, buffer, sizeof buffer, 0);
    if (n > 0) {
      response.append(buffer, static_cast<std::size_t>(n));
      if (response.size() > kMaxResponseBytes) throw HealthError("the answer is larger than 64 KiB");
    } else if (n == 0) {
      return response;
    } else if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
      if (!waitFor(fd, POLLIN, deadline)) throw HealthError("timed out waiting for the answer");
    } else {
      throw HealthError(std::string("recv: ") + std::strerror(errno));
    }
  }
}

// The body when the answer is 200 with status "ok"; an error saying what was wrong otherwise.
std::string checkResponse(const std::string& response) {
  const std::size_t lineEnd = response.find("\r\n");
  const std::size_t headEnd = response.find("\r\n\r\n");
  if (lineEnd == std::string::npos || headEnd == std::string::npos || !response.starts_with("HTTP/")) {
    throw HealthError("the answer is not HTTP");
  }
  const std::string statusLine = response.substr(0, lineEnd);
  const std::size_t space = statusLine.find(' ');
  const int code = space == std::string::npos ? 0 : std::atoi(statusLine.c_str() + space + 1);
  const std::string body = response.substr(headEnd + 4);
  if (code != 200) throw HealthError("the server answered " + statusLine.substr(space + 1) + ": " + body);
  const nlohmann::json health = nlohmann::json::parse(body, nullptr, false);
  if (health.is_discarded() || !health.is_object()) throw HealthError("the answer is not a JSON object: " + body);
  const auto status = health.find("status");
  if (status == health.end() || !status->is_string() || *status != "ok") {
    throw HealthError("the server is not ok: " + body);
  }
  return body;
}

}  // namespace

int runHealthCommand(int argc, char** argv) {
  std::string host = "127.0.0.1";
  int port = kDefaultPort;
  int timeoutMs = kDefaultTimeoutMs;
  try {
    for (int i = 2; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::fputs(kHealthHelp, stdout);
        return 0;
      }
    }
    if (const char* env = std::getenv("UNVEIL_PORT"); env != nullptr && *env != '\0') {
      char* end = nullptr;
      const long value = std::strtol(env, &end, 10);
      if (*end != '\0' || value < 1 || value > 65535) throw UsageError("UNVEIL_PORT must be a port in [1, 65535]");
      port = static_cast<int>(value);
    }
    const CliArgs args(argc, argv, 2, {{"--host", 1}, {"--port", 1}, {"--timeout-ms", 1}}, {});
    host = args.get("--host").value_or(host);
    if (host.empty()) throw UsageError("--host must not be empty");
    port = args.getInt("--port", port, 1, 65535);
    timeoutMs = args.getInt("--timeout-ms", timeoutMs, 1, kMaxTimeoutMs);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kHealthHelp);
    return 2;
  }

  const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeoutMs);
  try {
    const Socket socket(connectTo(host, port, deadline));
    const bool v6 = host.find(':') != std::string::npos;
    const std::string hostHeader = (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
    sendAll(socket.fd(),
            std::string("GET ") + kHealthPath + " HTTP/1.1\r\nHost: " + hostHeader +
                "\r\nAccept: application/json\r\nConnection: close\r\n\r\n",
            deadline);
    const std::string body = checkResponse(receiveResponse(socket.fd(), deadline));
    std::printf("%s\n", body.c_str());
    return 0;
  } catch (const HealthError& e) {
    std::fprintf(stderr, "unveil: health: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

// `unveil health` against a loopback listener that answers as told: ok, not ok, silent, absent.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "app/commands.h"

namespace unveil {
namespace {

// Accepts one connection on 127.0.0.1, records the request head, sends `response` in two writes (or nothing).
class OneShotServer {
 public:
  explicit OneShotServer(std::string response, bool answer = true) : response_(std::move(response)) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
    EXPECT_EQ(::listen(fd_, 1), 0);
    socklen_t length = sizeof address;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&address), &length);
    port_ = ntohs(address.sin_port);
    thread_ = std::thread([this, answer] {
      const int client = ::accept(fd_, nullptr, nullptr);
      if (client < 0) return;
      char buffer[1024];
      while (request_.find("\r\n\r\n") == std::string::npos) {
        const ssize_t n = ::recv(client, buffer, sizeof buffer, 0);
        if (n <= 0) break;
        request_.append(buffer, static_cast<std::size_t>(n));
      }
      if (answer) {
        const std::size_t half = response_.size() / 2;
        ::send(client, response_.data(), half, MSG_NOSIGNAL);
        ::send(client, response_.data() + half, response_.size() - half, MSG_NOSIGNAL);
      } else {
        // Silent: hold the connection until the client gives up and closes it.
        while (::recv(client, buffer, sizeof buffer, 0) > 0) {
        }
      }
      ::close(client);
    });
  }
  ~OneShotServer() { finish(); }
  int port() const { return port_; }
  // Waits for the exchange to end and returns the request head the client sent.
  const std::string& finish() {
    if (thread_.joinable()) thread_.join();
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    return request_;
  }

 private:
  std::string response_;
  std::string request_;
  int fd_ = -1;
  int port_ = 0;
  std::thread thread_;
};

std::string httpResponse(const std::string& statusLine, const std::string& body) {
  return "HTTP/1.1 " + statusLine + "\r\nContent-Type: application/json\r\nContent-Length: " +
         std::to_string(body.size()) + "\r\n\r\n" + body;
}

int runHealth(std::vector<std::string> args) {
  args.insert(args.begin(), {"unveil", "health"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return runHealthCommand(static_cast<int>(argv.size()), argv.data());
}

TEST(HealthCommand, OkServerGivesZeroAndTheRequestIsAGetOfTheHealthPath) {
  OneShotServer server(httpResponse("200 OK", R"({"status": "ok", "backend": "cpu"})"));
  EXPECT_EQ(runHealth({"--port", std::to_string(server.port()), "--timeout-ms", "5000"}), 0);
  const std::string& request = server.finish();
  EXPECT_TRUE(request.starts_with("GET /api/v1/health HTTP/1.1\r\n")) << request;
  EXPECT_NE(request.find("\r\nHost: 127.0.0.1:" + std::to_string(server.port()) + "\r\n"), std::string::npos)
      << request;
}

TEST(HealthCommand, PortComesFromUnveilPortWhenNotGiven) {
  OneShotServer server(httpResponse("200 OK", R"({"status": "ok"})"));
  ::setenv("UNVEIL_PORT", std::to_string(server.port()).c_str(), 1);
  const int rc = runHealth({"--timeout-ms", "5000"});
  ::unsetenv("UNVEIL_PORT");
  EXPECT_EQ(rc, 0);
}

TEST(HealthCommand, ErrorStatusGivesOne) {
  OneShotServer server(httpResponse("503 Service Unavailable", R"({"error": {"code": "busy"}})"));
  EXPECT_EQ(runHealth({"--port", std::to_string(server.port()), "--timeout-ms", "5000"}), 1);
}

TEST(HealthCommand, OkCodeWithoutStatusOkGivesOne) {
  for (const std::string body : {R"({"status": "starting"})", "not json", R"(["ok"])", ""}) {
    OneShotServer server(httpResponse("200 OK", body));
    EXPECT_EQ(runHealth({"--port", std::to_string(server.port()), "--timeout-ms", "5000"}), 1) << body;
  }
}

TEST(HealthCommand, NotHttpGivesOne) {
  OneShotServer server("SSH-2.0-OpenSSH_9.2\r\n\r\n");
  EXPECT_EQ(runHealth({"--port", std::to_string(server.port()), "--timeout-ms", "5000"}), 1);
}

TEST(HealthCommand, SilentServerGivesOneWhenTheTimeRunsOut) {
  OneShotServer server("", false);
  EXPECT_EQ(runHealth({"--port", std::to_string(server.port()), "--timeout-ms", "200"}), 1);
}

TEST(HealthCommand, NothingListeningGivesOne) {
  int port = 0;
  {
    // A port that was just free: bound, never listened on, closed.
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
    socklen_t length = sizeof address;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length);
    port = ntohs(address.sin_port);
    ::close(fd);
  }
  EXPECT_EQ(runHealth({"--port", std::to_string(port), "--timeout-ms", "2000"}), 1);
}

TEST(HealthCommand, BadOptionsGiveTwo) {
  EXPECT_EQ(runHealth({"--port", "70000"}), 2);
  EXPECT_EQ(runHealth({"--port", "http"}), 2);
  EXPECT_EQ(runHealth({"--timeout-ms", "0"}), 2);
  EXPECT_EQ(runHealth({"--host", ""}), 2);
  EXPECT_EQ(runHealth({"--url", "http://127.0.0.1/"}), 2);
  ::setenv("UNVEIL_PORT", "eighty", 1);
  EXPECT_EQ(runHealth({}), 2);
  ::unsetenv("UNVEIL_PORT");
}

}  // namespace
}  // namespace unveil

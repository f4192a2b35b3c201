// Loopback clients for integration tests: a WebSocket client that collects messages on its own thread (tests wait
// on them with timeouts) and a blocking HTTP helper.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/session_messages.h"

namespace unveil::server::testing {

struct HttpResult {
  unsigned status = 0;
  std::string body;
  std::string contentType;
  std::string header(const std::string& name) const;
  std::vector<std::pair<std::string, std::string>> headers;
};

// One request on a fresh connection. Throws on connection errors.
HttpResult httpRequest(std::uint16_t port, const std::string& method, const std::string& target,
                       const std::string& body = {}, const std::string& contentType = "application/json",
                       const std::vector<std::pair<std::string, std::string>>& extraHeaders = {});

struct WsMessage {
  bool binary = false;
  std::string text;
  std::vector<std::uint8_t> bytes;
  nlohmann::json json() const { return nlohmann::json::parse(text); }
  protocol::FrameHeader header() const { return protocol::decodeFrameHeader(bytes); }
};

class WsClient {
 public:
  struct Options {
    std::string target = "/api/v1/session";
    int receiveBufferBytes = 0;  // SO_RCVBUF before connecting; 0: default
    std::string host = "127.0.0.1";                            // the Host header
    std::vector<std::pair<std::string, std::string>> headers;  // Origin, Cookie, Authorization...
  };
  // The status the server answers an upgrade with (101 when it accepts), without keeping the session.
  static unsigned upgradeStatus(std::uint16_t port, const Options& options);
  // Connects and completes the handshake; throws on failure.
  explicit WsClient(std::uint16_t port);
  WsClient(std::uint16_t port, Options options);
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  void send(const std::string& text);
  void sendJson(const nlohmann::json& json) { send(json.dump()); }
  void sendBinary(std::vector<std::uint8_t> bytes);

  // The next message, or none within the timeout (or after the connection closed).
  std::optional<WsMessage> next(std::chrono::milliseconds timeout);
  // Skips messages until a text message of the type arrives.
  std::optional<nlohmann::json> nextOfType(const std::string& type, std::chrono::milliseconds timeout);
  // Skips text messages until a frame arrives.
  std::optional<WsMessage> nextFrame(std::chrono::milliseconds timeout);
  // Waits for the connection to end; the close code and reason when the server sent a close frame.
  bool waitClosed(std::chrono::milliseconds timeout);
  int closeCode() const;
  std::string closeReason() const;

  // While paused the client reads nothing, as a client that stopped reading.
  void pauseReading();
  void resumeReading();

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace unveil::server::testing

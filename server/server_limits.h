// Every limit the server enforces, each a named setting with its default (PROTOCOL.md documents them).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>

#include "protocol/limits.h"

namespace unveil::server {

struct ServerLimits {
  static constexpr std::size_t kDefaultMaxHttpHeaderBytes = 16 * 1024;
  static constexpr std::uint64_t kDefaultMaxUploadBytes = 512ull << 20;
  static constexpr int kDefaultMaxSessions = 64;
  static constexpr int kDefaultMaxCommandsPerSecond = 200;
  static constexpr int kDefaultMaxConcurrentRestRequests = 8;
  static constexpr std::size_t kDefaultMaxQueuedTextMessages = 64;

  // Message sizes, JSON nesting depth (64), image sizes, coordinate ranges.
  protocol::ProtocolLimits protocol;
  // Request line and headers of one HTTP request; beyond it: 431.
  std::size_t maxHttpHeaderBytes = kDefaultMaxHttpHeaderBytes;
  // A raw volume upload (POST /api/v1/volumes with a binary body); beyond it: 413.
  std::uint64_t maxUploadBytes = kDefaultMaxUploadBytes;
  // Open WebSocket sessions; an upgrade beyond it is answered 503.
  int maxSessions = kDefaultMaxSessions;
  // Commands one session may send per second (far above what a person produces); beyond it: error, then close.
  int maxCommandsPerSecond = kDefaultMaxCommandsPerSecond;
  // REST requests that render, pick or load at once; beyond it: 503.
  int maxConcurrentRestRequests = kDefaultMaxConcurrentRestRequests;
  // Text replies waiting for a client that does not read; beyond it the session is closed.
  std::size_t maxQueuedTextMessages = kDefaultMaxQueuedTextMessages;

  // The WebSocket opening handshake, from the upgrade request to the 101 answer.
  std::chrono::milliseconds handshakeTimeout{10'000};
  // A session from which nothing (not even a pong) arrives for this long is closed; pings go out before.
  std::chrono::milliseconds idleTimeout{60'000};
  // Reading one HTTP request (headers and JSON body), and keep-alive between requests.
  std::chrono::milliseconds httpRequestTimeout{30'000};
  // Reading an upload body.
  std::chrono::milliseconds uploadTimeout{300'000};
  // A write to a client that does not complete within this time closes the connection.
  std::chrono::milliseconds writeStallTimeout{10'000};
  // SO_SNDBUF for session sockets; 0 keeps the system's default. Bounds the kernel's share of a slow client.
  int socketSendBufferBytes = 0;
};

// How sessions pace their frames.
struct SessionTiming {
  // After input stops, one full-quality frame follows after this delay.
  std::chrono::milliseconds stillDelay{150};
  std::chrono::milliseconds lensOpenDuration{800};
  std::chrono::milliseconds lensCloseDuration{400};
  double maxAnimationFps = 60.0;
  // While input continues, the lens's automatic standoff and field of view are searched again at most this often
  // (the search runs on the CPU, on the render worker); the still frame always gets fresh values.
  std::chrono::milliseconds lensResolveInterval{250};
  // Stats replies, sent only while a session is active.
  std::chrono::milliseconds statsInterval{1000};
};

}  // namespace unveil::server

// Every limit the server enforces, each a named setting with its default (PROTOCOL.md documents them).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>

#include "session/service_limits.h"

namespace unveil::server {

// The service's own limits (protocol, uploads, concurrent REST work) and the transport's.
struct ServerLimits : session::ServiceLimits {
  static constexpr std::size_t kDefaultMaxHttpHeaderBytes = 16 * 1024;
  static constexpr int kDefaultMaxSessions = 64;
  static constexpr int kDefaultMaxCommandsPerSecond = 200;
  static constexpr std::size_t kDefaultMaxQueuedTextMessages = 64;

  // Request line and headers of one HTTP request; beyond it: 431.
  std::size_t maxHttpHeaderBytes = kDefaultMaxHttpHeaderBytes;
  // Open WebSocket sessions; an upgrade beyond it is answered 503.
  int maxSessions = kDefaultMaxSessions;
  // Of them, for one client (a signed-in user, else an address); beyond it: 429.
  int maxSessionsPerClient = 16;
  // REST requests that render, pick or load waiting or running for one client; beyond it: 429 with Retry-After.
  int maxRestQueuedPerClient = 4;
  // Commands one session may send per second (far above what a person produces); beyond it: error, then close.
  int maxCommandsPerSecond = kDefaultMaxCommandsPerSecond;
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
  // TCP_NOTSENT_LOWAT for session sockets: the kernel takes a session's frames only while less than this is still
  // unsent (0: no bound). A client that stops reading then holds the session's write at once, so that no more
  // frames are rendered for it, while a reading client's frames in flight are not counted and its rate is kept.
  int socketUnsentLimitBytes = 128 * 1024;
};

}  // namespace unveil::server

// One WebSocket session's transport: reads commands into its SessionRunner (session/), and writes replies and
// frames with one write in flight and one pending frame slot (a newer frame replaces a waiting one).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <boost/asio/steady_timer.hpp>
#include <boost/asio/any_io_executor.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <boost/beast/websocket/stream.hpp>

#include "protocol/screening_messages.h"
#include "server/http_types.h"
#include "server/server_context.h"
#include "session/client_quota.h"
#include "session/access.h"
#include "session/render_service.h"
#include "session/screening_session.h"
#include "session/session_hub.h"
#include "session/session_runner.h"

namespace unveil::server {

// Stream: boost::beast::tcp_stream, or an ssl_stream over one.
template <class Stream>
class WebSocketSession final : public session::RenderClient,
                               public session::HubMember,
                               public std::enable_shared_from_this<WebSocketSession<Stream>> {
 public:
  // The caller reserved a slot in the hub; the session gives it back when it ends. `identity` is who opened it;
  // `clientShare` its client's share of the sessions, held as long as the session lives.
  WebSocketSession(Stream&& stream, ServerContext& context, session::Identity identity,
                   session::ClientQuota::Ticket clientShare);
  ~WebSocketSession() override;

  // Answers the upgrade request and starts reading.
  void run(HttpRequest request);

  void volumeRemoved(const std::string& volumeId) override;
  void shutdown() override;
  // Opened with that token: closes with 1008 "token revoked"; a command that arrives from then on is not acted upon.
  bool tokenRevoked(const std::string& tokenId) override;
  // Opened with that login's cookie: closes with 1008 "signed out", as tokenRevoked does. At the login's expiry
  // the session closes by itself, with 1008 "login expired".
  bool loginEnded(const std::string& loginDigest) override;
  void runOnWorker(session::WorkerContext& context) override;

 private:
  struct Outgoing {
    std::shared_ptr<const std::vector<std::uint8_t>> frame;  // binary, or
    std::string text;
  };

  void onAccept(boost::beast::error_code ec);
  void doRead();
  void onRead(boost::beast::error_code ec, std::size_t bytes);
  void handleText(std::string text);
  // bag.next and bag.decide, admitted by screening_: the store's work runs on the REST pool, the reply comes back
  // on the strand.
  void runBagCommand(session::ScreeningSession::Admission admitted);
  bool takeCommandToken(session::Clock::time_point now);
  void queueText(std::string text);
  void requestRender();
  void deliver(session::SessionDelivery delivery, std::uint64_t step);
  void doWrite();
  void onWrite(boost::beast::error_code ec, std::size_t bytes, bool wasFrame);
  void requestClose(boost::beast::websocket::close_code code, const std::string& reason);
  void armWake(session::Clock::time_point at);
  void armStats();
  // While the session holds a bag, its lease is renewed (ScreeningSession::renewalInterval).
  void armLeaseRenewal();
  // A session opened with a login's cookie closes when the login expires (LoginRef::expires).
  void armLoginExpiry();
  void abort(const char* why);
  void finish(boost::beast::error_code ec);
  std::uint64_t queuedBytes() const;

  ServerContext& context_;
  boost::beast::websocket::stream<Stream> ws_;
  session::Identity identity_;
  session::ClientQuota::Ticket clientShare_;
  // The socket's strand (accepted sockets get one each); timers and posts use it too.
  boost::asio::any_io_executor strand_;
  boost::asio::steady_timer wakeTimer_;
  boost::asio::steady_timer statsTimer_;
  boost::asio::steady_timer stallTimer_;
  boost::asio::steady_timer leaseTimer_;
  boost::asio::steady_timer loginTimer_;
  session::SessionRunner runner_;
  std::uint64_t sessionId_;

  boost::beast::flat_buffer readBuffer_;
  std::size_t messageBytes_ = 0;
  double commandTokens_ = 0.0;
  session::Clock::time_point tokensAt_{};

  std::deque<std::string> texts_;
  std::optional<std::string> pendingState_;
  std::shared_ptr<const std::vector<std::uint8_t>> pendingFrame_;
  Outgoing inFlight_;
  bool writing_ = false;
  bool renderWanted_ = false;
  bool closeRequested_ = false;
  bool closeStarted_ = false;
  boost::beast::websocket::close_reason closeReason_;
  std::optional<session::Clock::time_point> wakeAt_;

  std::atomic<bool> closed_{false};
  bool hubSlotHeld_ = true;
  bool accepted_ = false;
  bool aborted_ = false;
  std::uint64_t framesSent_ = 0;
  std::uint64_t framesDropped_ = 0;
  std::uint64_t commandsReceived_ = 0;
  std::uint64_t statsFrames_ = 0;
  std::uint64_t statsCommands_ = 0;
  double renderMsSum_ = 0.0;
  std::uint64_t framesRendered_ = 0;
  // The bag this session holds, its lease and the order of its bag commands (touched on the strand only, but for
  // the store's work on the REST pool).
  session::ScreeningSession screening_;
  std::atomic<std::uint64_t> stepsStarted_{0};  // counted on the workers
  std::uint64_t stepsDelivered_ = 0;            // the newest step delivered (strand)
};

}  // namespace unveil::server

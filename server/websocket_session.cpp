// The WebSocket transport of a session: reads (always one pending, so Beast's idle timeout can fire), the write
// queue with its stall deadline, and the hand-over of work to the render service and of results back.
#include "server/websocket_session.h"

#include <algorithm>
#include <cstring>

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <spdlog/spdlog.h>

#include "protocol/json_guard.h"
#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"
#include "session/screening_service.h"
#include "session/screening_terms.h"

namespace unveil::server {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace ec = protocol::error_code;

namespace {

// Reading in chunks lets the session notice an oversized message early and close with its own reason.
constexpr std::size_t kReadChunkBytes = 16 * 1024;
// Close reasons are limited to 123 bytes by RFC 6455.
constexpr std::size_t kMaxCloseReasonBytes = 123;
// The 1008 closes of a session whose sign-in ended (PROTOCOL.md 5.1): clients stop reconnecting on them.
constexpr const char* kTokenRevoked = "token revoked";
constexpr const char* kSignedOut = "signed out";
constexpr const char* kLoginExpired = "login expired";

std::atomic<std::uint64_t> nextSessionId{1};

bool isQuietClose(const beast::error_code& e) {
  return e == websocket::error::closed || e == net::error::operation_aborted || e == net::error::eof ||
         e == net::error::connection_reset || e == beast::error::timeout || e == net::error::broken_pipe;
}

}  // namespace

template <class Stream>
WebSocketSession<Stream>::WebSocketSession(Stream&& stream, ServerContext& context, session::Identity identity,
                                           session::ClientQuota::Ticket clientShare)
    : context_(context),
      ws_(std::move(stream)),
      identity_(std::move(identity)),
      clientShare_(std::move(clientShare)),
      strand_(ws_.get_executor()),
      wakeTimer_(strand_),
      statsTimer_(strand_),
      stallTimer_(strand_),
      leaseTimer_(strand_),
      loginTimer_(strand_),
      runner_(context.volumes, context.render, context.metrics, context.limits.protocol, context.timing,
              context.limits.sessionFrame,
              [this](const std::string& volumeId) { return context_.services.maySee(identity_, volumeId); }),
      sessionId_(nextSessionId++),
      screening_(context.screening, identity_) {
  runner_.controller().useCandidates(context.services.candidates());
  screening_.useCandidates(context.services.candidates());
}

template <class Stream>
WebSocketSession<Stream>::~WebSocketSession() {
  // The client's share goes first: once the server counts one session fewer, that client may open another.
  clientShare_ = session::ClientQuota::Ticket{};
  if (hubSlotHeld_) context_.sessions.release(this);
}

template <class Stream>
void WebSocketSession<Stream>::run(HttpRequest request) {
  const ServerLimits& limits = context_.limits;
  beast::get_lowest_layer(ws_).expires_never();
  auto& socket = beast::get_lowest_layer(ws_).socket();
  if (limits.socketSendBufferBytes > 0) {
    beast::error_code ignored;
    socket.set_option(net::socket_base::send_buffer_size(limits.socketSendBufferBytes), ignored);
  }
  if (limits.socketUnsentLimitBytes > 0) {
    // Asio names no such option. A refusal (a system without it) leaves the session as it would be without.
    const int bytes = limits.socketUnsentLimitBytes;
    ::setsockopt(socket.native_handle(), IPPROTO_TCP, TCP_NOTSENT_LOWAT, &bytes, sizeof bytes);
  }
  websocket::stream_base::timeout timeouts;
  timeouts.handshake_timeout = limits.handshakeTimeout;
  timeouts.idle_timeout = limits.idleTimeout;
  timeouts.keep_alive_pings = true;
  ws_.set_option(timeouts);
  websocket::permessage_deflate deflate;
  deflate.server_enable = false;
  deflate.client_enable = false;
  ws_.set_option(deflate);
  ws_.set_option(websocket::stream_base::decorator(
      [](websocket::response_type& res) { res.set(http::field::server, "unveil/" UNVEIL_VERSION); }));
  // A backstop only: onRead closes with a reason well before this.
  ws_.read_message_max(limits.protocol.maxCommandBytes + 2 * kReadChunkBytes);
  ws_.auto_fragment(false);
  context_.sessions.attach(this->shared_from_this());
  ws_.async_accept(request, beast::bind_front_handler(&WebSocketSession<Stream>::onAccept, this->shared_from_this()));
}

template <class Stream>
void WebSocketSession<Stream>::onAccept(beast::error_code e) {
  if (e) {
    spdlog::info("session {}: handshake failed: {}", sessionId_, e.message());
    finish(e);
    return;
  }
  accepted_ = true;
  context_.metrics.sessionsOpened++;
  // Revoked or signed out between the upgrade's sign-in and the hub's attach, where the revocation or the sign-out
  // looked for its sessions.
  if (!context_.access.stillSignedIn(identity_)) {
    requestClose(websocket::close_code::policy_error, kTokenRevoked);
    doRead();
    return;
  }
  if (identity_.login && !context_.access.loginHeld(*identity_.login)) {
    requestClose(websocket::close_code::policy_error,
                 identity_.login->expires <= session::LoginSessions::Clock::now() ? kLoginExpired : kSignedOut);
    doRead();
    return;
  }
  armLoginExpiry();
  beast::error_code ignored;
  const auto remote = beast::get_lowest_layer(ws_).socket().remote_endpoint(ignored);
  spdlog::info("session {}: opened by {} ({}) from {}:{}", sessionId_, identity_.user, session::roleName(identity_.role),
               remote.address().to_string(), remote.port());
  tokensAt_ = session::Clock::now();
  commandTokens_ = context_.limits.maxCommandsPerSecond;

  protocol::HelloMessage hello;
  hello.server = "unveil " UNVEIL_VERSION;
  hello.maxCommandBytes = context_.limits.protocol.maxCommandBytes;
  hello.maxCommandsPerSecond = context_.limits.maxCommandsPerSecond;
  hello.maxWidth = context_.limits.protocol.maxImageWidth;
  hello.maxHeight = context_.limits.protocol.maxImageHeight;
  // Only what the caller may open: a screener sees the served volumes and the bag they hold, never another
  // screener's bag nor the queued ones loaded ahead (Services::maySee, the gate of every volume route).
  for (const auto& volume : context_.volumes.list()) {
    if (context_.services.maySee(identity_, volume->id)) hello.volumes.push_back(volume->id);
  }
  queueText(protocol::toJson(hello).dump());
  doWrite();
  armStats();
  doRead();
}

template <class Stream>
void WebSocketSession<Stream>::doRead() {
  ws_.async_read_some(readBuffer_.prepare(kReadChunkBytes),
                      beast::bind_front_handler(&WebSocketSession<Stream>::onRead, this->shared_from_this()));
}

template <class Stream>
void WebSocketSession<Stream>::onRead(beast::error_code e, std::size_t bytes) {
  if (e) {
    finish(e);
    return;
  }
  if (closeRequested_) {
    // Draining until the close handshake ends; nothing more is acted upon.
    readBuffer_.clear();
    doRead();
    return;
  }
  readBuffer_.commit(bytes);
  messageBytes_ += bytes;
  const std::size_t limit = context_.limits.protocol.maxCommandBytes;
  if (messageBytes_ > limit) {
    context_.metrics.oversizeCloses++;
    spdlog::info("session {}: message over {} bytes, closing", sessionId_, limit);
    readBuffer_.clear();
    requestClose(websocket::close_code::too_big, "message exceeds the limit of " + std::to_string(limit) + " bytes");
    doRead();
    return;
  }
  if (ws_.is_message_done()) {
    const bool text = ws_.got_text();
    std::string message = beast::buffers_to_string(readBuffer_.data());
    readBuffer_.clear();
    messageBytes_ = 0;
    if (text) {
      handleText(std::move(message));
    } else {
      context_.metrics.commandErrors++;
      queueText(protocol::errorMessageJson(
                    protocol::ProtocolError(ec::kUnsupportedMessage,
                                            "binary messages are not commands; send JSON text messages"),
                    std::nullopt)
                    .dump());
      doWrite();
    }
  }
  doRead();
}

template <class Stream>
bool WebSocketSession<Stream>::takeCommandToken(session::Clock::time_point now) {
  const double rate = context_.limits.maxCommandsPerSecond;
  const double elapsed = std::chrono::duration<double>(now - tokensAt_).count();
  tokensAt_ = now;
  commandTokens_ = std::min(rate, commandTokens_ + elapsed * rate);
  if (commandTokens_ < 1.0) return false;
  commandTokens_ -= 1.0;
  return true;
}

template <class Stream>
void WebSocketSession<Stream>::handleText(std::string text) {
  const auto now = session::Clock::now();
  ++commandsReceived_;
  context_.metrics.commands++;
  if (!takeCommandToken(now)) {
    context_.metrics.rateLimitCloses++;
    const std::string reason =
        "more than " + std::to_string(context_.limits.maxCommandsPerSecond) + " commands per second";
    spdlog::info("session {}: {}, closing", sessionId_, reason);
    queueText(protocol::errorMessageJson(protocol::ProtocolError(ec::kRateLimited, reason), std::nullopt).dump());
    requestClose(websocket::close_code::policy_error, reason);
    return;
  }
  const protocol::ProtocolLimits& limits = context_.limits.protocol;
  nlohmann::json json;
  try {
    json = protocol::parseJsonLimited(text, limits, limits.maxCommandBytes);
  } catch (const protocol::ProtocolError& error) {
    context_.metrics.commandErrors++;
    queueText(protocol::errorMessageJson(error, std::nullopt).dump());
    doWrite();
    return;
  }
  try {
    if (auto bagCommand = protocol::parseBagCommand(json)) {
      const session::ViewProgress view{runner_.controller().hasQueuedInput(), stepsStarted_.load(), stepsDelivered_};
      session::ScreeningSession::Admission admission = screening_.admit(std::move(*bagCommand), view);
      using Kind = session::ScreeningSession::Admission::Kind;
      if (admission.kind == Kind::kDeferred) {
        if (admission.stepWanted) requestRender();
      } else if (admission.kind == Kind::kRun) {
        runBagCommand(std::move(admission));
      } else {
        context_.metrics.commandErrors++;
        queueText(std::move(admission.errorText));
        doWrite();
      }
      return;
    }
    protocol::SessionCommand command = protocol::parseSessionCommand(json, limits);
    if (auto refused = screening_.refuseView(command)) {
      context_.metrics.commandErrors++;
      queueText(std::move(*refused));
      doWrite();
      return;
    }
    runner_.controller().enqueue(std::move(command), now);
  } catch (const protocol::ProtocolError& error) {
    context_.metrics.commandErrors++;
    queueText(protocol::errorMessageJson(error, protocol::peekCommandId(json)).dump());
    doWrite();
    return;
  }
  requestRender();
}

template <class Stream>
void WebSocketSession<Stream>::runBagCommand(session::ScreeningSession::Admission admitted) {
  if (context_.restQueued.fetch_add(1) >= context_.maxRestQueued) {
    context_.restQueued.fetch_sub(1);
    context_.metrics.commandErrors++;
    queueText(screening_.refuseAdmitted(admitted, ec::kBusy, "too many requests waiting; retry shortly"));
    doWrite();
    return;
  }
  net::post(context_.restPool, [self = this->shared_from_this(), admitted = std::move(admitted)]() {
    session::ScreeningSession::Outcome outcome = self->screening_.execute(admitted);
    self->context_.restQueued.fetch_sub(1);
    net::post(self->strand_, [self, outcome = std::move(outcome)]() mutable {
      self->screening_.complete(outcome);
      if (outcome.taken) self->armLeaseRenewal();
      if (outcome.released) self->leaseTimer_.cancel();
      if (outcome.error) self->context_.metrics.commandErrors++;
      self->queueText(std::move(outcome.replyText));
      self->doWrite();
    });
  });
}

template <class Stream>
void WebSocketSession<Stream>::queueText(std::string text) {
  if (aborted_) return;
  if (texts_.size() >= context_.limits.maxQueuedTextMessages) {
    // Replies pile up only when the client stops reading; it gets no more of them.
    abort("too many replies waiting for a client that does not read");
    return;
  }
  texts_.push_back(std::move(text));
}

template <class Stream>
void WebSocketSession<Stream>::requestRender() {
  if (closed_ || closeRequested_) return;
  if (pendingFrame_) {
    // Newest wins: the next step runs once the waiting frame is on its way, and shows the state of then.
    renderWanted_ = true;
    return;
  }
  renderWanted_ = false;
  context_.render.schedule(this->shared_from_this());
}

template <class Stream>
void WebSocketSession<Stream>::runOnWorker(session::WorkerContext& worker) {
  if (closed_) return;
  const std::uint64_t step = ++stepsStarted_;
  session::SessionDelivery delivery = runner_.runOnWorker(worker, *this);
  const bool runAgain = delivery.runAgain;
  // Posted before the next step is scheduled: deliveries reach the strand in the order of their steps.
  net::post(strand_, [self = this->shared_from_this(), delivery = std::move(delivery), step]() mutable {
    self->deliver(std::move(delivery), step);
  });
  if (runAgain) context_.render.schedule(this->shared_from_this());
}

template <class Stream>
void WebSocketSession<Stream>::deliver(session::SessionDelivery delivery, std::uint64_t step) {
  // Records of a session on a bag go to the audit writer even when the client has gone.
  screening_.record(std::move(delivery.audit));
  if (closed_ || closeRequested_) return;
  for (auto& reply : delivery.replies) queueText(std::move(reply));
  stepsDelivered_ = std::max(stepsDelivered_, step);
  // Counted before a deferred decision runs: the frame of the step it waited for was shown first.
  if (delivery.frame) {
    screening_.frameDelivered(delivery.frameVolume, delivery.frameLensOpen, session::screeningNowMs());
  }
  if (auto admitted = screening_.stepDelivered(step, runner_.controller().hasQueuedInput())) {
    if (admitted->kind == session::ScreeningSession::Admission::Kind::kRun) {
      runBagCommand(std::move(*admitted));
    } else {
      context_.metrics.commandErrors++;
      queueText(std::move(admitted->errorText));
    }
  }
  if (delivery.state) pendingState_ = std::move(delivery.state);
  if (delivery.frame) {
    ++framesRendered_;
    renderMsSum_ += delivery.renderMs;
    if (pendingFrame_) {
      ++framesDropped_;
      context_.metrics.droppedFrames++;
    }
    pendingFrame_ = std::move(delivery.frame);
  }
  context_.metrics.notePending(pendingFrame_ ? 1 : 0, queuedBytes());
  if (delivery.wakeAt) armWake(*delivery.wakeAt);
  doWrite();
}

template <class Stream>
std::uint64_t WebSocketSession<Stream>::queuedBytes() const {
  std::uint64_t bytes = pendingFrame_ ? pendingFrame_->size() : 0;
  for (const auto& text : texts_) bytes += text.size();
  if (pendingState_) bytes += pendingState_->size();
  return bytes;
}

template <class Stream>
void WebSocketSession<Stream>::doWrite() {
  if (writing_ || closed_ || !accepted_) return;
  bool wasFrame = false;
  if (!texts_.empty()) {
    inFlight_ = {nullptr, std::move(texts_.front())};
    texts_.pop_front();
  } else if (pendingState_ && !closeRequested_) {
    inFlight_ = {nullptr, std::move(*pendingState_)};
    pendingState_.reset();
  } else if (pendingFrame_ && !closeRequested_) {
    inFlight_ = {std::move(pendingFrame_), {}};
    pendingFrame_.reset();
    wasFrame = true;
  } else if (closeRequested_ && !closeStarted_) {
    closeStarted_ = true;
    writing_ = true;
    stallTimer_.expires_after(context_.limits.writeStallTimeout);
    stallTimer_.async_wait([self = this->shared_from_this()](beast::error_code e) {
      if (!e) self->abort("the close handshake did not complete in time");
    });
    ws_.async_close(closeReason_, [self = this->shared_from_this()](beast::error_code e) {
      self->writing_ = false;
      self->stallTimer_.cancel();
      if (e) self->finish(e);
    });
    return;
  } else {
    return;
  }
  writing_ = true;
  stallTimer_.expires_after(context_.limits.writeStallTimeout);
  stallTimer_.async_wait([self = this->shared_from_this()](beast::error_code e) {
    if (!e) {
      self->context_.metrics.writeStallCloses++;
      self->abort("a write did not complete within the write-stall timeout");
    }
  });
  auto handler = [self = this->shared_from_this(), wasFrame](beast::error_code e, std::size_t bytes) {
    self->onWrite(e, bytes, wasFrame);
  };
  if (wasFrame) {
    ws_.binary(true);
    ws_.async_write(net::buffer(*inFlight_.frame), std::move(handler));
  } else {
    ws_.text(true);
    ws_.async_write(net::buffer(inFlight_.text), std::move(handler));
  }
  // The slot is free again: a step that was held back may run now.
  if (wasFrame && renderWanted_) requestRender();
}

template <class Stream>
void WebSocketSession<Stream>::onWrite(beast::error_code e, std::size_t bytes, bool wasFrame) {
  writing_ = false;
  stallTimer_.cancel();
  inFlight_ = {};
  if (e) {
    finish(e);
    return;
  }
  context_.metrics.bytesSent += bytes;
  if (wasFrame) ++framesSent_;
  doWrite();
}

template <class Stream>
void WebSocketSession<Stream>::requestClose(websocket::close_code code, const std::string& reason) {
  if (closeRequested_ || closed_) return;
  closeRequested_ = true;
  closeReason_ = websocket::close_reason(code, reason.substr(0, kMaxCloseReasonBytes));
  pendingFrame_.reset();
  pendingState_.reset();
  wakeTimer_.cancel();
  doWrite();
}

template <class Stream>
void WebSocketSession<Stream>::armWake(session::Clock::time_point at) {
  if (wakeAt_ && *wakeAt_ <= at && *wakeAt_ > session::Clock::now()) return;  // an earlier wake is already set
  wakeAt_ = at;
  wakeTimer_.expires_at(at);
  wakeTimer_.async_wait([self = this->shared_from_this()](beast::error_code e) {
    if (e) return;
    self->wakeAt_.reset();
    self->requestRender();
  });
}

template <class Stream>
void WebSocketSession<Stream>::armLoginExpiry() {
  if (!identity_.login) return;
  loginTimer_.expires_at(identity_.login->expires);
  loginTimer_.async_wait([self = this->shared_from_this()](beast::error_code e) {
    if (e || self->closed_) return;
    spdlog::info("session {}: its login expired, closing", self->sessionId_);
    self->requestClose(websocket::close_code::policy_error, kLoginExpired);
  });
}

template <class Stream>
void WebSocketSession<Stream>::armLeaseRenewal() {
  if (!screening_.held()) return;
  leaseTimer_.expires_after(screening_.renewalInterval());
  leaseTimer_.async_wait([self = this->shared_from_this()](beast::error_code e) {
    if (e || self->closed_ || self->closeRequested_ || !self->screening_.held()) return;
    // A bag command in flight may change what is held: the renewal waits for the next turn.
    if (self->screening_.commandRunning()) return self->armLeaseRenewal();
    const session::HeldBag held = *self->screening_.held();
    net::post(self->context_.restPool, [self, held]() {
      session::ScreeningSession::Renewal renewal = self->screening_.renew(held);
      if (renewal.failure) {
        spdlog::warn("session {}: renewing the lease of bag {}: {}", self->sessionId_, held.id, *renewal.failure);
      }
      net::post(self->strand_, [self, held, renewal = std::move(renewal)]() mutable {
        switch (self->screening_.completeRenewal(held, renewal)) {
          case session::ScreeningSession::AfterRenewal::kRenewAgain:
            self->armLeaseRenewal();
            break;
          case session::ScreeningSession::AfterRenewal::kLost:
            // Taken back (expired while the store was away, or released by a supervisor): the client is told.
            self->queueText(std::move(*renewal.lostText));
            self->doWrite();
            break;
          case session::ScreeningSession::AfterRenewal::kNothing:
            break;
        }
      });
    });
  });
}

template <class Stream>
void WebSocketSession<Stream>::armStats() {
  statsTimer_.expires_after(context_.timing.statsInterval);
  statsTimer_.async_wait([self = this->shared_from_this()](beast::error_code e) {
    if (e || self->closed_ || self->closeRequested_) return;
    // Quiet sessions send nothing.
    if (self->framesSent_ != self->statsFrames_ || self->commandsReceived_ != self->statsCommands_) {
      const double seconds = std::chrono::duration<double>(self->context_.timing.statsInterval).count();
      protocol::StatsMessage stats;
      stats.fps = static_cast<double>(self->framesSent_ - self->statsFrames_) / seconds;
      stats.frames = self->framesSent_;
      stats.dropped = self->framesDropped_;
      stats.commands = self->commandsReceived_;
      stats.renderMsAverage =
          self->framesRendered_ ? self->renderMsSum_ / static_cast<double>(self->framesRendered_) : 0.0;
      self->statsFrames_ = self->framesSent_;
      self->statsCommands_ = self->commandsReceived_;
      // Stats are the first thing to give up for a client that falls behind.
      if (self->texts_.size() < self->context_.limits.maxQueuedTextMessages / 2) {
        self->queueText(protocol::toJson(stats).dump());
        self->doWrite();
      }
    }
    self->armStats();
  });
}

template <class Stream>
void WebSocketSession<Stream>::volumeRemoved(const std::string& volumeId) {
  runner_.controller().volumeRemoved(volumeId);
  net::post(strand_, [self = this->shared_from_this()] {
    // The removal must reach the controller even while a frame waits; the next step handles it.
    if (self->pendingFrame_) {
      self->renderWanted_ = true;
    } else {
      self->requestRender();
    }
  });
}

template <class Stream>
void WebSocketSession<Stream>::shutdown() {
  net::post(strand_, [self = this->shared_from_this()] {
    if (!self->accepted_) {
      self->abort("server shutting down");
      return;
    }
    self->requestClose(websocket::close_code::going_away, "server shutting down");
  });
}

template <class Stream>
bool WebSocketSession<Stream>::tokenRevoked(const std::string& tokenId) {
  // identity_ never changes after construction: read here on the caller's thread.
  if (identity_.tokenId.empty() || identity_.tokenId != tokenId) return false;
  net::post(strand_, [self = this->shared_from_this()] {
    spdlog::info("session {}: its token was revoked, closing", self->sessionId_);
    if (!self->accepted_) {
      self->abort(kTokenRevoked);
      return;
    }
    self->requestClose(websocket::close_code::policy_error, kTokenRevoked);
  });
  return true;
}

template <class Stream>
bool WebSocketSession<Stream>::loginEnded(const std::string& loginDigest) {
  // identity_ never changes after construction: read here on the caller's thread.
  if (!identity_.login || identity_.login->digest != loginDigest) return false;
  net::post(strand_, [self = this->shared_from_this()] {
    spdlog::info("session {}: its login was signed out, closing", self->sessionId_);
    if (!self->accepted_) {
      self->abort(kSignedOut);
      return;
    }
    self->requestClose(websocket::close_code::policy_error, kSignedOut);
  });
  return true;
}

template <class Stream>
void WebSocketSession<Stream>::abort(const char* why) {
  if (closed_ || aborted_) return;
  aborted_ = true;
  spdlog::info("session {}: closing the connection: {}", sessionId_, why);
  beast::get_lowest_layer(ws_).close();
}

template <class Stream>
void WebSocketSession<Stream>::finish(beast::error_code e) {
  if (closed_.exchange(true)) return;
  context_.render.releaseSession(*this);
  wakeTimer_.cancel();
  statsTimer_.cancel();
  stallTimer_.cancel();
  leaseTimer_.cancel();
  loginTimer_.cancel();
  if (e && !isQuietClose(e)) spdlog::info("session {}: {}", sessionId_, e.message());
  spdlog::info("session {}: closed ({} frames, {} dropped, {} commands)", sessionId_, framesSent_, framesDropped_,
               commandsReceived_);
  if (hubSlotHeld_) {
    hubSlotHeld_ = false;
    context_.sessions.release(this);
  }
  beast::error_code ignored;
  beast::get_lowest_layer(ws_).socket().close(ignored);
}

template class WebSocketSession<boost::beast::tcp_stream>;
template class WebSocketSession<boost::beast::ssl_stream<boost::beast::tcp_stream>>;

}  // namespace unveil::server

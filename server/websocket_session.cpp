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
      runner_(context.volumes, context.render, context.metrics, context.limits.protocol, context.timing,
              context.limits.sessionFrame,
              [this](const std::string& volumeId) { return context_.services.maySee(identity_, volumeId); }),
      sessionId_(nextSessionId++) {}

template <class Stream>
WebSocketSession<Stream>::~WebSocketSession() {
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
      const bool queued = runner_.controller().hasQueuedInput();
      const std::uint64_t started = stepsStarted_.load();
      if ((queued || started > stepsDelivered_) && !deferredBagCommand_ && !bagCommandRunning_) {
        deferredBagCommand_ = std::move(*bagCommand);
        // Queued commands go into the next step; commands already taken are in the step under way.
        deferredUntilStep_ = queued ? started + 1 : started;
        stepsSinceDeferred_ = 0;
        if (queued) requestRender();
        return;
      }
      handleBagCommand(std::move(*bagCommand));
      return;
    }
    runner_.controller().enqueue(protocol::parseSessionCommand(json, limits), now);
  } catch (const protocol::ProtocolError& error) {
    context_.metrics.commandErrors++;
    queueText(protocol::errorMessageJson(error, protocol::peekCommandId(json)).dump());
    doWrite();
    return;
  }
  requestRender();
}

template <class Stream>
void WebSocketSession<Stream>::handleBagCommand(protocol::BagCommand command) {
  const auto fail = [this, &command](std::string_view code, const std::string& message) {
    context_.metrics.commandErrors++;
    queueText(protocol::errorMessageJson(protocol::ProtocolError(code, message), command.id).dump());
    doWrite();
  };
  session::ScreeningService* screening = context_.screening;
  if (screening == nullptr) return fail("store_unavailable", "this server runs without a screening store");
  // One at a time per session, so that a decision never overtakes the claim it belongs to.
  if (bagCommandRunning_ || deferredBagCommand_) return fail(ec::kBusy, "the previous bag command is still running");
  auto* decide = std::get_if<protocol::DecisionRequest>(&command.body);
  if (decide != nullptr) {
    if (!heldBag_) return fail("lease_lost", "this session holds no bag; take one with bag.next");
    decide->leaseToken = heldBag_->token;
  }
  if (context_.restQueued.fetch_add(1) >= context_.maxRestQueued) {
    context_.restQueued.fetch_sub(1);
    return fail(ec::kBusy, "too many requests waiting; retry shortly");
  }
  bagCommandRunning_ = true;
  const std::int64_t bagId = heldBag_ ? heldBag_->id : 0;
  net::post(context_.restPool, [self = this->shared_from_this(), screening, command = std::move(command), bagId]() {
    nlohmann::json reply;
    std::optional<HeldBag> held;
    bool released = false;
    try {
      if (const auto* next = std::get_if<protocol::NextBagRequest>(&command.body)) {
        nlohmann::json out = protocol::toJson(screening->nextBag(self->identity_, *next));
        if (!out["bag"].is_null()) held = HeldBag{out["bag"]["id"].template get<std::int64_t>(), out["lease"]["token"]};
        reply = nlohmann::json{{"type", "bag"}, {"id", command.id}, {"bag", out["bag"]}, {"queues", out["queues"]}};
        if (held) {
          reply["volume"] = out["volume"];
          reply["leaseExpiresMs"] = out["lease"]["expiresMs"];
          reply["resumed"] = out["resumed"];
        }
      } else {
        nlohmann::json out = protocol::toJson(screening->decide(bagId, self->identity_, std::get<protocol::DecisionRequest>(command.body)));
        if (out.contains("tip")) {
          // A projected threat, scored: the bag stays this session's, to be screened again without it.
          reply = nlohmann::json{{"type", "decided"}, {"id", command.id}, {"tip", out["tip"]}, {"rescreen", true},
                                 {"bag", out["bag"]}, {"leaseExpiresMs", out["leaseExpiresMs"]}};
        } else {
          reply = nlohmann::json{{"type", "decided"}, {"id", command.id}, {"decision", out["decision"]}, {"bag", out["bag"]}};
          released = true;
        }
      }
    } catch (const session::ApiError& e) {
      reply = protocol::errorMessageJson(e.error(), command.id);
    } catch (const std::exception& e) {
      reply = protocol::errorMessageJson(protocol::ProtocolError(ec::kInternal, e.what()), command.id);
    }
    self->context_.restQueued.fetch_sub(1);
    net::post(self->strand_, [self, reply = std::move(reply), held = std::move(held), released]() mutable {
      self->bagCommandRunning_ = false;
      if (held) {
        self->heldBag_ = std::move(held);
        self->armLeaseRenewal();
      }
      if (released) {
        self->heldBag_.reset();
        self->leaseTimer_.cancel();
      }
      if (reply["type"] == "error") self->context_.metrics.commandErrors++;
      self->queueText(reply.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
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
  if (context_.screening != nullptr) {
    for (auto& note : delivery.audit) {
      context_.screening->recordLater(identity_, note.bag, std::move(note.action), std::move(note.payload));
    }
  }
  if (closed_ || closeRequested_) return;
  for (auto& reply : delivery.replies) queueText(std::move(reply));
  stepsDelivered_ = std::max(stepsDelivered_, step);
  if (deferredBagCommand_ && step >= deferredUntilStep_ &&
      (!runner_.controller().hasQueuedInput() || ++stepsSinceDeferred_ >= kMaxStepsDeferred)) {
    protocol::BagCommand command = std::move(*deferredBagCommand_);
    deferredBagCommand_.reset();
    handleBagCommand(std::move(command));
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
void WebSocketSession<Stream>::armLeaseRenewal() {
  session::ScreeningService* screening = context_.screening;
  if (screening == nullptr || !heldBag_) return;
  leaseTimer_.expires_after(std::chrono::milliseconds(std::max<std::int64_t>(screening->settings().leaseMs / 3, 100)));
  leaseTimer_.async_wait([self = this->shared_from_this(), screening](beast::error_code e) {
    if (e || self->closed_ || self->closeRequested_ || !self->heldBag_) return;
    // A bag command in flight may change what is held: the renewal waits for the next turn.
    if (self->bagCommandRunning_) return self->armLeaseRenewal();
    const HeldBag held = *self->heldBag_;
    net::post(self->context_.restPool, [self, screening, held]() {
      std::optional<nlohmann::json> lost;
      try {
        screening->renewLease(held.id, self->identity_, held.token);
      } catch (const session::ApiError& error) {
        lost = protocol::errorMessageJson(error.error(), std::nullopt);
      } catch (const std::exception& error) {
        spdlog::warn("session {}: renewing the lease of bag {}: {}", self->sessionId_, held.id, error.what());
      }
      net::post(self->strand_, [self, held, lost = std::move(lost)]() {
        if (!self->heldBag_ || self->heldBag_->id != held.id || self->heldBag_->token != held.token) return;
        // A bag command that ran meanwhile (a decision) says what is held; this answer may predate it.
        if (self->bagCommandRunning_) return self->armLeaseRenewal();
        if (lost) {
          // Taken back (expired while the store was away, or released by a supervisor): the client is told.
          self->heldBag_.reset();
          self->queueText(lost->dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
          self->doWrite();
          return;
        }
        self->armLeaseRenewal();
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

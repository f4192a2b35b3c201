// HTTP connection handling: TLS handshake, limits and deadlines, 100-continue for uploads, Host/Origin screening and
// caller identification, off-thread heavy requests, upgrades.
#include "server/http_session.h"

#include <poll.h>

#include <algorithm>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/http/read.hpp>
#include <boost/beast/http/write.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket/rfc6455.hpp>
#include <spdlog/spdlog.h>

#include "protocol/json_guard.h"
#include "protocol/session_messages.h"
#include "server/websocket_session.h"

namespace unveil::server {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace ec = protocol::error_code;

namespace {

// Whether the peer of a connected socket has shut down its side (or the connection failed), without reading:
// a client that gave up on a long request.
bool peerHasClosed(int fd) {
  pollfd p{fd, static_cast<short>(POLLRDHUP), 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & (POLLRDHUP | POLLHUP | POLLERR)) != 0;
}

constexpr std::chrono::seconds kLingerTime{2};
constexpr std::size_t kDrainChunkBytes = 64 * 1024;
constexpr std::uint64_t kMaxLingerBytes = 64ull << 20;
// A request answered before its body: whatever the client still sends is drained only this far (the client that
// reads its answer while sending has it by then; one that does not is no one to spend reads on).
constexpr std::uint64_t kMaxLingerBytesBeforeBody = 1ull << 20;

std::string_view pathOf(const HttpRequest& request) {
  const std::string_view target(request.target().data(), request.target().size());
  return target.substr(0, target.find('?'));
}

bool isUpload(const HttpRequest& request) {
  if (request.method() != http::verb::post) return false;
  if (pathOf(request) != "/api/v1/volumes" && pathOf(request) != "/api/v1/bags") return false;
  const auto it = request.find(http::field::content_type);
  if (it == request.end()) return false;
  return std::string_view(it->value().data(), it->value().size()).starts_with("application/octet-stream");
}

}  // namespace

template <class Stream>
HttpSession<Stream>::HttpSession(Stream&& stream, ServerContext& context)
    : context_(context), stream_(std::move(stream)) {}

template <class Stream>
net::ip::address HttpSession<Stream>::peerAddress() {
  beast::error_code ignored;
  return beast::get_lowest_layer(stream_).socket().remote_endpoint(ignored).address();
}

template <class Stream>
void HttpSession<Stream>::run() {
  net::dispatch(stream_.get_executor(), [self = this->shared_from_this()] {
    if constexpr (kTls) {
      beast::get_lowest_layer(self->stream_).expires_after(self->context_.limits.handshakeTimeout);
      self->stream_.async_handshake(net::ssl::stream_base::server,
                                    beast::bind_front_handler(&HttpSession::onHandshake, self));
    } else {
      self->doRead();
    }
  });
}

template <class Stream>
void HttpSession<Stream>::onHandshake(beast::error_code e) {
  if (e) {
    // Clients that speak plain HTTP to the TLS port end here; there is nobody to answer in their language.
    spdlog::debug("TLS handshake failed: {}", e.message());
    beast::error_code ignored;
    beast::get_lowest_layer(stream_).socket().close(ignored);
    return;
  }
  doRead();
}

template <class Stream>
void HttpSession<Stream>::doRead() {
  parser_.emplace();
  identified_.reset();
  bodyReservation_.reset();
  headerSecretChecked_ = false;
  bodySecretChecked_ = false;
  parser_->header_limit(static_cast<std::uint32_t>(context_.limits.maxHttpHeaderBytes));
  // Beast checks a Content-Length against the limit while parsing the header, before the route is known: the
  // largest limit applies there, and the route's own limit once the header is in (onHeader).
  parser_->body_limit(std::max<std::uint64_t>(context_.limits.maxUploadBytes, context_.limits.protocol.maxRestBodyBytes));
  beast::get_lowest_layer(stream_).expires_after(context_.limits.httpRequestTimeout);
  http::async_read_header(stream_, buffer_, *parser_,
                          beast::bind_front_handler(&HttpSession::onHeader, this->shared_from_this()));
}

template <class Stream>
void HttpSession<Stream>::onHeader(beast::error_code e, std::size_t) {
  if (e == http::error::end_of_stream || e == beast::error::timeout || e == net::error::operation_aborted ||
      e == net::error::connection_reset || e == net::ssl::error::stream_truncated) {
    doClose();
    return;
  }
  if (e == http::error::body_limit) {
    sendErrorAndClose(413, ec::kTooLarge, "request body exceeds the largest accepted size");
    return;
  }
  if (e == http::error::header_limit) {
    sendErrorAndClose(431, ec::kTooLarge,
                      "request headers exceed " + std::to_string(context_.limits.maxHttpHeaderBytes) + " bytes");
    return;
  }
  if (e) {
    sendErrorAndClose(400, ec::kInvalidField, "malformed HTTP request: " + e.message());
    return;
  }
  const HttpRequest& request = parser_->get();
  // Host and Origin before anything is read or done for the request: a page of another site or a rebound DNS
  // name gets nothing from this server, its body included.
  if (auto refusal = context_.access.screen(request)) {
    linger_ = true;
    refusal->keep_alive(false);
    send(std::move(*refusal));
    return;
  }
  if (auto preflight = context_.access.preflight(request)) {
    answerBeforeBody(std::move(*preflight));
    return;
  }
  // Who is calling, from the header alone and before a byte of the body is read: a token never seen before is
  // verified on the sign-in pool, and the request waits for it without holding a thread.
  if (checkSecretFirst(&HttpSession::onIdentified)) return;
  onIdentified();
}

template <class Stream>
void HttpSession<Stream>::onIdentified() {
  const HttpRequest& request = parser_->get();
  identified_ = context_.access.identify(request, peerAddress());
  if (identified_->refusal) {
    answerBeforeBody(std::move(*identified_->refusal));
    return;
  }
  if (beast::websocket::is_upgrade(request)) {
    onRequest();
    return;
  }
  // A caller the route does not take is answered now: its body is never read, nor held in memory.
  if (auto refusal = Router::refuseBeforeBody(request, identified_->caller)) {
    answerBeforeBody(std::move(*refusal));
    return;
  }
  const bool upload = isUpload(request);
  const std::uint64_t limit = upload ? context_.limits.maxUploadBytes : context_.limits.protocol.maxRestBodyBytes;
  if (parser_->content_length() && *parser_->content_length() > limit) {
    sendErrorAndClose(413, ec::kTooLarge, "request body exceeds " + std::to_string(limit) + " bytes");
    return;
  }
  parser_->body_limit(limit);
  // The body is held in memory until the request is answered: its bytes (a chunked body: the route's limit) come
  // out of the volumes' budget before it is read.
  const std::uint64_t bodyBytes = parser_->content_length() ? *parser_->content_length() : (parser_->chunked() ? limit : 0);
  if (bodyBytes > 0) {
    bodyReservation_ = context_.services.reserveRequestBody(bodyBytes);
    if (!bodyReservation_) {
      context_.metrics.bodiesRefusedForMemory++;
      HttpResponse res = errorResponse(503, ec::kBusy,
                                       "no memory is left for a body of " + std::to_string(bodyBytes) +
                                           " bytes (--max-volume-memory); retry shortly",
                                       request.version(), false);
      res.set(http::field::retry_after, "1");
      answerBeforeBody(std::move(res));
      return;
    }
  }
  if (upload) beast::get_lowest_layer(stream_).expires_after(context_.limits.uploadTimeout);
  const auto expect = request.find(http::field::expect);
  if (!parser_->is_done() && expect != request.end() && beast::iequals(expect->value(), "100-continue")) {
    // Clients that ask (curl does for large bodies) wait for this before sending the body.
    continue_ = std::make_shared<http::response<http::empty_body>>(http::status::continue_, request.version());
    http::async_write(stream_, *continue_, [self = this->shared_from_this()](beast::error_code we, std::size_t) {
      self->continue_.reset();
      if (we) return self->doClose();
      self->readBody();
    });
    return;
  }
  readBody();
}

template <class Stream>
bool HttpSession<Stream>::checkSecretFirst(void (HttpSession::*next)()) {
  // Once per stage (header, then body): a token the check left unknown is not checked again in a loop.
  bool& checked = parser_->is_done() ? bodySecretChecked_ : headerSecretChecked_;
  if (checked || !context_.access.needsSecretCheck(parser_->get())) return false;
  checked = true;
  context_.access.checkSecret(parser_->get(), peerAddress(), [self = this->shared_from_this(), next](
                                                                 std::optional<HttpResponse> refusal) mutable {
    net::post(self->stream_.get_executor(), [self, next, refusal = std::move(refusal)]() mutable {
      if (refusal) {
        self->answerBeforeBody(std::move(*refusal));
      } else {
        ((*self).*next)();
      }
    });
  });
  return true;
}

template <class Stream>
void HttpSession<Stream>::answerBeforeBody(HttpResponse response) {
  bodyReservation_.reset();
  if (!parser_->is_done()) {
    // The body is never read: the connection cannot carry another request, and what the client still sends is
    // drained (into a fixed buffer, for a bounded time) so that it reads the answer.
    response.keep_alive(false);
    linger_ = true;
    answeredBeforeBody_ = true;
  }
  send(std::move(response));
}

template <class Stream>
void HttpSession<Stream>::readBody() {
  if (parser_->is_done()) {
    onRequest();
    return;
  }
  http::async_read(stream_, buffer_, *parser_,
                   beast::bind_front_handler(&HttpSession::onBody, this->shared_from_this()));
}

template <class Stream>
void HttpSession<Stream>::onBody(beast::error_code e, std::size_t) {
  if (e == http::error::body_limit) {
    const bool upload = isUpload(parser_->get());
    const std::uint64_t limit = upload ? context_.limits.maxUploadBytes : context_.limits.protocol.maxRestBodyBytes;
    sendErrorAndClose(413, ec::kTooLarge, "request body exceeds " + std::to_string(limit) + " bytes");
    return;
  }
  if (e) {
    doClose();
    return;
  }
  onRequest();
}

template <class Stream>
void HttpSession<Stream>::upgrade(HttpRequest request, Caller caller) {
  if (pathOf(request) != kSessionPath) {
    sendErrorAndClose(404, ec::kNotFound, "WebSocket sessions live at " + std::string(kSessionPath));
    return;
  }
  if (!caller.identity) {
    HttpResponse res = errorResponse(401, ec::kUnauthenticated,
                                     "sign in first: a Bearer token, the login cookie, or the proxy's user header",
                                     request.version(), false);
    res.set(http::field::www_authenticate, "Bearer realm=\"unveil\"");
    linger_ = true;
    send(std::move(res));
    return;
  }
  session::ClientQuota::Ticket share = context_.sessionQuota->tryTake(session::clientKey(&*caller.identity, caller.address));
  if (!share) {
    sendErrorAndClose(429, ec::kRateLimited,
                      "this client has " + std::to_string(context_.sessionQuota->perClient()) + " sessions open already");
    return;
  }
  if (!context_.sessions.tryReserve()) {
    context_.metrics.sessionsRejected++;
    sendErrorAndClose(503, ec::kBusy,
                      "the server has " + std::to_string(context_.limits.maxSessions) + " sessions open already");
    return;
  }
  beast::get_lowest_layer(stream_).expires_never();
  std::make_shared<WebSocketSession<Stream>>(std::move(stream_), context_, std::move(*caller.identity), std::move(share))
      ->run(std::move(request));
}

template <class Stream>
void HttpSession<Stream>::onRequest() {
  // A login body's token is known only now; its check runs on the sign-in pool like a Bearer token's.
  if (checkSecretFirst(&HttpSession::onRequest)) return;
  HttpRequest request = parser_->release();
  requestLine_ = std::string(request.method_string()) + " " + std::string(pathOf(request));
  requestStart_ = std::chrono::steady_clock::now();
  beast::get_lowest_layer(stream_).expires_never();
  Caller caller = std::move(identified_->caller);
  identified_.reset();
  if (beast::websocket::is_upgrade(request)) {
    upgrade(std::move(request), std::move(caller));
    return;
  }
  if (!Router::isHeavy(request)) {
    HttpResponse response = context_.router.handle(request, caller);
    context_.access.decorate(request, response);
    bodyReservation_.reset();
    send(std::move(response));
    return;
  }
  // Counted for the signed-in user (behind a proxy every user comes from one address), else for the address.
  const net::ip::address peer = peerAddress();
  const session::Identity* identity = caller.identity ? &*caller.identity : nullptr;
  session::ClientQuota::Ticket share = context_.restQuota->tryTake(session::clientKey(identity, peer.to_string()));
  if (!share) {
    HttpResponse res = errorResponse(429, ec::kRateLimited,
                                     "this client has " + std::to_string(context_.restQuota->perClient()) +
                                         " REST requests waiting or running already; retry when one is answered",
                                     request.version(), request.keep_alive());
    res.set(http::field::retry_after, "1");
    bodyReservation_.reset();
    send(std::move(res));
    return;
  }
  if (context_.restQueued.fetch_add(1) >= context_.maxRestQueued) {
    context_.restQueued.fetch_sub(1);
    HttpResponse res = errorResponse(503, ec::kBusy, "too many REST requests waiting; retry shortly",
                                     request.version(), request.keep_alive());
    res.set(http::field::retry_after, "1");
    bodyReservation_.reset();
    send(std::move(res));
    return;
  }
  net::post(context_.restPool, [self = this->shared_from_this(), request = std::move(request),
                                caller = std::move(caller), body = std::move(bodyReservation_),
                                share = std::make_shared<session::ClientQuota::Ticket>(std::move(share))]() mutable {
    // Nothing else uses the socket while the request is handled, and the session (self) keeps it open.
    caller.clientGone = [fd = beast::get_lowest_layer(self->stream_).socket().native_handle()] {
      return peerHasClosed(fd);
    };
    HttpResponse response = self->context_.router.handle(request, caller);
    self->context_.access.decorate(request, response);
    body.reset();
    self->context_.restQueued.fetch_sub(1);
    net::post(self->stream_.get_executor(),
              [self, response = std::move(response)]() mutable { self->send(std::move(response)); });
  });
}

template <class Stream>
void HttpSession<Stream>::send(HttpResponse response) {
  context_.metrics.httpRequests++;
  if (response.result_int() >= 400) context_.metrics.httpErrors++;
  if (!requestLine_.empty()) {
    spdlog::debug("{} -> {} ({:.1f} ms)", protocol::quoteForMessage(requestLine_), response.result_int(),
                  std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - requestStart_).count());
    requestLine_.clear();
  }
  const bool close = response.need_eof();
  response_ = std::make_shared<HttpResponse>(std::move(response));
  beast::get_lowest_layer(stream_).expires_after(context_.limits.writeStallTimeout);
  http::async_write(stream_, *response_,
                    beast::bind_front_handler(&HttpSession::onWrite, this->shared_from_this(), close));
}

template <class Stream>
void HttpSession<Stream>::onWrite(bool close, beast::error_code e, std::size_t) {
  response_.reset();
  if (e || close) {
    doClose();
    return;
  }
  doRead();
}

template <class Stream>
void HttpSession<Stream>::sendErrorAndClose(unsigned status, std::string_view code, const std::string& message) {
  const unsigned version = parser_ && parser_->is_header_done() ? parser_->get().version() : 11;
  // The client may still be sending (a body over the limit); closing with unread data would reset the
  // connection and could destroy the answer before the client reads it, so the rest is read and dropped.
  linger_ = true;
  send(errorResponse(status, code, message, version, false));
}

template <class Stream>
void HttpSession<Stream>::doClose() {
  if constexpr (kTls) {
    // close_notify first, within the linger time; the TCP half-close and the drain follow.
    beast::get_lowest_layer(stream_).expires_after(kLingerTime);
    stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) {
      beast::error_code ignored;
      beast::get_lowest_layer(self->stream_).socket().shutdown(net::ip::tcp::socket::shutdown_both, ignored);
      beast::get_lowest_layer(self->stream_).socket().close(ignored);
    });
    return;
  } else {
    beast::error_code ignored;
    stream_.socket().shutdown(net::ip::tcp::socket::shutdown_send, ignored);
    if (!linger_) return;
    linger_ = false;
    lingerBytes_ = 0;
    stream_.expires_after(kLingerTime);
    drain();
  }
}

template <class Stream>
void HttpSession<Stream>::drain() {
  drainBuffer_.resize(kDrainChunkBytes);
  stream_.async_read_some(net::buffer(drainBuffer_),
                          [self = this->shared_from_this()](beast::error_code e, std::size_t n) {
                            self->lingerBytes_ += n;
                            const std::uint64_t limit =
                                self->answeredBeforeBody_ ? kMaxLingerBytesBeforeBody : kMaxLingerBytes;
                            if (e || self->lingerBytes_ > limit) return;
                            self->drain();
                          });
}

template class HttpSession<PlainStream>;
template class HttpSession<TlsStream>;

void startHttpSession(net::ip::tcp::socket&& socket, ServerContext& context, net::ssl::context* tls) {
  if (tls != nullptr) {
    std::make_shared<HttpSession<TlsStream>>(TlsStream(std::move(socket), *tls), context)->run();
  } else {
    std::make_shared<HttpSession<PlainStream>>(PlainStream(std::move(socket)), context)->run();
  }
}

}  // namespace unveil::server

// Test clients over Beast: the WebSocket client's reads and writes run on its own I/O thread.
#include "test_client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace unveil::server::testing {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

std::string HttpResult::header(const std::string& name) const {
  for (const auto& [key, value] : headers) {
    if (beast::iequals(key, name)) return value;
  }
  return {};
}

HttpResult httpRequest(std::uint16_t port, const std::string& method, const std::string& target,
                       const std::string& body, const std::string& contentType,
                       const std::vector<std::pair<std::string, std::string>>& extraHeaders) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  http::request<http::string_body> req{http::string_to_verb(method), target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!body.empty() || method == "POST") {
    req.set(http::field::content_type, contentType);
    req.body() = body;
    req.prepare_payload();
  }
  for (const auto& [key, value] : extraHeaders) req.set(key, value);
  http::write(stream, req);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(256u << 20);
  http::read(stream, buffer, parser);
  const auto& res = parser.get();
  HttpResult result;
  result.status = res.result_int();
  result.body = res.body();
  for (const auto& field : res) result.headers.emplace_back(std::string(field.name_string()), std::string(field.value()));
  result.contentType = result.header("Content-Type");
  beast::error_code ignored;
  stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
  return result;
}

struct WsClient::Impl : std::enable_shared_from_this<Impl> {
  net::io_context ioc;
  // Keeps run() going while the client neither reads (paused) nor writes.
  net::executor_work_guard<net::io_context::executor_type> work = net::make_work_guard(ioc);
  websocket::stream<beast::tcp_stream> ws{ioc};
  std::thread thread;
  beast::flat_buffer buffer;
  std::mutex mutex;
  std::condition_variable changed;
  std::deque<WsMessage> inbox;
  bool closed = false;
  int closeCode = 0;
  std::string closeReason;
  bool paused = false;
  bool reading = false;
  std::deque<std::pair<bool, std::string>> outbox;
  bool writing = false;

  void doRead() {
    if (paused || closed) {
      reading = false;
      return;
    }
    reading = true;
    ws.async_read(buffer, [self = shared_from_this()](beast::error_code e, std::size_t) { self->onRead(e); });
  }

  void onRead(beast::error_code e) {
    reading = false;
    std::unique_lock lock(mutex);
    if (e) {
      closed = true;
      closeCode = ws.reason().code;
      closeReason = std::string(ws.reason().reason.data(), ws.reason().reason.size());
      changed.notify_all();
      return;
    }
    WsMessage message;
    message.binary = ws.got_binary();
    const auto data = buffer.data();
    if (message.binary) {
      const auto* begin = static_cast<const std::uint8_t*>(data.data());
      message.bytes.assign(begin, begin + data.size());
    } else {
      message.text = beast::buffers_to_string(data);
    }
    buffer.consume(buffer.size());
    inbox.push_back(std::move(message));
    changed.notify_all();
    lock.unlock();
    doRead();
  }

  void doWrite() {
    if (writing || outbox.empty() || closed) return;
    writing = true;
    ws.binary(outbox.front().first);
    ws.async_write(net::buffer(outbox.front().second), [self = shared_from_this()](beast::error_code e, std::size_t) {
      self->writing = false;
      self->outbox.pop_front();
      if (!e) self->doWrite();
    });
  }
};

WsClient::WsClient(std::uint16_t port) : WsClient(port, Options{}) {}

WsClient::WsClient(std::uint16_t port, Options options) : impl_(std::make_shared<Impl>()) {
  auto& socket = beast::get_lowest_layer(impl_->ws).socket();
  socket.open(tcp::v4());
  if (options.receiveBufferBytes > 0) socket.set_option(net::socket_base::receive_buffer_size(options.receiveBufferBytes));
  socket.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  impl_->ws.set_option(websocket::stream_base::decorator([headers = options.headers](websocket::request_type& req) {
    req.set(http::field::user_agent, "unveil-test");
    for (const auto& [key, value] : headers) req.set(key, value);
  }));
  impl_->ws.read_message_max(64u << 20);
  impl_->ws.handshake(options.host, options.target);
  impl_->doRead();
  impl_->thread = std::thread([impl = impl_] { impl->ioc.run(); });
}

unsigned WsClient::upgradeStatus(std::uint16_t port, const Options& options) {
  std::vector<std::pair<std::string, std::string>> headers{{"Host", options.host},
                                                           {"Connection", "Upgrade"},
                                                           {"Upgrade", "websocket"},
                                                           {"Sec-WebSocket-Version", "13"},
                                                           {"Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="}};
  headers.insert(headers.end(), options.headers.begin(), options.headers.end());
  return httpRequest(port, "GET", options.target, {}, {}, headers).status;
}

WsClient::~WsClient() {
  net::post(impl_->ioc, [impl = impl_] {
    beast::error_code ignored;
    beast::get_lowest_layer(impl->ws).socket().close(ignored);
    impl->work.reset();
  });
  impl_->thread.join();
}

void WsClient::send(const std::string& text) {
  net::post(impl_->ioc, [impl = impl_, text] {
    impl->outbox.emplace_back(false, text);
    impl->doWrite();
  });
}

void WsClient::sendBinary(std::vector<std::uint8_t> bytes) {
  net::post(impl_->ioc, [impl = impl_, bytes = std::move(bytes)] {
    impl->outbox.emplace_back(true, std::string(bytes.begin(), bytes.end()));
    impl->doWrite();
  });
}

std::optional<WsMessage> WsClient::next(std::chrono::milliseconds timeout) {
  std::unique_lock lock(impl_->mutex);
  if (!impl_->changed.wait_for(lock, timeout, [&] { return !impl_->inbox.empty() || impl_->closed; })) {
    return std::nullopt;
  }
  if (impl_->inbox.empty()) return std::nullopt;
  WsMessage message = std::move(impl_->inbox.front());
  impl_->inbox.pop_front();
  return message;
}

std::optional<nlohmann::json> WsClient::nextOfType(const std::string& type, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return std::nullopt;
    auto message = next(left);
    if (!message) return std::nullopt;
    if (!message->binary) {
      auto j = message->json();
      if (j["type"] == type) return j;
    }
  }
}

std::optional<WsMessage> WsClient::nextFrame(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return std::nullopt;
    auto message = next(left);
    if (!message) return std::nullopt;
    if (message->binary) return message;
  }
}

bool WsClient::waitClosed(std::chrono::milliseconds timeout) {
  std::unique_lock lock(impl_->mutex);
  return impl_->changed.wait_for(lock, timeout, [&] { return impl_->closed; });
}

int WsClient::closeCode() const {
  const std::lock_guard lock(impl_->mutex);
  return impl_->closeCode;
}

std::string WsClient::closeReason() const {
  const std::lock_guard lock(impl_->mutex);
  return impl_->closeReason;
}

void WsClient::pauseReading() {
  net::post(impl_->ioc, [impl = impl_] { impl->paused = true; });
}

void WsClient::resumeReading() {
  net::post(impl_->ioc, [impl = impl_] {
    impl->paused = false;
    if (!impl->reading) impl->doRead();
  });
}

}  // namespace unveil::server::testing

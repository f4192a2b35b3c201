// One HTTP/1.1 connection, plain or TLS: reads requests with header, body and time limits, screens Host and Origin,
// identifies the caller from the header before any body byte is read (first token checks on the sign-in pool),
// answers through the router (heavy requests on the REST pool), and
// hands WebSocket upgrades of /api/v1/session to a WebSocketSession.
#pragma once

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <boost/asio/ssl/context.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/empty_body.hpp>
#include <boost/beast/http/parser.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>

#include "server/http_types.h"
#include "server/server_context.h"

namespace unveil::server {

using PlainStream = boost::beast::tcp_stream;
using TlsStream = boost::beast::ssl_stream<boost::beast::tcp_stream>;

template <class Stream>
class HttpSession final : public std::enable_shared_from_this<HttpSession<Stream>> {
 public:
  static constexpr bool kTls = std::is_same_v<Stream, TlsStream>;

  HttpSession(Stream&& stream, ServerContext& context);
  void run();

 private:
  void onHandshake(boost::beast::error_code ec);
  void doRead();
  void onHeader(boost::beast::error_code ec, std::size_t bytes);
  void onIdentified();
  void answerBeforeBody(HttpResponse response);
  // Starts the sign-in pool's check of a token never seen before (a Bearer header, or a login body once read) and
  // returns true; `next` runs when it answers, or the refusal is sent. False when no check is needed.
  bool checkSecretFirst(void (HttpSession::*next)());
  void readBody();
  void onBody(boost::beast::error_code ec, std::size_t bytes);
  void onRequest();
  void upgrade(HttpRequest request, Caller caller);
  void send(HttpResponse response);
  void onWrite(bool close, boost::beast::error_code ec, std::size_t bytes);
  void sendErrorAndClose(unsigned status, std::string_view code, const std::string& message);
  void doClose();
  void drain();
  boost::asio::ip::address peerAddress();

  ServerContext& context_;
  Stream stream_;
  boost::beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<HttpResponse> response_;
  std::shared_ptr<http::response<http::empty_body>> continue_;
  bool linger_ = false;
  std::uint64_t lingerBytes_ = 0;
  bool answeredBeforeBody_ = false;  // the rest of the body is drained less far
  std::vector<char> drainBuffer_;
  // The caller, identified from the header before the body is read.
  std::optional<AccessGuard::Identified> identified_;
  bool headerSecretChecked_ = false;
  bool bodySecretChecked_ = false;
  // The request body's bytes in the volumes' memory budget, held until the request is answered.
  std::shared_ptr<session::VolumeMemory::Reservation> bodyReservation_;
  std::string requestLine_;  // for the access log: the method and the path, never headers or the query
  std::chrono::steady_clock::time_point requestStart_;
};

// Starts a connection on an accepted socket: TLS when the context is given, plain otherwise.
void startHttpSession(boost::asio::ip::tcp::socket&& socket, ServerContext& context,
                      boost::asio::ssl::context* tls);

}  // namespace unveil::server

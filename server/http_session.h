// One HTTP/1.1 connection: reads requests with header, body and time limits, answers them through the router
// (heavy ones on the REST pool), and hands WebSocket upgrades of /api/v1/session to a WebSocketSession.
#pragma once

#include <chrono>
#include <memory>
#include <string>
#include <optional>
#include <vector>

#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/empty_body.hpp>
#include <boost/beast/http/parser.hpp>

#include "server/http_types.h"
#include "server/server_context.h"

namespace unveil::server {

class HttpSession final : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(boost::asio::ip::tcp::socket&& socket, ServerContext& context);
  void run();

 private:
  void doRead();
  void onHeader(boost::beast::error_code ec, std::size_t bytes);
  void readBody();
  void onBody(boost::beast::error_code ec, std::size_t bytes);
  void onRequest();
  void upgrade();
  void send(HttpResponse response);
  void onWrite(bool close, boost::beast::error_code ec, std::size_t bytes);
  void sendErrorAndClose(unsigned status, std::string_view code, const std::string& message);
  void doClose();
  void drain();

  ServerContext& context_;
  boost::beast::tcp_stream stream_;
  boost::beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<HttpResponse> response_;
  std::shared_ptr<http::response<http::empty_body>> continue_;
  bool linger_ = false;
  std::uint64_t lingerBytes_ = 0;
  std::vector<char> drainBuffer_;
  std::string requestLine_;  // for the access log
  std::chrono::steady_clock::time_point requestStart_;
};

}  // namespace unveil::server

// Accepts TCP connections on one endpoint and starts an HttpSession for each; survives running out of descriptors.
#pragma once

#include <chrono>
#include <memory>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/error.hpp>

#include "server/server_context.h"

namespace unveil::server {

class Listener final : public std::enable_shared_from_this<Listener> {
 public:
  // Binds and listens at once; throws boost::system::system_error when the endpoint is unavailable.
  Listener(boost::asio::io_context& ioc, const boost::asio::ip::tcp::endpoint& endpoint, ServerContext& context);
  void run();
  void stop();
  boost::asio::ip::tcp::endpoint localEndpoint() const;

 private:
  void doAccept();
  void onAccept(boost::beast::error_code ec, boost::asio::ip::tcp::socket socket);

  boost::asio::io_context& ioc_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer retryTimer_;
  ServerContext& context_;
  std::chrono::milliseconds backoff_{0};
};

}  // namespace unveil::server

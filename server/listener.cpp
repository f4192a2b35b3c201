// The accept loop; resource exhaustion (EMFILE and friends) backs off and retries instead of ending the loop.
#include "server/listener.h"

#include <algorithm>

#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core/bind_handler.hpp>
#include <spdlog/spdlog.h>

#include "server/http_session.h"

namespace unveil::server {

namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {
constexpr std::chrono::milliseconds kFirstBackoff{10};
constexpr std::chrono::milliseconds kMaxBackoff{1000};

bool isResourceExhaustion(const boost::system::error_code& e) {
  return e == net::error::no_descriptors || e == boost::system::errc::too_many_files_open_in_system ||
         e == net::error::no_buffer_space || e == net::error::no_memory;
}
}  // namespace

Listener::Listener(net::io_context& ioc, const tcp::endpoint& endpoint, ServerContext& context)
    : ioc_(ioc), acceptor_(net::make_strand(ioc)), retryTimer_(acceptor_.get_executor()), context_(context) {
  acceptor_.open(endpoint.protocol());
  acceptor_.set_option(net::socket_base::reuse_address(true));
  acceptor_.bind(endpoint);
  acceptor_.listen(net::socket_base::max_listen_connections);
}

tcp::endpoint Listener::localEndpoint() const { return acceptor_.local_endpoint(); }

void Listener::run() {
  net::post(acceptor_.get_executor(), [self = shared_from_this()] { self->doAccept(); });
}

void Listener::stop() {
  net::post(acceptor_.get_executor(), [self = shared_from_this()] {
    boost::system::error_code ignored;
    self->retryTimer_.cancel();
    self->acceptor_.close(ignored);
  });
}

void Listener::doAccept() {
  acceptor_.async_accept(net::make_strand(ioc_), boost::beast::bind_front_handler(&Listener::onAccept, shared_from_this()));
}

void Listener::onAccept(boost::beast::error_code e, tcp::socket socket) {
  if (e == net::error::operation_aborted || !acceptor_.is_open()) return;
  if (e) {
    context_.metrics.acceptErrors++;
    if (isResourceExhaustion(e)) {
      // Descriptors come back as connections close; hammering accept meanwhile would spin a core.
      backoff_ = std::min(kMaxBackoff, backoff_.count() == 0 ? kFirstBackoff : backoff_ * 2);
      spdlog::warn("accept: {}; retrying in {} ms", e.message(), backoff_.count());
      retryTimer_.expires_after(backoff_);
      retryTimer_.async_wait([self = shared_from_this()](boost::system::error_code te) {
        if (!te) self->doAccept();
      });
      return;
    }
    spdlog::warn("accept: {}", e.message());
    doAccept();
    return;
  }
  backoff_ = std::chrono::milliseconds{0};
  boost::system::error_code ignored;
  socket.set_option(tcp::no_delay(true), ignored);
  startHttpSession(std::move(socket), context_, context_.tls);
  doAccept();
}

}  // namespace unveil::server

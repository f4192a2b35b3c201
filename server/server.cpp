// Server assembly and orderly shutdown.
#include "server/server.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <chrono>
#include <stdexcept>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/thread_pool.hpp>
#include <spdlog/spdlog.h>

#include "protocol/text_escape.h"
#include "server/listener.h"
#include "server/router.h"
#include "server/server_context.h"
#include "server/static_files.h"
#include "session/backend_selection.h"
#include "session/bag_candidates.h"
#include "session/render_service.h"
#include "session/screening_service.h"
#include "session/services.h"
#include "session/volume_setup.h"

namespace unveil::server {

namespace net = boost::asio;

namespace {
constexpr std::chrono::seconds kSessionCloseGrace{3};
constexpr int kRestQueuePerWorker = 4;
}  // namespace

struct Server::Io {
  Io(int ioThreads, int restThreads) : ioc(ioThreads), restPool(static_cast<std::size_t>(restThreads)) {}
  net::io_context ioc;
  net::thread_pool restPool;
  std::unique_ptr<ServerContext> context;
  std::shared_ptr<Listener> listener;
  std::vector<std::thread> threads;
};

Server::Server(ServerConfig config) : config_(std::move(config)) {}

Server::~Server() { stop(); }

std::string Server::url() const {
  const bool v6 = config_.bindAddress.find(':') != std::string::npos;
  return std::string(tls_ ? "https://" : "http://") + (v6 ? "[" + config_.bindAddress + "]" : config_.bindAddress) +
         ":" + std::to_string(port_) + "/";
}

namespace {

// --bind takes an address or a host name ("localhost", a name in /etc/hosts or the DNS). A name is resolved once,
// at start, to its first IPv4 address (else its first IPv6 one): that address is what the server listens on,
// checks (loopback or not) and prints. A name that does not resolve stops the start, saying so.
std::string resolveBindAddress(const std::string& host) {
  boost::system::error_code error;
  (void)net::ip::make_address(host, error);
  if (!error) return host;
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const int status = host.empty() ? EAI_NONAME : ::getaddrinfo(host.c_str(), nullptr, &hints, &found);
  if (status != 0 || found == nullptr) {
    throw std::runtime_error("--bind " + protocol::quoteBytes(host) +
                             " is not an IP address, and as a host name it does not resolve: " +
                             (status != 0 ? ::gai_strerror(status) : "no address"));
  }
  const addrinfo* chosen = nullptr;
  for (const addrinfo* a = found; a != nullptr; a = a->ai_next) {
    if (a->ai_family == AF_INET && chosen == nullptr) chosen = a;
  }
  for (const addrinfo* a = found; a != nullptr && chosen == nullptr; a = a->ai_next) {
    if (a->ai_family == AF_INET6) chosen = a;
  }
  char text[INET6_ADDRSTRLEN] = {};
  const bool ok =
      chosen != nullptr &&
      ::inet_ntop(chosen->ai_family,
                  chosen->ai_family == AF_INET
                      ? static_cast<const void*>(&reinterpret_cast<const sockaddr_in*>(chosen->ai_addr)->sin_addr)
                      : static_cast<const void*>(&reinterpret_cast<const sockaddr_in6*>(chosen->ai_addr)->sin6_addr),
                  text, sizeof text) != nullptr;
  ::freeaddrinfo(found);
  if (!ok) throw std::runtime_error("--bind " + protocol::quoteBytes(host) + " resolves to no IPv4 or IPv6 address");
  return text;
}

// A server reachable from other machines must know who calls it, unless told explicitly that anyone may.
void requireAuthenticationOffLoopback(const ServerConfig& config) {
  const net::ip::address bind = net::ip::make_address(config.bindAddress);
  if (bind.is_loopback() || config.access.mode != AuthMode::kNone || config.access.modeExplicit) return;
  throw std::runtime_error("refusing to serve on " + config.bindAddress +
                           " without authentication: give --auth tokens (with --tokens-file) or --auth proxy (with "
                           "--trusted-proxy), or --auth none to let anyone who reaches the port in");
}

// Settings that start but leave the server open to whoever can reach it say so in the log.
void warnAboutExposure(const ServerConfig& config, bool tls) {
  const auto& access = config.access;
  if (access.mode == AuthMode::kProxy) {
    for (const Network& network : access.trustedProxies) {
      if (network.prefixBits == 0) {
        spdlog::warn("--trusted-proxy {}/0 trusts every address: any client can name its own user in {}",
                     network.address.to_string(), access.userHeader);
      }
    }
  }
  boost::system::error_code error;
  const net::ip::address bind = net::ip::make_address(config.bindAddress, error);
  const bool loopback = error ? config.bindAddress == "localhost" : bind.is_loopback();
  if (!loopback && !tls && access.mode != AuthMode::kNone) {
    spdlog::warn("serving on {} with --auth {} but without TLS: tokens and login cookies cross the network in clear "
                 "text (give --tls-cert and --tls-key, or terminate TLS in front)",
                 config.bindAddress, authModeName(access.mode));
  }
}

std::unique_ptr<net::ssl::context> makeTlsContext(const ServerConfig& config) {
  if (config.tlsCertificate.empty() && config.tlsKey.empty()) return nullptr;
  if (config.tlsCertificate.empty() || config.tlsKey.empty()) {
    throw std::runtime_error("TLS needs both --tls-cert and --tls-key");
  }
  auto tls = std::make_unique<net::ssl::context>(net::ssl::context::tls_server);
  tls->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                   net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 | net::ssl::context::no_tlsv1_1 |
                   net::ssl::context::single_dh_use);
  try {
    tls->use_certificate_chain_file(config.tlsCertificate.string());
    tls->use_private_key_file(config.tlsKey.string(), net::ssl::context::pem);
  } catch (const boost::system::system_error& e) {
    throw std::runtime_error("TLS: cannot use " + config.tlsCertificate.string() + " and " + config.tlsKey.string() +
                             ": " + e.code().message());
  }
  return tls;
}

}  // namespace

void Server::start() {
  if (started_) return;
  started_ = true;
  const std::string bindAddress = resolveBindAddress(config_.bindAddress);
  if (bindAddress != config_.bindAddress) spdlog::info("--bind {}: {}", config_.bindAddress, bindAddress);
  config_.bindAddress = bindAddress;
  const ServerLimits& limits = config_.limits;
  requireAuthenticationOffLoopback(config_);
  tlsContext_ = makeTlsContext(config_);
  tls_ = tlsContext_ != nullptr;
  access_ = std::make_unique<AccessGuard>(config_.access, tls_);
  spdlog::info("authentication: {}{}", authModeName(config_.access.mode), tls_ ? "; TLS on" : "");
  warnAboutExposure(config_, tls_);
  access_->setSignInObserver([this](const AccessGuard::SignInEvent& event) {
    if (!event.accepted()) metrics_.signInsRefused++;
    if (!screening_) return;
    session::AccessEvent record;
    record.success = event.accepted();
    record.method = event.how == AccessGuard::SignInEvent::How::kLogin ? session::SignInMethod::kLogin
                                                                        : session::SignInMethod::kToken;
    record.identity = event.identity;
    record.claimed = event.tokenId;
    record.source = event.address;
    record.reason = event.reason;
    screening_->recordAccess(record);
  });
  access_->setTokenObserver([this](session::TokenChange& change) {
    // Told only once the hub exists: the poll starts at the end of start(), the token API with the listener.
    for (const std::string& id : change.endedIds()) {
      sessions_->forEach([&](session::HubMember& member) {
        if (member.tokenRevoked(id)) ++change.sessionsClosed;
      });
    }
    return screening_ ? session::recordTokenChange(*screening_, change) : false;
  });
  access_->setLoginObserver([this](AccessGuard::LoginEnded& ended) {
    // Logins are made and ended through the listener, so the hub exists by then.
    if (!ended.identity.login) return;
    sessions_->forEach([&](session::HubMember& member) {
      if (member.loginEnded(ended.identity.login->digest)) ++ended.sessionsClosed;
    });
    if (!screening_ || ended.how != AccessGuard::LoginEnded::How::kSignedOut) return;
    session::AccessEvent record;
    record.kind = session::AccessEvent::Kind::kSignOut;
    record.success = true;
    record.method = session::SignInMethod::kCookie;
    record.identity = ended.identity;
    record.source = ended.address;
    record.sessionsClosed = ended.sessionsClosed;
    screening_->recordAccess(record);
  });
  sessions_ = std::make_unique<session::SessionHub>(static_cast<std::size_t>(std::max(0, limits.maxSessions)));
  render_ = std::make_unique<session::RenderService>(session::makeBackends(config_.backends));
  spdlog::info("render backend: {}", render_->backendName());
  const std::string encoder = render_->jpegEncoderName();
  if (encoder.find("turbojpeg") != std::string::npos && render_->backendName().find("cuda") != std::string::npos) {
    spdlog::warn("JPEG encoder: {} (nvJPEG unavailable; frames are encoded on the CPU)", encoder);
  } else {
    spdlog::info("JPEG encoder: {}", encoder);
  }
  cancelDecodes_ = session::shareDecodeCancellation(config_.limits);
  // Scans whose files say nothing of their values open with the luggage palette of the --material-scale profile,
  // the calibration threat image projection takes for them too.
  volumes_.setMaterialProfile(config_.screening.tipMaterialScale);
  services_ = std::make_unique<session::Services>(limits, config_.dataDir, volumes_, *render_, metrics_, *sessions_);
  // Every volume registered from here on has its candidates searched (the demo bag, the data directory, bags).
  candidates_ = std::make_unique<session::CandidateCache>(config_.candidates, config_.screening.tipMaterialScale);
  services_->setCandidates(candidates_.get());
  spdlog::info("candidate search: budget {} ms a volume, weights {}, alarm score {}",
               config_.candidates.search.budgetMs, config_.candidates.weightsSource,
               config_.candidates.search.alarmScore);
  session::registerDemoBag(*services_, config_.demoSize);
  if (!config_.dataDir.empty()) {
    const int added = services_->loadDirectory(config_.dataDir);
    spdlog::info("data directory {}: {} volume(s)", config_.dataDir.string(), added);
  }
  files_ = std::make_unique<StaticFiles>(config_.webDir);
  if (files_->root().empty()) {
    spdlog::info("no web directory; serving a placeholder page at /");
  } else {
    spdlog::info("web directory: {}", files_->root().string());
  }
  if (!config_.screening.storeSpec.empty()) {
    // A store that is corrupt, another application's or too new stops the start here, with the store's message.
    screening_ = std::make_unique<session::ScreeningService>(config_.screening, *services_);
    // Screening's counters follow the audit records as they commit (decisions, rejections, TIP, lease expiries).
    session::countScreeningEvents(screening_->store(), metrics_.screening);
    screening_->start();
  }
  router_ = std::make_unique<Router>(*services_, *files_, *access_, screening_.get());

  const int restThreads = std::max(1, limits.maxConcurrentRestRequests);
  io_ = std::make_unique<Io>(std::max(1, config_.ioThreads), restThreads);
  io_->context = std::unique_ptr<ServerContext>(new ServerContext{limits, config_.timing, volumes_, *render_, metrics_,
                                                                  *sessions_, *services_, *router_, *access_,
                                                                  tlsContext_.get(), io_->restPool});
  io_->context->maxRestQueued = restThreads * kRestQueuePerWorker;
  io_->context->sessionQuota = std::make_unique<session::ClientQuota>(limits.maxSessionsPerClient);
  io_->context->restQuota = std::make_unique<session::ClientQuota>(limits.maxRestQueuedPerClient);
  io_->context->screening = screening_.get();

  const net::ip::tcp::endpoint endpoint(net::ip::make_address(config_.bindAddress), config_.port);
  io_->listener = std::make_shared<Listener>(io_->ioc, endpoint, *io_->context);
  port_ = io_->listener->localEndpoint().port();
  io_->listener->run();
  for (int i = 0; i < std::max(1, config_.ioThreads); ++i) {
    io_->threads.emplace_back([this] {
      // A handler that throws is a bug; the thread logs it and goes on serving.
      while (true) {
        try {
          io_->ioc.run();
          return;
        } catch (const std::exception& e) {
          spdlog::error("I/O thread: unhandled exception: {}", e.what());
        }
      }
    });
  }
  access_->watchTokens();
  spdlog::info("listening on {}", url());
}

void Server::reloadTokens() {
  if (!started_ || stopped_ || !access_) return;
  access_->reloadTokens(session::TokenChange::Via::kSignal, true);
}

void Server::stop() {
  if (!started_ || stopped_) return;
  stopped_ = true;
  spdlog::info("shutting down");
  const auto graceEnds = std::chrono::steady_clock::now() + config_.shutdownGrace;
  // At once: no scan is taken or loaded ahead any more, and a decode in progress (a 2 GiB scan takes half a
  // minute) is killed rather than waited for; the bags it was for stay as they were.
  if (screening_) screening_->stopIntake();
  if (cancelDecodes_) cancelDecodes_();
  if (io_) {
    // A start that failed (the port was taken) leaves no listener.
    if (io_->listener) io_->listener->stop();
    sessions_->forEach([](session::HubMember& member) { member.shutdown(); });
    // Sessions close with a going-away frame; those whose client does not answer are cut off by the deadline.
    const auto deadline = std::min(std::chrono::steady_clock::now() + kSessionCloseGrace, graceEnds);
    while (sessions_->size() > 0 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    io_->restPool.join();
    access_->stop();
  }
  if (screening_) screening_->stop();
  // After the sessions and the pool: nobody waits for a search any more; the one under way ends at its budget.
  if (candidates_) candidates_->stop();
  if (render_) render_->stop();
  if (io_) {
    io_->ioc.stop();
    for (auto& thread : io_->threads) thread.join();
    io_->threads.clear();
  }
  spdlog::info("stopped");
}

}  // namespace unveil::server

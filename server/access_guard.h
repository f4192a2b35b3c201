// The transport's side of access: which Host names and Origins a request may carry, CORS, and who the caller is
// (a Bearer token, the login cookie, a trusted proxy's user header, or the anonymous user without authentication).
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <boost/asio/ip/address.hpp>
#include <boost/asio/thread_pool.hpp>

#include "server/http_types.h"
#include "session/access.h"

namespace unveil::server {

enum class AuthMode { kNone, kTokens, kProxy };
std::string_view authModeName(AuthMode mode);

// An address and a prefix length: "10.0.0.0/8", "::1", "192.168.1.7".
struct Network {
  boost::asio::ip::address address;
  int prefixBits = 0;
  bool contains(const boost::asio::ip::address& peer) const;
};
// Throws std::invalid_argument naming the entry.
Network parseNetwork(std::string_view text);

struct AccessConfig {
  static constexpr std::string_view kDefaultUserHeader = "X-Forwarded-User";
  static constexpr std::string_view kDefaultRoleHeader = "X-Forwarded-Role";
  static constexpr std::string_view kSessionCookie = "unveil_session";

  AuthMode mode = AuthMode::kNone;
  bool modeExplicit = false;              // --auth given: then none is allowed on any address
  std::filesystem::path tokensFile;       // kTokens
  std::string userHeader{kDefaultUserHeader};  // kProxy
  std::string roleHeader{kDefaultRoleHeader};  // kProxy; without it (or empty) the role is screener
  std::vector<Network> trustedProxies;    // kProxy: the only peers whose user header counts
  // Host names the server answers to, beyond IP literals and localhost (which are always accepted: a request by IP
  // is no DNS rebinding).
  std::vector<std::string> publicHosts;
  // Origins allowed to open sessions and change state, beyond the server's own (scheme://Host of the request).
  std::vector<std::string> allowedOrigins;
  // Origins granted CORS on the REST API (empty: CORS off).
  std::vector<std::string> corsOrigins;
  std::chrono::seconds loginLifetime = session::LoginSessions::kDefaultLifetime;
  int maxAuthFailures = session::FailureLimiter::kDefaultMaxFailures;
  std::chrono::seconds authFailureWindow = session::FailureLimiter::kDefaultWindow;
};

// Who made a request, as routing sees it.
struct Caller {
  std::optional<session::Identity> identity;  // empty: not signed in
  std::string address;                        // the peer's address (the proxy's, behind one)
  // True once the connection the request came on has been closed by the peer (null: not known).
  std::function<bool()> clientGone;
};

class AccessGuard {
 public:
  // Loads the tokens file for kTokens; throws session::AccessError or std::invalid_argument.
  explicit AccessGuard(AccessConfig config, bool tls);

  const AccessConfig& config() const { return config_; }
  bool tls() const { return tls_; }

  // Host and Origin: a request the server must not act on gets its answer here (403), else nullopt.
  std::optional<HttpResponse> screen(const HttpRequest& request) const;
  // CORS: the answer to a preflight (OPTIONS) request, when CORS applies to it.
  std::optional<HttpResponse> preflight(const HttpRequest& request) const;
  // Adds the CORS headers to an answer of a request whose Origin is granted CORS.
  void decorate(const HttpRequest& request, HttpResponse& response) const;

  // Whether identifying the caller of this request would verify a token not seen before (Argon2id, tens of
  // milliseconds): its Bearer token, or the token of a POST /api/v1/login body once the body is in. The transport
  // then calls checkSecret first and identifies when it answers.
  bool needsSecretCheck(const HttpRequest& request) const;
  // Verifies that token on the sign-in pool, admitted by session::SecretChecks (per source address, per token id,
  // bounded in all). `ready` is called on the pool's thread (or at once when the check may not run) with nullopt
  // when the caller can now be identified without a hash, or with the answer to send instead (429, Retry-After).
  void checkSecret(const HttpRequest& request, const boost::asio::ip::address& peer,
                   std::function<void(std::optional<HttpResponse>)> ready);
  // Waits for the sign-in pool's checks to end (the server's shutdown).
  void stop();
  // Told of every sign-in that a hash decided (a token verified or refused by Argon2id, not from memory) and of
  // every login: what is worth a log line and an audit record, and no more than the sign-in pool can check.
  struct SignInEvent {
    std::optional<session::Identity> identity;  // who signed in; empty when refused
    std::string tokenId;                        // the presented token's id
    std::string address;
    enum class How { kToken, kLogin } how = How::kToken;  // a Bearer header, or POST /api/v1/login
    std::string reason;  // why refused: "wrong secret"
    bool accepted() const { return identity.has_value(); }
  };
  void setSignInObserver(std::function<void(const SignInEvent&)> observer) { signInObserver_ = std::move(observer); }
  // Who the caller is; an answer instead (401 for a bad token, 429 after too many failures) when the request
  // must be refused whatever its route.
  struct Identified {
    Caller caller;
    std::optional<HttpResponse> refusal;
  };
  Identified identify(const HttpRequest& request, const boost::asio::ip::address& peer);

  // POST /api/v1/login with {"token": ...}: the cookie for the token's identity. POST /api/v1/logout.
  HttpResponse login(const HttpRequest& request, const Caller& caller);
  HttpResponse logout(const HttpRequest& request) ;

 private:
  std::optional<std::string> cookieValue(const HttpRequest& request) const;
  // The token a request presents: its Bearer token, else the token of a login body; empty when none.
  std::string presentedToken(const HttpRequest& request) const;
  void reportSignIn(const SignInEvent& event);
  std::string sessionCookie(const std::string& value, std::chrono::seconds maxAge) const;

  AccessConfig config_;
  bool tls_;
  session::TokenStore tokens_;
  session::LoginSessions logins_;
  session::FailureLimiter failures_;
  std::function<void(const SignInEvent&)> signInObserver_;
  // One thread: TokenStore verifies one token at a time anyway, so that a flood of guesses costs one core and one
  // hash's memory.
  boost::asio::thread_pool signInPool_{1};
  session::SecretChecks checks_;
};

// The request's Origin header is allowed (the server's own origin for its Host, or configured).
bool originAllowed(std::string_view origin, std::string_view host, bool tls, const AccessConfig& config);
// The Host header names this server (an IP literal, localhost, or a --public-host name).
bool hostAllowed(std::string_view host, const AccessConfig& config);

}  // namespace unveil::server

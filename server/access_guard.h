// The transport's side of access: which Host names and Origins a request may carry, CORS, and who the caller is
// (a Bearer token, the login cookie, a trusted proxy's user header, or the anonymous user without authentication).
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <boost/asio/ip/address.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>

#include "server/http_types.h"
#include "session/access.h"
#include "session/token_file.h"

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
  static constexpr std::chrono::seconds kDefaultTokensPoll{2};
  static constexpr std::chrono::seconds kMaxTokensPoll{3600};

  AuthMode mode = AuthMode::kNone;
  bool modeExplicit = false;              // --auth given: then none is allowed on any address
  std::filesystem::path tokensFile;       // kTokens
  // kTokens: how often the tokens file is looked at (its signature) and read again when it changed; 0: only at
  // SIGHUP and by the token API.
  std::chrono::seconds tokensPoll = kDefaultTokensPoll;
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
  ~AccessGuard();
  AccessGuard(const AccessGuard&) = delete;
  AccessGuard& operator=(const AccessGuard&) = delete;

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
  // Stops looking at the tokens file and waits for the sign-in pool's checks to end (the server's shutdown).
  // Idempotent; the destructor calls it.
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
  // Told of every login ended before its time, on the thread that ended it: it closes the sessions opened with the
  // login's cookie (Identity::login; filling sessionsClosed) and records a sign-out. Logins that expire are not
  // told: their sessions close at LoginRef::expires by themselves.
  struct LoginEnded {
    session::Identity identity;  // as the login signed it in; identity.login names it
    std::string address;         // who ended it (the sign-out's caller)
    // POST /api/v1/logout with its cookie, or pushed out as the oldest by a new login (LoginSessions' bound).
    enum class How { kSignedOut, kPushedOut } how = How::kSignedOut;
    std::size_t sessionsClosed = 0;
  };
  void setLoginObserver(std::function<void(LoginEnded&)> observer) { loginObserver_ = std::move(observer); }
  // Who the caller is; an answer instead (401 for a bad token, 429 after too many failures) when the request
  // must be refused whatever its route.
  struct Identified {
    Caller caller;
    std::optional<HttpResponse> refusal;
  };
  Identified identify(const HttpRequest& request, const boost::asio::ip::address& peer);

  // POST /api/v1/login with {"token": ...}: the cookie for the token's identity. POST /api/v1/logout.
  HttpResponse login(const HttpRequest& request, const Caller& caller);
  HttpResponse logout(const HttpRequest& request, const Caller& caller);

  // ---- Tokens while the server runs (kTokens). The tokens file is the truth: the token API rewrites it (after
  // reading it again, so that an edit made meanwhile is taken first) and a changed file is read again. A token
  // removed or changed is refused from the next request on: its verification is forgotten, the logins made with it
  // end, and the observer closes its sessions. Changes run one at a time.

  // Told of every change of the tokens that changed something (and of a file that does not read), on the thread
  // that made it; it closes the sessions of TokenChange::endedIds (filling sessionsClosed) and records the change.
  // Returns whether the record was written.
  using TokenObserver = std::function<bool(session::TokenChange&)>;
  void setTokenObserver(TokenObserver observer) { tokenObserver_ = std::move(observer); }
  // Looks at the tokens file every AccessConfig::tokensPoll from now on (set the observer first).
  void watchTokens();
  // Reads the tokens file again when its signature is not the one read last, or always with `force` (SIGHUP). A
  // file that does not read leaves the tokens as they are (kReloadFailed, told once per version of the file).
  session::TokenChange reloadTokens(session::TokenChange::Via via, bool force);
  // POST /api/v1/tokens: a new token for `user` as `role`, written to the file; the token itself is in the answer
  // only. DELETE /api/v1/tokens/{id}. A supervisor manages screeners' tokens (and revokes their own), an
  // administrator any. Throw session::ApiError.
  struct NewToken {
    std::string token;
    session::TokenEntry entry;
    bool recorded = false;  // its audit record was written
  };
  NewToken addToken(const session::Identity& by, const std::string& user, session::Role role, const std::string& note);
  struct Revoked {
    session::TokenChange change;
    bool recorded = false;
  };
  Revoked revokeToken(const session::Identity& by, const std::string& tokenId);
  // GET /api/v1/tokens: the entries (their hashes are no one's business but the file's).
  std::vector<session::TokenEntry> tokens() const;
  // Whether an identity established earlier still signs in: its token neither revoked nor changed since (true for
  // identities without a token).
  bool stillSignedIn(const session::Identity& identity) const;
  // Whether that login is still held: neither ended nor expired.
  bool loginHeld(const session::LoginRef& login) const;

 private:
  std::optional<std::string> cookieValue(const HttpRequest& request) const;
  // The token a request presents: its Bearer token, else the token of a login body; empty when none.
  std::string presentedToken(const HttpRequest& request) const;
  void reportSignIn(const SignInEvent& event);
  std::string sessionCookie(const std::string& value, std::chrono::seconds maxAge) const;
  void requireTokens() const;
  // The tokens file as it is now, its edits taken first when it changed since it was read last; fileMutex_ held.
  session::TokensFile::Contents readForChange();
  // Makes the entries the ones taken, ends what the removed and changed ones signed in, tells the observer;
  // fileMutex_ held.
  session::TokenChange apply(std::vector<session::TokenEntry> entries, session::TokenChange::Kind kind,
                             session::TokenChange::Via via, const std::optional<session::Identity>& by,
                             bool& recorded);
  void armTokensPoll();

  AccessConfig config_;
  bool tls_;
  session::TokenStore tokens_;
  session::LoginSessions logins_;
  session::FailureLimiter failures_;
  std::function<void(const SignInEvent&)> signInObserver_;
  std::function<void(LoginEnded&)> loginObserver_;
  // One thread: TokenStore verifies one token at a time anyway, so that a flood of guesses costs one core and one
  // hash's memory.
  boost::asio::thread_pool signInPool_{1};
  session::SecretChecks checks_;

  std::optional<session::TokensFile> tokensFile_;  // kTokens
  TokenObserver tokenObserver_;
  std::mutex fileMutex_;
  std::optional<session::FileSignature> seen_;            // the version taken last (fileMutex_)
  bool failureTold_ = false;                              // a reload failure was told for...
  std::optional<session::FileSignature> failedVersion_;  // ...this version (nullopt: the file was missing)
  // On the sign-in pool's one thread, which the poll shares with the Argon2id checks (a look is one stat).
  std::unique_ptr<boost::asio::steady_timer> pollTimer_;
  std::atomic<bool> stopped_{false};
};

// The request's Origin header is allowed (the server's own origin for its Host, or configured).
bool originAllowed(std::string_view origin, std::string_view host, bool tls, const AccessConfig& config);
// The Host header names this server (an IP literal, localhost, or a --public-host name).
bool hostAllowed(std::string_view host, const AccessConfig& config);

}  // namespace unveil::server

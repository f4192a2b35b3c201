// Host, Origin and CORS checks, and identifying callers by token, login cookie or trusted proxy header.
#include "server/access_guard.h"

#include <algorithm>
#include <iterator>
#include <mutex>
#include <stdexcept>
#include <utility>

#include <boost/asio/post.hpp>
#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "protocol/json_guard.h"
#include "protocol/session_messages.h"
#include "server/router.h"

namespace unveil::server {

namespace ec = protocol::error_code;
namespace ip = boost::asio::ip;

namespace {

constexpr std::size_t kMaxLoginBodyBytes = 4096;
// The tokens file cannot be read or written: nothing was changed (503: the operator mends the file).
constexpr std::string_view kTokensFileUnusable = "tokens_file_unusable";
constexpr const char* kCorsMaxAgeSeconds = "600";

std::string lowercase(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

std::string_view header(const HttpRequest& request, http::field field) {
  const auto it = request.find(field);
  return it == request.end() ? std::string_view() : std::string_view(it->value().data(), it->value().size());
}

std::string_view header(const HttpRequest& request, std::string_view name) {
  const auto it = request.find(boost::beast::string_view(name.data(), name.size()));
  return it == request.end() ? std::string_view() : std::string_view(it->value().data(), it->value().size());
}

// "host:port", "[v6]:port", "host" -> the host part, lowercased.
std::string hostName(std::string_view host) {
  if (host.starts_with('[')) {
    const std::size_t close = host.find(']');
    return close == std::string_view::npos ? std::string() : lowercase(host.substr(1, close - 1));
  }
  const std::size_t colon = host.find(':');
  return lowercase(host.substr(0, colon));
}

bool equalsIgnoringCase(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

bool isStateChanging(http::verb method) {
  return method == http::verb::post || method == http::verb::put || method == http::verb::delete_ ||
         method == http::verb::patch;
}

HttpResponse refuse(unsigned status, std::string_view code, const std::string& message, const HttpRequest& request) {
  HttpResponse res = errorResponse(status, code, message, request.version(), request.keep_alive());
  if (status == 401) res.set(http::field::www_authenticate, "Bearer realm=\"unveil\"");
  return res;
}

bool contains(const std::vector<std::string>& list, std::string_view value) {
  return std::find(list.begin(), list.end(), value) != list.end();
}

}  // namespace

std::string_view authModeName(AuthMode mode) {
  switch (mode) {
    case AuthMode::kNone: return "none";
    case AuthMode::kTokens: return "tokens";
    case AuthMode::kProxy: return "proxy";
  }
  return "none";
}

bool Network::contains(const ip::address& peer) const {
  ip::address a = address;
  ip::address b = peer;
  // An IPv4 peer on a dual-stack socket arrives as ::ffff:a.b.c.d.
  if (b.is_v6() && b.to_v6().is_v4_mapped()) b = ip::make_address_v4(ip::v4_mapped, b.to_v6());
  if (a.is_v4() != b.is_v4()) return false;
  const auto bytesOf = [](const ip::address& x) {
    std::vector<unsigned char> out;
    if (x.is_v4()) {
      const auto v = x.to_v4().to_bytes();
      out.assign(v.begin(), v.end());
    } else {
      const auto v = x.to_v6().to_bytes();
      out.assign(v.begin(), v.end());
    }
    return out;
  };
  const auto x = bytesOf(a), y = bytesOf(b);
  int bits = prefixBits;
  for (std::size_t i = 0; i < x.size() && bits > 0; ++i, bits -= 8) {
    const unsigned mask = bits >= 8 ? 0xffu : (0xffu << (8 - bits)) & 0xffu;
    if ((x[i] & mask) != (y[i] & mask)) return false;
  }
  return true;
}

Network parseNetwork(std::string_view text) {
  const std::size_t slash = text.find('/');
  boost::system::error_code error;
  const ip::address address = ip::make_address(std::string(text.substr(0, slash)), error);
  if (error) throw std::invalid_argument("'" + std::string(text) + "' is not an IP address or network");
  const int maxBits = address.is_v4() ? 32 : 128;
  int bits = maxBits;
  if (slash != std::string_view::npos) {
    const std::string prefix(text.substr(slash + 1));
    if (prefix.empty() || prefix.size() > 3 || !std::all_of(prefix.begin(), prefix.end(), ::isdigit) ||
        std::stoi(prefix) > maxBits) {
      throw std::invalid_argument("'" + std::string(text) + "' has a bad prefix length");
    }
    bits = std::stoi(prefix);
  }
  return Network{address, bits};
}

bool hostAllowed(std::string_view host, const AccessConfig& config) {
  const std::string name = hostName(host);
  if (name.empty()) return false;
  boost::system::error_code error;
  ip::make_address(name, error);
  if (!error) return true;
  if (name == "localhost") return true;
  return std::any_of(config.publicHosts.begin(), config.publicHosts.end(),
                     [&](const std::string& h) { return lowercase(h) == name; });
}

bool originAllowed(std::string_view origin, std::string_view host, bool tls, const AccessConfig& config) {
  const std::string own = std::string(tls ? "https://" : "http://") + lowercase(host);
  if (lowercase(origin) == own) return true;
  return contains(config.allowedOrigins, origin) || contains(config.corsOrigins, origin);
}

AccessGuard::AccessGuard(AccessConfig config, bool tls)
    : config_(std::move(config)),
      tls_(tls),
      logins_(config_.loginLifetime),
      failures_(config_.maxAuthFailures, config_.authFailureWindow),
      checks_([this](std::function<void()> job) { boost::asio::post(signInPool_, std::move(job)); }) {
  if (config_.mode == AuthMode::kTokens) {
    if (config_.tokensFile.empty()) throw session::AccessError("--auth tokens needs --tokens-file");
    tokensFile_.emplace(config_.tokensFile);
    session::TokensFile::Contents contents = tokensFile_->read();
    tokens_.replace(std::move(contents.entries));
    seen_ = contents.signature;
  }
  if (config_.mode == AuthMode::kProxy && config_.trustedProxies.empty()) {
    throw session::AccessError("--auth proxy needs --trusted-proxy: the addresses whose user header counts");
  }
  if (config_.mode == AuthMode::kProxy && config_.userHeader.empty()) {
    throw session::AccessError("--auth proxy needs a --user-header name");
  }
}

std::optional<HttpResponse> AccessGuard::screen(const HttpRequest& request) const {
  const std::string_view host = header(request, http::field::host);
  if (!hostAllowed(host, config_)) {
    return refuse(403, ec::kForbidden,
                  "Host " + protocol::quoteForMessage(host) + " is not a name of this server (see --public-host)",
                  request);
  }
  const bool upgrade = equalsIgnoringCase(header(request, http::field::upgrade), "websocket");
  const std::string_view origin = header(request, http::field::origin);
  // Browsers send Origin with every WebSocket upgrade and every cross-origin POST; clients that are no browser
  // send none, and no web page can make a browser omit it.
  if ((upgrade || isStateChanging(request.method())) && !origin.empty() &&
      !originAllowed(origin, host, tls_, config_)) {
    return refuse(403, ec::kForbidden,
                  "Origin " + protocol::quoteForMessage(origin) + " may not use this server (see --allowed-origin)",
                  request);
  }
  return std::nullopt;
}

std::optional<HttpResponse> AccessGuard::preflight(const HttpRequest& request) const {
  if (request.method() != http::verb::options) return std::nullopt;
  const std::string_view origin = header(request, http::field::origin);
  if (origin.empty() || !contains(config_.corsOrigins, origin)) return std::nullopt;
  HttpResponse res{http::status::no_content, request.version()};
  res.set(http::field::access_control_allow_origin, std::string(origin));
  res.set(http::field::vary, "Origin");
  res.set(http::field::access_control_allow_methods, "GET, POST, DELETE");
  res.set(http::field::access_control_allow_headers, "Authorization, Content-Type");
  res.set(http::field::access_control_max_age, kCorsMaxAgeSeconds);
  res.keep_alive(request.keep_alive());
  return res;
}

void AccessGuard::decorate(const HttpRequest& request, HttpResponse& response) const {
  const std::string_view origin = header(request, http::field::origin);
  if (origin.empty() || !contains(config_.corsOrigins, origin)) return;
  response.set(http::field::access_control_allow_origin, std::string(origin));
  response.set(http::field::vary, "Origin");
}

std::optional<std::string> AccessGuard::cookieValue(const HttpRequest& request) const {
  for (auto it = request.find(http::field::cookie); it != request.end() && it->name() == http::field::cookie; ++it) {
    std::string_view value(it->value().data(), it->value().size());
    while (!value.empty()) {
      const std::size_t end = std::min(value.find(';'), value.size());
      std::string_view pair = value.substr(0, end);
      while (!pair.empty() && pair.front() == ' ') pair.remove_prefix(1);
      const std::size_t eq = pair.find('=');
      if (eq != std::string_view::npos && pair.substr(0, eq) == AccessConfig::kSessionCookie) {
        return std::string(pair.substr(eq + 1));
      }
      value.remove_prefix(std::min(end + 1, value.size()));
    }
  }
  return std::nullopt;
}

namespace {
std::string_view bearerToken(const HttpRequest& request) {
  const std::string_view value = header(request, http::field::authorization);
  constexpr std::string_view kScheme = "Bearer ";
  if (value.size() <= kScheme.size() || !equalsIgnoringCase(value.substr(0, kScheme.size()), kScheme)) return {};
  return value.substr(kScheme.size());
}

// The token of a login body, {"token": "..."}; empty when the body is not that.
std::string loginBodyToken(std::string_view body) {
  if (body.size() > kMaxLoginBodyBytes) return {};
  const nlohmann::json j = nlohmann::json::parse(body, nullptr, false);
  if (!j.is_object() || !j.contains("token") || !j["token"].is_string()) return {};
  return j["token"].get<std::string>();
}

std::size_t headerCount(const HttpRequest& request, std::string_view name) {
  const auto range = request.equal_range(boost::beast::string_view(name.data(), name.size()));
  return static_cast<std::size_t>(std::distance(range.first, range.second));
}

// Failed attempts count per address and token id: guessing one token's secret locks that token out for that
// address, never another token. Ids the store does not hold (they cost no hash) share one count per address, so
// that inventing ids cannot fill the limiter.
std::string failureKey(const session::TokenStore& tokens, const std::string& address, const std::string& tokenId) {
  return tokens.holds(tokenId) ? address + " " + tokenId : address;
}

// Sign-ins decided by a hash, logged at most kMaxSignInLogLinesPerMinute a minute (a flood would fill the log);
// the next line after a quiet spell says how many were left out.
constexpr int kMaxSignInLogLinesPerMinute = 60;
std::string_view howName(AccessGuard::SignInEvent::How how) {
  return how == AccessGuard::SignInEvent::How::kLogin ? "login" : "token";
}
void signInLog(const AccessGuard::SignInEvent& event) {
  static std::mutex mutex;
  static auto windowStart = std::chrono::steady_clock::now();
  static int lines = 0;
  static int skipped = 0;
  int skippedBefore = 0;
  {
    const std::lock_guard lock(mutex);
    const auto now = std::chrono::steady_clock::now();
    if (now - windowStart >= std::chrono::minutes(1)) {
      windowStart = now;
      lines = 0;
    }
    if (lines >= kMaxSignInLogLinesPerMinute) {
      ++skipped;
      return;
    }
    ++lines;
    skippedBefore = std::exchange(skipped, 0);
  }
  const std::string more = skippedBefore > 0 ? " (" + std::to_string(skippedBefore) + " more not logged)" : "";
  if (event.accepted()) {
    spdlog::info("sign-in by {} ({}) from {}{}", event.identity->user, howName(event.how),
                 protocol::quoteForMessage(event.address), more);
  } else {
    spdlog::warn("sign-in refused ({}, token id {}: {}) from {}{}", howName(event.how),
                 protocol::quoteForMessage(event.tokenId), event.reason, protocol::quoteForMessage(event.address), more);
  }
}
}  // namespace

std::string AccessGuard::presentedToken(const HttpRequest& request) const {
  // A login's body names the token login() verifies; before the body is in, the Bearer header is what identify
  // verifies.
  const std::string_view target(request.target().data(), request.target().size());
  if (request.method() == http::verb::post && target.substr(0, target.find('?')) == kLoginPath &&
      !request.body().empty()) {
    return loginBodyToken(request.body());
  }
  return std::string(bearerToken(request));
}

bool AccessGuard::needsSecretCheck(const HttpRequest& request) const {
  if (config_.mode != AuthMode::kTokens) return false;
  const std::string token = presentedToken(request);
  return !token.empty() && !tokens_.known(token);
}

void AccessGuard::checkSecret(const HttpRequest& request, const ip::address& peer,
                              std::function<void(std::optional<HttpResponse>)> ready) {
  const std::string token = presentedToken(request);
  const std::string address = peer.to_string();
  const std::string id = session::tokenId(token);
  const unsigned version = request.version();
  const bool keepAlive = request.keep_alive();
  if (failures_.blocked(failureKey(tokens_, address, id), session::FailureLimiter::Clock::now())) {
    ready(std::nullopt);  // identify answers 429 without a hash
    return;
  }
  // A login body's token: its success is reported by login, which makes the cookie.
  const bool loginBody = token != bearerToken(request);
  const auto refusal = checks_.submit(
      address, id, session::sha256Hex(token),
      [this, token, address, id, loginBody] {
        const auto identity = tokens_.verify(token);
        if (!identity || !loginBody) {
          reportSignIn(
              SignInEvent{identity, id, address, loginBody ? SignInEvent::How::kLogin : SignInEvent::How::kToken,
                          identity ? "" : "wrong secret"});
        }
        return identity;
      },
      [ready](const std::optional<session::Identity>&) { ready(std::nullopt); });
  if (refusal == session::SecretChecks::Refusal::kNone) return;
  HttpResponse res = errorResponse(429, ec::kRateLimited, std::string(session::refusalMessage(refusal)), version,
                                   keepAlive);
  res.set(http::field::retry_after, "1");
  ready(std::move(res));
}

AccessGuard::~AccessGuard() { stop(); }

void AccessGuard::stop() {
  if (!stopped_.exchange(true) && pollTimer_) {
    // The timer is the pool thread's: cancelled there, its wait ends and the pool has no work left to join.
    boost::asio::post(signInPool_, [this] { pollTimer_->cancel(); });
  }
  signInPool_.join();
}

void AccessGuard::reportSignIn(const SignInEvent& event) {
  signInLog(event);
  if (signInObserver_) signInObserver_(event);
}

AccessGuard::Identified AccessGuard::identify(const HttpRequest& request, const ip::address& peer) {
  Identified out;
  out.caller.address = peer.to_string();
  const auto now = session::FailureLimiter::Clock::now();
  switch (config_.mode) {
    case AuthMode::kNone:
      out.caller.identity = session::anonymousIdentity();
      return out;
    case AuthMode::kProxy: {
      const bool trusted = std::any_of(config_.trustedProxies.begin(), config_.trustedProxies.end(),
                                       [&](const Network& n) { return n.contains(peer); });
      if (!trusted) return out;
      // A proxy sets its user header once; a second one was let through from the client, and neither can be
      // trusted.
      if (headerCount(request, config_.userHeader) > 1 ||
          (!config_.roleHeader.empty() && headerCount(request, config_.roleHeader) > 1)) {
        out.refusal = refuse(401, ec::kUnauthenticated,
                             "the request carries the proxy's user or role header more than once", request);
        return out;
      }
      const std::string_view user = header(request, config_.userHeader);
      if (user.empty()) return out;
      if (!session::isValidUserName(user)) {
        out.refusal = refuse(401, ec::kUnauthenticated, "the proxy's user header does not hold a valid user name",
                             request);
        return out;
      }
      session::Role role = session::Role::kScreener;
      if (!config_.roleHeader.empty()) {
        const std::string_view roleText = header(request, config_.roleHeader);
        if (!roleText.empty()) {
          const auto parsed = session::parseRole(roleText);
          if (!parsed) {
            out.refusal = refuse(401, ec::kUnauthenticated,
                                 "the proxy's role header must be screener, supervisor, automation or admin", request);
            return out;
          }
          role = *parsed;
        }
      }
      out.caller.identity = session::Identity{std::string(user), role};
      return out;
    }
    case AuthMode::kTokens: {
      const std::string_view token = bearerToken(request);
      if (!token.empty()) {
        // A token verified before is taken at once: failures of other tokens from this address do not block it.
        // Only presenting a token is limited: open routes (the orchestrator's health probe) stay reachable.
        const std::string key = failureKey(tokens_, out.caller.address, session::tokenId(token));
        const bool seen = tokens_.known(token);
        if (seen) out.caller.identity = tokens_.verify(token);
        if (out.caller.identity) return out;
        if (failures_.blocked(key, now)) {
          out.refusal = refuse(429, ec::kRateLimited,
                               "too many failed sign-in attempts with this token from this address; wait a minute",
                               request);
          out.refusal->set(http::field::retry_after, std::to_string(config_.authFailureWindow.count()));
          return out;
        }
        if (!seen) {
          out.caller.identity = tokens_.verify(token);
          reportSignIn(SignInEvent{out.caller.identity, session::tokenId(token), out.caller.address, SignInEvent::How::kToken,
                                   out.caller.identity ? "" : "wrong secret"});
        }
        if (!out.caller.identity) {
          failures_.fail(key, now);
          out.refusal = refuse(401, ec::kUnauthenticated, "the Bearer token is not valid", request);
        }
        return out;
      }
      if (const auto cookie = cookieValue(request)) out.caller.identity = logins_.find(*cookie, now);
      return out;
    }
  }
  return out;
}

std::string AccessGuard::sessionCookie(const std::string& value, std::chrono::seconds maxAge) const {
  return std::string(AccessConfig::kSessionCookie) + "=" + value + "; Path=/; HttpOnly; SameSite=Strict; Max-Age=" +
         std::to_string(maxAge.count()) + (tls_ ? "; Secure" : "");
}

HttpResponse AccessGuard::login(const HttpRequest& request, const Caller& caller) {
  if (config_.mode != AuthMode::kTokens) {
    throw session::ApiError(400, ec::kInvalidField,
                            "this server signs callers in by " + std::string(authModeName(config_.mode)) +
                                ", not with tokens");
  }
  protocol::ProtocolLimits limits;
  const nlohmann::json body = protocol::parseJsonLimited(request.body(), limits, kMaxLoginBodyBytes);
  if (!body.is_object() || body.size() != 1 || !body.contains("token") || !body["token"].is_string()) {
    throw session::ApiError(400, ec::kInvalidField, "the body must be {\"token\": \"unveil_...\"}", "token");
  }
  const std::string token = body["token"].get<std::string>();
  const std::string id = session::tokenId(token);
  const std::string key = failureKey(tokens_, caller.address, id);
  const auto now = session::FailureLimiter::Clock::now();
  const bool seen = tokens_.known(token);
  std::optional<session::Identity> identity;
  if (seen) identity = tokens_.verify(token);
  if (!identity && failures_.blocked(key, now)) {
    HttpResponse res = refuse(429, ec::kRateLimited,
                              "too many failed sign-in attempts with this token from this address", request);
    res.set(http::field::retry_after, std::to_string(config_.authFailureWindow.count()));
    return res;
  }
  if (!seen) identity = tokens_.verify(token);
  // A refusal from memory or for an id the store does not hold costs nothing and is not worth a record each (one
  // that a hash decided before was reported then).
  if (identity || !seen) {
    reportSignIn(SignInEvent{identity, id, caller.address, SignInEvent::How::kLogin, identity ? "" : "wrong secret"});
  }
  if (!identity) {
    failures_.fail(key, now);
    return refuse(401, ec::kUnauthenticated, "the token is not valid", request);
  }
  failures_.succeed(key);
  std::vector<session::Identity> pushedOut;
  const std::string loginId = logins_.create(*identity, session::LoginSessions::Clock::now(), &pushedOut);
  for (session::Identity& ended : pushedOut) {
    LoginEnded event{std::move(ended), caller.address, LoginEnded::How::kPushedOut};
    if (loginObserver_) loginObserver_(event);
  }
  // Revoked while it was checked: a revocation removes its entry before it ends the logins, so a login made after
  // that finds the entry gone here.
  if (!tokens_.current(*identity)) {
    logins_.remove(loginId, session::LoginSessions::Clock::now());
    return refuse(401, ec::kUnauthenticated, "the token is not valid", request);
  }
  HttpResponse res = jsonResponse(200, nlohmann::json{{"user", identity->user}, {"role", session::roleName(identity->role)}},
                                  request.version(), request.keep_alive());
  res.set(http::field::set_cookie, sessionCookie(loginId, logins_.lifetime()));
  return res;
}

HttpResponse AccessGuard::logout(const HttpRequest& request, const Caller& caller) {
  if (const auto cookie = cookieValue(request)) {
    // Only a login that was held is told: anyone may call this route, and a cookie that names nothing ends nothing.
    if (auto ended = logins_.remove(*cookie, session::LoginSessions::Clock::now())) {
      LoginEnded event{std::move(*ended), caller.address, LoginEnded::How::kSignedOut};
      if (loginObserver_) loginObserver_(event);
      spdlog::info("sign-out by {} from {}: {} sessions closed", event.identity.user,
                   protocol::quoteForMessage(caller.address), event.sessionsClosed);
    }
  }
  HttpResponse res{http::status::no_content, request.version()};
  res.keep_alive(request.keep_alive());
  res.set(http::field::set_cookie, sessionCookie("", std::chrono::seconds(0)));
  return res;
}

// ---- Tokens while the server runs

void AccessGuard::requireTokens() const {
  if (!tokensFile_) {
    throw session::ApiError(400, ec::kInvalidField,
                            "this server signs callers in by " + std::string(authModeName(config_.mode)) +
                                ", not with tokens");
  }
}

void AccessGuard::watchTokens() {
  if (!tokensFile_ || config_.tokensPoll.count() <= 0 || pollTimer_ || stopped_) return;
  pollTimer_ = std::make_unique<boost::asio::steady_timer>(signInPool_.get_executor());
  boost::asio::post(signInPool_, [this] { armTokensPoll(); });
}

void AccessGuard::armTokensPoll() {
  if (stopped_) return;
  pollTimer_->expires_after(config_.tokensPoll);
  pollTimer_->async_wait([this](const boost::system::error_code& error) {
    if (error || stopped_) return;
    try {
      reloadTokens(session::TokenChange::Via::kFile, false);
    } catch (const std::exception& e) {
      spdlog::error("tokens file: {}", e.what());
    }
    armTokensPoll();
  });
}

session::TokenChange AccessGuard::apply(std::vector<session::TokenEntry> entries, session::TokenChange::Kind kind,
                                        session::TokenChange::Via via, const std::optional<session::Identity>& by,
                                        bool& recorded) {
  session::TokenChange change;
  change.kind = kind;
  change.via = via;
  change.by = by;
  change.changes = tokens_.replace(std::move(entries));
  change.tokens = tokens_.size();
  for (const std::string& id : change.endedIds()) change.loginsEnded += logins_.removeToken(id);
  recorded = false;
  if (!change.changes.empty() && tokenObserver_) recorded = tokenObserver_(change);
  return change;
}

session::TokenChange AccessGuard::reloadTokens(session::TokenChange::Via via, bool force) {
  session::TokenChange unchanged;
  unchanged.via = via;
  if (!tokensFile_) return unchanged;
  const std::lock_guard lock(fileMutex_);
  unchanged.tokens = tokens_.size();
  const std::optional<session::FileSignature> version = session::fileSignature(tokensFile_->path());
  if (!force && version && version == seen_) return unchanged;
  if (!force && failureTold_ && version == failedVersion_) return unchanged;
  session::TokensFile::Contents contents;
  try {
    contents = tokensFile_->read();
  } catch (const session::AccessError& e) {
    session::TokenChange failed;
    failed.kind = session::TokenChange::Kind::kReloadFailed;
    failed.via = via;
    failed.reason = e.what();
    failed.tokens = tokens_.size();
    failureTold_ = true;
    failedVersion_ = version;
    spdlog::error("tokens file not taken: {}; the {} tokens read before stay in force", e.what(), failed.tokens);
    if (tokenObserver_) tokenObserver_(failed);
    return failed;
  }
  failureTold_ = false;
  seen_ = contents.signature;
  bool recorded = false;
  session::TokenChange change = apply(std::move(contents.entries), session::TokenChange::Kind::kReloaded, via,
                                      std::nullopt, recorded);
  if (!change.changes.empty()) {
    spdlog::info("tokens file read again ({}): {} added, {} removed, {} changed; {} tokens, {} logins ended",
                 session::tokenChangeViaName(via), change.changes.added.size(), change.changes.removed.size(),
                 change.changes.changed.size(), change.tokens, change.loginsEnded);
  }
  return change;
}

session::TokensFile::Contents AccessGuard::readForChange() {
  session::TokensFile::Contents contents;
  try {
    contents = tokensFile_->read();
  } catch (const session::AccessError& e) {
    throw session::ApiError(503, kTokensFileUnusable, std::string(e.what()) + "; no token was changed");
  }
  if (contents.signature != seen_) {
    // Edited since it was read: those edits are taken first, as the poll would take them.
    seen_ = contents.signature;
    failureTold_ = false;
    bool recorded = false;
    apply(contents.entries, session::TokenChange::Kind::kReloaded, session::TokenChange::Via::kFile, std::nullopt,
          recorded);
  }
  return contents;
}

AccessGuard::NewToken AccessGuard::addToken(const session::Identity& by, const std::string& user, session::Role role,
                                            const std::string& note) {
  requireTokens();
  if (!session::isValidUserName(user)) {
    throw session::ApiError(400, ec::kInvalidField, "user: 1 to 64 of A-Z a-z 0-9 . _ @ -", "user");
  }
  if (!session::isValidTokenNote(note)) {
    throw session::ApiError(400, ec::kInvalidField,
                            "note: at most " + std::to_string(session::TokenEntry::kMaxNoteBytes) +
                                " bytes, without control characters",
                            "note");
  }
  NewToken out;
  out.entry.user = user;
  out.entry.role = role;
  out.entry.note = note;
  if (!session::mayManageToken(by, out.entry)) {
    throw session::ApiError(403, ec::kForbidden,
                            "a supervisor adds screener tokens only; an administrator adds tokens of any role", "role");
  }
  const std::lock_guard lock(fileMutex_);
  session::TokensFile::Contents contents = readForChange();
  if (contents.entries.size() >= session::TokenStore::kMaxTokens) {
    throw session::ApiError(409, ec::kOutOfRange,
                            "the tokens file holds " + std::to_string(session::TokenStore::kMaxTokens) +
                                " tokens already; revoke some first");
  }
  const auto taken = [&](const std::string& id) {
    return std::any_of(contents.entries.begin(), contents.entries.end(),
                       [&](const session::TokenEntry& e) { return e.id == id; });
  };
  do {
    out.token = session::newToken();
  } while (taken(session::tokenId(out.token)));
  out.entry.id = session::tokenId(out.token);
  out.entry.hash = session::hashToken(out.token);
  contents.entries.push_back(out.entry);
  try {
    seen_ = tokensFile_->write(contents.entries);
  } catch (const session::AccessError& e) {
    throw session::ApiError(503, kTokensFileUnusable, std::string(e.what()) + "; the token was not added");
  }
  apply(std::move(contents.entries), session::TokenChange::Kind::kAdded, session::TokenChange::Via::kApi, by,
        out.recorded);
  spdlog::info("token {} for {} ({}) added by {}", out.entry.id, user, session::roleName(role), by.user);
  return out;
}

AccessGuard::Revoked AccessGuard::revokeToken(const session::Identity& by, const std::string& tokenId) {
  requireTokens();
  const std::lock_guard lock(fileMutex_);
  session::TokensFile::Contents contents = readForChange();
  const auto it = std::find_if(contents.entries.begin(), contents.entries.end(),
                               [&](const session::TokenEntry& e) { return e.id == tokenId; });
  if (it == contents.entries.end()) {
    throw session::ApiError(404, ec::kNotFound,
                            "there is no token with id " + protocol::quoteForMessage(tokenId), "id");
  }
  if (!session::mayManageToken(by, *it)) {
    throw session::ApiError(403, ec::kForbidden,
                            "a supervisor revokes screener tokens and their own only; an administrator any");
  }
  contents.entries.erase(it);
  try {
    seen_ = tokensFile_->write(contents.entries);
  } catch (const session::AccessError& e) {
    throw session::ApiError(503, kTokensFileUnusable, std::string(e.what()) + "; the token was not revoked");
  }
  Revoked out;
  out.change = apply(std::move(contents.entries), session::TokenChange::Kind::kRevoked,
                     session::TokenChange::Via::kApi, by, out.recorded);
  spdlog::info("token {} revoked by {}: {} logins ended, {} sessions closed", tokenId, by.user,
               out.change.loginsEnded, out.change.sessionsClosed);
  return out;
}

std::vector<session::TokenEntry> AccessGuard::tokens() const {
  requireTokens();
  return tokens_.entries();
}

bool AccessGuard::stillSignedIn(const session::Identity& identity) const {
  return config_.mode != AuthMode::kTokens || tokens_.current(identity);
}

bool AccessGuard::loginHeld(const session::LoginRef& login) const {
  return logins_.holds(login.digest, session::LoginSessions::Clock::now());
}

}  // namespace unveil::server

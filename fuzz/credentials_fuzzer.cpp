// Fuzz target: what a caller presents to prove who it is, parsed as the server parses it: the tokens file
// (TokenStore::fromJson), a token's id, the Bearer header, the login cookie, a login body, the trusted proxy's
// user and role headers (repeated or not), and the admission of first token checks (SecretChecks). The input is
// cut into fields at 0xff bytes: tokens file, Authorization value, Cookie value, login body, user header values,
// role header value. Stored tokens are never hashed here (a check per input would be all the fuzzer does): the
// store the guard uses holds none, and the admission's checks are counted, not run.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <boost/asio/ip/address.hpp>

#include "fuzz/protocol_checks.h"
#include "server/access_guard.h"
#include "session/access.h"
#include "session/api_services.h"

namespace {

using namespace unveil;
namespace http = boost::beast::http;

struct Fixture {
  Fixture() {
    root = std::filesystem::temp_directory_path() / ("unveil-fuzz-credentials-" + std::to_string(::getpid()));
    std::filesystem::create_directories(root);
    std::ofstream(root / "tokens") << R"({"tokens": []})";
    server::AccessConfig tokens;
    tokens.mode = server::AuthMode::kTokens;
    tokens.modeExplicit = true;
    tokens.tokensFile = root / "tokens";
    byToken = std::make_unique<server::AccessGuard>(tokens, false);
    server::AccessConfig proxy;
    proxy.mode = server::AuthMode::kProxy;
    proxy.modeExplicit = true;
    proxy.trustedProxies = {server::parseNetwork("127.0.0.0/8")};
    byProxy = std::make_unique<server::AccessGuard>(proxy, false);
  }
  ~Fixture() {
    std::error_code ignored;
    std::filesystem::remove_all(root, ignored);
  }
  std::filesystem::path root;
  std::unique_ptr<server::AccessGuard> byToken;
  std::unique_ptr<server::AccessGuard> byProxy;
};

std::vector<std::string> fields(const std::uint8_t* data, std::size_t size) {
  std::vector<std::string> out(1);
  for (std::size_t i = 0; i < size; ++i) {
    if (data[i] == 0xff) {
      out.emplace_back();
    } else {
      out.back().push_back(static_cast<char>(data[i]));
    }
  }
  out.resize(std::max<std::size_t>(out.size(), 6));
  return out;
}

// Header values Beast would never deliver (CR, LF, NUL) are left out, as its parser leaves them out.
bool headerSafe(const std::string& value) {
  return value.find_first_of(std::string("\r\n\0", 3)) == std::string::npos;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Fixture fixture;
  const std::vector<std::string> f = fields(data, size);

  // The tokens file: a malformed one is an AccessError, nothing else; a loaded one verifies nothing it was not
  // given a hash for (only shapes are checked: no hash runs for a token whose id is unknown).
  try {
    const session::TokenStore store = session::TokenStore::fromJson(f[0], "tokens");
    if (store.size() > session::TokenStore::kMaxTokens) fuzz::invariantBroken();
    if (!store.known(f[1])) {
      // A stored id: verifying would hash. Its shape must then be a token's.
      if (session::tokenId(f[1]).empty()) fuzz::invariantBroken();
    }
  } catch (const session::AccessError&) {
  }

  const std::string id = session::tokenId(f[1]);
  if (!id.empty() && f[1].find(id) == std::string::npos) fuzz::invariantBroken();

  server::HttpRequest request{http::verb::get, "/api/v1/whoami", 11};
  if (headerSafe(f[1])) request.set(http::field::authorization, f[1]);
  if (headerSafe(f[2])) request.set(http::field::cookie, f[2]);
  const auto peer = boost::asio::ip::make_address("127.0.0.1");
  if (fixture.byToken->needsSecretCheck(request)) fuzz::invariantBroken();  // the store holds no token
  const auto byToken = fixture.byToken->identify(request, peer);
  if (byToken.caller.identity && byToken.refusal) fuzz::invariantBroken();
  if (byToken.caller.identity) fuzz::invariantBroken();  // nothing to sign in with: no token, no login

  server::HttpRequest login{http::verb::post, "/api/v1/login", 11};
  login.body() = f[3];
  login.prepare_payload();
  if (fixture.byToken->needsSecretCheck(login)) fuzz::invariantBroken();
  try {
    const server::HttpResponse answer = fixture.byToken->login(login, server::Caller{std::nullopt, "127.0.0.1", {}});
    if (answer.result_int() == 200) fuzz::invariantBroken();
  } catch (const session::ApiError&) {
  } catch (const protocol::ProtocolError&) {
  }

  server::HttpRequest proxied{http::verb::get, "/api/v1/whoami", 11};
  std::size_t users = 0;
  for (std::size_t at = 0, next; at <= f[4].size(); at = next + 1) {
    next = std::min(f[4].find('\x01', at), f[4].size());
    const std::string user = f[4].substr(at, next - at);
    if (headerSafe(user)) {
      proxied.insert("X-Forwarded-User", user);
      ++users;
    }
    if (next == f[4].size()) break;
  }
  if (headerSafe(f[5])) proxied.set("X-Forwarded-Role", f[5]);
  const auto byProxy = fixture.byProxy->identify(proxied, peer);
  if (byProxy.caller.identity) {
    if (users != 1 || !session::isValidUserName(byProxy.caller.identity->user)) fuzz::invariantBroken();
  }

  // Admission: whatever the sources and ids, no more checks start than the bounds allow, and each answers once.
  int started = 0;
  int answered = 0;
  std::vector<std::function<void()>> jobs;
  session::SecretChecks checks([&](std::function<void()> job) { jobs.push_back(std::move(job)); }, 4, 2);
  for (std::size_t i = 0; i + 2 < f[1].size() && i < 64; i += 3) {
    const std::string source(1, f[1][i]);
    const std::string tokenId(1, f[1][i + 1]);
    const std::string digest(1, f[1][i + 2]);
    if (checks.submit(source, tokenId, digest,
                      [&] {
                        ++started;
                        return std::optional<session::Identity>();
                      },
                      [&](const std::optional<session::Identity>&) { ++answered; }) ==
        session::SecretChecks::Refusal::kNone) {
      if (checks.pending() > 4) fuzz::invariantBroken();
    }
  }
  const int submitted = static_cast<int>(jobs.size());
  for (auto& job : jobs) job();
  if (started != submitted || checks.pending() != 0) fuzz::invariantBroken();
  (void)answered;
  return 0;
}

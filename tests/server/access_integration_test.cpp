// Who may use a real server on loopback: Host names (DNS rebinding), Origins of WebSocket upgrades and state-changing
// requests, CORS, API tokens with roles, tokens added and revoked while it runs (the file read again, the token API),
// the login cookie and the sessions that end with its login, a trusted proxy's user header, the refusal to serve
// openly off loopback, and credentials kept out of the logs.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>
#include <thread>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include "server/server.h"
#include "server_test_util.h"
#include "session/access.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::WsClient;
using testing::bearer;
using testing::Headers;

const char* kRenderBody =
    R"({"volume": "demo-bag", "width": 32, "height": 24, "camera": {"eye": [300, -900, 300], "center": [300, 300, 300]}})";

class AccessTest : public ::testing::Test {
 protected:
  void start(ServerConfig config) {
    server_ = std::make_unique<Server>(std::move(config));
    server_->start();
  }
  std::uint16_t port() const { return server_->port(); }
  std::string own() const { return "http://127.0.0.1:" + std::to_string(port()); }

  std::unique_ptr<Server> server_;
};

TEST_F(AccessTest, HostNamesOtherThanTheServersAreRefused) {
  ServerConfig config = testing::smallServerConfig();
  config.access.publicHosts = {"scans.example.org"};
  start(config);
  // A rebound DNS name reaches the loopback port with its own Host: nothing is answered for it.
  const auto rebound = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, {{"Host", "attacker.example:8080"}});
  EXPECT_EQ(rebound.status, 403u) << rebound.body;
  EXPECT_EQ(json::parse(rebound.body)["error"]["code"], "forbidden");
  EXPECT_EQ(httpRequest(port(), "GET", "/", {}, {}, {{"Host", "attacker.example"}}).status, 403u);
  for (const std::string& host : {"127.0.0.1:" + std::to_string(port()), std::string("localhost"), std::string("[::1]:9"),
                                 std::string("scans.example.org"), std::string("SCANS.example.org:443")}) {
    EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, {{"Host", host}}).status, 200u) << host;
  }
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, {{"Host", ""}}).status, 403u);
}

TEST_F(AccessTest, SessionsFromOtherOriginsAreRefused) {
  start(testing::smallServerConfig());
  WsClient::Options foreign;
  foreign.headers = {{"Origin", "https://evil.example"}};
  EXPECT_EQ(WsClient::upgradeStatus(port(), foreign), 403u);
  WsClient::Options nullOrigin;
  nullOrigin.headers = {{"Origin", "null"}};
  EXPECT_EQ(WsClient::upgradeStatus(port(), nullOrigin), 403u);
  WsClient::Options ownOrigin;
  ownOrigin.host = "127.0.0.1:" + std::to_string(port());
  ownOrigin.headers = {{"Origin", own()}};
  EXPECT_EQ(WsClient::upgradeStatus(port(), ownOrigin), 101u);
  // A client that is no browser sends no Origin.
  EXPECT_EQ(WsClient::upgradeStatus(port(), WsClient::Options{}), 101u);
  WsClient client(port(), ownOrigin);
  EXPECT_TRUE(client.nextOfType("hello", 5s));
}

TEST_F(AccessTest, StateChangingRequestsFromOtherOriginsAreRefused) {
  ServerConfig config = testing::smallServerConfig();
  config.access.allowedOrigins = {"https://console.example.org"};
  start(config);
  const auto foreign = httpRequest(port(), "POST", "/api/v1/render", kRenderBody, "application/json",
                                   {{"Origin", "https://evil.example"}});
  EXPECT_EQ(foreign.status, 403u) << foreign.body;
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/volumes/demo-bag", {}, {}, {{"Origin", "https://evil.example"}}).status,
            403u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes/demo-bag", {}, {}, {{"Origin", "https://evil.example"}}).status,
            200u)
      << "reads are not state changes (and CORS keeps their answers from other pages)";
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/render", kRenderBody, "application/json",
                        {{"Origin", "https://console.example.org"}})
                .status,
            200u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/render", kRenderBody, "application/json",
                        {{"Host", "127.0.0.1:" + std::to_string(port())}, {"Origin", own()}})
                .status,
            200u);
}

TEST_F(AccessTest, CorsIsOffUnlessAnOriginIsGranted) {
  ServerConfig config = testing::smallServerConfig();
  config.access.corsOrigins = {"https://viewer.example.org"};
  start(config);
  const Headers preflight = {{"Origin", "https://viewer.example.org"}, {"Access-Control-Request-Method", "POST"}};
  const auto granted = httpRequest(port(), "OPTIONS", "/api/v1/render", {}, {}, preflight);
  EXPECT_EQ(granted.status, 204u);
  EXPECT_EQ(granted.header("Access-Control-Allow-Origin"), "https://viewer.example.org");
  EXPECT_NE(granted.header("Access-Control-Allow-Headers").find("Authorization"), std::string::npos);
  const auto other = httpRequest(port(), "OPTIONS", "/api/v1/render", {}, {},
                                 {{"Origin", "https://evil.example"}, {"Access-Control-Request-Method", "POST"}});
  EXPECT_NE(other.status, 204u);
  EXPECT_TRUE(other.header("Access-Control-Allow-Origin").empty());
  const auto read = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, {{"Origin", "https://viewer.example.org"}});
  EXPECT_EQ(read.header("Access-Control-Allow-Origin"), "https://viewer.example.org");
  const auto plain = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, {{"Origin", "https://evil.example"}});
  EXPECT_TRUE(plain.header("Access-Control-Allow-Origin").empty());
}

TEST_F(AccessTest, RefusesToServeOpenlyOffLoopbackUnlessToldSo) {
  ServerConfig config = testing::smallServerConfig();
  config.bindAddress = "0.0.0.0";
  Server refused(config);
  try {
    refused.start();
    ADD_FAILURE() << "served on 0.0.0.0 without authentication";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("--auth"), std::string::npos) << e.what();
  }
  config.access.modeExplicit = true;  // --auth none
  Server open(config);
  EXPECT_NO_THROW(open.start());
}

class TokenAccessTest : public AccessTest {
 protected:
  void SetUp() override {
    dir_ = std::make_unique<testing::TempDir>("tokens");
    screener_ = session::newToken();
    admin_ = session::newToken();
    testing::writeTokensFile(dir_->path() / "tokens.json", {{screener_, "sam", "screener"}, {admin_, "ada", "admin"}});
    ServerConfig config = testing::smallServerConfig();
    config.access.mode = AuthMode::kTokens;
    config.access.tokensFile = dir_->path() / "tokens.json";
    config.access.maxAuthFailures = 3;
    start(config);
  }

  std::unique_ptr<testing::TempDir> dir_;
  std::string screener_;
  std::string admin_;
};

TEST_F(TokenAccessTest, EveryRouteButTheOpenOnesNeedsAToken) {
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/health").status, 200u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/openapi.json").status, 200u);
  const auto anonymous = httpRequest(port(), "GET", "/api/v1/volumes");
  EXPECT_EQ(anonymous.status, 401u);
  EXPECT_EQ(json::parse(anonymous.body)["error"]["code"], "unauthenticated");
  EXPECT_NE(anonymous.header("WWW-Authenticate").find("Bearer"), std::string::npos);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/render", kRenderBody).status, 401u);
  EXPECT_EQ(WsClient::upgradeStatus(port(), WsClient::Options{}), 401u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, bearer(screener_)).status, 200u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/render", kRenderBody, "application/json", bearer(screener_)).status,
            200u);
  const auto me = httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, bearer(admin_));
  ASSERT_EQ(me.status, 200u);
  EXPECT_EQ(json::parse(me.body), (json{{"user", "ada"}, {"role", "admin"}, {"auth", "tokens"}}));
  WsClient::Options withToken;
  withToken.headers = bearer(screener_);
  WsClient client(port(), withToken);
  EXPECT_TRUE(client.nextOfType("hello", 5s));
}

TEST_F(TokenAccessTest, UploadsAndDeletesNeedAdmin) {
  const std::string nrrd = testing::makeNrrdBytes(8);
  const auto byScreener = httpRequest(port(), "POST", "/api/v1/volumes?format=nrrd", nrrd, "application/octet-stream",
                                      bearer(screener_));
  EXPECT_EQ(byScreener.status, 403u) << byScreener.body;
  EXPECT_EQ(json::parse(byScreener.body)["error"]["code"], "forbidden");
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/volumes/demo-bag", {}, {}, bearer(screener_)).status, 403u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/metrics", {}, {}, bearer(screener_)).status, 403u);
  const auto byAdmin = httpRequest(port(), "POST", "/api/v1/volumes?format=nrrd&id=ramp", nrrd,
                                   "application/octet-stream", bearer(admin_));
  EXPECT_EQ(byAdmin.status, 201u) << byAdmin.body;
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/volumes/ramp", {}, {}, bearer(admin_)).status, 204u);
}

TEST_F(TokenAccessTest, BadTokensAreRefusedAndGuessingIsSlowedDown) {
  std::string forged = screener_;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  for (int i = 0; i < 3; ++i) {
    const auto bad = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, bearer(forged));
    EXPECT_EQ(bad.status, 401u) << bad.body;
  }
  const auto blocked = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, bearer(screener_));
  EXPECT_EQ(blocked.status, 429u) << "this token id failed too often from this address: even its right secret waits";
  EXPECT_FALSE(blocked.header("Retry-After").empty());
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, bearer(admin_)).status, 200u)
      << "another token is not locked out";
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/health").status, 200u);
}

TEST_F(TokenAccessTest, BrowsersSignInWithAStrictHttpOnlyCookie) {
  const auto login =
      httpRequest(port(), "POST", "/api/v1/login", json{{"token", screener_}}.dump(), "application/json");
  ASSERT_EQ(login.status, 200u) << login.body;
  EXPECT_EQ(json::parse(login.body)["user"], "sam");
  const std::string cookie = login.header("Set-Cookie");
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos) << cookie;
  EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos) << cookie;
  EXPECT_EQ(cookie.find(screener_), std::string::npos) << "the cookie is not the token";
  const std::string pair = cookie.substr(0, cookie.find(';'));
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"Cookie", "theme=dark; " + pair}}).status, 200u);
  WsClient::Options withCookie;
  withCookie.headers = {{"Cookie", pair}};
  EXPECT_EQ(WsClient::upgradeStatus(port(), withCookie), 101u);
  const auto logout = httpRequest(port(), "POST", "/api/v1/logout", {}, "application/json", {{"Cookie", pair}});
  EXPECT_EQ(logout.status, 204u);
  EXPECT_NE(logout.header("Set-Cookie").find("Max-Age=0"), std::string::npos);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"Cookie", pair}}).status, 401u);
  EXPECT_EQ(WsClient::upgradeStatus(port(), withCookie), 401u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/login", R"({"token": "unveil_x.y"})", "application/json").status,
            401u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/login", R"({"token": 5})", "application/json").status, 400u);
  // A login form on another site cannot sign a browser in here.
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/login", json{{"token", screener_}}.dump(), "application/json",
                        {{"Origin", "https://evil.example"}})
                .status,
            403u);
}

// Tokens while the server runs: the tokens file is its truth, read again when it changes; the token API rewrites it.
class TokenChangesTest : public AccessTest {
 protected:
  void SetUp() override {
    dir_ = std::make_unique<testing::TempDir>("token-changes");
    screener_ = session::newToken();
    supervisor_ = session::newToken();
    admin_ = session::newToken();
    writeTokens({{screener_, "sam", "screener"}, {supervisor_, "sue", "supervisor"}, {admin_, "ada", "admin"}});
  }
  void writeTokens(const std::vector<testing::TokenHolder>& holders) { testing::writeTokensFile(file(), holders); }
  std::filesystem::path file() const { return dir_->path() / "tokens.json"; }
  void startPolling(std::chrono::seconds poll,
                    std::chrono::seconds loginLifetime = session::LoginSessions::kDefaultLifetime) {
    ServerConfig config = testing::smallServerConfig();
    config.access.mode = AuthMode::kTokens;
    config.access.tokensFile = file();
    config.access.tokensPoll = poll;
    config.access.loginLifetime = loginLifetime;
    // Unknown ids share one failure count per address; these tests present many on purpose.
    config.access.maxAuthFailures = 1'000'000;
    start(config);
  }
  unsigned statusWith(const std::string& token) {
    return httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, bearer(token)).status;
  }
  std::string loginCookie(const std::string& token) {
    const auto login = httpRequest(port(), "POST", "/api/v1/login", json{{"token", token}}.dump(), "application/json");
    EXPECT_EQ(login.status, 200u) << login.body;
    const std::string cookie = login.header("Set-Cookie");
    return cookie.substr(0, cookie.find(';'));
  }
  std::string fileText() const { return testing::readFile(file()); }
  static WsClient::Options withHeaders(Headers headers) {
    WsClient::Options options;
    options.headers = std::move(headers);
    return options;
  }
  // The session still acts on commands: a malformed one is answered with its error.
  static bool answers(WsClient& session) {
    session.send("{not json");
    const auto error = session.nextOfType("error", 5s);
    return error && (*error)["error"]["code"] == "invalid_json";
  }
  unsigned whoamiWith(const std::string& cookie) {
    return httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"Cookie", cookie}}).status;
  }

  std::unique_ptr<testing::TempDir> dir_;
  std::string screener_, supervisor_, admin_;
};

TEST_F(TokenChangesTest, AChangedFileIsTakenWithoutARestartAndWhatItDroppedEndsAtOnce) {
  startPolling(1s);
  // Sam's token is verified (and remembered), a browser signed in with it, a session open with it.
  ASSERT_EQ(statusWith(screener_), 200u);
  const std::string cookie = loginCookie(screener_);
  ASSERT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"Cookie", cookie}}).status, 200u);
  WsClient session(port(), withHeaders(bearer(screener_)));
  ASSERT_TRUE(session.nextOfType("hello", 5s));
  const std::string newcomer = session::newToken();
  EXPECT_EQ(statusWith(newcomer), 401u);

  writeTokens({{newcomer, "nia", "screener"}, {supervisor_, "sue", "supervisor"}, {admin_, "ada", "admin"}});
  ASSERT_TRUE(testing::waitUntil([&] { return statusWith(newcomer) == 200u; }, 10s)) << "the new token is taken";
  EXPECT_EQ(statusWith(screener_), 401u) << "the dropped token is refused though it was verified before";
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"Cookie", cookie}}).status, 401u)
      << "the login made with it ended";
  ASSERT_TRUE(session.waitClosed(5s)) << "its session is closed";
  EXPECT_EQ(session.closeCode(), 1008);
  EXPECT_EQ(session.closeReason(), "token revoked");
  EXPECT_EQ(statusWith(supervisor_), 200u) << "tokens the file kept go on";
  EXPECT_EQ(WsClient::upgradeStatus(port(), withHeaders(bearer(screener_))), 401u);
}

TEST_F(TokenChangesTest, TheApiAddsATokenShownOnceAndRevokesItEverywhereAtOnce) {
  startPolling(0s);  // the file is read at start and by the API only: nothing here waits for a poll
  const auto added = httpRequest(port(), "POST", "/api/v1/tokens",
                                 json{{"user", "kim"}, {"role", "screener"}, {"note", "gate B"}}.dump(),
                                 "application/json", bearer(admin_));
  ASSERT_EQ(added.status, 201u) << added.body;
  EXPECT_EQ(added.header("Cache-Control"), "no-store");
  const json body = json::parse(added.body);
  const std::string token = body["token"];
  const std::string id = body["id"];
  EXPECT_EQ(session::tokenId(token), id);
  EXPECT_EQ(body["user"], "kim");
  EXPECT_EQ(body["note"], "gate B");
  EXPECT_EQ(body["recorded"], false) << "this server keeps no store";
  // The file holds its hash, never the token; the listing shows neither.
  EXPECT_NE(fileText().find(id), std::string::npos);
  EXPECT_EQ(fileText().find(token), std::string::npos);
  EXPECT_EQ(session::TokenStore::load(file()).size(), 4u);
  const auto listing = httpRequest(port(), "GET", "/api/v1/tokens", {}, {}, bearer(admin_));
  ASSERT_EQ(listing.status, 200u);
  EXPECT_EQ(json::parse(listing.body)["tokens"].size(), 4u);
  EXPECT_EQ(listing.body.find("argon2"), std::string::npos) << listing.body;

  // Used (and so remembered), logged in with, a session open by its cookie.
  ASSERT_EQ(statusWith(token), 200u);
  const std::string cookie = loginCookie(token);
  WsClient session(port(), withHeaders({{"Cookie", cookie}}));
  ASSERT_TRUE(session.nextOfType("hello", 5s));

  const auto revoked = httpRequest(port(), "DELETE", "/api/v1/tokens/" + id, {}, {}, bearer(admin_));
  ASSERT_EQ(revoked.status, 200u) << revoked.body;
  const json r = json::parse(revoked.body);
  EXPECT_EQ(r["user"], "kim");
  EXPECT_EQ(r["loginsEnded"], 1);
  EXPECT_EQ(r["sessionsClosed"], 1);
  EXPECT_EQ(statusWith(token), 401u) << "refused from the next request on";
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"Cookie", cookie}}).status, 401u);
  ASSERT_TRUE(session.waitClosed(5s));
  EXPECT_EQ(session.closeCode(), 1008);
  EXPECT_EQ(fileText().find(id), std::string::npos) << "the file no longer holds it";
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/tokens/" + id, {}, {}, bearer(admin_)).status, 404u);
  EXPECT_EQ(statusWith(screener_), 200u);
}

TEST_F(TokenChangesTest, SigningOutClosesTheSessionsOfThatLoginAtOnceAndNoOther) {
  startPolling(0s);
  // Two browsers signed in with the same token, and a client with the token itself.
  const std::string signingOut = loginCookie(screener_);
  const std::string staying = loginCookie(screener_);
  ASSERT_NE(signingOut, staying);
  WsClient ending(port(), withHeaders({{"Cookie", signingOut}}));
  WsClient other(port(), withHeaders({{"Cookie", staying}}));
  WsClient byToken(port(), withHeaders(bearer(screener_)));
  for (WsClient* session : {&ending, &other, &byToken}) ASSERT_TRUE(session->nextOfType("hello", 5s));

  const auto logout = httpRequest(port(), "POST", "/api/v1/logout", {}, "application/json", {{"Cookie", signingOut}});
  ASSERT_EQ(logout.status, 204u);
  // Closed by the sign-out itself: nothing more is sent on that session or asked with that cookie before.
  ASSERT_TRUE(ending.waitClosed(5s)) << "the session of the login signed out is closed";
  EXPECT_EQ(ending.closeCode(), 1008);
  EXPECT_EQ(ending.closeReason(), "signed out");
  EXPECT_TRUE(answers(other)) << "another login of the same token goes on";
  EXPECT_TRUE(answers(byToken)) << "the token itself goes on";
  EXPECT_EQ(whoamiWith(signingOut), 401u);
  EXPECT_EQ(whoamiWith(staying), 200u);
  EXPECT_EQ(WsClient::upgradeStatus(port(), withHeaders({{"Cookie", signingOut}})), 401u);

  // A cookie that names no login (ended already, or made up) ends nothing.
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/logout", {}, "application/json", {{"Cookie", signingOut}}).status,
            204u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/logout", {}, "application/json",
                        {{"Cookie", std::string(AccessConfig::kSessionCookie) + "=made-up"}})
                .status,
            204u);
  EXPECT_TRUE(answers(other));
  EXPECT_EQ(whoamiWith(staying), 200u);
}

TEST_F(TokenChangesTest, ASessionOpenedWithALoginClosesWhenTheLoginExpires) {
  constexpr auto kLifetime = 8s;  // two handshakes and a command round trip fit in it on a slow machine
  startPolling(0s, kLifetime);
  const std::string cookie = loginCookie(screener_);
  WsClient byLogin(port(), withHeaders({{"Cookie", cookie}}));
  WsClient byToken(port(), withHeaders(bearer(screener_)));
  ASSERT_TRUE(byLogin.nextOfType("hello", 5s));
  ASSERT_TRUE(byToken.nextOfType("hello", 5s));
  EXPECT_TRUE(answers(byLogin)) << "open while the login lasts";
  ASSERT_TRUE(byLogin.waitClosed(kLifetime + 5s)) << "closed at the login's expiry";
  EXPECT_EQ(byLogin.closeCode(), 1008);
  EXPECT_EQ(byLogin.closeReason(), "login expired");
  EXPECT_EQ(whoamiWith(cookie), 401u);
  EXPECT_TRUE(answers(byToken)) << "a session opened with the token has no login to expire";
}

TEST_F(TokenChangesTest, SupervisorsManageScreenerTokensOnlyAndBodiesAreChecked) {
  startPolling(0s);
  const auto post = [&](const std::string& who, const json& body) {
    return httpRequest(port(), "POST", "/api/v1/tokens", body.dump(), "application/json", bearer(who));
  };
  EXPECT_EQ(post(supervisor_, {{"user", "al"}, {"role", "admin"}}).status, 403u);
  EXPECT_EQ(post(supervisor_, {{"user", "bot"}, {"role", "automation"}}).status, 403u);
  const auto screenerToken = post(supervisor_, {{"user", "kai"}, {"role", "screener"}});
  ASSERT_EQ(screenerToken.status, 201u) << screenerToken.body;
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/tokens/" + session::tokenId(admin_), {}, {}, bearer(supervisor_))
                .status,
            403u);
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/tokens/" + json::parse(screenerToken.body)["id"].get<std::string>(),
                        {}, {}, bearer(supervisor_))
                .status,
            200u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/tokens", {}, {}, bearer(screener_)).status, 403u);
  EXPECT_EQ(post(screener_, {{"user", "x"}, {"role", "screener"}}).status, 403u);
  EXPECT_EQ(post(admin_, {{"user", "x"}}).status, 400u);
  EXPECT_EQ(post(admin_, {{"user", "x"}, {"role", "root"}}).status, 400u);
  EXPECT_EQ(post(admin_, {{"user", "bad name"}, {"role", "screener"}}).status, 400u);
  EXPECT_EQ(post(admin_, {{"user", "x"}, {"role", "screener"}, {"hash", "$argon2id$"}}).status, 400u);
  EXPECT_EQ(post(admin_, {{"user", "x"}, {"role", "screener"}, {"note", "a\nb"}}).status, 400u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/tokens", "[]", "application/json", bearer(admin_)).status, 400u);
  EXPECT_EQ(session::TokenStore::load(file()).size(), 3u) << "only the refused were tried; the one added is revoked";
  // A supervisor may end their own token.
  EXPECT_EQ(httpRequest(port(), "DELETE", "/api/v1/tokens/" + session::tokenId(supervisor_), {}, {},
                        bearer(supervisor_))
                .status,
            200u);
  EXPECT_EQ(statusWith(supervisor_), 401u);
}

TEST_F(TokenChangesTest, SighupReadsTheFileWhenPollingIsOff) {
  startPolling(0s);
  const std::string newcomer = session::newToken();
  writeTokens({{newcomer, "nia", "screener"}, {admin_, "ada", "admin"}});
  std::this_thread::sleep_for(1500ms);
  EXPECT_EQ(statusWith(newcomer), 401u) << "nothing looks at the file";
  server_->reloadTokens();
  EXPECT_EQ(statusWith(newcomer), 200u);
  EXPECT_EQ(statusWith(screener_), 401u);
}

TEST_F(TokenChangesTest, AFileThatDoesNotReadLeavesTheTokensAsTheyWere) {
  startPolling(1s);
  ASSERT_EQ(statusWith(screener_), 200u);
  testing::writeFile(dir_->path() / "tokens.json.new", R"({"tokens": [{"id": "x"}]})");
  std::filesystem::rename(dir_->path() / "tokens.json.new", file());
  std::this_thread::sleep_for(2500ms);
  EXPECT_EQ(statusWith(screener_), 200u) << "a broken file is not taken";
  const auto refused = httpRequest(port(), "POST", "/api/v1/tokens", json{{"user", "x"}, {"role", "screener"}}.dump(),
                                   "application/json", bearer(admin_));
  EXPECT_EQ(refused.status, 503u) << refused.body;
  EXPECT_EQ(json::parse(refused.body)["error"]["code"], "tokens_file_unusable");
  EXPECT_NE(refused.body.find("missing"), std::string::npos) << "the file's fault is named: " << refused.body;
  std::filesystem::remove(file());
  std::this_thread::sleep_for(2500ms);
  EXPECT_EQ(statusWith(screener_), 200u) << "nor is a file that went";
  writeTokens({{admin_, "ada", "admin"}});
  ASSERT_TRUE(testing::waitUntil([&] { return statusWith(screener_) == 401u; }, 10s)) << "a mended file is taken";
  EXPECT_EQ(statusWith(admin_), 200u);
}

TEST(AccessLogs, TokensAndCookiesNeverReachTheLog) {
  std::ostringstream captured;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(captured);
  const auto previous = spdlog::default_logger();
  auto logger = std::make_shared<spdlog::logger>("capture", sink);
  logger->set_level(spdlog::level::trace);
  spdlog::set_default_logger(logger);
  testing::TempDir dir("token-logs");
  const std::string token = session::newToken();
  testing::writeTokensFile(dir.path() / "tokens.json", {{token, "ada", "admin"}});
  {
    ServerConfig config = testing::smallServerConfig();
    config.access.mode = AuthMode::kTokens;
    config.access.tokensFile = dir.path() / "tokens.json";
    Server server(config);
    server.start();
    EXPECT_EQ(httpRequest(server.port(), "GET", "/api/v1/volumes?token=" + token, {}, {}, bearer(token)).status, 200u);
    const auto login = httpRequest(server.port(), "POST", "/api/v1/login", json{{"token", token}}.dump());
    ASSERT_EQ(login.status, 200u);
    const std::string cookie = login.header("Set-Cookie").substr(0, login.header("Set-Cookie").find(';'));
    WsClient::Options options;
    options.headers = {{"Cookie", cookie}};
    {
      WsClient client(server.port(), options);
      EXPECT_TRUE(client.nextOfType("hello", 5s));
    }
    httpRequest(server.port(), "GET", "/api/v1/whoami", {}, {}, {{"Authorization", "Bearer unveil_bad.guess"}});
    const std::string value = cookie.substr(cookie.find('=') + 1);
    server.stop();
    spdlog::set_default_logger(previous);
    const std::string log = captured.str();
    EXPECT_FALSE(log.empty());
    EXPECT_NE(log.find("GET"), std::string::npos) << "requests are logged at debug";
    EXPECT_EQ(log.find(token), std::string::npos) << log;
    EXPECT_EQ(log.find(value), std::string::npos) << log;
    EXPECT_EQ(log.find("unveil_bad.guess"), std::string::npos) << log;
  }
}

class ProxyAccessTest : public AccessTest {};

TEST_F(ProxyAccessTest, TheUserHeaderCountsOnlyFromTrustedProxies) {
  ServerConfig config = testing::smallServerConfig();
  config.access.mode = AuthMode::kProxy;
  config.access.trustedProxies = {parseNetwork("127.0.0.0/8")};
  start(config);
  const auto me = httpRequest(port(), "GET", "/api/v1/whoami", {}, {},
                              testing::as("sue", "supervisor"));
  ASSERT_EQ(me.status, 200u) << me.body;
  EXPECT_EQ(json::parse(me.body)["user"], "sue");
  EXPECT_EQ(json::parse(me.body)["role"], "supervisor");
  EXPECT_EQ(json::parse(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"X-Forwarded-User", "sam"}}).body)["role"],
            "screener");
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami").status, 401u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {},
                        testing::as("sue", "root"))
                .status,
            401u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/whoami", {}, {}, {{"X-Forwarded-User", "bad user"}}).status, 401u);
}

TEST_F(ProxyAccessTest, AnUntrustedPeerCannotClaimAUser) {
  ServerConfig config = testing::smallServerConfig();
  config.access.mode = AuthMode::kProxy;
  config.access.trustedProxies = {parseNetwork("10.9.8.7"), parseNetwork("fd00::/8")};
  start(config);
  const auto claimed = httpRequest(port(), "GET", "/api/v1/volumes", {}, {},
                                   testing::as("admin", "admin"));
  EXPECT_EQ(claimed.status, 401u) << claimed.body;
}

TEST(AccessNetworks, PrefixesMatchAddresses) {
  namespace ip = boost::asio::ip;
  EXPECT_TRUE(parseNetwork("10.0.0.0/8").contains(ip::make_address("10.200.3.4")));
  EXPECT_FALSE(parseNetwork("10.0.0.0/8").contains(ip::make_address("11.0.0.1")));
  EXPECT_TRUE(parseNetwork("192.168.1.7").contains(ip::make_address("192.168.1.7")));
  EXPECT_FALSE(parseNetwork("192.168.1.7").contains(ip::make_address("192.168.1.8")));
  EXPECT_TRUE(parseNetwork("127.0.0.1").contains(ip::make_address("::ffff:127.0.0.1")));
  EXPECT_TRUE(parseNetwork("fd00::/8").contains(ip::make_address("fd12::1")));
  EXPECT_FALSE(parseNetwork("fd00::/8").contains(ip::make_address("10.0.0.1")));
  EXPECT_TRUE(parseNetwork("0.0.0.0/0").contains(ip::make_address("8.8.8.8")));
  for (const char* bad : {"", "10.0.0.0/33", "10.0.0.0/x", "host.example", "::/129", "1.2.3.4/"}) {
    EXPECT_THROW(parseNetwork(bad), std::invalid_argument) << bad;
  }
}

}  // namespace
}  // namespace unveil::server

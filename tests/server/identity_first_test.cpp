// Identity before the body, over real sockets: a request whose caller the route does not take is answered from its
// header (the body is never sent here, so an answer proves it was not waited for), bodies come out of the memory
// budget before they are read, and failed sign-ins lock out only the failing token.
#include <gtest/gtest.h>

#include <chrono>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include "server/server.h"
#include "server_test_util.h"
#include "session/access.h"
#include "session/screening_service.h"
#include "session/services.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::RawConnection;

unsigned statusOf(const std::string& response) {
  if (!response.starts_with("HTTP/1.1 ")) return 0;
  return static_cast<unsigned>(std::stoi(response.substr(9, 3)));
}

std::string uploadHeader(std::uint64_t contentLength, const std::string& extra = {}) {
  return "POST /api/v1/volumes?format=nrrd HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/octet-stream\r\n"
         "Content-Length: " +
         std::to_string(contentLength) + "\r\n" + extra + "\r\n";
}

class IdentityFirstTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::make_unique<testing::TempDir>("identity-first");
    screener_ = session::newToken();
    admin_ = session::newToken();
    other_ = session::newToken();
    testing::writeTokensFile(dir_->path() / "tokens.json",
                             {{screener_, "sam", "screener"}, {admin_, "ada", "admin"}, {other_, "oli", "screener"}});
  }
  void start(std::uint64_t volumeMemoryBytes = 0) {
    ServerConfig config = testing::smallServerConfig();
    config.access.mode = AuthMode::kTokens;
    config.access.tokensFile = dir_->path() / "tokens.json";
    config.access.maxAuthFailures = 3;
    if (volumeMemoryBytes != 0) config.limits.maxVolumeMemoryBytes = volumeMemoryBytes;
    server_ = std::make_unique<Server>(std::move(config));
    server_->start();
  }
  std::uint16_t port() const { return server_->port(); }
  static std::string bearer(const std::string& token) { return "Authorization: Bearer " + token + "\r\n"; }

  std::unique_ptr<testing::TempDir> dir_;
  std::unique_ptr<Server> server_;
  std::string screener_;
  std::string admin_;
  std::string other_;
};

TEST_F(IdentityFirstTest, AnUnauthenticatedUploadIsRefusedBeforeItsBody) {
  start();
  RawConnection client(port());
  ASSERT_TRUE(client.connected());
  // 500 MiB announced, not a byte of it sent: the answer can only come from the header.
  client.send(uploadHeader(500ull << 20));
  const std::string response = client.readResponseHeader(10s);
  EXPECT_EQ(statusOf(response), 401u) << response;
  EXPECT_NE(response.find("Connection: close"), std::string::npos) << response;
}

TEST_F(IdentityFirstTest, AWrongTokenAndAWrongRoleAreRefusedBeforeTheBody) {
  start();
  std::string forged = admin_;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  {
    RawConnection client(port());
    client.send(uploadHeader(500ull << 20, bearer(forged)));
    const std::string response = client.readResponseHeader(10s);
    EXPECT_EQ(statusOf(response), 401u) << response;
  }
  {
    // A screener may not upload: 403 from the header, whatever the body would have been.
    RawConnection client(port());
    client.send(uploadHeader(500ull << 20, bearer(screener_)));
    const std::string response = client.readResponseHeader(10s);
    EXPECT_EQ(statusOf(response), 403u) << response;
  }
  {
    // No route, no body read either.
    RawConnection client(port());
    client.send("POST /api/v1/nowhere HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 1000000\r\n" + bearer(admin_) +
                "\r\n");
    EXPECT_EQ(statusOf(client.readResponseHeader(10s)), 404u);
  }
  // A request without a body keeps its connection usable: the same answers as before for ordinary clients.
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes").status, 401u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(screener_)).status, 200u);
}

TEST_F(IdentityFirstTest, ABodyBeyondTheMemoryBudgetIsRefusedBeforeItIsRead) {
  // The 48^3 demo bag (221,184 bytes) and 100,000 bytes to spare.
  start(48 * 48 * 48 * 2 + 100'000);
  {
    RawConnection client(port());
    client.send(uploadHeader(400'000, bearer(admin_)));
    const std::string response = client.readResponseHeader(10s);
    EXPECT_EQ(statusOf(response), 503u) << response;
    EXPECT_NE(response.find("Retry-After"), std::string::npos) << response;
  }
  const auto metrics = httpRequest(port(), "GET", "/api/v1/metrics", {}, {}, testing::bearer(admin_));
  EXPECT_NE(metrics.body.find("unveil_http_bodies_refused_for_memory_total 1\n"), std::string::npos);
  // A body that fits is read and handled, and its bytes come back once it is answered.
  const std::uint64_t before = server_->services().volumeMemory().usedBytes();
  const std::string nrrd = testing::makeNrrdBytes(8);
  const auto upload = httpRequest(port(), "POST", "/api/v1/volumes?format=nrrd&id=ramp", nrrd,
                                  "application/octet-stream", testing::bearer(admin_));
  ASSERT_EQ(upload.status, 201u) << upload.body;
  const std::uint64_t volumeBytes = json::parse(upload.body)["memoryBytes"].get<std::uint64_t>();
  EXPECT_TRUE(
      testing::waitUntil([&] { return server_->services().volumeMemory().usedBytes() == before + volumeBytes; }, 10s))
      << server_->services().volumeMemory().usedBytes() << " used, " << before << " + " << volumeBytes << " expected";
}

TEST_F(IdentityFirstTest, AChunkedBodyReservesItsRoutesLimitBeforeItIsRead) {
  // No Content-Length to reserve: a chunked upload takes the upload limit (512 MiB), far beyond this budget.
  start(48 * 48 * 48 * 2 + 100'000);
  RawConnection client(port());
  client.send("POST /api/v1/volumes?format=nrrd HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/octet-stream\r\n"
              "Transfer-Encoding: chunked\r\n" +
              bearer(admin_) + "\r\n");
  const std::string response = client.readResponseHeader(10s);
  EXPECT_EQ(statusOf(response), 503u) << response;
  EXPECT_NE(response.find("Retry-After"), std::string::npos) << response;
}

TEST_F(IdentityFirstTest, ALoginBesideAKnownBearerTokenSignsInWithItsBodysToken) {
  start();
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(admin_)).status, 200u);
  // The header's token is known; the body's is checked as a login's, and it is the body's that signs in.
  const auto login = httpRequest(port(), "POST", "/api/v1/login", json{{"token", other_}}.dump(), "application/json",
                                 testing::bearer(admin_));
  ASSERT_EQ(login.status, 200u) << login.body;
  EXPECT_EQ(json::parse(login.body)["user"], "oli");
  std::string forged = screener_;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/login", json{{"token", forged}}.dump(), "application/json",
                        testing::bearer(admin_))
                .status,
            401u);
}

TEST_F(IdentityFirstTest, FailuresLockOutTheFailingTokenOnlyAndAreCounted) {
  start();
  // The screener's token verified once, before anyone fails.
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(screener_)).status, 200u);
  std::string forged = other_;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  for (int i = 0; i < 3; ++i) {
    forged[forged.size() - 2] = static_cast<char>('a' + i);  // a new guess each time, each costing a hash
    EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(forged)).status, 401u);
  }
  // That token id is locked for this address, even with its right secret...
  const auto blocked = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(other_));
  EXPECT_EQ(blocked.status, 429u) << blocked.body;
  EXPECT_FALSE(blocked.header("Retry-After").empty());
  // ...and a login with it too; but another token, seen before or not, goes through.
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/login", json{{"token", other_}}.dump()).status, 429u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(screener_)).status, 200u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(admin_)).status, 200u);
  const auto metrics = httpRequest(port(), "GET", "/api/v1/metrics", {}, {}, testing::bearer(admin_));
  EXPECT_NE(metrics.body.find("unveil_sign_ins_refused_total 3\n"), std::string::npos) << metrics.body;
}

TEST_F(IdentityFirstTest, ConcurrentWrongSecretsForOneTokenIdHoldOneCheck) {
  start();
  // Sixteen distinct wrong secrets for one token id at once: at most one hash runs for that id at a time, the
  // others are told to retry (429) instead of queueing behind it; none is served.
  std::vector<std::thread> threads;
  std::vector<unsigned> statuses(16);
  for (std::size_t i = 0; i < statuses.size(); ++i) {
    threads.emplace_back([&, i] {
      std::string forged = other_;
      forged.back() = static_cast<char>('a' + i % 26);
      forged[forged.size() - 2] = static_cast<char>('A' + i % 26);
      statuses[i] = httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(forged)).status;
    });
  }
  for (auto& thread : threads) thread.join();
  int refused = 0;
  for (const unsigned status : statuses) {
    EXPECT_TRUE(status == 401u || status == 429u) << status;
    refused += status == 401u ? 1 : 0;
  }
  EXPECT_GE(refused, 1);
  // Meanwhile and after, a valid token is answered.
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(admin_)).status, 200u);
}

TEST_F(IdentityFirstTest, SignInsDecidedByAHashAndSignOutsAreAudited) {
  ServerConfig config = testing::smallServerConfig();
  config.access.mode = AuthMode::kTokens;
  config.access.tokensFile = dir_->path() / "tokens.json";
  config.screening.storeSpec = "sqlite:" + (dir_->path() / "screening.db").string();
  config.screening.uploadDir = dir_->path() / "bags";
  config.screening.inboxPoll = std::chrono::hours(1);
  config.screening.sweepInterval = std::chrono::hours(1);
  server_ = std::make_unique<Server>(std::move(config));
  server_->start();
  std::string forged = other_;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(forged)).status, 401u);
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(screener_)).status, 200u);
  // From memory now: no second record.
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer(screener_)).status, 200u);
  const auto login = httpRequest(port(), "POST", "/api/v1/login", json{{"token", admin_}}.dump());
  EXPECT_EQ(login.status, 200u);
  const std::string cookie = login.header("Set-Cookie").substr(0, login.header("Set-Cookie").find(';'));
  // Signing out with it is a record; with a cookie that names no login (ended already) it is none.
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/logout", {}, {}, {{"Cookie", cookie}}).status, 204u);
  }
  // An id the store does not hold costs nothing and is not recorded.
  EXPECT_EQ(httpRequest(port(), "GET", "/api/v1/volumes", {}, {}, testing::bearer("unveil_nobody.secret")).status, 401u);
  session::ScreeningService& screening = *server_->screening();
  screening.flushAudit();
  std::vector<json> signIns;
  std::vector<screening::AuditRecord> signOuts;
  screening::AuditFilter filter;
  filter.limit = screening::kMaxPageLimit;
  for (const auto& record : screening.store().listAudit(filter)) {
    if (record.action == "access.sign_in") signIns.push_back(json::parse(record.payload));
    if (record.action == "access.sign_out") signOuts.push_back(record);
  }
  ASSERT_EQ(signIns.size(), 3u) << json(signIns).dump();
  EXPECT_EQ(signIns[0]["outcome"], "failure");
  EXPECT_EQ(signIns[0]["claimed"], session::tokenId(other_));
  EXPECT_EQ(signIns[0]["reason"], "wrong secret");
  EXPECT_EQ(signIns[1]["outcome"], "success");
  EXPECT_EQ(signIns[1]["user"], "sam");
  EXPECT_EQ(signIns[1]["method"], "token");
  EXPECT_EQ(signIns[2]["user"], "ada");
  EXPECT_EQ(signIns[2]["method"], "login");
  ASSERT_EQ(signOuts.size(), 1u);
  EXPECT_EQ(signOuts[0].user, "ada");
  EXPECT_EQ(json::parse(signOuts[0].payload),
            (json{{"source", "127.0.0.1"}, {"user", "ada"}, {"role", "admin"}, {"sessionsClosed", 0}}));
  EXPECT_EQ(signOuts[0].payload.find(cookie.substr(cookie.find('=') + 1)), std::string::npos) << "never the cookie";
}

TEST(IdentityFirstProxyTest, TwoUserHeadersFromTheProxyAreRefused) {
  ServerConfig config = testing::smallServerConfig();
  config.access.mode = AuthMode::kProxy;
  config.access.trustedProxies = {parseNetwork("127.0.0.1")};
  Server server(config);
  server.start();
  const auto whoami = [&](const std::string& headers) {
    RawConnection client(server.port());
    client.send("GET /api/v1/whoami HTTP/1.1\r\nHost: 127.0.0.1\r\n" + headers + "Connection: close\r\n\r\n");
    return statusOf(client.readResponseHeader(10s));
  };
  EXPECT_EQ(whoami("X-Forwarded-User: ada\r\n"), 200u);
  // A proxy that passes a client's own header on beside its own: neither can be believed.
  EXPECT_EQ(whoami("X-Forwarded-User: ada\r\nX-Forwarded-User: mallory\r\n"), 401u);
  EXPECT_EQ(whoami("X-Forwarded-User: ada\r\nX-Forwarded-Role: screener\r\nX-Forwarded-Role: admin\r\n"), 401u);
  server.stop();
}

// The log of a server started with `config` and stopped at once.
std::string startLog(ServerConfig config) {
  std::ostringstream captured;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(captured);
  const auto previous = spdlog::default_logger();
  auto logger = std::make_shared<spdlog::logger>("capture", sink);
  logger->set_level(spdlog::level::info);
  spdlog::set_default_logger(logger);
  {
    Server server(std::move(config));
    server.start();
    server.stop();
  }
  spdlog::set_default_logger(previous);
  return captured.str();
}

TEST(IdentityFirstWarnings, OpenTrustAndCleartextCredentialsAreWarnedAboutAtStart) {
  ServerConfig everyone = testing::smallServerConfig();
  everyone.access.mode = AuthMode::kProxy;
  everyone.access.trustedProxies = {parseNetwork("0.0.0.0/0")};
  EXPECT_NE(startLog(everyone).find("trusts every address"), std::string::npos);
  ServerConfig narrow = everyone;
  narrow.access.trustedProxies = {parseNetwork("127.0.0.1")};
  EXPECT_EQ(startLog(narrow).find("trusts every address"), std::string::npos);
  // Off loopback with a proxy's sign-in and no TLS: the port is bound to every address for a moment, nothing sent.
  ServerConfig open = narrow;
  open.bindAddress = "0.0.0.0";
  EXPECT_NE(startLog(open).find("without TLS"), std::string::npos);
  EXPECT_EQ(startLog(narrow).find("without TLS"), std::string::npos) << "loopback needs no TLS";
}

}  // namespace
}  // namespace unveil::server

// The REST API over real sockets on 127.0.0.1 (ephemeral port): images, limits enforced by the transport,
// session admission and shutdown.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <filesystem>

#include "render/image/image.h"
#include "server/server.h"
#include "server_test_util.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::WsClient;

class RestIntegrationTest : public ::testing::Test {
 protected:
  void start(ServerConfig config = testing::smallServerConfig()) {
    server_ = std::make_unique<Server>(config);
    server_->start();
    port_ = server_->port();
  }
  std::unique_ptr<Server> server_;
  std::uint16_t port_ = 0;
};

TEST_F(RestIntegrationTest, RenderReturnsAJpegOfTheAskedSize) {
  start();
  ASSERT_NE(port_, 0);
  const auto res = httpRequest(port_, "POST", "/api/v1/render",
                               R"({"volume": "demo-bag", "width": 80, "height": 56, "quality": 75,
                                   "camera": {"eye": [300, -900, 500], "center": [300, 300, 300]},
                                   "lens": {"centerPx": [40, 28], "radiusPx": 20, "target": [300, 300, 300]}})");
  ASSERT_EQ(res.status, 200u) << res.body;
  EXPECT_EQ(res.contentType, "image/jpeg");
  EXPECT_FALSE(res.header("X-Render-Ms").empty());
  EXPECT_FALSE(res.header("X-Encode-Ms").empty());
  const ImageRgba8 image =
      decodeJpeg(std::span(reinterpret_cast<const std::uint8_t*>(res.body.data()), res.body.size()));
  EXPECT_EQ(image.width, 80);
  EXPECT_EQ(image.height, 56);
}

TEST_F(RestIntegrationTest, HealthPlaceholderAndOpenApi) {
  start();
  const auto health = httpRequest(port_, "GET", "/api/v1/health");
  ASSERT_EQ(health.status, 200u);
  EXPECT_EQ(json::parse(health.body)["volumes"], 1);
  const auto page = httpRequest(port_, "GET", "/");
  EXPECT_EQ(page.status, 200u);
  EXPECT_EQ(page.contentType, "text/html; charset=utf-8");
  const auto doc = httpRequest(port_, "GET", "/api/v1/openapi.json");
  EXPECT_EQ(doc.status, 200u);
  EXPECT_TRUE(json::parse(doc.body).contains("paths"));
  EXPECT_EQ(httpRequest(port_, "GET", "/api/v1/session").status, 426u);
}

TEST_F(RestIntegrationTest, OversizedBodyGets413) {
  start();
  const auto res = httpRequest(port_, "POST", "/api/v1/render", std::string((1u << 20) + 1, ' '));
  EXPECT_EQ(res.status, 413u);
  EXPECT_EQ(json::parse(res.body)["error"]["code"], "too_large");
}

TEST_F(RestIntegrationTest, OversizedHeadersGet431) {
  start();
  const auto res = httpRequest(port_, "GET", "/api/v1/health", {}, {}, {{"X-Padding", std::string(20000, 'a')}});
  EXPECT_EQ(res.status, 431u);
}

TEST_F(RestIntegrationTest, UploadOverTheLimitGets413) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.maxUploadBytes = 4096;
  start(config);
  const auto res = httpRequest(port_, "POST", "/api/v1/volumes?format=nrrd", testing::makeNrrdBytes(20),
                               "application/octet-stream");
  EXPECT_EQ(res.status, 413u);
  const auto ok = httpRequest(port_, "POST", "/api/v1/volumes?format=nrrd&id=small", testing::makeNrrdBytes(8),
                              "application/octet-stream");
  EXPECT_EQ(ok.status, 201u) << ok.body;
}

// Uploads are decoded by `unveil decode`: a decode past its deadline is killed and answered invalid_volume with
// the reason, the server goes on serving, and the next upload decodes.
TEST_F(RestIntegrationTest, UploadWhoseDecoderOverstaysIsInvalidVolumeAndTheServerGoesOn) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.decode.deadline = 1ms;
  start(config);
  const auto slow = httpRequest(port_, "POST", "/api/v1/volumes?format=nrrd", testing::makeNrrdBytes(16),
                                "application/octet-stream");
  EXPECT_EQ(slow.status, 400u) << slow.body;
  const json error = json::parse(slow.body)["error"];
  EXPECT_EQ(error["code"], "invalid_volume");
  EXPECT_NE(error["message"].get<std::string>().find("did not finish within 1 ms"), std::string::npos) << slow.body;
  EXPECT_EQ(error["message"].get<std::string>().find("unveil-upload"), std::string::npos) << "names the temp file";
  EXPECT_EQ(httpRequest(port_, "GET", "/api/v1/health").status, 200u);
  server_->stop();
  config.limits.decode.deadline = DecodeSettings::kDefaultDeadline;
  start(config);
  const auto ok = httpRequest(port_, "POST", "/api/v1/volumes?format=nrrd&id=small", testing::makeNrrdBytes(16),
                              "application/octet-stream");
  ASSERT_EQ(ok.status, 201u) << ok.body;
  EXPECT_EQ(json::parse(ok.body)["dims"], json::array({16, 16, 16}));
}

TEST_F(RestIntegrationTest, LoadsTheDataDirectoryAtStartSkippingBadFiles) {
  testing::TempDir data("rest-data");
  testing::writeFile(data.path() / "good.nrrd", testing::makeNrrdBytes(8));
  testing::writeFile(data.path() / "broken.nrrd", "NRRD0004\nsizes: banana\n\n");
  ServerConfig config = testing::smallServerConfig();
  config.dataDir = data.path();
  start(config);
  const json list = json::parse(httpRequest(port_, "GET", "/api/v1/volumes").body);
  ASSERT_EQ(list["volumes"].size(), 2u);
  EXPECT_EQ(list["volumes"][0]["id"], "demo-bag");
  EXPECT_EQ(list["volumes"][1]["id"], "good");
}

TEST_F(RestIntegrationTest, SessionLimitAndPathsAreEnforcedAtTheUpgrade) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.maxSessions = 1;
  start(config);
  WsClient first(port_);
  ASSERT_TRUE(first.nextOfType("hello", 5s));
  EXPECT_ANY_THROW(WsClient second(port_));
  EXPECT_EQ(server_->metrics().sessionsRejected.load(), 1u);
  WsClient::Options wrongPath;
  wrongPath.target = "/elsewhere";
  EXPECT_ANY_THROW(WsClient(port_, wrongPath));
}

TEST_F(RestIntegrationTest, ShutdownClosesSessionsWithGoingAway) {
  start();
  WsClient client(port_);
  ASSERT_TRUE(client.nextOfType("hello", 5s));
  client.send(R"({"type": "open", "id": 1, "volume": "demo-bag", "width": 64, "height": 48})");
  ASSERT_TRUE(client.nextFrame(10s));
  server_->stop();
  ASSERT_TRUE(client.waitClosed(5s));
  EXPECT_EQ(client.closeCode(), 1001);
  EXPECT_EQ(client.closeReason(), "server shutting down");
}

TEST_F(RestIntegrationTest, TakenPortFailsToStartWithoutHarm) {
  start();
  ServerConfig config = testing::smallServerConfig();
  config.port = port_;
  Server second(config);
  EXPECT_THROW(second.start(), std::exception);
  EXPECT_EQ(httpRequest(port_, "GET", "/api/v1/health").status, 200u);
}

// Out of file descriptors, the accept loop logs, backs off and carries on once descriptors are free again.
TEST_F(RestIntegrationTest, AcceptLoopSurvivesRunningOutOfDescriptors) {
  start();
  rlimit original{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &original), 0);
  std::size_t open = 0;
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/fd")) {
    (void)entry;
    ++open;
  }
  rlimit tight = original;
  tight.rlim_cur = open + 12;
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &tight), 0);
  // Connections the kernel completes but the server cannot accept: each accepted one costs a descriptor too.
  std::vector<int> clients;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(port_);
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  for (int i = 0; i < 64; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0) break;
    clients.push_back(fd);
    if (::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) break;
  }
  const bool sawErrors = testing::waitUntil([&] { return server_->metrics().acceptErrors.load() > 0; }, 5s);
  for (const int fd : clients) ::close(fd);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &original), 0);
  EXPECT_TRUE(sawErrors) << "the descriptor limit was never reached";
  // Served again once descriptors are back (the backoff is at most a second).
  const auto res = httpRequest(port_, "GET", "/api/v1/health");
  EXPECT_EQ(res.status, 200u);
}

}  // namespace
}  // namespace unveil::server

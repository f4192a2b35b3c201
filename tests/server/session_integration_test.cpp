// WebSocket sessions against the real server on loopback: frames and their header, the lens animation, errors that
// keep the session, limits that close it, a client that stops reading, many sessions at once, volume deletion, the
// first frame of a volume that waits for none of the CPU's tables.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "render/frame.h"
#include "render/image/image.h"
#include "render/volume/skip_grid.h"
#include "server/server.h"
#include "session/services.h"
#include "session/view_conversion.h"
#include "server_test_util.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using protocol::FrameHeader;
using testing::WsClient;

constexpr int kWidth = 96;
constexpr int kHeight = 72;

std::string openCommand(int id = 1, int width = kWidth, int height = kHeight) {
  return R"({"type": "open", "id": )" + std::to_string(id) + R"(, "volume": "demo-bag", "width": )" +
         std::to_string(width) + R"(, "height": )" + std::to_string(height) + "}";
}

class SessionIntegrationTest : public ::testing::Test {
 protected:
  void start(ServerConfig config = testing::smallServerConfig()) {
    server_ = std::make_unique<Server>(config);
    server_->start();
  }
  std::uint16_t port() const { return server_->port(); }

  // Opens the demo and reads frames until the still frame that ends the opening.
  static void openAndSettle(WsClient& client) {
    ASSERT_TRUE(client.nextOfType("hello", 5s));
    client.send(openCommand());
    while (true) {
      auto frame = client.nextFrame(10s);
      ASSERT_TRUE(frame) << "no frame after open";
      if (frame->header().flags & FrameHeader::kStill) return;
    }
  }

  // A client with a 4 KiB receive buffer opens the demo at 160x120 (JPEG quality 100: large frames), takes the
  // first frame and stops reading.
  static void openThenStopReading(WsClient& client) {
    ASSERT_TRUE(client.nextOfType("hello", 5s));
    client.send(R"({"type": "quality", "id": 1, "interactive": {"jpegQuality": 100, "scale": 1}, "still": {"jpegQuality": 100}})");
    client.send(openCommand(2, 160, 120));
    ASSERT_TRUE(client.nextFrame(10s));
    client.pauseReading();
  }

  // Input keeps coming while nothing is read (every command wants a frame), `pause` apart, until the server holds
  // no session or 20 s have passed. Returns whether it closed the client; `sent` counts the commands.
  bool sendUntilClosed(WsClient& client, std::chrono::milliseconds pause, std::uint64_t& sent) {
    sent = 0;
    return testing::waitUntil(
        [&] {
          std::this_thread::sleep_for(pause);
          client.send(R"({"type": "camera", "id": )" + std::to_string(3 + sent++) + R"(, "orbit": [2, 0]})");
          return server_->sessions().size() == 0;
        },
        20s);
  }

  static WsClient::Options smallReceiveBuffer() {
    WsClient::Options options;
    options.receiveBufferBytes = 4096;
    return options;
  }

  std::unique_ptr<Server> server_;
};

TEST_F(SessionIntegrationTest, OpenSendsStateAndFrames) {
  start();
  WsClient client(port());
  const auto hello = client.nextOfType("hello", 5s);
  ASSERT_TRUE(hello);
  EXPECT_EQ((*hello)["volumes"], json::array({"demo-bag"}));
  EXPECT_EQ((*hello)["limits"]["commandBytes"], 65536);
  client.send(openCommand(7));
  const auto state = client.nextOfType("state", 10s);
  ASSERT_TRUE(state);
  EXPECT_EQ((*state)["id"], 7);
  EXPECT_EQ((*state)["view"]["width"], kWidth);

  const auto first = client.nextFrame(10s);
  ASSERT_TRUE(first);
  const FrameHeader h = first->header();
  EXPECT_TRUE(h.flags & FrameHeader::kInteractive);
  EXPECT_EQ(h.lastCommandId, 7u);
  EXPECT_EQ(h.viewWidth, kWidth);
  EXPECT_EQ(h.imageWidth, kWidth / 2);
  EXPECT_EQ(h.frameId, 1u);
  const auto payload = std::span(first->bytes).subspan(FrameHeader::kBytes);
  const ImageRgba8 image = decodeJpeg(payload);
  EXPECT_EQ(image.width, h.imageWidth);
  EXPECT_EQ(image.height, h.imageHeight);

  const auto still = client.nextFrame(10s);
  ASSERT_TRUE(still);
  EXPECT_TRUE(still->header().flags & FrameHeader::kStill);
  EXPECT_EQ(still->header().imageWidth, kWidth);
  EXPECT_EQ(still->header().jpegQuality, protocol::QualitySettings::kDefaultStillJpegQuality);
  // An idle session renders nothing.
  EXPECT_FALSE(client.nextFrame(400ms));
}

// The first frame of a volume just opened is interactive and waits for none of the CPU backend's tables (normals,
// cell distances); the next frame builds them, interactive or still.
TEST_F(SessionIntegrationTest, TheFirstFrameWaitsForNoTablesAndTheNextBuildsThem) {
  ServerConfig config = testing::smallServerConfig();
  config.timing.stillDelay = 1500ms;  // long enough that the still frame cannot come before the checks
  start(config);
  const session::VolumeHandle demo = server_->services().volumes().find("demo-bag");
  ASSERT_TRUE(demo);
  const RenderView view = session::defaultView(*demo, kWidth, kHeight);
  ASSERT_TRUE(view.shading.enabled) << "the default view shades, so a still frame needs the normals";
  const PreparedFrame frame = prepareFrame(demo->loaded.volume, &demo->loaded.ranges, view);
  const int level = clearCellLevel(frame.params.transferFunction.visibleFrom);
  ASSERT_FALSE(demo->loaded.unitNormalsBuilt());
  WsClient client(port());
  ASSERT_TRUE(client.nextOfType("hello", 5s));
  client.send(openCommand());
  const auto first = client.nextFrame(10s);
  ASSERT_TRUE(first);
  EXPECT_TRUE(first->header().flags & FrameHeader::kInteractive);
  EXPECT_FALSE(demo->loaded.unitNormalsBuilt());
  EXPECT_FALSE(demo->loaded.clearDistancesBuilt(level));
  // The input goes on: the next frame is interactive too, and it waits for the tables (a screener who never pauses
  // gets them all the same).
  client.send(R"({"type": "camera", "id": 2, "orbit": [1, 0]})");
  const auto second = client.nextFrame(10s);
  ASSERT_TRUE(second);
  EXPECT_TRUE(second->header().flags & FrameHeader::kInteractive);
  EXPECT_EQ(second->header().lastCommandId, 2u);
  EXPECT_TRUE(demo->loaded.unitNormalsBuilt());
  EXPECT_TRUE(demo->loaded.clearDistancesBuilt(level));
  const auto still = client.nextFrame(10s);
  ASSERT_TRUE(still);
  EXPECT_TRUE(still->header().flags & FrameHeader::kStill);
}

TEST_F(SessionIntegrationTest, LensSelectPicksAnimatesThenStops) {
  // The animation runs on the clock: long enough for three frames of it however slowly each is made.
  ServerConfig config = testing::smallServerConfig();
  config.timing.lensOpenDuration = std::chrono::seconds(2);
  start(config);
  WsClient client(port());
  openAndSettle(client);
  const int px = static_cast<int>(std::lround(kWidth * testing::kBatteryX));
  const int py = static_cast<int>(std::lround(kHeight * testing::kBatteryY));
  client.send(R"({"type": "lens.select", "id": 2, "px": [)" + std::to_string(px) + ", " + std::to_string(py) + "]}");
  const auto picked = client.nextOfType("picked", 10s);
  ASSERT_TRUE(picked);
  EXPECT_EQ((*picked)["id"], 2);
  ASSERT_TRUE((*picked)["hit"].get<bool>());
  EXPECT_EQ((*picked)["lens"]["centerPx"], json::array({px, py}));

  int animationFrames = 0;
  while (true) {
    auto frame = client.nextFrame(10s);
    ASSERT_TRUE(frame) << "the animation never ended";
    const FrameHeader h = frame->header();
    EXPECT_TRUE(h.flags & FrameHeader::kLensOpen);
    EXPECT_EQ(h.lastCommandId, 2u);
    if (h.flags & FrameHeader::kLensAnimating) ++animationFrames;
    if (h.flags & FrameHeader::kStill) break;
  }
  EXPECT_GE(animationFrames, 3);
  // Settled: nothing more is rendered.
  EXPECT_FALSE(client.nextFrame(500ms));

  client.send(R"({"type": "lens.close", "id": 3})");
  while (true) {
    auto frame = client.nextFrame(10s);
    ASSERT_TRUE(frame);
    if (frame->header().flags & FrameHeader::kStill) {
      EXPECT_FALSE(frame->header().flags & FrameHeader::kLensOpen);
      break;
    }
  }
}

TEST_F(SessionIntegrationTest, MalformedCommandGetsAnErrorAndTheSessionGoesOn) {
  start();
  WsClient client(port());
  openAndSettle(client);
  client.send("{this is not json");
  auto error = client.nextOfType("error", 5s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "invalid_json");
  EXPECT_TRUE((*error)["id"].is_null());

  client.send(R"({"type": "lens.radius", "id": 5, "radiusPx": 100, "deltaPx": 4})");
  error = client.nextOfType("error", 5s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["id"], 5);
  EXPECT_EQ((*error)["error"]["field"], "deltaPx");

  client.sendBinary({1, 2, 3});
  error = client.nextOfType("error", 5s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "unsupported_message");

  client.send(R"({"type": "camera", "id": 6, "orbit": [10, 0]})");
  const auto frame = client.nextFrame(10s);
  ASSERT_TRUE(frame);
  EXPECT_EQ(frame->header().lastCommandId, 6u);
}

TEST_F(SessionIntegrationTest, DeeplyNestedMessageGetsAnError) {
  start();
  WsClient client(port());
  openAndSettle(client);
  client.send(std::string(5000, '[') + std::string(5000, ']'));
  const auto error = client.nextOfType("error", 5s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "too_deep");
  client.send(R"({"type": "camera", "id": 2, "zoom": 1.1})");
  const auto state = client.nextOfType("state", 5s);
  ASSERT_TRUE(state);
  EXPECT_EQ((*state)["id"], 2);
}

TEST_F(SessionIntegrationTest, OversizedMessageClosesWithAReason) {
  start();
  WsClient client(port());
  ASSERT_TRUE(client.nextOfType("hello", 5s));
  client.send(R"({"type": "open", "id": 1, "volume": ")" + std::string(70 * 1024, 'x') + R"(", "width": 64, "height": 64})");
  ASSERT_TRUE(client.waitClosed(5s));
  EXPECT_EQ(client.closeCode(), 1009);
  EXPECT_NE(client.closeReason().find("65536"), std::string::npos) << client.closeReason();
  EXPECT_EQ(server_->metrics().oversizeCloses.load(), 1u);
}

TEST_F(SessionIntegrationTest, CommandFloodIsRateLimited) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.maxCommandsPerSecond = 20;
  start(config);
  WsClient client(port());
  openAndSettle(client);
  for (int i = 0; i < 60; ++i) client.send(R"({"type": "camera", "id": 9, "orbit": [1, 0]})");
  const auto error = client.nextOfType("error", 5s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "rate_limited");
  ASSERT_TRUE(client.waitClosed(5s));
  EXPECT_EQ(client.closeCode(), 1008);
}

TEST_F(SessionIntegrationTest, ClientThatStopsReadingIsBoundedThenClosed) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.writeStallTimeout = 300ms;
  config.limits.socketSendBufferBytes = 4096;
  // Commands come as fast as the test can send them: the write stall, not the command rate, is to close it.
  config.limits.maxCommandsPerSecond = 1'000'000;
  start(config);
  WsClient client(port(), smallReceiveBuffer());
  openThenStopReading(client);
  std::uint64_t sent = 0;
  ASSERT_TRUE(sendUntilClosed(client, 0ms, sent)) << "the server kept a client that does not read";
  EXPECT_GE(server_->metrics().writeStallCloses.load(), 1u);
  // Never more than the one waiting frame behind the write in flight.
  EXPECT_LE(server_->metrics().maxPendingFrames.load(), 1u);
  EXPECT_LE(server_->metrics().maxQueuedBytes.load(), 200u * 1024u);
  client.resumeReading();
  EXPECT_TRUE(client.waitClosed(5s));
}

// The unsent bound alone (the system's send buffer, which grows to megabytes) stops the frames of a client that
// stops reading after a few, instead of after whatever the kernel's buffers absorb; the write stall then closes it.
TEST_F(SessionIntegrationTest, UnsentBoundStopsTheFramesOfAClientThatStopsReading) {
  constexpr std::uint64_t kMaxFramesAfterPause = 48;
  ServerConfig config = testing::smallServerConfig();
  config.limits.writeStallTimeout = 500ms;
  config.limits.socketUnsentLimitBytes = 16 * 1024;
  start(config);
  WsClient client(port(), smallReceiveBuffer());
  openThenStopReading(client);
  const std::uint64_t framesAtPause = server_->metrics().sessionFrames.load();
  // Below the command rate limit, so that the write stall is what closes it.
  std::uint64_t sent = 0;
  ASSERT_TRUE(sendUntilClosed(client, 10ms, sent)) << "the server kept a client that does not read";
  EXPECT_GE(server_->metrics().writeStallCloses.load(), 1u);
  const std::uint64_t framesAfterPause = server_->metrics().sessionFrames.load() - framesAtPause;
  EXPECT_LE(framesAfterPause, kMaxFramesAfterPause) << "commands sent while it did not read: " << sent;
  client.resumeReading();
}

TEST_F(SessionIntegrationTest, ManySessionsAllReceiveFrames) {
  start();
  constexpr int kSessions = 8;
  std::vector<std::unique_ptr<WsClient>> clients;
  for (int i = 0; i < kSessions; ++i) clients.push_back(std::make_unique<WsClient>(port()));
  for (auto& client : clients) {
    ASSERT_TRUE(client->nextOfType("hello", 5s));
    client->send(openCommand(1, 64, 48));
  }
  for (int round = 2; round < 5; ++round) {
    for (auto& client : clients) client->send(R"({"type": "camera", "id": )" + std::to_string(round) + R"(, "orbit": [5, 1]})");
  }
  for (auto& client : clients) {
    // Each session sees its last command in a frame.
    bool sawLast = false;
    while (!sawLast) {
      auto frame = client->nextFrame(20s);
      ASSERT_TRUE(frame) << "a session got no frame";
      sawLast = frame->header().lastCommandId == 4u;
    }
  }
  EXPECT_EQ(server_->sessions().size(), static_cast<std::size_t>(kSessions));
}

TEST_F(SessionIntegrationTest, DeletingTheVolumeTellsTheSession) {
  start();
  WsClient client(port());
  openAndSettle(client);
  const auto res = testing::httpRequest(port(), "DELETE", "/api/v1/volumes/demo-bag");
  EXPECT_EQ(res.status, 204u);
  const auto error = client.nextOfType("error", 5s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "volume_removed");
  client.send(R"({"type": "camera", "id": 4, "zoom": 2})");
  const auto notOpen = client.nextOfType("error", 5s);
  ASSERT_TRUE(notOpen);
  EXPECT_EQ((*notOpen)["error"]["code"], "not_open");
}

}  // namespace
}  // namespace unveil::server

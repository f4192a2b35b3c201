// Bounded REST work through the real router and services: the work budget refused before a render starts, large
// renders cut into bands that give the same image, deadlines, the watchdog's unhealthy health, the volume memory
// budget; and over sockets, a render whose client went is stopped and per-client caps answer 429.
#include <gtest/gtest.h>

#include <condition_variable>
#include <future>
#include <mutex>
#include <thread>

#include "render/image/image.h"
#include "server/router.h"
#include "server/server.h"
#include "session/services.h"
#include "router_stack.h"
#include "server_test_util.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::TempDir;

std::string renderBody(int width, int height, const std::string& extra = {}) {
  return R"({"volume": "demo-bag", "width": )" + std::to_string(width) + R"(, "height": )" + std::to_string(height) +
         R"(, "format": "png", "camera": {"eye": [300, -900, 300], "center": [300, 300, 300]})" + extra + "}";
}

// The router stack with the limits a test chooses, and requests in one line.
struct Bench : testing::RouterStack {
  explicit Bench(const ServerLimits& chosen) : RouterStack(chosen, "bounded") {}

  HttpResponse post(const std::string& target, const std::string& body) {
    HttpRequest req{http::verb::post, target, 11};
    req.set(http::field::content_type, "application/json");
    req.body() = body;
    req.prepare_payload();
    return handle(req);
  }
  HttpResponse get(const std::string& target) {
    HttpRequest req{http::verb::get, target, 11};
    return handle(req);
  }
};

std::string errorCode(const HttpResponse& res) { return json::parse(res.body())["error"]["code"]; }

ImageRgba8 png(const HttpResponse& res) {
  return decodePng(std::span(reinterpret_cast<const std::uint8_t*>(res.body().data()), res.body().size()));
}

TEST(BoundedWorkTest, RenderBeyondTheWorkBudgetIsRefusedBeforeItStarts) {
  ServerLimits limits;
  limits.restRender.maxSamples = 200'000;
  Bench bench(limits);
  const HttpResponse big = bench.post("/api/v1/render", renderBody(400, 300));
  ASSERT_EQ(big.result_int(), 422) << big.body();
  EXPECT_EQ(errorCode(big), "too_much_work");
  EXPECT_EQ(bench.metrics.rendersRefused.load(), 1u);
  EXPECT_EQ(bench.metrics.restFrames.load(), 0u);  // nothing was rendered
  const HttpResponse small = bench.post("/api/v1/render", renderBody(16, 16));
  EXPECT_EQ(small.result_int(), 200) << small.body();
}

TEST(BoundedWorkTest, BandedRenderGivesTheWholeFramesPixels) {
  ServerLimits whole;
  whole.restBandSamples = std::uint64_t{1} << 40;
  ServerLimits banded;
  banded.restBandSamples = 20'000;
  const std::string body =
      renderBody(96, 72, R"(, "lens": {"centerPx": [48, 36], "radiusPx": 20, "target": [300, 300, 300]})");
  Bench a(whole);
  Bench b(banded);
  const HttpResponse one = a.post("/api/v1/render", body);
  const HttpResponse many = b.post("/api/v1/render", body);
  ASSERT_EQ(one.result_int(), 200) << one.body();
  ASSERT_EQ(many.result_int(), 200) << many.body();
  EXPECT_EQ(a.metrics.restBands.load(), 0u);
  EXPECT_GT(b.metrics.restBands.load(), 4u);
  const ImageRgba8 x = png(one), y = png(many);
  ASSERT_EQ(x.width, y.width);
  ASSERT_EQ(x.height, y.height);
  EXPECT_EQ(x.pixels, y.pixels);
}

TEST(BoundedWorkTest, RenderPastItsDeadlineIsStopped) {
  ServerLimits limits;
  limits.restRender.deadline = 1ms;
  limits.restBandSamples = 5'000;  // many bands: the deadline passes between them
  Bench bench(limits);
  const HttpResponse res = bench.post("/api/v1/render", renderBody(160, 120));
  ASSERT_EQ(res.result_int(), 503) << res.body();
  EXPECT_EQ(errorCode(res), "deadline_exceeded");
  EXPECT_GE(bench.metrics.rendersStopped.load(), 1u);
}

// Holds a render worker until released: a worker that is stuck, as far as the watchdog can tell.
class Gate {
 public:
  void hold(session::RenderService& render) {
    held_ = std::async(std::launch::async, [this, &render] {
      render.runNow([this](session::WorkerContext&) {
        std::unique_lock lock(mutex_);
        entered_ = true;
        changed_.notify_all();
        changed_.wait(lock, [this] { return released_; });
      });
    });
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [this] { return entered_; });
  }
  void release() {
    {
      const std::lock_guard lock(mutex_);
      released_ = true;
    }
    changed_.notify_all();
    held_.get();
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  bool entered_ = false, released_ = false;
  std::future<void> held_;
};

TEST(BoundedWorkTest, HealthIsUnhealthyWhileAWorkerIsStuck) {
  ServerLimits limits;
  limits.stuckWorkerAfter = 50ms;
  Bench bench(limits);
  EXPECT_EQ(bench.get("/api/v1/health").result_int(), 200);
  Gate gate;
  gate.hold(bench.render);
  ASSERT_TRUE(testing::waitUntil([&] { return bench.get("/api/v1/health").result_int() == 503; }, 10s));
  const json health = json::parse(bench.get("/api/v1/health").body());
  EXPECT_EQ(health["status"], "unhealthy");
  EXPECT_NE(health["reason"].get<std::string>().find("restart"), std::string::npos);
  EXPECT_GT(health["longestRenderTurnMs"].get<int>(), 50);
  gate.release();
  // Healthy again once the worker's turn has ended (release only lets it go).
  EXPECT_TRUE(testing::waitUntil([&] { return bench.get("/api/v1/health").result_int() == 200; }, 10s));
}

TEST(BoundedWorkTest, VolumeMemoryBudgetRefusesLoadsBeyondIt) {
  ServerLimits limits;
  // The 48^3 uint16 demo bag (221184 bytes) and a little more.
  limits.maxVolumeMemoryBytes = 48 * 48 * 48 * 2 + 40'000;
  Bench bench(limits);
  EXPECT_EQ(bench.services.volumeMemory().usedBytes(), 48u * 48u * 48u * 2u);
  testing::writeFile(bench.data.path() / "small.nrrd", testing::makeNrrdBytes(16));   // 4096 bytes
  testing::writeFile(bench.data.path() / "large.nrrd", testing::makeNrrdBytes(40));   // 64000 bytes
  const HttpResponse large = bench.post("/api/v1/volumes", R"({"path": "large.nrrd"})");
  ASSERT_EQ(large.result_int(), 507) << large.body();
  EXPECT_NE(large.body().find("--max-volume-memory"), std::string::npos);
  const HttpResponse small = bench.post("/api/v1/volumes", R"({"path": "small.nrrd", "id": "small"})");
  ASSERT_EQ(small.result_int(), 201) << small.body();
  EXPECT_GE(bench.services.volumeMemory().usedBytes(), 48u * 48u * 48u * 2u + 4096u);
  // A deleted volume gives its bytes back (no render holds it), and then the large one fits.
  HttpRequest del{http::verb::delete_, "/api/v1/volumes/demo-bag", 11};
  EXPECT_EQ(bench.handle(del).result_int(), 204);
  EXPECT_LT(bench.services.volumeMemory().usedBytes(), 48u * 48u * 48u * 2u);
  EXPECT_EQ(bench.post("/api/v1/volumes", R"({"path": "large.nrrd"})").result_int(), 201);
}

// ---- over sockets ----

std::string postText(const std::string& target, const std::string& body) {
  return "POST " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: " +
         std::to_string(body.size()) + "\r\n\r\n" + body;
}

TEST(BoundedWorkSocketTest, RenderIsStoppedWhenItsClientGoes) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.restRender.maxSamples = 0;
  config.limits.restRender.deadline = 600'000ms;
  config.limits.restBandSamples = 200'000;
  Server server(config);
  server.start();
  // Minutes of work on this machine at this step, were it not stopped.
  const std::string body = renderBody(1920, 1080, R"(, "stepVoxels": 0.05)");
  testing::RawConnection client(server.port());
  ASSERT_TRUE(client.connected());
  client.send(postText("/api/v1/render", body));
  ASSERT_TRUE(testing::waitUntil(
      [&] {
        return testing::httpRequest(server.port(), "GET", "/api/v1/metrics").body.find("unveil_rest_bands_total 0\n") ==
               std::string::npos;
      },
      30s))
      << "the render never started its bands";
  client.close();
  EXPECT_TRUE(testing::waitUntil(
      [&] {
        return testing::httpRequest(server.port(), "GET", "/api/v1/metrics")
                   .body.find("unveil_renders_stopped_total 1\n") != std::string::npos;
      },
      30s));
  // The worker is free again: a small render is answered.
  EXPECT_EQ(testing::httpRequest(server.port(), "POST", "/api/v1/render", renderBody(32, 24)).status, 200u);
  server.stop();
}

TEST(BoundedWorkSocketTest, SessionsPerClientAreCapped) {
  ServerConfig config = testing::smallServerConfig();
  config.limits.maxSessionsPerClient = 2;
  Server server(config);
  server.start();
  auto first = std::make_unique<testing::WsClient>(server.port());
  const testing::WsClient second(server.port());
  EXPECT_EQ(testing::WsClient::upgradeStatus(server.port(), {}), 429u);
  first.reset();
  ASSERT_TRUE(testing::waitUntil([&] { return server.services().health()["sessions"] == 1; }, 10s));
  EXPECT_EQ(testing::WsClient::upgradeStatus(server.port(), {}), 101u);
  server.stop();
}

}  // namespace
}  // namespace unveil::server

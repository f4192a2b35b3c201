// REST routing without sockets: every route, its error statuses, data-directory confinement and uploads, through
// the real services on a small demo volume.
#include "server/router.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "protocol/json_guard.h"
#include "render/image/image.h"
#include "server/server.h"
#include "session/services.h"
#include "router_stack.h"
#include "server_test_util.h"

namespace unveil::server {
namespace {

using nlohmann::json;
using testing::TempDir;

const char* kView = R"("width": 64, "height": 48, "camera": {"eye": [300, -900, 300], "center": [300, 300, 300]})";

class RouterTest : public ::testing::Test {
 protected:
  RouterTest() : stack_(limits(), "router") {
    testing::writeFile(stack_.data.path() / "ramp.nrrd", testing::makeNrrdBytes(8));
    testing::writeFile(stack_.data.path() / "notes.txt", "not a volume");
    testing::writeFile(stack_.web.path() / "index.html", "<html>client</html>");
    testing::writeFile(stack_.web.path() / "app.js", "console.log(1);");
  }

  static ServerLimits limits() {
    ServerLimits l = testing::testLimits();
    l.maxConcurrentRestRequests = 2;
    return l;
  }

  HttpResponse request(http::verb method, const std::string& target, const std::string& body = {},
                       const std::string& contentType = "application/json") {
    HttpRequest req{method, target, 11};
    if (!body.empty() || method == http::verb::post) {
      req.set(http::field::content_type, contentType);
      req.body() = body;
      req.prepare_payload();
    }
    return stack_.handle(req);
  }

  static json body(const HttpResponse& res) { return json::parse(res.body()); }

  static void expectError(const HttpResponse& res, unsigned status, const std::string& code,
                          const std::string& field = {}) {
    EXPECT_EQ(res.result_int(), status) << res.body();
    EXPECT_EQ(res[http::field::content_type], "application/json");
    const json j = json::parse(res.body());
    EXPECT_EQ(j["error"]["code"], code) << res.body();
    if (!field.empty()) {
      EXPECT_EQ(j["error"]["field"], field) << res.body();
    }
  }

  testing::RouterStack stack_;
};

TEST_F(RouterTest, Health) {
  const HttpResponse res = request(http::verb::get, "/api/v1/health");
  ASSERT_EQ(res.result_int(), 200);
  const json j = body(res);
  EXPECT_EQ(j["status"], "ok");
  EXPECT_EQ(j["backend"], "cpu");
  EXPECT_EQ(j["volumes"], 1);
  EXPECT_EQ(j["sessions"], 0);
  EXPECT_EQ(j["jpegEncoder"], "turbojpeg");
  ASSERT_EQ(j["devices"].size(), 1u);
  EXPECT_EQ(j["devices"][0]["name"], "cpu");
  EXPECT_EQ(j["devices"][0]["workers"], 1);
  EXPECT_EQ(j["devices"][0]["volumes"], 1);
  EXPECT_EQ(j["devices"][0]["sessions"], 0);
}

TEST_F(RouterTest, ListsAndDescribesVolumes) {
  const json list = body(request(http::verb::get, "/api/v1/volumes"));
  ASSERT_EQ(list["volumes"].size(), 1u);
  EXPECT_EQ(list["volumes"][0]["id"], "demo-bag");
  const HttpResponse res = request(http::verb::get, "/api/v1/volumes/demo-bag");
  ASSERT_EQ(res.result_int(), 200);
  const json d = body(res);
  EXPECT_EQ(d["dims"], json::array({48, 48, 48}));
  EXPECT_EQ(d["dtype"], "uint16");
  EXPECT_EQ(d["spacingMm"].size(), 3u);
  EXPECT_EQ(d["valueRange"].size(), 2u);
  EXPECT_EQ(d["histogram"]["bins"], 256);
  EXPECT_EQ(d["histogram"]["counts"].size(), 256u);
  std::uint64_t total = 0;
  for (const auto& c : d["histogram"]["counts"]) total += c.get<std::uint64_t>();
  EXPECT_EQ(total, 48u * 48u * 48u);
  EXPECT_EQ(d["memoryBytes"], 48u * 48u * 48u * 2u);
  EXPECT_EQ(d["residentBytes"], 0);
  EXPECT_EQ(d["provenance"]["format"], "demo");
  EXPECT_TRUE(d["provenance"].contains("source"));
  EXPECT_TRUE(d["provenance"].contains("originalType"));
  expectError(request(http::verb::get, "/api/v1/volumes/nope"), 404, "unknown_volume");
}

TEST_F(RouterTest, RendersJpegAndPng) {
  HttpResponse res = request(http::verb::post, "/api/v1/render", R"({"volume": "demo-bag", "quality": 80, )" +
                                                                     std::string(kView) + "}");
  ASSERT_EQ(res.result_int(), 200) << res.body();
  EXPECT_EQ(res[http::field::content_type], "image/jpeg");
  EXPECT_FALSE(res["X-Render-Ms"].empty());
  EXPECT_FALSE(res["X-Encode-Ms"].empty());
  const std::string& bytes = res.body();
  const ImageRgba8 image = decodeJpeg(std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()));
  EXPECT_EQ(image.width, 64);
  EXPECT_EQ(image.height, 48);

  res = request(http::verb::post, "/api/v1/render", R"({"volume": "demo-bag", "format": "png", )" +
                                                        std::string(kView) + "}");
  ASSERT_EQ(res.result_int(), 200);
  EXPECT_EQ(res[http::field::content_type], "image/png");
  const ImageRgba8 png = decodePng(std::span(reinterpret_cast<const std::uint8_t*>(res.body().data()), res.body().size()));
  EXPECT_EQ(png.width, 64);
  EXPECT_EQ(stack_.metrics.restFrames.load(), 2u);
}

TEST_F(RouterTest, RenderErrors) {
  expectError(request(http::verb::post, "/api/v1/render",
                      R"({"volume": "demo-bag", "width": 8, "camera": {"eye": [0, -9, 0], "center": [0, 0, 0]}})"),
              400, "out_of_range", "width");
  expectError(request(http::verb::post, "/api/v1/render", R"({"volume": "nope", )" + std::string(kView) + "}"), 404,
              "unknown_volume", "volume");
  expectError(request(http::verb::post, "/api/v1/render", "{}", "text/plain"), 415, "unsupported_media_type");
  expectError(request(http::verb::post, "/api/v1/render", "{oops"), 400, "invalid_json");
  expectError(request(http::verb::post, "/api/v1/render", std::string(2 << 20, ' ')), 413, "too_large");
  expectError(request(http::verb::post, "/api/v1/render", std::string(5000, '[') + std::string(5000, ']')), 400,
              "too_deep");
}

TEST_F(RouterTest, Picks) {
  HttpResponse res = request(http::verb::post, "/api/v1/pick",
                             R"({"volume": "demo-bag", "px": [32, 24], )" + std::string(kView) + "}");
  ASSERT_EQ(res.result_int(), 200) << res.body();
  EXPECT_TRUE(body(res).contains("hit"));
  expectError(request(http::verb::post, "/api/v1/pick", R"({"volume": "demo-bag", )" + std::string(kView) + "}"), 400,
              "missing_field", "px");
}

TEST_F(RouterTest, MethodsAndUnknownRoutes) {
  HttpResponse res = request(http::verb::put, "/api/v1/render");
  expectError(res, 405, "method_not_allowed");
  EXPECT_EQ(res[http::field::allow], "POST");
  res = request(http::verb::post, "/api/v1/volumes/demo-bag");
  expectError(res, 405, "method_not_allowed");
  EXPECT_EQ(res[http::field::allow], "GET, DELETE");
  expectError(request(http::verb::get, "/api/v1/nothing"), 404, "not_found");
  expectError(request(http::verb::get, "/api/v1/volumes/demo-bag/extra"), 404, "not_found");
  expectError(request(http::verb::get, "/api/v1/session"), 426, "invalid_field");
}

TEST(RouterHeaderTest, CallersARouteDoesNotTakeAreRefusedFromTheHeaderAlone) {
  const auto refusal = [](http::verb method, const std::string& target, std::optional<session::Identity> who) {
    HttpRequest header{method, target, 11};
    Caller caller;
    caller.identity = std::move(who);
    const auto answer = Router::refuseBeforeBody(header, caller);
    return answer ? answer->result_int() : 0u;
  };
  const session::Identity screener{"sam", session::Role::kScreener};
  const session::Identity admin{"ada", session::Role::kAdmin};
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/volumes?format=nrrd", std::nullopt), 401u);
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/volumes?format=nrrd", screener), 403u);
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/volumes?format=nrrd", admin), 0u);
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/bags", screener), 403u);
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/render", std::nullopt), 401u);
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/render", screener), 0u);
  // Open routes take anyone: a login body is read to sign in.
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/login", std::nullopt), 0u);
  EXPECT_EQ(refusal(http::verb::post, "/api/v1/nowhere", admin), 404u);
  EXPECT_EQ(refusal(http::verb::put, "/api/v1/render", admin), 405u);
  EXPECT_EQ(refusal(http::verb::post, "/index.html", std::nullopt), 405u);
  EXPECT_EQ(refusal(http::verb::get, "/index.html", std::nullopt), 0u);
}

TEST_F(RouterTest, LoadsFromTheDataDirectoryOnly) {
  HttpResponse res = request(http::verb::post, "/api/v1/volumes", R"({"path": "ramp.nrrd"})");
  ASSERT_EQ(res.result_int(), 201) << res.body();
  EXPECT_EQ(body(res)["id"], "ramp");
  EXPECT_EQ(body(res)["dims"], json::array({8, 8, 8}));
  EXPECT_EQ(body(res)["provenance"]["format"], "nrrd");
  // Loaded again without an id: a fresh one; with a taken id: conflict.
  EXPECT_EQ(body(request(http::verb::post, "/api/v1/volumes", R"({"path": "ramp.nrrd"})"))["id"], "ramp-2");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "ramp.nrrd", "id": "ramp"})"), 409,
              "invalid_field", "id");

  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "../ramp.nrrd"})"), 403, "forbidden", "path");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "a/../../x.nrrd"})"), 403, "forbidden", "path");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "/etc/passwd"})"), 403, "forbidden", "path");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "missing.nrrd"})"), 404, "not_found", "path");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "notes.txt"})"), 415, "unsupported_media_type");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"file": "x"})"), 400, "unknown_field", "file");

  // A link that leads out of the data directory is refused like "..".
  TempDir outside("router-outside");
  testing::writeFile(outside.path() / "secret.nrrd", testing::makeNrrdBytes(4));
  std::filesystem::create_symlink(outside.path() / "secret.nrrd", stack_.data.path() / "link.nrrd");
  expectError(request(http::verb::post, "/api/v1/volumes", R"({"path": "link.nrrd"})"), 403, "forbidden", "path");
}

TEST_F(RouterTest, UploadsAndDeletes) {
  HttpResponse res = request(http::verb::post, "/api/v1/volumes?format=nrrd&id=up", testing::makeNrrdBytes(6),
                             "application/octet-stream");
  ASSERT_EQ(res.result_int(), 201) << res.body();
  EXPECT_EQ(body(res)["id"], "up");
  EXPECT_EQ(body(res)["provenance"]["source"], "upload");
  expectError(request(http::verb::post, "/api/v1/volumes?format=gif", "xx", "application/octet-stream"), 415,
              "unsupported_media_type", "format");
  expectError(request(http::verb::post, "/api/v1/volumes", "xx", "application/octet-stream"), 400, "missing_field",
              "format");
  expectError(request(http::verb::post, "/api/v1/volumes?format=nrrd", "NRRD0004\ngarbage", "application/octet-stream"),
              400, "invalid_volume");
  expectError(request(http::verb::post, "/api/v1/volumes", "x", "text/plain"), 415, "unsupported_media_type");

  EXPECT_EQ(request(http::verb::delete_, "/api/v1/volumes/up").result_int(), 204);
  expectError(request(http::verb::get, "/api/v1/volumes/up"), 404, "unknown_volume");
  expectError(request(http::verb::delete_, "/api/v1/volumes/up"), 404, "unknown_volume");
  // The demo may be deleted too.
  EXPECT_EQ(request(http::verb::delete_, "/api/v1/volumes/demo-bag").result_int(), 204);
  EXPECT_EQ(body(request(http::verb::get, "/api/v1/health"))["volumes"], 0);
}

TEST_F(RouterTest, AnUploadCannotReadFilesBesideIt) {
  // The upload is written to the temporary folder: a header naming a data file there must not read it.
  const std::string name = "unveil-test-secret-" + std::to_string(::getpid()) + ".raw";
  const std::filesystem::path secret = std::filesystem::temp_directory_path() / name;
  testing::writeFile(secret, std::string("\x07\x2a\x63\xc8\x0d\xfa\x01\x4d", 8));
  const HttpResponse res = request(http::verb::post, "/api/v1/volumes?format=nrrd",
                                   "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: " +
                                       name + "\n",
                                   "application/octet-stream");
  std::filesystem::remove(secret);
  expectError(res, 400, "invalid_volume");
  EXPECT_NE(body(res)["error"]["message"].get<std::string>().find("refused"), std::string::npos) << res.body();
  EXPECT_EQ(body(res)["error"]["message"].get<std::string>().find(std::filesystem::temp_directory_path().string()),
            std::string::npos)
      << "the message names the server's temporary folder: " << res.body();
}

TEST_F(RouterTest, BusyAnswers503) {
  ServerLimits tight = limits();
  tight.maxConcurrentRestRequests = 0;
  session::Services busy(tight, stack_.data.path(), stack_.volumes, stack_.render, stack_.metrics, stack_.hub);
  const Router router(busy, stack_.files, stack_.access);
  HttpRequest req{http::verb::post, "/api/v1/render", 11};
  req.set(http::field::content_type, "application/json");
  req.body() = R"({"volume": "demo-bag", )" + std::string(kView) + "}";
  req.prepare_payload();
  const HttpResponse res = router.handle(req, stack_.caller);
  expectError(res, 503, "busy");
  EXPECT_EQ(res[http::field::retry_after], "1");
}

TEST_F(RouterTest, MetricsAreText) {
  request(http::verb::post, "/api/v1/render", R"({"volume": "demo-bag", )" + std::string(kView) + "}");
  const HttpResponse res = request(http::verb::get, "/api/v1/metrics");
  ASSERT_EQ(res.result_int(), 200);
  EXPECT_TRUE(res[http::field::content_type].starts_with("text/plain"));
  const std::string& text = res.body();
  for (const char* name :
       {"unveil_frames_rendered_total{source=\"rest\"} 1", "unveil_render_seconds_bucket", "unveil_encode_seconds_count 1",
        "unveil_sessions 0", "unveil_volumes 1", "unveil_volume_resident_bytes", "unveil_frames_dropped_total",
        "unveil_commands_total", "unveil_command_errors_total", "unveil_http_errors_total"}) {
    EXPECT_NE(text.find(name), std::string::npos) << name;
  }
}

TEST_F(RouterTest, StaticFiles) {
  HttpResponse res = request(http::verb::get, "/");
  ASSERT_EQ(res.result_int(), 200);
  EXPECT_EQ(res.body(), "<html>client</html>");
  EXPECT_EQ(res[http::field::content_type], "text/html; charset=utf-8");
  res = request(http::verb::get, "/app.js?v=2");
  ASSERT_EQ(res.result_int(), 200);
  EXPECT_EQ(res[http::field::content_type], "text/javascript; charset=utf-8");
  res = request(http::verb::head, "/app.js");
  EXPECT_EQ(res.result_int(), 200);
  EXPECT_TRUE(res.body().empty());
  EXPECT_EQ(res[http::field::content_length], "15");
  expectError(request(http::verb::get, "/../secret"), 403, "forbidden");
  expectError(request(http::verb::get, "/%2e%2e/secret"), 403, "forbidden");
  expectError(request(http::verb::get, "/a/%2E%2E/%2e%2e/etc/passwd"), 403, "forbidden");
  expectError(request(http::verb::get, "/x%00.html"), 403, "forbidden");
  expectError(request(http::verb::get, "/missing.css"), 404, "not_found");
  expectError(request(http::verb::delete_, "/app.js"), 405, "method_not_allowed");
}

}  // namespace
}  // namespace unveil::server

// HTTPS and WSS served directly (--tls-cert, --tls-key) with a certificate the test makes with openssl: curl gets
// the health and a render, a Python WebSocket client (Debian's python3-websockets) opens a session and receives a
// frame over TLS, and a plain HTTP request to the TLS port gets nothing.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "server/server.h"
#include "server_test_util.h"

namespace unveil::server {
namespace {

using nlohmann::json;

struct CommandResult {
  int status = -1;
  std::string output;
};

CommandResult runCommand(const std::string& command) {
  CommandResult result;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  std::size_t n;
  while ((n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0) result.output.append(buffer, n);
  const int status = ::pclose(pipe);
  result.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

class TlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const char* tool : {"openssl", "curl", "/usr/bin/python3"}) {
      ASSERT_EQ(runCommand(std::string("command -v ") + tool).status, 0)
          << tool << " is needed (scripts/packages.txt installs it)";
    }
    ASSERT_EQ(runCommand("/usr/bin/python3 -c 'import websockets'").status, 0)
        << "python3-websockets is needed (scripts/packages.txt installs it)";
    dir_ = std::make_unique<testing::TempDir>("tls");
    cert_ = dir_->path() / "cert.pem";
    key_ = dir_->path() / "key.pem";
    const CommandResult made = runCommand(
        "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
        "subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout '" + key_.string() + "' -out '" + cert_.string() + "'");
    ASSERT_EQ(made.status, 0) << made.output;
    ServerConfig config = testing::smallServerConfig();
    config.tlsCertificate = cert_;
    config.tlsKey = key_;
    server_ = std::make_unique<Server>(config);
    server_->start();
  }
  std::string url(const std::string& path) const { return "https://127.0.0.1:" + std::to_string(server_->port()) + path; }

  std::unique_ptr<testing::TempDir> dir_;
  std::filesystem::path cert_;
  std::filesystem::path key_;
  std::unique_ptr<Server> server_;
};

TEST_F(TlsTest, CurlReachesTheApiOverHttps) {
  EXPECT_TRUE(server_->url().starts_with("https://"));
  const CommandResult health = runCommand("curl -sS --fail --cacert '" + cert_.string() + "' " + url("/api/v1/health"));
  ASSERT_EQ(health.status, 0) << health.output;
  EXPECT_EQ(json::parse(health.output)["status"], "ok");
  const std::string body = R"({"volume": "demo-bag", "width": 32, "height": 24, "format": "png",
                               "camera": {"eye": [300, -900, 300], "center": [300, 300, 300]}})";
  const std::string out = (dir_->path() / "frame.png").string();
  const CommandResult render = runCommand("curl -sS --fail --cacert '" + cert_.string() +
                                          "' -H 'Content-Type: application/json' --data-binary '" + body + "' -o '" +
                                          out + "' " + url("/api/v1/render"));
  ASSERT_EQ(render.status, 0) << render.output;
  EXPECT_GT(std::filesystem::file_size(out), 100u);
  // Without the certificate curl does not trust the server: the connection really is TLS with this certificate.
  EXPECT_NE(runCommand("curl -sS --fail " + url("/api/v1/health")).status, 0);
}

TEST_F(TlsTest, APythonClientOpensASessionOverWss) {
  const std::string script = R"(
import asyncio, json, ssl, sys, websockets
async def main():
    context = ssl.create_default_context(cafile=sys.argv[2])
    async with websockets.connect(sys.argv[1], ssl=context, max_size=None) as ws:
        hello = json.loads(await asyncio.wait_for(ws.recv(), 10))
        assert hello["type"] == "hello", hello
        await ws.send(json.dumps({"type": "open", "id": 1, "volume": "demo-bag", "width": 64, "height": 48}))
        while True:
            message = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(message, bytes):
                print("frame", len(message))
                return
asyncio.run(main())
)";
  const std::filesystem::path file = dir_->path() / "wss_client.py";
  testing::writeFile(file, script);
  const std::string wss = "wss://127.0.0.1:" + std::to_string(server_->port()) + "/api/v1/session";
  const CommandResult result =
      runCommand("timeout 60 /usr/bin/python3 '" + file.string() + "' " + wss + " '" + cert_.string() + "'");
  ASSERT_EQ(result.status, 0) << result.output;
  EXPECT_NE(result.output.find("frame "), std::string::npos) << result.output;
}

TEST_F(TlsTest, PlainHttpToTheTlsPortGetsNothing) {
  const CommandResult plain =
      runCommand("curl -sS --max-time 10 http://127.0.0.1:" + std::to_string(server_->port()) + "/api/v1/health");
  EXPECT_NE(plain.status, 0) << plain.output;
  // The server goes on serving TLS clients.
  EXPECT_EQ(runCommand("curl -sS --fail --cacert '" + cert_.string() + "' " + url("/api/v1/health")).status, 0);
}

}  // namespace
}  // namespace unveil::server

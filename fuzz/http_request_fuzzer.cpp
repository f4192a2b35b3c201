// Fuzz target: the HTTP request path up to the services: Beast's parser with the server's header and body limits,
// the access guard (Host and Origin screening, CORS preflight, caller identification with a tokens file), the
// answer from the header before the body, and the router (route matching, methods, roles, percent-decoding, each
// handler's body parsing). The services behind the router answer every call with 503, and it has no screening
// service, so that fuzzing exercises the request handling and not the renderer or the store.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string_view>

#include <boost/asio/ip/address.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http/parser.hpp>

#include "fuzz/protocol_checks.h"
#include "protocol/session_messages.h"
#include "server/access_guard.h"
#include "server/router.h"
#include "server/static_files.h"

namespace {

using namespace unveil;
namespace http = boost::beast::http;

// Refuses every service call as a full server would at capacity: the router's answer to that is still checked.
class RefusingServices final : public session::ApiServices {
 public:
  const session::ServiceLimits& limits() const override { return limits_; }
  nlohmann::json health() override { return {{"status", "ok"}}; }
  nlohmann::json listVolumes(const session::CallContext&) override { refuse(); }
  nlohmann::json volumeDetails(const std::string&, const session::CallContext&) override { refuse(); }
  nlohmann::json loadVolume(const protocol::VolumeLoadRequest&) override { refuse(); }
  nlohmann::json uploadVolume(std::string_view, const std::string&, const std::optional<std::string>&) override {
    refuse();
  }
  void deleteVolume(const std::string&) override { refuse(); }
  EncodedImage render(const protocol::RenderRequest&, const session::CallContext&) override { refuse(); }
  nlohmann::json pick(const protocol::PickRequest&, const session::CallContext&) override { refuse(); }
  std::string metricsText() override { return "unveil_up 1\n"; }

 private:
  [[noreturn]] static void refuse() {
    throw session::ApiError(503, protocol::error_code::kBusy, "no services while fuzzing");
  }
  session::ServiceLimits limits_;
};

struct Fixture {
  Fixture() {
    root = std::filesystem::temp_directory_path() / ("unveil-fuzz-http-" + std::to_string(::getpid()));
    std::filesystem::create_directories(root / "web");
    std::ofstream(root / "web" / "index.html") << "<html></html>";
    // No tokens: a stored one would cost an Argon2id verification per input that names it, and an empty store
    // still runs the Bearer parsing, the cookie lookup and the failure limiter.
    std::ofstream(root / "tokens") << R"({"tokens": []})";
    server::AccessConfig config;
    config.mode = server::AuthMode::kTokens;
    config.modeExplicit = true;
    config.tokensFile = root / "tokens";
    config.publicHosts = {"unveil.example.org"};
    config.corsOrigins = {"https://app.example.org"};
    access = std::make_unique<server::AccessGuard>(config, false);
    files = std::make_unique<server::StaticFiles>(root / "web");
    router = std::make_unique<server::Router>(services, *files, *access);
  }
  std::filesystem::path root;
  RefusingServices services;
  std::unique_ptr<server::AccessGuard> access;
  std::unique_ptr<server::StaticFiles> files;
  std::unique_ptr<server::Router> router;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Fixture fixture;
  http::request_parser<http::string_body> parser;
  parser.header_limit(16 * 1024);
  parser.body_limit(1 << 20);
  parser.eager(true);
  boost::beast::error_code error;
  std::size_t used = 0;
  while (used < size && !parser.is_done()) {
    const std::size_t n = parser.put(boost::asio::buffer(data + used, size - used), error);
    if (error == http::error::need_more) break;
    if (error) return 0;
    if (n == 0) break;
    used += n;
  }
  if (!parser.is_done()) return 0;
  const server::HttpRequest request = parser.release();
  if (fixture.access->screen(request)) return 0;
  if (fixture.access->preflight(request)) return 0;
  (void)server::Router::isHeavy(request);
  // A peer address from the input: the failure limiter counts per address, and one address would soon be refused.
  std::uint32_t peer = 0x7f000001;
  for (std::size_t i = 0; i < size && i < 16; ++i) peer = peer * 31 + data[i];
  // An empty store holds no token a check could verify: the transport would not need the sign-in pool.
  if (fixture.access->needsSecretCheck(request)) fuzz::invariantBroken();
  const auto who = fixture.access->identify(request, boost::asio::ip::address_v4(peer));
  if (who.refusal) return 0;
  // What the transport answers from the header alone must be a refusal, never a success.
  if (const auto early = server::Router::refuseBeforeBody(request, who.caller)) {
    if (early->result_int() < 400 || early->result_int() > 599) fuzz::invariantBroken();
  }
  const server::HttpResponse response = fixture.router->handle(request, who.caller);
  if (response.result_int() < 100 || response.result_int() > 599) fuzz::invariantBroken();
  return 0;
}

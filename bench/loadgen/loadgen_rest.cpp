// REST load: concurrent callers of POST /api/v1/render on keep-alive connections, each orbiting its own camera.
#include <cmath>
#include <numbers>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "bench/loadgen/loadgen.h"

namespace unveil::loadgen {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

// A REST answer larger than this is an error on the server side, not an image to wait for.
constexpr std::uint64_t kMaxResponseBytes = 256ull << 20;

struct Box {
  double x = 600, y = 600, z = 600;
};

class RestCaller {
 public:
  RestCaller(const Settings& settings, const tcp::resolver::results_type& endpoints)
      : settings_(settings), endpoints_(endpoints), stream_(ioc_) {}

  json get(const std::string& target) {
    http::request<http::empty_body> req{http::verb::get, target, 11};
    req.set(http::field::host, settings_.host);
    http::write(stream_, req);
    beast::flat_buffer buffer;
    http::response<http::string_body> res;
    http::read(stream_, buffer, res);
    if (res.result_int() != 200) throw std::runtime_error(target + ": HTTP " + std::to_string(res.result_int()));
    return json::parse(res.body());
  }

  void connect() {
    stream_.expires_after(std::chrono::seconds(10));
    stream_.connect(endpoints_);
    stream_.expires_never();
  }

  ClientResult run(Clock::time_point endAt, int index, const Box& box) {
    ClientResult result;
    const auto start = Clock::now();
    try {
      connect();
      const double cx = box.x / 2, cy = box.y / 2, cz = box.z / 2;
      const double distance = 1.9 * std::sqrt(box.x * box.x + box.y * box.y + box.z * box.z);
      double angle = index * 0.5;
      while (Clock::now() < endAt) {
        angle += 1.5 * std::numbers::pi / 180.0;
        const json body{{"volume", settings_.volume},
                        {"width", settings_.width},
                        {"height", settings_.height},
                        {"quality", 85},
                        {"camera",
                         {{"eye", {cx + distance * 0.37 * std::sin(angle), cy - distance * 0.85 * std::cos(angle),
                                   cz + distance * 0.4}},
                          {"center", {cx, cy, cz}}}}};
        http::request<http::string_body> req{http::verb::post, "/api/v1/render", 11};
        req.set(http::field::host, settings_.host);
        req.set(http::field::content_type, "application/json");
        req.body() = body.dump();
        req.prepare_payload();
        const auto sent = Clock::now();
        stream_.expires_after(std::chrono::seconds(60));
        http::write(stream_, req);
        beast::flat_buffer buffer;
        http::response_parser<http::string_body> parser;
        parser.body_limit(kMaxResponseBytes);
        http::read(stream_, buffer, parser);
        const auto& res = parser.get();
        ++result.commands;
        if (res.result_int() != 200) {
          ++result.errors;
          ++result.errorCodes["http " + std::to_string(res.result_int())];
          if (res.need_eof()) connect();
          continue;
        }
        ++result.frames;
        result.bytes += res.body().size();
        result.latenciesMs.push_back(std::chrono::duration<double, std::milli>(Clock::now() - sent).count());
      }
    } catch (const std::exception& e) {
      ++result.errors;
      result.failure = e.what();
    }
    result.activeSeconds = std::chrono::duration<double>(Clock::now() - start).count();
    return result;
  }

 private:
  const Settings& settings_;
  tcp::resolver::results_type endpoints_;
  net::io_context ioc_;
  beast::tcp_stream stream_;
};

}  // namespace

std::vector<ClientResult> runRest(const Settings& settings) {
  net::io_context ioc;
  tcp::resolver resolver(ioc);
  const auto endpoints = resolver.resolve(settings.host, std::to_string(settings.port));
  Box box;
  {
    RestCaller probe(settings, endpoints);
    probe.connect();
    const json details = probe.get("/api/v1/volumes/" + settings.volume);
    box = Box{details["extentMm"][0].get<double>(), details["extentMm"][1].get<double>(),
              details["extentMm"][2].get<double>()};
  }
  const auto endAt = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(settings.durationSeconds));
  std::vector<ClientResult> results(static_cast<std::size_t>(settings.clients));
  std::vector<std::thread> threads;
  for (int i = 0; i < settings.clients; ++i) {
    threads.emplace_back([&, i] {
      RestCaller caller(settings, endpoints);
      results[static_cast<std::size_t>(i)] = caller.run(endAt, i, box);
    });
  }
  for (auto& t : threads) t.join();
  return results;
}

}  // namespace unveil::loadgen

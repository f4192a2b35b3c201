// unveil_loadgen: measures a running unveil server (loopback only) with concurrent sessions or REST renders and
// prints and writes frames per second, command-to-frame latency percentiles, bytes per second and errors.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <stdexcept>
#include <string>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include "bench/loadgen/loadgen.h"
#include "protocol/session_messages.h"

namespace {

constexpr const char* kUsage = R"(usage: unveil_loadgen [options]

Drives a running `unveil serve` on this machine and reports what clients see.

  --mode session|rest|screening
                        WebSocket sessions (default), concurrent POST /api/v1/render callers, or screeners:
                        sessions that take bags from the queue (bag.next), look at each for --bag-seconds
                        while orbiting, clear it and take the next, until the queue is empty
  --host HOST           server address; must be a loopback address (default 127.0.0.1)
  --port N              server port (default 8080)
  --clients N           sessions or REST callers, 1..256 (default 1)
  --stalled N           session mode: N more sessions that stop reading after their first frame and keep sending
                        commands; one the server closes is replaced. Reported apart (default 0)
  --duration S          seconds of load, 1..600 (default 10)
  --rate HZ             commands per second per session, 1..200 (default 30)
  --script NAME         session mode: cycle (default: the lens opened, steered while orbiting, closed, every 90
                        commands) or lens-orbit (the lens opened once, then only orbiting: a steady turn of
                        0.75 degrees a command, up to a quarter faster for the last session, so that no two
                        sessions share an eye; the lens's path automatic)
  --lens-target NAME    where the scripts open the lens in the demo bag's default view: battery (default) or
                        shuriken (the visible tip of the threat behind the mugs)
  --width W --height H  image size (default 640 x 480)
  --volume ID           volume to open (default demo-bag; screening opens each bag's)
  --bag-seconds S       screening: seconds on a bag before clearing it, 0.1..600 (default 5)
  --user-prefix NAME    client i sends X-Forwarded-User: NAME-i (for a server with --auth proxy trusting loopback)
  --quality PRESET      session mode: each session sets this quality preset after it opens (full, slow-link;
                        PROTOCOL.md 5.2); default: the server's defaults
  --pause-every N       session mode: after every N commands, a pause of 2 s, so that a still frame follows
                        (0: none, the default)
  --threads N           client I/O threads (default 2)
  --out FILE            also write the results as JSON to FILE
)";

double number(const std::string& name, const std::string& text, double lo, double hi) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !(v >= lo && v <= hi)) {
    throw std::invalid_argument(name + " must be a number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return v;
}

void requireLoopback(const std::string& host, std::uint16_t port) {
  boost::asio::io_context ioc;
  boost::asio::ip::tcp::resolver resolver(ioc);
  const auto endpoints = resolver.resolve(host, std::to_string(port));
  for (const auto& entry : endpoints) {
    if (!entry.endpoint().address().is_loopback()) {
      throw std::invalid_argument("--host " + host + " is not a loopback address; the load generator only targets "
                                  "this machine");
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  using unveil::loadgen::Settings;
  Settings settings;
  std::string out;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      if (arg == "--help" || arg == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      }
      if (i + 1 >= argc) throw std::invalid_argument(arg + " needs a value");
      const std::string value = argv[++i];
      if (arg == "--mode") {
        if (value != "session" && value != "rest" && value != "screening") {
          throw std::invalid_argument("--mode must be session, rest or screening");
        }
        settings.mode = value;
      } else if (arg == "--host") {
        settings.host = value;
      } else if (arg == "--port") {
        settings.port = static_cast<std::uint16_t>(number(arg, value, 1, 65535));
      } else if (arg == "--clients") {
        settings.clients = static_cast<int>(number(arg, value, 1, Settings::kMaxClients));
      } else if (arg == "--stalled") {
        settings.stalledClients = static_cast<int>(number(arg, value, 0, Settings::kMaxClients));
      } else if (arg == "--duration") {
        settings.durationSeconds = number(arg, value, 1, Settings::kMaxDurationSeconds);
      } else if (arg == "--rate") {
        settings.rateHz = number(arg, value, 1, Settings::kMaxRateHz);
      } else if (arg == "--script") {
        if (value != "cycle" && value != "lens-orbit") throw std::invalid_argument("--script must be cycle or lens-orbit");
        settings.script = value;
      } else if (arg == "--lens-target") {
        if (value != "battery" && value != "shuriken") throw std::invalid_argument("--lens-target must be battery or shuriken");
        settings.lensTarget = value;
      } else if (arg == "--width") {
        settings.width = static_cast<int>(number(arg, value, 16, 7680));
      } else if (arg == "--height") {
        settings.height = static_cast<int>(number(arg, value, 16, 4320));
      } else if (arg == "--volume") {
        settings.volume = value;
      } else if (arg == "--threads") {
        settings.threads = static_cast<int>(number(arg, value, 1, 64));
      } else if (arg == "--bag-seconds") {
        settings.bagSeconds = number(arg, value, 0.1, 600);
      } else if (arg == "--user-prefix") {
        settings.userPrefix = value;
      } else if (arg == "--quality") {
        if (!unveil::protocol::qualityPreset(value)) throw std::invalid_argument("--quality must be full or slow-link");
        settings.quality = value;
      } else if (arg == "--pause-every") {
        settings.pauseEvery = static_cast<int>(number(arg, value, 0, 1000000));
      } else if (arg == "--out") {
        out = value;
      } else {
        throw std::invalid_argument("unknown option " + arg);
      }
    }
    if (settings.script != "cycle" && settings.mode != "session") {
      throw std::invalid_argument("--script is for session mode");
    }
    if ((!settings.quality.empty() || settings.pauseEvery > 0) && settings.mode != "session") {
      throw std::invalid_argument("--quality and --pause-every are for session mode");
    }
    if (settings.stalledClients > 0 && settings.mode != "session") {
      throw std::invalid_argument("--stalled is for session mode");
    }
    requireLoopback(settings.host, settings.port);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_loadgen: %s\n\n%s", e.what(), kUsage);
    return 2;
  }

  try {
    const auto start = std::chrono::steady_clock::now();
    const auto results = settings.mode == "rest" ? unveil::loadgen::runRest(settings)
                                                 : unveil::loadgen::runSessions(settings);
    // Sessions stop counting at the end of the run; REST calls under way then are waited for and counted.
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double wall = settings.mode == "rest" ? elapsed : std::min(elapsed, settings.durationSeconds);
    const nlohmann::json summary = unveil::loadgen::summarize(settings, results, wall);
    const auto& total = summary["total"];
    const auto& latency = summary["latencyMs"];
    std::printf("mode %s%s, %d client(s), %dx%d, %.1f s%s\n", settings.mode.c_str(),
                settings.mode == "session" ? (" (" + settings.script + ")").c_str() : "", settings.clients, settings.width,
                settings.height, wall,
                settings.mode != "rest" ? (", " + std::to_string(static_cast<int>(settings.rateHz)) + " commands/s each").c_str() : "");
    std::printf("  frames/s total %.2f, per client %.2f (%llu frames, %llu still)\n", total["framesPerSecond"].get<double>(),
                total["framesPerSecondPerClient"].get<double>(), total["frames"].get<unsigned long long>(),
                total["stillFrames"].get<unsigned long long>());
    std::printf("  %s latency ms: p50 %.1f  p95 %.1f  p99 %.1f  (%zu samples)\n",
                settings.mode != "rest" ? "command-to-frame" : "request", latency["p50"].get<double>(),
                latency["p95"].get<double>(), latency["p99"].get<double>(), latency["samples"].get<std::size_t>());
    if (settings.mode != "rest") {
      std::printf("  %.2f Mbit/s; %llu interactive frames, %.1f KiB each (at most %.1f KiB), %llu still, %.1f KiB each\n",
                  total["megabitsPerSecond"].get<double>(), total["interactiveFrames"].get<unsigned long long>(),
                  total["interactiveBytesPerFrame"].get<double>() / 1024.0,
                  static_cast<double>(total["interactiveBytesMax"].get<unsigned long long>()) / 1024.0,
                  total["stillFrames"].get<unsigned long long>(), total["stillBytesPerFrame"].get<double>() / 1024.0);
    }
    std::printf("  %.1f KiB/s, %llu commands, %llu errors\n", total["bytesPerSecond"].get<double>() / 1024.0,
                total["commands"].get<unsigned long long>(), total["errors"].get<unsigned long long>());
    for (const auto& [code, count] : total["errorCodes"].items()) {
      std::printf("    %s: %llu\n", code.c_str(), count.get<unsigned long long>());
    }
    if (summary.contains("stalled")) {
      const auto& s = summary["stalled"];
      std::printf("  %d stalled client(s): %llu connections, %llu closed by the server, %llu commands\n",
                  s["clients"].get<int>(), s["connections"].get<unsigned long long>(),
                  s["serverCloses"].get<unsigned long long>(), s["commands"].get<unsigned long long>());
    }
    if (summary.contains("screening")) {
      const auto& s = summary["screening"];
      std::printf("  %llu bags decided, %.1f a minute; bag.next p50 %.1f ms p99 %.1f ms, bag.decide p50 %.1f ms p99 %.1f ms\n",
                  s["decisions"].get<unsigned long long>(), s["decisionsPerMinute"].get<double>(),
                  s["claimMs"]["p50"].get<double>(), s["claimMs"]["p99"].get<double>(),
                  s["decideMs"]["p50"].get<double>(), s["decideMs"]["p99"].get<double>());
      std::printf("  bag.next to the bag's first frame: p50 %.1f ms p99 %.1f ms\n",
                  s["nextToFirstFrameMs"]["p50"].get<double>(), s["nextToFirstFrameMs"]["p99"].get<double>());
    }
    for (const auto& client : summary["perClient"]) {
      if (!client["failure"].get<std::string>().empty()) {
        std::printf("  client failed: %s\n", client["failure"].get<std::string>().c_str());
      }
    }
    if (!out.empty()) {
      std::ofstream file(out);
      file << summary.dump(2) << "\n";
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_loadgen: %s\n", e.what());
    return 1;
  }
  return 0;
}

// The load generator's settings and results, shared by its session and REST drivers.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace unveil::loadgen {

struct Settings {
  static constexpr int kMaxClients = 256;
  static constexpr int kMaxDurationSeconds = 600;
  static constexpr double kMaxRateHz = 200.0;
  std::string mode = "session";  // "session", "rest" or "screening"
  std::string host = "127.0.0.1";
  std::uint16_t port = 8080;
  int clients = 1;               // sessions, or concurrent REST callers
  // Session mode: this many more sessions that stop reading after their first frame and go on sending commands
  // (a client gone quiet); when the server closes one, another takes its place. Not in the healthy figures.
  int stalledClients = 0;
  double durationSeconds = 10.0;
  double rateHz = 30.0;          // commands per second per session
  // Session mode: "cycle" opens the lens (lensTarget), steers it while orbiting, closes it and orbits on, every 90
  // commands; "lens-orbit" opens it once and then only orbits (a steady turn of 0.75 to 0.94 degrees a command,
  // the last session the fastest), the lens open and its path automatic throughout.
  std::string script = "cycle";
  // Where the scripts open the lens on the demo bag's default view: "battery", or "shuriken" (the visible tip of
  // the threat hidden behind the mugs, whose straight axis an orbit soon blocks).
  std::string lensTarget = "battery";
  int width = 640;
  int height = 480;
  std::string volume = "demo-bag";
  int threads = 2;               // client I/O threads
  double bagSeconds = 5.0;       // screening: time each screener looks at a bag (orbiting) before clearing it
  // When set, client i sends `X-Forwarded-User: <userPrefix>-<i>` (a server run with --auth proxy trusting
  // loopback believes it): screeners are distinct users, each holding its own bag.
  std::string userPrefix;
  // Session mode: a quality preset (PROTOCOL.md 5.2) each session sets after it opens; empty: the server's defaults.
  std::string quality;
  // Session mode: after every this many commands the script pauses for kPauseSeconds, long enough for the
  // server's still frame (150 ms after the last input) to follow even where an interactive frame takes a second
  // (the CPU backend at 1920x1080 on a busy machine); 0: no pauses.
  static constexpr double kPauseSeconds = 2.0;
  int pauseEvery = 0;
};

// What one client saw.
struct ClientResult {
  std::uint64_t frames = 0;
  std::uint64_t stillFrames = 0;
  std::uint64_t bytes = 0;        // every frame message, header included
  std::uint64_t stillBytes = 0;   // of those, the still frames'
  std::uint64_t maxInteractiveBytes = 0;
  std::uint64_t commands = 0;
  std::uint64_t errors = 0;            // error replies, failed requests, broken connections
  std::map<std::string, std::uint64_t> errorCodes;  // error replies by code, HTTP failures by status
  std::vector<double> latenciesMs;     // command (or request) to the frame that first shows it
  double activeSeconds = 0.0;
  // Screening: bags decided, and the time from bag.next to its reply and from bag.decide to `decided`.
  std::uint64_t decisions = 0;
  std::vector<double> claimLatenciesMs;
  std::vector<double> decideLatenciesMs;
  std::vector<double> firstFrameLatenciesMs;  // from bag.next to the first frame of the bag's volume
  std::string failure;                 // why the client stopped early, if it did
  bool stalled = false;                // one of the stalled clients
  std::uint64_t serverCloses = 0;      // stalled: the server closed it while it did not read
};

std::vector<ClientResult> runSessions(const Settings& settings);
std::vector<ClientResult> runRest(const Settings& settings);

// Percentile (0..100) by nearest rank; 0 for no samples.
double percentile(std::vector<double> values, double p);
nlohmann::json summarize(const Settings& settings, const std::vector<ClientResult>& results, double wallSeconds);

}  // namespace unveil::loadgen

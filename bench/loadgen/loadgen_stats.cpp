// Turning per-client observations into the figures the load generator prints and writes.
#include <algorithm>
#include <cmath>

#include "bench/loadgen/loadgen.h"

namespace unveil::loadgen {

using nlohmann::json;

double percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double rank = std::ceil(p / 100.0 * static_cast<double>(values.size()));
  const std::size_t index = static_cast<std::size_t>(std::clamp(rank, 1.0, static_cast<double>(values.size()))) - 1;
  return values[index];
}

json summarize(const Settings& settings, const std::vector<ClientResult>& results, double wallSeconds) {
  json perClient = json::array();
  std::vector<double> latencies;
  std::uint64_t frames = 0, bytes = 0, errors = 0, commands = 0, still = 0, decisions = 0, stillBytes = 0;
  std::uint64_t maxInteractiveBytes = 0;
  std::vector<double> claims, decides, firstFrames;
  json errorCodes = json::object();
  std::uint64_t stalledConnections = 0, stalledCloses = 0, stalledCommands = 0;
  std::size_t healthy = 0;
  for (const ClientResult& r : results) {
    if (r.stalled) {
      ++stalledConnections;
      stalledCloses += r.serverCloses;
      stalledCommands += r.commands;
      continue;
    }
    ++healthy;
    const double seconds = r.activeSeconds > 0 ? r.activeSeconds : wallSeconds;
    perClient.push_back(json{{"frames", r.frames},
                             {"framesPerSecond", seconds > 0 ? static_cast<double>(r.frames) / seconds : 0.0},
                             {"stillFrames", r.stillFrames},
                             {"bytes", r.bytes},
                             {"stillBytes", r.stillBytes},
                             {"commands", r.commands},
                             {"errors", r.errors},
                             {"latencyP50Ms", percentile(r.latenciesMs, 50)},
                             {"activeSeconds", r.activeSeconds},
                             {"decisions", r.decisions},
                             {"failure", r.failure}});
    latencies.insert(latencies.end(), r.latenciesMs.begin(), r.latenciesMs.end());
    frames += r.frames;
    bytes += r.bytes;
    errors += r.errors;
    commands += r.commands;
    still += r.stillFrames;
    stillBytes += r.stillBytes;
    maxInteractiveBytes = std::max(maxInteractiveBytes, r.maxInteractiveBytes);
    decisions += r.decisions;
    claims.insert(claims.end(), r.claimLatenciesMs.begin(), r.claimLatenciesMs.end());
    decides.insert(decides.end(), r.decideLatenciesMs.begin(), r.decideLatenciesMs.end());
    firstFrames.insert(firstFrames.end(), r.firstFrameLatenciesMs.begin(), r.firstFrameLatenciesMs.end());
    for (const auto& [code, count] : r.errorCodes) errorCodes[code] = errorCodes.value(code, 0ull) + count;
  }
  const double n = static_cast<double>(std::max<std::size_t>(1, healthy));
  const std::uint64_t interactive = frames - still;
  const auto perFrame = [](std::uint64_t total, std::uint64_t count) {
    return count > 0 ? static_cast<double>(total) / static_cast<double>(count) : 0.0;
  };
  json out{{"mode", settings.mode},
              {"clients", settings.clients},
              {"durationSeconds", wallSeconds},
              {"width", settings.width},
              {"height", settings.height},
              {"rateHz", settings.mode == "session" ? json(settings.rateHz) : json(nullptr)},
              {"volume", settings.volume},
              {"script", settings.mode == "session" ? json(settings.script) : json(nullptr)},
              {"lensTarget", settings.mode == "session" ? json(settings.lensTarget) : json(nullptr)},
              {"quality", settings.quality.empty() ? json(nullptr) : json(settings.quality)},
              {"pauseEvery", settings.pauseEvery},
              {"total",
               {{"frames", frames},
                {"framesPerSecond", static_cast<double>(frames) / wallSeconds},
                {"framesPerSecondPerClient", static_cast<double>(frames) / wallSeconds / n},
                {"stillFrames", still},
                {"bytesPerSecond", static_cast<double>(bytes) / wallSeconds},
                {"megabitsPerSecond", 8e-6 * static_cast<double>(bytes) / wallSeconds},
                {"interactiveFrames", interactive},
                {"interactiveBytesPerFrame", perFrame(bytes - stillBytes, interactive)},
                {"interactiveBytesMax", maxInteractiveBytes},
                {"stillBytesPerFrame", perFrame(stillBytes, still)},
                {"commands", commands},
                {"errors", errors},
                {"errorCodes", errorCodes}}},
              {"latencyMs",
               {{"p50", percentile(latencies, 50)},
                {"p95", percentile(latencies, 95)},
                {"p99", percentile(latencies, 99)},
                {"samples", latencies.size()}}},
              {"perClient", perClient}};
  if (settings.stalledClients > 0) {
    out["stalled"] = json{{"clients", settings.stalledClients},
                          {"connections", stalledConnections},
                          {"serverCloses", stalledCloses},
                          {"commands", stalledCommands}};
  }
  if (settings.mode == "screening") {
    out["rateHz"] = settings.rateHz;
    out["screening"] = json{{"bagSeconds", settings.bagSeconds},
                            {"decisions", decisions},
                            {"decisionsPerMinute", 60.0 * static_cast<double>(decisions) / wallSeconds},
                            {"claimMs", {{"p50", percentile(claims, 50)}, {"p99", percentile(claims, 99)},
                                         {"samples", claims.size()}}},
                            {"decideMs", {{"p50", percentile(decides, 50)}, {"p99", percentile(decides, 99)},
                                          {"samples", decides.size()}}},
                            {"nextToFirstFrameMs", {{"p50", percentile(firstFrames, 50)},
                                                    {"p99", percentile(firstFrames, 99)},
                                                    {"samples", firstFrames.size()}}}};
  }
  return out;
}

}  // namespace unveil::loadgen

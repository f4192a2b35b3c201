// Prometheus text for the server's metrics (names prefixed unveil_, times in seconds as the convention wants).
#include "session/metrics.h"

#include <algorithm>
#include <cstdio>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "screening/audit_chain.h"

namespace unveil::session {

namespace {

std::string number(double v) {
  char text[64];
  std::snprintf(text, sizeof text, "%.9g", v);
  return text;
}

void counter(std::string& out, const char* name, const char* help, std::uint64_t value) {
  out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " counter\n" + name + " " +
         std::to_string(value) + "\n";
}

void gauge(std::string& out, const char* name, const char* help, std::uint64_t value) {
  out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " gauge\n" + name + " " +
         std::to_string(value) + "\n";
}

void atomicMax(std::atomic<std::uint64_t>& target, std::uint64_t value) {
  std::uint64_t seen = target.load();
  while (value > seen && !target.compare_exchange_weak(seen, value)) {
  }
}

}  // namespace

// The action of the record that scores a TIP decision (session/screening_service.cpp writes it).
constexpr std::string_view kActionTipScored = "tip.scored";

void ScreeningCounters::observe(const screening::AuditRecord& r) {
  using namespace screening;
  const bool counted = r.action == kActionBagAdded || r.action == kActionBagRejected ||
                       r.action == kActionBagDecided || r.action == kActionLeaseExpired || r.action == kActionTipScored;
  if (!counted) return;  // most records (session commands, still frames) are read no further
  if (r.action == kActionLeaseExpired) {
    ++leaseExpiries_;
    return;
  }
  const nlohmann::json payload = nlohmann::json::parse(r.payload, nullptr, false);
  if (!payload.is_object()) return;
  const auto text = [&](const char* key) {
    const auto it = payload.find(key);
    return it != payload.end() && it->is_string() ? it->get<std::string>() : std::string();
  };
  if (r.action == kActionBagAdded) {
    ++added_[text("source") == "upload" ? 1 : 0];
  } else if (r.action == kActionBagRejected) {
    ++rejected_[text("previousStatus") == "new" ? 0 : 1];
  } else if (r.action == kActionBagDecided) {
    const int level = payload.value("level", 1) == 2 ? 2 : 1;
    ++decisions_[(level - 1) * 2 + (text("verdict") == "suspect" ? 1 : 0)];
  } else if (r.action == kActionTipScored) {
    ++tip_[payload.value("hit", false) ? 1 : 0];
  }
}

std::uint64_t ScreeningCounters::added(std::string_view source) const { return added_[source == "upload" ? 1 : 0]; }
std::uint64_t ScreeningCounters::rejected(std::string_view stage) const { return rejected_[stage == "intake" ? 0 : 1]; }
std::uint64_t ScreeningCounters::decisions(int level, std::string_view verdict) const {
  return decisions_[(level == 2 ? 2 : 0) + (verdict == "suspect" ? 1 : 0)];
}
std::uint64_t ScreeningCounters::tipScored(bool hit) const { return tip_[hit ? 1 : 0]; }

void ScreeningCounters::write(std::string& out) const {
  out += "# HELP unveil_screening_bags_added_total Bags added to the store, by source.\n"
         "# TYPE unveil_screening_bags_added_total counter\n";
  out += "unveil_screening_bags_added_total{source=\"inbox\"} " + std::to_string(added("inbox")) + "\n";
  out += "unveil_screening_bags_added_total{source=\"upload\"} " + std::to_string(added("upload")) + "\n";
  out += "# HELP unveil_screening_scans_rejected_total Scans kept as rejected bags: at intake (they did not load), "
         "or later (they stopped loading).\n# TYPE unveil_screening_scans_rejected_total counter\n";
  out += "unveil_screening_scans_rejected_total{stage=\"intake\"} " + std::to_string(rejected("intake")) + "\n";
  out += "unveil_screening_scans_rejected_total{stage=\"later\"} " + std::to_string(rejected("later")) + "\n";
  out += "# HELP unveil_screening_decisions_total Decisions, by level and verdict.\n"
         "# TYPE unveil_screening_decisions_total counter\n";
  for (const int level : {1, 2}) {
    for (const char* verdict : {"clear", "suspect"}) {
      out += "unveil_screening_decisions_total{level=\"" + std::to_string(level) + "\",verdict=\"" + verdict +
             "\"} " + std::to_string(decisions(level, verdict)) + "\n";
    }
  }
  out += "# HELP unveil_screening_tip_decisions_total Decisions on bags with a projected threat, by result.\n"
         "# TYPE unveil_screening_tip_decisions_total counter\n";
  out += "unveil_screening_tip_decisions_total{result=\"hit\"} " + std::to_string(tipScored(true)) + "\n";
  out += "unveil_screening_tip_decisions_total{result=\"miss\"} " + std::to_string(tipScored(false)) + "\n";
  counter(out, "unveil_screening_lease_expiries_total", "Leases that ran out: their bags went back to the queue.",
          leaseExpiries());
}

void countScreeningEvents(screening::ScreeningStore& store, ScreeningCounters& counters) {
  store.setAuditObserver([&counters](const screening::AuditRecord& record) { counters.observe(record); });
  counters.enable();
}

std::string screeningGaugesText(screening::ScreeningStore& store, std::uint64_t inboxListings, screening::TimeMs nowMs) {
  std::string out;
  counter(out, "unveil_screening_inbox_listings_total", "Listings of the inbox folder (0 while none is watched).",
          inboxListings);
  out += "# HELP unveil_screening_store_up Whether the screening store answered this scrape.\n"
                    "# TYPE unveil_screening_store_up gauge\n";
  screening::QueueCounts counts;
  try {
    counts = store.queueCounts();
  } catch (const std::exception& e) {
    spdlog::warn("metrics: the screening store did not answer: {}", e.what());
    return out + "unveil_screening_store_up 0\n";
  }
  out += "unveil_screening_store_up 1\n";
  const auto perLevel = [&](const char* name, const char* help, auto value) {
    out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " gauge\n";
    out += std::string(name) + "{level=\"1\"} " + value(counts.level1) + "\n";
    out += std::string(name) + "{level=\"2\"} " + value(counts.level2) + "\n";
  };
  using Level = screening::LevelCounts;
  perLevel("unveil_screening_queue_depth", "Bags waiting in the level's queue.",
           [](const Level& l) { return std::to_string(l.queued); });
  perLevel("unveil_screening_bags_held", "Bags of the level leased to a screener now.",
           [](const Level& l) { return std::to_string(l.assigned); });
  perLevel("unveil_screening_oldest_waiting_seconds",
           "How long the oldest bag waiting in the level's queue has waited (0: none waits).", [&](const Level& l) {
             const double ms = l.oldestQueuedMs ? static_cast<double>(std::max<screening::TimeMs>(0, nowMs - *l.oldestQueuedMs)) : 0.0;
             return number(ms / 1000.0);
           });
  out += "# HELP unveil_screening_bags_decided Bags decided for good, by final verdict.\n"
         "# TYPE unveil_screening_bags_decided gauge\n";
  out += "unveil_screening_bags_decided{verdict=\"clear\"} " + std::to_string(counts.decidedClear) + "\n";
  out += "unveil_screening_bags_decided{verdict=\"suspect\"} " + std::to_string(counts.decidedSuspect) + "\n";
  gauge(out, "unveil_screening_bags_rejected", "Bags kept as rejected.", static_cast<std::uint64_t>(counts.rejected));
  return out;
}

void MsHistogram::observe(double ms) {
  std::size_t bucket = 0;
  while (bucket < kBoundsMs.size() && ms > kBoundsMs[bucket]) ++bucket;
  const std::lock_guard lock(mutex_);
  ++counts_[bucket];
  sumMs_ += ms;
  ++count_;
}

void MsHistogram::write(std::string& out, const std::string& name, const std::string& help) const {
  const std::lock_guard lock(mutex_);
  out += "# HELP " + name + " " + help + "\n# TYPE " + name + " histogram\n";
  std::uint64_t cumulative = 0;
  for (std::size_t i = 0; i < kBoundsMs.size(); ++i) {
    cumulative += counts_[i];
    out += name + "_bucket{le=\"" + number(kBoundsMs[i] / 1000.0) + "\"} " + std::to_string(cumulative) + "\n";
  }
  cumulative += counts_[kBoundsMs.size()];
  out += name + "_bucket{le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  out += name + "_sum " + number(sumMs_ / 1000.0) + "\n";
  out += name + "_count " + std::to_string(count_) + "\n";
}

void Metrics::notePending(std::uint64_t frames, std::uint64_t bytes) {
  atomicMax(maxPendingFrames, frames);
  atomicMax(maxQueuedBytes, bytes);
}

std::string prometheusText(const Metrics& m, const MetricsGauges& g) {
  std::string out;
  out += "# HELP unveil_info Server build and backend.\n# TYPE unveil_info gauge\nunveil_info{backend=\"" + g.backend +
         "\",jpeg_encoder=\"" + g.jpegEncoder + "\"} 1\n";
  out += "# HELP unveil_frames_rendered_total Frames rendered, by origin.\n"
         "# TYPE unveil_frames_rendered_total counter\n";
  out += "unveil_frames_rendered_total{source=\"session\"} " + std::to_string(m.sessionFrames.load()) + "\n";
  out += "unveil_frames_rendered_total{source=\"rest\"} " + std::to_string(m.restFrames.load()) + "\n";
  counter(out, "unveil_frames_dropped_total", "Session frames replaced by a newer one before they were sent.",
          m.droppedFrames.load());
  counter(out, "unveil_rest_bands_total", "Bands that large REST renders were cut into, each one worker turn.",
          m.restBands.load());
  counter(out, "unveil_renders_stopped_total", "Renders stopped at their deadline or because their client went.",
          m.rendersStopped.load());
  counter(out, "unveil_renders_refused_total", "Renders refused before they started: beyond the work budget.",
          m.rendersRefused.load());
  counter(out, "unveil_commands_total", "Session commands received.", m.commands.load());
  counter(out, "unveil_command_errors_total", "Session commands answered with an error.", m.commandErrors.load());
  counter(out, "unveil_http_requests_total", "HTTP requests answered.", m.httpRequests.load());
  counter(out, "unveil_http_errors_total", "HTTP requests answered with a 4xx or 5xx status.", m.httpErrors.load());
  counter(out, "unveil_http_bodies_refused_for_memory_total",
          "Requests answered 503 before their body was read: the memory budget (--max-volume-memory) was spent.",
          m.bodiesRefusedForMemory.load());
  counter(out, "unveil_sign_ins_refused_total", "Tokens and logins that did not verify.", m.signInsRefused.load());
  counter(out, "unveil_sessions_opened_total", "WebSocket sessions accepted.", m.sessionsOpened.load());
  counter(out, "unveil_sessions_rejected_total", "WebSocket upgrades refused at the session limit.",
          m.sessionsRejected.load());
  counter(out, "unveil_write_stall_closes_total", "Sessions closed because a write did not complete in time.",
          m.writeStallCloses.load());
  counter(out, "unveil_rate_limit_closes_total", "Sessions closed for sending too many commands.",
          m.rateLimitCloses.load());
  counter(out, "unveil_oversize_closes_total", "Sessions closed for an oversized message.", m.oversizeCloses.load());
  counter(out, "unveil_accept_errors_total", "Failed accepts (for example out of file descriptors).",
          m.acceptErrors.load());
  counter(out, "unveil_session_bytes_sent_total", "Bytes written to sessions.", m.bytesSent.load());
  gauge(out, "unveil_sessions", "Open WebSocket sessions.", g.sessions);
  gauge(out, "unveil_volumes", "Registered volumes.", g.volumes);
  gauge(out, "unveil_volume_host_bytes", "Host memory of the registered volumes.", g.hostVolumeBytes);
  gauge(out, "unveil_volume_resident_bytes", "Backend (device) memory of the registered volumes.", g.residentBytes);
  gauge(out, "unveil_render_queue_depth", "Clients waiting for a render worker.", g.renderQueueDepth);
  gauge(out, "unveil_session_max_pending_frames", "Most frames ever waiting behind one session's write.",
        m.maxPendingFrames.load());
  gauge(out, "unveil_session_max_queued_bytes", "Most bytes ever waiting behind one session's write.",
        m.maxQueuedBytes.load());
  const auto perDevice = [&](const char* name, const char* help, auto value) {
    out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " gauge\n";
    for (const auto& d : g.devices) out += std::string(name) + "{device=\"" + d.name + "\"} " + std::to_string(value(d)) + "\n";
  };
  using Device = MetricsGauges::Device;
  perDevice("unveil_device_workers", "Render workers of the device.", [](const Device& d) { return d.workers; });
  perDevice("unveil_device_sessions", "Sessions placed on the device.", [](const Device& d) { return d.sessions; });
  perDevice("unveil_device_volumes", "Volumes resident on the device.", [](const Device& d) { return d.volumes; });
  perDevice("unveil_device_resident_bytes", "Device memory held by resident volumes.",
            [](const Device& d) { return d.residentBytes; });
  perDevice("unveil_device_free_bytes", "Free device memory (0 for the CPU backend).",
            [](const Device& d) { return d.freeBytes; });
  m.renderMs.write(out, "unveil_render_seconds", "Time to render one frame.");
  m.encodeMs.write(out, "unveil_encode_seconds", "Time to encode one frame.");
  m.commandToFrameMs.write(out, "unveil_command_to_frame_seconds",
                           "From a command's arrival to the end of the render that first shows it.");
  m.sessionStepMs.write(out, "unveil_session_step_seconds",
                        "Time a session's step holds its render worker before the frame: commands, lens values.");
  if (m.screening.enabled()) m.screening.write(out);
  return out;
}

}  // namespace unveil::session

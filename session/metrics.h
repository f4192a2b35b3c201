// Server counters and timing histograms, written in the Prometheus text exposition format.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "screening/screening_store.h"

namespace unveil::session {

// A fixed-bucket histogram of milliseconds; thread-safe.
class MsHistogram {
 public:
  static constexpr std::array<double, 13> kBoundsMs{1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000};
  void observe(double ms);
  // Appends the _bucket, _sum and _count lines of `name`.
  void write(std::string& out, const std::string& name, const std::string& help) const;

 private:
  mutable std::mutex mutex_;
  std::array<std::uint64_t, kBoundsMs.size() + 1> counts_{};
  double sumMs_ = 0.0;
  std::uint64_t count_ = 0;
};

// Screening's counters, kept as the audit records that tell of each event commit (the store's audit observer, set
// by countScreeningEvents): bags added by source, scans rejected (at intake, or when they stopped loading later),
// decisions by level and verdict, TIP decisions scored as hits or misses, and leases that expired. They count what
// this server wrote since it started; servers sharing one PostgreSQL store count each their own.
class ScreeningCounters {
 public:
  void observe(const screening::AuditRecord& record);
  // Whether they are written: only once a store's records are counted.
  bool enabled() const { return enabled_.load(); }
  void enable() { enabled_ = true; }
  // Appends their lines in the Prometheus text format.
  void write(std::string& out) const;

  std::uint64_t added(std::string_view source) const;      // "inbox", "upload"
  std::uint64_t rejected(std::string_view stage) const;    // "intake", "later"
  std::uint64_t decisions(int level, std::string_view verdict) const;  // 1 or 2; "clear", "suspect"
  std::uint64_t tipScored(bool hit) const;
  std::uint64_t leaseExpiries() const { return leaseExpiries_.load(); }

 private:
  std::atomic<bool> enabled_{false};
  std::array<std::atomic<std::uint64_t>, 2> added_{};      // inbox, upload
  std::array<std::atomic<std::uint64_t>, 2> rejected_{};   // intake, later
  std::array<std::atomic<std::uint64_t>, 4> decisions_{};  // (level - 1) * 2 + (suspect ? 1 : 0)
  std::array<std::atomic<std::uint64_t>, 2> tip_{};        // miss, hit
  std::atomic<std::uint64_t> leaseExpiries_{0};
};

// Counts the store's records from now on.
void countScreeningEvents(screening::ScreeningStore& store, ScreeningCounters& counters);

// Screening's gauges, read from the store at the scrape (one query, ScreeningStore::queueCounts): bags queued and
// held per level, how long the oldest queued bag of each level has waited, and the store's decided and rejected
// bags; unveil_screening_store_up 0 (and no gauges) when the store does not answer. With them the counter of inbox
// listings, which needs no store.
std::string screeningGaugesText(screening::ScreeningStore& store, std::uint64_t inboxListings, screening::TimeMs nowMs);

struct Metrics {
  std::atomic<std::uint64_t> sessionFrames{0};
  std::atomic<std::uint64_t> restFrames{0};
  std::atomic<std::uint64_t> restBands{0};        // bands of REST renders cut for fairness
  std::atomic<std::uint64_t> rendersStopped{0};   // stopped at a deadline or because the client went
  std::atomic<std::uint64_t> rendersRefused{0};   // beyond the work budget
  std::atomic<std::uint64_t> droppedFrames{0};
  std::atomic<std::uint64_t> commands{0};
  std::atomic<std::uint64_t> commandErrors{0};
  std::atomic<std::uint64_t> httpRequests{0};
  std::atomic<std::uint64_t> httpErrors{0};       // 4xx and 5xx answers
  std::atomic<std::uint64_t> bodiesRefusedForMemory{0};  // 503 before the body: the memory budget was spent
  std::atomic<std::uint64_t> signInsRefused{0};          // tokens and logins that did not verify
  std::atomic<std::uint64_t> sessionsOpened{0};
  std::atomic<std::uint64_t> sessionsRejected{0};  // over maxSessions
  std::atomic<std::uint64_t> writeStallCloses{0};
  std::atomic<std::uint64_t> rateLimitCloses{0};
  std::atomic<std::uint64_t> oversizeCloses{0};
  std::atomic<std::uint64_t> acceptErrors{0};
  std::atomic<std::uint64_t> bytesSent{0};
  // The largest number of frames ever waiting for one session's socket (the in-flight write excluded): the
  // "newest wins" slot keeps it at most 1.
  std::atomic<std::uint64_t> maxPendingFrames{0};
  std::atomic<std::uint64_t> maxQueuedBytes{0};
  MsHistogram renderMs;
  MsHistogram encodeMs;
  MsHistogram commandToFrameMs;
  // How long a session's step holds its render worker before the frame renders (commands, the lens's automatic
  // values, and its path when that is chosen in the frame).
  MsHistogram sessionStepMs;
  ScreeningCounters screening;

  void notePending(std::uint64_t frames, std::uint64_t bytes);
};

// Gauges sampled when the text is written.
struct MetricsGauges {
  std::uint64_t sessions = 0;
  std::uint64_t volumes = 0;
  std::uint64_t residentBytes = 0;
  std::uint64_t hostVolumeBytes = 0;
  std::uint64_t renderQueueDepth = 0;
  std::string backend;
  std::string jpegEncoder;
  // One per device group (a GPU, or the CPU backend).
  struct Device {
    std::string name;  // "cuda:0", "cpu"
    std::uint64_t workers = 0;
    std::uint64_t sessions = 0;
    std::uint64_t volumes = 0;
    std::uint64_t residentBytes = 0;
    std::uint64_t freeBytes = 0;
  };
  std::vector<Device> devices;
};

std::string prometheusText(const Metrics& metrics, const MetricsGauges& gauges);

}  // namespace unveil::session

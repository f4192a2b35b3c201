// Session load: each client opens a volume, then orbits the camera and drives the lens at a fixed command rate
// (the cycle script), or opens the lens once and orbits with it open (lens-orbit), matching frames to commands
// through the frame header's last-command id. In screening mode each client is a
// screener: it takes a bag (bag.next), opens its volume, looks at it for bagSeconds, clears it and takes the next,
// until the queue is empty or the time is up. Stalled clients stop reading after their first frame.
#include <algorithm>
#include <atomic>
#include <deque>
#include <functional>
#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include "bench/loadgen/loadgen.h"
#include "protocol/session_messages.h"

namespace unveil::loadgen {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

// Where the demo bag's battery shows in its default view, and the visible tip of the shuriken hidden behind the
// mugs (README, "The lens on the demo bag": 475, 319 of 800 x 600), as fractions of a 4:3 image: a lens.select
// there hits. The camera's field of view is vertical, so on wider images the horizontal offset from the centre
// scales with the height (selectTarget below).
struct LensTarget {
  double x, y;
};
constexpr LensTarget kBattery{0.66, 0.533};
constexpr LensTarget kShurikenTip{475.0 / 800.0, 319.0 / 600.0};
constexpr double kTargetAspect = 4.0 / 3.0;
// A script cycle: select a target, steer the lens while orbiting, close it, orbit on.
constexpr int kCycleTicks = 90;
constexpr std::size_t kMaxQueuedCommands = 16;
constexpr double kSwingDegrees = 20.0;
// lens-orbit: a steady turn about the bag, a little faster for each session (up to kTurnSpread more for the last),
// so that no two sessions see the bag from one eye after their first move and none comes back to an eye it had
// within a run of up to a quarter of a minute.
constexpr double kTurnDegreesPerCommand = 0.75;
constexpr double kTurnSpread = 0.25;

class LoadSession : public std::enable_shared_from_this<LoadSession> {
 public:
  LoadSession(net::io_context& ioc, const Settings& settings, Clock::time_point endAt, std::atomic<int>& doneCount,
              int index, bool stalls)
      : settings_(settings), ws_(net::make_strand(ioc)), timer_(ws_.get_executor()), endAt_(endAt),
        doneCount_(doneCount), index_(index), stalls_(stalls) {
    result.stalled = stalls;
  }

  // Finished because the server closed it while it did not read (not because it never connected or opened).
  bool closedWhileStalled() const { return done_ && result.serverCloses > 0; }

  void start(const tcp::resolver::results_type& endpoints) {
    startedAt_ = Clock::now();
    beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(10));
    beast::get_lowest_layer(ws_).async_connect(endpoints, [self = shared_from_this()](beast::error_code e,
                                                                                      const tcp::endpoint&) {
      if (e) return self->fail("connect: " + e.message());
      beast::get_lowest_layer(self->ws_).expires_never();
      self->ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
      self->ws_.read_message_max(64u << 20);
      if (!self->settings_.userPrefix.empty()) {
        const std::string user = self->settings_.userPrefix + "-" + std::to_string(self->index_);
        self->ws_.set_option(websocket::stream_base::decorator([user](websocket::request_type& request) {
          request.set("X-Forwarded-User", user);
          request.set("X-Forwarded-Role", "screener");
        }));
      }
      self->ws_.async_handshake(self->settings_.host, "/api/v1/session", [self](beast::error_code he) {
        if (he) return self->fail("handshake: " + he.message());
        self->doRead();
      });
    });
  }

  ClientResult result;

 private:
  void fail(const std::string& why) {
    if (done_) return;
    if (stalled_) {
      // A client that stopped reading is closed by the server: what it is there to provoke, not an error.
      ++result.serverCloses;
      return finish();
    }
    if (result.failure.empty()) result.failure = why;
    ++result.errors;
    finish();
  }

  void finish() {
    if (done_) return;
    done_ = true;
    timer_.cancel();
    ++doneCount_;
    result.activeSeconds = std::chrono::duration<double>(Clock::now() - startedAt_).count();
  }

  void doRead() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code e, std::size_t bytes) {
      self->onRead(e, bytes);
    });
  }

  void onRead(beast::error_code e, std::size_t bytes) {
    if (e) {
      if (closing_ && (e == websocket::error::closed || e == net::error::operation_aborted)) return finish();
      return fail("read: " + e.message());
    }
    const auto now = Clock::now();
    if (ws_.got_binary()) {
      onFrame(now, bytes);
    } else {
      onText(beast::buffers_to_string(buffer_.data()));
    }
    buffer_.consume(buffer_.size());
    if (!stalled_) doRead();
  }

  void onFrame(Clock::time_point now, std::size_t bytes) {
    const auto data = buffer_.data();
    protocol::FrameHeader header;
    try {
      header = protocol::decodeFrameHeader(
          std::span(static_cast<const std::uint8_t*>(data.data()), data.size()));
    } catch (const std::exception& ex) {
      return fail(std::string("bad frame: ") + ex.what());
    }
    if (closing_) return;
    if (screening() && viewReady_ && !firstFrameSeen_) {
      firstFrameSeen_ = true;
      result.firstFrameLatenciesMs.push_back(std::chrono::duration<double, std::milli>(now - claimAt_).count());
    }
    ++result.frames;
    result.bytes += bytes;
    if (header.flags & protocol::FrameHeader::kStill) {
      ++result.stillFrames;
      result.stillBytes += bytes;
    } else {
      result.maxInteractiveBytes = std::max<std::uint64_t>(result.maxInteractiveBytes, bytes);
    }
    // Every command up to the frame's last-command id is shown by it for the first time.
    for (auto it = sentAt_.begin(); it != sentAt_.end() && it->first <= header.lastCommandId;) {
      result.latenciesMs.push_back(std::chrono::duration<double, std::milli>(now - it->second).count());
      it = sentAt_.erase(it);
    }
    if (!started_) {
      started_ = true;
      stalled_ = stalls_;
      tick();
    }
  }

  void onText(const std::string& text) {
    json j;
    try {
      j = json::parse(text);
    } catch (const std::exception&) {
      return fail("bad reply");
    }
    const std::string type = j.value("type", "");
    // Replies are in order, so a newer reply always wins; a lens command is only sent after `picked` opened it.
    if (type == "hello") {
      if (screening()) return takeBag();
      send(json{{"type", "open"}, {"id", nextId_++}, {"volume", settings_.volume}, {"width", settings_.width},
                {"height", settings_.height}});
      if (!settings_.quality.empty()) send(json{{"type", "quality"}, {"id", nextId_++}, {"preset", settings_.quality}});
    } else if (type == "bag") {
      result.claimLatenciesMs.push_back(std::chrono::duration<double, std::milli>(Clock::now() - bagCommandAt_).count());
      if (j["bag"].is_null()) {
        // The queue is empty: this screener is done.
        closing_ = true;
        timer_.cancel();
        return closeWhenIdle();
      }
      holding_ = true;
      viewReady_ = false;
      firstFrameSeen_ = false;
      claimAt_ = bagCommandAt_;
      bagVolume_ = j["volume"].get<std::string>();
      bagOpenedAt_ = Clock::now();
      send(json{{"type", "open"}, {"id", nextId_++}, {"volume", j["volume"]}, {"width", settings_.width},
                {"height", settings_.height}});
    } else if (type == "decided") {
      result.decideLatenciesMs.push_back(std::chrono::duration<double, std::milli>(Clock::now() - bagCommandAt_).count());
      ++result.decisions;
      holding_ = false;
      deciding_ = false;
      if (Clock::now() < endAt_) takeBag();
    } else if (type == "state") {
      // The bag's volume is open once a state names it: view commands reach it from then on.
      if (screening() && holding_ && j.value("volume", "") == bagVolume_) viewReady_ = true;
    } else if (type == "picked") {
      lensOpen_ = j["hit"].get<bool>();
      if (lensOrbit() && !lensOpen_) return fail("lens-orbit: the pick on the demo bag's " + settings_.lensTarget + " missed");
    } else if (type == "error") {
      // The server closes a decided bag's volume under the session: expected between bags, not a failure.
      if (screening() && j["error"].value("code", "") == "volume_removed") return;
      ++result.errors;
      ++result.errorCodes[j["error"].value("code", "?")];
      // A command that failed never shows in a frame.
      if (j["id"].is_number_unsigned()) sentAt_.erase(j["id"].get<std::uint64_t>());
    }
  }

  bool screening() const { return settings_.mode == "screening"; }
  bool lensOrbit() const { return settings_.mode == "session" && settings_.script == "lens-orbit"; }

  void takeBag() {
    bagCommandAt_ = Clock::now();
    send(json{{"type", "bag.next"}, {"id", nextId_++}});
  }

  json selectTarget(std::uint64_t id) const {
    const LensTarget target = settings_.lensTarget == "shuriken" ? kShurikenTip : kBattery;
    return json{{"type", "lens.select"}, {"id", id},
                {"px", {std::round(0.5 * settings_.width + (target.x - 0.5) * kTargetAspect * settings_.height),
                         std::round(settings_.height * target.y)}}};
  }

  // The next command of the script; none while lens-orbit waits for its pick.
  std::optional<json> nextCommand() {
    if (lensOrbit() && !lensOpen_) {
      if (selectSent_) return std::nullopt;
      // From the default view, before any orbit: the battery is where the pick expects it.
      selectSent_ = true;
      return selectTarget(nextId_++);
    }
    const int t = tick_++ % kCycleTicks;
    const std::uint64_t id = nextId_++;
    const double sign = (t / 10) % 2 == 0 ? 1.0 : -1.0;
    if (lensOrbit()) {
      const double share = settings_.clients > 1 ? static_cast<double>(index_ - 1) / (settings_.clients - 1) : 0.0;
      return json{{"type", "camera"}, {"id", id}, {"orbit", {kTurnDegreesPerCommand * (1.0 + kTurnSpread * share), 0.0}}};
    }
    if (t == 0) {
      // Wait for `picked` before steering: the lens may not open if the pick misses.
      lensOpen_ = false;
      return selectTarget(id);
    }
    if (t == 60 && lensOpen_) {
      lensOpen_ = false;
      return json{{"type", "lens.close"}, {"id", id}};
    }
    if (lensOpen_ && t < 60) {
      if (t % 5 == 0) return json{{"type", "lens.radius"}, {"id", id}, {"deltaPx", 3.0 * sign}};
      if (t % 7 == 0) return json{{"type", "lens.focus"}, {"id", id}, {"dxPx", 0}, {"dyPx", 0}, {"dDepthMm", 2.0 * sign}};
      if (t % 11 == 0) return json{{"type", "lens.rotate"}, {"id", id}, {"dYawDegrees", 2.0 * sign}};
    }
    return swing(t, id);
  }

  // The camera swings to and fro and is back where it started when the next cycle selects the target again.
  json swing(int t, std::uint64_t id) {
    const double wanted = kSwingDegrees * std::sin(2.0 * std::numbers::pi * (t + 1) / kCycleTicks);
    const double step = wanted - yawDegrees_;
    yawDegrees_ = wanted;
    return json{{"type", "camera"}, {"id", id}, {"orbit", {step, 0.0}}};
  }

  void tick() {
    if (done_) return;
    const auto now = Clock::now();
    if (now >= endAt_) {
      closing_ = true;
      timer_.cancel();
      return closeWhenIdle();
    }
    // The decision waits for the frames of the commands sent (a bag command does not wait for view commands
    // still queued in the session, which would then reach a closed volume), at most a second.
    const auto onBag = now - bagOpenedAt_;
    const auto bagTime = std::chrono::duration<double>(settings_.bagSeconds);
    if (screening() && holding_ && !deciding_ && onBag >= bagTime &&
        (sentAt_.empty() || onBag >= bagTime + std::chrono::seconds(1))) {
      deciding_ = true;
      bagCommandAt_ = now;
      // View commands not yet sent would reach a volume about to close.
      while (queue_.size() > (writing_ ? 1u : 0u)) queue_.pop_back();
      send(json{{"type", "bag.decide"}, {"id", nextId_++}, {"verdict", "clear"}});
    }
    // A screener between bags sends no view commands.
    const bool lookingAtBag = holding_ && viewReady_ && !deciding_ &&
                              now - bagOpenedAt_ < std::chrono::duration<double>(settings_.bagSeconds);
    if (queue_.size() < kMaxQueuedCommands && (!screening() || lookingAtBag)) {
      if (const std::optional<json> command = nextCommand()) {
        sentAt_[(*command)["id"].get<std::uint64_t>()] = now;
        ++result.commands;
        send(*command);
      }
    }
    nextTickAt_ = (nextTickAt_ == Clock::time_point{} ? now : nextTickAt_) +
                  std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / settings_.rateHz));
    if (settings_.pauseEvery > 0 && result.commands > 0 && result.commands % settings_.pauseEvery == 0 &&
        result.commands != pausedAfter_) {
      pausedAfter_ = result.commands;
      nextTickAt_ += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(Settings::kPauseSeconds));
    }
    timer_.expires_at(nextTickAt_);
    timer_.async_wait([self = shared_from_this()](beast::error_code e) {
      if (!e) self->tick();
    });
  }

  void send(const json& command) {
    queue_.push_back(command.dump());
    doWrite();
  }

  void doWrite() {
    if (writing_ || queue_.empty() || done_) return;
    writing_ = true;
    ws_.text(true);
    ws_.async_write(net::buffer(queue_.front()), [self = shared_from_this()](beast::error_code e, std::size_t) {
      self->writing_ = false;
      self->queue_.pop_front();
      if (e) return self->fail("write: " + e.message());
      if (self->closing_) return self->closeWhenIdle();
      self->doWrite();
    });
  }

  void closeWhenIdle() {
    if (writing_ || closeSent_) return;
    closeSent_ = true;
    ws_.async_close(websocket::close_code::normal, [self = shared_from_this()](beast::error_code) { self->finish(); });
  }

  const Settings& settings_;
  websocket::stream<beast::tcp_stream> ws_;
  net::steady_timer timer_;
  Clock::time_point endAt_;
  Clock::time_point startedAt_;
  Clock::time_point nextTickAt_{};
  std::atomic<int>& doneCount_;
  int index_;
  bool stalls_;
  bool stalled_ = false;  // reads no more
  beast::flat_buffer buffer_;
  std::deque<std::string> queue_;
  std::map<std::uint64_t, Clock::time_point> sentAt_;
  std::uint64_t nextId_ = 1;
  int tick_ = 0;
  std::uint64_t pausedAfter_ = 0;  // the command count at the last pause
  double yawDegrees_ = 0.0;
  bool writing_ = false;
  bool started_ = false;
  bool lensOpen_ = false;
  bool selectSent_ = false;  // lens-orbit: its one lens.select
  bool holding_ = false;   // screening: a bag is taken and its volume open
  bool deciding_ = false;  // screening: bag.decide sent, `decided` not yet back
  bool viewReady_ = false; // screening: a state of the bag's volume has come
  std::string bagVolume_;
  bool firstFrameSeen_ = false;
  Clock::time_point claimAt_;
  Clock::time_point bagOpenedAt_;
  Clock::time_point bagCommandAt_;
  bool closing_ = false;
  bool closeSent_ = false;
  std::atomic<bool> done_ = false;  // read by the run loop to replace a closed stalled client
};

}  // namespace

std::vector<ClientResult> runSessions(const Settings& settings) {
  net::io_context ioc;
  tcp::resolver resolver(ioc);
  const auto endpoints = resolver.resolve(settings.host, std::to_string(settings.port));
  const auto endAt = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(settings.durationSeconds));
  std::atomic<int> doneCount{0};
  std::vector<std::shared_ptr<LoadSession>> sessions;
  for (int i = 0; i < settings.clients + settings.stalledClients; ++i) {
    sessions.push_back(std::make_shared<LoadSession>(ioc, settings, endAt, doneCount, i + 1, i >= settings.clients));
    sessions.back()->start(endpoints);
  }
  // Stalled clients the server closed, replaced until the last second of the run (index into sessions).
  std::vector<std::size_t> stalled;
  for (std::size_t i = static_cast<std::size_t>(settings.clients); i < sessions.size(); ++i) stalled.push_back(i);
  const auto replaceClosed = [&] {
    if (Clock::now() > endAt - std::chrono::seconds(1)) return;
    for (std::size_t& slot : stalled) {
      // One that failed before it stalled is not replaced: its replacement would fail the same way, ten times a
      // second.
      if (!sessions[slot]->closedWhileStalled()) continue;
      const int index = static_cast<int>(slot) + 1;
      sessions.push_back(std::make_shared<LoadSession>(ioc, settings, endAt, doneCount, index, true));
      sessions.back()->start(endpoints);
      slot = sessions.size() - 1;
    }
  };
  // The run is bounded: whatever is still open ten seconds after the end is abandoned.
  net::steady_timer guard(ioc);
  std::function<void()> watch = [&] {
    guard.expires_after(std::chrono::milliseconds(100));
    guard.async_wait([&](beast::error_code e) {
      if (e) return;
      replaceClosed();
      if (doneCount.load() == static_cast<int>(sessions.size()) || Clock::now() > endAt + std::chrono::seconds(10)) {
        ioc.stop();
        return;
      }
      watch();
    });
  };
  watch();
  std::vector<std::thread> threads;
  for (int i = 1; i < settings.threads; ++i) threads.emplace_back([&ioc] { ioc.run(); });
  ioc.run();
  for (auto& t : threads) t.join();
  std::vector<ClientResult> results;
  for (auto& s : sessions) results.push_back(s->result);
  return results;
}

}  // namespace unveil::loadgen

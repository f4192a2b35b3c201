// unveil_screener_cost: a screener's inputs and seconds from bag open to the threat on screen, with the lens tour
// ("next candidate" until the threat shows) and without it (a fixed orbit search with a double-click on what shows),
// through the server's own session on each threat bag of the measure set. bench/assist/README.md says what counts.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "bench/assist/assist_bags.h"
#include "bench/assist/session_tour.h"
#include "bench/assist/tour_share.h"
#include "protocol/session_messages.h"
#include "render/assist/candidate_fit.h"
#include "render/assist/candidates.h"
#include "render/backend.h"
#include "render/demo/bag_painter.h"
#include "render/io/volume_loader.h"

using namespace unveil;
using namespace unveil::assist_bench;
using nlohmann::json;

namespace {

constexpr const char* kUsage =
    "usage: unveil_screener_cost --measure DIR [--weights FILE] [--only SEED,SEED,...] [--tour-share | --share-only]\n"
    "                            [--json FILE] [--view VIEW.json] [--threads N]\n"
    "DIR holds labels.json and the bags of unveil_assist_bags (the measure set). --weights: the candidate score's\n"
    "weights (default bench/assist/fitted_weights.json). --tour-share: also the tour's share at the threat's\n"
    "candidate, from the default view and after a 20-degree orbit, as unveil_assist_bench measures it; --share-only:\n"
    "that alone.\n";

// "On screen": docs/tip.md's seen share of the threat, inside the lens when one is open, else in the whole frame,
// at least this, over at least kMinThreatPixels of the threat's pixels (a lens that holds a few of them shows
// no threat).
constexpr double kOnScreenShare = 0.85;
constexpr std::size_t kMinThreatPixels = 50;
// Without the tour a screener double-clicks the threat where at least this many of its pixels show (the picture
// changes with it), at the one nearest their centroid.
constexpr std::size_t kMinPickPixels = 10;

// The Keystroke-Level Model (Card, Moran and Newell, "The keystroke-level model for user performance time with
// interactive systems", Communications of the ACM 23(7), 1980): M mental preparation 1.35 s, K a keystroke 0.2 s
// (a skilled typist), P pointing with a mouse 1.1 s, B a button press or release 0.1 s. Each input is prepared
// (M), as the model's rules place M before each command.
constexpr double kMentalS = 1.35, kKeyS = 0.2, kPointS = 1.1, kButtonS = 0.1;
constexpr double kNextCandidateS = kMentalS + kKeyS;                   // N: M K
constexpr double kOrbitDragS = kMentalS + kButtonS + kPointS + kButtonS;  // a drag in the view: M B P B
constexpr double kDoubleClickS = kMentalS + kPointS + 4 * kButtonS;    // M P B B B B
constexpr double kCloseLensS = kMentalS + kPointS + 2 * kButtonS;      // the lens panel's close button: M P B B

// The search without the tour: from the default view, orbits (one drag each) to 11 more views on two great
// circles: the yaw circle in 30-degree steps to the back (180), then the pitch circle through the front (30, 60
// and 89 degrees up, the session's limit, then 30 and 60 down).
struct OrbitStep {
  float yaw, pitch;
};
constexpr OrbitStep kSearchOrbits[] = {{30, 0},  {30, 0},  {30, 0}, {30, 0}, {30, 0},   {30, 0},
                                       {-180, 30}, {0, 30}, {0, 29}, {0, -119}, {0, -30}};

struct Options {
  std::filesystem::path measure, json;
  std::filesystem::path weights = UNVEIL_SOURCE_DIR "/bench/assist/fitted_weights.json";
  std::filesystem::path view = UNVEIL_SOURCE_DIR "/examples/packs/real-items-default.json";
  std::set<std::uint32_t> only;
  bool tourShare = false;
  bool cost = true;
  int threads = 0;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}

json vec(Vec3f v) { return json::array({v.x, v.y, v.z}); }

// As unveil_assist_bench counts it: the anchor on the threat (a voxel diagonal), the centre in its padded box.
bool isThreatCandidate(const Projection& threat, const BagLabel& label, const Candidate& c) {
  const Vec3f s = threat.bagSpacingMm;
  const float voxel = std::max(s.x, std::max(s.y, s.z));
  const Vec3f pad{voxel, voxel, voxel};
  return distanceToThreat(threat, c.anchorMm) <= std::sqrt(3.f) * voxel &&
         candidateInBox(c, {label.boxMinMm - pad, label.boxMaxMm + pad});
}

bool onScreen(const TourShare& s) { return s.threatPixels >= kMinThreatPixels && s.seen() >= kOnScreenShare; }

// One strategy's way to the threat on one bag.
struct Cost {
  bool found = false;
  int inputs = 0;
  double humanS = 0.0;    // the model's time for the inputs
  double sessionS = 0.0;  // the session's own pacing from the first frame to the one that shows it (animations, delays)
  double renderS = 0.0;   // the still frames' render time, measured
  int views = 0;          // frames looked at
  std::string how;
  double serverS() const { return sessionS + renderS; }
  double totalS() const { return humanS + serverS(); }
};

// The shared parts of a bag: its record, the session's candidates, the threat's pictures.
struct Bag {
  std::shared_ptr<session::VolumeRecord> record;
  TourCandidates candidates;
  std::unique_ptr<LoadedVolume> without;
  std::unique_ptr<ThreatRenders> renders;
};

void openView(SessionDriver& d, const RenderView& view, const std::string& volumeId) {
  d.send({{"type", "open"}, {"volume", volumeId}, {"width", view.width}, {"height", view.height}});
  d.send({{"type", "camera"}, {"eye", vec(view.camera.eye)}, {"center", vec(view.camera.center)},
          {"up", vec(view.camera.up)}, {"fovYDegrees", view.camera.fovYDegrees}});
  d.send({{"type", "transferFunction"}, {"preset", view.transferFunction.preset}});
  d.send({{"type", "shading"}, {"enabled", view.shading.enabled != 0}});
  if (!d.settle()) throw std::runtime_error("the session never settled after opening");
}

// The still frame the screener now looks at, measured; its time goes to the cost.
TourShare lookAt(RenderBackend& backend, SessionDriver& d, const Bag& bag, Cost& cost, session::Clock::time_point start,
                 std::vector<Vec2f>* differsPx = nullptr) {
  if (!d.settle() || !d.still()) throw std::runtime_error("no still frame");
  const TourShare s = shareInView(backend, bag.record->loaded, *bag.without, *bag.renders, *d.still(), differsPx);
  cost.renderS += 1e-3 * s.renderMs;
  cost.sessionS = std::chrono::duration<double>(d.now() - start).count();
  ++cost.views;
  d.forgetStill();
  return s;
}

Cost withTour(RenderBackend& backend, const Bag& bag, const RenderView& view) {
  Cost cost;
  SessionDriver d(bag.record, bag.candidates.cache.get());
  openView(d, view, bag.record->id);
  const session::Clock::time_point start = d.now();
  // The first frame came with the open; look at it again as the still the session sent.
  if (!d.still()) throw std::runtime_error("no still frame at open");
  const RenderView first = *d.still();
  const TourShare atOpen = shareInView(backend, bag.record->loaded, *bag.without, *bag.renders, first);
  cost.renderS += 1e-3 * atOpen.renderMs;
  ++cost.views;
  if (onScreen(atOpen)) {
    cost.found = true;
    cost.how = "at open";
    return cost;
  }
  const int count = static_cast<int>(
      std::min<std::size_t>(bag.candidates.search->candidates.size(), protocol::kMaxCandidateIndex));
  for (int press = 1; press <= count; ++press) {
    d.forgetStill();
    d.send({{"type", "lens.candidate"}, {"index", "next"}});
    ++cost.inputs;
    cost.humanS += kNextCandidateS;
    const TourShare s = lookAt(backend, d, bag, cost, start);
    if (onScreen(s)) {
      cost.found = true;
      cost.how = "candidate " + std::to_string(press);
      return cost;
    }
  }
  cost.how = "not after " + std::to_string(count) + " candidates";
  return cost;
}

Cost withoutTour(RenderBackend& backend, const Bag& bag, const RenderView& view) {
  Cost cost;
  SessionDriver d(bag.record, bag.candidates.cache.get());
  openView(d, view, bag.record->id);
  const session::Clock::time_point start = d.now();
  const int views = 1 + static_cast<int>(std::size(kSearchOrbits));
  for (int v = 0; v < views; ++v) {
    if (v > 0) {
      d.send({{"type", "camera"}, {"orbit", {kSearchOrbits[v - 1].yaw, kSearchOrbits[v - 1].pitch}}});
      ++cost.inputs;
      cost.humanS += kOrbitDragS;
    }
    std::vector<Vec2f> shows;
    const TourShare plain = lookAt(backend, d, bag, cost, start, &shows);
    if (onScreen(plain)) {
      cost.found = true;
      cost.how = "view " + std::to_string(v);
      return cost;
    }
    if (shows.size() < kMinPickPixels) continue;
    Vec2f mean{0.f, 0.f};
    for (const Vec2f& p : shows) mean = Vec2f{mean.x + p.x, mean.y + p.y};
    mean = mean * (1.f / static_cast<float>(shows.size()));
    const Vec2f px = *std::min_element(shows.begin(), shows.end(), [&](Vec2f a, Vec2f b) {
      return length(a - mean) < length(b - mean);
    });
    const std::uint64_t pick = d.send({{"type", "lens.select"}, {"px", {px.x, px.y}}});
    ++cost.inputs;
    cost.humanS += kDoubleClickS;
    if (!d.settle()) throw std::runtime_error("the session never settled after a pick");
    const auto reply = d.replyTo(pick);
    if (!reply || !reply->value("hit", false)) continue;  // nothing opened: on to the next view
    const TourShare lensed = lookAt(backend, d, bag, cost, start);
    if (onScreen(lensed)) {
      cost.found = true;
      cost.how = "lens at view " + std::to_string(v);
      return cost;
    }
    d.send({{"type", "lens.close"}});
    ++cost.inputs;
    cost.humanS += kCloseLensS;
    if (!d.settle()) throw std::runtime_error("the session never settled after closing the lens");
    d.forgetStill();
  }
  cost.how = "not in " + std::to_string(views) + " views";
  return cost;
}

json costJson(const Cost& c) {
  return {{"found", c.found}, {"inputs", c.inputs}, {"humanS", c.humanS}, {"sessionS", c.sessionS},
          {"renderS", c.renderS}, {"views", c.views}, {"how", c.how}};
}

}  // namespace

int main(int argc, char** argv) {
  try {
    Options o;
    std::string command = "unveil_screener_cost";
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      command += " " + a;
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
        command += std::string(" ") + argv[i + 1];
        return argv[++i];
      };
      if (a == "--measure") o.measure = next();
      else if (a == "--weights") o.weights = next();
      else if (a == "--only") {
        std::stringstream list(next());
        for (std::string seed; std::getline(list, seed, ',');) o.only.insert(static_cast<std::uint32_t>(std::stoul(seed)));
      } else if (a == "--tour-share") o.tourShare = true;
      else if (a == "--share-only") o.tourShare = true, o.cost = false;
      else if (a == "--json") o.json = next();
      else if (a == "--view") o.view = next();
      else if (a == "--threads") o.threads = std::stoi(next());
      else {
        std::fputs(kUsage, stderr);
        return 2;
      }
    }
    if (o.measure.empty()) {
      std::fputs(kUsage, stderr);
      return 2;
    }
    spdlog::set_level(spdlog::level::warn);
    const LabelFile measure = readLabels(o.measure / "labels.json");
    checkBagSet(measure, kMeasureSet);
    const CandidateWeights weights = parseCandidateWeights(readText(o.weights));
    const RenderView view = readViewFile(o.view);
    const auto backend = makeCpuBackend(o.threads);

    struct Result {
      const BagLabel* label;
      int threatIndex = 0;
      Cost tour, search;
      SessionTour share;
    };
    std::vector<Result> results;
    for (const BagLabel& label : measure.bags) {
      if (!label.hasThreat || (!o.only.empty() && !o.only.count(label.seed))) continue;
      Volume withVolume = loadVolume(measure.folder / label.file);
      const Projection threat = labelledProjection(withVolume, label);
      Volume withoutVolume = loadVolume(measure.folder / label.withoutFile);
      // Rendered on the packer's whole scale, as packed (as unveil_assist_bench renders them).
      withVolume.setValueRange(0.f, kBagValueScale);
      withoutVolume.setValueRange(0.f, kBagValueScale);
      Result r;
      r.label = &label;
      if (o.tourShare) {
        r.share = measureSessionTour(
            *backend, Volume(withVolume), LoadedVolume("without", Volume(withoutVolume)), threat, view, weights,
            [&](const Candidate& c) { return isThreatCandidate(threat, label, c); }, o.threads);
      }
      Bag bag;
      bag.record = std::make_shared<session::VolumeRecord>("bag", std::move(withVolume));
      bag.candidates = searchTourCandidates(bag.record, weights);
      if (!bag.candidates.search) throw std::runtime_error(label.file + ": the candidate search did not finish");
      for (std::size_t i = 0; i < bag.candidates.search->candidates.size() && r.threatIndex == 0; ++i) {
        if (isThreatCandidate(threat, label, bag.candidates.search->candidates[i])) r.threatIndex = static_cast<int>(i) + 1;
      }
      bag.without = std::make_unique<LoadedVolume>("without", std::move(withoutVolume));
      bag.renders = std::make_unique<ThreatRenders>(*bag.without, threat, o.threads);
      if (o.cost) {
        r.tour = withTour(*backend, bag, view);
        r.search = withoutTour(*backend, bag, view);
      }
      std::fprintf(stderr, "%u %s %s: threat candidate %d", label.seed, label.threat.c_str(), hidingName(label.hiding),
                   r.threatIndex);
      if (o.cost) {
        std::fprintf(stderr, "; tour %s, %d inputs, %.1f s + %.2f s; search %s, %d inputs, %.1f s + %.2f s",
                     r.tour.how.c_str(), r.tour.inputs, r.tour.humanS, r.tour.serverS(), r.search.how.c_str(),
                     r.search.inputs, r.search.humanS, r.search.serverS());
      }
      if (o.tourShare && r.share.index > 0) {
        std::fprintf(stderr, "; tour share %.2f / %.2f (taken in %.2f / %.2f, radius %.0f px, standoff %.1f mm, fov %.0f, path %s %d)%s%s",
                     r.share.atDefault.seen(), r.share.afterOrbit.seen(), r.share.atDefault.takenIn(),
                     r.share.afterOrbit.takenIn(), r.share.atDefault.radiusPx, r.share.atDefault.standoffMm,
                     r.share.atDefault.fovDegrees, r.share.atDefault.path.c_str(), r.share.atDefault.waypoints,
                     r.share.error.empty() ? "" : " error: ", r.share.error.c_str());
      }
      std::fputc('\n', stderr);
      results.push_back(std::move(r));
    }

    // Per hiding class: found share, and over the bags found, inputs and seconds at p50 and p90.
    json out{{"command", command}, {"weights", o.weights.string()}, {"onScreenShare", kOnScreenShare},
             {"minThreatPixels", kMinThreatPixels}, {"bags", json::array()}};
    for (const Result& r : results) {
      json b{{"seed", r.label->seed}, {"threat", r.label->threat}, {"hiding", hidingName(r.label->hiding)},
             {"threatCandidate", r.threatIndex}, {"tour", costJson(r.tour)}, {"search", costJson(r.search)}};
      if (o.tourShare && r.share.index > 0) {
        b["tourShare"] = {{"atDefault", r.share.atDefault.seen()}, {"afterOrbit", r.share.afterOrbit.seen()},
                          {"error", r.share.error}};
      }
      out["bags"].push_back(b);
    }
    if (o.cost) std::printf("| hiding | bags | strategy | found | inputs p50 / p90 | human s p50 / p90 | server s p50 / p90 (session + render) | total s p50 / p90 |\n");
    if (o.cost) std::printf("|---|---|---|---|---|---|---|---|\n");
    json summary = json::object();
    for (const char* hiding : {"placed", "mostly-hidden", "wholly-hidden", "all"}) {
      if (!o.cost) break;
      for (const char* strategy : {"tour", "search"}) {
        std::vector<double> inputs, human, server, total;
        int bags = 0, found = 0;
        for (const Result& r : results) {
          if (std::string(hiding) != "all" && hidingName(r.label->hiding) != std::string(hiding)) continue;
          ++bags;
          const Cost& c = std::string(strategy) == "tour" ? r.tour : r.search;
          if (!c.found) continue;
          ++found;
          inputs.push_back(c.inputs);
          human.push_back(c.humanS);
          server.push_back(c.serverS());
          total.push_back(c.totalS());
        }
        if (bags == 0) continue;
        std::printf("| %s | %d | %s | %d (%.0f %%) | %.0f / %.0f | %.1f / %.1f | %.2f / %.2f | %.1f / %.1f |\n", hiding, bags,
                    std::string(strategy) == "tour" ? "the tour" : "orbit search", found, 100.0 * found / bags,
                    percentile(inputs, 0.5), percentile(inputs, 0.9), percentile(human, 0.5), percentile(human, 0.9),
                    percentile(server, 0.5), percentile(server, 0.9), percentile(total, 0.5), percentile(total, 0.9));
        summary[hiding][strategy] = {{"bags", bags}, {"found", found},
                                     {"inputsP50", percentile(inputs, 0.5)}, {"inputsP90", percentile(inputs, 0.9)},
                                     {"humanSP50", percentile(human, 0.5)}, {"humanSP90", percentile(human, 0.9)},
                                     {"serverSP50", percentile(server, 0.5)}, {"serverSP90", percentile(server, 0.9)},
                                     {"totalSP50", percentile(total, 0.5)}, {"totalSP90", percentile(total, 0.9)}};
      }
    }
    out["summary"] = summary;
    if (o.tourShare) {
      int bags = 0, ok = 0;
      for (const Result& r : results) {
        if (r.share.index == 0) continue;
        ++bags;
        ok += r.share.error.empty() && r.share.atDefault.seen() >= kOnScreenShare && r.share.afterOrbit.seen() >= kOnScreenShare;
      }
      std::printf("\nThe tour's share >= %.2f at the default view and after the orbit: %d of %d bags whose threat is a candidate\n",
                  kOnScreenShare, ok, bags);
      out["tourShare"] = {{"bags", bags}, {"reach", ok}};
    }
    if (!o.json.empty()) {
      std::ofstream f(o.json);
      f << out.dump(1) << "\n";
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_screener_cost: %s\n", e.what());
    return 1;
  }
}

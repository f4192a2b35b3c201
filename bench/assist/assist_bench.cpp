// unveil_assist_bench: the candidate finder on labelled bags never used for fitting. The share of threat bags with
// the threat among the top 3 candidates, machine alarms per clean bag, findCandidates' time per bag at 256^3 and
// 512^3, with the hand-chosen, the built-in and freshly fitted weights, and the share of the threat seen in the
// lens of the server's tour (a session on the bag, lens.candidate, then an orbit).
// Prints Markdown tables, then the figures as JSON (also written to --json).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "bench/assist/assist_bags.h"
#include "bench/assist/fit_samples.h"
#include "bench/assist/session_tour.h"
#include "bench/assist/tour_share.h"
#include "render/assist/candidate_fit.h"
#include "render/assist/candidates.h"
#include "render/backend.h"
#include "render/demo/bag_painter.h"
#include "render/io/volume_loader.h"
#include "render/tip/material_calibration.h"

using namespace unveil;
using namespace unveil::assist_bench;

namespace {

constexpr const char* kUsage =
    "usage: unveil_assist_bench --measure DIR [--fit DIR... | --weights FILE] [--write-weights FILE] [--big DIR]\n"
    "                           [--big-repeats N] [--no-tour] [--json FILE] [--view VIEW.json] [--threads N]\n"
    "                           [--fit-l2 L2,...] [--fit-prior built-in|hand-chosen] [--search-threads N,...]\n"
    "DIR holds labels.json and the bags of unveil_assist_bags. --fit fits the weights on that set\n"
    "(fitCandidateWeights; given again, on the sets together: bags of other voxel sizes) and --write-weights writes\n"
    "them (the last fit's); --fit-l2 fits once per ridge strength (default 0.001), each measured; --fit-prior\n"
    "NAME pulls the fit towards those weights instead of zero; --weights reads fitted weights instead. The\n"
    "hand-chosen and the built-in weights are measured first.\n"
    "--big: a set whose first threat bag is\n"
    "timed (a 512^3 bag), --big-repeats times (default 7); with --search-threads, also with the built-in weights\n"
    "and each listed count of search threads (CandidateSettings::threads; 0 one per hardware thread) in turn,\n"
    "each checked to find the same candidates as the first. Every other search runs with the default (0).\n";

// The goals, said beside the figures.
constexpr double kTop3Goal = 0.90;
constexpr double kCleanAlarmsGoal = 2.0;
constexpr double kTourShareGoal = 0.85;
constexpr double kTourBagsGoal = 0.90;
constexpr int kTopRanks = 3;
// Naming what a candidate lies in: its anchor within this much of a decoy's or a content's box.
constexpr float kNameToleranceMm = 5.f;

struct Options {
  std::filesystem::path measure, weightsIn, weightsOut, big, json;
  std::vector<std::filesystem::path> fit;  // fit sets, fitted together
  std::vector<double> fitL2{CandidateFitSettings::kDefaultL2};  // one fit each
  std::string fitPrior;  // a set's name (namedCandidateWeights): the ridge pulls towards it instead of zero
  std::filesystem::path view = UNVEIL_SOURCE_DIR "/examples/packs/real-items-default.json";
  int bigRepeats = 7;
  std::vector<int> searchThreads;  // --search-threads
  bool tour = true;
  int threads = 0;
};

double cpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

std::string loadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}

nlohmann::json vec(Vec3f v) { return nlohmann::json::array({v.x, v.y, v.z}); }

nlohmann::json candidateJson(const Candidate& c) {
  return {{"index", c.id}, {"class", candidateClassName(c.materialClass)}, {"score", c.score}, {"centerMm", vec(c.centerMm)},
          {"anchorMm", vec(c.anchorMm)}, {"radiusMm", c.radiusMm}, {"volumeCm3", c.features.volumeCm3},
          {"massG", c.features.massG}, {"lengthMm", c.features.lengthMm}, {"thicknessMm", c.features.thicknessMm},
          {"elongation", c.features.elongation}, {"wiresAndPower", c.features.wiresAndPower}, {"why", c.why}};
}

bool boxesMeet(Vec3f aLo, Vec3f aHi, Vec3f bLo, Vec3f bHi) {
  return aLo.x <= bHi.x && bLo.x <= aHi.x && aLo.y <= bHi.y && bLo.y <= aHi.y && aLo.z <= bHi.z && bLo.z <= aHi.z;
}

// One weights' run over one bag.
// A candidate is the threat when its anchor lies on the threat (within one voxel diagonal of its solid voxels) and
// its centre inside the threat's box padded by a voxel (as labelCandidates counts it for the fit): a part of the
// threat or all of it, not an item beside it. A screener's mark at the anchor of a candidate beside the threat may
// still score a hit (isHit, 20 mm); that looser rank is kept too.
bool isThreatCandidate(const Projection& threat, const BagLabel& label, const Candidate& c) {
  const Vec3f s = threat.bagSpacingMm;
  const float voxel = std::max(s.x, std::max(s.y, s.z));
  const Vec3f pad{voxel, voxel, voxel};
  return distanceToThreat(threat, c.anchorMm) <= std::sqrt(3.f) * voxel &&
         candidateInBox(c, {label.boxMinMm - pad, label.boxMaxMm + pad});
}

// What the candidate lies in: the threat, a decoy or occluder, a mug, a clutter box or rod, the scattered small
// items, a packed scan (by its anchor), else "other".
std::string whatIs(const BagLabel& label, const std::optional<Projection>& threat, const Candidate& c) {
  if (threat && isThreatCandidate(*threat, label, c)) return "THREAT";
  if (threat && isHit(*threat, c.anchorMm)) return "beside the threat";
  const Vec3f p = c.anchorMm;
  for (const Decoy& d : label.decoys) {
    const Vec3f n = d.normal;
    const Vec3f up = std::fabs(n.z) > 0.9f ? Vec3f{1.f, 0.f, 0.f} : Vec3f{0.f, 0.f, 1.f};
    const Vec3f u = normalize(cross(n, up)), v = cross(u, n), q = p - d.centerMm;
    if (std::fabs(dot(q, u)) <= d.halfSizeMm.x + kNameToleranceMm && std::fabs(dot(q, v)) <= d.halfSizeMm.y + kNameToleranceMm &&
        std::fabs(dot(q, n)) <= d.halfSizeMm.z + kNameToleranceMm) {
      return d.occluder ? d.name + " (occluder)" : d.name;
    }
  }
  const Vec3f t{kNameToleranceMm, kNameToleranceMm, kNameToleranceMm};
  auto inside = [&](const Content& k) {
    const Vec3f lo = k.boxMinMm - t, hi = k.boxMaxMm + t;
    return p.x >= lo.x && p.y >= lo.y && p.z >= lo.z && p.x <= hi.x && p.y <= hi.y && p.z <= hi.z;
  };
  // Small things first: a mug or a rod inside a scan's box is the mug or the rod.
  for (const char* kind : {"mug", "rod", "box", "scattered"}) {
    for (const Content& k : label.contents) {
      if (k.name.rfind(kind, 0) == 0 && inside(k)) return k.name;
    }
  }
  for (const Content& k : label.contents) {
    if (inside(k)) return k.name;
  }
  return "other";
}

struct Run {
  int rank = 0;                 // 1-based rank of the first candidate that is the threat; 0: none
  int hitRank = 0;              // of the first whose anchor a mark would score a hit at (isHit)
  std::vector<std::string> names;  // whatIs per candidate
  int alarms = 0;               // candidates at or above the alarm score
  double wallMs = 0.0, cpuMs = 0.0, elapsedMs = 0.0, labelMs = 0.0;
  bool budgetExceeded = false;
  std::vector<Candidate> candidates;
  std::optional<Candidate> meeting;  // threat bags without a hit: the best candidate whose box meets the threat's
};

struct TourShares {
  TourShare noLens, atDefault, afterOrbit;
  std::string error;
};

struct BagResult {
  BagLabel label;
  std::vector<Run> runs;  // per weights
  std::optional<TourShares> tour;
  int tourCandidate = 0;
};

Run runFinder(const Volume& bag, const MaterialCalibration& calibration, const CandidateSettings& settings,
              const std::optional<Projection>& threat, const BagLabel& label) {
  Run r;
  const double c0 = cpuSeconds();
  const auto t0 = std::chrono::steady_clock::now();
  CandidateSearch search = findCandidates(bag, calibration, settings);
  r.wallMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  r.cpuMs = 1000.0 * (cpuSeconds() - c0);
  r.elapsedMs = search.elapsedMs;
  r.labelMs = search.labelMs;
  r.budgetExceeded = search.budgetExceeded;
  r.candidates = std::move(search.candidates);
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    const Candidate& c = r.candidates[i];
    if (c.score >= settings.alarmScore) ++r.alarms;
    if (threat && r.rank == 0 && isThreatCandidate(*threat, label, c)) r.rank = static_cast<int>(i) + 1;
    if (threat && r.hitRank == 0 && isHit(*threat, c.anchorMm)) r.hitRank = static_cast<int>(i) + 1;
    r.names.push_back(whatIs(label, threat, c));
  }
  if (threat && r.rank == 0) {
    for (const Candidate& c : r.candidates) {
      if (boxesMeet(c.boundsMinMm, c.boundsMaxMm, label.boxMinMm, label.boxMaxMm)) {
        r.meeting = c;
        break;
      }
    }
  }
  return r;
}

struct Loaded {
  Volume volume;
  MaterialCalibration calibration;
};

Loaded load(const std::filesystem::path& file) {
  Volume v = loadVolume(file);
  MaterialCalibration c = calibrationFor(v);
  return {std::move(v), std::move(c)};
}

}  // namespace

int main(int argc, char** argv) {
  try {
    Options o;
    std::string command = "unveil_assist_bench";
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      command += " " + a;
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
        command += std::string(" ") + argv[i + 1];
        return argv[++i];
      };
      if (a == "--measure") o.measure = next();
      else if (a == "--fit") o.fit.push_back(next());
      else if (a == "--fit-l2") {
        // Each value's range is the fit's to refuse, naming it; here only what is no number.
        o.fitL2.clear();
        std::stringstream list(next());
        for (std::string item; std::getline(list, item, ',');) {
          char* end = nullptr;
          const double v = std::strtod(item.c_str(), &end);
          if (item.empty() || *end != '\0') throw std::runtime_error("--fit-l2: '" + item + "' is not a number");
          o.fitL2.push_back(v);
        }
        if (o.fitL2.empty()) throw std::runtime_error("--fit-l2 needs at least one value");
      } else if (a == "--fit-prior") {
        o.fitPrior = next();
        if (!namedCandidateWeights(o.fitPrior)) throw std::runtime_error("--fit-prior must be built-in or hand-chosen");
      } else if (a == "--weights") o.weightsIn = next();
      else if (a == "--write-weights") o.weightsOut = next();
      else if (a == "--big") o.big = next();
      else if (a == "--big-repeats") o.bigRepeats = std::stoi(next());
      else if (a == "--no-tour") o.tour = false;
      else if (a == "--json") o.json = next();
      else if (a == "--view") o.view = next();
      else if (a == "--threads") o.threads = std::stoi(next());
      else if (a == "--search-threads") {
        std::stringstream list(next());
        for (std::string item; std::getline(list, item, ',');) o.searchThreads.push_back(std::stoi(item));
        if (o.searchThreads.empty()) throw std::runtime_error("--search-threads needs at least one count");
      }
      else {
        std::fputs(kUsage, stderr);
        return 2;
      }
    }
    if (o.measure.empty() || (!o.fit.empty() && !o.weightsIn.empty()) || o.bigRepeats < 1) {
      std::fputs(kUsage, stderr);
      return 2;
    }
    // The session's candidate cache logs each search; the tables say what matters.
    spdlog::set_level(spdlog::level::warn);
    const std::string loadAtStart = loadAverage();
    const LabelFile measure = readLabels(o.measure / "labels.json");
    checkBagSet(measure, kMeasureSet);

    // The weights: built in, and fitted on the fit set (never a bag of the measure set: the seed ranges differ,
    // and each bag's seed is checked against its set's).
    std::vector<std::pair<std::string, CandidateWeights>> weights{{"hand-chosen", CandidateWeights::handChosen()},
                                                                  {"built-in", CandidateWeights::builtIn()}};
    nlohmann::json fitJson;
    if (!o.fit.empty()) {
      std::set<std::uint32_t> measureSeeds;
      for (const BagLabel& b : measure.bags) measureSeeds.insert(b.seed);
      std::vector<LabelFile> fit;
      for (const std::filesystem::path& dir : o.fit) {
        fit.push_back(readLabels(dir / "labels.json"));
        checkBagSet(fit.back(), kFitSet);
        for (const BagLabel& b : fit.back().bags) {
          if (measureSeeds.count(b.seed)) throw std::runtime_error("seed " + std::to_string(b.seed) + " is in both sets");
        }
      }
      const auto t0 = std::chrono::steady_clock::now();
      const FitSamples samples = fitSamplesOf(fit);
      // One fit a ridge; named by it where there are several, the last one's weights written and toured.
      fitJson = nlohmann::json::array();
      for (const double l2 : o.fitL2) {
        CandidateFitSettings fitSettings;
        fitSettings.l2 = l2;
        if (!o.fitPrior.empty()) fitSettings.prior = namedCandidateWeights(o.fitPrior);
        FitOutcome fitted = fitOnSamples(samples, fitSettings);
        fitJson.push_back(fitted.report);
        std::string name = "fitted";
        if (o.fitL2.size() > 1 || !o.fitPrior.empty()) {
          char l2Text[32];
          std::snprintf(l2Text, sizeof l2Text, "%g", l2);
          name += std::string(" (l2 ") + l2Text + (o.fitPrior.empty() ? "" : ", towards " + o.fitPrior) + ")";
        }
        weights.push_back({name, fitted.weights});
      }
      fitJson.back()["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (!o.weightsOut.empty()) {
        std::ofstream f(o.weightsOut, std::ios::binary);
        f << candidateWeightsJson(weights.back().second);
        if (!f) throw std::runtime_error("cannot write " + o.weightsOut.string());
      }
    } else if (!o.weightsIn.empty()) {
      weights.push_back({"fitted", parseCandidateWeights(readText(o.weightsIn))});
      fitJson = {{"weightsFile", o.weightsIn.string()}};
    }

    const RenderView view = readViewFile(o.view);
    const auto backend = makeCpuBackend(o.threads);

    std::vector<BagResult> results;
    for (const BagLabel& label : measure.bags) {
      BagResult br;
      br.label = label;
      Loaded bag = load(measure.folder / label.file);
      std::optional<Projection> threat;
      if (label.hasThreat) threat = labelledProjection(bag.volume, label);
      for (const auto& [name, w] : weights) {
        CandidateSettings settings;
        settings.weights = w;
        br.runs.push_back(runFinder(bag.volume, bag.calibration, settings, threat, label));
      }
      // Every threat bag's share without the lens says what its hiding looks like on screen; the tour, in a session
      // with the server's candidate cache under the last weights, opens on the threat's first candidate there.
      if (o.tour && threat) {
        Volume withVolume = std::move(bag.volume);
        Volume withoutVolume = loadVolume(measure.folder / label.withoutFile);
        // Rendered on the packer's whole scale, as packed, so that the bags with and without the threat map alike.
        withVolume.setValueRange(0.f, kBagValueScale);
        withoutVolume.setValueRange(0.f, kBagValueScale);
        const LoadedVolume withoutV("without", std::move(withoutVolume));
        TourShares t;
        {
          const LoadedVolume withV("with", Volume(withVolume));
          t.noLens = seenWithoutLens(*backend, withV, withoutV, *threat, view, o.threads);
        }
        const SessionTour tour = measureSessionTour(
            *backend, std::move(withVolume), withoutV, *threat, view, weights.back().second,
            [&](const Candidate& c) { return isThreatCandidate(*threat, label, c); }, o.threads);
        t.atDefault = tour.atDefault;
        t.afterOrbit = tour.afterOrbit;
        t.error = tour.error;
        br.tourCandidate = tour.index;
        br.tour = t;
      }
      std::fprintf(stderr, "%s: %s %s, rank", label.file.c_str(), label.hasThreat ? label.threat.c_str() : "clean",
                   label.hasThreat ? hidingName(label.hiding) : "");
      for (const Run& r : br.runs) std::fprintf(stderr, " %d (%d alarms, %.0f ms)", r.rank, r.alarms, r.wallMs);
      if (br.tour) {
        std::fprintf(stderr, ", seen without the lens %.2f", br.tour->noLens.seen());
        if (br.tourCandidate > 0) {
          std::fprintf(stderr, ", tour seen %.2f / %.2f%s%s", br.tour->atDefault.seen(), br.tour->afterOrbit.seen(),
                       br.tour->error.empty() ? "" : " error: ", br.tour->error.c_str());
        }
      }
      std::fputc('\n', stderr);
      results.push_back(std::move(br));
    }

    // The 512^3 bag, timed alone.
    std::vector<std::vector<double>> bigWall(weights.size()), bigCpu(weights.size()), bigLabel(weights.size());
    std::vector<int> bigRank(weights.size(), 0), bigAlarms(weights.size(), 0), bigOverBudget(weights.size(), 0);
    nlohmann::json bigJson;
    if (!o.big.empty()) {
      const LabelFile big = readLabels(o.big / "labels.json");
      checkBagSet(big, kMeasureSet);
      if (big.bags.empty()) throw std::runtime_error(o.big.string() + " holds no bag");
      const BagLabel& label = big.bags.front();
      Loaded bag = load(big.folder / label.file);
      std::optional<Projection> threat;
      if (label.hasThreat) threat = labelledProjection(bag.volume, label);
      for (std::size_t w = 0; w < weights.size(); ++w) {
        CandidateSettings settings;
        settings.weights = weights[w].second;
        for (int k = 0; k < o.bigRepeats; ++k) {
          const Run r = runFinder(bag.volume, bag.calibration, settings, threat, label);
          bigWall[w].push_back(r.wallMs);
          bigCpu[w].push_back(r.cpuMs);
          bigLabel[w].push_back(r.labelMs);
          bigRank[w] = r.rank;
          bigAlarms[w] = r.alarms;
          if (r.budgetExceeded) ++bigOverBudget[w];
        }
      }
      const Vec3i d = bag.volume.dims();
      bigJson = {{"file", label.file}, {"dims", {d.x, d.y, d.z}}, {"threat", label.threat}, {"hiding", hidingName(label.hiding)},
                 {"repeats", o.bigRepeats}};
      // The search threads, in turn within each repeat, so that the machine's drift falls on every count alike.
      if (!o.searchThreads.empty()) {
        std::vector<std::vector<double>> wall(o.searchThreads.size()), cpu(o.searchThreads.size());
        std::vector<Candidate> first;
        bool same = true;
        for (int k = 0; k < o.bigRepeats; ++k) {
          for (std::size_t t = 0; t < o.searchThreads.size(); ++t) {
            CandidateSettings settings;
            settings.threads = o.searchThreads[t];
            const Run r = runFinder(bag.volume, bag.calibration, settings, threat, label);
            wall[t].push_back(r.wallMs);
            cpu[t].push_back(r.cpuMs);
            if (k == 0 && t == 0) first = r.candidates;
            same = same && r.candidates.size() == first.size();
            for (std::size_t i = 0; same && i < first.size(); ++i) {
              same = r.candidates[i].score == first[i].score && r.candidates[i].features.voxels == first[i].features.voxels &&
                     r.candidates[i].centerMm.x == first[i].centerMm.x &&
                     r.candidates[i].centerMm.y == first[i].centerMm.y && r.candidates[i].centerMm.z == first[i].centerMm.z && r.candidates[i].why == first[i].why;
            }
          }
        }
        nlohmann::json rows = nlohmann::json::array();
        std::printf("## The 512^3 bag's search by search threads (built-in weights, %d repeats)\n\n", o.bigRepeats);
        std::printf("| search threads | ms p50 / p99 | CPU ms p50 |\n|---|---|---|\n");
        for (std::size_t t = 0; t < o.searchThreads.size(); ++t) {
          std::printf("| %d | %.0f / %.0f | %.0f |\n", o.searchThreads[t], percentile(wall[t], 0.5), percentile(wall[t], 0.99),
                      percentile(cpu[t], 0.5));
          rows.push_back({{"threads", o.searchThreads[t]}, {"p50", percentile(wall[t], 0.5)},
                          {"p99", percentile(wall[t], 0.99)}, {"cpuP50", percentile(cpu[t], 0.5)}});
        }
        std::printf("\nthe same candidates for every count: %s\n\n", same ? "yes" : "NO");
        bigJson["bySearchThreads"] = rows;
        bigJson["sameCandidatesForEveryThreadCount"] = same;
      }
    }

    // Figures.
    nlohmann::json out{{"command", command}, {"loadAverageAtStart", loadAtStart}, {"measureSet", measure.header},
                       {"fit", fitJson}, {"alarmScore", CandidateSettings{}.alarmScore}};
    std::printf("## Candidates on %zu bags of the measure set\n\n", results.size());
    std::printf("| weights | threat in top 3 | top 1 | a candidate at all | a mark at one of the top 3 hits | alarms per clean bag, mean (max) | alarms per threat bag | "
                "ms per 256^3 bag p50 / p99 (CPU ms p50) | over budget | ms per 512^3 bag p50 / p99 (CPU ms p50; labelling ms p50) |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
    nlohmann::json perWeights = nlohmann::json::object();
    for (std::size_t w = 0; w < weights.size(); ++w) {
      int threatBags = 0, top3 = 0, top3Hit = 0, top1 = 0, found = 0, cleanBags = 0, cleanAlarms = 0, maxCleanAlarms = 0, threatAlarms = 0, over = 0;
      std::vector<double> wall, cpu;
      std::map<std::string, std::pair<int, int>> byKind, byHiding;  // bags, top 3
      for (const BagResult& b : results) {
        const Run& r = b.runs[w];
        wall.push_back(r.wallMs);
        cpu.push_back(r.cpuMs);
        if (r.budgetExceeded) ++over;
        if (b.label.hasThreat) {
          ++threatBags;
          threatAlarms += r.alarms;
          const bool in3 = r.rank > 0 && r.rank <= kTopRanks;
          top3 += in3;
          top3Hit += r.hitRank > 0 && r.hitRank <= kTopRanks;
          top1 += r.rank == 1;
          found += r.rank > 0;
          auto& k = byKind[b.label.threat];
          ++k.first, k.second += in3;
          auto& h = byHiding[hidingName(b.label.hiding)];
          ++h.first, h.second += in3;
        } else {
          ++cleanBags;
          cleanAlarms += r.alarms;
          maxCleanAlarms = std::max(maxCleanAlarms, r.alarms);
        }
      }
      const double top3Share = threatBags ? static_cast<double>(top3) / threatBags : 0.0;
      const double meanClean = cleanBags ? static_cast<double>(cleanAlarms) / cleanBags : 0.0;
      char big[128] = "not measured";
      if (!bigWall[w].empty()) {
        std::snprintf(big, sizeof big, "%.0f / %.0f (%.0f; labelling %.0f)", percentile(bigWall[w], 0.5),
                      percentile(bigWall[w], 0.99), percentile(bigCpu[w], 0.5), percentile(bigLabel[w], 0.5));
      }
      std::printf("| %s | %d of %d (%.0f %%) | %d | %d | %d | %.2f (%d) | %.2f | %.0f / %.0f (%.0f) | %d of %zu | %s |\n",
                  weights[w].first.c_str(), top3, threatBags, 100.0 * top3Share, top1, found, top3Hit, meanClean, maxCleanAlarms,
                  threatBags ? static_cast<double>(threatAlarms) / threatBags : 0.0, percentile(wall, 0.5),
                  percentile(wall, 0.99), percentile(cpu, 0.5), over, results.size(), big);
      nlohmann::json kinds = nlohmann::json::object(), hidings = nlohmann::json::object();
      for (const auto& [k, v] : byKind) kinds[k] = {{"bags", v.first}, {"top3", v.second}};
      for (const auto& [k, v] : byHiding) hidings[k] = {{"bags", v.first}, {"top3", v.second}};
      nlohmann::json wj{{"weights", nlohmann::json::parse(candidateWeightsJson(weights[w].second))},
                        {"threatBags", threatBags}, {"top3", top3}, {"top3Share", top3Share}, {"top3ByHit", top3Hit}, {"top1", top1},
                        {"candidate", found}, {"cleanBags", cleanBags}, {"meanAlarmsClean", meanClean},
                        {"maxAlarmsClean", maxCleanAlarms}, {"meanAlarmsThreatBags", threatBags ? static_cast<double>(threatAlarms) / threatBags : 0.0},
                        {"ms256", {{"p50", percentile(wall, 0.5)}, {"p99", percentile(wall, 0.99)}, {"max", percentile(wall, 1.0)},
                                   {"cpuP50", percentile(cpu, 0.5)}, {"cpuP99", percentile(cpu, 0.99)}, {"overBudget", over}}},
                        {"byKind", kinds}, {"byHiding", hidings},
                        {"goals", {{"top3", top3Share >= kTop3Goal}, {"cleanAlarms", meanClean <= kCleanAlarmsGoal}}}};
      if (!bigWall[w].empty()) {
        wj["ms512"] = {{"p50", percentile(bigWall[w], 0.5)}, {"p99", percentile(bigWall[w], 0.99)},
                       {"cpuP50", percentile(bigCpu[w], 0.5)}, {"cpuP99", percentile(bigCpu[w], 0.99)},
                       {"labelP50", percentile(bigLabel[w], 0.5)},
                       {"overBudget", bigOverBudget[w]}, {"threatRank", bigRank[w]}, {"alarms", bigAlarms[w]}};
      }
      perWeights[weights[w].first] = wj;
    }
    out["results"] = perWeights;
    if (!bigJson.is_null()) out["bag512"] = bigJson;

    // Per kind and hiding, threat in the top 3 under each set of weights.
    std::printf("\nThreat in the top 3 by kind and hiding (");
    for (std::size_t w = 0; w < weights.size(); ++w) std::printf("%s%s", w ? " / " : "", weights[w].first.c_str());
    std::printf("):\n\n| kind | placed | mostly hidden | wholly hidden |\n|---|---|---|---|\n");
    for (const ThreatModel& t : threatLibrary()) {
      std::printf("| %s", t.name.c_str());
      for (Hiding h : {Hiding::kPlaced, Hiding::kMostlyHidden, Hiding::kWhollyHidden}) {
        int bags = 0;
        std::vector<int> hits(weights.size(), 0);
        for (const BagResult& b : results) {
          if (!b.label.hasThreat || b.label.threat != t.name || b.label.hiding != h) continue;
          ++bags;
          for (std::size_t w = 0; w < weights.size(); ++w) hits[w] += b.runs[w].rank > 0 && b.runs[w].rank <= kTopRanks;
        }
        std::printf(" |");
        for (std::size_t w = 0; w < weights.size(); ++w) std::printf("%s%d", w ? " / " : " ", hits[w]);
        std::printf(" of %d", bags);
      }
      std::printf(" |\n");
    }

    // What the candidates are: alarms on clean bags, and what ranks above the threat where it is not in the top 3.
    nlohmann::json whatJson = nlohmann::json::object();
    for (std::size_t w = 0; w < weights.size(); ++w) {
      std::map<std::string, int> cleanAlarmsBy, aboveThreatBy, topOneBy;
      int cleanBags = 0;
      for (const BagResult& b : results) {
        const Run& r = b.runs[w];
        if (!r.names.empty()) ++topOneBy[r.names.front()];
        if (!b.label.hasThreat) {
          ++cleanBags;
          for (std::size_t i = 0; i < r.candidates.size(); ++i) {
            if (r.candidates[i].score >= CandidateSettings{}.alarmScore) ++cleanAlarmsBy[r.names[i]];
          }
        } else if (r.rank == 0 || r.rank > kTopRanks) {
          const std::size_t above = r.rank == 0 ? std::min<std::size_t>(r.candidates.size(), kTopRanks) : static_cast<std::size_t>(r.rank - 1);
          for (std::size_t i = 0; i < above; ++i) ++aboveThreatBy[r.names[i]];
        }
      }
      auto list = [](const std::map<std::string, int>& m, double per) {
        std::vector<std::pair<int, std::string>> v;
        for (const auto& [k, n] : m) v.push_back({n, k});
        std::sort(v.rbegin(), v.rend());
        std::string text;
        nlohmann::json j = nlohmann::json::object();
        for (const auto& [n, k] : v) {
          char e[160];
          if (per > 0) std::snprintf(e, sizeof e, "%s%s %.2f", text.empty() ? "" : ", ", k.c_str(), n / per);
          else std::snprintf(e, sizeof e, "%s%s %d", text.empty() ? "" : ", ", k.c_str(), n);
          text += e;
          j[k] = n;
        }
        return std::make_pair(text, j);
      };
      const auto cleanList = list(cleanAlarmsBy, cleanBags), aboveList = list(aboveThreatBy, 0), topList = list(topOneBy, 0);
      std::printf("\n%s weights. Alarms per clean bag by what they are: %s.\nWhere the threat is not in the top 3, the "
                  "candidates above it (or the top 3 where it is none): %s.\nThe top candidate of each bag: %s.\n",
                  weights[w].first.c_str(), cleanList.first.empty() ? "none" : cleanList.first.c_str(),
                  aboveList.first.empty() ? "none" : aboveList.first.c_str(), topList.first.c_str());
      whatJson[weights[w].first] = {{"cleanAlarmsBy", cleanList.second}, {"aboveThreatBy", aboveList.second}, {"topOneBy", topList.second}};
    }
    out["whatTheCandidatesAre"] = whatJson;

    // Every bag.
    std::printf("\n| bag | threat | hiding | visible (placement) | seen, no lens | rank (");
    for (std::size_t w = 0; w < weights.size(); ++w) std::printf("%s%s", w ? " / " : "", weights[w].first.c_str());
    std::printf(") | a mark at the anchor hits, rank | alarms | top 3 candidates are | tour: seen in lens, default / orbit | "
                "tour: lens takes in | tour path |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    nlohmann::json bagsJson = nlohmann::json::array();
    int tourBags = 0, tourDefaultOk = 0, tourOrbitOk = 0, tourBothOk = 0;
    std::map<std::string, std::pair<int, int>> tourByHiding;  // bags, both at or above the goal
    for (const BagResult& b : results) {
      std::string ranks, hitRanks, alarms, tops;
      nlohmann::json runs = nlohmann::json::array();
      for (std::size_t w = 0; w < weights.size(); ++w) {
        const Run& r = b.runs[w];
        ranks += (w ? " / " : "") + (r.rank ? std::to_string(r.rank) : std::string("-"));
        hitRanks += (w ? " / " : "") + (r.hitRank ? std::to_string(r.hitRank) : std::string("-"));
        alarms += (w ? " / " : "") + std::to_string(r.alarms);
        tops += w ? " / " : "";
        nlohmann::json top = nlohmann::json::array();
        for (std::size_t i = 0; i < r.candidates.size() && i < 3; ++i) {
          nlohmann::json cj = candidateJson(r.candidates[i]);
          cj["is"] = r.names[i];
          top.push_back(cj);
          tops += (i ? ", " : "") + r.names[i];
        }
        nlohmann::json rj{{"weights", weights[w].first}, {"rank", r.rank}, {"hitRank", r.hitRank}, {"alarms", r.alarms}, {"wallMs", r.wallMs},
                          {"cpuMs", r.cpuMs}, {"elapsedMs", r.elapsedMs}, {"budgetExceeded", r.budgetExceeded},
                          {"candidates", r.candidates.size()}, {"top3", top}};
        if (r.rank > 0) rj["threatCandidate"] = candidateJson(r.candidates[static_cast<std::size_t>(r.rank - 1)]);
        if (r.meeting) rj["meetingThreatBox"] = candidateJson(*r.meeting);
        runs.push_back(rj);
      }
      std::string tourText, takenIn, path;
      nlohmann::json bj = labelJson(b.label);
      bj["runs"] = runs;
      std::string noLens;
      auto shareJson = [](const TourShare& s) {
        return nlohmann::json{{"seen", s.seen()}, {"differs", s.differs()}, {"takenIn", s.takenIn()}, {"threatPixels", s.threatPixels},
                              {"radiusPx", s.radiusPx}, {"standoffMm", s.standoffMm}, {"fovDegrees", s.fovDegrees},
                              {"path", s.path}, {"waypoints", s.waypoints}};
      };
      if (b.tour) {
        char s[64];
        std::snprintf(s, sizeof s, "%.2f", b.tour->noLens.seen());
        noLens = s;
        bj["noLens"] = {{"seen", b.tour->noLens.seen()}, {"differs", b.tour->noLens.differs()}, {"threatPixels", b.tour->noLens.threatPixels}};
      }
      if (b.tour && b.tourCandidate > 0) {
        const TourShares& t = *b.tour;
        char s[160];
        std::snprintf(s, sizeof s, "%.2f / %.2f", t.atDefault.seen(), t.afterOrbit.seen());
        tourText = s;
        std::snprintf(s, sizeof s, "%.2f / %.2f", t.atDefault.takenIn(), t.afterOrbit.takenIn());
        takenIn = s;
        path = t.atDefault.path + " / " + t.afterOrbit.path;
        if (!t.error.empty()) tourText += " (" + t.error + ")";
        ++tourBags;
        const bool d = t.error.empty() && t.atDefault.seen() >= kTourShareGoal, r = t.error.empty() && t.afterOrbit.seen() >= kTourShareGoal;
        tourDefaultOk += d;
        tourOrbitOk += r;
        tourBothOk += d && r;
        auto& h = tourByHiding[hidingName(b.label.hiding)];
        ++h.first, h.second += d && r;
        bj["tour"] = {{"candidate", b.tourCandidate}, {"atDefault", shareJson(t.atDefault)}, {"afterOrbit", shareJson(t.afterOrbit)},
                      {"error", t.error}};
      }
      char visible[16] = "";
      if (b.label.hasThreat) std::snprintf(visible, sizeof visible, "%.2f", static_cast<double>(b.label.visibleShare));
      std::printf("| %u | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n", b.label.seed,
                  b.label.hasThreat ? b.label.threat.c_str() : "clean", b.label.hasThreat ? hidingName(b.label.hiding) : "",
                  visible, noLens.c_str(), b.label.hasThreat ? ranks.c_str() : "", b.label.hasThreat ? hitRanks.c_str() : "",
                  alarms.c_str(), tops.c_str(), tourText.c_str(), takenIn.c_str(), path.c_str());
      bagsJson.push_back(bj);
    }
    out["bags"] = bagsJson;
    if (o.tour) {
      auto share = [&](int n) { return tourBags ? static_cast<double>(n) / tourBags : 0.0; };
      std::printf("\nThe tour (a session's lens.candidate on the threat's first candidate in its list, under the %s weights): seen share >= %.2f in %d of %d bags at "
                  "the default view, %d after a %.0f-degree orbit, %d at both (goal: %.0f %% of them).\n",
                  weights.back().first.c_str(), kTourShareGoal, tourDefaultOk, tourBags, tourOrbitOk,
                  static_cast<double>(SessionTourSettings::kOrbitYawDegrees), tourBothOk, 100.0 * kTourBagsGoal);
      nlohmann::json hidings = nlohmann::json::object();
      for (const auto& [k, v] : tourByHiding) hidings[k] = {{"bags", v.first}, {"both", v.second}};
      out["tour"] = {{"weights", weights.back().first}, {"bags", tourBags}, {"atDefault", tourDefaultOk}, {"afterOrbit", tourOrbitOk},
                     {"both", tourBothOk}, {"bothShare", share(tourBothOk)}, {"byHiding", hidings},
                     {"goal", share(tourBothOk) >= kTourBagsGoal}};
    }
    out["loadAverageAtEnd"] = loadAverage();
    const std::string text = out.dump(1);
    std::printf("\n```json\n%s\n```\n", nlohmann::json{{"command", command}, {"results", perWeights}, {"tour", out.value("tour", nlohmann::json())},
                                                        {"bag512", out.value("bag512", nlohmann::json())}}.dump(1).c_str());
    if (!o.json.empty()) {
      std::ofstream f(o.json, std::ios::binary);
      f << text << "\n";
      if (!f) throw std::runtime_error("cannot write " + o.json.string());
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_assist_bench: %s\n", e.what());
    return 1;
  }
}

// `unveil assist`: threat-like candidates found in a calibrated bag (find), and the score's weights fitted on
// labelled bags (fit).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/volume_source.h"
#include "render/assist/candidate_fit.h"
#include "render/assist/candidates.h"
#include "render/tip/material_calibration.h"
#include "session/bag_candidates.h"

namespace unveil {

namespace {

constexpr const char* kAssistHelp = R"(usage: unveil assist find VOLUME [--material-scale PROFILE] [--weights W] [--budget-ms MS]
                          [--max-candidates N] [--min-volume-cm3 V]
       unveil assist fit --bags LIST.json --out W.json [--budget-ms MS] [--iterations N]

Threat-like candidates in a calibrated bag (docs/assist.md).

  find   prints one JSON line per candidate, best first (index, class, score, centre, anchor, outline, features,
         why), then a line {"summary": ...} with the time taken, whether the budget stopped the search and the
         calibrated bands. VOLUME is a file, "demo" or "demo:SIZE". Packed bags and DICOM/DICOS CT say their value
         scale; for other volumes give --material-scale air=V,organic=V,water=V,aluminium=V,steel=V.
         --weights: "built-in" (the default), "hand-chosen" or a file of weights; --budget-ms bounds the
         search (default 2000); --max-candidates (default 16, at most 256) and --min-volume-cm3 (default 0.5)
         bound the list.
  fit    fits the score's weights by logistic regression on labelled candidates and writes them to --out:
         LIST.json names the bags, {"bags": [{"file": "bag.nrrd", "threatBoxMm": [[x,y,z],[x,y,z]]},
         {"file": "clean.nrrd"}]} (files relative to the list; a bag without a box is clean). A candidate is
         the threat when its centre lies in the box. Deterministic; --budget-ms bounds each bag's search
         (default 60000), --iterations the gradient descent (default 4000). Prints a summary as JSON.
)";

constexpr int kMaxListedCandidates = 256;
constexpr double kMaxBudgetMs = 3600.0 * 1000.0;
constexpr double kDefaultFitBudgetMs = 60000.0;

std::string readFile(const std::filesystem::path& path, std::size_t maxBytes, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UsageError("cannot open " + what + " '" + path.string() + "'");
  std::string text;
  char buffer[65536];
  while (in.read(buffer, sizeof buffer) || in.gcount() > 0) {
    text.append(buffer, static_cast<std::size_t>(in.gcount()));
    if (text.size() > maxBytes) throw UsageError(what + " '" + path.string() + "' exceeds " + std::to_string(maxBytes) + " bytes");
  }
  return text;
}

nlohmann::ordered_json vec(Vec3f v) { return {v.x, v.y, v.z}; }

nlohmann::ordered_json candidateJson(const Candidate& c) {
  nlohmann::ordered_json outline = nlohmann::ordered_json::array();
  for (const Vec3f& p : c.outlineMm) outline.push_back(vec(p));
  const CandidateFeatures& f = c.features;
  return {{"index", c.id},
          {"class", candidateClassName(c.materialClass)},
          {"score", c.score},
          {"centerMm", vec(c.centerMm)},
          {"anchorMm", vec(c.anchorMm)},
          {"radiusMm", c.radiusMm},
          {"outlineMm", outline},
          {"lengthMm", f.lengthMm},
          {"extentMm", vec(f.extentMm)},
          {"thicknessMm", f.thicknessMm},
          {"massG", f.massG},
          {"volumeCm3", f.volumeCm3},
          {"voxels", f.voxels},
          {"elongation", f.elongation},
          {"flatness", f.flatness},
          {"solidity", f.solidity},
          {"meanValue", f.meanValue},
          {"wiresAndPower", f.wiresAndPower},
          {"batteryLike", f.batteryLike},
          {"why", c.why}};
}

// The profile when one is given, else the scale the file itself says; the refusal names how to give a profile.
MaterialCalibration calibrationOf(const Volume& volume, const std::optional<std::string>& profileText) {
  if (profileText) return calibrationFor(volume, parseMaterialScale(*profileText));
  std::string whyNot;
  if (auto calibration = calibrationFromProvenance(volume, &whyNot)) return *calibration;
  throw UsageError("the candidate search needs the values of materials in '" + volume.name + "', but " + whyNot +
                   "; give a profile with --material-scale air=...,organic=...,water=...,aluminium=...,steel=...");
}

double budgetArg(const CliArgs& args, double fallback) {
  const auto text = args.get("--budget-ms");
  if (!text) return fallback;
  const double v = args.toDouble("--budget-ms", *text);
  if (v < 0.0 || v > kMaxBudgetMs) throw UsageError("--budget-ms must be within [0, " + std::to_string(static_cast<long long>(kMaxBudgetMs)) + "]");
  return v;
}

int findInBag(int argc, char** argv) {
  if (argc < 4 || std::string(argv[3]).rfind("--", 0) == 0) throw UsageError("assist find needs a VOLUME");
  const CliArgs args(argc, argv, 4,
                     {{"--material-scale", 1}, {"--weights", 1}, {"--budget-ms", 1}, {"--max-candidates", 1},
                      {"--min-volume-cm3", 1}},
                     {});
  CandidateSettings settings;
  if (const auto path = args.get("--weights")) {
    try {
      settings.weights = session::candidateWeightsSetting(*path, "--weights");
    } catch (const std::runtime_error& e) {
      throw UsageError(e.what());
    }
  }
  settings.budgetMs = budgetArg(args, CandidateSettings::kDefaultBudgetMs);
  settings.maxCandidates = args.getInt("--max-candidates", CandidateSettings::kDefaultMaxCandidates, 0, kMaxListedCandidates);
  if (const auto text = args.get("--min-volume-cm3")) {
    const double v = args.toDouble("--min-volume-cm3", *text);
    if (v < 0.0 || v > 1e6) throw UsageError("--min-volume-cm3 must be within [0, 1000000]");
    settings.minVolumeCm3 = static_cast<float>(v);
  }
  const Volume volume = openVolumeSource(argv[3]);
  const MaterialCalibration calibration = calibrationOf(volume, args.get("--material-scale"));
  const CandidateSearch search = findCandidates(volume, calibration, settings);
  for (const Candidate& c : search.candidates) std::printf("%s\n", candidateJson(c).dump().c_str());
  nlohmann::ordered_json bands = nlohmann::ordered_json::object();
  for (int i = 0; i < kCandidateClassCount; ++i) {
    const auto c = static_cast<std::size_t>(i);
    nlohmann::ordered_json band{search.bands.lo[c]};
    if (std::isfinite(search.bands.hi[c])) band.push_back(search.bands.hi[c]);
    bands[candidateClassName(static_cast<CandidateClass>(i))] = band;
  }
  if (search.bands.batteryBand) bands["battery"] = {search.bands.batteryLo, search.bands.batteryHi};
  nlohmann::ordered_json summary{{"volume", volume.name},
                                 {"dims", {volume.dims().x, volume.dims().y, volume.dims().z}},
                                 {"calibration", calibration.source()},
                                 {"candidates", search.candidates.size()},
                                 {"elapsedMs", search.elapsedMs},
                                 {"budgetMs", settings.budgetMs},
                                 {"budgetExceeded", search.budgetExceeded},
                                 {"runsLimited", search.runsLimited},
                                 {"bands", bands}};
  std::printf("%s\n", nlohmann::ordered_json{{"summary", summary}}.dump().c_str());
  return 0;
}

int fitOnBags(int argc, char** argv) {
  const CliArgs args(argc, argv, 3, {{"--bags", 1}, {"--out", 1}, {"--budget-ms", 1}, {"--iterations", 1}}, {});
  const std::filesystem::path listPath = args.require("--bags");
  const std::string out = args.require("--out");
  CandidateFitSettings fitSettings;
  fitSettings.iterations = args.getInt("--iterations", CandidateFitSettings::kDefaultIterations, 1, CandidateFitSettings::kMaxIterations);
  CandidateSettings settings;
  settings.budgetMs = budgetArg(args, kDefaultFitBudgetMs);
  settings.maxCandidates = kMaxListedCandidates;  // every candidate is a sample, whatever its score
  const std::string listText = readFile(listPath, FitBagListLimits::kMaxBytes, "bag list");
  std::vector<FitBag> bags;
  try {
    bags = parseFitBagList(listText, listPath.parent_path());
  } catch (const std::runtime_error& e) {
    throw UsageError(listPath.string() + ": " + e.what());
  }
  std::vector<LabelledCandidate> samples;
  int threatBags = 0, threatsFound = 0, stopped = 0;
  double searchMs = 0.0;
  for (const FitBag& bag : bags) {
    const Volume volume = openVolumeSource(bag.file.string());
    const CandidateSearch search = findCandidates(volume, calibrationOf(volume, bag.materialScale), settings);
    searchMs += search.elapsedMs;
    stopped += search.budgetExceeded || search.runsLimited ? 1 : 0;
    const auto labelled = labelCandidates(search, bag.threatBoxMm);
    bool found = false;
    for (const LabelledCandidate& l : labelled) found = found || l.positive;
    threatBags += bag.threatBoxMm ? 1 : 0;
    threatsFound += found ? 1 : 0;
    samples.insert(samples.end(), labelled.begin(), labelled.end());
  }
  CandidateFit fit;
  try {
    fit = fitCandidateWeights(samples, fitSettings);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("cannot fit: ") + e.what());
  }
  {
    std::ofstream file(out, std::ios::binary | std::ios::trunc);
    if (!file) throw UsageError("cannot write '" + out + "'");
    file << candidateWeightsJson(fit.weights) << "\n";
    if (!file) throw std::runtime_error("writing '" + out + "' failed");
  }
  const nlohmann::ordered_json summary{{"out", out},
                                       {"bags", bags.size()},
                                       {"threatBags", threatBags},
                                       {"threatBagsWithACandidate", threatsFound},
                                       {"searchesStopped", stopped},
                                       {"searchMs", searchMs},
                                       {"samples", samples.size()},
                                       {"positives", fit.positives},
                                       {"negatives", fit.negatives},
                                       {"iterations", fit.iterations},
                                       {"logLoss", fit.logLoss},
                                       {"weights", nlohmann::ordered_json::parse(candidateWeightsJson(fit.weights))}};
  std::printf("%s\n", summary.dump(2).c_str());
  return 0;
}

}  // namespace

int runAssistCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kAssistHelp, stdout);
      return 0;
    }
  }
  try {
    if (argc < 3) throw UsageError("assist needs a subcommand: find or fit");
    const std::string sub = argv[2];
    if (sub == "find") return findInBag(argc, argv);
    if (sub == "fit") return fitOnBags(argc, argv);
    throw UsageError("unknown assist subcommand '" + sub + "' (find or fit)");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kAssistHelp);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

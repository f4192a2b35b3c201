// The fit set's candidates as samples for the weights' fit, labelled and fitted by render/assist/candidate_fit.h as
// `unveil assist fit` does (every candidate up to 256 a bag, a search budget of 60 s), so that the bench and that
// command give the same weights on the same bags.
#include "bench/assist/fit_samples.h"

#include <array>
#include <cstdio>
#include <optional>
#include <stdexcept>
#include <vector>

#include "render/io/volume_loader.h"
#include "render/tip/material_calibration.h"

namespace unveil::assist_bench {

FitSamples fitSamplesOf(const std::vector<LabelFile>& sets) {
  CandidateSettings settings;
  settings.maxCandidates = kFitMaxCandidates;
  settings.budgetMs = kFitBudgetMs;
  std::vector<LabelledCandidate> samples;
  int threatBags = 0, threatsFound = 0, stopped = 0;
  double searchMs = 0.0;
  std::size_t bags = 0;
  nlohmann::json headers = nlohmann::json::array();
  for (const LabelFile& fit : sets) {
    headers.push_back(fit.header);
    bags += fit.bags.size();
    for (const BagLabel& label : fit.bags) {
      const Volume volume = loadVolume(fit.folder / label.file);
      const CandidateSearch search = findCandidates(volume, calibrationFor(volume), settings);
      searchMs += search.elapsedMs;
      stopped += search.budgetExceeded || search.runsLimited ? 1 : 0;
      std::optional<std::array<Vec3f, 2>> box;
      if (label.hasThreat) box = std::array<Vec3f, 2>{label.boxMinMm, label.boxMaxMm};
      const std::vector<LabelledCandidate> labelled = labelCandidates(search, box);
      bool found = false;
      for (const LabelledCandidate& l : labelled) found = found || l.positive;
      threatBags += label.hasThreat ? 1 : 0;
      threatsFound += found ? 1 : 0;
      samples.insert(samples.end(), labelled.begin(), labelled.end());
      std::fprintf(stderr, "fit %s: %zu candidates%s\n", label.file.c_str(), labelled.size(),
                   label.hasThreat ? (found ? ", the threat among them" : ", the threat not among them") : "");
    }
  }
  FitSamples out;
  out.samples = std::move(samples);
  out.report = {{"bags", bags}, {"threatBags", threatBags}, {"threatBagsWithAPositive", threatsFound},
                {"searchesStopped", stopped}, {"searchMs", searchMs}, {"fitSets", headers}};
  return out;
}

FitOutcome fitOnSamples(const FitSamples& samples, const CandidateFitSettings& settings) {
  const CandidateFit f = fitCandidateWeights(samples.samples, settings);
  FitOutcome out;
  out.weights = f.weights;
  out.report = samples.report;
  out.report.update({{"positives", f.positives}, {"negatives", f.negatives}, {"iterations", f.iterations},
                     {"logLoss", f.logLoss}, {"l2", settings.l2}});
  out.report["prior"] = settings.prior ? nlohmann::json::parse(candidateWeightsJson(*settings.prior)) : nlohmann::json();
  return out;
}

}  // namespace unveil::assist_bench

// Fitting the candidate score's weights on the fit set: every candidate of every bag, labelled threat or not by its
// centre inside the threat's box (labelCandidates), given to the fit function (render/assist/candidate_fit.h).
#pragma once

#include <vector>

#include <nlohmann/json.hpp>

#include "bench/assist/assist_bags.h"
#include "render/assist/candidate_fit.h"
#include "render/assist/candidates.h"

namespace unveil::assist_bench {

// Candidates kept per bag for fitting: far more than a screener is shown, so that the threat's candidate is among
// them even where the built-in weights rank it low; and the search's budget while fitting (`unveil assist fit`'s).
inline constexpr int kFitMaxCandidates = 256;
inline constexpr double kFitBudgetMs = 60000.0;

struct FitSamples {
  std::vector<LabelledCandidate> samples;
  nlohmann::json report;  // bags, threat bags without a threat candidate, the searches' time, the sets' headers
};

// Every bag of every set searched and labelled together (sets of several voxel sizes: one set of weights for all).
FitSamples fitSamplesOf(const std::vector<LabelFile>& sets);

struct FitOutcome {
  CandidateWeights weights;
  nlohmann::json report;  // the samples' report, and what the fit says of itself
};
FitOutcome fitOnSamples(const FitSamples& samples, const CandidateFitSettings& settings);

}  // namespace unveil::assist_bench

// Fitting the candidate score's weights on labelled bags: which candidates are a bag's threat, and a logistic
// regression over their features by plain gradient descent (deterministic: the same bags give the same weights).
#pragma once

#include <array>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "render/assist/candidates.h"

namespace unveil {

// One bag of a fitting list: its volume file and, for a bag holding a threat, the threat's box in the volume's world
// millimetres (a clean bag has none: all its candidates are negatives).
struct FitBag {
  std::filesystem::path file;
  std::optional<std::array<Vec3f, 2>> threatBoxMm;  // min, max
  std::optional<std::string> materialScale;         // a profile (--material-scale) for a file that names no scale
};

struct FitBagListLimits {
  static constexpr std::size_t kMaxBytes = 4u << 20;
  static constexpr std::size_t kMaxBags = 10000;
};

// {"bags": [{"file": "bag-01.nrrd", "threatBoxMm": [[x, y, z], [x, y, z]]}, {"file": "clean-01.nrrd"}, ...]}
// "threatBoxMm" may be null or absent (a clean bag); "materialScale" is optional. Relative files resolve against
// baseDir. Strict: unknown keys, non-finite numbers, a box whose min exceeds its max are refused, naming the bag
// and the field. Throws std::runtime_error.
std::vector<FitBag> parseFitBagList(std::string_view json, const std::filesystem::path& baseDir);

// A candidate is the threat when its centre lies inside the threat's box.
bool candidateInBox(const Candidate& candidate, const std::array<Vec3f, 2>& boxMm);

struct LabelledCandidate {
  CandidateClass materialClass = CandidateClass::kMetal;
  CandidateFeatures features;
  bool positive = false;
  // A positive's share of its bag: 1 over the bag's positives (labelCandidates sets it), so that a threat found in
  // many parts counts as much as one found whole. Negatives ignore it.
  double bagShare = 1.0;
};
// Every candidate of a search, labelled by the bag's threat box (all negatives without one), each positive's
// bagShare 1 over the positives of the search.
std::vector<LabelledCandidate> labelCandidates(const CandidateSearch& search,
                                               const std::optional<std::array<Vec3f, 2>>& threatBoxMm);

struct CandidateFitSettings {
  static constexpr int kDefaultIterations = 4000;
  static constexpr double kDefaultLearningRate = 0.5;  // on standardised features
  static constexpr double kDefaultL2 = 1e-3;           // ridge on the standardised weights, not the bias
  static constexpr int kMaxIterations = 1000000;
  int iterations = kDefaultIterations;
  double learningRate = kDefaultLearningRate;
  double l2 = kDefaultL2;
  // Without a prior the ridge pulls the standardised weights towards zero; with one, towards the prior's (its raw
  // weights times each feature's spread), and the descent starts there: what the bags do not tell apart keeps the
  // prior's weight. The bias is fitted either way.
  std::optional<CandidateWeights> prior;
};

struct CandidateFit {
  CandidateWeights weights;
  double logLoss = 0.0;  // mean, on the samples fitted
  int positives = 0;
  int negatives = 0;
  int iterations = 0;
};

// Full-batch gradient descent on the weighted mean log loss, from zero weights (or the prior's), on features
// standardised to zero mean and unit spread (weights returned on the raw features, within
// kMaxCandidateWeightMagnitude). Each negative weighs 1; each positive its bagShare times the positives' count over
// the sum of their shares, so that the positives weigh as many as they are and every threat bag weighs alike. The
// loss reported is the plain mean. Throws std::invalid_argument without both positives and negatives, or with
// settings out of range (the learning rate times l2 at 1 or more among them).
CandidateFit fitCandidateWeights(const std::vector<LabelledCandidate>& samples, const CandidateFitSettings& settings = {});

}  // namespace unveil

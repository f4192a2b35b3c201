// Threat-like objects found in a calibrated bag: connected regions per material class, their features and a score.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "render/core/vec_math.h"
#include "render/tip/material_calibration.h"
#include "render/volume/volume.h"

namespace unveil {

// The material classes candidates are sought in, each a band of the bag's calibrated values.
enum class CandidateClass : int {
  kMetal = 0,       // aluminium to steel and copper
  kCeramicGlass,    // glass and technical ceramics
  kLiquid,          // water and aqueous liquids
  kDenseOrganic,    // dense organic solids (explosive-like fillers), above plastic, below glass
};
inline constexpr int kCandidateClassCount = 4;
const char* candidateClassName(CandidateClass c);  // "metal", "ceramic-glass", "liquid", "dense-organic"
std::optional<CandidateClass> candidateClassByName(std::string_view name);

// What a screener understands of a candidate; every length in millimetres, computed from its voxels.
struct CandidateFeatures {
  std::int64_t voxels = 0;
  float volumeCm3 = 0.f;
  float massG = 0.f;              // volume times the class's material density
  Vec3f extentMm{};               // extents along the principal axes of the second moments, longest first
  float lengthMm = 0.f;           // extentMm.x
  // 2 d - s/2, d the largest distance (mm) from a voxel of the region to the nearest voxel outside it, s the smallest
  // spacing: within half a voxel of a slab's thickness
  float thicknessMm = 0.f;
  float elongation = 0.f;         // longest extent over the second (1 for a ball, large for a blade or a pipe)
  float flatness = 0.f;           // second extent over the third (1 for a ball or a mug, large for a blade or a coin)
  // The share of its principal box a slab of its thickness would fill: volume over (length x second extent x
  // thickness), at most 1. A plate or a blade near 1, a disc pi/4, a four-pointed star 0.2 to 0.4 (0.15 to 0.26
  // as found at 2.5 mm voxels).
  float solidity = 0.f;
  float meanValue = 0.f;          // in the bag's own value scale
  bool wiresAndPower = false;     // thin metal (wires) touching or within kWireReachMm of a battery-like mass
  bool batteryLike = false;       // metal of a battery's value and size (docs/assist.md)
  bool wireLike = false;          // thin metal strand: thin, long, of a small cross-section
};

struct Candidate {
  int id = 0;                     // rank order, 1 = highest score; stable for one bag and one settings
  CandidateClass materialClass = CandidateClass::kMetal;
  CandidateFeatures features;
  Vec3f centerMm{};               // centroid of its voxels, world millimetres as the volume places them
  Vec3f boundsMinMm{}, boundsMaxMm{};
  std::array<Vec3f, 8> outlineMm{};  // the box's corners, for drawing
  Vec3f anchorMm{};               // a point inside the region (the voxel nearest the centroid): the lens target
  float radiusMm = 0.f;           // bounding sphere about centerMm
  float score = 0.f;              // in [0, 1]
  std::string why;                // one line: what made it score ("steel, 180 mm long, 2 mm thick, elongated")
};

// The score's weights: a logistic model over the features (docs/assist.md). The built-in set is fitted on the
// bench's bags; the hand-chosen one is the starting point the fit replaced; others are read from JSON (`unveil
// assist fit` writes them).
struct CandidateWeights {
  float bias = -4.f;
  std::array<float, kCandidateClassCount> classWeight{};  // per class
  float logMassG = 0.f;
  float logLengthMm = 0.f;
  float thinness = 0.f;           // 1 - thickness / length
  float elongation = 0.f;         // ln of the elongation, capped at CandidateSettings::kFeatureRatioCap
  float flatness = 0.f;           // ln of the flatness, capped likewise
  float wiresAndPower = 0.f;
  float solidity = 0.f;
  float points = 0.f;             // (1 - solidity) times the flat share: a flat item that fills little of its box
  float logVolumeSquared = 0.f;   // ln(volume in cm3) squared: with logMassG, a preference for a size
  static CandidateWeights builtIn();
  static CandidateWeights handChosen();
};
// The sets a setting may name instead of a file ("built-in", "hand-chosen"); none for any other name.
inline constexpr std::string_view kBuiltInWeightsName = "built-in";
inline constexpr std::string_view kHandChosenWeightsName = "hand-chosen";
std::optional<CandidateWeights> namedCandidateWeights(std::string_view name);
inline constexpr std::size_t kMaxCandidateWeightsJsonBytes = 64 * 1024;
inline constexpr float kMaxCandidateWeightMagnitude = 1000.f;  // a weight or bias beyond it is refused
// Strict: every key of candidateWeightsJson required, no other; finite numbers within kMaxCandidateWeightMagnitude.
// Throws std::runtime_error naming the field at fault.
CandidateWeights parseCandidateWeights(std::string_view json);
std::string candidateWeightsJson(const CandidateWeights& weights);

// The features the score is a weighted sum of, in the order of CandidateWeights (without the bias): the class as
// one-hot, ln(1 + massG), ln(1 + lengthMm), 1 - thickness / length, ln elongation and ln flatness (capped),
// wiresAndPower as 0 or 1, solidity, points = (1 - solidity) ln flatness / ln cap (flatness capped), and
// (ln volumeCm3)^2 (the volume within [kMinScoreVolumeCm3, kMaxScoreVolumeCm3]).
inline constexpr int kCandidateFeatureCount = kCandidateClassCount + 9;
inline constexpr float kMinScoreVolumeCm3 = 1e-3f;
inline constexpr float kMaxScoreVolumeCm3 = 1e6f;
std::array<float, kCandidateFeatureCount> candidateFeatureVector(CandidateClass materialClass,
                                                                 const CandidateFeatures& features);
// The weights in the order of candidateFeatureVector (without the bias).
std::array<float, kCandidateFeatureCount> candidateWeightVector(const CandidateWeights& weights);
// 1 / (1 + exp(-(bias + weights . features))).
float candidateScore(const CandidateWeights& weights, CandidateClass materialClass, const CandidateFeatures& features);

// The calibrated value bands of the classes: a voxel of value v belongs to class c when lo[c] <= v < hi[c] (metal has
// no upper edge). Derived from the calibration's material values (docs/assist.md); a band that the calibration
// leaves empty (lo >= hi) finds nothing. Within metal, a battery band when the scale tells a battery from steel.
struct CandidateBands {
  std::array<float, kCandidateClassCount> lo{}, hi{};
  bool batteryBand = false;
  float batteryLo = 0.f, batteryHi = 0.f;
};
CandidateBands candidateBands(const MaterialCalibration& calibration);

struct CandidateSettings {
  static constexpr float kWireReachMm = 15.f;
  // A region is cut where a neck no wider than 2 * kNeckVoxels joins its thicker parts (docs/assist.md).
  static constexpr float kNeckVoxels = 1.5f;
  // Parts whose common face is at least this share of the smaller part's mean cross-section are one item.
  static constexpr float kNeckContactShare = 0.3f;
  // A metal strand is part of an item it touches along more than this many of its own cross-sections.
  static constexpr float kStrandContactSections = 3.f;
  // Regions whose padded box holds more voxels are not split; their thickness comes from a sample of the box.
  static constexpr std::int64_t kMaxSplitBoxVoxels = std::int64_t{1} << 23;
  // Runs of one class along x, the labelling's unit; a bag with more stops the search (runsLimited).
  static constexpr std::int64_t kMaxRuns = std::int64_t{1} << 23;
  static constexpr std::int64_t kMinWireVoxels = 4;        // smaller metal specks are not wires
  static constexpr float kWireMaxThicknessMm = 4.f;
  static constexpr float kWireMinLengthMm = 15.f;
  static constexpr float kWireMaxSectionMm2 = 30.f;       // volume over length
  static constexpr float kBatteryMinCm3 = 1.f;
  static constexpr float kBatteryMaxCm3 = 250.f;
  static constexpr float kBatteryMinThicknessMm = 8.f;
  static constexpr float kBatteryMaxElongation = 6.f;
  static constexpr float kFeatureRatioCap = 8.f;          // elongation and flatness, in the score
  static constexpr int kDefaultMaxCandidates = 16;
  static constexpr float kDefaultMinVolumeCm3 = 0.5f;
  static constexpr double kDefaultBudgetMs = 2000.0;  // per bag; past it the search stops and says so
  // Regions are split and measured by several threads where each has at least this many of their voxels to take.
  static constexpr std::int64_t kVoxelsPerWorker = std::int64_t{1} << 18;
  int maxCandidates = kDefaultMaxCandidates;
  float minVolumeCm3 = kDefaultMinVolumeCm3;
  double budgetMs = kDefaultBudgetMs;
  float alarmScore = 0.5f;        // candidates at or above it are offered as machine alarms
  // Threads of the search: the labelling in slabs of planes (0: one per hardware thread where each slab holds
  // kVoxelsPerPassWorker voxels), then the regions' splitting and measuring (0: one per hardware thread where the
  // regions hold kVoxelsPerWorker voxels a thread). The candidates are the same for any count.
  static constexpr int kMaxThreads = 256;
  int threads = 0;
  CandidateWeights weights = CandidateWeights::builtIn();
};

struct CandidateSearch {
  std::vector<Candidate> candidates;  // best first, at most maxCandidates
  double elapsedMs = 0.0;
  double labelMs = 0.0;           // of elapsedMs, classifying every voxel and labelling the regions
  bool budgetExceeded = false;    // the search stopped at the budget: candidates are those found so far
  bool runsLimited = false;       // the bag held more than kMaxRuns runs: the search stopped there, as at the budget
  CandidateBands bands;
};

// Connected regions per class, split where a neck narrower than a few voxels joins items of another shape, their
// features and scores. Never throws for any volume; a bag without calibration is the caller's refusal.
CandidateSearch findCandidates(const Volume& volume, const MaterialCalibration& calibration,
                               const CandidateSettings& settings = {});

}  // namespace unveil

// Candidate weights fitted on labelled bags: the bag list, the labels, and the logistic regression.
#include "render/assist/candidate_fit.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <nlohmann/json.hpp>

namespace unveil {

namespace {

using nlohmann::json;

std::runtime_error listError(std::size_t bag, const std::string& what) {
  return std::runtime_error("bag list: bags[" + std::to_string(bag) + "]: " + what);
}

Vec3f point(const json& value, std::size_t bag, const std::string& field) {
  if (!value.is_array() || value.size() != 3) throw listError(bag, "'" + field + "' must be [x, y, z]");
  float v[3];
  for (std::size_t i = 0; i < 3; ++i) {
    if (!value[i].is_number() || !std::isfinite(value[i].get<double>())) {
      throw listError(bag, "'" + field + "' must hold finite numbers");
    }
    v[i] = static_cast<float>(value[i].get<double>());
  }
  return {v[0], v[1], v[2]};
}

}  // namespace

std::vector<FitBag> parseFitBagList(std::string_view text, const std::filesystem::path& baseDir) {
  if (text.size() > FitBagListLimits::kMaxBytes) {
    throw std::runtime_error("bag list: longer than " + std::to_string(FitBagListLimits::kMaxBytes) + " bytes");
  }
  json root;
  try {
    root = json::parse(text, [](int depth, json::parse_event_t, json&) {
      if (depth > 6) throw std::runtime_error("bag list: nested deeper than the format");
      return true;
    });
  } catch (const json::exception& e) {
    throw std::runtime_error(std::string("bag list: not valid JSON: ") + e.what());
  }
  if (!root.is_object() || !root.contains("bags") || !root["bags"].is_array()) {
    throw std::runtime_error("bag list: must be an object with an array 'bags'");
  }
  for (const auto& [key, value] : root.items()) {
    if (key != "bags") throw std::runtime_error("bag list: unknown field '" + key + "'");
  }
  const json& bags = root["bags"];
  if (bags.size() > FitBagListLimits::kMaxBags) {
    throw std::runtime_error("bag list: more than " + std::to_string(FitBagListLimits::kMaxBags) + " bags");
  }
  std::vector<FitBag> out;
  for (std::size_t i = 0; i < bags.size(); ++i) {
    const json& b = bags[i];
    if (!b.is_object()) throw listError(i, "must be an object");
    for (const auto& [key, value] : b.items()) {
      if (key != "file" && key != "threatBoxMm" && key != "materialScale") throw listError(i, "unknown field '" + key + "'");
    }
    if (!b.contains("file") || !b["file"].is_string() || b["file"].get<std::string>().empty()) {
      throw listError(i, "'file' must name the bag's volume file");
    }
    FitBag bag;
    const std::filesystem::path file = b["file"].get<std::string>();
    bag.file = file.is_absolute() ? file : baseDir / file;
    if (b.contains("threatBoxMm") && !b["threatBoxMm"].is_null()) {
      const json& box = b["threatBoxMm"];
      if (!box.is_array() || box.size() != 2) throw listError(i, "'threatBoxMm' must be [[x, y, z], [x, y, z]] or null");
      const Vec3f lo = point(box[0], i, "threatBoxMm"), hi = point(box[1], i, "threatBoxMm");
      if (lo.x > hi.x || lo.y > hi.y || lo.z > hi.z) throw listError(i, "'threatBoxMm' has a min above its max");
      bag.threatBoxMm = std::array<Vec3f, 2>{lo, hi};
    }
    if (b.contains("materialScale")) {
      if (!b["materialScale"].is_string()) throw listError(i, "'materialScale' must be a profile string");
      bag.materialScale = b["materialScale"].get<std::string>();
    }
    out.push_back(std::move(bag));
  }
  return out;
}

bool candidateInBox(const Candidate& c, const std::array<Vec3f, 2>& box) {
  const Vec3f p = c.centerMm;
  return p.x >= box[0].x && p.x <= box[1].x && p.y >= box[0].y && p.y <= box[1].y && p.z >= box[0].z && p.z <= box[1].z;
}

std::vector<LabelledCandidate> labelCandidates(const CandidateSearch& search,
                                               const std::optional<std::array<Vec3f, 2>>& threatBoxMm) {
  std::vector<LabelledCandidate> out;
  int positives = 0;
  for (const Candidate& c : search.candidates) {
    out.push_back({c.materialClass, c.features, threatBoxMm && candidateInBox(c, *threatBoxMm), 1.0});
    positives += out.back().positive ? 1 : 0;
  }
  for (LabelledCandidate& l : out) {
    if (l.positive) l.bagShare = 1.0 / positives;
  }
  return out;
}

CandidateFit fitCandidateWeights(const std::vector<LabelledCandidate>& samples, const CandidateFitSettings& settings) {
  if (settings.iterations < 1 || settings.iterations > CandidateFitSettings::kMaxIterations) {
    throw std::invalid_argument("iterations must be within [1, " + std::to_string(CandidateFitSettings::kMaxIterations) + "]");
  }
  if (!(settings.learningRate > 0.0 && settings.learningRate <= 10.0)) {
    throw std::invalid_argument("the learning rate must be within (0, 10]");
  }
  if (!(settings.l2 >= 0.0 && settings.l2 <= 100.0)) throw std::invalid_argument("l2 must be within [0, 100]");
  // Each step shrinks a weight's distance to the prior by learningRate * l2: at 2 or more it grows instead.
  if (settings.learningRate * settings.l2 >= 1.0) {
    throw std::invalid_argument("the learning rate times l2 must stay below 1 (the descent diverges)");
  }
  CandidateFit fit;
  for (const LabelledCandidate& s : samples) (s.positive ? fit.positives : fit.negatives)++;
  if (fit.positives == 0 || fit.negatives == 0) {
    throw std::invalid_argument("fitting needs both threats and other candidates: " + std::to_string(fit.positives) +
                                " threat and " + std::to_string(fit.negatives) + " other candidates found");
  }
  constexpr int kF = kCandidateFeatureCount;
  const std::size_t n = samples.size();
  std::vector<std::array<double, kF>> x(n);
  std::vector<double> y(n), weight(n, 1.0);
  double shares = 0.0;
  for (const LabelledCandidate& s : samples) {
    if (s.positive && std::isfinite(s.bagShare) && s.bagShare > 0.0) shares += s.bagShare;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (samples[i].positive) {
      const double share = samples[i].bagShare;
      weight[i] = shares > 0.0 && std::isfinite(share) && share > 0.0 ? share * fit.positives / shares : 0.0;
    }
    const auto f = candidateFeatureVector(samples[i].materialClass, samples[i].features);
    for (int k = 0; k < kF; ++k) x[i][static_cast<std::size_t>(k)] = f[static_cast<std::size_t>(k)];
    y[i] = samples[i].positive ? 1.0 : 0.0;
  }
  // Standardise each feature; a constant one stays zero (and gets no weight).
  std::array<double, kF> mean{}, spread{};
  for (int k = 0; k < kF; ++k) {
    double sum = 0, squares = 0;
    for (std::size_t i = 0; i < n; ++i) sum += x[i][static_cast<std::size_t>(k)];
    mean[static_cast<std::size_t>(k)] = sum / static_cast<double>(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double d = x[i][static_cast<std::size_t>(k)] - mean[static_cast<std::size_t>(k)];
      squares += d * d;
    }
    spread[static_cast<std::size_t>(k)] = std::sqrt(squares / static_cast<double>(n));
    for (std::size_t i = 0; i < n; ++i) {
      double& v = x[i][static_cast<std::size_t>(k)];
      v = spread[static_cast<std::size_t>(k)] > 1e-12 ? (v - mean[static_cast<std::size_t>(k)]) / spread[static_cast<std::size_t>(k)] : 0.0;
    }
  }
  // The prior on the standardised features (zero without one), and the descent's start.
  std::array<double, kF> w0{};
  double b0 = 0.0;
  std::array<float, kF> priorRaw{};
  if (settings.prior) {
    priorRaw = candidateWeightVector(*settings.prior);
    b0 = settings.prior->bias;
    for (std::size_t k = 0; k < static_cast<std::size_t>(kF); ++k) {
      w0[k] = spread[k] > 1e-12 ? static_cast<double>(priorRaw[k]) * spread[k] : 0.0;
      b0 += static_cast<double>(priorRaw[k]) * mean[k];
    }
  }
  std::array<double, kF> w = w0;
  double b = b0;
  const auto logistic = [](double z) { return 1.0 / (1.0 + std::exp(-z)); };
  for (int it = 0; it < settings.iterations; ++it) {
    std::array<double, kF> g{};
    double gb = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      double z = b;
      for (int k = 0; k < kF; ++k) z += w[static_cast<std::size_t>(k)] * x[i][static_cast<std::size_t>(k)];
      const double r = (logistic(z) - y[i]) * weight[i];
      gb += r;
      for (int k = 0; k < kF; ++k) g[static_cast<std::size_t>(k)] += r * x[i][static_cast<std::size_t>(k)];
    }
    b -= settings.learningRate * gb / static_cast<double>(n);
    for (int k = 0; k < kF; ++k) {
      w[static_cast<std::size_t>(k)] -= settings.learningRate *
                                        (g[static_cast<std::size_t>(k)] / static_cast<double>(n) +
                                         settings.l2 * (w[static_cast<std::size_t>(k)] - w0[static_cast<std::size_t>(k)]));
    }
  }
  fit.iterations = settings.iterations;
  // Back onto the raw features.
  std::array<double, kF> raw{};
  double bias = b;
  for (int k = 0; k < kF; ++k) {
    const double s = spread[static_cast<std::size_t>(k)];
    // A feature the samples hold constant keeps the prior's weight (the bias absorbed its product with the mean).
    const double kept = priorRaw[static_cast<std::size_t>(k)];
    raw[static_cast<std::size_t>(k)] = s > 1e-12 ? w[static_cast<std::size_t>(k)] / s : kept;
    bias -= raw[static_cast<std::size_t>(k)] * mean[static_cast<std::size_t>(k)];
  }
  const auto bounded = [](double v) {
    return static_cast<float>(std::clamp(v, -static_cast<double>(kMaxCandidateWeightMagnitude),
                                         static_cast<double>(kMaxCandidateWeightMagnitude)));
  };
  CandidateWeights& out = fit.weights;
  out.bias = bounded(bias);
  for (int c = 0; c < kCandidateClassCount; ++c) out.classWeight[static_cast<std::size_t>(c)] = bounded(raw[static_cast<std::size_t>(c)]);
  std::size_t k = kCandidateClassCount;
  out.logMassG = bounded(raw[k++]);
  out.logLengthMm = bounded(raw[k++]);
  out.thinness = bounded(raw[k++]);
  out.elongation = bounded(raw[k++]);
  out.flatness = bounded(raw[k++]);
  out.wiresAndPower = bounded(raw[k++]);
  out.solidity = bounded(raw[k++]);
  out.points = bounded(raw[k++]);
  out.logVolumeSquared = bounded(raw[k++]);
  // The loss of the weights as returned (rounded to float, bounded), on the raw features.
  double loss = 0.0;
  for (const LabelledCandidate& s : samples) {
    const double p = std::clamp(static_cast<double>(candidateScore(out, s.materialClass, s.features)), 1e-12, 1.0 - 1e-12);
    loss -= s.positive ? std::log(p) : std::log(1.0 - p);
  }
  fit.logLoss = loss / static_cast<double>(n);
  return fit;
}

}  // namespace unveil

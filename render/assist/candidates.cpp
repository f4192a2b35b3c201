// The threat-candidate search: calibrated value bands, run-length labelling, neck splitting, features and the score.
#include "render/assist/candidates.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "render/volume/parallel_ranges.h"

namespace unveil {

const char* candidateClassName(CandidateClass c) {
  switch (c) {
    case CandidateClass::kMetal: return "metal";
    case CandidateClass::kCeramicGlass: return "ceramic-glass";
    case CandidateClass::kLiquid: return "liquid";
    case CandidateClass::kDenseOrganic: return "dense-organic";
  }
  return "metal";
}

std::optional<CandidateClass> candidateClassByName(std::string_view name) {
  for (int i = 0; i < kCandidateClassCount; ++i) {
    const auto c = static_cast<CandidateClass>(i);
    if (name == candidateClassName(c)) return c;
  }
  return std::nullopt;
}

namespace {

using Clock = std::chrono::steady_clock;
constexpr float kInf = std::numeric_limits<float>::infinity();

float mid(float a, float b) { return 0.5f * (a + b); }

// The labelling's value tiers, each a class's band or a part of the metal band. A voxel's code counts the band edges
// at or below its value, so codes rise with the value and an empty band gets no code.
enum Tier : std::uint8_t { kNone = 0, kLiquidTier, kOrganicTier, kCeramicTier, kLightMetal, kBatteryMetal, kHeavyMetal };
constexpr int kEdgeCount = 7;
constexpr std::uint8_t kTierOfCode[kEdgeCount + 1] = {kNone,        kLiquidTier, kNone,         kOrganicTier,
                                                      kCeramicTier, kLightMetal, kBatteryMetal, kHeavyMetal};
constexpr std::uint8_t kFirstMetalCode = 5;
constexpr std::uint8_t kTopCode = kEdgeCount;

CandidateClass classOfTier(std::uint8_t tier) {
  switch (tier) {
    case kLiquidTier: return CandidateClass::kLiquid;
    case kOrganicTier: return CandidateClass::kDenseOrganic;
    case kCeramicTier: return CandidateClass::kCeramicGlass;
    default: return CandidateClass::kMetal;
  }
}

// The material whose density gives a region's mass.
Material massMaterialOfTier(std::uint8_t tier) {
  switch (tier) {
    case kLiquidTier: return Material::kLiquid;
    case kOrganicTier: return Material::kOrganic;
    case kCeramicTier: return Material::kCeramic;
    case kLightMetal: return Material::kAluminium;
    case kBatteryMetal: return Material::kBattery;
    default: return Material::kSteel;
  }
}

struct Edges {
  float e[kEdgeCount];
  std::uint8_t code(float v) const {
    if (!std::isfinite(v)) return 0;
    std::uint8_t c = 0;
    while (c < kEdgeCount && v >= e[c]) ++c;
    return c;
  }
};

Edges edgesOf(const CandidateBands& b) {
  const float metalLo = b.lo[static_cast<int>(CandidateClass::kMetal)];
  const float batteryLo = b.batteryBand ? b.batteryLo : metalLo;
  const float batteryHi = b.batteryBand ? b.batteryHi : metalLo;
  return Edges{{b.lo[static_cast<int>(CandidateClass::kLiquid)], b.hi[static_cast<int>(CandidateClass::kLiquid)],
                b.lo[static_cast<int>(CandidateClass::kDenseOrganic)], b.lo[static_cast<int>(CandidateClass::kCeramicGlass)],
                metalLo, batteryLo, batteryHi}};
}

}  // namespace

CandidateBands candidateBands(const MaterialCalibration& calibration) {
  const auto v = [&](Material m) { return calibration.value(m); };
  const float tolerance = calibration.sameDensityTolerance();
  // Liquid: halfway down to the densest of air, fabric and paper below water, halfway up to the lightest of plastic,
  // paper and organic above it (on the packer's scale paper lies above water).
  const float water = v(Material::kLiquid);
  float below = -kInf, above = kInf;
  for (const Material m : {Material::kAir, Material::kFabric, Material::kPaper}) {
    if (v(m) < water) below = std::max(below, v(m));
  }
  for (const Material m : {Material::kPlastic, Material::kPaper, Material::kOrganic}) {
    if (v(m) > water) above = std::min(above, v(m));
  }
  const float liquidLo = below > -kInf ? mid(below, water) : water - tolerance;
  const float liquidHi = above < kInf ? mid(water, above) : water + tolerance;
  // Dense organic: halfway between the denser of plastic and paper and organic, so that books and polymer parts
  // stay below it, up to the ceramic-glass band.
  const float organic = v(Material::kOrganic);
  const float plasticOrPaper = std::max(v(Material::kPlastic), v(Material::kPaper));
  const float organicLo = plasticOrPaper < organic ? mid(plasticOrPaper, organic) : organic - tolerance;
  // Ceramic and glass: from halfway between organic and the lighter of the two.
  const float glassLo = std::min(v(Material::kGlass), v(Material::kCeramic));
  const float glassHi = std::max(v(Material::kGlass), v(Material::kCeramic));
  const float ceramicLo = organic < glassLo ? mid(organic, glassLo) : glassLo - tolerance;
  // Metal: from halfway between the denser of glass and ceramic and the lightest metal above it (on the packer's
  // scale aluminium falls below ceramic, and the battery is the lightest metal above it).
  float metalFloor = kInf;
  for (const Material m : {Material::kAluminium, Material::kBattery, Material::kSteel, Material::kCopper}) {
    if (v(m) > glassHi) metalFloor = std::min(metalFloor, v(m));
  }
  const float metalLo = metalFloor < kInf ? mid(glassHi, metalFloor) : glassHi + tolerance;

  // Each edge at or above the one before, so the bands never overlap.
  float e[5] = {liquidLo, liquidHi, organicLo, ceramicLo, metalLo};
  for (int i = 1; i < 5; ++i) e[i] = std::max(e[i], e[i - 1]);
  CandidateBands b;
  const auto set = [&](CandidateClass c, float lo, float hi) {
    b.lo[static_cast<int>(c)] = lo;
    b.hi[static_cast<int>(c)] = hi;
  };
  set(CandidateClass::kLiquid, e[0], e[1]);
  set(CandidateClass::kDenseOrganic, e[2], e[3]);
  set(CandidateClass::kCeramicGlass, e[3], e[4]);
  set(CandidateClass::kMetal, e[4], kInf);

  // The battery band, where the scale tells a battery from steel (a 12-bit CT saturates both at its top).
  const float battery = v(Material::kBattery);
  float heavier = kInf, lighter = -kInf;
  for (const Material m : {Material::kSteel, Material::kCopper}) {
    if (v(m) > battery) heavier = std::min(heavier, v(m));
  }
  for (const Material m : {Material::kAluminium, Material::kGlass, Material::kCeramic}) {
    if (v(m) < battery) lighter = std::max(lighter, v(m));
  }
  if (battery >= e[4] && heavier < kInf && heavier - battery >= tolerance) {
    b.batteryBand = true;
    b.batteryLo = std::max(e[4], lighter > -kInf ? mid(lighter, battery) : battery - tolerance);
    b.batteryHi = std::max(b.batteryLo, mid(battery, heavier));
  }
  return b;
}

// ---------------------------------------------------------------------------------------------------------------
// Weights and the score.

CandidateWeights CandidateWeights::builtIn() {
  // Fitted on the bench's 180 fit bags at 2.5 and 1.25 mm voxels, never the bags it is measured on (docs/assist.md,
  // "Built-in weights"); bench/assist/fitted_weights.json holds the same numbers and a test keeps them equal.
  CandidateWeights w;
  w.bias = -6.40381f;
  w.classWeight[static_cast<int>(CandidateClass::kMetal)] = 0.633239f;
  w.classWeight[static_cast<int>(CandidateClass::kCeramicGlass)] = 0.665019f;
  w.classWeight[static_cast<int>(CandidateClass::kLiquid)] = -2.34861f;
  w.classWeight[static_cast<int>(CandidateClass::kDenseOrganic)] = 0.815686f;
  w.logMassG = -0.295857f;
  w.logLengthMm = 0.179857f;
  w.thinness = 2.06059f;
  w.elongation = 2.14576f;
  w.flatness = -0.528678f;
  w.wiresAndPower = -0.183954f;
  w.solidity = -1.93995f;
  w.points = 4.89824f;
  w.logVolumeSquared = 0.117777f;
  return w;
}

CandidateWeights CandidateWeights::handChosen() {
  // Chosen by hand on the features of the threat library and of common luggage (docs/assist.md, "Hand-chosen
  // weights").
  CandidateWeights w;
  w.bias = -8.4f;
  w.classWeight[static_cast<int>(CandidateClass::kMetal)] = 0.5f;
  w.classWeight[static_cast<int>(CandidateClass::kCeramicGlass)] = 0.5f;
  w.classWeight[static_cast<int>(CandidateClass::kLiquid)] = 0.3f;
  w.classWeight[static_cast<int>(CandidateClass::kDenseOrganic)] = 1.0f;
  w.logMassG = 0.6f;
  w.logLengthMm = 0.45f;
  w.thinness = 1.0f;
  w.elongation = 0.6f;
  w.flatness = 1.4f;
  w.wiresAndPower = 3.0f;
  return w;
}

std::optional<CandidateWeights> namedCandidateWeights(std::string_view name) {
  if (name == kBuiltInWeightsName) return CandidateWeights::builtIn();
  if (name == kHandChosenWeightsName) return CandidateWeights::handChosen();
  return std::nullopt;
}

std::array<float, kCandidateFeatureCount> candidateFeatureVector(CandidateClass materialClass,
                                                                 const CandidateFeatures& f) {
  std::array<float, kCandidateFeatureCount> x{};
  const int c = static_cast<int>(materialClass);
  if (c >= 0 && c < kCandidateClassCount) x[static_cast<std::size_t>(c)] = 1.f;
  const auto finite = [](float v) { return std::isfinite(v) ? v : (v > 0.f ? std::numeric_limits<float>::max() : 0.f); };
  const auto ratio = [&](float r) { return std::log(std::clamp(finite(r), 1.f, CandidateSettings::kFeatureRatioCap)); };
  const float length = std::max(finite(f.lengthMm), 0.f);
  std::size_t i = kCandidateClassCount;
  x[i++] = std::log1p(std::max(finite(f.massG), 0.f));
  x[i++] = std::log1p(length);
  x[i++] = length > 0.f ? std::clamp(1.f - finite(f.thicknessMm) / length, 0.f, 1.f) : 0.f;
  x[i++] = ratio(f.elongation);
  x[i++] = ratio(f.flatness);
  x[i++] = f.wiresAndPower ? 1.f : 0.f;
  const float solidity = std::clamp(finite(f.solidity), 0.f, 1.f);
  x[i++] = solidity;
  x[i++] = (1.f - solidity) * ratio(f.flatness) / std::log(CandidateSettings::kFeatureRatioCap);
  const float logVolume = std::log(std::clamp(finite(f.volumeCm3), kMinScoreVolumeCm3, kMaxScoreVolumeCm3));
  x[i++] = logVolume * logVolume;
  return x;
}

std::array<float, kCandidateFeatureCount> candidateWeightVector(const CandidateWeights& w) {
  return {w.classWeight[0], w.classWeight[1], w.classWeight[2], w.classWeight[3], w.logMassG,
          w.logLengthMm,    w.thinness,       w.elongation,     w.flatness,       w.wiresAndPower,
          w.solidity,       w.points,         w.logVolumeSquared};
}

float candidateScore(const CandidateWeights& w, CandidateClass materialClass, const CandidateFeatures& features) {
  const auto x = candidateFeatureVector(materialClass, features);
  const auto weights = candidateWeightVector(w);
  double z = w.bias;
  for (std::size_t i = 0; i < weights.size(); ++i) z += static_cast<double>(weights[i]) * x[i];
  if (!std::isfinite(z)) return z > 0.0 ? 1.f : 0.f;
  return static_cast<float>(1.0 / (1.0 + std::exp(-z)));
}

namespace {

const char* const kWeightKeys[] = {"bias",      "classWeight", "logMassG",      "logLengthMm", "thinness",
                                   "elongation", "flatness",   "wiresAndPower", "solidity",    "points",
                                   "logVolumeSquared"};

float weightValue(const nlohmann::json& value, const std::string& field) {
  if (!value.is_number()) throw std::runtime_error("candidate weights: '" + field + "' must be a number");
  const double v = value.get<double>();
  if (!std::isfinite(v)) throw std::runtime_error("candidate weights: '" + field + "' must be finite");
  if (std::fabs(v) > kMaxCandidateWeightMagnitude) {
    throw std::runtime_error("candidate weights: '" + field + "' is beyond +-" +
                             std::to_string(static_cast<int>(kMaxCandidateWeightMagnitude)));
  }
  return static_cast<float>(v);
}

// A number too large for a double is refused by the JSON reader without naming where it stood: find it first and name
// the key before it.
void refuseOverflowingNumbers(std::string_view text) {
  std::string key;
  for (std::size_t i = 0; i < text.size();) {
    const char c = text[i];
    if (c == '"') {
      std::size_t j = i + 1;
      while (j < text.size() && text[j] != '"') j += text[j] == '\\' ? 2 : 1;
      key = std::string(text.substr(i + 1, std::min(j, text.size()) - i - 1));
      i = j + 1;
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      std::size_t j = i;
      while (j < text.size() && std::strchr("0123456789+-.eE", text[j]) != nullptr) ++j;
      const std::string number(text.substr(i, j - i));
      if (!std::isfinite(std::strtod(number.c_str(), nullptr))) {
        const std::string field = candidateClassByName(key) ? "classWeight." + key : key;
        throw std::runtime_error("candidate weights: '" + field + "' must be finite");
      }
      i = j;
    } else {
      ++i;
    }
  }
}

}  // namespace

CandidateWeights parseCandidateWeights(std::string_view text) {
  if (text.size() > kMaxCandidateWeightsJsonBytes) {
    throw std::runtime_error("candidate weights: longer than " + std::to_string(kMaxCandidateWeightsJsonBytes) + " bytes");
  }
  refuseOverflowingNumbers(text);
  nlohmann::json root;
  try {
    // Two levels are all the format has; deeper nesting is refused before it is built.
    root = nlohmann::json::parse(text, [](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
      if (depth > 4) throw std::runtime_error("candidate weights: nested deeper than the format");
      return true;
    });
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(std::string("candidate weights: not valid JSON: ") + e.what());
  }
  if (!root.is_object()) throw std::runtime_error("candidate weights: must be a JSON object");
  for (const auto& [key, value] : root.items()) {
    if (std::find(std::begin(kWeightKeys), std::end(kWeightKeys), key) == std::end(kWeightKeys)) {
      throw std::runtime_error("candidate weights: unknown field '" + key + "'");
    }
  }
  for (const char* key : kWeightKeys) {
    if (!root.contains(key)) throw std::runtime_error(std::string("candidate weights: '") + key + "' is missing");
  }
  CandidateWeights w;
  w.bias = weightValue(root["bias"], "bias");
  const nlohmann::json& classes = root["classWeight"];
  if (!classes.is_object()) throw std::runtime_error("candidate weights: 'classWeight' must be an object of classes");
  for (const auto& [key, value] : classes.items()) {
    if (!candidateClassByName(key)) throw std::runtime_error("candidate weights: unknown class 'classWeight." + key + "'");
  }
  for (int i = 0; i < kCandidateClassCount; ++i) {
    const std::string name = candidateClassName(static_cast<CandidateClass>(i));
    if (!classes.contains(name)) throw std::runtime_error("candidate weights: 'classWeight." + name + "' is missing");
    w.classWeight[static_cast<std::size_t>(i)] = weightValue(classes[name], "classWeight." + name);
  }
  w.logMassG = weightValue(root["logMassG"], "logMassG");
  w.logLengthMm = weightValue(root["logLengthMm"], "logLengthMm");
  w.thinness = weightValue(root["thinness"], "thinness");
  w.elongation = weightValue(root["elongation"], "elongation");
  w.flatness = weightValue(root["flatness"], "flatness");
  w.wiresAndPower = weightValue(root["wiresAndPower"], "wiresAndPower");
  w.solidity = weightValue(root["solidity"], "solidity");
  w.points = weightValue(root["points"], "points");
  w.logVolumeSquared = weightValue(root["logVolumeSquared"], "logVolumeSquared");
  return w;
}

std::string candidateWeightsJson(const CandidateWeights& w) {
  nlohmann::ordered_json classes = nlohmann::ordered_json::object();
  for (int i = 0; i < kCandidateClassCount; ++i) {
    classes[candidateClassName(static_cast<CandidateClass>(i))] = w.classWeight[static_cast<std::size_t>(i)];
  }
  nlohmann::ordered_json j;
  j["bias"] = w.bias;
  j["classWeight"] = classes;
  j["logMassG"] = w.logMassG;
  j["logLengthMm"] = w.logLengthMm;
  j["thinness"] = w.thinness;
  j["elongation"] = w.elongation;
  j["flatness"] = w.flatness;
  j["wiresAndPower"] = w.wiresAndPower;
  j["solidity"] = w.solidity;
  j["points"] = w.points;
  j["logVolumeSquared"] = w.logVolumeSquared;
  return j.dump(2);
}

// ---------------------------------------------------------------------------------------------------------------
// The search.

namespace {

// A run of voxels of one tier along x in one row (row = y + z * dims.y).
struct Run {
  std::uint32_t row;
  std::int32_t x0, x1;
  std::uint8_t tier;
};

// Voxels of a region along x: [x0, x1] in row (y, z).
struct Span {
  std::int32_t x0, x1, y, z;
};

// Sums over a region's voxel indices, from which its centroid, second moments and mean value follow.
struct Moments {
  double n = 0, sx = 0, sy = 0, sz = 0, sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0, value = 0;
  Vec3i lo{std::numeric_limits<int>::max(), std::numeric_limits<int>::max(), std::numeric_limits<int>::max()};
  Vec3i hi{-1, -1, -1};

  void addSpan(int x0, int x1, int y, int z, double valueSum) {
    const double len = x1 - x0 + 1;
    const double a = x0, b = x1;
    const double sumX = 0.5 * (a + b) * len;
    // Sum of x^2 over [x0, x1].
    const auto s2 = [](double k) { return k * (k + 1.0) * (2.0 * k + 1.0) / 6.0; };
    const double sumXX = s2(b) - s2(a - 1.0);
    n += len;
    sx += sumX;
    sy += len * y;
    sz += len * z;
    sxx += sumXX;
    syy += len * y * static_cast<double>(y);
    szz += len * z * static_cast<double>(z);
    sxy += sumX * y;
    sxz += sumX * z;
    syz += len * y * static_cast<double>(z);
    value += valueSum;
    lo = {std::min(lo.x, x0), std::min(lo.y, y), std::min(lo.z, z)};
    hi = {std::max(hi.x, x1), std::max(hi.y, y), std::max(hi.z, z)};
  }
};

struct Region {
  std::uint8_t tier = kNone;
  Moments moments;
  std::vector<Span> spans;
  float thicknessMm = -1.f;  // < 0: not measured (budget)
};

// Eigenvectors of a symmetric 3x3 matrix (cyclic Jacobi), as the rows of `axes`, by falling eigenvalue.
void principalAxes(double a[3][3], double axes[3][3]) {
  double v[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int sweep = 0; sweep < 32; ++sweep) {
    const double off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    const double diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
    if (off == 0.0 || off <= 1e-24 * diag) break;
    for (int p = 0; p < 2; ++p) {
      for (int q = p + 1; q < 3; ++q) {
        if (a[p][q] == 0.0) continue;
        const double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::fabs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < 3; ++k) {
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 3; ++k) {
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 3; ++k) {
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
    }
  }
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3, [&](int i, int j) { return a[i][i] > a[j][j]; });
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) axes[r][k] = v[k][order[r]];
  }
}

// The 1-D squared distance transform of Felzenszwalb and Huttenlocher along one line of the box: d[q] =
// min_i w (q - i)^2 + f[i], w the squared spacing.
void distanceLine(float* f, std::ptrdiff_t stride, int n, double w, std::vector<int>& v, std::vector<double>& zb,
                  std::vector<float>& out) {
  v.resize(static_cast<std::size_t>(n));
  zb.resize(static_cast<std::size_t>(n) + 1);
  out.resize(static_cast<std::size_t>(n));
  const auto at = [&](int i) { return static_cast<double>(f[i * stride]); };
  int k = 0;
  v[0] = 0;
  zb[0] = -std::numeric_limits<double>::infinity();
  zb[1] = std::numeric_limits<double>::infinity();
  const auto crossing = [&](int q, int p) {
    return ((at(q) + w * q * static_cast<double>(q)) - (at(p) + w * p * static_cast<double>(p))) / (2.0 * w * (q - p));
  };
  for (int q = 1; q < n; ++q) {
    // zb[0] is minus infinity, so the search stops at the first parabola at the latest.
    double s = crossing(q, v[static_cast<std::size_t>(k)]);
    while (s <= zb[static_cast<std::size_t>(k)]) {
      --k;
      s = crossing(q, v[static_cast<std::size_t>(k)]);
    }
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    zb[static_cast<std::size_t>(k)] = s;
    zb[static_cast<std::size_t>(k) + 1] = std::numeric_limits<double>::infinity();
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (zb[static_cast<std::size_t>(k) + 1] < q) ++k;
    const int p = v[static_cast<std::size_t>(k)];
    out[static_cast<std::size_t>(q)] = static_cast<float>(w * (q - p) * static_cast<double>(q - p) + at(p));
  }
  for (int q = 0; q < n; ++q) f[q * stride] = out[static_cast<std::size_t>(q)];
}

// Squared distances (mm^2) from every voxel of the box to the nearest voxel outside the mask; `f` holds 0 outside
// and 1 inside on entry. The box is padded by a voxel outside on every side, so every line meets the outside.
void squaredDistances(std::vector<float>& f, Vec3i n, Vec3f s) {
  const std::ptrdiff_t nx = n.x, nxy = static_cast<std::ptrdiff_t>(n.x) * n.y;
  // Along x: a forward and a backward sweep of the distance to the nearest outside voxel.
  for (int z = 0; z < n.z; ++z) {
    for (int y = 0; y < n.y; ++y) {
      float* line = f.data() + z * nxy + y * nx;
      float last = -1e30f;
      for (int x = 0; x < n.x; ++x) {
        if (line[x] == 0.f) last = static_cast<float>(x);
        line[x] = line[x] == 0.f ? 0.f : static_cast<float>(x) - last;
      }
      last = 1e30f;
      for (int x = n.x - 1; x >= 0; --x) {
        if (line[x] == 0.f) last = static_cast<float>(x);
        const float d = std::min(line[x], last - static_cast<float>(x)) * s.x;
        line[x] = d * d;
      }
    }
  }
  std::vector<int> v;
  std::vector<double> zb;
  std::vector<float> out;
  const double wy = static_cast<double>(s.y) * s.y, wz = static_cast<double>(s.z) * s.z;
  for (int z = 0; z < n.z; ++z) {
    for (int x = 0; x < n.x; ++x) distanceLine(f.data() + z * nxy + x, nx, n.y, wy, v, zb, out);
  }
  for (int y = 0; y < n.y; ++y) {
    for (int x = 0; x < n.x; ++x) distanceLine(f.data() + y * nx + x, nxy, n.z, wz, v, zb, out);
  }
}

float rawValue(const Volume& volume, std::uint64_t i) {
  switch (volume.type()) {
    case VoxelType::kUint8: return static_cast<float>(volume.voxels<std::uint8_t>()[i]);
    case VoxelType::kUint16: return static_cast<float>(volume.voxels<std::uint16_t>()[i]);
    case VoxelType::kFloat32: return volume.voxels<float>()[i];
  }
  return 0.f;
}

class Search {
 public:
  Search(const Volume& volume, const MaterialCalibration& calibration, const CandidateSettings& settings)
      : volume_(volume), settings_(settings), start_(Clock::now()) {
    result_.bands = candidateBands(calibration);
    edges_ = edgesOf(result_.bands);
    dims_ = volume.dims();
    spacing_ = volume.spacingMm();
    minSpacing_ = minComponent(spacing_);
    voxelMm3_ = static_cast<double>(spacing_.x) * spacing_.y * spacing_.z;
    const double minVolumeCm3 = std::isfinite(settings.minVolumeCm3) ? std::max(0.f, settings.minVolumeCm3) : 0.0;
    minPartVoxels_ = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil(minVolumeCm3 * 1000.0 / voxelMm3_)));
  }

  CandidateSearch run() {
    if (dims_.x > 0 && dims_.y > 0 && dims_.z > 0 && !overBudget() && label()) {
      result_.labelMs = elapsedMs();
      splitAndMeasure();
      rank();
    }
    result_.elapsedMs = elapsedMs();
    return std::move(result_);
  }

 private:
  double elapsedMs() const { return std::chrono::duration<double, std::milli>(Clock::now() - start_).count(); }
  bool pastBudget() const { return !(settings_.budgetMs > 0.0) || elapsedMs() > settings_.budgetMs; }
  bool overBudget() {
    if (pastBudget()) result_.budgetExceeded = true;
    return result_.budgetExceeded;
  }

  // Codes of one z plane of voxels.
  void planeCodes(int z, std::uint8_t* out) const {
    const std::size_t count = static_cast<std::size_t>(dims_.x) * static_cast<std::size_t>(dims_.y);
    const std::uint64_t base = volume_.index(0, 0, z);
    switch (volume_.type()) {
      case VoxelType::kUint8: {
        const std::uint8_t* p = volume_.voxels<std::uint8_t>() + base;
        for (std::size_t i = 0; i < count; ++i) out[i] = lut8_[p[i]];
        break;
      }
      case VoxelType::kUint16: {
        const std::uint16_t* p = volume_.voxels<std::uint16_t>() + base;
        for (std::size_t i = 0; i < count; ++i) out[i] = lut16_[p[i]];
        break;
      }
      case VoxelType::kFloat32: {
        const float* p = volume_.voxels<float>() + base;
        for (std::size_t i = 0; i < count; ++i) out[i] = edges_.code(p[i]);
        break;
      }
    }
  }

  // Union-find over runs: the smaller index is the root, so a run's root never comes after it (relabelling relies on
  // it), and every component's root is its first run whatever order the unions came in.
  static std::uint32_t find(std::vector<std::uint32_t>& parent, std::uint32_t a) {
    while (parent[a] != a) {
      parent[a] = parent[parent[a]];
      a = parent[a];
    }
    return a;
  }
  static void unite(std::vector<std::uint32_t>& parent, std::uint32_t a, std::uint32_t b) {
    a = find(parent, a);
    b = find(parent, b);
    if (a == b) return;
    if (a < b) parent[b] = a;
    else parent[a] = b;
  }

  // Runs of rows a = [a0, a1) and b = [b0, b1) that touch (26-connected, x-overlap widened by one) and share a tier.
  static void connectRows(const std::vector<Run>& runs, std::vector<std::uint32_t>& parent, std::uint32_t a0,
                          std::uint32_t a1, std::uint32_t b0, std::uint32_t b1) {
    while (a0 < a1 && b0 < b1) {
      const Run& a = runs[a0];
      const Run& b = runs[b0];
      if (a.x1 + 1 < b.x0) {
        ++a0;
      } else if (b.x1 + 1 < a.x0) {
        ++b0;
      } else {
        if (a.tier == b.tier) unite(parent, a0, b0);
        if (a.x1 < b.x1) ++a0;
        else ++b0;
      }
    }
  }

  // The runs of the planes [z0, z1), labelled among themselves; the planes beside the slab are read for the rims.
  struct Slab {
    std::vector<Run> runs;
    std::vector<float> values;
    std::vector<std::uint32_t> parent;  // indices within the slab
    std::vector<std::uint32_t> firstRows, lastRows;  // where each row of its first and last plane starts (dy + 1)
  };
  enum class SlabStop : int { kNone = 0, kBudget, kRuns };

  // Classifies the slab's voxels, drops the partial-volume rims of denser items, and labels 26-connected runs of one
  // tier; stops early once `stop` is set (by itself or another slab) at the budget or the run limit.
  void labelSlab(int z0, int z1, Slab& slab, std::atomic<std::int64_t>& totalRuns, std::atomic<int>& stop) const {
    const int dx = dims_.x, dy = dims_.y, dz = dims_.z;
    const std::size_t planeVoxels = static_cast<std::size_t>(dx) * static_cast<std::size_t>(dy);
    // Three planes of codes (z - 1, z, z + 1), a byte a voxel, with 8 bytes of slack for the word-wise skip.
    std::vector<std::uint8_t> planes(3 * planeVoxels + 8, 0);
    const auto plane = [&](int z) { return planes.data() + static_cast<std::size_t>(z % 3) * planeVoxels; };
    std::vector<std::uint32_t> rowStart(static_cast<std::size_t>(dy) + 1), prevRowStart(static_cast<std::size_t>(dy) + 1, 0);
    std::vector<Run>& runs = slab.runs;
    std::vector<std::uint32_t>& parent = slab.parent;
    if (z0 > 0) planeCodes(z0 - 1, plane(z0 - 1));
    planeCodes(z0, plane(z0));
    for (int z = z0; z < z1; ++z) {
      if (stop.load(std::memory_order_relaxed) != 0) return;
      if (pastBudget()) {
        stop.store(static_cast<int>(SlabStop::kBudget));
        return;
      }
      if (z + 1 < dz) planeCodes(z + 1, plane(z + 1));
      const std::uint8_t* here = plane(z);
      const std::uint8_t* below = z > 0 ? plane(z - 1) : nullptr;
      const std::uint8_t* above = z + 1 < dz ? plane(z + 1) : nullptr;
      for (int y = 0; y < dy; ++y) {
        rowStart[static_cast<std::size_t>(y)] = static_cast<std::uint32_t>(runs.size());
        const std::size_t rowOffset = static_cast<std::size_t>(y) * static_cast<std::size_t>(dx);
        const std::uint8_t* c = here + rowOffset;
        const std::uint8_t* cym = y > 0 ? c - dx : nullptr;
        const std::uint8_t* cyp = y + 1 < dy ? c + dx : nullptr;
        const std::uint8_t* czm = below ? below + rowOffset : nullptr;
        const std::uint8_t* czp = above ? above + rowOffset : nullptr;
        const std::uint64_t rowIndex = volume_.index(0, y, z);
        const std::uint32_t row = static_cast<std::uint32_t>(y + static_cast<std::int64_t>(z) * dy);
        std::uint8_t runTier = kNone;
        int runStart = 0;
        double runValue = 0;
        const auto closeRun = [&](int endX) {
          if (runTier != kNone) {
            runs.push_back(Run{row, runStart, endX, runTier});
            slab.values.push_back(static_cast<float>(runValue));
            runTier = kNone;
          }
        };
        const std::int64_t runsBefore = static_cast<std::int64_t>(runs.size());
        const std::int64_t othersRuns = totalRuns.load(std::memory_order_relaxed);
        int x = 0;
        while (x < dx) {
          // Most of a bag is air and clothes: skip eight of them at a time.
          if (x + 8 <= dx) {
            std::uint64_t word;
            std::memcpy(&word, c + x, 8);
            if (word == 0) {
              closeRun(x - 1);
              x += 8;
              continue;
            }
          }
          std::uint8_t code = c[x];
          std::uint8_t tier = kTierOfCode[code];
          if (tier != kNone && code < kTopCode) {
            // A voxel beside a denser one (above its band) is that item's partial-volume rim: not an item of its own
            // tier. Within metal it joins the denser metal's tier; below metal it is dropped.
            std::uint8_t m = 0;
            if (x > 0) m = std::max(m, c[x - 1]);
            if (x + 1 < dx) m = std::max(m, c[x + 1]);
            if (cym) m = std::max(m, cym[x]);
            if (cyp) m = std::max(m, cyp[x]);
            if (czm) m = std::max(m, czm[x]);
            if (czp) m = std::max(m, czp[x]);
            if (m > code) tier = code >= kFirstMetalCode ? kTierOfCode[m] : static_cast<std::uint8_t>(kNone);
          }
          if (tier != runTier) {
            closeRun(x - 1);
            if (tier != kNone) {
              // Every slab's runs count against one limit: all of theirs at this row's start, and this row's.
              if (othersRuns + static_cast<std::int64_t>(runs.size()) - runsBefore >= CandidateSettings::kMaxRuns) {
                stop.store(static_cast<int>(SlabStop::kRuns));
                return;
              }
              runTier = tier;
              runStart = x;
              runValue = 0;
            }
          }
          if (tier != kNone) runValue += rawValue(volume_, rowIndex + static_cast<std::uint64_t>(x));
          ++x;
        }
        closeRun(dx - 1);
        const std::uint32_t end = static_cast<std::uint32_t>(runs.size());
        totalRuns.fetch_add(static_cast<std::int64_t>(end) - runsBefore, std::memory_order_relaxed);
        const std::uint32_t begin = rowStart[static_cast<std::size_t>(y)];
        for (std::uint32_t i = static_cast<std::uint32_t>(parent.size()); i < end; ++i) parent.push_back(i);
        if (begin == end) continue;
        if (y > 0) connectRows(runs, parent, begin, end, rowStart[static_cast<std::size_t>(y) - 1], begin);
        if (z > z0) {
          for (int ny = std::max(0, y - 1); ny <= std::min(dy - 1, y + 1); ++ny) {
            connectRows(runs, parent, begin, end, prevRowStart[static_cast<std::size_t>(ny)],
                        prevRowStart[static_cast<std::size_t>(ny) + 1]);
          }
        }
      }
      rowStart[static_cast<std::size_t>(dy)] = static_cast<std::uint32_t>(runs.size());
      if (z == z0) slab.firstRows = rowStart;
      std::swap(rowStart, prevRowStart);
    }
    slab.lastRows = prevRowStart;
  }

  // Labels the whole volume in slabs of planes, one a worker, then joins the slabs where they meet: the same runs
  // and regions, in the same order, for any number of slabs. False when the budget or the run limit stopped it.
  bool label() {
    if (volume_.type() == VoxelType::kUint8) {
      lut8_.resize(256);
      for (int i = 0; i < 256; ++i) lut8_[static_cast<std::size_t>(i)] = edges_.code(static_cast<float>(i));
    } else if (volume_.type() == VoxelType::kUint16) {
      lut16_.resize(65536);
      for (int i = 0; i < 65536; ++i) lut16_[static_cast<std::size_t>(i)] = edges_.code(static_cast<float>(i));
    }
    const int dy = dims_.y, dz = dims_.z;
    const std::int64_t voxels = static_cast<std::int64_t>(dims_.x) * dy * dz;
    const int wanted = passThreads(settings_.threads, dz, voxels, kVoxelsPerPassWorker);
    std::vector<Slab> slabs(static_cast<std::size_t>(wanted));
    std::vector<std::pair<int, int>> planesOf(static_cast<std::size_t>(wanted), {0, 0});
    std::atomic<std::int64_t> totalRuns{0};
    std::atomic<int> stop{0};
    runWorkers(wanted, [&](int worker, int workers) {
      const auto [z0, z1] = rangeOf(dz, workers, worker);
      planesOf[static_cast<std::size_t>(worker)] = {static_cast<int>(z0), static_cast<int>(z1)};
      if (z1 > z0) labelSlab(static_cast<int>(z0), static_cast<int>(z1), slabs[static_cast<std::size_t>(worker)], totalRuns, stop);
    });
    if (stop.load() == static_cast<int>(SlabStop::kRuns)) result_.runsLimited = true;
    if (stop.load() != 0 || overBudget()) {
      if (!result_.runsLimited) result_.budgetExceeded = true;
      return false;
    }
    // The slabs' runs in order; each slab's indices move by the runs before it.
    std::vector<std::uint32_t> offset(slabs.size() + 1, 0);
    for (std::size_t k = 0; k < slabs.size(); ++k) offset[k + 1] = offset[k] + static_cast<std::uint32_t>(slabs[k].runs.size());
    runs_.reserve(offset.back());
    runValues_.reserve(offset.back());
    parent_.reserve(offset.back());
    for (std::size_t k = 0; k < slabs.size(); ++k) {
      Slab& slab = slabs[k];
      runs_.insert(runs_.end(), slab.runs.begin(), slab.runs.end());
      runValues_.insert(runValues_.end(), slab.values.begin(), slab.values.end());
      for (const std::uint32_t p : slab.parent) parent_.push_back(p + offset[k]);
      slab.runs = {};
      slab.values = {};
      slab.parent = {};
    }
    // Where two slabs meet, the first plane of the later one touches the last plane of the one before.
    for (std::size_t k = 1; k < slabs.size(); ++k) {
      const Slab &before = slabs[k - 1], &after = slabs[k];
      if (planesOf[k].second <= planesOf[k].first || before.lastRows.empty() || after.firstRows.empty()) continue;
      for (int y = 0; y < dy; ++y) {
        const std::uint32_t a0 = after.firstRows[static_cast<std::size_t>(y)] + offset[k];
        const std::uint32_t a1 = after.firstRows[static_cast<std::size_t>(y) + 1] + offset[k];
        if (a0 == a1) continue;
        for (int ny = std::max(0, y - 1); ny <= std::min(dy - 1, y + 1); ++ny) {
          connectRows(runs_, parent_, a0, a1, before.lastRows[static_cast<std::size_t>(ny)] + offset[k - 1],
                      before.lastRows[static_cast<std::size_t>(ny) + 1] + offset[k - 1]);
        }
      }
    }

    // Every run points at its root, which comes before it; then, in order, parent_ becomes each run's region.
    for (std::uint32_t i = 0; i < parent_.size(); ++i) parent_[i] = find(parent_, i);
    std::vector<Moments> moments;
    std::vector<std::uint8_t> tiers;
    for (std::uint32_t i = 0; i < parent_.size(); ++i) {
      const std::uint32_t root = parent_[i];
      if (root == i) {
        parent_[i] = static_cast<std::uint32_t>(moments.size());
        moments.emplace_back();
        tiers.push_back(runs_[i].tier);
      } else {
        parent_[i] = parent_[root];
      }
    }
    for (std::size_t i = 0; i < runs_.size(); ++i) {
      const Run& r = runs_[i];
      moments[parent_[i]].addSpan(r.x0, r.x1, static_cast<int>(r.row % static_cast<std::uint32_t>(dy)),
                                  static_cast<int>(r.row / static_cast<std::uint32_t>(dy)), runValues_[i]);
    }
    // Regions too small to be an item or a wire are noise; the rest gather their runs.
    std::vector<std::int32_t> kept(moments.size(), -1);
    for (std::size_t r = 0; r < moments.size(); ++r) {
      const Moments& m = moments[r];
      const Vec3f boxMm = Vec3f{static_cast<float>(m.hi.x - m.lo.x + 1), static_cast<float>(m.hi.y - m.lo.y + 1),
                                static_cast<float>(m.hi.z - m.lo.z + 1)} * spacing_;
      const bool strand = isMetal(tiers[r]) && m.n >= static_cast<double>(CandidateSettings::kMinWireVoxels) &&
                          length(boxMm) >= CandidateSettings::kWireMinLengthMm;
      if (m.n >= static_cast<double>(minPartVoxels_) || strand) {
        kept[r] = static_cast<std::int32_t>(regions_.size());
        Region region;
        region.tier = tiers[r];
        region.moments = moments[r];
        regions_.push_back(std::move(region));
      }
    }
    for (std::size_t i = 0; i < runs_.size(); ++i) {
      const std::int32_t k = kept[parent_[i]];
      if (k < 0) continue;
      const Run& r = runs_[i];
      regions_[static_cast<std::size_t>(k)].spans.push_back(
          Span{r.x0, r.x1, static_cast<int>(r.row % static_cast<std::uint32_t>(dy)), static_cast<int>(r.row / static_cast<std::uint32_t>(dy))});
    }
    runs_ = {};
    runValues_ = {};
    parent_ = {};
    return true;
  }

  // The region's box, padded by one voxel on every side.
  struct Box {
    Vec3i origin, size;
    std::int64_t voxels() const { return static_cast<std::int64_t>(size.x) * size.y * size.z; }
    std::int64_t at(int x, int y, int z) const {
      return (static_cast<std::int64_t>(z - origin.z) * size.y + (y - origin.y)) * size.x + (x - origin.x);
    }
  };

  static bool isMetal(std::uint8_t tier) { return tier >= kLightMetal; }

  bool wireLike(std::uint8_t tier, double voxels, float lengthMm, float thicknessMm) const {
    if (!isMetal(tier) || voxels < static_cast<double>(CandidateSettings::kMinWireVoxels)) return false;
    const double volumeMm3 = voxels * voxelMm3_;
    return thicknessMm <= CandidateSettings::kWireMaxThicknessMm && lengthMm >= CandidateSettings::kWireMinLengthMm &&
           volumeMm3 / std::max(lengthMm, 1e-6f) <= CandidateSettings::kWireMaxSectionMm2;
  }

  // The region's extents (mm, longest first) along the principal axes of its second moments: the span of its voxels'
  // projections on each axis, plus a voxel's own projected size. A box's edges, a disc's diameter and thickness.
  std::array<float, 3> extents(const Moments& m, const std::vector<Span>& spans) const {
    const double n = std::max(m.n, 1.0);
    const double mx = m.sx / n, my = m.sy / n, mz = m.sz / n;
    const double s[3] = {spacing_.x, spacing_.y, spacing_.z};
    double c[3][3];
    c[0][0] = (m.sxx / n - mx * mx) * s[0] * s[0];
    c[1][1] = (m.syy / n - my * my) * s[1] * s[1];
    c[2][2] = (m.szz / n - mz * mz) * s[2] * s[2];
    c[0][1] = c[1][0] = (m.sxy / n - mx * my) * s[0] * s[1];
    c[0][2] = c[2][0] = (m.sxz / n - mx * mz) * s[0] * s[2];
    c[1][2] = c[2][1] = (m.syz / n - my * mz) * s[1] * s[2];
    double axes[3][3];
    principalAxes(c, axes);
    std::array<float, 3> out{};
    for (int k = 0; k < 3; ++k) {
      const double* u = axes[k];
      double lo = std::numeric_limits<double>::infinity(), hi = -lo;
      for (const Span& sp : spans) {
        const double yz = (sp.y + 0.5) * s[1] * u[1] + (sp.z + 0.5) * s[2] * u[2];
        const double p0 = (sp.x0 + 0.5) * s[0] * u[0] + yz, p1 = (sp.x1 + 0.5) * s[0] * u[0] + yz;
        lo = std::min(lo, std::min(p0, p1));
        hi = std::max(hi, std::max(p0, p1));
      }
      const double own = std::fabs(u[0]) * s[0] + std::fabs(u[1]) * s[1] + std::fabs(u[2]) * s[2];
      out[static_cast<std::size_t>(k)] = spans.empty() ? 0.f : finite(hi - lo + own);
    }
    std::sort(out.begin(), out.end(), std::greater<>());
    return out;
  }

  float thicknessOf(float maxSquaredMm, float voxelMm) const {
    return std::max(2.f * std::sqrt(maxSquaredMm) - 0.5f * voxelMm, 0.5f * voxelMm);
  }

  // Thickness by the distance transform of the region's box; where the box is small enough, also the neck split.
  // Appends the parts to `out` (the region itself when it is not split).
  void splitRegion(Region region, std::vector<Region>& out) const {
    Box box;
    box.origin = Vec3i{region.moments.lo.x - 1, region.moments.lo.y - 1, region.moments.lo.z - 1};
    box.size = Vec3i{region.moments.hi.x - region.moments.lo.x + 3, region.moments.hi.y - region.moments.lo.y + 3,
                     region.moments.hi.z - region.moments.lo.z + 3};
    if (box.voxels() > CandidateSettings::kMaxSplitBoxVoxels) {
      region.thicknessMm = sampledThickness(region, box);
      out.push_back(std::move(region));
      return;
    }
    std::vector<float> f(static_cast<std::size_t>(box.voxels()), 0.f);
    for (const Span& sp : region.spans) {
      const std::int64_t i = box.at(sp.x0, sp.y, sp.z);
      std::fill(f.begin() + i, f.begin() + i + (sp.x1 - sp.x0 + 1), 1.f);
    }
    squaredDistances(f, box.size, spacing_);
    float regionMaxSquared = 0.f;
    for (const float v : f) regionMaxSquared = std::max(regionMaxSquared, v);
    region.thicknessMm = thicknessOf(regionMaxSquared, minSpacing_);

    // -1 inside without a part yet, 0 outside, parts from 1. The padding is outside, so every neighbour of an inside
    // voxel lies within the box.
    std::vector<std::int32_t> part(f.size(), 0);
    for (std::size_t i = 0; i < f.size(); ++i) {
      if (f[i] > 0.f) part[i] = -1;
    }
    const std::int64_t sx = box.size.x, sxy = static_cast<std::int64_t>(box.size.x) * box.size.y;
    std::int64_t offsets[26];
    {
      int k = 0;
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx)
            if (dx || dy || dz) offsets[k++] = dz * sxy + dy * sx + dx;
    }
    std::vector<std::int64_t> queue;
    const auto flood = [&](std::int64_t seed, std::int32_t label, auto accept) {
      queue.clear();
      queue.push_back(seed);
      part[static_cast<std::size_t>(seed)] = label;
      for (std::size_t q = 0; q < queue.size(); ++q) {
        for (const std::int64_t o : offsets) {
          const std::int64_t j = queue[q] + o;
          if (part[static_cast<std::size_t>(j)] == -1 && accept(j)) {
            part[static_cast<std::size_t>(j)] = label;
            queue.push_back(j);
          }
        }
      }
    };
    // Every unassigned voxel joins the part it touches, breadth first from every part at once; `steps` bounds it.
    const auto grow = [&](int steps) {
      std::vector<std::int64_t> frontier, next;
      for (std::size_t i = 0; i < part.size(); ++i) {
        if (part[i] > 0) frontier.push_back(static_cast<std::int64_t>(i));
      }
      for (int step = 0; step < steps && !frontier.empty(); ++step) {
        next.clear();
        for (const std::int64_t i : frontier) {
          for (const std::int64_t o : offsets) {
            const std::int64_t j = i + o;
            if (part[static_cast<std::size_t>(j)] == -1) {
              part[static_cast<std::size_t>(j)] = part[static_cast<std::size_t>(i)];
              next.push_back(j);
            }
          }
        }
        std::swap(frontier, next);
      }
    };

    // Cores: what is left after eroding by the neck; each connected core is a part, regrown by the depth the erosion
    // took (two 26-neighbour steps).
    const float neck = CandidateSettings::kNeckVoxels * minSpacing_;
    const float neckSquared = neck * neck;
    std::int32_t parts = 0;
    for (std::size_t i = 0; i < f.size(); ++i) {
      if (part[i] == -1 && f[i] > neckSquared) {
        flood(static_cast<std::int64_t>(i), ++parts, [&](std::int64_t j) { return f[static_cast<std::size_t>(j)] > neckSquared; });
      }
    }
    if (parts == 0) {
      out.push_back(std::move(region));
      return;
    }
    grow(2);
    // What the regrown cores miss is thin (a wire, a blade on a handle, a rim): each connected rest is a part too.
    for (std::size_t i = 0; i < f.size(); ++i) {
      if (part[i] == -1) flood(static_cast<std::int64_t>(i), ++parts, [](std::int64_t) { return true; });
    }
    // Parts that share more than a neck are one item (a pipe's wall cut into arcs where its voxels run thin, a plate
    // cut where it is one voxel thinner): merged when their common face is at least kNeckContactShare of the smaller
    // one's mean cross-section (voxels over length in voxels). A metal strand (a wire) touching an item at its end
    // stays apart; one lying along it, its face more than kStrandContactSections of its sections, is part of it.
    // Parts smaller than an item and not strands wait for the next step.
    std::vector<std::int32_t> pieceOf;
    const std::vector<Region> before = collectPieces(region.tier, box, part, f, &pieceOf);
    std::vector<double> section(static_cast<std::size_t>(parts) + 1, 0.0);
    std::vector<bool> strand(static_cast<std::size_t>(parts) + 1, false);
    for (std::int32_t p = 1; p <= parts; ++p) {
      const std::int32_t k = p < static_cast<std::int32_t>(pieceOf.size()) ? pieceOf[static_cast<std::size_t>(p)] : -1;
      if (k < 0) continue;
      const Region& piece = before[static_cast<std::size_t>(k)];
      const float lengthMm = extents(piece.moments, piece.spans)[0];
      strand[static_cast<std::size_t>(p)] = wireLike(piece.tier, piece.moments.n, lengthMm, piece.thicknessMm);
      if (piece.moments.n < static_cast<double>(minPartVoxels_) && !strand[static_cast<std::size_t>(p)]) continue;
      section[static_cast<std::size_t>(p)] = piece.moments.n / std::max(1.0, static_cast<double>(lengthMm / minSpacing_));
    }
    std::vector<std::int32_t> merged(static_cast<std::size_t>(parts) + 1);
    for (std::size_t p = 0; p < merged.size(); ++p) merged[p] = static_cast<std::int32_t>(p);
    const auto root = [&](std::int32_t p) {
      while (merged[static_cast<std::size_t>(p)] != p) p = merged[static_cast<std::size_t>(p)];
      return p;
    };
    {
      std::vector<std::uint64_t> contacts;
      const std::int64_t forward[3] = {1, sx, sxy};
      for (std::size_t i = 0; i < part.size(); ++i) {
        const std::int32_t a = part[i];
        if (a <= 0 || section[static_cast<std::size_t>(a)] <= 0.0) continue;
        for (const std::int64_t o : forward) {
          const std::int32_t b = part[i + static_cast<std::size_t>(o)];
          if (b <= 0 || b == a || section[static_cast<std::size_t>(b)] <= 0.0) continue;
          contacts.push_back((static_cast<std::uint64_t>(std::min(a, b)) << 32) | static_cast<std::uint32_t>(std::max(a, b)));
        }
      }
      std::sort(contacts.begin(), contacts.end());
      for (std::size_t i = 0; i < contacts.size();) {
        std::size_t j = i;
        while (j < contacts.size() && contacts[j] == contacts[i]) ++j;
        const auto a = static_cast<std::int32_t>(contacts[i] >> 32);
        const auto b = static_cast<std::int32_t>(contacts[i] & 0xffffffffu);
        const auto sa = static_cast<std::size_t>(a), sb = static_cast<std::size_t>(b);
        double needed = CandidateSettings::kNeckContactShare * std::min(section[sa], section[sb]);
        if (strand[sa] || strand[sb]) {
          needed = CandidateSettings::kStrandContactSections *
                   std::min(strand[sa] ? section[sa] : section[sb], strand[sb] ? section[sb] : section[sa]);
        }
        if (static_cast<double>(j - i) >= needed) {
          const std::int32_t ra = root(a), rb = root(b);
          if (ra != rb) merged[static_cast<std::size_t>(std::max(ra, rb))] = std::min(ra, rb);
        }
        i = j;
      }
    }
    for (std::int32_t& p : part) {
      if (p > 0) p = root(p);
    }
    // Parts smaller than an item go back to the part they touch, unless they are metal strands (wires).
    std::vector<Region> pieces = collectPieces(region.tier, box, part, f);
    bool absorbed = false;
    for (const Region& piece : pieces) {
      if (piece.moments.n >= static_cast<double>(minPartVoxels_)) continue;
      if (wireLike(piece.tier, piece.moments.n, extents(piece.moments, piece.spans)[0], piece.thicknessMm)) continue;
      for (const Span& sp : piece.spans) {
        const std::int64_t i = box.at(sp.x0, sp.y, sp.z);
        std::fill(part.begin() + i, part.begin() + i + (sp.x1 - sp.x0 + 1), -1);
      }
      absorbed = true;
    }
    if (absorbed) {
      grow(std::numeric_limits<int>::max());
      pieces = collectPieces(region.tier, box, part, f);
    }
    if (pieces.size() <= 1) {
      out.push_back(std::move(region));
      return;
    }
    for (Region& piece : pieces) out.push_back(std::move(piece));
  }

  // The parts of a split box as regions of their own (spans, moments, values, thickness), in the order their first
  // voxels come; `pieceOf`, when given, maps each part label to its piece (-1: none). Voxels without a part stay out.
  std::vector<Region> collectPieces(std::uint8_t tier, const Box& box, const std::vector<std::int32_t>& part,
                                    const std::vector<float>& f, std::vector<std::int32_t>* pieceOf = nullptr) const {
    std::vector<std::int32_t> local;
    std::vector<std::int32_t>& compact = pieceOf ? *pieceOf : local;
    compact.clear();
    std::vector<Region> pieces;
    std::vector<float> maxSquared;
    for (int z = box.origin.z + 1; z < box.origin.z + box.size.z - 1; ++z) {
      for (int y = box.origin.y + 1; y < box.origin.y + box.size.y - 1; ++y) {
        const std::int64_t rowAt = box.at(box.origin.x, y, z);
        const std::uint64_t voxelRow = volume_.index(0, y, z);
        int runPart = -1, runStart = 0;
        double runValue = 0;
        const auto close = [&](int endX) {
          if (runPart >= 0) {
            Region& piece = pieces[static_cast<std::size_t>(runPart)];
            piece.spans.push_back(Span{runStart, endX, y, z});
            piece.moments.addSpan(runStart, endX, y, z, runValue);
          }
          runPart = -1;
        };
        for (int bx = 0; bx < box.size.x; ++bx) {
          const std::size_t i = static_cast<std::size_t>(rowAt + bx);
          const int x = box.origin.x + bx;
          int p = -1;
          if (part[i] > 0) {
            if (compact.size() <= static_cast<std::size_t>(part[i])) compact.resize(static_cast<std::size_t>(part[i]) + 1, -1);
            std::int32_t& c = compact[static_cast<std::size_t>(part[i])];
            if (c < 0) {
              c = static_cast<std::int32_t>(pieces.size());
              pieces.emplace_back();
              pieces.back().tier = tier;
              maxSquared.push_back(0.f);
            }
            p = c;
          }
          if (p != runPart) {
            close(x - 1);
            if (p >= 0) {
              runPart = p;
              runStart = x;
              runValue = 0;
            }
          }
          if (p >= 0) {
            runValue += rawValue(volume_, voxelRow + static_cast<std::uint64_t>(x));
            maxSquared[static_cast<std::size_t>(p)] = std::max(maxSquared[static_cast<std::size_t>(p)], f[i]);
          }
        }
        close(box.origin.x + box.size.x - 1);
      }
    }
    for (std::size_t p = 0; p < pieces.size(); ++p) pieces[p].thicknessMm = thicknessOf(maxSquared[p], minSpacing_);
    return pieces;
  }

  // The thickness of a region whose box is too large to split: the distance transform of every k-th voxel.
  float sampledThickness(const Region& region, const Box& full) const {
    const double ratio = static_cast<double>(full.voxels()) / static_cast<double>(CandidateSettings::kMaxSplitBoxVoxels);
    const int k = std::max(2, static_cast<int>(std::ceil(std::cbrt(ratio))));
    const Vec3i lo = region.moments.lo;
    const Vec3i n{(region.moments.hi.x - lo.x) / k + 3, (region.moments.hi.y - lo.y) / k + 3, (region.moments.hi.z - lo.z) / k + 3};
    std::vector<float> f(static_cast<std::size_t>(n.x) * static_cast<std::size_t>(n.y) * static_cast<std::size_t>(n.z), 0.f);
    for (const Span& s : region.spans) {
      if ((s.y - lo.y) % k != 0 || (s.z - lo.z) % k != 0) continue;
      const int sy = (s.y - lo.y) / k + 1, sz = (s.z - lo.z) / k + 1;
      const int first = (s.x0 - lo.x + k - 1) / k;
      for (int i = first; lo.x + i * k <= s.x1; ++i) {
        f[(static_cast<std::size_t>(sz) * static_cast<std::size_t>(n.y) + static_cast<std::size_t>(sy)) * static_cast<std::size_t>(n.x) +
          static_cast<std::size_t>(i + 1)] = 1.f;
      }
    }
    const Vec3f s = spacing_ * static_cast<float>(k);
    squaredDistances(f, n, s);
    float maxSquared = 0.f;
    for (const float v : f) maxSquared = std::max(maxSquared, v);
    return thicknessOf(maxSquared, minComponent(s));
  }

  // Largest regions first, so that a search stopped at the budget has measured the items that matter most. The
  // regions are independent: workers take the next one in that order, and their parts join in it, so the result is
  // the same for any number of workers (but for where a budget stops it).
  void splitAndMeasure() {
    std::vector<std::size_t> order(regions_.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return regions_[a].moments.n > regions_[b].moments.n; });
    std::int64_t voxels = 0;
    for (const Region& r : regions_) voxels += static_cast<std::int64_t>(r.moments.n);
    std::vector<std::vector<Region>> parts(order.size());
    std::atomic<std::size_t> next{0};
    std::atomic<bool> stopped{false};
    const int workers = passThreads(settings_.threads, static_cast<std::int64_t>(order.size()), voxels,
                                    CandidateSettings::kVoxelsPerWorker);
    runWorkers(workers, [&](int, int) {
      for (std::size_t k = next.fetch_add(1); k < order.size(); k = next.fetch_add(1)) {
        if (pastBudget()) {
          stopped.store(true);
          return;
        }
        splitRegion(std::move(regions_[order[k]]), parts[k]);
      }
    });
    if (stopped.load()) result_.budgetExceeded = true;
    for (std::vector<Region>& p : parts) {
      for (Region& r : p) measured_.push_back(std::move(r));
    }
    regions_ = {};
  }

  struct Measured {
    const Region* region;
    Candidate candidate;
  };

  CandidateFeatures features(const Region& r, Vec3f& centerMm) const {
    const Moments& m = r.moments;
    CandidateFeatures f;
    f.voxels = static_cast<std::int64_t>(m.n);
    const double volumeMm3 = m.n * voxelMm3_;
    f.volumeCm3 = finite(volumeMm3 / 1000.0);
    f.massG = finite(volumeMm3 / 1000.0 * materialInfo(massMaterialOfTier(r.tier)).densityGPerCm3);
    const auto e = extents(m, r.spans);
    f.extentMm = Vec3f{e[0], e[1], e[2]};
    f.lengthMm = e[0];
    f.elongation = e[0] / e[1];
    f.flatness = e[1] / e[2];
    f.thicknessMm = r.thicknessMm >= 0.f ? std::min(r.thicknessMm, e[0]) : e[2];
    const double slabMm3 = static_cast<double>(e[0]) * e[1] * f.thicknessMm;
    f.solidity = slabMm3 > 0.0 ? finite(std::min(1.0, volumeMm3 / slabMm3)) : 0.f;
    f.meanValue = finite(m.value / std::max(m.n, 1.0));
    centerMm = Vec3f{static_cast<float>((m.sx / m.n + 0.5) * spacing_.x), static_cast<float>((m.sy / m.n + 0.5) * spacing_.y),
                     static_cast<float>((m.sz / m.n + 0.5) * spacing_.z)};
    f.wireLike = wireLike(r.tier, m.n, f.lengthMm, f.thicknessMm);
    const bool batteryValue = result_.bands.batteryBand ? r.tier == kBatteryMetal : isMetal(r.tier);
    f.batteryLike = batteryValue && f.volumeCm3 >= CandidateSettings::kBatteryMinCm3 &&
                    f.volumeCm3 <= CandidateSettings::kBatteryMaxCm3 &&
                    f.thicknessMm >= CandidateSettings::kBatteryMinThicknessMm &&
                    f.elongation <= CandidateSettings::kBatteryMaxElongation;
    return f;
  }

  static float finite(double v) {
    if (std::isnan(v)) return 0.f;
    return static_cast<float>(std::clamp(v, -static_cast<double>(std::numeric_limits<float>::max()),
                                         static_cast<double>(std::numeric_limits<float>::max())));
  }

  Vec3f voxelLo(int x, int y, int z) const {
    return Vec3f{static_cast<float>(x) * spacing_.x, static_cast<float>(y) * spacing_.y, static_cast<float>(z) * spacing_.z};
  }

  // Whether some voxel of `a` lies within `reachMm` of b's box (the box of each of a's spans against it).
  bool near(const Measured& a, const Measured& b, float reachMm) const {
    const Vec3f lo = b.candidate.boundsMinMm - Vec3f{reachMm, reachMm, reachMm};
    const Vec3f hi = b.candidate.boundsMaxMm + Vec3f{reachMm, reachMm, reachMm};
    const auto overlap = [&](Vec3f l, Vec3f h) {
      return l.x <= hi.x && h.x >= lo.x && l.y <= hi.y && h.y >= lo.y && l.z <= hi.z && h.z >= lo.z;
    };
    if (!overlap(a.candidate.boundsMinMm, a.candidate.boundsMaxMm)) return false;
    for (const Span& s : a.region->spans) {
      if (overlap(voxelLo(s.x0, s.y, s.z), voxelLo(s.x1 + 1, s.y + 1, s.z + 1))) return true;
    }
    return false;
  }
  bool nearEither(const Measured& a, const Measured& b, float reachMm) const {
    return a.region->spans.size() <= b.region->spans.size() ? near(a, b, reachMm) : near(b, a, reachMm);
  }

  // A flat item filling less of its box than this is said to be pointed (a star fills 0.15 to 0.4, a disc 0.79).
  static constexpr float kPointedSolidity = 0.5f;

  std::string why(const Candidate& c, std::uint8_t tier) const {
    const CandidateFeatures& f = c.features;
    const char* what = "metal";
    switch (tier) {
      case kLiquidTier: what = "liquid"; break;
      case kOrganicTier: what = "dense organic"; break;
      case kCeramicTier: what = "ceramic or glass"; break;
      case kLightMetal: what = "light metal"; break;
      case kBatteryMetal: what = "metal of a battery's density"; break;
      default: what = "dense metal"; break;
    }
    char text[320];
    std::snprintf(text, sizeof text, "%s, %.0f mm long, %.1f mm thick, %.0f g%s%s%s%s%s", what, static_cast<double>(f.lengthMm),
                  static_cast<double>(f.thicknessMm), static_cast<double>(f.massG),
                  f.elongation >= 3.f ? ", elongated" : "", f.flatness >= 3.f ? ", flat" : "",
                  f.flatness >= 3.f && f.solidity < kPointedSolidity ? ", pointed" : "",
                  f.batteryLike ? ", battery-like" : "", f.wiresAndPower ? ", wires and a power source together" : "");
    return text;
  }

  void rank() {
    std::vector<Measured> all;
    all.reserve(measured_.size());
    for (const Region& r : measured_) {
      if (r.moments.n <= 0) continue;
      Measured m{&r, {}};
      Candidate& c = m.candidate;
      c.materialClass = classOfTier(r.tier);
      c.features = features(r, c.centerMm);
      c.boundsMinMm = voxelLo(r.moments.lo.x, r.moments.lo.y, r.moments.lo.z);
      c.boundsMaxMm = voxelLo(r.moments.hi.x + 1, r.moments.hi.y + 1, r.moments.hi.z + 1);
      all.push_back(std::move(m));
    }
    // Wires and power: a battery-like region with a wire within reach, that wire, and whatever lies within reach of
    // either of them.
    const float reach = CandidateSettings::kWireReachMm;
    for (std::size_t b = 0; b < all.size(); ++b) {
      if (!all[b].candidate.features.batteryLike) continue;
      std::vector<std::size_t> wires;
      for (std::size_t w = 0; w < all.size(); ++w) {
        if (w != b && all[w].candidate.features.wireLike && nearEither(all[w], all[b], reach)) wires.push_back(w);
      }
      if (wires.empty()) continue;
      for (std::size_t r = 0; r < all.size(); ++r) {
        bool flagged = r == b || nearEither(all[r], all[b], reach);
        for (std::size_t k = 0; k < wires.size() && !flagged; ++k) flagged = r == wires[k] || nearEither(all[r], all[wires[k]], reach);
        if (flagged) all[r].candidate.features.wiresAndPower = true;
      }
    }
    const double minVolumeCm3 = std::isfinite(settings_.minVolumeCm3) ? std::max(0.f, settings_.minVolumeCm3) : 0.0;
    std::vector<Measured*> listed;
    for (Measured& m : all) {
      if (m.candidate.features.volumeCm3 < minVolumeCm3 || m.region->moments.n < static_cast<double>(minPartVoxels_)) continue;
      m.candidate.score = candidateScore(settings_.weights, m.candidate.materialClass, m.candidate.features);
      listed.push_back(&m);
    }
    std::sort(listed.begin(), listed.end(), [](const Measured* a, const Measured* b) {
      const Candidate& x = a->candidate;
      const Candidate& y = b->candidate;
      if (x.score != y.score) return x.score > y.score;
      if (x.features.voxels != y.features.voxels) return x.features.voxels > y.features.voxels;
      if (x.centerMm.z != y.centerMm.z) return x.centerMm.z < y.centerMm.z;
      if (x.centerMm.y != y.centerMm.y) return x.centerMm.y < y.centerMm.y;
      return x.centerMm.x < y.centerMm.x;
    });
    const std::size_t limit = static_cast<std::size_t>(std::max(0, settings_.maxCandidates));
    if (listed.size() > limit) listed.resize(limit);
    for (std::size_t i = 0; i < listed.size(); ++i) {
      Candidate c = listed[i]->candidate;
      const Region& r = *listed[i]->region;
      c.id = static_cast<int>(i) + 1;
      for (int k = 0; k < 8; ++k) {
        c.outlineMm[static_cast<std::size_t>(k)] = Vec3f{(k & 1) ? c.boundsMaxMm.x : c.boundsMinMm.x,
                                                         (k & 2) ? c.boundsMaxMm.y : c.boundsMinMm.y,
                                                         (k & 4) ? c.boundsMaxMm.z : c.boundsMinMm.z};
      }
      // The anchor: the region's voxel nearest the centroid; the radius: the farthest corner of its voxels.
      const Vec3f centerVoxel = c.centerMm / spacing_ - Vec3f{0.5f, 0.5f, 0.5f};
      float best = kInf, radiusSquared = 0.f;
      for (const Span& s : r.spans) {
        const int x = std::clamp(static_cast<int>(std::lround(centerVoxel.x)), s.x0, s.x1);
        const Vec3f p{(static_cast<float>(x) + 0.5f) * spacing_.x, (static_cast<float>(s.y) + 0.5f) * spacing_.y,
                      (static_cast<float>(s.z) + 0.5f) * spacing_.z};
        const Vec3f d = p - c.centerMm;
        if (dot(d, d) < best) {
          best = dot(d, d);
          c.anchorMm = p;
        }
        for (int k = 0; k < 8; ++k) {
          const Vec3f corner = voxelLo((k & 1) ? s.x1 + 1 : s.x0, (k & 2) ? s.y + 1 : s.y, (k & 4) ? s.z + 1 : s.z) - c.centerMm;
          radiusSquared = std::max(radiusSquared, dot(corner, corner));
        }
      }
      c.radiusMm = std::sqrt(radiusSquared);
      c.why = why(c, r.tier);
      result_.candidates.push_back(std::move(c));
    }
  }

  const Volume& volume_;
  const CandidateSettings& settings_;
  Clock::time_point start_;
  CandidateSearch result_;
  Edges edges_{};
  Vec3i dims_{};
  Vec3f spacing_{};
  float minSpacing_ = 1.f;
  double voxelMm3_ = 1.0;
  std::int64_t minPartVoxels_ = 1;
  std::vector<std::uint8_t> lut8_, lut16_;
  std::vector<Run> runs_;
  std::vector<float> runValues_;
  std::vector<std::uint32_t> parent_;
  std::vector<Region> regions_;
  std::vector<Region> measured_;
};

}  // namespace

CandidateSearch findCandidates(const Volume& volume, const MaterialCalibration& calibration,
                               const CandidateSettings& settings) {
  return Search(volume, calibration, settings).run();
}

}  // namespace unveil

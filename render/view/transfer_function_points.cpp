// Transfer-function presets and baking.
#include "render/view/transfer_function_points.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace unveil {

const std::vector<std::string>& transferFunctionPresetNames() {
  static const std::vector<std::string> names{"baggage", "ct-bone", "grayscale"};
  return names;
}

namespace {
TransferFunctionPoint pt(float v, float r, float g, float b, float a) { return {v, Vec4f{r, g, b, a}}; }

std::vector<TransferFunctionPoint> presetPoints(std::string_view name) {
  if (name == "baggage") {
    // The screening palette by density: organic orange, inorganic green, metal blue. Air and the lightest
    // fabric stay clear so that the contents show through the clutter.
    return {pt(0.00f, 0, 0, 0, 0), pt(0.08f, 0, 0, 0, 0), pt(0.12f, 0.95f, 0.55f, 0.15f, 0.010f),
            pt(0.30f, 1.00f, 0.60f, 0.10f, 0.030f), pt(0.40f, 0.90f, 0.70f, 0.20f, 0.040f),
            pt(0.46f, 0.35f, 0.95f, 0.35f, 0.55f), pt(0.62f, 0.30f, 1.00f, 0.40f, 0.65f),
            pt(0.72f, 0.25f, 0.60f, 1.00f, 0.80f), pt(1.00f, 0.20f, 0.45f, 1.00f, 0.95f)};
  }
  if (name == "ct-bone") {
    return {pt(0.00f, 0, 0, 0, 0), pt(0.30f, 0.55f, 0.25f, 0.15f, 0.0f), pt(0.40f, 0.85f, 0.45f, 0.35f, 0.02f),
            pt(0.55f, 0.95f, 0.85f, 0.70f, 0.25f), pt(1.00f, 1.00f, 1.00f, 0.95f, 0.80f)};
  }
  if (name == "grayscale") {
    return {pt(0.0f, 0, 0, 0, 0), pt(1.0f, 1, 1, 1, 0.5f)};
  }
  std::string valid;
  for (const auto& n : transferFunctionPresetNames()) valid += (valid.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown transfer function preset '" + std::string(name) + "' (valid: " + valid + ")");
}
}  // namespace

TransferFunction transferFunctionPreset(std::string_view name) {
  TransferFunction tf;
  tf.points = presetPoints(name);
  tf.preset = name;
  return tf;
}

std::vector<Vec4f> bakeTransferFunction(const TransferFunction& tf, int size) {
  std::vector<Vec4f> lut(static_cast<std::size_t>(std::max(size, 2)));
  auto points = tf.points;
  std::sort(points.begin(), points.end(), [](const auto& a, const auto& b) { return a.value < b.value; });
  for (std::size_t i = 0; i < lut.size(); ++i) {
    const float v = static_cast<float>(i) / static_cast<float>(lut.size() - 1);
    if (points.empty()) continue;
    if (v <= points.front().value) {
      lut[i] = points.front().rgba;
      continue;
    }
    if (v >= points.back().value) {
      lut[i] = points.back().rgba;
      continue;
    }
    const auto hi = std::upper_bound(points.begin(), points.end(), v,
                                     [](float x, const TransferFunctionPoint& p) { return x < p.value; });
    const auto lo = hi - 1;
    const float t = (v - lo->value) / (hi->value - lo->value);
    lut[i] = Vec4f{lerpf(lo->rgba.x, hi->rgba.x, t), lerpf(lo->rgba.y, hi->rgba.y, t),
                   lerpf(lo->rgba.z, hi->rgba.z, t), lerpf(lo->rgba.w, hi->rgba.w, t)};
  }
  return lut;
}

float maxOpacityInRange(const std::vector<Vec4f>& lut, float lo, float hi) {
  const float n = static_cast<float>(lut.size() - 1);
  const long i0 = std::clamp(static_cast<long>(std::floor(std::clamp(lo, 0.f, 1.f) * n)), 0l, static_cast<long>(n));
  const long i1 = std::clamp(static_cast<long>(std::ceil(std::clamp(hi, 0.f, 1.f) * n)), 0l, static_cast<long>(n));
  float best = 0.f;
  for (long i = i0; i <= i1; ++i) best = std::max(best, lut[static_cast<std::size_t>(i)].w);
  return best;
}

}  // namespace unveil

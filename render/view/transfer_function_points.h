// Transfer functions on the host: control points, the named presets, and baking into lookup tables.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "render/core/transfer_function.h"
#include "render/core/vec_math.h"

namespace unveil {

struct TransferFunctionPoint {
  float value = 0.f;  // normalised volume value in [0, 1]
  Vec4f rgba;         // colour in [0, 1]; alpha is opacity per voxel-length step
};

// Piecewise linear between control points, constant beyond the first and last.
struct TransferFunction {
  std::vector<TransferFunctionPoint> points;
  std::string preset = {};  // the preset the points are, so that a view written back names it; empty when edited
};

const std::vector<std::string>& transferFunctionPresetNames();
// Throws std::invalid_argument for an unknown name.
TransferFunction transferFunctionPreset(std::string_view name);

// Samples the control points at `size` evenly spaced values over [0, 1].
std::vector<Vec4f> bakeTransferFunction(const TransferFunction& tf, int size = kTransferFunctionLutSize);

// Highest opacity the baked table can produce for values in [lo, hi] (linear interpolation included).
float maxOpacityInRange(const std::vector<Vec4f>& lut, float lo, float hi);

}  // namespace unveil

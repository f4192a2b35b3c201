// Streamlines through a vector field on a regular grid (legacy VTK STRUCTURED_POINTS), by fourth-order Runge-Kutta.
#pragma once

#include <filesystem>
#include <vector>

#include "vector/polyline.h"
#include "vector/readers.h"

namespace unveil::vector {

struct VectorField {
  int dims[3] = {0, 0, 0};
  double originMm[3] = {0, 0, 0};
  double spacingMm[3] = {1, 1, 1};
  std::vector<float> values;  // x, y, z per point, x fastest
  // Trilinear interpolation; false outside the grid.
  bool sample(const PointMm& p, double out[3]) const;
};

// Legacy VTK (BINARY, big-endian, STRUCTURED_POINTS) with a VECTORS float array; grid units taken as millimetres.
// Throws TrackReadError naming the file.
VectorField loadVtkVectorField(const std::filesystem::path& path);

struct StreamlineOptions {
  int seedStride = 4;        // a seed every seedStride grid points per axis
  double stepVoxels = 0.5;   // RK4 step, in units of the smallest spacing
  int maxSteps = 2000;
  double minSpeedFraction = 0.05;  // seeds and steps slower than this fraction of the field's maximum speed stop
};

// Traced forward and backward from every seed; lines with fewer than 2 points are dropped.
std::vector<Polyline> traceStreamlines(const VectorField& field, const StreamlineOptions& options);

}  // namespace unveil::vector

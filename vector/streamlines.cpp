// Legacy VTK vector-field reader and RK4 streamline tracer.
#include "vector/streamlines.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace unveil::vector {

namespace {

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& what) {
  throw TrackReadError(path.string() + ": " + what);
}

float bigEndianFloat(const char* bytes) {
  std::uint32_t u = 0;
  std::memcpy(&u, bytes, 4);
  if constexpr (std::endian::native == std::endian::little) u = __builtin_bswap32(u);
  return std::bit_cast<float>(u);
}

}  // namespace

VectorField loadVtkVectorField(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open");
  VectorField field;
  std::string line;
  bool binary = false, structured = false;
  std::uint64_t pointCount = 0;
  // Header lines are short; a file without VECTORS within this many lines is refused.
  constexpr int kMaxHeaderLines = 64;
  for (int n = 0; n < kMaxHeaderLines && std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (n == 0 && line.rfind("# vtk DataFile", 0) != 0) fail(path, "not a legacy VTK file");
    if (key == "BINARY") binary = true;
    if (key == "ASCII") fail(path, "ASCII VTK is not supported (BINARY only)");
    if (key == "DATASET") {
      std::string type;
      words >> type;
      structured = type == "STRUCTURED_POINTS";
      if (!structured) fail(path, "dataset '" + type + "' is not STRUCTURED_POINTS");
    }
    if (key == "DIMENSIONS") words >> field.dims[0] >> field.dims[1] >> field.dims[2];
    if (key == "SPACING" || key == "ASPECT_RATIO") words >> field.spacingMm[0] >> field.spacingMm[1] >> field.spacingMm[2];
    if (key == "ORIGIN") words >> field.originMm[0] >> field.originMm[1] >> field.originMm[2];
    if (key == "POINT_DATA") words >> pointCount;
    if (key == "SCALARS" || key == "VECTORS") {
      std::string name, type;
      int components = 1;
      words >> name >> type;
      if (key == "SCALARS" && !(words >> components)) components = 1;
      if (type != "float") fail(path, key + " '" + name + "' is not float");
      if (!binary || !structured || pointCount == 0) fail(path, "header incomplete before " + key);
      if (key == "SCALARS") {
        std::getline(in, line);  // LOOKUP_TABLE
        in.seekg(static_cast<std::streamoff>(pointCount * 4 * static_cast<std::uint64_t>(components)), std::ios::cur);
        continue;
      }
      const std::uint64_t expected = static_cast<std::uint64_t>(field.dims[0]) * field.dims[1] * field.dims[2];
      if (field.dims[0] < 2 || field.dims[1] < 2 || field.dims[2] < 2 || expected != pointCount || expected > (1u << 28)) {
        fail(path, "DIMENSIONS do not match POINT_DATA or are out of range");
      }
      std::vector<char> raw(expected * 12);
      in.read(raw.data(), static_cast<std::streamsize>(raw.size()));
      if (!in) fail(path, "truncated VECTORS data");
      field.values.resize(expected * 3);
      for (std::size_t i = 0; i < field.values.size(); ++i) {
        field.values[i] = bigEndianFloat(raw.data() + 4 * i);
        if (!std::isfinite(field.values[i])) fail(path, "VECTORS value " + std::to_string(i / 3) + " is not finite");
      }
      return field;
    }
  }
  fail(path, "no VECTORS float array");
}

bool VectorField::sample(const PointMm& p, double out[3]) const {
  const double c[3] = {(p.x - originMm[0]) / spacingMm[0], (p.y - originMm[1]) / spacingMm[1],
                       (p.z - originMm[2]) / spacingMm[2]};
  int i0[3];
  double f[3];
  for (int a = 0; a < 3; ++a) {
    if (!(c[a] >= 0) || c[a] > dims[a] - 1) return false;
    i0[a] = std::min(static_cast<int>(c[a]), dims[a] - 2);
    f[a] = c[a] - i0[a];
  }
  out[0] = out[1] = out[2] = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const int d[3] = {corner & 1, (corner >> 1) & 1, (corner >> 2) & 1};
    double w = 1;
    for (int a = 0; a < 3; ++a) w *= d[a] ? f[a] : 1 - f[a];
    const std::size_t index =
        ((static_cast<std::size_t>(i0[2] + d[2]) * dims[1] + (i0[1] + d[1])) * dims[0] + (i0[0] + d[0])) * 3;
    for (int k = 0; k < 3; ++k) out[k] += w * values[index + k];
  }
  return true;
}

std::vector<Polyline> traceStreamlines(const VectorField& field, const StreamlineOptions& options) {
  double maxSpeed = 0;
  for (std::size_t i = 0; i < field.values.size(); i += 3) {
    maxSpeed = std::max(maxSpeed, std::hypot(double(field.values[i]), double(field.values[i + 1]), double(field.values[i + 2])));
  }
  std::vector<Polyline> lines;
  if (maxSpeed <= 0) return lines;
  const double minSpeed = options.minSpeedFraction * maxSpeed;
  const double h = options.stepVoxels * std::min({field.spacingMm[0], field.spacingMm[1], field.spacingMm[2]});
  // Unit-speed direction field: the step is a fixed arc length, so slow regions do not crowd samples.
  const auto direction = [&](const PointMm& p, double out[3]) {
    if (!field.sample(p, out)) return false;
    const double speed = std::hypot(out[0], out[1], out[2]);
    if (speed < minSpeed) return false;
    for (int k = 0; k < 3; ++k) out[k] /= speed;
    return true;
  };
  const auto trace = [&](PointMm p, double sign) {
    std::vector<PointMm> points{p};
    for (int s = 0; s < options.maxSteps; ++s) {
      double k1[3], k2[3], k3[3], k4[3];
      const auto at = [&](const double k[3], double scale) {
        return PointMm{p.x + sign * scale * h * k[0], p.y + sign * scale * h * k[1], p.z + sign * scale * h * k[2]};
      };
      if (!direction(p, k1) || !direction(at(k1, 0.5), k2) || !direction(at(k2, 0.5), k3) || !direction(at(k3, 1.0), k4)) break;
      double k[3];
      for (int a = 0; a < 3; ++a) k[a] = (k1[a] + 2 * k2[a] + 2 * k3[a] + k4[a]) / 6;
      p = at(k, 1.0);
      points.push_back(p);
    }
    return points;
  };
  const int stride = std::max(1, options.seedStride);
  for (int z = 0; z < field.dims[2]; z += stride) {
    for (int y = 0; y < field.dims[1]; y += stride) {
      for (int x = 0; x < field.dims[0]; x += stride) {
        const PointMm seed{field.originMm[0] + x * field.spacingMm[0], field.originMm[1] + y * field.spacingMm[1],
                           field.originMm[2] + z * field.spacingMm[2]};
        double v[3];
        if (!field.sample(seed, v) || std::hypot(v[0], v[1], v[2]) < minSpeed) continue;
        std::vector<PointMm> backward = trace(seed, -1.0);
        const std::vector<PointMm> forward = trace(seed, 1.0);
        std::reverse(backward.begin(), backward.end());
        backward.insert(backward.end(), forward.begin() + 1, forward.end());
        if (backward.size() < 2) continue;
        lines.push_back(Polyline{std::to_string(lines.size()), std::move(backward)});
      }
    }
  }
  return lines;
}

}  // namespace unveil::vector

// Rasterisation benchmark: synthetic random-walk tracks, wall and CPU time per (points, grid, method, device), as
// Markdown rows, with the stage split on stderr.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

#include <sys/resource.h>
#include <string>
#include <vector>

#include "vector/rasterizer.h"

namespace {

using unveil::vector::Polyline;

// Tracks of 1000 points each in a 1 m box; steps of about 1 mm keep consecutive points within R/2 voxels even on
// a 512^3 grid, so resampling adds few samples and the point count is what is measured.
std::vector<Polyline> syntheticTracks(std::uint64_t points) {
  constexpr std::uint64_t kPointsPerTrack = 1000;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> start(100.0, 900.0);
  std::normal_distribution<double> step(0.0, 0.6);
  std::vector<Polyline> lines;
  for (std::uint64_t done = 0; done < points; done += kPointsPerTrack) {
    Polyline line;
    line.id = std::to_string(lines.size());
    unveil::vector::PointMm p{start(rng), start(rng), start(rng)};
    const std::uint64_t n = std::min(kPointsPerTrack, points - done);
    line.points.reserve(n);
    for (std::uint64_t k = 0; k < n; ++k) {
      line.points.push_back(p);
      p.x += step(rng);
      p.y += step(rng);
      p.z += step(rng);
    }
    lines.push_back(std::move(line));
  }
  // Corner points fix the box to the same 1 m cube for every point count.
  lines.push_back({"box", {{0, 0, 0}, {1000, 1000, 1000}}});
  return lines;
}

double processCpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
         static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) * 1e-6;
}

double loadAverage() {
  double load[1] = {0};
  return getloadavg(load, 1) == 1 ? load[0] : -1.0;
}

}  // namespace

int main(int argc, char** argv) {
  // usage: unveil_vector_bench POINTS GRID METHOD [RADIUS] [DEVICE] [REPEATS]
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s POINTS GRID splat|separable|fft|auto [RADIUS] [cpu|cuda|auto] [REPEATS]\n", argv[0]);
    return 2;
  }
  const auto points = static_cast<std::uint64_t>(std::strtod(argv[1], nullptr));
  const int grid = std::atoi(argv[2]);
  const std::string method = argv[3];
  const std::string device = argc > 5 ? argv[5] : "cpu";
  const int repeats = argc > 6 ? std::max(1, std::atoi(argv[6])) : 1;
  unveil::vector::RasterOptions options;
  options.grid = {grid, grid, grid};
  options.radiusVoxels = argc > 4 ? std::strtod(argv[4], nullptr) : 3.0;
  options.method = method == "splat"       ? unveil::vector::RasterMethod::kSplat
                   : method == "separable" ? unveil::vector::RasterMethod::kSeparable
                   : method == "fft"       ? unveil::vector::RasterMethod::kFft
                                           : unveil::vector::RasterMethod::kAuto;
  options.device = device == "cuda"   ? unveil::vector::RasterDevice::kCuda
                   : device == "auto" ? unveil::vector::RasterDevice::kAuto
                                      : unveil::vector::RasterDevice::kCpu;
  const std::vector<Polyline> lines = syntheticTracks(points);
  // Repeats after the first show the steady state (the first GPU run also pays for context creation).
  for (int run = 0; run < repeats; ++run) {
    const double cpu0 = processCpuSeconds();
    const auto t0 = std::chrono::steady_clock::now();
    std::string stages;
    options.progress = [&](const std::string& stage, double fraction) {
      if (fraction < 1.0) return;
      char text[64];
      std::snprintf(text, sizeof text, "%s%s %.3f", stages.empty() ? "" : ", ", stage.c_str(),
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      stages += text;
    };
    try {
      const auto result = unveil::vector::rasterize(lines, options);
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("| %.0e | %d^3 | %.1f | %s | %s | %llu | %.3f | %.2f | %.1f |\n", static_cast<double>(points), grid,
                  options.radiusVoxels, unveil::vector::rasterMethodName(result.methodUsed),
                  unveil::vector::rasterDeviceName(result.deviceUsed),
                  static_cast<unsigned long long>(result.sampleCount), seconds, processCpuSeconds() - cpu0,
                  loadAverage());
      std::fprintf(stderr, "  stages (cumulative s): %s\n", stages.c_str());
    } catch (const std::exception& e) {
      std::printf("| %.0e | %d^3 | %.1f | %s | %s | error: %s |\n", static_cast<double>(points), grid,
                  options.radiusVoxels, method.c_str(), device.c_str(), e.what());
      return 1;
    }
    std::fflush(stdout);
  }
  return 0;
}

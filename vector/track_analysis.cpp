// Turning of tracks in the horizontal plane, and the search for looping ones.
#include "vector/track_analysis.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <utility>
#include <numbers>

namespace unveil::vector {

namespace {
constexpr double kMaxTurnPerStepDegrees = 150.0;
}  // namespace

TrackTurning measureTurning(const Polyline& line, double minStepMm) {
  TrackTurning t;
  double lo[2] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
  double hi[2] = {-lo[0], -lo[1]};
  for (const PointMm& p : line.points) {
    lo[0] = std::min(lo[0], p.x);
    lo[1] = std::min(lo[1], p.y);
    hi[0] = std::max(hi[0], p.x);
    hi[1] = std::max(hi[1], p.y);
  }
  if (line.points.empty()) return t;
  t.extentMm = std::max(hi[0] - lo[0], hi[1] - lo[1]);
  t.centreMm = {(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0};
  double zSum = 0;
  for (const PointMm& p : line.points) zSum += p.z;
  t.centreMm.z = zSum / static_cast<double>(line.points.size());

  PointMm anchor = line.points.front();
  bool haveHeading = false;
  double heading = 0;
  for (const PointMm& p : line.points) {
    const double dx = p.x - anchor.x, dy = p.y - anchor.y;
    if (std::hypot(dx, dy) < minStepMm) continue;
    const double next = std::atan2(dy, dx) * 180.0 / std::numbers::pi;
    if (haveHeading) {
      double change = next - heading;
      while (change > 180) change -= 360;
      while (change < -180) change += 360;
      if (std::abs(change) <= kMaxTurnPerStepDegrees) {
        t.netTurnDegrees += change;
        t.totalTurnDegrees += std::abs(change);
      }
    }
    heading = next;
    haveHeading = true;
    anchor = p;
  }
  return t;
}

TrackSpot densestSpot(const Polyline& line, double cellMm) {
  std::map<std::pair<long long, long long>, std::vector<std::size_t>> cells;
  for (std::size_t i = 0; i < line.points.size(); ++i) {
    const PointMm& p = line.points[i];
    cells[{static_cast<long long>(std::floor(p.x / cellMm)), static_cast<long long>(std::floor(p.y / cellMm))}].push_back(i);
  }
  TrackSpot spot;
  const std::vector<std::size_t>* best = nullptr;
  for (const auto& [cell, members] : cells) {
    if (!best || members.size() > best->size()) best = &members;
  }
  if (!best) return spot;
  for (const std::size_t i : *best) {
    spot.centreMm.x += line.points[i].x;
    spot.centreMm.y += line.points[i].y;
    spot.centreMm.z += line.points[i].z;
  }
  const double n = static_cast<double>(best->size());
  spot.centreMm = {spot.centreMm.x / n, spot.centreMm.y / n, spot.centreMm.z / n};
  double sum = 0;
  for (const std::size_t i : *best) {
    const PointMm& p = line.points[i];
    sum += (p.x - spot.centreMm.x) * (p.x - spot.centreMm.x) + (p.y - spot.centreMm.y) * (p.y - spot.centreMm.y) +
           (p.z - spot.centreMm.z) * (p.z - spot.centreMm.z);
  }
  spot.radiusMm = std::sqrt(sum / n);
  spot.points = best->size();
  return spot;
}

std::vector<TrackTurning> findLoopingTracks(const std::vector<Polyline>& lines, double minStepMm,
                                            double minNetTurnDegrees, double minExtentMm) {
  std::vector<TrackTurning> found;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    TrackTurning t = measureTurning(lines[i], minStepMm);
    t.index = i;
    if (std::abs(t.netTurnDegrees) >= minNetTurnDegrees && t.extentMm >= minExtentMm) found.push_back(t);
  }
  std::sort(found.begin(), found.end(), [](const TrackTurning& a, const TrackTurning& b) {
    return std::abs(a.netTurnDegrees) > std::abs(b.netTurnDegrees);
  });
  return found;
}

}  // namespace unveil::vector

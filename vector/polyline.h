// Polylines in millimetres, and the map projection that placed geographic input into that frame.
#pragma once

#include <string>
#include <vector>

namespace unveil::vector {

struct PointMm {
  double x = 0, y = 0, z = 0;
};

struct Polyline {
  std::string id;
  std::vector<PointMm> points;
};

// Local equirectangular projection: x east, y north, z up, all in millimetres, centred on (centerLat, centerLon).
struct Projection {
  bool geographic = false;  // false: coordinates were already in millimetres
  double centerLatDeg = 0, centerLonDeg = 0;
  double earthRadiusM = 6371008.8;
  double mmPerMetre = 1000.0;
  double altitudeScale = 1.0;  // applied to altitude in metres before the unit change
  std::string describe() const;
};

struct PolylineSet {
  std::vector<Polyline> lines;
  Projection projection;
  std::size_t skippedRecords = 0;  // records without a position (null latitude/longitude/altitude)
};

}  // namespace unveil::vector

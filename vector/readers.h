// Readers of polylines: aircraft trajectory dumps (.json.gz), CSV tracks, GeoJSON line strings and VTK PolyData lines.
#pragma once

#include <cstddef>
#include <filesystem>
#include <stdexcept>
#include <vector>

#include "vector/polyline.h"

namespace unveil::vector {

// Bad input: the message names the file and, where there is one, the record (0-based) or line (1-based).
class TrackReadError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Epoch seconds stay below this until the year 5138; pandas writes milliseconds, which exceed it.
inline constexpr double kMillisecondTimestamps = 1e11;

struct ReadOptions {
  double altitudeScale = 1.0;  // multiplies altitudes (in metres) before projection, to exaggerate relief
  double mmPerMetre = 1000.0;  // output unit of projected coordinates
  static constexpr std::size_t kDefaultMaxFileBytes = 512ull << 20;
  std::size_t maxFileBytes = kDefaultMaxFileBytes;  // decoded bytes of one file
  static constexpr double kDefaultMaxExpansionRatio = 1100.0;
  double maxExpansionRatio = kDefaultMaxExpansionRatio;  // decoded / compressed, for gzip input
  static constexpr int kDefaultMaxJsonDepth = 64;
  int maxJsonDepth = kDefaultMaxJsonDepth;
  // Aircraft dumps: a silence longer than this ends a track and starts the next (the same aircraft on another
  // flight or day would otherwise be joined by a straight line); 0 never splits.
  static constexpr double kDefaultMaxTimeGapS = 900.0;
  double maxTimeGapS = kDefaultMaxTimeGapS;
};

// Geographic track before projection: degrees and metres.
struct GeoPoint {
  double latDeg, lonDeg, altM;
};
struct GeoTrack {
  std::string id;
  std::vector<GeoPoint> points;
};

// Every file, in order; geographic files are projected together around the centre of all their points.
// Mixing geographic and millimetre input is an error.
PolylineSet readTracks(const std::vector<std::filesystem::path>& paths, const ReadOptions& options = {});

// Pandas JSON dump (records list or column dict), gzip or plain; altitude in feet. Tracks: by flight_id, else by
// icao24 + callsign, in timestamp order. Records with a null latitude, longitude or altitude are skipped and counted.
std::vector<GeoTrack> readAircraftJson(const std::filesystem::path& path, const ReadOptions& options,
                                       std::size_t* skipped = nullptr);
// GeoJSON: FeatureCollection, Feature or bare geometry; LineString and MultiLineString ([lon, lat, alt m?]).
std::vector<GeoTrack> readGeoJson(const std::filesystem::path& path, const ReadOptions& options);

// Projects geographic tracks around the centre of their bounding box.
PolylineSet projectTracks(const std::vector<GeoTrack>& tracks, const ReadOptions& options);

// The whole (gzip-aware) file, bounded by maxFileBytes and the expansion ratio.
std::string readTextFile(const std::filesystem::path& path, const ReadOptions& options);

}  // namespace unveil::vector

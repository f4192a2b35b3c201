// Building the three scenario volumes: the demo bag, carotid streamlines with a knot hidden in a whirl, and the
// aircraft traffic samples with their most looping flight; each written once to the cache as NRRD.
#include "app/scenarios.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <numbers>
#include <system_error>

#include <nlohmann/json.hpp>

#include "render/demo/demo_bag.h"
#include "render/volume/volume.h"
#include "vector/nrrd_writer.h"
#include "vector/readers.h"
#include "vector/streamlines.h"
#include "vector/track_analysis.h"

namespace unveil {

namespace fs = std::filesystem;

namespace {

// Streamlines: the knot's size as a fraction of the field's largest extent, how many copies of it are laid
// down (each adds its length again, so the knot is denser than any bundle of streamlines), and how far from the
// field's border (in grid points) the whirl may lie.
constexpr double kKnotRadiusFraction = 0.035;
constexpr int kKnotCopies = 100;
constexpr int kKnotPoints = 400;
constexpr int kWhirlBorderPoints = 6;
constexpr double kWhirlMinSpeedFraction = 0.2;
constexpr const char* kStreamlineField = "flow/vtk-data/carotid.vtk";
// A seed at every grid point: about 4700 streamlines fill the vessels.
constexpr int kStreamlineSeedStride = 1;

// Aircraft: the samples span the globe, but about nine tenths of their records lie in western and central Europe;
// a world-wide 500^3 grid would make voxels of 40 km, so the volume covers this box and drops points outside it.
constexpr double kRegionLatDeg[2] = {36.0, 60.0};
constexpr double kRegionLonDeg[2] = {-10.0, 25.0};
// Altitudes exaggerated so the box is not a flat slab (about 3000 x 2700 km, 12 km of altitude -> 600 km).
constexpr double kAircraftAltitudeScale = 50.0;
// Projected in metres (the volume's "millimetres" are metres): kilometre voxels exceed the mm spacing limit.
constexpr double kAircraftUnitPerMetre = 1.0;
constexpr double kLoopMinStepM = 300.0;
constexpr double kLoopMinNetTurnDegrees = 720.0;
constexpr double kLoopMinExtentM = 8000.0;
// The view aims at the looping track's fullest cell of this size (where it circles), framed by a few voxels at least.
constexpr double kLoopSpotCellM = 20000.0;
constexpr double kMinFeatureRadiusVoxels = 4.0;
constexpr const char* kTrafficFolder = "trajectories/traffic_samples";

void say(const ScenarioOptions& options, const std::string& line) {
  if (options.log) options.log(line);
}

std::string fixed(double v, int digits = 1) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", digits, v);
  return text;
}

vector::RasterOptions rasterOptions(const ScenarioOptions& options, int edge) {
  vector::RasterOptions r;
  r.grid = {edge, edge, edge};
  r.radiusVoxels = 3.0;
  r.device = options.device;
  r.normalize = vector::RasterNormalize::kLog;
  r.weight = vector::RasterWeight::kLength;
  r.type = VoxelType::kUint16;
  return r;
}

void writeVolume(const fs::path& path, const Volume& volume, const vector::NrrdWriteOptions& writeOptions) {
  const fs::path partial = path.string() + ".partial";
  vector::writeNrrd(partial, volume, writeOptions);
  fs::rename(partial, path);  // a crash mid-write never leaves a volume that looks complete
}

// The grid point with the strongest rotation (|curl v| times speed) in the field's interior: the heart of a whirl.
vector::PointMm findWhirl(const vector::VectorField& f) {
  const auto at = [&](int i, int j, int k, int c) {
    return static_cast<double>(f.values[(static_cast<std::size_t>(k) * f.dims[1] * f.dims[0] +
                                         static_cast<std::size_t>(j) * f.dims[0] + i) * 3 + c]);
  };
  double maxSpeed = 0;
  for (std::size_t i = 0; i < f.values.size(); i += 3) {
    maxSpeed = std::max(maxSpeed, std::hypot(double(f.values[i]), double(f.values[i + 1]), double(f.values[i + 2])));
  }
  double best = -1;
  vector::PointMm where{};
  const int b = kWhirlBorderPoints;
  for (int k = b; k < f.dims[2] - b; ++k) {
    for (int j = b; j < f.dims[1] - b; ++j) {
      for (int i = b; i < f.dims[0] - b; ++i) {
        const double speed = std::hypot(at(i, j, k, 0), at(i, j, k, 1), at(i, j, k, 2));
        if (speed < kWhirlMinSpeedFraction * maxSpeed) continue;
        const double h[3] = {2 * f.spacingMm[0], 2 * f.spacingMm[1], 2 * f.spacingMm[2]};
        const double dwdy = (at(i, j + 1, k, 2) - at(i, j - 1, k, 2)) / h[1];
        const double dvdz = (at(i, j, k + 1, 1) - at(i, j, k - 1, 1)) / h[2];
        const double dudz = (at(i, j, k + 1, 0) - at(i, j, k - 1, 0)) / h[2];
        const double dwdx = (at(i + 1, j, k, 2) - at(i - 1, j, k, 2)) / h[0];
        const double dvdx = (at(i + 1, j, k, 1) - at(i - 1, j, k, 1)) / h[0];
        const double dudy = (at(i, j + 1, k, 0) - at(i, j - 1, k, 0)) / h[1];
        const double curl = std::hypot(dwdy - dvdz, dudz - dwdx, dvdx - dudy);
        if (curl * speed > best) {
          best = curl * speed;
          where = {f.originMm[0] + i * f.spacingMm[0], f.originMm[1] + j * f.spacingMm[1],
                   f.originMm[2] + k * f.spacingMm[2]};
        }
      }
    }
  }
  if (best < 0) throw ScenarioError("streamlines: the field has no interior point fast enough to hold a whirl");
  return where;
}

// A trefoil knot of the given radius around centre.
vector::Polyline trefoil(const vector::PointMm& c, double radiusMm, int copy) {
  vector::Polyline line{"knot-" + std::to_string(copy), {}};
  const double s = radiusMm / 3.0;  // the parametric trefoil spans about +-3
  for (int n = 0; n <= kKnotPoints; ++n) {
    const double t = 2 * std::numbers::pi * n / kKnotPoints;
    line.points.push_back({c.x + s * (std::sin(t) + 2 * std::sin(2 * t)), c.y + s * (std::cos(t) - 2 * std::cos(2 * t)),
                           c.z - s * std::sin(3 * t)});
  }
  return line;
}

vector::NrrdWriteOptions nrrdOptions(const vector::RasterResult& r, const std::string& name, const std::string& note) {
  vector::NrrdWriteOptions w;
  for (int a = 0; a < 3; ++a) w.originMm[a] = r.geometry.originMm[a];
  w.keyValues = {{"unveil_scenario", name},
                 {"unveil_method", vector::rasterMethodName(r.methodUsed)},
                 {"unveil_device", vector::rasterDeviceName(r.deviceUsed)},
                 {"unveil_samples", std::to_string(r.sampleCount)},
                 {"unveil_target", note}};
  return w;
}

void setTarget(ScenarioVolume& out, const vector::PointMm& p, const vector::GridGeometry& g) {
  // The renderer's world box starts at the grid's corner: shift out the grid origin.
  out.targetMm[0] = p.x - g.originMm[0];
  out.targetMm[1] = p.y - g.originMm[1];
  out.targetMm[2] = p.z - g.originMm[2];
}

void buildBaggage(const ScenarioOptions& options, int edge, ScenarioVolume& out) {
  say(options, "baggage: generating the demo bag at " + std::to_string(edge) + "^3");
  const Volume bag = makeDemoBag(edge);
  const DemoBagLayout layout = demoBagLayout();
  out.targetMm[0] = layout.shurikenCenter.x;
  out.targetMm[1] = layout.shurikenCenter.y;
  out.targetMm[2] = layout.shurikenCenter.z;
  out.featureRadiusMm = layout.shurikenRadiusMm;
  out.note = "the ceramic shuriken behind the mugs";
  vector::NrrdWriteOptions w;
  w.keyValues = {{"unveil_scenario", "baggage"}, {"unveil_target", out.note}};
  writeVolume(out.volumePath, bag, w);
}

void buildStreamlines(const ScenarioOptions& options, int edge, ScenarioVolume& out) {
  const fs::path fieldPath = options.dataDir / kStreamlineField;
  if (!fs::exists(fieldPath)) throw ScenarioError("streamlines: the vector field " + fieldPath.string() + " is missing");
  say(options, "streamlines: tracing through " + fieldPath.string());
  const vector::VectorField field = vector::loadVtkVectorField(fieldPath);
  vector::StreamlineOptions trace;
  trace.seedStride = kStreamlineSeedStride;
  std::vector<vector::Polyline> lines = vector::traceStreamlines(field, trace);
  const vector::PointMm whirl = findWhirl(field);
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, (field.dims[a] - 1) * field.spacingMm[a]);
  const double knotRadius = kKnotRadiusFraction * extent;
  for (int c = 0; c < kKnotCopies; ++c) lines.push_back(trefoil(whirl, knotRadius, c));
  say(options, "streamlines: " + std::to_string(lines.size() - kKnotCopies) + " streamlines, trefoil knot of radius " +
                   fixed(knotRadius, 2) + " mm at the whirl (" + fixed(whirl.x, 2) + ", " + fixed(whirl.y, 2) + ", " +
                   fixed(whirl.z, 2) + ")");
  const vector::RasterResult r = vector::rasterize(lines, rasterOptions(options, edge));
  setTarget(out, whirl, r.geometry);
  out.featureRadiusMm = knotRadius;
  out.note = "a trefoil knot of " + std::to_string(kKnotCopies) + " dense copies inside the strongest whirl";
  writeVolume(out.volumePath, r.volume, nrrdOptions(r, "streamlines", out.note));
}

bool inRegion(const vector::GeoPoint& p) {
  return p.latDeg >= kRegionLatDeg[0] && p.latDeg <= kRegionLatDeg[1] && p.lonDeg >= kRegionLonDeg[0] &&
         p.lonDeg <= kRegionLonDeg[1];
}

void buildAircraft(const ScenarioOptions& options, int edge, ScenarioVolume& out) {
  const fs::path folder = options.dataDir / kTrafficFolder;
  if (!fs::is_directory(folder)) throw ScenarioError("aircraft: the traffic samples folder " + folder.string() + " is missing");
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(folder)) {
    const std::string name = entry.path().filename().string();
    if (entry.is_regular_file() && name.size() > 8 && name.substr(name.size() - 8) == ".json.gz") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  vector::ReadOptions read;
  read.altitudeScale = kAircraftAltitudeScale;
  read.mmPerMetre = kAircraftUnitPerMetre;
  std::vector<vector::GeoTrack> tracks;
  std::size_t records = 0, outside = 0, unreadable = 0;
  for (const fs::path& file : files) {
    std::vector<vector::GeoTrack> found;
    try {
      found = vector::readAircraftJson(file, read);
    } catch (const vector::TrackReadError& e) {
      ++unreadable;
      say(options, std::string("aircraft: skipped ") + e.what());
      continue;
    }
    for (vector::GeoTrack& t : found) {
      // Points outside the region split a track rather than joining its two sides with a straight jump.
      vector::GeoTrack piece{t.id, {}};
      int part = 0;
      const auto flush = [&] {
        if (piece.points.size() >= 2) {
          piece.id = t.id + (part > 0 ? "#" + std::to_string(part) : "") + " (" + file.stem().stem().string() + ")";
          tracks.push_back(piece);
          ++part;
        }
        piece.points.clear();
      };
      for (const vector::GeoPoint& p : t.points) {
        ++records;
        if (inRegion(p)) {
          piece.points.push_back(p);
        } else {
          ++outside;
          flush();
        }
      }
      flush();
    }
  }
  if (tracks.empty()) throw ScenarioError("aircraft: no track inside the region in " + folder.string());
  say(options, "aircraft: " + std::to_string(files.size()) + " files (" + std::to_string(unreadable) +
                   " unreadable), " + std::to_string(records) + " positions, " + std::to_string(outside) +
                   " outside the region, " + std::to_string(tracks.size()) + " tracks");
  const vector::PolylineSet set = vector::projectTracks(tracks, read);
  const std::vector<vector::TrackTurning> loops =
      vector::findLoopingTracks(set.lines, kLoopMinStepM, kLoopMinNetTurnDegrees, kLoopMinExtentM);
  for (std::size_t i = 0; i < std::min<std::size_t>(loops.size(), 5); ++i) {
    say(options, "aircraft: looping track " + set.lines[loops[i].index].id + ": net turn " +
                     fixed(loops[i].netTurnDegrees, 0) + " deg, extent " + fixed(loops[i].extentMm / 1000, 1) + " km");
  }
  const vector::RasterResult r = vector::rasterize(set.lines, rasterOptions(options, edge));
  if (loops.empty()) {
    out.note = "no track turns through 720 degrees over at least " + fixed(kLoopMinExtentM / 1000, 0) + " km";
    vector::PointMm centre{(r.geometry.originMm[0] * 2 + r.geometry.dims.x * r.geometry.spacingMm[0]) / 2,
                           (r.geometry.originMm[1] * 2 + r.geometry.dims.y * r.geometry.spacingMm[1]) / 2,
                           (r.geometry.originMm[2] * 2 + r.geometry.dims.z * r.geometry.spacingMm[2]) / 2};
    setTarget(out, centre, r.geometry);
    out.featureRadiusMm = r.geometry.dims.x * r.geometry.spacingMm[0] / 10;
  } else {
    const vector::TrackTurning& loop = loops.front();
    const vector::TrackSpot spot = vector::densestSpot(set.lines[loop.index], kLoopSpotCellM);
    setTarget(out, spot.centreMm, r.geometry);
    out.featureRadiusMm = std::max(spot.radiusMm, kMinFeatureRadiusVoxels * r.geometry.spacingMm[0]);
    out.note = "track " + set.lines[loop.index].id + ": " + fixed(std::abs(loop.netTurnDegrees) / 360.0, 0) +
               " full turns over " + fixed(loop.extentMm / 1000, 0) + " km; aimed at where it circles most (" +
               std::to_string(spot.points) + " positions within " + fixed(spot.radiusMm / 1000, 1) + " km rms)";
  }
  say(options, "aircraft: target " + out.note);
  vector::NrrdWriteOptions w = nrrdOptions(r, "aircraft", out.note);
  w.keyValues.push_back({"unveil_projection", set.projection.describe()});
  w.keyValues.push_back({"unveil_unit", "m"});
  writeVolume(out.volumePath, r.volume, w);
}

fs::path homeCache() {
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) return fs::path(xdg) / "unveil" / "scenarios";
  if (const char* home = std::getenv("HOME"); home && *home) return fs::path(home) / ".cache" / "unveil" / "scenarios";
  return fs::path(".unveil-cache") / "scenarios";
}

}  // namespace

const std::vector<std::string>& scenarioNames() {
  static const std::vector<std::string> names{"baggage", "streamlines", "aircraft"};
  return names;
}

fs::path defaultScenarioDataDir() {
  if (const char* env = std::getenv("UNVEIL_SHARED_DATA_DIR"); env && *env) return env;
  return fs::path(UNVEIL_SOURCE_DIR) / ".." / "shared" / "data";
}

fs::path defaultScenarioCacheDir() {
  if (const char* env = std::getenv("UNVEIL_SCENARIO_CACHE"); env && *env) return env;
  return homeCache();
}

ScenarioVolume prepareScenario(const std::string& name, const ScenarioOptions& options) {
  const auto& names = scenarioNames();
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    throw ScenarioError("unknown scenario '" + name + "' (known: " + list + ")");
  }
  const int edge = options.gridEdge > 0 ? options.gridEdge
                   : name == "baggage"  ? kBaggageGridEdge
                   : name == "streamlines" ? kStreamlinesGridEdge
                                           : kAircraftGridEdge;
  if (edge < kMinScenarioGridEdge || edge > kMaxScenarioGridEdge) {
    throw ScenarioError("scenario grid edge must lie in [" + std::to_string(kMinScenarioGridEdge) + ", " +
                        std::to_string(kMaxScenarioGridEdge) + "], got " + std::to_string(edge));
  }
  std::error_code error;
  fs::create_directories(options.cacheDir, error);
  if (error) throw ScenarioError("cannot create the scenario cache " + options.cacheDir.string() + ": " + error.message());
  ScenarioVolume out;
  out.name = name;
  const std::string stem = name + "-" + std::to_string(edge);
  out.volumePath = options.cacheDir / (stem + ".nrrd");
  const fs::path infoPath = options.cacheDir / (stem + ".json");
  if (!options.rebuild && fs::exists(out.volumePath) && fs::exists(infoPath)) {
    try {
      std::ifstream in(infoPath);
      const nlohmann::json info = nlohmann::json::parse(in);
      for (int a = 0; a < 3; ++a) out.targetMm[a] = info.at("targetMm").at(static_cast<std::size_t>(a)).get<double>();
      out.note = info.at("note").get<std::string>();
      out.featureRadiusMm = info.at("featureRadiusMm").get<double>();
      out.fromCache = true;
      say(options, name + ": cached " + out.volumePath.string());
      return out;
    } catch (const std::exception&) {
      say(options, name + ": cache entry " + infoPath.string() + " is unreadable, rebuilding");
    }
  }
  try {
    if (name == "baggage") buildBaggage(options, edge, out);
    if (name == "streamlines") buildStreamlines(options, edge, out);
    if (name == "aircraft") buildAircraft(options, edge, out);
  } catch (const ScenarioError&) {
    throw;
  } catch (const std::exception& e) {
    throw ScenarioError(name + ": " + e.what());
  }
  nlohmann::json info{{"scenario", name}, {"grid", edge}, {"targetMm", {out.targetMm[0], out.targetMm[1], out.targetMm[2]}},
                      {"featureRadiusMm", out.featureRadiusMm}, {"note", out.note}};
  std::ofstream(infoPath) << info.dump(2) << "\n";
  say(options, name + ": wrote " + out.volumePath.string());
  return out;
}

}  // namespace unveil

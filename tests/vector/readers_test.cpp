// Track readers on real aircraft samples and hand-made files, the NRRD round trip and `unveil rasterize`.
#include <gtest/gtest.h>

#include <zlib.h>

#include <filesystem>
#include <fstream>
#include <set>

#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "render/io/volume_loader.h"
#include "vector/nrrd_writer.h"
#include "vector/rasterizer.h"
#include "vector/readers.h"

namespace unveil::vector {
namespace {

const std::filesystem::path kSamples = std::filesystem::path(UNVEIL_SHARED_DATA_DIR) / "trajectories/traffic_samples";

std::filesystem::path scratchDir() {
  const auto dir = std::filesystem::path(UNVEIL_TEST_OUTPUT_DIR) / "vector";
  std::filesystem::create_directories(dir);
  return dir;
}

std::filesystem::path writeFile(const std::string& name, const std::string& text) {
  const auto path = scratchDir() / name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

// Independent of the reader: zlib's gz* interface and nlohmann directly.
nlohmann::json gunzipJson(const std::filesystem::path& path) {
  gzFile f = gzopen(path.string().c_str(), "rb");
  EXPECT_NE(f, nullptr);
  std::string text;
  char buffer[65536];
  int n = 0;
  while ((n = gzread(f, buffer, sizeof(buffer))) > 0) text.append(buffer, static_cast<std::size_t>(n));
  gzclose(f);
  return nlohmann::json::parse(text);
}

std::string errorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Readers, BelevingsvluchtHasTheExpectedTracksAndPoints) {
  const auto path = kSamples / "featured/belevingsvlucht.json.gz";
  const nlohmann::json records = gunzipJson(path);
  ASSERT_TRUE(records.is_array());
  std::set<std::string> ids;
  std::size_t positioned = 0;
  for (const auto& r : records) {
    if (r["latitude"].is_null() || r["longitude"].is_null() || r["altitude"].is_null()) continue;
    ++positioned;
    ids.insert(r["icao24"].get<std::string>() + "/" + (r["callsign"].is_string() ? r["callsign"].get<std::string>() : ""));
  }
  const PolylineSet set = readTracks({path});
  std::size_t points = 0;
  for (const auto& line : set.lines) points += line.points.size();
  EXPECT_EQ(set.lines.size(), ids.size());
  EXPECT_EQ(points, positioned);
  EXPECT_EQ(set.skippedRecords, records.size() - positioned);
  EXPECT_TRUE(set.projection.geographic);
  EXPECT_NEAR(set.projection.centerLatDeg, 52.3, 1.0);
  EXPECT_NEAR(set.projection.centerLonDeg, 5.0, 2.0);
  // 1 Hz B737 flight over the Netherlands: within a few hundred kilometres of the centre, altitude below 15 km.
  for (const auto& p : set.lines[0].points) {
    EXPECT_LT(std::abs(p.x), 5e8);
    EXPECT_LT(std::abs(p.y), 5e8);
    EXPECT_LT(p.z, 15e6);
  }
}

TEST(Readers, OneAircraftWithSeveralCallsignsGivesOneTrackPerFlight) {
  // As in collections/savan.json.gz: one icao24, a new callsign per flight.
  const auto path = writeFile("two_flights.json", R"([
    {"icao24": "39b415", "callsign": "SAVAN17", "timestamp": 0, "latitude": 43.0, "longitude": 6.0, "altitude": 1000},
    {"icao24": "39b415", "callsign": "SAVAN18", "timestamp": 9000, "latitude": 44.0, "longitude": 6.0, "altitude": 1000},
    {"icao24": "39b415", "callsign": "SAVAN17", "timestamp": 1, "latitude": 43.1, "longitude": 6.0, "altitude": null},
    {"icao24": "39b415", "callsign": "SAVAN17", "timestamp": 2, "latitude": 43.2, "longitude": 6.0, "altitude": 1100}])");
  std::size_t skipped = 0;
  const auto tracks = readAircraftJson(path, {}, &skipped);
  ASSERT_EQ(tracks.size(), 2u);
  EXPECT_EQ(tracks[0].id, "39b415/SAVAN17");
  EXPECT_EQ(tracks[0].points.size(), 2u);
  EXPECT_EQ(tracks[1].points.size(), 1u);
  EXPECT_EQ(skipped, 1u);
}

TEST(Readers, TimeGapsSplitATrack) {
  // One flight id, millisecond timestamps: 20 minutes of silence between the second and third positions.
  const auto path = writeFile("gap.json", R"([
    {"flight_id": "F1", "timestamp": 1598686020000, "latitude": 45.0, "longitude": 6.0, "altitude": 3000},
    {"flight_id": "F1", "timestamp": 1598686080000, "latitude": 45.1, "longitude": 6.0, "altitude": 3000},
    {"flight_id": "F1", "timestamp": 1598687280000, "latitude": 45.9, "longitude": 6.5, "altitude": 3000},
    {"flight_id": "F1", "timestamp": 1598687340000, "latitude": 46.0, "longitude": 6.5, "altitude": 3000}])");
  ReadOptions options;
  const auto split = readAircraftJson(path, options);
  ASSERT_EQ(split.size(), 2u);
  EXPECT_EQ(split[0].id, "F1");
  EXPECT_EQ(split[1].id, "F1#1");
  EXPECT_EQ(split[0].points.size(), 2u);
  EXPECT_DOUBLE_EQ(split[1].points.front().latDeg, 45.9);
  // A longer allowance, or none, keeps the flight whole; seconds work like milliseconds.
  options.maxTimeGapS = 1800;
  EXPECT_EQ(readAircraftJson(path, options).size(), 1u);
  options.maxTimeGapS = 0;
  EXPECT_EQ(readAircraftJson(path, options).size(), 1u);
  const auto seconds = writeFile("gap_seconds.json", R"([
    {"flight_id": "F2", "timestamp": 1000, "latitude": 45.0, "longitude": 6.0, "altitude": 3000},
    {"flight_id": "F2", "timestamp": 2000, "latitude": 45.1, "longitude": 6.0, "altitude": 3000}])");
  EXPECT_EQ(readAircraftJson(seconds, {}).size(), 2u);
}

TEST(Readers, ColumnOrientedDumpMatchesItsRowCount) {
  const auto path = kSamples / "calibration/nice.json.gz";
  const nlohmann::json columns = gunzipJson(path);
  ASSERT_TRUE(columns.is_object());
  std::set<std::string> rows;
  std::set<std::string> ids;
  std::size_t positioned = 0;
  for (const auto& [index, lat] : columns["latitude"].items()) {
    rows.insert(index);
    if (lat.is_null() || columns["longitude"][index].is_null() || columns["altitude"][index].is_null()) continue;
    ++positioned;
    const auto& callsign = columns["callsign"][index];
    ids.insert(columns["icao24"][index].get<std::string>() + "/" + (callsign.is_string() ? callsign.get<std::string>() : ""));
  }
  std::size_t skipped = 0;
  const auto tracks = readAircraftJson(path, {}, &skipped);
  std::size_t points = 0;
  for (const auto& t : tracks) points += t.points.size();
  EXPECT_EQ(points, positioned);
  EXPECT_EQ(tracks.size(), ids.size());
  EXPECT_EQ(points + skipped, rows.size());
}

TEST(Readers, CsvMetricAndGeographic) {
  const auto metric = writeFile("m.csv", "id,t,x,y,z\na,1,10,0,0\nb,0,0,0,0\na,0,0,0,0\nb,1,0,5,0\n");
  const PolylineSet m = readTracks({metric});
  ASSERT_EQ(m.lines.size(), 2u);
  EXPECT_EQ(m.lines[0].id, "a");
  EXPECT_DOUBLE_EQ(m.lines[0].points[0].x, 0);  // sorted by t
  EXPECT_DOUBLE_EQ(m.lines[0].points[1].x, 10);
  EXPECT_FALSE(m.projection.geographic);

  const auto geo = writeFile("g.csv", "id,t,lat,lon,alt\nf,0,45.0,7.0,1000\nf,1,45.1,7.0,2000\n");
  ReadOptions options;
  options.altitudeScale = 3;
  const PolylineSet g = readTracks({geo}, options);
  ASSERT_EQ(g.lines.size(), 1u);
  EXPECT_NEAR(g.projection.centerLatDeg, 45.05, 1e-9);
  // 0.1 degree of latitude is about 11.1 km; altitudes scaled by 3 and in millimetres.
  EXPECT_NEAR(g.lines[0].points[1].y - g.lines[0].points[0].y, 11.119e6, 0.01e6);
  EXPECT_NEAR(g.lines[0].points[1].z, 6e6, 1);
  EXPECT_NE(g.projection.describe().find("equirectangular"), std::string::npos);
}

TEST(Readers, GeoJsonLineStringsAndMultiLineStrings) {
  const auto path = writeFile("t.geojson", R"({"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {"name": "one"},
     "geometry": {"type": "LineString", "coordinates": [[7.0, 45.0, 100], [7.1, 45.0, 200]]}},
    {"type": "Feature", "id": "two", "properties": {},
     "geometry": {"type": "MultiLineString", "coordinates": [[[7.0, 45.1], [7.0, 45.2]], [[7.2, 45.0], [7.3, 45.1]]]}},
    {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [7.0, 45.0]}}]})");
  const PolylineSet set = readTracks({path});
  ASSERT_EQ(set.lines.size(), 3u);
  EXPECT_EQ(set.lines[0].id, "one");
  EXPECT_EQ(set.lines[1].id, "two/0");
  EXPECT_EQ(set.lines[2].id, "two/1");
  EXPECT_NEAR(set.lines[0].points[1].z, 200e3, 1e-6);
}

TEST(Readers, MalformedInputNamesFileAndRecord) {
  const auto broken = writeFile("broken.json", R"([{"icao24": "a", "latitude": 1, )");
  std::string e = errorOf([&] { readTracks({broken}); });
  EXPECT_NE(e.find("broken.json"), std::string::npos) << e;
  EXPECT_NE(e.find("invalid JSON"), std::string::npos) << e;

  const auto badRecord = writeFile("bad_record.json", R"([
    {"icao24": "a", "timestamp": 0, "latitude": 45, "longitude": 7, "altitude": 1000},
    {"icao24": "a", "timestamp": 1, "latitude": "north", "longitude": 7, "altitude": 1000}])");
  e = errorOf([&] { readTracks({badRecord}); });
  EXPECT_NE(e.find("bad_record.json: record 1: 'latitude' is not a number"), std::string::npos) << e;

  const auto badCsv = writeFile("bad.csv", "id,t,x,y,z\na,0,0,0,0\na,1,nan,0,0\n");
  e = errorOf([&] { readTracks({badCsv}); });
  EXPECT_NE(e.find("bad.csv: line 3: field 'x' is not a finite number"), std::string::npos) << e;

  const auto emptyLine = writeFile("empty.geojson", R"({"type": "FeatureCollection", "features": [
    {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[1, 2], [3, 4]]}},
    {"type": "Feature", "geometry": {"type": "LineString", "coordinates": []}}]})");
  e = errorOf([&] { readTracks({emptyLine}); });
  EXPECT_NE(e.find("empty.geojson: record 1: empty line string"), std::string::npos) << e;

  const auto deep = writeFile("deep.json", std::string(200, '[') + std::string(200, ']'));
  e = errorOf([&] { readTracks({deep}); });
  EXPECT_NE(e.find("deep.json"), std::string::npos) << e;

  const auto header = writeFile("header.csv", "a,b,c\n");
  e = errorOf([&] { readTracks({header}); });
  EXPECT_NE(e.find("header.csv: line 1"), std::string::npos) << e;
}

// A finite altitude too large for millimetres (1e308 m times 1000) is refused, naming the track and point, in
// every geographic format: no infinite coordinate reaches the rasteriser's bounds.
TEST(Readers, AnAltitudeThatOverflowsInMillimetresIsRefused) {
  const auto csv = writeFile("high.csv", "id,t,lat,lon,alt\nf,0,45.0,7.0,1000\nf,1,45.1,7.0,1e308\n");
  std::string e = errorOf([&] { readTracks({csv}); });
  EXPECT_NE(e.find("track 'f', point 1"), std::string::npos) << e;
  EXPECT_NE(e.find("altitude 1e+308 m is out of range"), std::string::npos) << e;
  const auto geojson = writeFile("high.geojson", R"({"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {"id": "g"}, "geometry": {"type": "LineString",
     "coordinates": [[7, 45, 1e308], [7.1, 45, 0]]}}]})");
  e = errorOf([&] { readTracks({geojson}); });
  EXPECT_NE(e.find("point 0"), std::string::npos) << e;
  // The largest altitude that fits is still read.
  const auto fits = writeFile("fits.csv", "id,t,lat,lon,alt\nf,0,45.0,7.0,1e300\nf,1,45.1,7.0,0\n");
  EXPECT_NO_THROW(readTracks({fits}));
}

TEST(Readers, GzipBombIsRefused) {
  // 64 MiB of zeros compress to about 64 KiB: over a 16 MiB decoded limit.
  const std::string zeros(64u << 20, ' ');
  const auto path = scratchDir() / "bomb.json.gz";
  gzFile f = gzopen(path.string().c_str(), "wb9");
  gzwrite(f, zeros.data(), static_cast<unsigned>(zeros.size()));
  gzclose(f);
  ReadOptions options;
  options.maxFileBytes = 16u << 20;
  const std::string e = errorOf([&] { readTracks({path}, options); });
  EXPECT_NE(e.find("bomb.json.gz: decompressed data exceeds"), std::string::npos) << e;
}

TEST(NrrdWriter, RoundTripRawAndGzip) {
  const std::vector<Polyline> lines{{"a", {{0, 0, 0}, {30, 20, 10}, {10, 40, 5}}}};
  RasterOptions options;
  options.grid = {40, 30, 20};
  for (const VoxelType type : {VoxelType::kFloat32, VoxelType::kUint16}) {
    options.type = type;
    const RasterResult r = rasterize(lines, options);
    for (const bool gzip : {false, true}) {
      NrrdWriteOptions w;
      w.gzip = gzip;
      w.keyValues = {{"unveil_projection", "none"}};
      const auto path = scratchDir() / (std::string("rt_") + voxelTypeName(type) + (gzip ? "_gz" : "") + ".nrrd");
      writeNrrd(path, r.volume, w);
      const Volume back = loadNrrd(path);
      ASSERT_EQ(back.type(), type);
      EXPECT_EQ(back.dims().x, 40);
      EXPECT_EQ(back.dims().z, 20);
      EXPECT_NEAR(back.spacingMm().x, r.volume.spacingMm().x, 1e-5);
      ASSERT_EQ(back.bytes().size(), r.volume.bytes().size());
      EXPECT_TRUE(std::equal(back.bytes().begin(), back.bytes().end(), r.volume.bytes().begin()));
    }
  }
}

TEST(RasterizeCommand, WritesAVolumeTheLoaderReads) {
  const auto in = kSamples / "featured/belevingsvlucht.json.gz";
  const auto out = scratchDir() / "belevingsvlucht.nrrd";
  std::filesystem::remove(out);
  std::vector<std::string> words{"unveil", "rasterize", in.string(), "--out", out.string(), "--grid", "64x48x32",
                                 "--radius", "2", "--normalize", "log", "--type", "uint16", "--encoding", "gzip",
                                 "--altitude-scale", "10", "--unit", "m", "--quiet"};
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  ASSERT_EQ(runRasterizeCommand(static_cast<int>(argv.size()), argv.data()), 0);
  const Volume v = loadNrrd(out);
  EXPECT_EQ(v.type(), VoxelType::kUint16);
  EXPECT_EQ(v.dims().x, 64);
  EXPECT_EQ(v.dims().y, 48);
  EXPECT_EQ(v.dims().z, 32);
  std::ifstream header(out, std::ios::binary);
  std::string text(4096, '\0');
  header.read(text.data(), 4096);
  EXPECT_NE(text.find("unveil_projection:=equirectangular"), std::string::npos);

  // In millimetres this flight needs voxels over a kilometre: refused with a hint.
  words[words.size() - 2] = "mm";
  std::vector<char*> mmArgv;
  for (auto& w : words) mmArgv.push_back(w.data());
  EXPECT_EQ(runRasterizeCommand(static_cast<int>(mmArgv.size()), mmArgv.data()), 1);

  std::vector<std::string> bad{"unveil", "rasterize", in.string(), "--out", out.string(), "--grid", "64x48"};
  std::vector<char*> badArgv;
  for (auto& w : bad) badArgv.push_back(w.data());
  EXPECT_EQ(runRasterizeCommand(static_cast<int>(badArgv.size()), badArgv.data()), 2);
}

}  // namespace
}  // namespace unveil::vector

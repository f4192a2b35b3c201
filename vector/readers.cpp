// Track readers: bounded gzip inflation, guarded JSON parsing, CSV by header, and the local projection.
#include "vector/readers.h"

#include "vector/vtk_polydata.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string_view>

#include <zlib.h>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"
#include "protocol/json_guard.h"

namespace unveil::vector {

namespace {

constexpr double kMetresPerFoot = 0.3048;

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& what) {
  throw TrackReadError(path.string() + ": " + what);
}

[[noreturn]] void failRecord(const std::filesystem::path& path, std::size_t record, const std::string& what) {
  fail(path, "record " + std::to_string(record) + ": " + what);
}

std::string inflateBounded(const std::filesystem::path& path, const std::string& compressed, const ReadOptions& options) {
  // The decoded size is unknown up front (the gzip trailer's size is modulo 4 GiB and may lie), so the bound is
  // applied while inflating: at most maxFileBytes, and at most maxExpansionRatio times the compressed size.
  const double ratioBound = options.maxExpansionRatio * static_cast<double>(compressed.size());
  const std::size_t limit = static_cast<std::size_t>(std::min(static_cast<double>(options.maxFileBytes), ratioBound));
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) fail(path, "cannot start gzip decoder");
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(compressed.data()));
  zs.avail_in = static_cast<uInt>(compressed.size());
  std::string out;
  char buffer[1 << 16];
  while (true) {
    zs.next_out = reinterpret_cast<Bytef*>(buffer);
    zs.avail_out = sizeof(buffer);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    const std::size_t produced = sizeof(buffer) - zs.avail_out;
    if (out.size() + produced > limit) {
      inflateEnd(&zs);
      fail(path, "decompressed data exceeds " + std::to_string(limit) + " bytes (size or expansion-ratio limit)");
    }
    out.append(buffer, produced);
    if (rc == Z_STREAM_END) {
      if (zs.avail_in == 0) break;
      inflateReset(&zs);  // another gzip member follows
      continue;
    }
    if (rc != Z_OK) {
      inflateEnd(&zs);
      fail(path, "corrupt gzip data" + std::string(zs.msg ? std::string(" (") + zs.msg + ")" : ""));
    }
    if (zs.avail_in == 0 && produced == 0) {
      inflateEnd(&zs);
      fail(path, "truncated gzip data");
    }
  }
  inflateEnd(&zs);
  return out;
}

nlohmann::json parseJson(const std::filesystem::path& path, const std::string& text, const ReadOptions& options) {
  protocol::ProtocolLimits limits;
  limits.maxJsonDepth = options.maxJsonDepth;
  try {
    return protocol::parseJsonLimited(text, limits, options.maxFileBytes);
  } catch (const protocol::ProtocolError& e) {
    fail(path, std::string("invalid JSON: ") + e.what());
  }
}

bool endsWith(const std::string& s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string lowerName(const std::filesystem::path& path) {
  std::string name = path.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return name;
}

// A finite number, or nullopt for JSON null (a missing value in pandas dumps); anything else is an error.
std::optional<double> numberField(const std::filesystem::path& path, std::size_t record, const nlohmann::json& object,
                                  const char* key) {
  const auto it = object.find(key);
  if (it == object.end() || it->is_null()) return std::nullopt;
  if (!it->is_number()) failRecord(path, record, std::string("'") + key + "' is not a number");
  const double v = it->get<double>();
  if (!std::isfinite(v)) failRecord(path, record, std::string("'") + key + "' is not finite");
  return v;
}

std::string idField(const nlohmann::json& object, const char* key) {
  const auto it = object.find(key);
  if (it == object.end() || it->is_null()) return {};
  if (it->is_string()) return it->get<std::string>();
  return it->dump();
}

// Pandas "columns" orientation: {"field": {"0": v, "1": v, ...}, ...} -> a records list, rows in index order.
nlohmann::json columnsToRecords(const std::filesystem::path& path, const nlohmann::json& columns) {
  std::map<long long, nlohmann::json> rows;
  for (const auto& [field, values] : columns.items()) {
    if (!values.is_object()) {
      fail(path, "column-oriented JSON: column '" + field + "' is not an object of index -> value");
    }
    for (const auto& [index, value] : values.items()) {
      long long row = 0;
      const auto [end, ec] = std::from_chars(index.data(), index.data() + index.size(), row);
      if (ec != std::errc() || end != index.data() + index.size()) {
        fail(path, "column-oriented JSON: column '" + field + "' has a non-integer index '" + index + "'");
      }
      rows[row][field] = value;
    }
  }
  nlohmann::json records = nlohmann::json::array();
  for (auto& [row, record] : rows) records.push_back(std::move(record));
  return records;
}

bool looksLikeGeoJson(const nlohmann::json& doc) { return doc.is_object() && doc.contains("type") && doc["type"].is_string(); }

std::vector<GeoTrack> aircraftFromJson(const std::filesystem::path& path, const nlohmann::json& doc, double maxGapS,
                                       std::size_t* skipped) {
  const nlohmann::json records = doc.is_object() ? columnsToRecords(path, doc) : doc;
  if (!records.is_array()) fail(path, "expected a list of records or a column-oriented object");
  struct Stamped {
    double t;
    std::size_t order;
    GeoPoint p;
  };
  std::map<std::string, std::vector<Stamped>> byId;
  std::vector<std::string> order;
  std::size_t skip = 0;
  for (std::size_t i = 0; i < records.size(); ++i) {
    const nlohmann::json& r = records[i];
    if (!r.is_object()) failRecord(path, i, "is not an object");
    // One aircraft flies many flights (e.g. savan: one icao24, 17 callsigns): without a flight_id, a track is one
    // (icao24, callsign) pair, so separate flights are not joined by a straight line.
    std::string id = idField(r, "flight_id");
    if (id.empty()) {
      id = idField(r, "icao24");
      if (id.empty()) failRecord(path, i, "has neither 'flight_id' nor 'icao24'");
      const std::string callsign = idField(r, "callsign");
      if (!callsign.empty()) id += "/" + callsign;
    }
    const auto lat = numberField(path, i, r, "latitude");
    const auto lon = numberField(path, i, r, "longitude");
    const auto alt = numberField(path, i, r, "altitude");
    const auto t = numberField(path, i, r, "timestamp");
    if (!lat || !lon || !alt) {
      ++skip;
      continue;
    }
    if (std::abs(*lat) > 90 || std::abs(*lon) > 180) failRecord(path, i, "latitude/longitude out of range");
    auto [it, inserted] = byId.try_emplace(id);
    if (inserted) order.push_back(id);
    it->second.push_back({t.value_or(static_cast<double>(i)), i, GeoPoint{*lat, *lon, *alt * kMetresPerFoot}});
  }
  if (skipped) *skipped += skip;
  std::vector<GeoTrack> tracks;
  for (const std::string& id : order) {
    auto& points = byId[id];
    std::stable_sort(points.begin(), points.end(), [](const Stamped& a, const Stamped& b) { return a.t < b.t; });
    GeoTrack track{id, {}};
    int piece = 0;
    for (std::size_t k = 0; k < points.size(); ++k) {
      if (k > 0 && maxGapS > 0) {
        const double scale = std::abs(points[k].t) > kMillisecondTimestamps ? 1e-3 : 1.0;
        if ((points[k].t - points[k - 1].t) * scale > maxGapS) {
          tracks.push_back(std::move(track));
          track = GeoTrack{id + "#" + std::to_string(++piece), {}};
        }
      }
      track.points.push_back(points[k].p);
    }
    tracks.push_back(std::move(track));
  }
  if (tracks.empty()) fail(path, "no record has a position");
  return tracks;
}

GeoPoint geoJsonPosition(const std::filesystem::path& path, std::size_t feature, const nlohmann::json& position) {
  if (!position.is_array() || position.size() < 2 || position.size() > 4) {
    failRecord(path, feature, "a position must be [lon, lat] or [lon, lat, alt]");
  }
  double c[3] = {0, 0, 0};
  for (std::size_t k = 0; k < std::min<std::size_t>(3, position.size()); ++k) {
    if (!position[k].is_number()) failRecord(path, feature, "a coordinate is not a number");
    c[k] = position[k].get<double>();
    if (!std::isfinite(c[k])) failRecord(path, feature, "a coordinate is not finite");
  }
  if (std::abs(c[1]) > 90 || std::abs(c[0]) > 180) failRecord(path, feature, "longitude/latitude out of range");
  return GeoPoint{c[1], c[0], c[2]};
}

void addGeometry(const std::filesystem::path& path, std::size_t feature, const nlohmann::json& geometry,
                 const std::string& id, std::vector<GeoTrack>& out) {
  if (!geometry.is_object() || !geometry.contains("type")) failRecord(path, feature, "geometry has no 'type'");
  const std::string type = geometry["type"].is_string() ? geometry["type"].get<std::string>() : "";
  const auto line = [&](const nlohmann::json& coords, const std::string& lineId) {
    if (!coords.is_array()) failRecord(path, feature, "'coordinates' is not an array");
    if (coords.empty()) failRecord(path, feature, "empty line string");
    GeoTrack track{lineId, {}};
    for (const auto& position : coords) track.points.push_back(geoJsonPosition(path, feature, position));
    out.push_back(std::move(track));
  };
  if (type == "LineString") {
    line(geometry.value("coordinates", nlohmann::json()), id);
  } else if (type == "MultiLineString") {
    const nlohmann::json coords = geometry.value("coordinates", nlohmann::json());
    if (!coords.is_array() || coords.empty()) failRecord(path, feature, "MultiLineString without lines");
    for (std::size_t k = 0; k < coords.size(); ++k) line(coords[k], id + "/" + std::to_string(k));
  } else if (type == "GeometryCollection") {
    for (const auto& g : geometry.value("geometries", nlohmann::json::array())) addGeometry(path, feature, g, id, out);
  }
  // Points and polygons are not tracks: ignored.
}

std::vector<GeoTrack> geoJsonFromDoc(const std::filesystem::path& path, const nlohmann::json& doc) {
  std::vector<GeoTrack> tracks;
  const std::string type = doc["type"].get<std::string>();
  const auto feature = [&](std::size_t index, const nlohmann::json& f) {
    if (!f.is_object()) failRecord(path, index, "feature is not an object");
    std::string id = idField(f, "id");
    if (id.empty() && f.contains("properties") && f["properties"].is_object()) {
      for (const char* key : {"flight_id", "id", "name", "callsign", "icao24"}) {
        id = idField(f["properties"], key);
        if (!id.empty()) break;
      }
    }
    if (id.empty()) id = "feature" + std::to_string(index);
    if (!f.contains("geometry") || f["geometry"].is_null()) return;
    addGeometry(path, index, f["geometry"], id, tracks);
  };
  if (type == "FeatureCollection") {
    const auto& features = doc.value("features", nlohmann::json());
    if (!features.is_array()) fail(path, "FeatureCollection without a 'features' array");
    for (std::size_t i = 0; i < features.size(); ++i) feature(i, features[i]);
  } else if (type == "Feature") {
    feature(0, doc);
  } else {
    addGeometry(path, 0, doc, "geometry", tracks);
  }
  if (tracks.empty()) fail(path, "no LineString or MultiLineString geometry");
  return tracks;
}

std::vector<std::string_view> splitCsv(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    std::string_view f = line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.remove_prefix(1);
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t' || f.back() == '\r')) f.remove_suffix(1);
    fields.push_back(f);
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

struct CsvTracks {
  bool geographic = false;
  std::vector<GeoTrack> geo;     // lat, lon, alt when geographic
  std::vector<Polyline> metric;  // x, y, z in mm otherwise
};

CsvTracks readCsv(const std::filesystem::path& path, const std::string& text) {
  std::istringstream in(text);
  std::string line;
  std::size_t lineNo = 0;
  if (!std::getline(in, line)) fail(path, "empty CSV file");
  ++lineNo;
  const auto header = splitCsv(line);
  std::vector<std::string> names;
  for (auto h : header) {
    std::string n(h);
    std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    names.push_back(n);
  }
  CsvTracks result;
  const std::vector<std::string> kMetric{"id", "t", "x", "y", "z"}, kGeo{"id", "t", "lat", "lon", "alt"};
  if (names == kGeo) {
    result.geographic = true;
  } else if (names != kMetric) {
    fail(path, "line 1: header must be 'id,t,x,y,z' (millimetres) or 'id,t,lat,lon,alt' (degrees, metres)");
  }
  struct Row {
    double t;
    double v[3];
  };
  std::map<std::string, std::vector<Row>> byId;
  std::vector<std::string> order;
  while (std::getline(in, line)) {
    ++lineNo;
    if (line.empty() || line == "\r") continue;
    const auto fields = splitCsv(line);
    if (fields.size() != 5) fail(path, "line " + std::to_string(lineNo) + ": expected 5 fields");
    Row row{};
    for (int k = 0; k < 4; ++k) {
      const std::string_view f = fields[static_cast<std::size_t>(k + 1)];
      double value = 0;
      const auto [end, ec] = std::from_chars(f.data(), f.data() + f.size(), value);
      if (ec != std::errc() || end != f.data() + f.size() || !std::isfinite(value)) {
        fail(path, "line " + std::to_string(lineNo) + ": field '" + names[static_cast<std::size_t>(k + 1)] +
                       "' is not a finite number");
      }
      if (k == 0) row.t = value;
      else row.v[k - 1] = value;
    }
    if (result.geographic && (std::abs(row.v[0]) > 90 || std::abs(row.v[1]) > 180)) {
      fail(path, "line " + std::to_string(lineNo) + ": latitude/longitude out of range");
    }
    const std::string id(fields[0]);
    if (id.empty()) fail(path, "line " + std::to_string(lineNo) + ": empty id");
    auto [it, inserted] = byId.try_emplace(id);
    if (inserted) order.push_back(id);
    it->second.push_back(row);
  }
  if (order.empty()) fail(path, "no data rows");
  for (const std::string& id : order) {
    auto& rows = byId[id];
    std::stable_sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) { return a.t < b.t; });
    if (result.geographic) {
      GeoTrack track{id, {}};
      for (const Row& r : rows) track.points.push_back({r.v[0], r.v[1], r.v[2]});
      result.geo.push_back(std::move(track));
    } else {
      Polyline polyline{id, {}};
      for (const Row& r : rows) polyline.points.push_back({r.v[0], r.v[1], r.v[2]});
      result.metric.push_back(std::move(polyline));
    }
  }
  return result;
}

}  // namespace

std::string readTextFile(const std::filesystem::path& path, const ReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open");
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0);
  if (size > options.maxFileBytes) fail(path, "file exceeds " + std::to_string(options.maxFileBytes) + " bytes");
  std::string bytes(static_cast<std::size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(size));
  if (!in) fail(path, "read error");
  const bool gzip = bytes.size() >= 2 && static_cast<unsigned char>(bytes[0]) == 0x1f && static_cast<unsigned char>(bytes[1]) == 0x8b;
  return gzip ? inflateBounded(path, bytes, options) : bytes;
}

std::vector<GeoTrack> readAircraftJson(const std::filesystem::path& path, const ReadOptions& options, std::size_t* skipped) {
  return aircraftFromJson(path, parseJson(path, readTextFile(path, options), options), options.maxTimeGapS, skipped);
}

std::vector<GeoTrack> readGeoJson(const std::filesystem::path& path, const ReadOptions& options) {
  const nlohmann::json doc = parseJson(path, readTextFile(path, options), options);
  if (!looksLikeGeoJson(doc)) fail(path, "not GeoJSON (no top-level 'type')");
  return geoJsonFromDoc(path, doc);
}

PolylineSet projectTracks(const std::vector<GeoTrack>& tracks, const ReadOptions& options) {
  PolylineSet set;
  double latLo = 90, latHi = -90, lonLo = 180, lonHi = -180;
  for (const GeoTrack& t : tracks) {
    for (const GeoPoint& p : t.points) {
      latLo = std::min(latLo, p.latDeg);
      latHi = std::max(latHi, p.latDeg);
      lonLo = std::min(lonLo, p.lonDeg);
      lonHi = std::max(lonHi, p.lonDeg);
    }
  }
  Projection& proj = set.projection;
  proj.geographic = true;
  proj.centerLatDeg = (latLo + latHi) / 2;
  proj.centerLonDeg = (lonLo + lonHi) / 2;
  proj.mmPerMetre = options.mmPerMetre;
  proj.altitudeScale = options.altitudeScale;
  const double rad = std::numbers::pi / 180.0;
  const double cosLat = std::cos(proj.centerLatDeg * rad);
  for (const GeoTrack& t : tracks) {
    Polyline line{t.id, {}};
    line.points.reserve(t.points.size());
    for (const GeoPoint& p : t.points) {
      const PointMm q{proj.earthRadiusM * (p.lonDeg - proj.centerLonDeg) * rad * cosLat * proj.mmPerMetre,
                      proj.earthRadiusM * (p.latDeg - proj.centerLatDeg) * rad * proj.mmPerMetre,
                      p.altM * proj.altitudeScale * proj.mmPerMetre};
      // A finite altitude (1e308 m) can still overflow once scaled to millimetres.
      if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) {
        char altitude[32];
        std::snprintf(altitude, sizeof altitude, "%g", p.altM);
        throw TrackReadError("track '" + t.id + "', point " + std::to_string(line.points.size()) + ": altitude " +
                             altitude + " m is out of range once in millimetres");
      }
      line.points.push_back(q);
    }
    set.lines.push_back(std::move(line));
  }
  return set;
}

PolylineSet readTracks(const std::vector<std::filesystem::path>& paths, const ReadOptions& options) {
  if (paths.empty()) throw TrackReadError("no input files");
  std::vector<GeoTrack> geo;
  std::vector<Polyline> metric;
  std::size_t skipped = 0;
  for (const auto& path : paths) {
    const std::string name = lowerName(path);
    if (endsWith(name, ".csv") || endsWith(name, ".csv.gz")) {
      CsvTracks csv = readCsv(path, readTextFile(path, options));
      for (auto& t : csv.geo) geo.push_back(std::move(t));
      for (auto& l : csv.metric) metric.push_back(std::move(l));
    } else if (endsWith(name, ".json") || endsWith(name, ".json.gz") || endsWith(name, ".geojson") ||
               endsWith(name, ".geojson.gz")) {
      const nlohmann::json doc = parseJson(path, readTextFile(path, options), options);
      auto tracks = looksLikeGeoJson(doc) ? geoJsonFromDoc(path, doc)
                                          : aircraftFromJson(path, doc, options.maxTimeGapS, &skipped);
      for (auto& t : tracks) geo.push_back(std::move(t));
    } else if (endsWith(name, ".vtk")) {
      for (auto& l : readVtkPolyDataLines(path, readTextFile(path, options))) metric.push_back(std::move(l));
    } else {
      fail(path, "unknown track format (expected .csv, .json, .json.gz, .geojson or .vtk)");
    }
  }
  if (!geo.empty() && !metric.empty()) {
    throw TrackReadError("cannot mix geographic input with millimetre (x,y,z) input");
  }
  PolylineSet set;
  if (!geo.empty()) {
    set = projectTracks(geo, options);
  } else {
    set.lines = std::move(metric);
  }
  set.skippedRecords = skipped;
  return set;
}

}  // namespace unveil::vector

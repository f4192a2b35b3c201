// `unveil rasterize`: trajectory or streamline files -> density volume written as NRRD.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "app/cli_args.h"
#include "app/commands.h"
#include "render/volume/volume.h"
#include "vector/nrrd_writer.h"
#include "vector/rasterizer.h"
#include "vector/readers.h"

namespace unveil {

namespace {

constexpr const char* kRasterizeHelp = R"(usage: unveil rasterize INPUT... --out OUT.nrrd [options]

Turns polylines into a density volume (Gaussian tubes around every track) and writes it as NRRD.

  INPUT               .json/.json.gz aircraft dumps (pandas records or columns; altitude in ft),
                      .csv with header id,t,x,y,z (mm) or id,t,lat,lon,alt (deg, m),
                      .geojson/.json GeoJSON LineString / MultiLineString ([lon, lat, alt m])
                      .vtk VTK legacy PolyData LINES (ASCII or BINARY; coordinates in mm)
                      Geographic input is projected (local equirectangular around the data's centre).
  --out FILE          output NRRD
  --grid XxYxZ        voxels per axis (default 500x500x500)
  --radius R          Gaussian kernel radius in voxels, sigma = R/3 (default 3)
  --method M          auto, splat, separable or fft (default auto: on the CPU the cheapest by a cost
                      estimate, FFT only if it fits --max-gib; on the GPU the faster device path)
  --device D          auto, cpu or cuda (default auto: the GPU when the build has CUDA and a device is
                      present; splatting runs on the CPU only)
  --weight W          point, length or track (default length)
  --normalize N       log or linear (default linear)
  --type T            float32 or uint16 (default float32)
  --altitude-scale K  multiplies altitudes before projection (default 1)
  --unit U            mm, m or km: the unit of projected geographic coordinates, written to the volume as
                      its millimetres (default mm; a voxel may span at most 1e6 units, so regional data
                      needs m)
  --max-gap-s S       aircraft dumps: a silence longer than S seconds splits a track (default 900; 0: never)
  --encoding E        raw or gzip (default raw)
  --threads N         worker threads (default: all)
  --max-gib G         memory limit for the density grid in GiB (default 8)
  --quiet             no progress on stderr
)";

const std::map<std::string, int> kValued = {
    {"--out", 1},      {"--grid", 1}, {"--radius", 1},         {"--method", 1},   {"--weight", 1},
    {"--normalize", 1}, {"--type", 1}, {"--altitude-scale", 1}, {"--encoding", 1}, {"--threads", 1},
    {"--max-gib", 1}, {"--unit", 1}, {"--device", 1}, {"--max-gap-s", 1}};
const std::vector<std::string> kFlags = {"--quiet"};

Vec3i parseGrid(const std::string& text) {
  Vec3i dims{};
  int parsed[3] = {0, 0, 0};
  std::size_t start = 0;
  for (int axis = 0; axis < 3; ++axis) {
    const std::size_t sep = text.find('x', start);
    if ((axis < 2) == (sep == std::string::npos)) throw UsageError("--grid must look like 500x500x500");
    const std::string part = text.substr(start, sep == std::string::npos ? std::string::npos : sep - start);
    if (part.empty() || part.find_first_not_of("0123456789") != std::string::npos || part.size() > 6) {
      throw UsageError("--grid must look like 500x500x500");
    }
    parsed[axis] = std::stoi(part);
    if (parsed[axis] < 1) throw UsageError("--grid sizes must be positive");
    start = sep + 1;
  }
  dims.x = parsed[0];
  dims.y = parsed[1];
  dims.z = parsed[2];
  return dims;
}

template <typename T>
T pick(const CliArgs& args, const std::string& name, const std::map<std::string, T>& choices, T fallback) {
  const auto value = args.get(name);
  if (!value) return fallback;
  const auto it = choices.find(*value);
  if (it == choices.end()) {
    std::string names;
    for (const auto& [key, unused] : choices) names += (names.empty() ? "" : ", ") + key;
    throw UsageError(name + " must be one of " + names);
  }
  return it->second;
}

}  // namespace

int runRasterizeCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kRasterizeHelp, stdout);
      return 0;
    }
  }
  try {
    // Inputs are the arguments that are neither options nor option values; CliArgs sees the rest.
    std::vector<std::filesystem::path> inputs;
    std::vector<char*> optionArgv{argv[0], argv[1]};
    for (int i = 2; i < argc; ++i) {
      const std::string a = argv[i];
      if (const auto it = kValued.find(a); it != kValued.end()) {
        optionArgv.push_back(argv[i]);
        for (int k = 0; k < it->second && i + 1 < argc; ++k) optionArgv.push_back(argv[++i]);
      } else if (a.rfind("--", 0) == 0) {
        optionArgv.push_back(argv[i]);
      } else {
        inputs.emplace_back(a);
      }
    }
    const CliArgs args(static_cast<int>(optionArgv.size()), optionArgv.data(), 2, kValued, kFlags);
    if (inputs.empty()) throw UsageError("no INPUT files");
    const std::filesystem::path out = args.require("--out");

    vector::RasterOptions options;
    if (const auto grid = args.get("--grid")) options.grid = parseGrid(*grid);
    if (const auto radius = args.get("--radius")) options.radiusVoxels = args.toDouble("--radius", *radius);
    options.method = pick<vector::RasterMethod>(args, "--method",
                                                {{"auto", vector::RasterMethod::kAuto},
                                                 {"splat", vector::RasterMethod::kSplat},
                                                 {"separable", vector::RasterMethod::kSeparable},
                                                 {"fft", vector::RasterMethod::kFft}},
                                                vector::RasterMethod::kAuto);
    options.device = pick<vector::RasterDevice>(args, "--device",
                                                {{"auto", vector::RasterDevice::kAuto},
                                                 {"cpu", vector::RasterDevice::kCpu},
                                                 {"cuda", vector::RasterDevice::kCuda}},
                                                vector::RasterDevice::kAuto);
    // With --device auto, an explicit splat keeps to the CPU rather than failing on the GPU.
    if (options.device == vector::RasterDevice::kAuto && options.method == vector::RasterMethod::kSplat) {
      options.device = vector::RasterDevice::kCpu;
    }
    options.weight = pick<vector::RasterWeight>(args, "--weight",
                                                {{"point", vector::RasterWeight::kPoint},
                                                 {"length", vector::RasterWeight::kLength},
                                                 {"track", vector::RasterWeight::kTrack}},
                                                vector::RasterWeight::kLength);
    options.normalize = pick<vector::RasterNormalize>(
        args, "--normalize", {{"log", vector::RasterNormalize::kLog}, {"linear", vector::RasterNormalize::kLinear}},
        vector::RasterNormalize::kLinear);
    options.type = pick<VoxelType>(args, "--type", {{"float32", VoxelType::kFloat32}, {"uint16", VoxelType::kUint16}},
                                   VoxelType::kFloat32);
    const bool gzip = pick<bool>(args, "--encoding", {{"raw", false}, {"gzip", true}}, false);
    options.threads = args.getInt("--threads", 0, 0, 1024);
    if (const auto gib = args.get("--max-gib")) {
      const double g = args.toDouble("--max-gib", *gib);
      if (g <= 0 || g > 1024) throw UsageError("--max-gib must lie in (0, 1024]");
      options.limits.maxBytes = static_cast<std::uint64_t>(g * static_cast<double>(1ull << 30));
    }
    vector::ReadOptions readOptions;
    if (const auto k = args.get("--altitude-scale")) {
      readOptions.altitudeScale = args.toDouble("--altitude-scale", *k);
      if (readOptions.altitudeScale <= 0) throw UsageError("--altitude-scale must be positive");
    }
    if (const auto gap = args.get("--max-gap-s")) {
      readOptions.maxTimeGapS = args.toDouble("--max-gap-s", *gap);
      if (readOptions.maxTimeGapS < 0) throw UsageError("--max-gap-s must be 0 or positive");
    }
    readOptions.mmPerMetre = pick<double>(args, "--unit", {{"mm", 1000.0}, {"m", 1.0}, {"km", 0.001}}, 1000.0);
    const bool quiet = args.has("--quiet");
    const auto start = std::chrono::steady_clock::now();
    const auto elapsedS = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
    if (!quiet) {
      options.progress = [&](const std::string& stage, double fraction) {
        std::fprintf(stderr, "\rrasterize: %-12s %5.1f%%  %.1f s", stage.c_str(), fraction * 100.0, elapsedS());
        if (fraction >= 1.0) std::fputc('\n', stderr);
        std::fflush(stderr);
      };
    }

    const vector::PolylineSet set = vector::readTracks(inputs, readOptions);
    std::size_t points = 0;
    for (const auto& line : set.lines) points += line.points.size();
    if (!quiet) {
      std::fprintf(stderr, "rasterize: %zu tracks, %zu points (%zu records without a position skipped)\n",
                   set.lines.size(), points, set.skippedRecords);
    }
    const vector::RasterResult result = vector::rasterize(set.lines, options);

    vector::NrrdWriteOptions writeOptions;
    writeOptions.gzip = gzip;
    for (int a = 0; a < 3; ++a) writeOptions.originMm[a] = result.geometry.originMm[a];
    writeOptions.keyValues = {
        {"unveil_projection", set.projection.describe()},
        {"unveil_method", vector::rasterMethodName(result.methodUsed)},
        {"unveil_device", vector::rasterDeviceName(result.deviceUsed)},
        {"unveil_radius_voxels", std::to_string(options.radiusVoxels)},
        {"unveil_sigma_voxels", std::to_string(options.radiusVoxels / vector::kSigmaPerRadius)},
        {"unveil_tracks", std::to_string(set.lines.size())},
        {"unveil_points", std::to_string(points)},
        {"unveil_samples", std::to_string(result.sampleCount)},
        {"unveil_raw_max", std::to_string(result.rawMax)},
        {"unveil_normalize", args.get("--normalize").value_or("linear")},
        {"unveil_weight", args.get("--weight").value_or("length")},
        {"unveil_unit", args.get("--unit").value_or("mm")}};
    vector::writeNrrd(out, result.volume, writeOptions);
    if (!quiet) {
      std::fprintf(stderr, "rasterize: wrote %s (%s on %s, %d x %d x %d) in %.2f s\n", out.string().c_str(),
                   vector::rasterMethodName(result.methodUsed), vector::rasterDeviceName(result.deviceUsed),
                   result.geometry.dims.x, result.geometry.dims.y,
                   result.geometry.dims.z, elapsedS());
    }
    return 0;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kRasterizeHelp);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

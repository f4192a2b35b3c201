// `unveil scenario NAME`: builds (or finds cached) one of the ready scenario volumes and prints where it is.
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <string>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/scenarios.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

constexpr const char* kScenarioHelp = R"(usage: unveil scenario NAME [--out DIR] [options]

Builds a scenario volume as NRRD, or reuses the one already in DIR, and prints its path, the world position
(mm) of the feature it hides and what that is, as JSON on stdout. NAME is one of:

  baggage      the demo bag, with the ceramic shuriken hidden behind mugs (256^3)
  streamlines  streamlines through the carotid flow field, with a dense trefoil knot hidden in the strongest
               whirl (256^3)
  aircraft     the aircraft traffic samples over western and central Europe as a 500^3 density volume; the
               most looping flight (over 720 degrees of turning) is the target

  --out DIR      cache folder (default: $UNVEIL_SCENARIO_CACHE, else ~/.cache/unveil/scenarios)
  --grid N       voxels per axis instead of the scenario's own size
  --data DIR     shared data folder with flow/ and trajectories/ (default: $UNVEIL_SHARED_DATA_DIR, else
                 ../shared/data beside the source tree)
  --device D     auto, cpu or cuda: where the density is rasterised (default auto)
  --rebuild      build again even when DIR holds the volume
  --view FILE    also write a view description (800x600) that looks at the target through the lens; the
                 same view without "lens" goes to FILE with "-plain" before the extension
  --quiet        no progress on stderr
)";

// A transfer function's JSON form from rows of {value, r, g, b, opacity}.
nlohmann::json pointsTransferFunction(std::initializer_list<std::array<double, 5>> rows) {
  nlohmann::json points = nlohmann::json::array();
  for (const auto& r : rows) points.push_back({{"value", r[0]}, {"rgba", {r[1], r[2], r[3], r[4]}}});
  return {{"points", points}};
}

// Density volumes: faint streaks for single tracks, brighter for bundles, opaque red only near the maximum,
// where the hidden feature lies. The bag keeps its own preset.
nlohmann::json streamlineTransferFunction() {
  return pointsTransferFunction({{0.0, 0.0, 0.0, 0.0, 0.0},
                                 {0.3, 0.15, 0.3, 0.8, 0.0},
                                 {0.55, 0.2, 0.5, 1.0, 0.03},
                                 {0.8, 0.6, 0.9, 1.0, 0.12},
                                 {0.9, 1.0, 0.8, 0.3, 0.5},
                                 {1.0, 1.0, 0.15, 0.1, 1.0}});
}

// Air traffic is sparse: half of the occupied voxels lie below 0.05 and nine tenths below 0.35 of the log
// scale, the looping flight's orbits near 0.9; the ramp starts lower than for streamlines.
nlohmann::json trafficTransferFunction() {
  return pointsTransferFunction({{0.0, 0.0, 0.0, 0.0, 0.0},
                                 {0.05, 0.2, 0.4, 1.0, 0.0},
                                 {0.2, 0.3, 0.5, 1.0, 0.03},
                                 {0.5, 0.5, 0.9, 1.0, 0.1},
                                 {0.75, 1.0, 0.9, 0.4, 0.3},
                                 {0.88, 1.0, 0.3, 0.1, 0.9},
                                 {1.0, 1.0, 0.1, 0.1, 1.0}});
}

// Inside the lens: the single tracks fade out, the feature near the maximum stays.
nlohmann::json focusTransferFunction() {
  return pointsTransferFunction({{0.0, 0.0, 0.0, 0.0, 0.0},
                                 {0.7, 0.2, 0.5, 1.0, 0.0},
                                 {0.85, 0.6, 0.9, 1.0, 0.05},
                                 {0.92, 1.0, 0.8, 0.3, 0.6},
                                 {1.0, 1.0, 0.15, 0.1, 1.0}});
}

constexpr double kLensFovDegrees = 90.0;
constexpr double kDistancePerDiagonal = 1.3;
constexpr double kTrafficDistancePerDiagonal = 0.6;
constexpr double kStandoffPerFeatureRadius = 3.0;
constexpr double kTrafficStandoffPerFeatureRadius = 8.0;

// The camera looks at the target from outside the box (south-east and above), far enough to see all of it, so
// that whatever lies between the eye and the target hides it; the lens opens at the image centre on the target.
void writeViews(const std::filesystem::path& path, const ScenarioVolume& scenario) {
  const Volume volume = loadVolume(scenario.volumePath);
  const Vec3f extent = volume.extentMm();
  const double diagonal = std::sqrt(double(extent.x) * extent.x + double(extent.y) * extent.y + double(extent.z) * extent.z);
  const double dir[3] = {0.55, -0.7, 0.45};
  const double norm = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  const double* t = scenario.targetMm;
  // The traffic fills a small part of its box (Europe's air routes are thin next to the map): come closer.
  const bool traffic = scenario.name == "aircraft";
  const double distance = (traffic ? kTrafficDistancePerDiagonal : kDistancePerDiagonal) * diagonal;
  const nlohmann::json target{t[0], t[1], t[2]};
  nlohmann::json view{
      {"width", 800},
      {"height", 600},
      {"camera",
       {{"eye", {t[0] + distance * dir[0] / norm, t[1] + distance * dir[1] / norm, t[2] + distance * dir[2] / norm}},
        {"center", target},
        {"up", {0, 0, 1}},
        {"fovYDegrees", 40}}},
      {"transferFunction", scenario.name == "baggage" ? nlohmann::json{{"preset", "baggage"}}
                           : traffic                ? trafficTransferFunction()
                                                    : streamlineTransferFunction()},
      {"shading", {{"enabled", true}}},
      {"stepVoxels", 0.5}};
  std::filesystem::path plain = path;
  plain.replace_filename(path.stem().string() + "-plain" + path.extension().string());
  std::ofstream(plain) << view.dump(1) << "\n";
  // The target lies inside the occluding tracks, so no standoff clears the cone: the rays stop converging a few
  // feature radii in front of it, and inside the lens only the densest values stay visible.
  view["lens"] = {{"centerPx", {400, 300}}, {"radiusPx", 170}, {"target", target}, {"attraction", 1.0},
                  {"fovDegrees", kLensFovDegrees},
                  {"standoff", (traffic ? kTrafficStandoffPerFeatureRadius : kStandoffPerFeatureRadius) *
                                   scenario.featureRadiusMm},
                  {"falloff", "smooth"}, {"innerRadius", 0.8}};
  // Streamlines: inside the lens only the knot. Traffic: the orbits are a few voxels wide, so the lens keeps
  // the routes around them for context.
  if (scenario.name == "streamlines") view["lens"]["focusTransferFunction"] = focusTransferFunction();
  std::ofstream(path) << view.dump(1) << "\n";
  if (!std::ofstream(path, std::ios::app)) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

int runScenarioCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kScenarioHelp, stdout);
      return 0;
    }
  }
  try {
    if (argc < 3 || std::string(argv[2]).rfind("--", 0) == 0) throw UsageError("the first argument must be NAME");
    const std::string name = argv[2];
    const CliArgs args(argc, argv, 3, {{"--out", 1}, {"--grid", 1}, {"--data", 1}, {"--device", 1}, {"--view", 1}},
                       {"--rebuild", "--quiet"});
    ScenarioOptions options;
    options.cacheDir = args.get("--out").value_or(defaultScenarioCacheDir().string());
    options.dataDir = args.get("--data").value_or(defaultScenarioDataDir().string());
    options.gridEdge = args.getInt("--grid", 0, kMinScenarioGridEdge, kMaxScenarioGridEdge);
    const std::string device = args.get("--device").value_or("auto");
    if (device == "auto") options.device = vector::RasterDevice::kAuto;
    else if (device == "cpu") options.device = vector::RasterDevice::kCpu;
    else if (device == "cuda") options.device = vector::RasterDevice::kCuda;
    else throw UsageError("--device must be auto, cpu or cuda");
    options.rebuild = args.has("--rebuild");
    if (!args.has("--quiet")) {
      options.log = [](const std::string& line) { std::fprintf(stderr, "scenario: %s\n", line.c_str()); };
    }
    const ScenarioVolume v = prepareScenario(name, options);
    if (const auto view = args.get("--view")) writeViews(*view, v);
    const nlohmann::json out{{"scenario", v.name},
                             {"volume", v.volumePath.string()},
                             {"cached", v.fromCache},
                             {"targetMm", {v.targetMm[0], v.targetMm[1], v.targetMm[2]}},
                             {"featureRadiusMm", v.featureRadiusMm},
                             {"target", v.note}};
    std::printf("%s\n", out.dump(2).c_str());
    return 0;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kScenarioHelp);
    return 2;
  } catch (const ScenarioError& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

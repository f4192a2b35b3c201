// `unveil scenario NAME`: builds (or finds cached) one of the ready scenario volumes and prints where it is.
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/scenarios.h"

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
  --quiet        no progress on stderr
)";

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
    const CliArgs args(argc, argv, 3, {{"--out", 1}, {"--grid", 1}, {"--data", 1}, {"--device", 1}},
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
    const nlohmann::json out{{"scenario", v.name},
                             {"volume", v.volumePath.string()},
                             {"cached", v.fromCache},
                             {"targetMm", {v.targetMm[0], v.targetMm[1], v.targetMm[2]}},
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

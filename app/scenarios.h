// The three ready data sets (baggage, streamlines, aircraft): built once into a cache folder as NRRD, then reused.
#pragma once

#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "vector/rasterizer.h"

namespace unveil {

class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ScenarioOptions {
  std::filesystem::path dataDir;   // the shared data folder (flow/, trajectories/)
  std::filesystem::path cacheDir;  // where built volumes are kept
  int gridEdge = 0;                // voxels per axis; 0: the scenario's own size
  vector::RasterDevice device = vector::RasterDevice::kAuto;
  bool rebuild = false;            // ignore a cached volume
  std::function<void(const std::string&)> log;  // one line per step; may be empty
};

struct ScenarioVolume {
  std::string name;
  std::filesystem::path volumePath;  // NRRD in the cache
  bool fromCache = false;
  // The feature the scenario hides (the knot, the looping flight), in the volume's world millimetres.
  double targetMm[3] = {0, 0, 0};
  double featureRadiusMm = 0;  // its size, for framing it in a view
  std::string note;  // what the target is
};

// Default grid edges: the demo bag's size, a streamline volume, and the 500^3 traffic volume.
inline constexpr int kBaggageGridEdge = 256;
inline constexpr int kStreamlinesGridEdge = 256;
inline constexpr int kAircraftGridEdge = 500;
inline constexpr int kMinScenarioGridEdge = 16;
inline constexpr int kMaxScenarioGridEdge = 1024;

const std::vector<std::string>& scenarioNames();

// Throws ScenarioError for an unknown name, missing data or a bad grid edge (the message lists the names).
ScenarioVolume prepareScenario(const std::string& name, const ScenarioOptions& options);

// UNVEIL_SHARED_DATA_DIR if set, else ../shared/data beside the source tree.
std::filesystem::path defaultScenarioDataDir();
// UNVEIL_SCENARIO_CACHE if set, else $XDG_CACHE_HOME/unveil/scenarios, else ~/.cache/unveil/scenarios.
std::filesystem::path defaultScenarioCacheDir();

}  // namespace unveil

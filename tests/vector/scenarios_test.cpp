// Scenario volumes: unknown names fail with the list of known ones, small grids build, load and come from the cache
// the second time, and the streamline knot lies where the scenario says.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "app/scenarios.h"
#include "render/io/volume_loader.h"

namespace unveil {
namespace {

namespace fs = std::filesystem;

fs::path freshCache(const std::string& name) {
  std::random_device rd;
  const fs::path dir = fs::path(UNVEIL_TEST_OUTPUT_DIR) / ("scenario-" + name + "-" + std::to_string(rd()));
  fs::remove_all(dir);
  return dir;
}

TEST(Scenarios, UnknownNameFailsAndListsTheKnownOnes) {
  ScenarioOptions options;
  options.cacheDir = freshCache("unknown");
  try {
    prepareScenario("submarine", options);
    FAIL() << "expected a ScenarioError";
  } catch (const ScenarioError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("submarine"), std::string::npos) << what;
    for (const std::string& name : scenarioNames()) EXPECT_NE(what.find(name), std::string::npos) << what;
  }
  EXPECT_FALSE(fs::exists(options.cacheDir / "submarine-256.nrrd"));
}

TEST(Scenarios, GridEdgeOutsideTheLimitsIsRefused) {
  ScenarioOptions options;
  options.cacheDir = freshCache("edge");
  options.gridEdge = kMaxScenarioGridEdge + 1;
  EXPECT_THROW(prepareScenario("baggage", options), ScenarioError);
}

TEST(Scenarios, BaggageBuildsLoadsAndIsCached) {
  ScenarioOptions options;
  options.cacheDir = freshCache("baggage");
  options.gridEdge = 32;
  const ScenarioVolume first = prepareScenario("baggage", options);
  EXPECT_FALSE(first.fromCache);
  const Volume volume = loadVolume(first.volumePath);
  EXPECT_EQ(volume.dims().x, 32);
  EXPECT_EQ(volume.dims().z, 32);
  const ScenarioVolume second = prepareScenario("baggage", options);
  EXPECT_TRUE(second.fromCache);
  EXPECT_EQ(second.volumePath, first.volumePath);
  EXPECT_DOUBLE_EQ(second.targetMm[0], first.targetMm[0]);
  fs::remove_all(options.cacheDir);
}

TEST(Scenarios, StreamlineKnotIsTheDensestPlace) {
  ScenarioOptions options;
  options.dataDir = defaultScenarioDataDir();
  if (!fs::exists(options.dataDir / "flow/vtk-data/carotid.vtk")) GTEST_SKIP() << "no carotid field in " << options.dataDir;
  options.cacheDir = freshCache("streamlines");
  options.gridEdge = 48;
  options.device = vector::RasterDevice::kCpu;
  const ScenarioVolume s = prepareScenario("streamlines", options);
  const Volume v = loadVolume(s.volumePath);
  const Vec3f spacing = v.spacingMm();
  const float sp[3] = {spacing.x, spacing.y, spacing.z};
  int voxel[3];
  const int dims[3] = {v.dims().x, v.dims().y, v.dims().z};
  for (int a = 0; a < 3; ++a) {
    voxel[a] = static_cast<int>(s.targetMm[a] / sp[a]);
    ASSERT_GE(voxel[a], 0);
    ASSERT_LT(voxel[a], dims[a]);
  }
  // Log-normalised: the knot (several copies laid over the strongest whirl) holds the maximum nearby.
  float nearMax = 0;
  for (int dz = -2; dz <= 2; ++dz) {
    for (int dy = -2; dy <= 2; ++dy) {
      for (int dx = -2; dx <= 2; ++dx) {
        nearMax = std::max(nearMax, v.rawAt(voxel[0] + dx, voxel[1] + dy, voxel[2] + dz));
      }
    }
  }
  EXPECT_GT(nearMax, 0.9f * v.valueMax());
  fs::remove_all(options.cacheDir);
}

}  // namespace
}  // namespace unveil

// The lens path grid solved on the card against the CPU's: the same cell classes and multipliers everywhere,
// the same costs on the cheapest path, the same traced cells, and so the same waypoints.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/demo/gap_scenes.h"
#include "render/lens/lens_path.h"
#include "render/lens/lens_path_grid.h"
#include "render/view/transfer_function_points.h"

namespace unveil {
namespace {

// Both sides solve the same integer shortest-path problem, and the waypoints come from the same host code: they
// are expected to be equal; this is the most they may differ by before the test calls it a failure.
constexpr float kWaypointToleranceMm = 1e-4f;

Volume holesVolume(VoxelType type, int n) {
  Volume v(type, Vec3i{n, n, n}, Vec3f{1.f, 1.f, 1.f});
  const float high = type == VoxelType::kUint8 ? 200.f : (type == VoxelType::kUint16 ? 50000.f : 0.8f);
  v.setValueRange(0.f, type == VoxelType::kUint8 ? 255.f : (type == VoxelType::kUint16 ? 65535.f : 1.f));
  const float c = 0.5f * static_cast<float>(n);
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f};
        bool solid = length(p - Vec3f{c, 0.66f * static_cast<float>(n), c}) < 0.1f * static_cast<float>(n);
        // Two plates with holes on opposite sides of the axis.
        const float y0 = 0.2f * static_cast<float>(n), y1 = 0.42f * static_cast<float>(n);
        if (p.y > y0 && p.y < y0 + 3.f && std::hypot(p.x - c - 0.25f * static_cast<float>(n), p.z - c) > 3.5f) solid = true;
        if (p.y > y1 && p.y < y1 + 3.f && std::hypot(p.x - c + 0.22f * static_cast<float>(n), p.z - c) > 3.5f) solid = true;
        if (solid) v.setRaw(x, y, z, high);
      }
  return v;
}

TransferFunction opaque() {
  const Vec4f color{1.f, 0.8f, 0.5f, 0.9f};
  return {{{0.f, Vec4f{0, 0, 0, 0}}, {0.39f, Vec4f{0, 0, 0, 0}}, {0.4f, color}, {1.f, color}}};
}

class GpuLensPath : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!cudaBackendAvailable()) GTEST_SKIP() << "no CUDA device";
    cuda_ = makeCudaBackend(0);
  }

  // Solves the problem on both sides and compares what the search reads of the fields.
  void expectSameField(const std::string& name, const LoadedVolume& volume, const LensPathGridProblem& problem) {
    const LensPathGridField cpu = solveLensPathGridCpu(volume.volume, problem);
    const LensPathGridField gpu = cuda_->solveLensPathGrid(volume, problem);
    ASSERT_EQ(gpu.levels.size(), cpu.levels.size()) << name;
    std::size_t levelDiffers = 0, multiplierDiffers = 0;
    for (std::size_t i = 0; i < cpu.levels.size(); ++i) {
      levelDiffers += cpu.levels[i] != gpu.levels[i];
      multiplierDiffers += cpu.multipliers[i] != gpu.multipliers[i];
    }
    EXPECT_EQ(levelDiffers, 0u) << name;
    EXPECT_EQ(multiplierDiffers, 0u) << name;
    EXPECT_EQ(gpu.goalCost, cpu.goalCost) << name;
    const std::vector<std::uint32_t> a = tracePathCells(problem, cpu), b = tracePathCells(problem, gpu);
    EXPECT_EQ(a, b) << name;
    for (std::uint32_t cell : a) EXPECT_EQ(cpu.costs[cell], gpu.costs[cell]) << name << " cell " << cell;
    // The card's field is exact everywhere: never above the CPU's, which is exact or an upper bound.
    std::size_t above = 0;
    for (std::size_t i = 0; i < cpu.costs.size(); ++i) above += gpu.costs[i] > cpu.costs[i];
    EXPECT_EQ(above, 0u) << name;
    std::printf("%s: %u cells of %d voxels, goal cost %u, %zu path cells, %llu GPU rounds\n", name.c_str(),
                problem.cellCount(), problem.grid.cellVoxels, cpu.goalCost, a.size(),
                static_cast<unsigned long long>(gpu.work));
  }

  std::unique_ptr<RenderBackend> cuda_;
};

TEST_F(GpuLensPath, FieldsMatchTheCpuForEveryVoxelType) {
  for (VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    const LoadedVolume volume("holes", holesVolume(type, 64));
    const Vec3f eye{32, -150, 32}, target{32, 0.66f * 64.f - 6.5f, 32};
    const LensPathProbe probe =
        makeLensPathProbe(volume.volume, &volume.ranges, bakeTransferFunction(opaque()), target, normalize(target - eye));
    for (float widen : {1.f, LensPathGridLimits::kRetryWiden}) {
      expectSameField(std::string("holes-") + voxelTypeName(type) + "-widen" + std::to_string(int(widen)), volume,
                      makeLensPathGridProblem(probe, eye, target, widen));
    }
  }
}

TEST_F(GpuLensPath, FieldsMatchOnTheDemoBagWithCoarseCells) {
  const LoadedVolume bag("demo", makeDemoBag(192));
  const CameraSettings camera = demoBagDefaultCamera();
  const Vec3f target = demoBagLayout().visibleTip;
  const Vec3f eye = orbitAboutCenter(camera, 20.f, 5.f).eye;
  const LensPathProbe probe = makeLensPathProbe(bag.volume, &bag.ranges, bakeTransferFunction(transferFunctionPreset("baggage")),
                                                target, normalize(target - eye));
  for (float widen : {1.f, LensPathGridLimits::kMaxWiden}) {
    expectSameField("demo-bag-widen" + std::to_string(int(widen)), bag, makeLensPathGridProblem(probe, eye, target, widen));
  }
}

TEST_F(GpuLensPath, ChosenPathsAreTheSame) {
  const LoadedVolume volume("holes", holesVolume(VoxelType::kUint16, 64));
  LensPathRequest request;
  request.eyeMm = {32, -150, 32};
  request.targetMm = {32, 0.66f * 64.f - 6.5f, 32};
  const LensPath cpu = chooseLensPath(volume, opaque(), request);
  const LensPath gpu = chooseLensPath(volume, opaque(), request, lensPathGridSolverOn(*cuda_, volume));
  ASSERT_EQ(cpu.kind, LensPathKind::kSearched);
  EXPECT_EQ(gpu.kind, cpu.kind);
  ASSERT_EQ(gpu.waypoints.size(), cpu.waypoints.size());
  for (std::size_t i = 0; i < cpu.waypoints.size(); ++i) {
    EXPECT_LE(length(gpu.waypoints[i] - cpu.waypoints[i]), kWaypointToleranceMm) << "waypoint " << i;
  }
  // The gap scenes' orbit with the card solving: the same shares.
  const GapScene scene = makeGapScene(GapSceneSpec{GapSceneKind::kSphereLayers, 2, Vec3f{0, -1, 0}, 64, 2.5f});
  GapOrbitSettings settings;
  settings.yawDegrees = {20.f};
  settings.pitchDegrees = {20.f};
  settings.straightToo = false;
  const LoadedVolume loaded("spheres", scene.withTarget);
  const GapOrbitResult a = measureGapOrbit(scene, settings), b = measureGapOrbit(scene, settings, lensPathGridSolverOn(*cuda_, loaded));
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t i = 0; i < a.steps.size(); ++i) {
    EXPECT_EQ(a.steps[i].kind, b.steps[i].kind);
    EXPECT_EQ(a.steps[i].autoShare, b.steps[i].autoShare);
  }
}

TEST_F(GpuLensPath, ASealedTargetIsUnreachedOnBoth) {
  Volume v(VoxelType::kUint8, Vec3i{48, 48, 48}, Vec3f{1, 1, 1});
  v.setValueRange(0.f, 255.f);
  for (int z = 0; z < 48; ++z)
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 48; ++x) {
        const Vec3f d = Vec3f{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f} - Vec3f{24, 32, 24};
        const float box = std::max({std::fabs(d.x), std::fabs(d.y), std::fabs(d.z)});
        if (length(d) < 5.f || (box > 9.f && box < 12.f)) v.setRaw(x, y, z, 200.f);
      }
  const LoadedVolume volume("sealed", std::move(v));
  const Vec3f eye{24, -120, 24}, target{24, 27.5f, 24};
  const LensPathProbe probe = makeLensPathProbe(volume.volume, &volume.ranges, bakeTransferFunction(opaque()), target, Vec3f{0, 1, 0});
  const LensPathGridProblem problem = makeLensPathGridProblem(probe, eye, target);
  EXPECT_EQ(cuda_->solveLensPathGrid(volume, problem).goalCost, kPathUnreached);
  EXPECT_EQ(solveLensPathGridCpu(volume.volume, problem).goalCost, kPathUnreached);
}

}  // namespace
}  // namespace unveil

// The CPU's finest skipping and shading tables: cell maxima, clear-cell distances, precomputed normals, and the
// renders that use them against renders without them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <stdexcept>

#include "render/backend.h"
#include "render/volume/host_sampler.h"
#include "render/demo/demo_bag.h"
#include "render/volume/normal_volume.h"
#include "render/volume/skip_grid.h"
#include "render/view/transfer_function_points.h"
#include "tests/render/render_test_util.h"

namespace unveil {
namespace {

Volume randomVolume(VoxelType type, Vec3i dims, unsigned seed, float sparseShare = 1.f) {
  Volume v(type, dims, Vec3f{1.f, 0.8f, 1.2f});
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  const float top = type == VoxelType::kUint8 ? 255.f : type == VoxelType::kUint16 ? 65535.f : 1.f;
  for (int z = 0; z < dims.z; ++z)
    for (int y = 0; y < dims.y; ++y)
      for (int x = 0; x < dims.x; ++x) {
        const float u = unit(random) < sparseShare ? unit(random) : 0.f;
        v.setRaw(x, y, z, type == VoxelType::kFloat32 ? u : std::floor(u * top));
      }
  v.setValueRange(0.f, top);
  return v;
}

// The largest normalised value of the trilinear cell at (x, y, z), the far corners clamped.
float cellMaxBruteForce(const Volume& v, int x, int y, int z) {
  const Vec3i d = v.dims();
  float m = -INFINITY;
  for (int dz = 0; dz <= 1; ++dz)
    for (int dy = 0; dy <= 1; ++dy)
      for (int dx = 0; dx <= 1; ++dx) {
        m = std::max(m, v.normalizedAt(std::min(x + dx, d.x - 1), std::min(y + dy, d.y - 1), std::min(z + dz, d.z - 1)));
      }
  return m;
}

TEST(CellMaxima, EveryLevelBoundsItsCellFromAboveByLessThanTwoLevels) {
  for (VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    const Volume v = randomVolume(type, Vec3i{9, 7, 5}, 3);
    const CellMaxima cells = computeCellMaxima(v);
    ASSERT_EQ(cells.levels.size(), v.voxelCount());
    for (int z = 0; z < 5; ++z)
      for (int y = 0; y < 7; ++y)
        for (int x = 0; x < 9; ++x) {
          const float m = cellMaxBruteForce(v, x, y, z);
          const int level = cells.levels[v.index(x, y, z)];
          ASSERT_GE(static_cast<float>(level), m * kCellLevels) << x << " " << y << " " << z;
          ASSERT_LT(static_cast<float>(level), m * kCellLevels + 2.f) << x << " " << y << " " << z;
        }
  }
}

TEST(CellMaxima, ClearLevelSeparatesValuesBelowTheFirstVisibleOne) {
  EXPECT_EQ(clearCellLevel(-INFINITY), 0);
  EXPECT_EQ(clearCellLevel(0.f), 0);
  EXPECT_EQ(clearCellLevel(std::nanf("")), 0);
  EXPECT_EQ(clearCellLevel(INFINITY), kCellLevels + 1);
  EXPECT_EQ(clearCellLevel(1.f), kCellLevels);  // the top level is never clear while anything is visible
  int previous = 0;
  for (int i = 1; i <= 1000; ++i) {
    const float visibleFrom = static_cast<float>(i) / 1000.f;
    const int level = clearCellLevel(visibleFrom);
    EXPECT_GE(level, previous);
    previous = level;
    // A cell below the level holds values below visibleFrom.
    EXPECT_LT(static_cast<float>(level - 1) / kCellLevels, visibleFrom) << visibleFrom;
    // And the level is not needlessly low: a level two below visibleFrom's is clear.
    EXPECT_GE(static_cast<float>(level + 1), visibleFrom * kCellLevels) << visibleFrom;
  }
  // On real cells: everything in a cell below the level is below visibleFrom.
  const Volume v = randomVolume(VoxelType::kUint16, Vec3i{8, 8, 8}, 5);
  const CellMaxima cells = computeCellMaxima(v);
  for (float visibleFrom : {0.3f, 0.7f, 0.95f}) {
    const int level = clearCellLevel(visibleFrom);
    int clear = 0;
    for (int z = 0; z < 8; ++z)
      for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 8; ++x) {
          if (cells.levels[v.index(x, y, z)] >= level) continue;
          ++clear;
          ASSERT_LT(cellMaxBruteForce(v, x, y, z), visibleFrom);
        }
    EXPECT_GT(clear, 0) << visibleFrom;
  }
}

TEST(CellMaxima, ClearDistanceIsTheChessboardDistanceToTheNearestCellAtTheLevel) {
  const Vec3i dims{17, 11, 9};
  const Volume v = randomVolume(VoxelType::kUint8, dims, 7, 0.004f);
  const CellMaxima cells = computeCellMaxima(v);
  const int level = clearCellLevel(0.5f);
  const auto distances = clearCellDistances(cells, level);
  ASSERT_EQ(distances.size(), cells.levels.size());
  const int n = dims.x * dims.y * dims.z;
  auto coords = [&](int i) { return Vec3i{i % dims.x, (i / dims.x) % dims.y, i / (dims.x * dims.y)}; };
  int largest = 0, seeds = 0;
  for (int j = 0; j < n; ++j) seeds += cells.levels[static_cast<std::size_t>(j)] >= level ? 1 : 0;
  ASSERT_GT(seeds, 0);
  ASSERT_LT(seeds, n / 4);
  for (int i = 0; i < n; ++i) {
    int expected = kMaxClearDistance;
    for (int j = 0; j < n; ++j) {
      if (cells.levels[static_cast<std::size_t>(j)] < level) continue;
      const Vec3i a = coords(i), b = coords(j);
      expected = std::min(expected, std::max({std::abs(a.x - b.x), std::abs(a.y - b.y), std::abs(a.z - b.z)}));
    }
    ASSERT_EQ(distances[static_cast<std::size_t>(i)], expected) << "cell " << i;
    largest = std::max(largest, expected);
  }
  EXPECT_GT(largest, 2);
  // Nothing at the level: every cell takes the cap; everything at it: zero everywhere.
  for (std::uint8_t d : clearCellDistances(cells, kCellLevels + 1)) ASSERT_EQ(d, kMaxClearDistance);
  for (std::uint8_t d : clearCellDistances(cells, 0)) ASSERT_EQ(d, 0);
}

TEST(CellMaxima, LoadedVolumeKeepsRecentDistanceTables) {
  const LoadedVolume loaded("random", randomVolume(VoxelType::kUint8, Vec3i{6, 5, 4}, 9));
  const auto first = loaded.clearDistances(100);
  EXPECT_EQ(loaded.clearDistances(100), first);  // the same table, not a new one
  for (int level = 1; level <= static_cast<int>(LoadedVolume::kClearDistanceCacheSize); ++level) {
    loaded.clearDistances(level);
  }
  const auto again = loaded.clearDistances(100);  // evicted by then: computed afresh, with the same values
  EXPECT_NE(again, first);
  EXPECT_EQ(*again, *first);
}

// What a device's resident copies key on: a volume built in the storage of a freed one (as the stack or the heap
// reuse it) is another volume, whose copies must be uploaded afresh.
TEST(LoadedVolumeSerial, AVolumeBuiltWhereAFreedOneWasIsAnother) {
  alignas(LoadedVolume) unsigned char storage[sizeof(LoadedVolume)];
  auto* first = new (storage) LoadedVolume("a", randomVolume(VoxelType::kUint8, Vec3i{4, 4, 4}, 1));
  const std::uint64_t firstSerial = first->serial;
  first->~LoadedVolume();
  auto* second = new (storage) LoadedVolume("a", randomVolume(VoxelType::kUint16, Vec3i{4, 4, 4}, 1));
  EXPECT_EQ(static_cast<void*>(second), static_cast<void*>(first));
  EXPECT_NE(second->serial, firstSerial);
  EXPECT_NE(second->serial, 0u);
  second->~LoadedVolume();
  const LoadedVolume a("a", randomVolume(VoxelType::kUint8, Vec3i{2, 2, 2}, 2)), b("a", randomVolume(VoxelType::kUint8, Vec3i{2, 2, 2}, 2));
  EXPECT_NE(a.serial, b.serial);
}

RenderView demoView(bool withLens, bool focusTransferFunction, bool shading) {
  RenderView view;
  view.width = 160;
  view.height = 120;
  view.camera = demoBagDefaultCamera();
  view.shading.enabled = shading ? 1 : 0;
  if (withLens) {
    LensSettings lens;
    lens.centerPx = {96, 64};
    lens.radiusPx = 40;
    lens.target = demoBagLayout().shurikenCenter;
    lens.standoffMm = 30.f;
    // A focus function that starts lower than the baggage palette, so the lens has its own clear level.
    if (focusTransferFunction) lens.focusTransferFunction = test::stepTransferFunction(0.05f, Vec4f{1, 1, 1, 0.05f});
    view.lens = lens;
  }
  return view;
}

TEST(CellSkipping, ClearCellsChangeNoPixelAndSaveFetches) {
  const LoadedVolume bag("bag", makeDemoBag(64));
  CpuRenderer renderer;
  for (int variant = 0; variant < 3; ++variant) {
    RenderView view = demoView(variant > 0, variant > 1, false);
    view.emptySpaceSkipping = false;
    ImageRgba8 full, skipped;
    const RenderStats s0 = renderer.render(bag.volume, prepareFrame(bag.volume, &bag.ranges, view), full);
    view.emptySpaceSkipping = true;
    const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, view);
    const auto distances = bag.clearDistances(clearCellLevel(frame.params.transferFunction.visibleFrom));
    const auto focusDistances = bag.clearDistances(clearCellLevel(frame.params.focusTransferFunction.visibleFrom));
    if (variant == 2) {
      ASSERT_NE(clearCellLevel(frame.params.focusTransferFunction.visibleFrom), clearCellLevel(frame.params.transferFunction.visibleFrom));
    }
    CpuVolumeTables tables;
    tables.clearDistances = distances.get();
    tables.focusClearDistances = focusDistances.get();
    const RenderStats s1 = renderer.render(bag.volume, frame, skipped, tables);
    EXPECT_EQ(skipped.pixels, full.pixels) << "variant " << variant;
    EXPECT_LT(s1.samples * 3, s0.samples) << "variant " << variant;
  }
}

TEST(CellSkipping, TheBackendUsesTheTablesAndGivesTheSameImage) {
  const LoadedVolume bag("bag", makeDemoBag(64));
  const auto backend = makeCpuBackend(0, GradientMode::kCentralDifferences);
  CpuRenderer renderer;
  const RenderView view = demoView(true, true, false);
  const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, view);
  ImageRgba8 viaBackend, plain;
  const RenderStats s1 = backend->render(bag, frame, viaBackend);
  const RenderStats s0 = renderer.render(bag.volume, frame, plain);
  EXPECT_EQ(viaBackend.pixels, plain.pixels);
  EXPECT_LT(s1.samples, s0.samples);
}

TEST(CellSkipping, TablesOfAnotherVolumeAreRefused) {
  const LoadedVolume small("small", makeDemoBag(24));
  const LoadedVolume bag("bag", makeDemoBag(32));
  CpuRenderer renderer;
  const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, demoView(false, false, true));
  ImageRgba8 image;
  const auto distances = small.clearDistances(10);
  CpuVolumeTables wrongDistances;
  wrongDistances.clearDistances = distances.get();
  EXPECT_THROW(renderer.render(bag.volume, frame, image, wrongDistances), std::invalid_argument);
  CpuVolumeTables wrongNormals;
  wrongNormals.normals = &small.unitNormals();
  EXPECT_THROW(renderer.render(bag.volume, frame, image, wrongNormals), std::invalid_argument);
}

TEST(CpuCodePaths, PortableAndBestGiveTheSameImageUpToRounding) {
#if defined(__x86_64__) && defined(__GNUC__)
  if (!__builtin_cpu_supports("x86-64-v3")) GTEST_SKIP() << "this processor runs the portable code only";
#else
  GTEST_SKIP() << "only x86-64 builds have a second code path";
#endif
  const LoadedVolume bag("bag", makeDemoBag(64));
  CpuRenderer best(0, CpuCodePath::kBest), portable(0, CpuCodePath::kPortable);
  for (bool shading : {false, true}) {
    const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, demoView(true, false, shading));
    CpuVolumeTables tables;
    tables.normals = &bag.unitNormals();
    ImageRgba8 a, b;
    best.render(bag.volume, frame, a, tables);
    portable.render(bag.volume, frame, b, tables);
    int worst = 0;
    for (int y = 0; y < a.height; ++y)
      for (int x = 0; x < a.width; ++x) worst = std::max(worst, test::maxChannelDiff(a, b, x, y));
    EXPECT_LE(worst, 2) << "shading " << shading;
  }
}

TEST(UnitNormals, FollowTheGradientAndVanishOnFlatData) {
  // A ramp along y (spacing 0.8 mm) gives +y normals; a constant volume gives none.
  Volume ramp(VoxelType::kFloat32, Vec3i{5, 6, 4}, Vec3f{1.f, 0.8f, 1.2f});
  Volume flat(VoxelType::kFloat32, Vec3i{5, 6, 4}, Vec3f{1.f, 0.8f, 1.2f});
  for (int z = 0; z < 4; ++z)
    for (int y = 0; y < 6; ++y)
      for (int x = 0; x < 5; ++x) {
        ramp.setRaw(x, y, z, static_cast<float>(y));
        flat.setRaw(x, y, z, 2.f);
      }
  ramp.setValueRange(0.f, 5.f);
  flat.setValueRange(0.f, 5.f);
  const auto normals = computeUnitNormals(ramp);
  ASSERT_EQ(normals.size(), ramp.voxelCount());
  for (const PackedNormal& n : normals) {
    EXPECT_EQ(n.x, 0);
    EXPECT_EQ(n.y, static_cast<std::int8_t>(kNormalScale));
    EXPECT_EQ(n.z, 0);
  }
  for (const PackedNormal& n : computeUnitNormals(flat)) EXPECT_EQ(n.x | n.y | n.z, 0);
}

TEST(UnitNormals, TheSamplerInterpolatesThemLikeTheValues) {
  const Volume v = randomVolume(VoxelType::kUint16, Vec3i{6, 5, 7}, 13);
  const auto normals = computeUnitNormals(v);
  HostSampler<std::uint16_t> sampler = makeHostSampler<std::uint16_t>(v);
  sampler.normals = normals.data();
  auto unpacked = [&](int x, int y, int z) {
    const PackedNormal& n = normals[v.index(std::clamp(x, 0, 5), std::clamp(y, 0, 4), std::clamp(z, 0, 6))];
    return Vec3f{static_cast<float>(n.x), static_cast<float>(n.y), static_cast<float>(n.z)} / kNormalScale;
  };
  std::mt19937 random(17);
  std::uniform_real_distribution<float> coordinate(-0.5f, 7.5f);
  for (int i = 0; i < 500; ++i) {
    const Vec3f p{std::min(coordinate(random), 6.f), std::min(coordinate(random), 5.f), coordinate(random)};
    // The trilinear blend of the eight neighbours, written out, clamped to the edge as the values are.
    const float x = p.x - 0.5f, y = p.y - 0.5f, z = p.z - 0.5f;
    const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y)),
              iz = static_cast<int>(std::floor(z));
    const float tx = x - static_cast<float>(ix), ty = y - static_cast<float>(iy), tz = z - static_cast<float>(iz);
    Vec3f expected{0, 0, 0};
    for (int dz = 0; dz <= 1; ++dz)
      for (int dy = 0; dy <= 1; ++dy)
        for (int dx = 0; dx <= 1; ++dx) {
          const float w = (dx ? tx : 1.f - tx) * (dy ? ty : 1.f - ty) * (dz ? tz : 1.f - tz);
          expected += unpacked(ix + dx, iy + dy, iz + dz) * w;
        }
    const Vec3f got = sampler.gradient(p, v.spacingMm());
    ASSERT_NEAR(got.x, expected.x, 1e-5f);
    ASSERT_NEAR(got.y, expected.y, 1e-5f);
    ASSERT_NEAR(got.z, expected.z, 1e-5f);
  }
}

TEST(UnitNormals, ShadingWithThemStaysCloseToCentralDifferences) {
  const LoadedVolume bag("bag", makeDemoBag(96));
  const auto precomputed = makeCpuBackend(0, GradientMode::kPrecomputed);
  const auto central = makeCpuBackend(0, GradientMode::kCentralDifferences);
  const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, demoView(true, false, true));
  ImageRgba8 a, b;
  precomputed->render(bag, frame, a);
  central->render(bag, frame, b);
  double sum = 0.0;
  int differ = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      const int d = test::maxChannelDiff(a, b, x, y);
      sum += d;
      differ += d > 0 ? 1 : 0;
    }
  const double mean = sum / (a.width * a.height);
  EXPECT_GT(differ, 0);    // they are different normals
  EXPECT_LT(mean, 4.0);    // but the same surfaces, lit alike
}

}  // namespace
}  // namespace unveil

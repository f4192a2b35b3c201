// Threat compositing on the GPU against the CPU, bit for bit: projected threats in every voxel type, partial
// coverage included, and a 512^3 bag (its timing is recorded as a test property, not asserted).
#include <gtest/gtest.h>

#include <chrono>
#include <cstring>

#include "render/tip/projection.h"
#include "render/tip/tip_composite.h"
#include "render/tip/tip_composite_cuda.h"
#include "tests/tip/tip_test_util.h"

namespace unveil {
namespace {

void expectSameBytes(const Volume& a, const Volume& b) {
  ASSERT_EQ(a.bytes().size(), b.bytes().size());
  if (std::memcmp(a.bytes().data(), b.bytes().data(), a.bytes().size()) == 0) return;
  std::uint64_t differing = 0, first = 0;
  const std::size_t bytesPerVoxel = voxelTypeBytes(a.type());
  for (std::uint64_t i = 0; i < a.voxelCount(); ++i) {
    if (std::memcmp(a.bytes().data() + i * bytesPerVoxel, b.bytes().data() + i * bytesPerVoxel, bytesPerVoxel) != 0) {
      if (differing++ == 0) first = i;
    }
  }
  ADD_FAILURE() << differing << " voxels differ, the first at index " << first;
}

class TipGpu : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!tipCudaAvailable()) GTEST_SKIP() << "no CUDA device";
  }
};

TEST_F(TipGpu, CompositingMatchesTheCpuBitForBitInEveryVoxelType) {
  for (const VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    // The bag of the CPU placement tests, which find a place for each of these threats in every voxel type.
    const Volume bag = test::layeredBagInType(type, test::kLayeredBagVoxels, test::kLayeredBagSpacingMm);
    const MaterialCalibration c = test::layeredBagCalibration(type);
    for (const char* name : {"shuriken", "handgun", "bottle"}) {
      const Projection p = projectThreat(bag, c, *findThreat(name), 21);
      std::size_t partial = 0;
      for (const std::uint8_t cov : p.coverage) partial += (cov > 0 && cov < 255) ? 1 : 0;
      ASSERT_GT(partial, 0u) << "the test should exercise the blended edge";
      const Volume cpu = compositeThreat(bag, p);
      TipCudaTiming timing;
      const Volume gpu = compositeThreatCuda(bag, p, &timing);
      SCOPED_TRACE(std::string(voxelTypeName(type)) + " " + name);
      expectSameBytes(cpu, gpu);
    }
  }
}

TEST_F(TipGpu, A512CubedBagMatchesAndIsTimed) {
  const Volume bag = test::layeredBagInType(VoxelType::kUint16, 512, 1.2f);
  const MaterialCalibration c = test::layeredBagCalibration(VoxelType::kUint16);
  const Projection p = projectThreat(bag, c, *findThreat("handgun"), 3);
  const auto start = std::chrono::steady_clock::now();
  const Volume cpu = compositeThreat(bag, p);
  const double cpuMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  TipCudaTiming timing;
  compositeThreatCuda(bag, p, &timing);  // warm-up: context and module load
  const Volume gpu = compositeThreatCuda(bag, p, &timing);
  expectSameBytes(cpu, gpu);
  RecordProperty("cpu_ms", std::to_string(cpuMs));
  RecordProperty("gpu_copy_ms", std::to_string(timing.copyMs));
  RecordProperty("gpu_composite_ms", std::to_string(timing.compositeMs));
  RecordProperty("gpu_upload_ms", std::to_string(timing.uploadMs));
  std::printf("512^3 uint16, threat box %dx%dx%d: CPU %.1f ms; GPU upload %.1f ms, device copy %.2f ms, composite "
              "%.2f ms, download %.1f ms\n",
              p.sizeVoxels.x, p.sizeVoxels.y, p.sizeVoxels.z, cpuMs, timing.uploadMs, timing.copyMs, timing.compositeMs,
              timing.downloadMs);
}

}  // namespace
}  // namespace unveil

// A sampler that fetches each sample while the one before it is composited (the GPU's CudaFetchAheadSampler)
// marches the same samples: the same colours bit for bit, the same counts, the same picks, on the CPU.
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/volume/host_sampler.h"

namespace unveil {
namespace {

// The host's sampler as the GPU's marches it: every sample's brick looked up, no cell distances, each value
// fetched when its turn comes (kAhead false) or one sample early (kAhead true).
template <class Inner, bool kAhead>
struct EverySampleSampler {
  static constexpr bool kLooksUpEverySample = true;
  static constexpr bool kFetchesAhead = kAhead;
  Inner inner;
  float sample(Vec3f v) const { return inner.sample(v); }
  int sampleOrClearDistance(Vec3f v, const std::uint8_t*, float& value) const {
    value = inner.sample(v);
    return 0;
  }
  Vec3f gradient(Vec3f v, Vec3f spacingMm) const { return inner.gradient(v, spacingMm); }
};

const LoadedVolume& bag() {
  static const LoadedVolume volume("demo", makeDemoBag(64));
  return volume;
}

RenderView viewOf(bool lens, bool skipping, bool translucent) {
  RenderView v;
  v.width = 96;
  v.height = 64;
  const Vec3f size = bag().volume.extentMm();
  v.camera.center = size * 0.5f;
  v.camera.eye = v.camera.center + normalize(Vec3f{0.9f, -1.6f, 0.7f}) * length(size) * 0.75f;
  v.camera.up = Vec3f{0, 0, 1};
  v.camera.fovYDegrees = 40.f;
  v.emptySpaceSkipping = skipping;
  v.shading.enabled = 1;
  if (translucent) {
    // Faint everywhere above the background: long rays that rarely reach the threshold.
    v.transferFunction = {{{0.f, Vec4f{0.f, 0.f, 0.f, 0.f}}, {0.15f, Vec4f{0.8f, 0.7f, 0.6f, 0.f}},
                           {0.2f, Vec4f{0.8f, 0.7f, 0.6f, 0.01f}}, {1.f, Vec4f{0.9f, 0.9f, 0.9f, 0.03f}}}};
  }
  if (lens) {
    LensSettings l;
    l.centerPx = Vec2f{40.f, 35.f};
    l.radiusPx = 18.f;
    l.target = v.camera.center;
    l.standoffMm = 40.f;
    v.lens = l;
  }
  return v;
}

TEST(FetchAhead, MarchesTheSameSamplesAsFetchingInTurn) {
  std::uint64_t compared = 0, gradients = 0, picksHit = 0;
  for (const bool lens : {false, true})
    for (const bool skipping : {false, true})
      for (const bool translucent : {false, true}) {
        const std::string what = std::string(lens ? "lens" : "no lens") + (skipping ? ", skipping" : "") +
                                 (translucent ? ", translucent" : "");
        const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, viewOf(lens, skipping, translucent));
        withHostSampler(bag().volume, [&](const auto& host) {
          using Inner = std::decay_t<decltype(host)>;
          const EverySampleSampler<Inner, false> inTurn{host};
          const EverySampleSampler<Inner, true> ahead{host};
          for (int y = 0; y < 64; ++y)
            for (int x = 0; x < 96; ++x) {
              std::uint32_t n0 = 0, n1 = 0, g0 = 0, g1 = 0;
              const Vec4f a = renderPixel(frame.params, inTurn, x, y, &n0, &g0);
              const Vec4f b = renderPixel(frame.params, ahead, x, y, &n1, &g1);
              ASSERT_TRUE(a.x == b.x && a.y == b.y && a.z == b.z && a.w == b.w) << what << " at " << x << "," << y;
              ASSERT_EQ(n0, n1) << what << " at " << x << "," << y;
              ASSERT_EQ(g0, g1) << what << " at " << x << "," << y;
              compared += n0;
              gradients += g0;
              const float px = static_cast<float>(x) + 0.25f, py = static_cast<float>(y) + 0.75f;
              const MarchResult pa = pickPoint(frame.params, inTurn, px, py);
              const MarchResult pb = pickPoint(frame.params, ahead, px, py);
              ASSERT_EQ(pa.hit, pb.hit) << what << " pick at " << x << "," << y;
              ASSERT_EQ(pa.samples, pb.samples) << what << " pick at " << x << "," << y;
              if (pa.hit) {
                ++picksHit;
                ASSERT_TRUE(pa.hitPoint.x == pb.hitPoint.x && pa.hitPoint.y == pb.hitPoint.y &&
                            pa.hitPoint.z == pb.hitPoint.z)
                    << what << " pick at " << x << "," << y;
              }
            }
        });
      }
  // The comparison covered real work: samples, shaded ones and picks that hit.
  EXPECT_GT(compared, 100000u);
  EXPECT_GT(gradients, 10000u);
  EXPECT_GT(picksHit, 1000u);
}

}  // namespace
}  // namespace unveil

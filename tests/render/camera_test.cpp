// Camera frame and primary rays: orthonormal axes, pixel conventions, projection as the inverse of rays.
#include <gtest/gtest.h>

#include "render/core/camera.h"

namespace unveil {
namespace {

TEST(Camera, FrameIsOrthonormalAndRightHanded) {
  const CameraFrame c = makeCameraFrame({0, -10, 0}, {0, 0, 0}, {0, 0, 1}, 40.f, 200, 100);
  EXPECT_NEAR(length(c.forward), 1.f, 1e-6f);
  EXPECT_NEAR(length(c.right), 1.f, 1e-6f);
  EXPECT_NEAR(length(c.up), 1.f, 1e-6f);
  EXPECT_NEAR(dot(c.forward, c.right), 0.f, 1e-6f);
  EXPECT_NEAR(dot(c.forward, c.up), 0.f, 1e-6f);
  // Looking along +y with z up, screen right is +x.
  EXPECT_NEAR(c.right.x, 1.f, 1e-6f);
  EXPECT_NEAR(c.up.z, 1.f, 1e-6f);
}

TEST(Camera, CentreRayIsForwardAndEdgesMatchFieldOfView) {
  const CameraFrame c = makeCameraFrame({0, -10, 0}, {0, 0, 0}, {0, 0, 1}, 40.f, 200, 100);
  const Vec3f centre = rayDirection(c, 100.f, 50.f);
  EXPECT_NEAR(dot(centre, c.forward), 1.f, 1e-6f);
  // The top edge of the image is fovY / 2 above the axis; y grows downward.
  const Vec3f top = rayDirection(c, 100.f, 0.f);
  EXPECT_NEAR(std::acos(dot(top, c.forward)), radiansFromDegrees(20.f), 1e-5f);
  EXPECT_GT(top.z, 0.f);
  const Vec3f left = rayDirection(c, 0.f, 50.f);
  EXPECT_LT(left.x, 0.f);
  EXPECT_NEAR(std::atan(std::fabs(left.x / left.y)), std::atan(2.f * std::tan(radiansFromDegrees(20.f))), 1e-5f);
}

TEST(Camera, ProjectionInvertsRays) {
  const CameraFrame c = makeCameraFrame({3, -7, 2}, {1, 1, 0.5f}, {0, 0, 1}, 55.f, 320, 240);
  for (float py : {0.5f, 17.f, 120.f, 239.5f}) {
    for (float px : {0.5f, 100.f, 160.f, 319.5f}) {
      const Vec3f p = c.eye + rayDirection(c, px, py) * 12.5f;
      Vec2f back;
      ASSERT_TRUE(projectToScreen(c, p, back));
      EXPECT_NEAR(back.x, px, 1e-3f);
      EXPECT_NEAR(back.y, py, 1e-3f);
    }
  }
  Vec2f behind;
  EXPECT_FALSE(projectToScreen(c, c.eye - c.forward, behind));
}

TEST(Camera, SlabTestFindsEntryAndExit) {
  const SlabHit h = intersectBox({-1, 0.5f, 0.5f}, {1, 0, 0}, {0, 0, 0}, {2, 1, 1});
  EXPECT_FLOAT_EQ(h.tNear, 1.f);
  EXPECT_FLOAT_EQ(h.tFar, 3.f);
  const SlabHit miss = intersectBox({-1, 2.f, 0.5f}, {1, 0, 0}, {0, 0, 0}, {2, 1, 1});
  EXPECT_GT(miss.tNear, miss.tFar);
}

}  // namespace
}  // namespace unveil

// Small vector and scalar math shared by the CPU and CUDA backends.
#pragma once

#include <cmath>

#include "render/core/host_device.h"

namespace unveil {

constexpr float kPi = 3.14159265358979323846f;

struct Vec2f {
  float x = 0.f, y = 0.f;
};

struct Vec3f {
  float x = 0.f, y = 0.f, z = 0.f;
};

struct Vec4f {
  float x = 0.f, y = 0.f, z = 0.f, w = 0.f;
};

struct Vec3i {
  int x = 0, y = 0, z = 0;
};

// fminf and fmaxf (a NaN operand loses to the other one). On the host they are written out, since g++ at
// baseline x86-64 calls the library for them, which costs the CPU ray marcher a call and its spills per sample.
UNVEIL_HD float minf(float a, float b) {
#if defined(__CUDA_ARCH__)
  return fminf(a, b);
#else
  return a < b ? a : (b == b ? b : a);
#endif
}
UNVEIL_HD float maxf(float a, float b) {
#if defined(__CUDA_ARCH__)
  return fmaxf(a, b);
#else
  return a > b ? a : (b == b ? b : a);
#endif
}

// floorf as an int, for values well inside the int range (voxel and brick coordinates). g++ at baseline x86-64
// (no SSE4.1 round instruction) expands floorf into a long sequence; a truncation and one correction suffice.
UNVEIL_HD int floorToInt(float x) {
#if defined(__CUDA_ARCH__)
  return static_cast<int>(floorf(x));
#else
  const int i = static_cast<int>(x);
  return x < static_cast<float>(i) ? i - 1 : i;
#endif
}

UNVEIL_HD Vec3f make3(float x, float y, float z) { return Vec3f{x, y, z}; }
UNVEIL_HD Vec3f operator+(Vec3f a, Vec3f b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
UNVEIL_HD Vec3f operator-(Vec3f a, Vec3f b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
UNVEIL_HD Vec3f operator-(Vec3f a) { return {-a.x, -a.y, -a.z}; }
UNVEIL_HD Vec3f operator*(Vec3f a, float s) { return {a.x * s, a.y * s, a.z * s}; }
UNVEIL_HD Vec3f operator*(float s, Vec3f a) { return {a.x * s, a.y * s, a.z * s}; }
UNVEIL_HD Vec3f operator*(Vec3f a, Vec3f b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
UNVEIL_HD Vec3f operator/(Vec3f a, Vec3f b) { return {a.x / b.x, a.y / b.y, a.z / b.z}; }
UNVEIL_HD Vec3f operator/(Vec3f a, float s) { return {a.x / s, a.y / s, a.z / s}; }
UNVEIL_HD Vec3f& operator+=(Vec3f& a, Vec3f b) {
  a.x += b.x;
  a.y += b.y;
  a.z += b.z;
  return a;
}
UNVEIL_HD float dot(Vec3f a, Vec3f b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
UNVEIL_HD Vec3f cross(Vec3f a, Vec3f b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
UNVEIL_HD float length(Vec3f a) { return sqrtf(dot(a, a)); }
UNVEIL_HD Vec3f normalize(Vec3f a) {
  const float len = length(a);
  return len > 0.f ? a * (1.f / len) : Vec3f{0.f, 0.f, 0.f};
}
UNVEIL_HD Vec3f minVec(Vec3f a, Vec3f b) { return {minf(a.x, b.x), minf(a.y, b.y), minf(a.z, b.z)}; }
UNVEIL_HD Vec3f maxVec(Vec3f a, Vec3f b) { return {maxf(a.x, b.x), maxf(a.y, b.y), maxf(a.z, b.z)}; }
UNVEIL_HD float minComponent(Vec3f a) { return minf(a.x, minf(a.y, a.z)); }
UNVEIL_HD float maxComponent(Vec3f a) { return maxf(a.x, maxf(a.y, a.z)); }

UNVEIL_HD Vec2f operator-(Vec2f a, Vec2f b) { return {a.x - b.x, a.y - b.y}; }
UNVEIL_HD Vec2f operator*(Vec2f a, float s) { return {a.x * s, a.y * s}; }
UNVEIL_HD float length(Vec2f a) { return sqrtf(a.x * a.x + a.y * a.y); }

UNVEIL_HD float clampf(float v, float lo, float hi) { return minf(maxf(v, lo), hi); }
UNVEIL_HD float lerpf(float a, float b, float t) { return a + (b - a) * t; }
UNVEIL_HD float smoothstepf(float edge0, float edge1, float x) {
  const float t = clampf((x - edge0) / (edge1 - edge0), 0.f, 1.f);
  return t * t * (3.f - 2.f * t);
}
UNVEIL_HD float radiansFromDegrees(float degrees) { return degrees * (kPi / 180.f); }
UNVEIL_HD float degreesFromRadians(float radians) { return radians * (180.f / kPi); }

// Rotates v about the unit axis k by angle (Rodrigues).
UNVEIL_HD Vec3f rotateAbout(Vec3f v, Vec3f k, float angleRadians) {
  const float c = cosf(angleRadians), s = sinf(angleRadians);
  return v * c + cross(k, v) * s + k * (dot(k, v) * (1.f - c));
}

// An axis-aligned box of world millimetres, its faces included.
struct BoxMm {
  Vec3f minMm;
  Vec3f maxMm;
  UNVEIL_HD bool contains(Vec3f p) const {
    return p.x >= minMm.x && p.y >= minMm.y && p.z >= minMm.z && p.x <= maxMm.x && p.y <= maxMm.y && p.z <= maxMm.z;
  }
};

// Entry and exit distances of the line origin + t * dir through the box [lo, hi]; empty when tNear > tFar.
struct SlabHit {
  float tNear;
  float tFar;
};
// 1 / d per component, zero components nudged to a tiny positive value: a huge finite reciprocal instead of inf,
// so that products with zero stay finite (a line exactly on a slab plane is measure-zero).
UNVEIL_HD Vec3f nudgedReciprocal(Vec3f d) {
  const float kTiny = 1e-20f;
  return Vec3f{1.f / (fabsf(d.x) < kTiny ? kTiny : d.x), 1.f / (fabsf(d.y) < kTiny ? kTiny : d.y),
               1.f / (fabsf(d.z) < kTiny ? kTiny : d.z)};
}

UNVEIL_HD SlabHit intersectBox(Vec3f origin, Vec3f dir, Vec3f lo, Vec3f hi) {
  const Vec3f inv = nudgedReciprocal(dir);
  const Vec3f t0 = (lo - origin) * inv;
  const Vec3f t1 = (hi - origin) * inv;
  const Vec3f tMin = minVec(t0, t1), tMax = maxVec(t0, t1);
  return {maxComponent(tMin), minComponent(tMax)};
}

}  // namespace unveil

// Transfer-function lookup and shading parameters as seen by the per-pixel code.
#pragma once

#include "render/core/vec_math.h"

#if !UNVEIL_DEVICE_CODE && defined(__SSE2__)
#include <xmmintrin.h>
#endif

namespace unveil {

// A baked lookup table over the normalised value range [0, 1]: rgb colour and opacity per reference step
// (one voxel of the smallest spacing). Plain view of memory owned by the host or the device.
struct TransferFunctionView {
  const Vec4f* entries = nullptr;
  int size = 0;
  float visibleFrom = -INFINITY;  // every value below this has no opacity (lookupTransferFunction gives w = 0)
};

constexpr int kTransferFunctionLutSize = 1024;

UNVEIL_HD Vec4f lookupTransferFunction(const TransferFunctionView& tf, float value) {
  const float x = clampf(value, 0.f, 1.f) * static_cast<float>(tf.size - 1);
  const int i0 = static_cast<int>(x);
  const int i1 = i0 + 1 < tf.size ? i0 + 1 : i0;
  const float t = x - static_cast<float>(i0);
#if !UNVEIL_DEVICE_CODE && defined(__SSE2__)
  // One four-lane blend on the host, where the compiler otherwise moves the entries a float at a time.
  const __m128 a = _mm_loadu_ps(&tf.entries[i0].x), b = _mm_loadu_ps(&tf.entries[i1].x);
  Vec4f result;
  _mm_storeu_ps(&result.x, _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(b, a), _mm_set1_ps(t))));
  return result;
#else
  const Vec4f a = tf.entries[i0], b = tf.entries[i1];
  return {lerpf(a.x, b.x, t), lerpf(a.y, b.y, t), lerpf(a.z, b.z, t), lerpf(a.w, b.w, t)};
#endif
}

// Blinn-Phong with a head light: the light sits at the eye, so L = V and H = V.
struct ShadingParams {
  int enabled = 1;
  float ambient = 0.25f;
  float diffuse = 0.7f;
  float specular = 0.3f;
  float shininess = 32.f;
};

// Exponents up to this are integers taken by repeated squaring instead of powf.
constexpr float kMaxSquaringExponent = 1024.f;

// x^e for x in [0, 1]. Shininess is nearly always an integer: a few multiplications then, where the host
// otherwise calls the library for every shaded sample.
UNVEIL_HD float shininessPower(float x, float e) {
  if (!(e >= 0.f && e <= kMaxSquaringExponent) || static_cast<float>(static_cast<int>(e)) != e) return powf(x, e);
  int n = static_cast<int>(e);
  if (n == 0) return 1.f;
  // The factors of two first, without the bit test: the usual exponents (8, 16, 32, 64) are powers of two.
  while ((n & 1) == 0) {
    x *= x;
    n >>= 1;
  }
  float result = x;
  for (n >>= 1; n > 0; n >>= 1) {
    x *= x;
    if (n & 1) result *= x;
  }
  return result;
}

// Colour of a sample with normal-ish gradient g (unnormalised) seen along -viewDir; two-sided, since CT
// boundaries have no preferred orientation.
UNVEIL_HD Vec3f shadeSample(const ShadingParams& s, Vec3f rgb, Vec3f gradient, Vec3f viewDir) {
  const float gLen = length(gradient);
  if (gLen < 1e-6f) return rgb * (s.ambient + s.diffuse);
  const float nDotV = fabsf(dot(gradient, viewDir)) / gLen;
  const float spec = s.specular * shininessPower(nDotV, s.shininess);
  const float lit = s.ambient + s.diffuse * nDotV;
  return {rgb.x * lit + spec, rgb.y * lit + spec, rgb.z * lit + spec};
}

}  // namespace unveil

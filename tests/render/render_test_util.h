// Shared fixtures for renderer tests: synthetic volumes, simple transfer functions, rendering helpers.
#pragma once

#include <cmath>
#include <functional>
#include <string>

#include "render/cpu/cpu_renderer.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/volume/volume.h"

namespace unveil::test {

// float32 volume of n^3 voxels of 1 mm, value fn(voxel centre in mm); value range [0, 1].
inline Volume makeFieldVolume(int n, const std::function<float(Vec3f)>& fn, float spacing = 1.f) {
  Volume v(VoxelType::kFloat32, Vec3i{n, n, n}, Vec3f{spacing, spacing, spacing});
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        v.setRaw(x, y, z, fn(Vec3f{(static_cast<float>(x) + 0.5f) * spacing, (static_cast<float>(y) + 0.5f) * spacing,
                                   (static_cast<float>(z) + 0.5f) * spacing}));
      }
  v.setValueRange(0.f, 1.f);
  return v;
}

// Constant colour and opacity for values above `threshold`, clear below.
inline TransferFunction stepTransferFunction(float threshold, Vec4f rgba) {
  return {{{0.f, Vec4f{0, 0, 0, 0}}, {threshold - 1e-3f, Vec4f{0, 0, 0, 0}}, {threshold, rgba}, {1.f, rgba}}};
}

inline TransferFunction constantTransferFunction(Vec4f rgba) { return {{{0.f, rgba}, {1.f, rgba}}}; }

// A view looking at the centre of a box of edge `extent` along +y from `distance` away.
inline RenderView frontView(float extent, float distance, int w = 96, int h = 96, float fovY = 30.f) {
  RenderView view;
  view.width = w;
  view.height = h;
  const Vec3f c{extent * 0.5f, extent * 0.5f, extent * 0.5f};
  view.camera = CameraSettings{c - Vec3f{0, distance, 0}, c, Vec3f{0, 0, 1}, fovY};
  view.shading.enabled = 0;
  view.background = {0, 0, 0};
  view.transferFunction = constantTransferFunction(Vec4f{1, 1, 1, 0});
  return view;
}

inline ImageRgba8 renderCpu(const Volume& volume, const RenderView& view, bool skipping = true, int threads = 0) {
  CpuRenderer renderer(threads);
  const BrickRanges ranges = computeBrickRanges(volume);
  RenderView v = view;
  v.emptySpaceSkipping = skipping;
  const PreparedFrame frame = prepareFrame(volume, &ranges, v);
  const std::vector<std::uint8_t> distances =
      clearCellDistances(computeCellMaxima(volume), clearCellLevel(frame.params.transferFunction.visibleFrom));
  CpuVolumeTables tables;
  tables.clearDistances = &distances;
  ImageRgba8 image;
  renderer.render(volume, frame, image, tables);
  return image;
}

inline int maxChannelDiff(const ImageRgba8& a, const ImageRgba8& b, int x, int y) {
  int d = 0;
  for (int c = 0; c < 3; ++c) d = std::max(d, std::abs(int(a.at(x, y)[c]) - int(b.at(x, y)[c])));
  return d;
}

// Writes images for a failed comparison next to the other test artefacts.
inline void writeArtifact(const std::string& name, const ImageRgba8& image) {
  writeImageFile(std::string(UNVEIL_TEST_OUTPUT_DIR) + "/" + name + ".png", image);
}

inline ImageRgba8 diffImage(const ImageRgba8& a, const ImageRgba8& b) {
  ImageRgba8 d(a.width, a.height);
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      const int m = std::min(255, maxChannelDiff(a, b, x, y) * 16);
      d.at(x, y)[0] = static_cast<std::uint8_t>(m);
      d.at(x, y)[1] = d.at(x, y)[2] = 0;
      d.at(x, y)[3] = 255;
    }
  return d;
}

}  // namespace unveil::test

// Writes a lens path gap scene for the web client's tests: the scene and its occluders alone as NRRD files in a
// folder (material at the top of the value range, so that every transfer function preset shows it as a wall), and
// the target's centre as JSON. Usage: unveil_gap_scene_writer FOLDER
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "render/demo/gap_scenes.h"
#include "vector/nrrd_writer.h"

namespace {

// The web client's default camera for a volume looks from this direction (session/view_conversion.cpp,
// defaultView): the gap is cut along it, so the target shows through the gap in the first view.
const unveil::Vec3f kDefaultViewDirection{0.4f, -1.f, 0.5f};

unveil::Volume asWalls(const unveil::Volume& scene) {
  const unveil::Vec3i d = scene.dims();
  unveil::Volume out(unveil::VoxelType::kUint8, d, scene.spacingMm());
  for (int z = 0; z < d.z; ++z)
    for (int y = 0; y < d.y; ++y)
      for (int x = 0; x < d.x; ++x) out.setRaw(x, y, z, scene.rawAt(x, y, z) > 0.f ? 255.f : 0.f);
  out.setValueRange(0.f, 255.f);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: unveil_gap_scene_writer FOLDER\n";
    return 2;
  }
  try {
    const std::filesystem::path dir = argv[1];
    std::filesystem::create_directories(dir);
    unveil::GapSceneSpec spec;
    spec.kind = unveil::GapSceneKind::kCylindersAroundStar;
    spec.layers = 2;
    spec.viewDirection = unveil::normalize(kDefaultViewDirection);
    const unveil::GapScene scene = unveil::makeGapScene(spec);
    unveil::vector::writeNrrd(dir / "gap-scene.nrrd", asWalls(scene.withTarget));
    unveil::vector::writeNrrd(dir / "gap-scene-occluders.nrrd", asWalls(scene.withoutTarget));
    const nlohmann::json info{
        {"targetCenterMm", {scene.targetCenterMm.x, scene.targetCenterMm.y, scene.targetCenterMm.z}},
        {"gapRadiusVoxels", spec.gapRadiusVoxels}};
    std::ofstream(dir / "gap-scene.json") << info.dump(2) << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "unveil_gap_scene_writer: " << e.what() << "\n";
    return 1;
  }
}

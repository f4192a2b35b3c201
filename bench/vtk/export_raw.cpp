// Writes a volume (the built-in demo bag, or any --volume source) as OUT.raw (x fastest) and OUT.json (dims, spacing,
// voxel type, value range), for the VTK comparison.
#include <cstdio>
#include <exception>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "app/volume_source.h"

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: unveil_export_raw OUT_PREFIX [SIZE=256 | SOURCE]\n"
                         "  SIZE: the demo bag at SIZE^3; SOURCE: anything --volume reads (demo:SIZE, a file, a series)\n");
    return 2;
  }
  const std::string prefix = argv[1];
  const std::string arg = argc > 2 ? argv[2] : "256";
  const bool isSize = !arg.empty() && arg.find_first_not_of("0123456789") == std::string::npos;
  try {
    const unveil::Volume volume = unveil::openVolumeSource(isSize ? "demo:" + arg : arg);
    const auto bytes = volume.bytes();
    std::ofstream raw(prefix + ".raw", std::ios::binary);
    raw.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    if (!raw) {
      std::fprintf(stderr, "cannot write %s.raw\n", prefix.c_str());
      return 1;
    }
    const unveil::Vec3i d = volume.dims();
    const unveil::Vec3f s = volume.spacingMm();
    const nlohmann::json header{{"dims", {d.x, d.y, d.z}},
                                {"spacingMm", {s.x, s.y, s.z}},
                                {"type", unveil::voxelTypeName(volume.type())},
                                {"byteOrder", "little"},
                                {"valueRange", {volume.valueMin(), volume.valueMax()}},
                                {"source", isSize ? "demo:" + arg : arg}};
    std::ofstream(prefix + ".json") << header.dump(2) << "\n";
    std::printf("%s\n", header.dump().c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_export_raw: %s\n", e.what());
    return 1;
  }
  return 0;
}

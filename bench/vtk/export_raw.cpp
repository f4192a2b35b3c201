// Writes the built-in demo bag to OUT.raw (uint16, x fastest) and OUT.json (dims, spacing, value range).
#include <cstdio>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "render/demo/demo_bag.h"

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: unveil_export_raw OUT_PREFIX [SIZE=256]\n");
    return 2;
  }
  const std::string prefix = argv[1];
  const int size = argc > 2 ? std::stoi(argv[2]) : 256;
  const unveil::Volume volume = unveil::makeDemoBag(size);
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
                              {"valueRange", {volume.valueMin(), volume.valueMax()}}};
  std::ofstream(prefix + ".json") << header.dump(2) << "\n";
  std::printf("%s\n", header.dump().c_str());
  return 0;
}

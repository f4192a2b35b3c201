// Writes the OpenVDB seeds (fuzz/corpus/openvdb/): small boxes clipped out of the real sphere level set and smoke
// fog volume in ../shared/data, with each kind of compression, as float and double grids.
// Usage: unveil_fuzz_vdb_seeds SHARED_DATA_DIR OUT_DIR
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Clip.h>

#include <cstdio>
#include <filesystem>
#include <string>

namespace {

openvdb::FloatGrid::Ptr firstFloatGrid(const std::filesystem::path& path) {
  openvdb::io::File file(path.string());
  file.open();
  for (auto it = file.beginName(); it != file.endName(); ++it) {
    const openvdb::GridBase::Ptr grid = file.readGrid(it.gridName());
    if (grid->isType<openvdb::FloatGrid>()) return openvdb::gridPtrCast<openvdb::FloatGrid>(grid);
  }
  return nullptr;
}

void write(const std::filesystem::path& path, const openvdb::GridPtrVec& grids, std::uint32_t compression) {
  openvdb::io::File file(path.string());
  file.setCompression(compression);
  file.write(grids);
  file.close();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s SHARED_DATA_DIR OUT_DIR\n", argv[0]);
    return 2;
  }
  openvdb::initialize();
  const std::filesystem::path data = argv[1], out = argv[2];
  std::filesystem::create_directories(out);

  const auto sphere = firstFloatGrid(data / "vdb/cortex/sphere.vdb");
  const auto smoke = firstFloatGrid(data / "vdb/cortex/smoke.vdb");
  if (!sphere || !smoke) return 1;
  // A piece of the sphere's surface band, and the densest corner of the smoke's active box.
  const openvdb::CoordBBox sphereBox = sphere->evalActiveVoxelBoundingBox();
  const openvdb::Coord center = openvdb::Coord::round(sphereBox.getCenter());
  const openvdb::Coord s0(sphereBox.max().x() - 8, center.y() - 4, center.z() - 4);
  const auto sphereClip = openvdb::tools::clip(
      *sphere, openvdb::BBoxd(sphere->indexToWorld(s0), sphere->indexToWorld(s0 + openvdb::Coord(8))));
  sphereClip->setName("sphere");
  const openvdb::CoordBBox smokeBox = smoke->evalActiveVoxelBoundingBox();
  const openvdb::Coord c = openvdb::Coord::round(smokeBox.getCenter());
  const auto smokeClip = openvdb::tools::clip(*smoke, openvdb::BBoxd(smoke->indexToWorld(c - openvdb::Coord(2)),
                                                                    smoke->indexToWorld(c + openvdb::Coord(1))));
  smokeClip->setName("density");
  auto asDouble = openvdb::DoubleGrid::create(0.0);
  for (auto it = smokeClip->cbeginValueOn(); it; ++it) asDouble->tree().setValue(it.getCoord(), *it);
  asDouble->setTransform(smokeClip->transform().copy());
  asDouble->setName("density_double");

  write(out / "sphere-clip-zip.vdb", {sphereClip}, openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK);
  write(out / "smoke-clip-mask.vdb", {smokeClip}, openvdb::io::COMPRESS_ACTIVE_MASK);
  write(out / "two-grids-double.vdb", {asDouble, smokeClip}, openvdb::io::COMPRESS_ACTIVE_MASK);
  std::filesystem::copy_file(data / "vdb/cortex/points.vdb", out / "points.vdb",
                             std::filesystem::copy_options::overwrite_existing);
  std::filesystem::permissions(out / "points.vdb", std::filesystem::perms::owner_write, std::filesystem::perm_options::add);
  return 0;
}

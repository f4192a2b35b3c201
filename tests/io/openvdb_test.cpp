// OpenVDB loader: fog and level-set grids checked against OpenVDB's own accessors, point grids, damaged files.
#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/allocation_probe.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::readBytes;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;

openvdb::FloatGrid::Ptr readFloatGrid(const std::filesystem::path& path, const std::string& name) {
  openvdb::initialize();
  openvdb::io::File file(path.string());
  file.open(false);
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid(name));
  file.close();
  return grid;
}

TEST(OpenVdbLoader, LoadsSmokeFogVolume) {
  const auto path = sharedData("vdb/cortex/smoke.vdb");
  const Volume volume = loadOpenVdb(path);
  const auto grid = readFloatGrid(path, "density");
  ASSERT_TRUE(grid);
  const openvdb::CoordBBox bbox = grid->evalActiveVoxelBoundingBox();

  ASSERT_EQ(volume.type(), VoxelType::kFloat32);
  EXPECT_EQ(volume.dims().x, bbox.dim().x());
  EXPECT_EQ(volume.dims().y, bbox.dim().y());
  EXPECT_EQ(volume.dims().z, bbox.dim().z());
  EXPECT_EQ(volume.dims().x, 111);  // file_bbox [1,2,1]..[111,223,112]
  EXPECT_EQ(volume.dims().y, 222);
  EXPECT_EQ(volume.dims().z, 112);
  EXPECT_NEAR(volume.spacingMm().x, grid->voxelSize().x(), 1e-6);
  EXPECT_NEAR(volume.spacingMm().z, grid->voxelSize().z(), 1e-6);
  EXPECT_EQ(volume.provenance.format, "openvdb");
  EXPECT_EQ(volume.name, "density");

  float maxValue = 0.f;
  auto accessor = grid->getConstAccessor();
  int checked = 0, nonZero = 0;
  for (int z = 0; z < volume.dims().z; z += 3)
    for (int y = 0; y < volume.dims().y; y += 5)
      for (int x = 0; x < volume.dims().x; x += 4) {
        const float expected = accessor.getValue(bbox.min().offsetBy(x, y, z));
        ASSERT_EQ(volume.rawAt(x, y, z), expected) << x << "," << y << "," << z;
        ++checked;
        nonZero += expected != 0.f;
      }
  for (auto it = grid->cbeginValueOn(); it; ++it) maxValue = std::max(maxValue, *it);
  EXPECT_GT(checked, 10000);
  EXPECT_GT(nonZero, 100);
  EXPECT_GT(volume.valueMax(), 0.f);
  EXPECT_FLOAT_EQ(volume.valueMax(), maxValue);
}

TEST(OpenVdbLoader, ConvertsLevelSetToDensity) {
  const auto path = sharedData("vdb/cortex/sphere.vdb");
  const Volume volume = loadOpenVdb(path);
  const auto grid = readFloatGrid(path, "ls_sphere");
  ASSERT_TRUE(grid);
  ASSERT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
  const Vec3i d = volume.dims();
  EXPECT_EQ(d.x, 125);
  EXPECT_EQ(d.y, 125);
  EXPECT_EQ(d.z, 125);
  EXPECT_NEAR(volume.spacingMm().x, 0.05, 1e-6);
  EXPECT_EQ(volume.valueMin(), 0.f);
  EXPECT_EQ(volume.valueMax(), 1.f);
  EXPECT_EQ(volume.rawAt(d.x / 2, d.y / 2, d.z / 2), 1.f);  // deep inside
  EXPECT_EQ(volume.rawAt(0, 0, 0), 0.f);                    // outside, at a corner
  EXPECT_EQ(volume.rawAt(d.x - 1, d.y - 1, d.z - 1), 0.f);

  // Along the x axis through the centre the density follows -phi / background.
  const float band = grid->background();
  auto accessor = grid->getConstAccessor();
  const openvdb::Coord origin = grid->evalActiveVoxelBoundingBox().min();
  int ramp = 0;
  for (int x = 0; x < d.x; ++x) {
    const float phi = accessor.getValue(origin.offsetBy(x, d.y / 2, d.z / 2));
    const float expected = std::clamp(-phi / band, 0.f, 1.f);
    EXPECT_NEAR(volume.rawAt(x, d.y / 2, d.z / 2), expected, 1e-6) << x;
    ramp += expected > 0.f && expected < 1.f;
  }
  EXPECT_GT(ramp, 0);
}

TEST(OpenVdbLoader, SelectsGridsByNameAndConvertsDouble) {
  ScratchDir dir;
  openvdb::initialize();
  auto tags = openvdb::Int32Grid::create(0);
  tags->setName("tags");
  tags->tree().setValue(openvdb::Coord(0, 0, 0), 5);
  auto heat = openvdb::DoubleGrid::create(0.0);
  heat->setName("heat");
  heat->setTransform(openvdb::math::Transform::createLinearTransform(0.25));
  heat->tree().setValue(openvdb::Coord(-2, 3, 4), 1.5);
  heat->tree().setValue(openvdb::Coord(1, 5, 6), -0.25);
  auto other = openvdb::FloatGrid::create(0.f);
  other->setName("other");
  other->tree().setValue(openvdb::Coord(10, 10, 10), 2.f);
  {
    openvdb::io::File file((dir / "multi.vdb").string());
    file.write(openvdb::GridPtrVec{tags, heat, other});
  }
  const Volume first = loadOpenVdb(dir / "multi.vdb");  // the first float or double grid
  EXPECT_EQ(first.name, "heat");
  EXPECT_EQ(first.provenance.originalType, "float64");
  EXPECT_EQ(first.dims().x, 4);
  EXPECT_EQ(first.dims().y, 3);
  EXPECT_EQ(first.dims().z, 3);
  EXPECT_FLOAT_EQ(first.spacingMm().y, 0.25f);
  EXPECT_EQ(first.rawAt(0, 0, 0), 1.5f);
  EXPECT_EQ(first.rawAt(3, 2, 2), -0.25f);
  EXPECT_EQ(first.rawAt(1, 1, 1), 0.f);
  EXPECT_EQ(first.valueMin(), -0.25f);
  EXPECT_EQ(first.valueMax(), 1.5f);

  LoadOptions options;
  options.gridName = "other";
  const Volume named = loadOpenVdb(dir / "multi.vdb", options);
  EXPECT_EQ(named.dims().x, 1);
  EXPECT_EQ(named.rawAt(0, 0, 0), 2.f);

  options.gridName = "nope";
  expectVolumeError([&] { loadOpenVdb(dir / "multi.vdb", options); }, {"no grid named 'nope'", "'heat'", "'tags'"});
  options.gridName = "tags";
  expectVolumeError([&] { loadOpenVdb(dir / "multi.vdb", options); }, {"'tags'", "int32", "only float and double"});

  {
    openvdb::io::File file((dir / "ints.vdb").string());
    file.write(openvdb::GridPtrVec{tags});
  }
  expectVolumeError([&] { loadOpenVdb(dir / "ints.vdb"); }, {"ints.vdb", "no float or double grid", "'tags'"});

  auto empty = openvdb::FloatGrid::create(0.f);
  empty->setName("nothing");
  {
    openvdb::io::File file((dir / "empty.vdb").string());
    file.write(openvdb::GridPtrVec{empty});
  }
  expectVolumeError([&] { loadOpenVdb(dir / "empty.vdb"); }, {"no active voxels"});
}

TEST(OpenVdbLoader, RejectsPointGrids) {
  for (const char* name : {"vdb/cortex/points.vdb", "vdb/pyvista-vtk-data/sphere_points.vdb"}) {
    const auto path = sharedData(name);
    expectVolumeError([&] { loadOpenVdb(path); }, {path.string(), "'points'", "point data grid"});
    LoadOptions options;
    options.gridName = "points";
    expectVolumeError([&] { loadOpenVdb(path, options); }, {"point data grid", "only float and double"});
  }
}

TEST(OpenVdbLoader, RejectsGridsOverTheLimits) {
  LoadOptions options;
  options.limits.maxDimension = 200;
  expectVolumeError([&] { loadOpenVdb(sharedData("vdb/cortex/smoke.vdb"), options); }, {"222", "limit of 200"});
  LoadOptions bytes;
  bytes.limits.maxBytes = 1 << 20;
  expectVolumeError([&] { loadOpenVdb(sharedData("vdb/cortex/smoke.vdb"), bytes); }, {"limit of 1048576"});
}

TEST(OpenVdbLoader, RejectsTruncatedAndCorruptFiles) {
  ScratchDir dir;
  for (const char* name : {"vdb/cortex/smoke.vdb", "vdb/cortex/sphere.vdb", "vdb/cortex/points.vdb"}) {
    const auto bytes = readBytes(sharedData(name));
    ASSERT_GT(bytes.size(), 1000u);
    for (const std::size_t length : {std::size_t{0}, std::size_t{4}, std::size_t{8}, std::size_t{60}, std::size_t{100},
                                     std::size_t{300}, bytes.size() / 3, bytes.size() / 2, bytes.size() - 1}) {
      const auto path = dir / ("cut_" + std::to_string(length) + ".vdb");
      writeBytes(path, std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(length)));
      expectVolumeError([&] { loadOpenVdb(path); }, {path.string()});
    }
    auto wrongMagic = bytes;
    wrongMagic[1] = 'X';
    writeBytes(dir / "magic.vdb", wrongMagic);
    expectVolumeError([&] { loadOpenVdb(dir / "magic.vdb"); }, {"not an OpenVDB file"});
  }
  // A grid descriptor whose end lies past the end of the file.
  auto bytes = readBytes(sharedData("vdb/cortex/smoke.vdb"));
  bytes.push_back(0);
  writeBytes(dir / "padded.vdb", bytes);
  EXPECT_NO_THROW(loadOpenVdb(dir / "padded.vdb"));
  expectVolumeError([&] { loadOpenVdb(dir / "missing.vdb"); }, {"missing.vdb", "file not found"});
}

// Offset of the value of the grid metadata entry `name` (a length-prefixed name, a type string, a size, the value).
std::size_t metadataValueOffset(const std::vector<std::uint8_t>& bytes, const std::string& name, const std::string& type) {
  const std::string text(bytes.begin(), bytes.begin() + 4096);
  const std::size_t at = text.find(name);
  EXPECT_NE(at, std::string::npos) << name;
  return at + name.size() + 4 + type.size() + 4;
}

TEST(OpenVdbLoader, RejectsTreesThatDisagreeWithTheirSavedStatistics) {
  ScratchDir dir;
  const auto original = readBytes(sharedData("vdb/cortex/sphere.vdb"));
  auto box = original;
  const std::size_t maxAt = metadataValueOffset(box, "file_bbox_max", "vec3i");
  std::fill(box.begin() + static_cast<std::ptrdiff_t>(maxAt), box.begin() + static_cast<std::ptrdiff_t>(maxAt + 12), 0);
  writeBytes(dir / "box.vdb", box);
  expectVolumeError([&] { loadOpenVdb(dir / "box.vdb"); }, {"box.vdb", "corrupt", "bounding box"});

  auto count = original;
  const std::size_t countAt = metadataValueOffset(count, "file_voxel_count", "int64");
  count[countAt] = static_cast<std::uint8_t>(count[countAt] + 1);
  writeBytes(dir / "count.vdb", count);
  expectVolumeError([&] { loadOpenVdb(dir / "count.vdb"); }, {"count.vdb", "corrupt", "active voxels"});
}

// Five damaged bytes in smoke.vdb's tree topology make OpenVDB's own reader loop for a very long time on a
// failed stream; the loader's stream throws at the end of the file instead.
TEST(OpenVdbLoader, StopsQuicklyOnDamagedTopology) {
  ScratchDir dir;
  auto bytes = readBytes(sharedData("vdb/cortex/smoke.vdb"));
  const std::pair<std::size_t, std::uint8_t> damage[] = {{812, 0xFB}, {1138, 0xC6}, {2443, 0x55}, {2469, 0x66}, {2911, 0xCD}};
  for (const auto& [offset, value] : damage) bytes[offset] = value;
  writeBytes(dir / "damaged.vdb", bytes);
  const auto start = std::chrono::steady_clock::now();
  expectVolumeError([&] { loadOpenVdb(dir / "damaged.vdb"); }, {"damaged.vdb", "truncated or corrupt"});
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
}

// OpenVDB allocates the length a chunk of compressed values claims before reading it, and reads an uncompressed
// chunk of the claimed length into a buffer of the expected one (found by fuzzing: a leaf claiming 2^55 bytes).
// One dense leaf is written with Blosc and with zlib, and its chunk's length damaged both ways.
TEST(OpenVdbLoader, RefusesValueChunksLongerThanTheyCanBe) {
  openvdb::initialize();
  ScratchDir dir;
  auto grid = openvdb::FloatGrid::create(0.f);
  grid->setName("density");
  auto accessor = grid->getAccessor();
  for (int i = 0; i < 8; ++i) {
    for (int j = 0; j < 8; ++j) {
      for (int k = 0; k < 8; ++k) accessor.setValue(openvdb::Coord(i, j, k), 0.1f + static_cast<float>((i * 64 + j * 8 + k) % 37));
    }
  }
  std::vector<std::pair<const char*, std::uint32_t>> compressions = {{"zip", openvdb::io::COMPRESS_ZIP}};
  if (openvdb::io::Archive::hasBloscCompression()) compressions.emplace_back("blosc", openvdb::io::COMPRESS_BLOSC);
  for (const auto& [name, compression] : compressions) {
    SCOPED_TRACE(name);
    const auto path = dir / (std::string(name) + ".vdb");
    {
      openvdb::io::File file(path.string());
      file.setCompression(compression | openvdb::io::COMPRESS_ACTIVE_MASK);
      file.write(openvdb::GridPtrVec{grid});
      file.close();
    }
    ASSERT_EQ(loadOpenVdb(path).dims().x, 8);
    const auto bytes = readBytes(path);
    // The leaf's chunk ends the file's only grid: its 8-byte length, then that many bytes (or minus it, raw).
    std::size_t lengthAt = 0;
    for (std::size_t at = 0; at + 8 <= bytes.size(); ++at) {
      std::int64_t length;
      std::memcpy(&length, bytes.data() + at, 8);
      const auto rest = static_cast<std::int64_t>(bytes.size() - at - 8);
      if (rest > 0 && (length == rest || length == -rest)) lengthAt = at;
    }
    ASSERT_GT(lengthAt, 0u);
    const std::int64_t damaged[] = {std::int64_t{1} << 55, 100000, -(512 * 4 + 4096)};
    for (const std::int64_t length : damaged) {
      SCOPED_TRACE(length);
      auto copy = bytes;
      std::memcpy(copy.data() + lengthAt, &length, 8);
      writeBytes(dir / "damaged.vdb", copy);
      test::LargestAllocation largest;
      expectVolumeError([&] { loadOpenVdb(dir / "damaged.vdb"); }, {"damaged.vdb", "corrupt node values"});
      EXPECT_LT(largest.bytes(), std::size_t{1} << 20);
    }
  }
}

// Damage inside the tree topology used to leak the root's child being read (OpenVDB attaches it only after reading
// it): 338 KB per refused file, found by the fuzzer on a clipped smoke grid with one byte changed.
TEST(OpenVdbLoader, DamagedTopologyLeaksNothing) {
  ScratchDir dir;
  const auto seed = readBytes(std::filesystem::path(UNVEIL_SOURCE_DIR) / "fuzz/corpus/openvdb/smoke-clip-mask.vdb");
  ASSERT_EQ(seed.size(), 11266u);
  auto fuzzed = seed;
  fuzzed[1699] = 64;  // a child mask word of the first internal node: a child the file does not hold
  writeBytes(dir / "fuzzed.vdb", fuzzed);
  auto smoke = readBytes(sharedData("vdb/cortex/smoke.vdb"));
  const std::pair<std::size_t, std::uint8_t> damage[] = {{812, 0xFB}, {1138, 0xC6}, {2443, 0x55}, {2469, 0x66}, {2911, 0xCD}};
  for (const auto& [offset, value] : damage) smoke[offset] = value;
  writeBytes(dir / "damaged.vdb", smoke);
  for (const char* name : {"fuzzed.vdb", "damaged.vdb"}) {
    SCOPED_TRACE(name);
    expectVolumeError([&] { loadOpenVdb(dir / name); }, {name});  // first load: OpenVDB's one-time set-up
    test::AllocationProbe probe;
    expectVolumeError([&] { loadOpenVdb(dir / name); }, {name});
    EXPECT_EQ(probe.liveBytes(), 0) << "bytes still held after a refused load";
  }
  // The undamaged clip loads, through the same reader.
  writeBytes(dir / "seed.vdb", seed);
  EXPECT_EQ(loadOpenVdb(dir / "seed.vdb").dims().x, 4);
}

}  // namespace
}  // namespace unveil

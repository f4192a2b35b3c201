// The bag packer: items land voxel for voxel where the description puts them (values mapped into densities), the
// same description and seed give the same bytes, the threat has the mugs' density, and bad descriptions are refused
// with the field named.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "../io/io_test_util.h"
#include "render/demo/bag_painter.h"
#include "render/io/volume_loader.h"
#include "render/pack/bag_packer.h"
#include "vector/nrrd_writer.h"

namespace unveil {
namespace {

using nlohmann::json;
using test::ScratchDir;

constexpr int kItemX = 6, kItemY = 5, kItemZ = 4;

// Distinct values per voxel, one of them air (0).
std::uint8_t itemValue(int x, int y, int z) { return (x | y | z) == 0 ? 0 : static_cast<std::uint8_t>(10 + x + 7 * y + 37 * z); }

// A small uint8 NRRD with spacing 1 mm, written byte by byte.
std::filesystem::path writeItem(const ScratchDir& dir) {
  const auto path = dir / "item.nrrd";
  std::string text = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 6 5 4\nspacings: 1 1 1\nencoding: raw\n\n";
  for (int z = 0; z < kItemZ; ++z)
    for (int y = 0; y < kItemY; ++y)
      for (int x = 0; x < kItemX; ++x) text.push_back(static_cast<char>(itemValue(x, y, z)));
  test::writeText(path, text);
  return path;
}

// A 64^3 bag of 1 mm voxels with a thin shell and no handle or wheels, holding the given items.
json smallBag(json items) {
  return json{{"grid", {{"dims", {64, 64, 64}}, {"spacingMm", {1, 1, 1}}}},
              {"suitcase", {{"minMm", {2, 2, 2}}, {"maxMm", {62, 62, 62}}, {"wallMm", 2}, {"handle", false}, {"wheels", false}}},
              {"items", std::move(items)}};
}

std::uint16_t expectedDensity(float raw, float lo, float hi, float dLo, float dHi) {
  const float t = std::clamp((raw - lo) / (hi - lo), 0.f, 1.f);
  return static_cast<std::uint16_t>(std::lround((dLo + (dHi - dLo) * t) * kBagValueScale));
}

std::uint16_t at(const Volume& v, int x, int y, int z) { return v.voxels<std::uint16_t>()[v.index(x, y, z)]; }

PackedBag pack(const json& description, const std::filesystem::path& base) {
  return packBag(parsePackSpec(description.dump(), base));
}

TEST(Pack, PlacesAnItemVoxelForVoxelWithItsValuesMapped) {
  const ScratchDir dir;
  writeItem(dir);
  // centre - dims / 2 is a whole number of millimetres, so item voxel centres fall on bag voxel centres.
  const PackedBag bag = pack(smallBag({{{"file", "item.nrrd"}, {"centerMm", {30, 30.5, 30}}, {"window", {10, 200}},
                                        {"density", {0.2, 0.9}}}}),
                             dir.path());
  const Vec3i origin{27, 28, 28};
  int checked = 0;
  for (int z = 0; z < kItemZ; ++z)
    for (int y = 0; y < kItemY; ++y)
      for (int x = 0; x < kItemX; ++x) {
        const float raw = itemValue(x, y, z);
        const std::uint16_t want = raw < 10 ? 0 : expectedDensity(raw, 10, 200, 0.2f, 0.9f);
        EXPECT_NEAR(at(bag.volume, origin.x + x, origin.y + y, origin.z + z), want, 1) << x << " " << y << " " << z;
        ++checked;
      }
  EXPECT_EQ(checked, kItemX * kItemY * kItemZ);
  // Nothing of the item beyond its box.
  EXPECT_EQ(at(bag.volume, origin.x - 1, origin.y, origin.z + 1), 0);
  EXPECT_EQ(at(bag.volume, origin.x + kItemX, origin.y + 1, origin.z + 1), 0);
  ASSERT_EQ(bag.items.size(), 1u);
  EXPECT_EQ(bag.items[0].format, "nrrd");
  EXPECT_EQ(bag.items[0].originalType, "uint8");
  EXPECT_FLOAT_EQ(bag.items[0].boxMinMm.x, 27.f);
  EXPECT_FLOAT_EQ(bag.items[0].boxMaxMm.y, 33.f);
}

TEST(Pack, QuarterTurnAboutZMapsItemAxesOntoBagAxes) {
  const ScratchDir dir;
  writeItem(dir);
  const Vec3f center{30.5f, 30.f, 30.f};
  const PackedBag bag = pack(smallBag({{{"file", "item.nrrd"}, {"centerMm", {center.x, center.y, center.z}},
                                        {"quarterTurns", {0, 0, 1}}, {"window", {0, 255}}}}),
                             dir.path());
  for (int z = 0; z < kItemZ; ++z)
    for (int y = 0; y < kItemY; ++y)
      for (int x = 0; x < kItemX; ++x) {
        // A quarter turn about z takes the item's (x, y, z) to the bag's (-y, x, z).
        const Vec3f local{static_cast<float>(x) + 0.5f - 0.5f * kItemX, static_cast<float>(y) + 0.5f - 0.5f * kItemY,
                          static_cast<float>(z) + 0.5f - 0.5f * kItemZ};
        const Vec3f p = center + Vec3f{-local.y, local.x, local.z};
        ASSERT_FLOAT_EQ(p.x - std::floor(p.x), 0.5f);
        const auto want = expectedDensity(itemValue(x, y, z), 0, 255, 0, 1);
        EXPECT_NEAR(at(bag.volume, static_cast<int>(p.x), static_cast<int>(p.y), static_cast<int>(p.z)), want, 1);
      }
}

TEST(Pack, RealToothIsCopiedIntoTheBag) {
  const auto tooth = test::sharedData("ct/vtk-js-datasets/tooth.nrrd");
  if (!std::filesystem::exists(tooth)) GTEST_SKIP() << "shared data missing: " << tooth;
  const Volume source = loadVolume(tooth);
  ASSERT_EQ(source.dims().x, 103);
  json description = smallBag({{{"file", tooth.string()}, {"centerMm", {100.5, 100, 110.5}}, {"window", {40, 255}},
                                {"density", {0.3, 0.6}}}});
  description["grid"]["dims"] = {200, 200, 220};
  description["suitcase"]["maxMm"] = {198, 198, 218};
  const PackedBag bag = pack(description, "/");
  // The tooth's box starts at centre - dims / 2 = (49, 53, 30).
  int inside = 0;
  for (int z = 0; z < source.dims().z; z += 7)
    for (int y = 0; y < source.dims().y; y += 5)
      for (int x = 0; x < source.dims().x; x += 3) {
        const float raw = source.rawAt(x, y, z);
        const std::uint16_t want = raw < 40 ? 0 : expectedDensity(raw, 40, 255, 0.3f, 0.6f);
        ASSERT_NEAR(at(bag.volume, 49 + x, 53 + y, 30 + z), want, 1) << x << " " << y << " " << z;
        inside += want > 0;
      }
  EXPECT_GT(inside, 100) << "the tooth itself, not only air";
}

json threatBag() {
  json d = smallBag(json::array());
  d["grid"]["dims"] = {160, 160, 160};
  d["grid"]["spacingMm"] = {2, 2, 2};
  d["suitcase"] = {{"minMm", {10, 10, 10}}, {"maxMm", {310, 310, 310}}};
  d["threat"] = {{"centerMm", {160, 160, 160}}, {"facing", {0, -1, 0}},
                 {"mugs", {{{"centerMm", {160, 60, 160}}}, {{"centerMm", {240, 160, 160}}}}}};
  d["clutter"] = {{"fabric", {{{"minMm", {20, 20, 20}}, {"maxMm", {300, 300, 80}}}}},
                  {"boxes", {{{"minMm", {20, 240, 200}}, {"maxMm", {120, 300, 210}}, {"material", "paper"}}}},
                  {"rods", {{{"fromMm", {30, 30, 250}}, {"toMm", {150, 60, 250}}, {"radiusMm", 6}, {"material", "metal"}}}},
                  {"scatter", {{"count", 25}, {"minMm", {20, 20, 90}}, {"maxMm", {300, 120, 130}}}}};
  d["seed"] = 11;
  return d;
}

TEST(Pack, ThreatHasTheDensityOfTheMugs) {
  const PackedBag bag = pack(threatBag(), "/");
  const Volume& v = bag.volume;
  auto valueAt = [&](Vec3f mm) { return v.normalizedAt(static_cast<int>(mm.x / 2), static_cast<int>(mm.y / 2), static_cast<int>(mm.z / 2)); };
  // Facing -y, the plate lies in x-z; a spike points along +x (the viewer's right).
  const float spike = valueAt({160 + 0.55f * 50, 160, 160});
  const float mugWall = valueAt({160 + 40 - 3, 60, 160});
  EXPECT_NEAR(spike, 0.55f, 0.02f);
  EXPECT_NEAR(mugWall, 0.55f, 0.02f);
  EXPECT_NEAR(spike, mugWall, 0.02f);
  EXPECT_LT(valueAt({160, 140, 160}), 0.02f) << "air in front of the plate";
  EXPECT_LT(valueAt({160, 160, 160}), 0.02f) << "the plate's central hole";
  bool threatRecorded = false;
  for (const auto& [key, value] : bag.keyValues) threatRecorded |= key == "unveil_pack_threat";
  EXPECT_TRUE(threatRecorded);
}

TEST(Pack, SameDescriptionAndSeedGiveIdenticalBytes) {
  const PackedBag a = pack(threatBag(), "/"), b = pack(threatBag(), "/");
  ASSERT_EQ(a.volume.bytes().size(), b.volume.bytes().size());
  EXPECT_TRUE(std::equal(a.volume.bytes().begin(), a.volume.bytes().end(), b.volume.bytes().begin()));
  EXPECT_EQ(a.keyValues, b.keyValues);
  json other = threatBag();
  other["seed"] = 12;
  const PackedBag c = pack(other, "/");
  EXPECT_FALSE(std::equal(a.volume.bytes().begin(), a.volume.bytes().end(), c.volume.bytes().begin()))
      << "the seed moves the scattered items and the fabric";
}

TEST(Pack, NrrdOutputRecordsWhereItemsCameFrom) {
  const ScratchDir dir;
  writeItem(dir);
  const PackedBag bag = pack(smallBag({{{"name", "cube"}, {"file", "item.nrrd"}, {"centerMm", {30, 30.5, 30}},
                                        {"window", {10, 200}}}}),
                             dir.path());
  vector::NrrdWriteOptions options;
  options.gzip = true;
  options.keyValues = bag.keyValues;
  const auto out = dir / "bag.nrrd";
  vector::writeNrrd(out, bag.volume, options);
  std::ifstream in(out, std::ios::binary);
  std::string header, line;
  while (std::getline(in, line) && !line.empty()) header += line + "\n";
  EXPECT_NE(header.find("unveil_pack_item0:=name=cube; file=item.nrrd; format=nrrd; originalType=uint8"),
            std::string::npos)
      << header;
  EXPECT_NE(header.find("unveil_pack_seed:=1"), std::string::npos);
  const Volume back = loadVolume(out);
  EXPECT_EQ(back.dims().x, 64);
  EXPECT_EQ(back.type(), VoxelType::kUint16);
  EXPECT_TRUE(std::equal(back.bytes().begin(), back.bytes().end(), bag.volume.bytes().begin()));
}

// Runs the whole pipeline on a broken description and checks that the message names the field.
void expectPackError(const json& description, const std::filesystem::path& base, const std::string& needle) {
  try {
    pack(description, base);
    ADD_FAILURE() << "expected a PackError for " << description.dump();
  } catch (const PackError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << "message: " << e.what();
  }
}

TEST(Pack, RefusesBadDescriptionsNamingTheField) {
  const ScratchDir dir;
  writeItem(dir);
  const json item = {{"file", "item.nrrd"}, {"centerMm", {30, 30.5, 30}}, {"window", {10, 200}}};
  const json good = smallBag({item});
  EXPECT_NO_THROW(pack(good, dir.path()));

  auto with = [&](auto edit) {
    json d = good;
    edit(d);
    return d;
  };
  expectPackError(with([](json& d) { d["colour"] = "red"; }), dir.path(), "colour: unknown field");
  expectPackError(with([](json& d) { d["items"][0]["positionMm"] = {1, 2, 3}; }), dir.path(),
                  "items[0].positionMm: unknown field");
  expectPackError(with([](json& d) { d.erase("grid"); }), dir.path(), "grid: is missing");
  expectPackError(with([](json& d) { d["grid"]["dims"] = {2048, 2048, 2048}; }), dir.path(),
                  "grid.dims: 8589934592 voxels exceed the limit");
  expectPackError(with([](json& d) { d["grid"]["dims"] = {64, -1, 64}; }), dir.path(), "grid.dims[1]: must be in");
  expectPackError(with([](json& d) { d["grid"]["spacingMm"] = {1, 0, 1}; }), dir.path(), "grid.spacingMm[1]");
  expectPackError(with([](json& d) { d["suitcase"]["maxMm"] = {62, 62, 90}; }), dir.path(), "suitcase: the box");
  expectPackError(with([](json& d) { d["items"][0]["file"] = "missing.vti"; }), dir.path(),
                  "items[0].file: no such file");
  expectPackError(with([](json& d) { d["items"][0]["centerMm"] = {3, 30, 30}; }), dir.path(),
                  "leaves the suitcase's inside");
  expectPackError(with([](json& d) { d["items"][0]["centerMm"] = {99, 30, 30}; }), dir.path(),
                  "items[0].centerMm: [99, 30, 30] is outside the suitcase");
  expectPackError(with([](json& d) { d["items"][0]["scale"] = 1000; }), dir.path(), "items[0].scale: must be in");
  expectPackError(with([](json& d) { d["items"][0]["window"] = {5, 5}; }), dir.path(), "items[0].window: must have lo < hi");
  expectPackError(with([](json& d) { d["items"][0]["quarterTurns"] = {0, 1.5, 0}; }), dir.path(),
                  "items[0].quarterTurns: must be an array of 3 integers");
  expectPackError(with([](json& d) { d["items"][0]["cropVoxels"] = {{"min", {0, 0, 0}}, {"max", {9, 5, 4}}}; }),
                  dir.path(), "items[0] (item).cropVoxels: max [9, 5, 4] exceeds");
  expectPackError(with([](json& d) { d["clutter"] = {{"boxes", {{{"minMm", {5, 5, 5}}, {"maxMm", {9, 9, 9}}, {"material", "cheese"}}}}}; }),
                  dir.path(), "clutter.boxes[0].material: unknown material 'cheese'");
  expectPackError(with([](json& d) { d["threat"] = {{"centerMm", {30, 30, 300}}}; }), dir.path(),
                  "threat.centerMm: [30, 30, 300] is outside the suitcase");
  expectPackError(with([](json& d) { d["threat"] = {{"centerMm", {30, 30, 30}}, {"facing", {0, 0, 0}}}; }), dir.path(),
                  "threat.facing: must not be the zero vector");
  expectPackError(with([](json& d) { d["seed"] = -4; }), dir.path(), "seed: must be in");
  EXPECT_THROW(parsePackSpec("{\"grid\": ", dir.path()), PackError);
  EXPECT_THROW(parsePackSpec(std::string(40, '[') + std::string(40, ']'), dir.path()), PackError);
  EXPECT_THROW(parsePackSpec("[1, 2]", dir.path()), PackError);
}

TEST(Pack, UnreadableItemNamesTheItem) {
  const ScratchDir dir;
  test::writeText(dir / "broken.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 6 5 4\nencoding: raw\n\nxx");
  expectPackError(smallBag({{{"file", "broken.nrrd"}, {"centerMm", {30, 30, 30}}, {"window", {0, 1}}}}), dir.path(),
                  "items[0] (broken).file: ");
}

TEST(Pack, DataRootResolvesItemFiles) {
  const ScratchDir dir;
  writeItem(dir);
  std::filesystem::create_directories(dir / "packs");
  json d = smallBag({{{"file", "item.nrrd"}, {"centerMm", {30, 30.5, 30}}, {"window", {10, 200}}}});
  d["dataRoot"] = "..";
  test::writeText(dir / "packs" / "bag.json", d.dump());
  const PackSpec spec = loadPackSpec(dir / "packs" / "bag.json");
  EXPECT_EQ(spec.items[0].path, dir / "packs" / ".." / "item.nrrd");
  // An explicit root wins over the description's.
  try {
    loadPackSpec(dir / "packs" / "bag.json", dir / "packs");
    ADD_FAILURE() << "the item is not under packs/";
  } catch (const PackError& e) {
    EXPECT_NE(std::string(e.what()).find("bag.json: items[0].file: no such file"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace unveil

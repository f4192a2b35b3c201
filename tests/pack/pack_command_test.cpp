// `unveil pack` end to end through its entry point: the shipped scenario is described correctly, a small bag is
// written and reads back, and usage or description errors give their exit codes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "app/commands.h"
#include "render/io/volume_loader.h"
#include "render/pack/pack_spec.h"

namespace unveil {
namespace {

namespace fs = std::filesystem;

fs::path tempPath(const std::string& name) { return fs::path(::testing::TempDir()) / ("unveil-pack-" + name); }

int run(std::vector<std::string> args) {
  args.insert(args.begin(), {"unveil", "pack"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return runPackCommand(static_cast<int>(argv.size()), argv.data());
}

TEST(PackCommand, ShippedScenarioIsAValidDescription) {
  const fs::path scenario = fs::path(UNVEIL_SOURCE_DIR) / "examples/packs/real-items-bag.json";
  // Its files live in shared/data beside the repository; read against that folder whatever the checkout is called.
  if (!fs::exists(fs::path(UNVEIL_SHARED_DATA_DIR) / "ct/vtk-js-datasets/engine.vti")) {
    GTEST_SKIP() << "shared data missing";
  }
  const PackSpec spec = loadPackSpec(scenario, fs::path(UNVEIL_SHARED_DATA_DIR));
  EXPECT_EQ(spec.items.size(), 5u);
  ASSERT_TRUE(spec.threat.has_value());
  EXPECT_EQ(spec.threat->mugCentersMm.size(), 4u);
}

TEST(PackCommand, WritesABagThatReadsBack) {
  const fs::path item = tempPath("item.nrrd");
  {
    std::string text = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nspacings: 2 2 2\nencoding: raw\n\n";
    text.append(64, static_cast<char>(200));
    std::ofstream(item, std::ios::binary) << text;
  }
  const fs::path description = tempPath("bag.json");
  std::ofstream(description) << R"({"grid": {"dims": [32, 32, 32], "spacingMm": [2, 2, 2]},
    "suitcase": {"minMm": [4, 4, 4], "maxMm": [60, 60, 60], "handle": false, "wheels": false},
    "items": [{"file": ")" << item.filename().string() << R"(", "centerMm": [32, 32, 32], "window": [100, 255]}]})";
  const fs::path out = tempPath("bag.nrrd");
  fs::remove(out);
  ASSERT_EQ(run({description.string(), "--out", out.string(), "--quiet"}), 0);
  const Volume bag = loadVolume(out);
  EXPECT_EQ(bag.dims().x, 32);
  EXPECT_EQ(bag.type(), VoxelType::kUint16);
  EXPECT_GT(bag.rawAt(16, 16, 16), 0.f) << "the item at the centre";
  ASSERT_EQ(run({description.string(), "--out", out.string(), "--encoding", "raw", "--quiet"}), 0);
  // The same world box in other voxel counts: the spacing follows, the item stays at the centre.
  ASSERT_EQ(run({description.string(), "--out", out.string(), "--dims", "48,40,16", "--quiet"}), 0);
  const Volume finer = loadVolume(out);
  EXPECT_EQ(finer.dims().x, 48);
  EXPECT_EQ(finer.dims().y, 40);
  EXPECT_EQ(finer.dims().z, 16);
  EXPECT_NEAR(finer.spacingMm().x, 64.f / 48.f, 1e-5f);
  EXPECT_NEAR(finer.spacingMm().y, 1.6f, 1e-5f);
  EXPECT_NEAR(finer.spacingMm().z, 4.f, 1e-5f);
  EXPECT_NEAR(finer.extentMm().x, 64.f, 1e-3f);
  EXPECT_GT(finer.rawAt(24, 20, 8), 0.f) << "the item at the centre";
  // More voxels than the limit are refused unless --max-voxels raises it.
  EXPECT_EQ(run({description.string(), "--out", out.string(), "--dims", "64,64,64", "--max-voxels", "200000", "--quiet"}), 1);
  EXPECT_EQ(run({description.string(), "--out", out.string(), "--dims", "64,64,64", "--max-voxels", "262144", "--quiet"}), 0);
  // Counts far beyond any axis, or below one, are refused by the axis limit, not wrapped into range.
  EXPECT_EQ(run({description.string(), "--out", out.string(), "--dims", "99999999999,64,64", "--quiet"}), 1);
  EXPECT_EQ(run({description.string(), "--out", out.string(), "--dims", "-4294967232,64,64", "--quiet"}), 1);
  EXPECT_EQ(run({description.string(), "--out", out.string(), "--dims", "1e300,64,64", "--quiet"}), 1);
  EXPECT_EQ(loadVolume(out).dims().z, 64);
}

TEST(PackCommand, ExitCodes) {
  EXPECT_EQ(run({"--help"}), 0);
  EXPECT_EQ(run({"--out", tempPath("x.nrrd").string()}), 2) << "no description";
  EXPECT_EQ(run({tempPath("none.json").string()}), 2) << "no --out";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", tempPath("x.nrrd").string(), "--encoding", "zip"}), 2);
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", tempPath("x.nrrd").string()}), 1) << "missing file";
  const std::string out = tempPath("x.nrrd").string();
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--dims", "64,64"}), 2) << "two numbers";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--dims", "64,64,64,1"}), 2) << "four numbers";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--dims", "64,nan,64"}), 2) << "not a number";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--dims", "64,64.5,64"}), 2) << "not whole";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--dims", "64,,64"}), 2) << "an empty number";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--max-voxels", "2e9"}), 2) << "beyond the ceiling";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", out, "--max-voxels", "1000.5"}), 2) << "not whole";
  const fs::path bad = tempPath("bad.json");
  std::ofstream(bad) << R"({"grid": {"dims": [32, 32, 32], "spacingMm": [2, 2, 2]}, "suitcase": {}})";
  EXPECT_EQ(run({bad.string(), "--out", tempPath("x.nrrd").string()}), 1);
}

TEST(PackCommand, RegridRefusesAxesAndSpacingsOutOfRange) {
  PackSpec spec;
  spec.dims = Vec3i{32, 32, 32};
  spec.spacingMm = Vec3f{2, 2, 2};
  EXPECT_THROW(regridPackSpec(spec, Vec3i{4, 32, 32}), PackError) << "fewer than 8 voxels on an axis";
  EXPECT_THROW(regridPackSpec(spec, Vec3i{32, 32, PackLimits::kMaxAxisVoxels + 1}), PackError);
  spec.spacingMm = Vec3f{0.06f, 2, 2};
  EXPECT_THROW(regridPackSpec(spec, Vec3i{64, 32, 32}), PackError) << "0.03 mm voxels";
  EXPECT_EQ(spec.dims.x, 32) << "a refusal leaves the grid as it was";
  PackLimits roomy;
  roomy.maxVoxels = PackLimits::kMaxVoxelsCeiling;
  spec.spacingMm = Vec3f{2, 2, 2};
  regridPackSpec(spec, Vec3i{512, 512, 800}, roomy);
  EXPECT_EQ(spec.dims.z, 800);
  EXPECT_NEAR(spec.spacingMm.z, 0.08f, 1e-6f);
  EXPECT_THROW(regridPackSpec(spec, Vec3i{1024, 1024, 1025}, roomy), PackError) << "past 2^30 voxels";
}

}  // namespace
}  // namespace unveil

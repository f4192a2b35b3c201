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
}

TEST(PackCommand, ExitCodes) {
  EXPECT_EQ(run({"--help"}), 0);
  EXPECT_EQ(run({"--out", tempPath("x.nrrd").string()}), 2) << "no description";
  EXPECT_EQ(run({tempPath("none.json").string()}), 2) << "no --out";
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", tempPath("x.nrrd").string(), "--encoding", "zip"}), 2);
  EXPECT_EQ(run({tempPath("none.json").string(), "--out", tempPath("x.nrrd").string()}), 1) << "missing file";
  const fs::path bad = tempPath("bad.json");
  std::ofstream(bad) << R"({"grid": {"dims": [32, 32, 32], "spacingMm": [2, 2, 2]}, "suitcase": {}})";
  EXPECT_EQ(run({bad.string(), "--out", tempPath("x.nrrd").string()}), 1);
}

}  // namespace
}  // namespace unveil

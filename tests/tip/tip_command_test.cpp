// `unveil tip`: the library listed, a picture of the asked size, a projection printed as JSON and written as NRRD,
// and a volume without a value scale refused with the flag to give.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "render/image/image.h"
#include "render/io/volume_loader.h"
#include "render/tip/threat_model.h"
#include "tests/tip/tip_test_util.h"
#include "vector/nrrd_writer.h"

namespace unveil {
namespace {

std::filesystem::path tempPath(const std::string& name) {
  return std::filesystem::path(::testing::TempDir()) / ("unveil-tip-" + name);
}

int run(std::vector<std::string> args) {
  args.insert(args.begin(), {"unveil", "tip"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return runTipCommand(static_cast<int>(argv.size()), argv.data());
}

TEST(TipCommand, ListNamesEveryThreatWithItsSizeAndMaterials) {
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(run({"list", "--json"}), 0);
  const auto list = nlohmann::json::parse(::testing::internal::GetCapturedStdout());
  ASSERT_EQ(list.size(), threatLibrary().size());
  for (std::size_t i = 0; i < list.size(); ++i) {
    const ThreatModel& m = threatLibrary()[i];
    EXPECT_EQ(list[i]["name"], m.name);
    EXPECT_NEAR(list[i]["sizeMm"][0].get<float>(), m.sizeMm().x, 1e-3f);
    EXPECT_EQ(list[i]["materials"].size(), m.materials().size());
  }
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(run({"list"}), 0);
  const std::string table = ::testing::internal::GetCapturedStdout();
  for (const ThreatModel& m : threatLibrary()) EXPECT_NE(table.find(m.name), std::string::npos) << m.name;
}

TEST(TipCommand, RenderWritesAPictureOfTheAskedSize) {
  const auto out = tempPath("shuriken.png");
  ASSERT_EQ(run({"render", "shuriken", "--out", out.string(), "--size", "96", "--voxels", "48"}), 0);
  const ImageRgba8 image = readImageFile(out.string());
  EXPECT_EQ(image.width, 96);
  EXPECT_EQ(image.height, 96);
  // The star covers a good part of the picture (its centre is the hole): count the clearly green pixels.
  std::size_t green = 0;
  for (std::size_t i = 0; i < image.pixels.size(); i += 4) green += image.pixels[i + 1] > 60 ? 1 : 0;
  EXPECT_GT(green, 96u * 96u / 20u);
  EXPECT_EQ(run({"render", "unicorn", "--out", out.string()}), 2);
}

TEST(TipCommand, ProjectPrintsTheProjectionAndWritesTheComposite) {
  const Volume bag = test::shelfBag(80, 2.f, true);
  vector::NrrdWriteOptions options;
  options.keyValues = {{"unveil_pack_description", "test"}};  // a packed bag written before the materials key
  const auto bagPath = tempPath("bag.nrrd");
  vector::writeNrrd(bagPath, bag, options);
  const auto out = tempPath("bag-tip.nrrd");
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"project", "--volume", bagPath.string(), "--threat", "shuriken", "--seed", "3", "--out", out.string()}), 0);
  const auto j = nlohmann::json::parse(::testing::internal::GetCapturedStdout());
  EXPECT_EQ(j["threat"], "shuriken");
  EXPECT_EQ(j["seed"], 3);
  EXPECT_EQ(j["primaryMaterial"], "ceramic");
  EXPECT_GT(j["sphere"]["radiusMm"].get<float>(), 50.f);
  EXPECT_EQ(j["anchorMm"].size(), 3u);
  EXPECT_GT(j["solid"]["voxels"].get<int>(), 0);
  EXPECT_EQ(j["solid"]["hitMarginMm"], 20.0);
  EXPECT_EQ(j["digest"].get<std::string>().size(), 16u);
  const Volume composite = loadVolume(out);
  EXPECT_NE(test::volumeHash(composite), test::volumeHash(bag));
  EXPECT_NE(composite.provenance.metadataValue("unveil_tip_threat"), nullptr);
  EXPECT_EQ(test::volumeHash(loadVolume(bagPath)), test::volumeHash(bag));  // the bag's file is untouched
}

TEST(TipCommand, AVolumeWithoutAScaleIsRefusedUnlessAProfileIsGiven) {
  Volume raw = test::shelfBag(64, 2.f, false);
  const auto path = tempPath("plain.nrrd");
  vector::writeNrrd(path, raw);  // no key/values: nothing says what its values mean
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run({"project", "--volume", path.string(), "--threat", "shuriken"}), 1);
  const std::string error = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(error.find("--material-scale"), std::string::npos) << error;
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(run({"project", "--volume", path.string(), "--threat", "shuriken", "--material-scale",
                 "air=0,fabric=10800,water=16800,ceramic=33000,steel=55200"}),
            0);
  const auto j = nlohmann::json::parse(::testing::internal::GetCapturedStdout());
  EXPECT_EQ(j["calibration"], "material-scale profile");
  EXPECT_FLOAT_EQ(j["primaryValue"].get<float>(), 33000.f);
}

}  // namespace
}  // namespace unveil

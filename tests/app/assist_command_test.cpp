// `unveil assist`: candidates of a packed bag printed as JSON lines, weights read and refused, weights fitted on a
// list of labelled bags and written where asked.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "render/assist/candidates.h"
#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/pack/bag_packer.h"
#include "vector/nrrd_writer.h"

namespace unveil {
namespace {

std::filesystem::path tempPath(const std::string& name) {
  return std::filesystem::path(::testing::TempDir()) / ("unveil-assist-" + name);
}

int run(std::vector<std::string> args) {
  args.insert(args.begin(), {"unveil", "assist"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return runAssistCommand(static_cast<int>(argv.size()), argv.data());
}

// A packed bag of clothes, with a steel blade when asked, written with the packer's record of its value scale.
std::filesystem::path writeBag(const std::string& name, bool blade) {
  Volume v(VoxelType::kUint16, {120, 80, 48}, {1.f, 1.f, 1.f});
  BagWriter w(v);
  paintFabric(w, {4, 4, 4}, {116, 76, 20}, 3, DemoMaterials::kFabric);
  if (blade) paintBox(w, {20, 30, 24}, {120 - 20, 52, 26.5f}, DemoMaterials::kMetal);
  vector::NrrdWriteOptions options;
  std::string record = "scale=60000; air=0";
  for (const auto& [material, density] : namedMaterials()) record += "; " + material + "=" + std::to_string(density);
  options.keyValues.emplace_back(std::string(kPackMaterialsKey), record);
  const auto path = tempPath(name);
  vector::writeNrrd(path, v, options);
  return path;
}

std::vector<nlohmann::json> jsonLines(const std::string& text) {
  std::vector<nlohmann::json> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

void writeText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

TEST(AssistCommand, FindPrintsTheCandidatesBestFirstThenASummary) {
  const auto bag = writeBag("blade.nrrd", true);
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"find", bag.string()}), 0);
  const auto lines = jsonLines(::testing::internal::GetCapturedStdout());
  ASSERT_GE(lines.size(), 2u);
  const nlohmann::json& first = lines.front();
  EXPECT_EQ(first["index"], 1);
  EXPECT_EQ(first["class"], "metal");
  EXPECT_NEAR(first["lengthMm"].get<double>(), 80.0, 2.0);
  EXPECT_NEAR(first["centerMm"][2].get<double>(), 25.0, 1.0);
  EXPECT_EQ(first["outlineMm"].size(), 8u);
  EXPECT_TRUE(first["why"].is_string());
  // A box-shaped blade fills its principal box.
  EXPECT_GT(first["solidity"].get<double>(), 0.7);
  EXPECT_LE(first["solidity"].get<double>(), 1.0);
  const nlohmann::json& summary = lines.back()["summary"];
  EXPECT_EQ(summary["candidates"].get<std::size_t>(), lines.size() - 1);
  EXPECT_FALSE(summary["budgetExceeded"].get<bool>());
  EXPECT_TRUE(summary["bands"].contains("metal"));

  // A budget of nothing stops the search and says so; a list bounded to none lists none.
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"find", bag.string(), "--budget-ms", "0"}), 0);
  const auto stopped = jsonLines(::testing::internal::GetCapturedStdout());
  ASSERT_EQ(stopped.size(), 1u);
  EXPECT_TRUE(stopped[0]["summary"]["budgetExceeded"].get<bool>());
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"find", bag.string(), "--max-candidates", "0"}), 0);
  EXPECT_EQ(jsonLines(::testing::internal::GetCapturedStdout()).size(), 1u);
}

TEST(AssistCommand, FindReadsWeightsAndRefusesBadOnes) {
  const auto bag = writeBag("blade-weights.nrrd", true);
  // Weights that score everything the same: every candidate gets the logistic of the bias.
  CandidateWeights flat;
  flat.bias = 0.f;
  const auto weights = tempPath("flat.json");
  writeText(weights, candidateWeightsJson(flat));
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"find", bag.string(), "--weights", weights.string()}), 0);
  const auto lines = jsonLines(::testing::internal::GetCapturedStdout());
  ASSERT_GE(lines.size(), 2u);
  EXPECT_NEAR(lines[0]["score"].get<double>(), 0.5, 1e-6);
  // The two sets in code by name: the same candidates, the blade first, each scored as its set says (the scores of
  // the default run are the built-in set's).
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"find", bag.string()}), 0);
  const auto byDefault = jsonLines(::testing::internal::GetCapturedStdout());
  for (const std::string name : {"hand-chosen", "built-in"}) {
    ::testing::internal::CaptureStdout();
    ASSERT_EQ(run({"find", bag.string(), "--weights", name}), 0);
    const auto named = jsonLines(::testing::internal::GetCapturedStdout());
    ASSERT_EQ(named.size(), lines.size()) << name;
    EXPECT_EQ(named[0]["class"], "metal") << name;
    EXPECT_NEAR(named[0]["lengthMm"].get<double>(), 80.0, 2.0) << name;
    if (name == "built-in") EXPECT_EQ(named[0]["score"], byDefault[0]["score"]);
    else EXPECT_NE(named[0]["score"], byDefault[0]["score"]);
  }

  const auto bad = tempPath("bad.json");
  writeText(bad, R"({"bias": 1})");
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run({"find", bag.string(), "--weights", bad.string()}), 2);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("missing"), std::string::npos);
  EXPECT_EQ(run({"find", bag.string(), "--budget-ms", "-1"}), 2);
  EXPECT_EQ(run({"find"}), 2);
  EXPECT_EQ(run({"sift"}), 2);

  // A volume whose file says nothing about its values needs a profile, and the refusal says so.
  Volume raw(VoxelType::kUint8, {8, 8, 8}, {1.f, 1.f, 1.f});
  const auto rawPath = tempPath("raw.nrrd");
  vector::writeNrrd(rawPath, raw);
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run({"find", rawPath.string()}), 2);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("--material-scale"), std::string::npos);
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(run({"find", rawPath.string(), "--material-scale", "air=0,organic=100,water=60,aluminium=180,steel=250"}), 0);
  ::testing::internal::GetCapturedStdout();
}

TEST(AssistCommand, FitWritesWeightsThatRankTheThreatFirst) {
  const auto threat = writeBag("fit-threat.nrrd", true);
  const auto clean = writeBag("fit-clean.nrrd", false);
  // Coins in a bag of their own: candidates that are not the threat.
  Volume coins(VoxelType::kUint16, {110, 80, 30}, {1.f, 1.f, 1.f});
  {
    BagWriter w(coins);
    for (int i = 0; i < 4; ++i) {
      const Vec3f c{15.f + 24.f * static_cast<float>(i), 40.f, 10.f};
      paintCylinder(w, c, c + Vec3f{0, 0, 2.f}, 10.f, DemoMaterials::kMetal - 0.03f);
    }
  }
  vector::NrrdWriteOptions options;
  std::string record = "scale=60000; air=0";
  for (const auto& [material, density] : namedMaterials()) record += "; " + material + "=" + std::to_string(density);
  options.keyValues.emplace_back(std::string(kPackMaterialsKey), record);
  const auto coinsPath = tempPath("fit-coins.nrrd");
  vector::writeNrrd(coinsPath, coins, options);
  const auto list = tempPath("list.json");
  writeText(list, R"({"bags": [{"file": ")" + threat.filename().string() +
                      R"(", "threatBoxMm": [[15, 25, 20], [105, 57, 30]]}, {"file": ")" + clean.filename().string() +
                      R"("}, {"file": ")" + coinsPath.filename().string() + R"("}]})");
  const auto out = tempPath("fitted.json");
  std::filesystem::remove(out);
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"fit", "--bags", list.string(), "--out", out.string()}), 0);
  const auto summary = nlohmann::json::parse(::testing::internal::GetCapturedStdout());
  EXPECT_EQ(summary["bags"], 3);
  EXPECT_EQ(summary["threatBagsWithACandidate"], 1);
  EXPECT_GE(summary["positives"].get<int>(), 1);
  EXPECT_GE(summary["negatives"].get<int>(), 4);
  std::ifstream in(out);
  std::stringstream text;
  text << in.rdbuf();
  const CandidateWeights fitted = parseCandidateWeights(text.str());
  // The fitted weights put the blade first in its bag.
  const auto fittedPath = tempPath("fitted-again.json");
  writeText(fittedPath, candidateWeightsJson(fitted));
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run({"find", threat.string(), "--weights", fittedPath.string()}), 0);
  const auto lines = jsonLines(::testing::internal::GetCapturedStdout());
  ASSERT_GE(lines.size(), 2u);
  EXPECT_EQ(lines[0]["class"], "metal");
  EXPECT_NEAR(lines[0]["lengthMm"].get<double>(), 80.0, 2.0);
  EXPECT_GT(lines[0]["score"].get<double>(), 0.5);

  // Bags without a threat cannot be fitted on; a list that is not the format is refused naming the field.
  writeText(list, R"({"bags": [{"file": ")" + clean.filename().string() + R"("}, {"file": ")" +
                      coinsPath.filename().string() + R"("}]})");
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run({"fit", "--bags", list.string(), "--out", out.string()}), 1);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("cannot fit"), std::string::npos);
  writeText(list, R"({"bags": [{"file": "a.nrrd", "threat": 1}]})");
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run({"fit", "--bags", list.string(), "--out", out.string()}), 2);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("'threat'"), std::string::npos);
}

}  // namespace
}  // namespace unveil

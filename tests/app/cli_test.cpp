// `unveil render`, `pick` and `token`: files written, JSON printed, bad input rejected with the field named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "render/image/image.h"
#include "session/access.h"
#include "session/token_file.h"

namespace unveil {
namespace {

std::filesystem::path tempPath(const std::string& name) {
  return std::filesystem::path(::testing::TempDir()) / ("unveil-cli-" + name);
}

std::filesystem::path writeView(const std::string& name, const std::string& json) {
  const auto p = tempPath(name);
  std::ofstream(p) << json;
  return p;
}

int run(int (*command)(int, char**), std::vector<std::string> args) {
  args.insert(args.begin(), {"unveil", "cmd"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return command(static_cast<int>(argv.size()), argv.data());
}

constexpr const char* kCamera =
    R"("camera": {"eye": [611.4, -737.9, 860.8], "center": [300, 300, 290], "up": [0, 0, 1], "fovYDegrees": 40})";

TEST(Cli, RenderWritesAnImageOfTheAskedSize) {
  const auto view = writeView("view.json", std::string(R"({"width": 96, "height": 64, )") + kCamera + "}");
  for (const std::string ext : {".png", ".jpg"}) {
    const auto out = tempPath("out" + ext);
    std::filesystem::remove(out);
    ASSERT_EQ(run(runRenderCommand, {"--volume", "demo:32", "--view", view.string(), "--out", out.string()}), 0);
    const ImageRgba8 image = readImageFile(out);
    EXPECT_EQ(image.width, 96);
    EXPECT_EQ(image.height, 64);
  }
}

TEST(Cli, RenderRejectsUnknownKeysAndOutOfRangeValuesNamingTheField) {
  const auto out = tempPath("bad.png");
  struct Case {
    std::string json, field;
  };
  const std::vector<Case> cases{
      {std::string(R"({"width": 96, "height": 64, "colour": 1, )") + kCamera + "}", "colour"},
      {std::string(R"({"width": 96, "height": 64, )") + kCamera + R"(, "lens": {"centerPx": [1, 2], "radiusPx": -5}})",
       "lens.radiusPx"},
      {std::string(R"({"width": 96, "height": 64, )") + kCamera + R"(, "lens": {"centerPx": [1, 2], "attraction": 2}})",
       "lens.attraction"},
  };
  for (const auto& c : cases) {
    const auto view = writeView("bad.json", c.json);
    ::testing::internal::CaptureStderr();
    EXPECT_EQ(run(runRenderCommand, {"--volume", "demo:32", "--view", view.string(), "--out", out.string()}), 2);
    const std::string err = ::testing::internal::GetCapturedStderr();
    EXPECT_NE(err.find(c.field), std::string::npos) << err;
  }
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run(runRenderCommand, {"--volume", "demo:32", "--frobnicate"}), 2);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("--frobnicate"), std::string::npos);
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(run(runRenderCommand, {"--volume", "/nonexistent/file.nrrd", "--out", out.string()}), 1);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("nonexistent"), std::string::npos);
}

TEST(Cli, PickPrintsThePointAndTheResolvedLens) {
  const auto view = writeView("pick.json", std::string(R"({"width": 320, "height": 240, )") + kCamera + "}");
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run(runPickCommand, {"--volume", "demo:128", "--view", view.string(), "--px", "160", "120"}), 0);
  const auto hit = nlohmann::json::parse(::testing::internal::GetCapturedStdout());
  ASSERT_TRUE(hit.at("hit").get<bool>());
  ASSERT_EQ(hit.at("point").size(), 3u);
  const auto& lens = hit.at("lens");
  EXPECT_TRUE(lens.at("standoff").is_number()) << lens.dump();
  EXPECT_TRUE(lens.at("fovDegrees").is_number());
  EXPECT_EQ(lens.at("target"), hit.at("point"));
  EXPECT_EQ(lens.at("centerPx"), nlohmann::json::array({160.0, 120.0}));

  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run(runPickCommand, {"--volume", "demo:32", "--view", view.string(), "--px", "1", "1"}), 0);
  EXPECT_EQ(nlohmann::json::parse(::testing::internal::GetCapturedStdout()), nlohmann::json({{"hit", false}}));
}

TEST(Cli, TokenNewAddsAnEntryTheServerTakesAndKeepsTheOthers) {
  const auto file = tempPath("tokens.json");
  std::filesystem::remove(file);
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(run(runTokenCommand, {"new", "--user", "sam", "--role", "screener", "--tokens-file", file.string(),
                                  "--note", "gate B"}),
            0);
  ASSERT_EQ(run(runTokenCommand, {"new", "--user", "ada", "--role", "admin", "--tokens-file", file.string()}), 0);
  const std::string printed = ::testing::internal::GetCapturedStdout();
  const std::string first = printed.substr(0, printed.find('\n'));
  const session::TokenStore store = session::TokenStore::load(file);
  ASSERT_EQ(store.size(), 2u);
  EXPECT_EQ(store.verify(first), (session::Identity{"sam", session::Role::kScreener, session::tokenId(first)}));
  EXPECT_EQ(store.entry(session::tokenId(first))->note, "gate B");
  EXPECT_EQ(std::filesystem::status(file).permissions() & std::filesystem::perms::all,
            std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  EXPECT_EQ(run(runTokenCommand, {"new", "--user", "bad name", "--role", "screener", "--tokens-file", file.string()}),
            2);
  EXPECT_EQ(run(runTokenCommand, {"new", "--user", "x", "--role", "root", "--tokens-file", file.string()}), 2);
  EXPECT_EQ(session::TokenStore::load(file).size(), 2u);
  std::filesystem::remove(file);
}

}  // namespace
}  // namespace unveil

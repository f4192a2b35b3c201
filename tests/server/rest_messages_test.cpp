// REST body parsing: the view description part keeps its own field paths; the request's own keys are checked.
#include "protocol/rest_messages.h"

#include <gtest/gtest.h>

#include "protocol/errors.h"
#include "protocol/json_guard.h"

namespace unveil::protocol {
namespace {

using nlohmann::json;

json parseText(const std::string& text) { return parseJsonLimited(text, ProtocolLimits{}); }

std::string fieldOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const ProtocolError& e) {
    return e.field().empty() ? "<message>" : e.field();
  }
  return "<accepted>";
}

TEST(RestMessages, RenderRequest) {
  const auto r = parseRenderRequest(
      parseText(R"({"volume": "demo-bag", "width": 64, "height": 48, "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]},
                   "format": "jpeg", "quality": 70})"),
      {});
  EXPECT_EQ(r.volume, "demo-bag");
  EXPECT_EQ(r.view.width, 64);
  EXPECT_EQ(r.jpegQuality, 70);
  EXPECT_EQ(parseRenderRequest(toJson(r), {}), r);
  const auto png = parseRenderRequest(
      parseText(R"({"volume": "v", "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}, "format": "png"})"), {});
  EXPECT_EQ(png.format, ImageFormat::kPng);
}

TEST(RestMessages, RenderRequestErrorsNameFields) {
  const ProtocolLimits limits;
  const auto field = [&](const std::string& text) {
    return fieldOf([&] { parseRenderRequest(parseText(text), limits); });
  };
  EXPECT_EQ(field(R"({"camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"), "volume");
  EXPECT_EQ(field(R"({"volume": "v"})"), "camera");
  EXPECT_EQ(field(R"({"volume": "../x", "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"), "volume");
  EXPECT_EQ(field(R"({"volume": "v", "format": "gif", "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"),
            "format");
  EXPECT_EQ(field(R"({"volume": "v", "quality": 0, "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"),
            "quality");
  EXPECT_EQ(field(R"({"volume": "v", "format": "png", "quality": 50, "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"),
            "quality");
  EXPECT_EQ(field(R"({"volume": "v", "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}, "lens": {"radiusPx": 9}})"),
            "lens.centerPx");
  EXPECT_EQ(field(R"({"volume": "v", "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}, "extra": 1})"), "extra");
  EXPECT_EQ(field(R"([1])"), "<message>");
}

TEST(RestMessages, PickAndLoadRequests) {
  const auto pick = parsePickRequest(
      parseText(R"({"volume": "v", "px": [10, 20], "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"), {});
  EXPECT_EQ(pick.px[1], 20.0);
  EXPECT_EQ(parsePickRequest(toJson(pick), {}), pick);
  EXPECT_EQ(fieldOf([] { parsePickRequest(parseText(R"({"volume": "v", "camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})"), {}); }),
            "px");
  const auto load = parseVolumeLoadRequest(parseText(R"({"path": "ct/head.nrrd", "id": "head"})"), {});
  EXPECT_EQ(load.path, "ct/head.nrrd");
  EXPECT_EQ(load.id, "head");
  EXPECT_EQ(fieldOf([] { parseVolumeLoadRequest(parseText(R"({"path": ""})"), {}); }), "path");
  EXPECT_EQ(fieldOf([] { parseVolumeLoadRequest(parseText(R"({"path": "a", "id": "a b"})"), {}); }), "id");
}

TEST(RestMessages, VolumeIds) {
  EXPECT_TRUE(isValidVolumeId("demo-bag"));
  EXPECT_TRUE(isValidVolumeId("CT_1.v2"));
  EXPECT_FALSE(isValidVolumeId(""));
  EXPECT_FALSE(isValidVolumeId(".hidden"));
  EXPECT_FALSE(isValidVolumeId("a/b"));
  EXPECT_FALSE(isValidVolumeId(std::string(65, 'a')));
  EXPECT_EQ(volumeIdFromName("head scan (1)"), "head-scan--1-");
  EXPECT_EQ(volumeIdFromName("..."), "volume");
  EXPECT_TRUE(isValidVolumeId(volumeIdFromName(std::string(200, 'x'))));
}

}  // namespace
}  // namespace unveil::protocol

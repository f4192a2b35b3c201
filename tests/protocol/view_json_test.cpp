// Tests of the view description's JSON form: defaults, round trip, and one rejection per rule with its field path.
#include "protocol/view_json.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <optional>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include "protocol/errors.h"
#include "protocol/json_guard.h"

namespace unveil::protocol {
namespace {

using nlohmann::json;

ViewDescription parseText(std::string_view text, const ProtocolLimits& limits = {}) {
  return parseViewDescription(parseJsonLimited(text, limits), limits);
}

std::optional<ProtocolError> viewError(const json& j, const ProtocolLimits& limits = {}) {
  try {
    parseViewDescription(j, limits);
  } catch (const ProtocolError& e) {
    return e;
  }
  return std::nullopt;
}

json minimalView() {
  return json::parse(R"({"camera": {"eye": [0, -500, 0], "center": [0, 0, 0]}})");
}

// Every field set to a value other than its default.
json fullView() {
  return json::parse(R"({
    "width": 1024, "height": 768,
    "camera": {"eye": [120.5, -300, 80], "center": [128, 128, 64], "up": [0, 0, 1], "fovYDegrees": 35},
    "transferFunction": {"points": [
      {"value": 0.9, "rgba": [1, 1, 1, 0.9]},
      {"value": 0.1, "rgba": [0, 0, 0, 0]},
      {"value": 0.4, "rgba": [1, 0.5, 0.25, 0.3]}]},
    "shading": {"enabled": false, "ambient": 0.1, "diffuse": 0.8, "specular": 0.5, "shininess": 64},
    "stepVoxels": 0.25,
    "background": [0.1, 0.2, 0.3],
    "lens": {"centerPx": [512, 384], "radiusPx": 150, "target": [128, 130, 60], "attraction": 0.75,
             "fovDegrees": "auto", "yawDegrees": 10, "pitchDegrees": -5, "standoff": 12.5,
             "falloff": "quadratic", "innerRadius": 0.6, "progress": 0.5,
             "path": [[100, 100, 60], [120, 125, 61]],
             "focusTransferFunction": {"preset": "ct-bone"},
             "focusShading": {"enabled": true, "ambient": 0.3, "diffuse": 0.6, "specular": 0.2, "shininess": 16}}
  })");
}

TEST(ViewJson, DefaultsFillEverythingButTheCamera) {
  const ViewDescription view = parseViewDescription(minimalView(), ProtocolLimits{});
  EXPECT_EQ(view.width, 800);
  EXPECT_EQ(view.height, 600);
  EXPECT_EQ(view.camera.eye, (Vec3{0, -500, 0}));
  EXPECT_EQ(view.camera.center, (Vec3{0, 0, 0}));
  EXPECT_EQ(view.camera.up, (Vec3{0, 0, 1}));
  EXPECT_EQ(view.camera.fovYDegrees, 40.0);
  EXPECT_EQ(view.transferFunction.preset, "baggage");
  EXPECT_TRUE(view.transferFunction.points.empty());
  EXPECT_TRUE(view.shading.enabled);
  EXPECT_EQ(view.shading.ambient, 0.25);
  EXPECT_EQ(view.shading.diffuse, 0.7);
  EXPECT_EQ(view.shading.specular, 0.3);
  EXPECT_EQ(view.shading.shininess, 32.0);
  EXPECT_EQ(view.stepVoxels, 0.5);
  EXPECT_EQ(view.background, (std::array<double, 3>{0, 0, 0}));
  EXPECT_FALSE(view.lens.has_value());
}

TEST(ViewJson, LensDefaultsNeedOnlyTheCentre) {
  json j = minimalView();
  j["lens"] = {{"centerPx", {10.5, -3}}};
  const ViewDescription view = parseViewDescription(j, ProtocolLimits{});
  ASSERT_TRUE(view.lens.has_value());
  const LensDescription& lens = *view.lens;
  EXPECT_EQ(lens.centerPx, (std::array<double, 2>{10.5, -3}));
  EXPECT_EQ(lens.radiusPx, 120.0);
  EXPECT_FALSE(lens.target.has_value());
  EXPECT_EQ(lens.attraction, 1.0);
  EXPECT_FALSE(lens.fovDegrees.isAuto);
  EXPECT_EQ(lens.fovDegrees.value, 120.0);
  EXPECT_EQ(lens.yawDegrees, 0.0);
  EXPECT_EQ(lens.pitchDegrees, 0.0);
  EXPECT_TRUE(lens.standoff.isAuto);
  EXPECT_EQ(lens.falloff, "smooth");
  EXPECT_EQ(lens.innerRadius, 0.8);
  EXPECT_EQ(lens.progress, 1.0);
  EXPECT_TRUE(lens.path.isAuto) << "the automatic path is the default";
  EXPECT_TRUE(lens.path.waypoints.empty());
  EXPECT_FALSE(lens.focusTransferFunction.has_value());
  EXPECT_FALSE(lens.focusShading.has_value());
}

TEST(ViewJson, FullDescriptionIsReadFieldByField) {
  const ViewDescription view = parseViewDescription(fullView(), ProtocolLimits{});
  EXPECT_EQ(view.width, 1024);
  EXPECT_EQ(view.height, 768);
  EXPECT_EQ(view.camera.eye, (Vec3{120.5, -300, 80}));
  EXPECT_EQ(view.camera.fovYDegrees, 35.0);
  EXPECT_TRUE(view.transferFunction.preset.empty());
  ASSERT_EQ(view.transferFunction.points.size(), 3u);
  EXPECT_FALSE(view.shading.enabled);
  EXPECT_EQ(view.shading.shininess, 64.0);
  EXPECT_EQ(view.stepVoxels, 0.25);
  EXPECT_EQ(view.background, (std::array<double, 3>{0.1, 0.2, 0.3}));
  ASSERT_TRUE(view.lens.has_value());
  const LensDescription& lens = *view.lens;
  EXPECT_EQ(lens.centerPx, (std::array<double, 2>{512, 384}));
  EXPECT_EQ(lens.radiusPx, 150.0);
  ASSERT_TRUE(lens.target.has_value());
  EXPECT_EQ(*lens.target, (Vec3{128, 130, 60}));
  EXPECT_EQ(lens.attraction, 0.75);
  EXPECT_TRUE(lens.fovDegrees.isAuto);
  EXPECT_EQ(lens.yawDegrees, 10.0);
  EXPECT_EQ(lens.pitchDegrees, -5.0);
  EXPECT_FALSE(lens.standoff.isAuto);
  EXPECT_EQ(lens.standoff.value, 12.5);
  EXPECT_EQ(lens.falloff, "quadratic");
  EXPECT_EQ(lens.innerRadius, 0.6);
  EXPECT_EQ(lens.progress, 0.5);
  EXPECT_FALSE(lens.path.isAuto);
  ASSERT_EQ(lens.path.waypoints.size(), 2u);
  EXPECT_EQ(lens.path.waypoints[1], (Vec3{120, 125, 61}));
  ASSERT_TRUE(lens.focusTransferFunction.has_value());
  EXPECT_EQ(lens.focusTransferFunction->preset, "ct-bone");
  ASSERT_TRUE(lens.focusShading.has_value());
  EXPECT_EQ(lens.focusShading->shininess, 16.0);
}

TEST(ViewJson, ControlPointsAreSortedByValue) {
  const ViewDescription view = parseViewDescription(fullView(), ProtocolLimits{});
  const auto& points = view.transferFunction.points;
  ASSERT_EQ(points.size(), 3u);
  EXPECT_EQ(points[0].value, 0.1);
  EXPECT_EQ(points[1].value, 0.4);
  EXPECT_EQ(points[1].rgba, (std::array<double, 4>{1, 0.5, 0.25, 0.3}));
  EXPECT_EQ(points[2].value, 0.9);
  const json written = toJson(view);
  EXPECT_EQ(written["transferFunction"]["points"][0]["value"].get<double>(), 0.1);
  EXPECT_EQ(written["transferFunction"]["points"][2]["value"].get<double>(), 0.9);
}

TEST(ViewJson, FullDescriptionRoundTrips) {
  const ViewDescription view = parseViewDescription(fullView(), ProtocolLimits{});
  const json written = toJson(view);
  EXPECT_EQ(parseViewDescription(written, ProtocolLimits{}), view);
  // Through text as well, as it travels.
  EXPECT_EQ(parseText(written.dump()), view);
  // Writing is a fixed point after one parse.
  EXPECT_EQ(toJson(parseViewDescription(written, ProtocolLimits{})), written);
}

TEST(ViewJson, MinimalDescriptionRoundTrips) {
  const ViewDescription view = parseViewDescription(minimalView(), ProtocolLimits{});
  EXPECT_EQ(parseText(toJson(view).dump()), view);
  json withLens = minimalView();
  withLens["lens"] = {{"centerPx", {0, 0}}};
  const ViewDescription lensView = parseViewDescription(withLens, ProtocolLimits{});
  EXPECT_EQ(parseText(toJson(lensView).dump()), lensView);
}

TEST(ViewJson, EqualityIgnoresTheValueOfAutoSettings) {
  EXPECT_EQ((AutoOr{true, 3.0}), (AutoOr{true, 0.0}));
  EXPECT_NE((AutoOr{false, 3.0}), (AutoOr{false, 0.0}));
  EXPECT_NE((AutoOr{false, 0.0}), (AutoOr{true, 0.0}));
}

// Random valid descriptions with awkward doubles must survive toJson, dump, parse unchanged.
TEST(ViewJson, RandomDescriptionsRoundTripThroughText) {
  std::mt19937_64 rng(20240611);
  const auto uniform = [&rng](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  const auto chance = [&rng](double p) { return std::bernoulli_distribution(p)(rng); };
  const auto vec3 = [&uniform] { return Vec3{uniform(-1e4, 1e4), uniform(-1e4, 1e4), uniform(-1e4, 1e4)}; };
  const auto transferFunction = [&](void) {
    TransferFunctionDescription tf;
    if (chance(0.3)) {
      tf.preset = std::string(kTransferFunctionPresets[rng() % kTransferFunctionPresets.size()]);
      return tf;
    }
    const std::size_t count = 1 + rng() % 20;
    std::vector<double> values;
    for (std::size_t i = 0; i < count; ++i) {
      values.push_back(uniform(0, 1));
    }
    std::sort(values.begin(), values.end());
    values.erase(std::unique(values.begin(), values.end()), values.end());
    for (const double v : values) {
      tf.points.push_back(ControlPoint{v, {uniform(0, 1), uniform(0, 1), uniform(0, 1), uniform(0, 1)}});
    }
    return tf;
  };
  const auto shading = [&] {
    return ShadingDescription{chance(0.5), uniform(0, 10), uniform(0, 10), uniform(0, 10), uniform(1, 1000)};
  };

  for (int iteration = 0; iteration < 300; ++iteration) {
    ViewDescription view;
    view.width = 16 + static_cast<int>(rng() % (7680 - 16 + 1));
    view.height = 16 + static_cast<int>(rng() % (4320 - 16 + 1));
    view.camera.eye = vec3();
    view.camera.center = vec3();
    view.camera.up = Vec3{uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)};
    view.camera.fovYDegrees = uniform(1e-6, 169.999);
    view.transferFunction = transferFunction();
    view.shading = shading();
    view.stepVoxels = uniform(0.05, 4);
    view.background = {uniform(0, 1), uniform(0, 1), uniform(0, 1)};
    if (chance(0.7)) {
      LensDescription lens;
      lens.centerPx = {uniform(-1e5, 1e5), uniform(-1e5, 1e5)};
      lens.radiusPx = uniform(8, 4096);
      if (chance(0.5)) {
        lens.target = vec3();
      }
      lens.attraction = uniform(0, 1);
      lens.fovDegrees = chance(0.5) ? AutoOr{true, 0} : AutoOr{false, uniform(1, 180)};
      lens.yawDegrees = uniform(-180, 180);
      lens.pitchDegrees = uniform(-89, 89);
      lens.standoff = chance(0.5) ? AutoOr{true, 0} : AutoOr{false, uniform(1e-9, 1e3)};
      lens.falloff = chance(0.5) ? "smooth" : "quadratic";
      lens.innerRadius = uniform(0, 1);
      lens.progress = uniform(0, 1);
      lens.path.isAuto = chance(0.3);
      const std::size_t waypoints = lens.path.isAuto ? 0 : rng() % (kMaxLensWaypoints + 1);
      for (std::size_t i = 0; i < waypoints; ++i) {
        lens.path.waypoints.push_back(vec3());
      }
      if (chance(0.5)) {
        lens.focusTransferFunction = transferFunction();
      }
      if (chance(0.5)) {
        lens.focusShading = shading();
      }
      view.lens = lens;
    }
    SCOPED_TRACE(toJson(view).dump());
    ASSERT_EQ(parseText(toJson(view).dump()), view);
  }
}

TEST(ViewJson, BoundaryValuesAreAccepted) {
  const std::vector<std::pair<std::string, json>> cases = {
      {"/width", 16}, {"/width", 7680}, {"/height", 16}, {"/height", 4320},
      {"/camera/fovYDegrees", 1e-9}, {"/camera/fovYDegrees", 169.999},
      {"/shading/ambient", 0}, {"/shading/diffuse", 10}, {"/shading/shininess", 1}, {"/shading/shininess", 1000},
      {"/stepVoxels", 0.05}, {"/stepVoxels", 4}, {"/background", {0, 1, 0.5}},
      {"/lens/radiusPx", 8}, {"/lens/radiusPx", 4096}, {"/lens/attraction", 0}, {"/lens/attraction", 1},
      {"/lens/fovDegrees", 1}, {"/lens/fovDegrees", 180}, {"/lens/fovDegrees", "auto"},
      {"/lens/yawDegrees", -180}, {"/lens/yawDegrees", 180}, {"/lens/pitchDegrees", -89},
      {"/lens/pitchDegrees", 89}, {"/lens/standoff", 1e-9}, {"/lens/standoff", "auto"},
      {"/lens/falloff", "smooth"}, {"/lens/innerRadius", 0}, {"/lens/innerRadius", 0.999999},
      {"/lens/progress", 0}, {"/lens/centerPx", {-5000, 99999}}, {"/lens/path", json::array()},
      {"/transferFunction", {{"preset", "grayscale"}}},
      {"/transferFunction/points/0/rgba", {0, 0, 0, 0}}, {"/transferFunction/points/0/value", 0},
  };
  for (const auto& [pointer, value] : cases) {
    SCOPED_TRACE(pointer + " = " + value.dump());
    json j = fullView();
    j[json::json_pointer(pointer)] = value;
    const auto error = viewError(j);
    EXPECT_FALSE(error.has_value()) << error->what();
  }
}

TEST(ViewJson, EightWaypointsAndMaximumControlPointsAreAccepted) {
  json j = fullView();
  j["lens"]["path"] = json::array();
  for (std::size_t i = 0; i < kMaxLensWaypoints; ++i) {
    j["lens"]["path"].push_back({static_cast<double>(i), 0, 0});
  }
  json points = json::array();
  for (std::size_t i = 0; i < ProtocolLimits::kDefaultMaxTransferFunctionPoints; ++i) {
    points.push_back({{"value", static_cast<double>(i) / 1000.0}, {"rgba", {0, 0, 0, 0}}});
  }
  j["transferFunction"]["points"] = points;
  const ViewDescription view = parseViewDescription(j, ProtocolLimits{});
  EXPECT_EQ(view.lens->path.waypoints.size(), kMaxLensWaypoints);
  EXPECT_EQ(view.transferFunction.points.size(), ProtocolLimits::kDefaultMaxTransferFunctionPoints);

  j["lens"]["path"].push_back({1, 2, 3});
  const auto pathError = viewError(j);
  ASSERT_TRUE(pathError.has_value());
  EXPECT_EQ(pathError->code(), "out_of_range");
  EXPECT_EQ(pathError->field(), "lens.path");

  j["lens"]["path"].erase(j["lens"]["path"].size() - 1);
  j["transferFunction"]["points"].push_back({{"value", 0.9}, {"rgba", {0, 0, 0, 0}}});
  const auto pointsError = viewError(j);
  ASSERT_TRUE(pointsError.has_value());
  EXPECT_EQ(pointsError->code(), "out_of_range");
  EXPECT_EQ(pointsError->field(), "transferFunction.points");
  EXPECT_NE(pointsError->message().find("1 to 256"), std::string::npos) << pointsError->message();
}

// One invalid field: where to put it (a JSON pointer into fullView(); no value: remove it), and what must come back.
struct RejectionCase {
  std::string name;
  std::string pointer;
  std::optional<json> value;
  std::string code;
  std::string field;
  std::string messagePart;  // e.g. the allowed range
};

// Keeps gtest from printing the case as raw bytes.
void PrintTo(const RejectionCase& c, std::ostream* out) { *out << c.name; }

class ViewJsonRejection : public ::testing::TestWithParam<RejectionCase> {};

TEST_P(ViewJsonRejection, NamesTheFieldAndTheRule) {
  const RejectionCase& c = GetParam();
  json j = fullView();
  const json::json_pointer pointer(c.pointer);
  if (c.value) {
    j[pointer] = *c.value;
  } else {
    j[pointer.parent_pointer()].erase(pointer.back());
  }
  const auto error = viewError(j);
  ASSERT_TRUE(error.has_value()) << "accepted " << j.dump();
  EXPECT_EQ(error->code(), c.code) << error->what();
  EXPECT_EQ(error->field(), c.field) << error->what();
  EXPECT_NE(error->message().find(c.messagePart), std::string::npos) << error->what();
  // The field path is part of the readable message too.
  EXPECT_NE(error->message().find(c.field), std::string::npos) << error->what();
}

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const json kThreePoints = json::parse(R"([[1, 2, 3], [4, 5, 6], [7, 8, 9]])");

INSTANTIATE_TEST_SUITE_P(
    AllRules, ViewJsonRejection,
    ::testing::Values(
        RejectionCase{"WidthTooSmall", "/width", 15, "out_of_range", "width", "[16, 7680]"},
        RejectionCase{"WidthTooLarge", "/width", 7681, "out_of_range", "width", "[16, 7680]"},
        RejectionCase{"WidthHuge", "/width", std::numeric_limits<std::uint64_t>::max(), "out_of_range", "width",
                      "[16, 7680]"},
        RejectionCase{"WidthNegative", "/width", -800, "out_of_range", "width", "[16, 7680]"},
        RejectionCase{"WidthFraction", "/width", 800.5, "wrong_type", "width", "integer"},
        RejectionCase{"WidthString", "/width", "800", "wrong_type", "width", "integer"},
        RejectionCase{"HeightTooLarge", "/height", 4321, "out_of_range", "height", "[16, 4320]"},
        RejectionCase{"HeightNull", "/height", nullptr, "wrong_type", "height", "null"},
        RejectionCase{"CameraMissing", "/camera", std::nullopt, "missing_field", "camera", "required"},
        RejectionCase{"CameraNotObject", "/camera", json::array(), "wrong_type", "camera", "object"},
        RejectionCase{"EyeMissing", "/camera/eye", std::nullopt, "missing_field", "camera.eye", "required"},
        RejectionCase{"CenterMissing", "/camera/center", std::nullopt, "missing_field", "camera.center",
                      "required"},
        RejectionCase{"EyeTwoComponents", "/camera/eye", json{1, 2}, "wrong_type", "camera.eye", "3 numbers"},
        RejectionCase{"EyeComponentString", "/camera/eye/1", "x", "wrong_type", "camera.eye[1]", "number"},
        RejectionCase{"EyeComponentInfinite", "/camera/eye/2", kInf, "out_of_range", "camera.eye[2]", "finite"},
        RejectionCase{"EyeComponentNaN", "/camera/eye/0", kNaN, "out_of_range", "camera.eye[0]", "finite"},
        RejectionCase{"EyeFarAway", "/camera/eye/0", 1e10, "out_of_range", "camera.eye[0]", "[-1e+09, 1e+09]"},
        RejectionCase{"EyeEqualsCenter", "/camera/eye", json{128, 128, 64}, "invalid_field", "camera.center",
                      "camera.eye"},
        RejectionCase{"UpParallel", "/camera/up", json{7.5, 428, -16}, "invalid_field", "camera.up", "parallel"},
        RejectionCase{"UpAntiParallel", "/camera/up", json{-15, -856, 32}, "invalid_field", "camera.up",
                      "parallel"},
        RejectionCase{"UpZero", "/camera/up", json{0, 0, 0}, "invalid_field", "camera.up", "zero"},
        RejectionCase{"FovYZero", "/camera/fovYDegrees", 0, "out_of_range", "camera.fovYDegrees", "(0, 170)"},
        RejectionCase{"FovY170", "/camera/fovYDegrees", 170, "out_of_range", "camera.fovYDegrees", "(0, 170)"},
        RejectionCase{"FovYBool", "/camera/fovYDegrees", true, "wrong_type", "camera.fovYDegrees", "number"},
        RejectionCase{"PresetUnknown", "/transferFunction", json{{"preset", "bones"}}, "invalid_field",
                      "transferFunction.preset", "baggage, ct-bone, grayscale"},
        RejectionCase{"PresetNotString", "/transferFunction", json{{"preset", 3}}, "wrong_type",
                      "transferFunction.preset", "string"},
        RejectionCase{"PresetAndPoints", "/transferFunction/preset", "baggage", "invalid_field",
                      "transferFunction", "not both"},
        RejectionCase{"NeitherPresetNorPoints", "/transferFunction", json::object(), "invalid_field",
                      "transferFunction", "one of"},
        RejectionCase{"PointsEmpty", "/transferFunction/points", json::array(), "out_of_range",
                      "transferFunction.points", "1 to 256"},
        RejectionCase{"PointsNotArray", "/transferFunction/points", json::object(), "wrong_type",
                      "transferFunction.points", "array"},
        RejectionCase{"PointValueNegative", "/transferFunction/points/1/value", -0.1, "out_of_range",
                      "transferFunction.points[1].value", "[0, 1]"},
        RejectionCase{"PointValueMissing", "/transferFunction/points/1/value", std::nullopt, "missing_field",
                      "transferFunction.points[1].value", "required"},
        RejectionCase{"PointRgbaAbove", "/transferFunction/points/2/rgba/3", 1.5, "out_of_range",
                      "transferFunction.points[2].rgba[3]", "[0, 1]"},
        RejectionCase{"PointRgbaThree", "/transferFunction/points/0/rgba", json{1, 1, 1}, "wrong_type",
                      "transferFunction.points[0].rgba", "4 numbers"},
        RejectionCase{"PointRepeatedValue", "/transferFunction/points/2/value", 0.9, "invalid_field",
                      "transferFunction.points[2].value", "points[0]"},
        RejectionCase{"PointNotObject", "/transferFunction/points/1", 0.5, "wrong_type",
                      "transferFunction.points[1]", "object"},
        RejectionCase{"AmbientAbove", "/shading/ambient", 10.5, "out_of_range", "shading.ambient", "[0, 10]"},
        RejectionCase{"DiffuseNegative", "/shading/diffuse", -0.1, "out_of_range", "shading.diffuse", "[0, 10]"},
        RejectionCase{"SpecularAbove", "/shading/specular", 11, "out_of_range", "shading.specular", "[0, 10]"},
        RejectionCase{"ShininessBelow", "/shading/shininess", 0.5, "out_of_range", "shading.shininess",
                      "[1, 1000]"},
        RejectionCase{"ShininessAbove", "/shading/shininess", 1001, "out_of_range", "shading.shininess",
                      "[1, 1000]"},
        RejectionCase{"EnabledNumber", "/shading/enabled", 1, "wrong_type", "shading.enabled", "boolean"},
        RejectionCase{"StepTooSmall", "/stepVoxels", 0.04, "out_of_range", "stepVoxels", "[0.05, 4]"},
        RejectionCase{"StepTooLarge", "/stepVoxels", 4.01, "out_of_range", "stepVoxels", "[0.05, 4]"},
        RejectionCase{"BackgroundAbove", "/background/2", 1.01, "out_of_range", "background[2]", "[0, 1]"},
        RejectionCase{"BackgroundTwo", "/background", json{0, 0}, "wrong_type", "background", "3 numbers"},
        RejectionCase{"LensNull", "/lens", nullptr, "wrong_type", "lens", "object"},
        RejectionCase{"CenterPxMissing", "/lens/centerPx", std::nullopt, "missing_field", "lens.centerPx",
                      "required"},
        RejectionCase{"CenterPxFar", "/lens/centerPx/0", 1e7, "out_of_range", "lens.centerPx[0]",
                      "[-1e+06, 1e+06]"},
        RejectionCase{"CenterPxInfinite", "/lens/centerPx/1", -kInf, "out_of_range", "lens.centerPx[1]",
                      "finite"},
        RejectionCase{"RadiusBelow", "/lens/radiusPx", 7.9, "out_of_range", "lens.radiusPx", "[8, 4096]"},
        RejectionCase{"RadiusAbove", "/lens/radiusPx", 4097, "out_of_range", "lens.radiusPx", "[8, 4096]"},
        RejectionCase{"TargetComponentString", "/lens/target/2", "a", "wrong_type", "lens.target[2]", "number"},
        RejectionCase{"AttractionAbove", "/lens/attraction", 1.1, "out_of_range", "lens.attraction", "[0, 1]"},
        RejectionCase{"FovBelow", "/lens/fovDegrees", 0.5, "out_of_range", "lens.fovDegrees", "[1, 180]"},
        RejectionCase{"FovAbove", "/lens/fovDegrees", 181, "out_of_range", "lens.fovDegrees", "[1, 180]"},
        RejectionCase{"FovWord", "/lens/fovDegrees", "wide", "invalid_field", "lens.fovDegrees", "\"auto\""},
        RejectionCase{"FovBool", "/lens/fovDegrees", true, "wrong_type", "lens.fovDegrees", "\"auto\""},
        RejectionCase{"YawAbove", "/lens/yawDegrees", 180.5, "out_of_range", "lens.yawDegrees", "[-180, 180]"},
        RejectionCase{"YawBelow", "/lens/yawDegrees", -181, "out_of_range", "lens.yawDegrees", "[-180, 180]"},
        RejectionCase{"PitchAbove", "/lens/pitchDegrees", 90, "out_of_range", "lens.pitchDegrees", "[-89, 89]"},
        RejectionCase{"PitchBelow", "/lens/pitchDegrees", -89.5, "out_of_range", "lens.pitchDegrees",
                      "[-89, 89]"},
        RejectionCase{"StandoffZero", "/lens/standoff", 0, "out_of_range", "lens.standoff", "(0, 1e+09]"},
        RejectionCase{"StandoffNegative", "/lens/standoff", -1, "out_of_range", "lens.standoff", "(0, 1e+09]"},
        RejectionCase{"StandoffInfinite", "/lens/standoff", kInf, "out_of_range", "lens.standoff", "finite"},
        RejectionCase{"StandoffWord", "/lens/standoff", "far", "invalid_field", "lens.standoff", "\"auto\""},
        RejectionCase{"FalloffUnknown", "/lens/falloff", "linear", "invalid_field", "lens.falloff",
                      "smooth, quadratic"},
        RejectionCase{"InnerRadiusOne", "/lens/innerRadius", 1, "out_of_range", "lens.innerRadius", "[0, 1)"},
        RejectionCase{"InnerRadiusNegative", "/lens/innerRadius", -0.1, "out_of_range", "lens.innerRadius",
                      "[0, 1)"},
        RejectionCase{"ProgressAbove", "/lens/progress", 1.5, "out_of_range", "lens.progress", "[0, 1]"},
        RejectionCase{"PathNotArray", "/lens/path", 3, "wrong_type", "lens.path", "array"},
        RejectionCase{"PathOtherWord", "/lens/path", "none", "invalid_field", "lens.path", "auto"},
        RejectionCase{"WaypointTwoComponents", "/lens/path/1", json{1, 2}, "wrong_type", "lens.path[1]",
                      "3 numbers"},
        RejectionCase{"WaypointNaN", "/lens/path/0/2", kNaN, "out_of_range", "lens.path[0][2]", "finite"},
        RejectionCase{"FocusPointRgba", "/lens/focusTransferFunction", json::parse(R"({"points": [{"value": 0.5,
                      "rgba": [2, 0, 0, 1]}]})"), "out_of_range", "lens.focusTransferFunction.points[0].rgba[0]",
                      "[0, 1]"},
        RejectionCase{"FocusPresetUnknown", "/lens/focusTransferFunction/preset", "bone", "invalid_field",
                      "lens.focusTransferFunction.preset", "ct-bone"},
        RejectionCase{"FocusShininess", "/lens/focusShading/shininess", 0, "out_of_range",
                      "lens.focusShading.shininess", "[1, 1000]"},
        RejectionCase{"UnknownTopLevel", "/colour", "red", "unknown_field", "colour", "not a known field"},
        RejectionCase{"UnknownInCamera", "/camera/target", kThreePoints[0], "unknown_field", "camera.target",
                      "eye, center, up, fovYDegrees"},
        RejectionCase{"UnknownInPoint", "/transferFunction/points/1/color", json{1, 1, 1, 1}, "unknown_field",
                      "transferFunction.points[1].color", "value, rgba"},
        RejectionCase{"UnknownInShading", "/shading/gloss", 1, "unknown_field", "shading.gloss", "shininess"},
        RejectionCase{"UnknownInLens", "/lens/fooBar", 1, "unknown_field", "lens.fooBar", "centerPx"},
        RejectionCase{"UnknownInFocusShading", "/lens/focusShading/gloss", 1, "unknown_field",
                      "lens.focusShading.gloss", "ambient"},
        RejectionCase{"FocusPresetAndPoints", "/lens/focusTransferFunction/points", kThreePoints,
                      "invalid_field", "lens.focusTransferFunction", "not both"}),
    [](const ::testing::TestParamInfo<RejectionCase>& caseInfo) { return caseInfo.param.name; });

TEST(ViewJson, ParallelUpCheckIsScaleInvariant) {
  json j = minimalView();
  j["camera"]["eye"] = {1e9, 1e9, 1e9};
  j["camera"]["center"] = {-1e9, -1e9, -1e9};
  j["camera"]["up"] = {1e-300, 0, 0};
  EXPECT_FALSE(viewError(j).has_value());
  j["camera"]["up"] = {-1e-300, -1e-300, -1e-300};
  const auto error = viewError(j);
  ASSERT_TRUE(error.has_value());
  EXPECT_EQ(error->field(), "camera.up");
  // Slightly off parallel is still a usable camera.
  j["camera"]["up"] = {1, 1, 1.001};
  EXPECT_FALSE(viewError(j).has_value());
}

TEST(ViewJson, RootMustBeAnObject) {
  for (const json& j : {json::array(), json(3), json("view"), json(nullptr)}) {
    const auto error = viewError(j);
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(error->code(), "wrong_type");
    EXPECT_EQ(error->field(), "");
  }
}

TEST(ViewJson, OverflowingLiteralFromTextIsRejected) {
  json j = fullView();
  j.erase("stepVoxels");
  std::string text = j.dump();
  text.insert(1, "\"stepVoxels\": 1e400, ");
  try {
    parseText(text);
    FAIL() << "accepted " << text;
  } catch (const ProtocolError& e) {
    // nlohmann refuses to turn the literal into infinity, so the text never reaches the range checks.
    EXPECT_EQ(e.code(), "invalid_json");
    EXPECT_NE(e.message().find("1e400"), std::string::npos) << e.what();
  }
}

TEST(ViewJson, LongUnknownKeyIsShortenedInTheFieldPath) {
  json j = fullView();
  j["lens"][std::string(10000, 'k')] = 1;
  const auto error = viewError(j);
  ASSERT_TRUE(error.has_value());
  EXPECT_EQ(error->code(), "unknown_field");
  EXPECT_TRUE(error->field().starts_with("lens.kkkk"));
  EXPECT_LT(error->field().size(), 100u);
  EXPECT_LT(error->message().size(), 400u);
}

TEST(ViewJson, LimitsAreTakenFromTheCaller) {
  ProtocolLimits limits;
  limits.maxImageWidth = 1024;
  limits.maxTransferFunctionPoints = 2;
  json j = fullView();
  j["width"] = 1025;
  auto error = viewError(j, limits);
  ASSERT_TRUE(error.has_value());
  EXPECT_EQ(error->field(), "width");
  EXPECT_NE(error->message().find("[16, 1024]"), std::string::npos) << error->what();

  j["width"] = 1024;
  error = viewError(j, limits);
  ASSERT_TRUE(error.has_value());
  EXPECT_EQ(error->field(), "transferFunction.points");
  EXPECT_NE(error->message().find("1 to 2"), std::string::npos) << error->what();
}

TEST(ViewJson, SubStructuresParseOnTheirOwnWithTheirPath) {
  const json camera = json::parse(R"({"eye": [0, 0, 10], "center": [0, 0, 0], "up": [0, 1, 0]})");
  const CameraDescription parsed = parseCameraDescription(camera, ProtocolLimits{});
  EXPECT_EQ(parsed.eye, (Vec3{0, 0, 10}));
  EXPECT_EQ(parseCameraDescription(toJson(parsed), ProtocolLimits{}), parsed);

  const ShadingDescription shading{false, 1, 2, 3, 4};
  EXPECT_EQ(parseShadingDescription(toJson(shading), ProtocolLimits{}), shading);

  try {
    parseShadingDescription(json{{"ambient", -1}}, ProtocolLimits{}, "session.view.shading");
    FAIL();
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.field(), "session.view.shading.ambient");
  }
}

}  // namespace
}  // namespace unveil::protocol

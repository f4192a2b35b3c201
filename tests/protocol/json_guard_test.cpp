// Tests of parseJsonLimited: size and depth limits enforced before parsing, and parse failures as ProtocolErrors.
#include "protocol/json_guard.h"

#include <gtest/gtest.h>

#include <string>

#include "protocol/errors.h"

namespace unveil::protocol {
namespace {

std::string nestedArrays(std::size_t depth) { return std::string(depth, '[') + std::string(depth, ']'); }

std::string nestedObjects(std::size_t depth) {
  std::string text;
  for (std::size_t i = 0; i < depth; ++i) {
    text += "{\"a\":";
  }
  text += "1";
  text += std::string(depth, '}');
  return text;
}

ProtocolError parseError(std::string_view text, const ProtocolLimits& limits = {}) {
  try {
    parseJsonLimited(text, limits);
  } catch (const ProtocolError& e) {
    return e;
  }
  ADD_FAILURE() << "no ProtocolError for: " << text.substr(0, 80);
  return ProtocolError("none", "none");
}

std::size_t depthOf(const nlohmann::json& j) {
  std::size_t depth = 0;
  const nlohmann::json* node = &j;
  while (node->is_structured()) {
    ++depth;
    if (node->empty()) {
      break;
    }
    node = node->is_array() ? &node->front() : &node->begin().value();
  }
  return depth;
}

TEST(JsonGuard, ParsesOrdinaryJson) {
  const nlohmann::json j = parseJsonLimited(R"({"a": [1, 2.5, "x", true, null], "b": {"c": {}}})", ProtocolLimits{});
  EXPECT_EQ(j["a"][1].get<double>(), 2.5);
  EXPECT_EQ(j["a"][2].get<std::string>(), "x");
  EXPECT_TRUE(j["b"]["c"].is_object());
}

TEST(JsonGuard, DepthAtLimitIsAccepted) {
  const nlohmann::json arrays = parseJsonLimited(nestedArrays(64), ProtocolLimits{});
  EXPECT_EQ(depthOf(arrays), 64u);
  const nlohmann::json objects = parseJsonLimited(nestedObjects(64), ProtocolLimits{});
  EXPECT_EQ(depthOf(objects), 64u);
}

TEST(JsonGuard, DepthOneBeyondLimitIsRejected) {
  EXPECT_EQ(parseError(nestedArrays(65)).code(), "too_deep");
  EXPECT_EQ(parseError(nestedObjects(65)).code(), "too_deep");
}

TEST(JsonGuard, DeeplyNestedMessageIsRejectedWithoutCrashing) {
  EXPECT_EQ(parseError(nestedArrays(5000)).code(), "too_deep");
  EXPECT_EQ(parseError(nestedObjects(5000)).code(), "too_deep");
  // Unclosed nesting is still too deep: depth is judged before syntax.
  EXPECT_EQ(parseError(std::string(5000, '[')).code(), "too_deep");
  // Nearly the whole REST body limit of brackets.
  EXPECT_EQ(parseError(nestedArrays(500000)).code(), "too_deep");
}

TEST(JsonGuard, DepthLimitIsConfigurable) {
  ProtocolLimits limits;
  limits.maxJsonDepth = 2;
  EXPECT_NO_THROW(parseJsonLimited("[[1], {\"a\": 2}]", limits));
  EXPECT_EQ(parseError("[[[1]]]", limits).code(), "too_deep");
  EXPECT_EQ(parseError("[{\"a\": {}}]", limits).code(), "too_deep");
}

TEST(JsonGuard, BracketsInsideStringsDoNotCount) {
  const std::string brackets(5000, '[');
  const nlohmann::json j = parseJsonLimited("{\"s\": \"" + brackets + "{{}}]]\"}", ProtocolLimits{});
  EXPECT_EQ(j["s"].get<std::string>(), brackets + "{{}}]]");
}

TEST(JsonGuard, EscapedQuoteDoesNotEndTheString) {
  // Were \" taken as the end of the string, the 100 brackets after it would count.
  const std::string text = "[\"\\\"" + std::string(100, '[') + "\"]";
  const nlohmann::json j = parseJsonLimited(text, ProtocolLimits{});
  EXPECT_EQ(j[0].get<std::string>(), "\"" + std::string(100, '['));
}

TEST(JsonGuard, EscapedBackslashEndsTheStringAtTheNextQuote) {
  // "\\" is a complete string; the brackets after it are real nesting.
  EXPECT_EQ(parseError("[\"\\\\\", " + nestedArrays(64) + "]").code(), "too_deep");
  const nlohmann::json j = parseJsonLimited("[\"\\\\\", " + nestedArrays(63) + "]", ProtocolLimits{});
  EXPECT_EQ(j[0].get<std::string>(), "\\");
}

TEST(JsonGuard, OversizeMessageIsRejected) {
  const ProtocolLimits limits;
  std::string text = "{}" + std::string(limits.maxRestBodyBytes - 2, ' ');
  EXPECT_NO_THROW(parseJsonLimited(text, limits));
  text.push_back(' ');
  const ProtocolError e = parseError(text, limits);
  EXPECT_EQ(e.code(), "too_large");
  EXPECT_EQ(e.field(), "");
}

TEST(JsonGuard, CommandLimitAppliesWhenPassed) {
  const ProtocolLimits limits;
  const std::string text = "[" + std::string(limits.maxCommandBytes, ' ') + "]";
  EXPECT_NO_THROW(parseJsonLimited(text, limits));
  try {
    parseJsonLimited(text, limits, limits.maxCommandBytes);
    FAIL() << "accepted a command over the limit";
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.code(), "too_large");
  }
}

TEST(JsonGuard, SizeIsCheckedBeforeDepth) {
  ProtocolLimits limits;
  limits.maxRestBodyBytes = 1000;
  EXPECT_EQ(parseError(nestedArrays(5000), limits).code(), "too_large");
}

TEST(JsonGuard, MalformedJsonIsInvalidJson) {
  for (const char* text : {"", "{", "{\"a\":}", "[1, 2,]", "nul", "{} {}", "// comment\n{}", "{'a': 1}",
                           "[NaN]", "[Infinity]", "{\"a\" 1}", "]", "[1]]", "\"unterminated"}) {
    SCOPED_TRACE(text);
    const ProtocolError e = parseError(text);
    EXPECT_EQ(e.code(), "invalid_json");
    EXPECT_EQ(e.field(), "");
    EXPECT_NE(e.message().find("malformed JSON"), std::string::npos) << e.message();
  }
}

TEST(JsonGuard, DuplicateKeysAreRejected) {
  const ProtocolError e = parseError(R"({"width": 100, "width": 200})");
  EXPECT_EQ(e.code(), "invalid_json");
  EXPECT_NE(e.message().find("\"width\""), std::string::npos) << e.message();
  EXPECT_EQ(parseError(R"({"a": {"b": 1, "b": 1}})").code(), "invalid_json");
  // The same key in different objects is fine.
  EXPECT_NO_THROW(parseJsonLimited(R"({"x": {"a": 1}, "y": {"a": 1}, "z": [{"a": 1}, {"a": 2}], "a": 0})",
                                   ProtocolLimits{}));
}

TEST(JsonGuard, ErrorFromInvalidUtf8StaysDumpable) {
  const ProtocolError e = parseError("[\"\xff\xfe\x01\"]");
  EXPECT_EQ(e.code(), "invalid_json");
  EXPECT_NO_THROW((void)toJson(e).dump());
}

TEST(JsonGuard, QuoteForMessageCutsOnCharacterBoundary) {
  std::string text;
  for (int i = 0; i < 100; ++i) {
    text += "\xc3\xa9";  // é, two bytes
  }
  const std::string quoted = quoteForMessage(text);
  EXPECT_LT(quoted.size(), 80u);
  EXPECT_EQ(quoted.substr(quoted.size() - 4), "...\"");
  EXPECT_NO_THROW((void)nlohmann::json(quoted).dump());
  EXPECT_EQ(quoteForMessage("a\nb"), "\"a?b\"");
  EXPECT_EQ(quoteForMessage("short"), "\"short\"");
}

TEST(ProtocolErrorBody, HasCodeMessageAndField) {
  const nlohmann::json body = toJson(ProtocolError("out_of_range", "lens.radiusPx must be in [8, 4096]", "lens.radiusPx"));
  EXPECT_EQ(body, nlohmann::json::parse(R"({"error": {"code": "out_of_range",
      "message": "lens.radiusPx must be in [8, 4096]", "field": "lens.radiusPx"}})"));
  EXPECT_TRUE(toJson(ProtocolError("too_large", "big"))["error"]["field"].is_null());
}

}  // namespace
}  // namespace unveil::protocol

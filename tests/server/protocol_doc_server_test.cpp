// Every example of PROTOCOL.md sections 4 (REST API) and 5 (WebSocket session messages) is a test vector: commands
// and request bodies parse with the server's parsers (or fail naming the field, when marked invalid), replies
// validate, and frame headers in the text match the encoder.
#include <gtest/gtest.h>

#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/rest_messages.h"
#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"

namespace unveil::protocol {
namespace {

using nlohmann::json;

struct Example {
  std::string section;
  int line = 0;
  bool invalid = false;
  std::string field;
  std::string text;
};

std::vector<Example> examples() {
  std::ifstream in(std::string(UNVEIL_SOURCE_DIR) + "/protocol/PROTOCOL.md");
  std::vector<Example> out;
  std::string line;
  std::string section;
  int number = 0;
  std::optional<Example> open;
  bool otherFence = false;
  while (std::getline(in, line)) {
    ++number;
    const bool fence = line.starts_with("```");
    if (open) {
      if (fence) {
        out.push_back(*open);
        open.reset();
      } else {
        open->text += line + "\n";
      }
      continue;
    }
    if (otherFence) {
      otherFence = !fence;
      continue;
    }
    if (fence) {
      std::istringstream info(line.substr(3));
      std::string word;
      info >> word;
      if (word != "json") {
        otherFence = true;
        continue;
      }
      Example e;
      e.section = section;
      e.line = number;
      while (info >> word) {
        if (word == "invalid") e.invalid = true;
        if (word.starts_with("field=")) e.field = word.substr(6);
      }
      open = e;
      continue;
    }
    if (line.starts_with("## ")) section = line.substr(3);
  }
  return out;
}

bool inSection(const Example& e, const char* name) { return e.section.find(name) != std::string::npos; }

bool isCommandType(const std::string& type) {
  for (const auto name : commandTypeNames()) {
    if (name == type) return true;
  }
  return false;
}

// Applies the parser the example is written for; throws ProtocolError when it is rejected.
std::string checkSessionExample(const std::string& text) {
  const ProtocolLimits limits;
  const json j = parseJsonLimited(text, limits, limits.maxCommandBytes);
  const std::string type = j.is_object() && j.contains("type") && j["type"].is_string() ? j["type"].get<std::string>() : "";
  if (isCommandType(type) || !j.contains("type") || !j["type"].is_string()) {
    const SessionCommand command = parseSessionCommand(j, limits);
    EXPECT_EQ(parseSessionCommand(toJson(command), limits), command);
    return "command";
  }
  bool isReply = false;
  for (const auto name : replyTypeNames()) isReply = isReply || name == type;
  if (!isReply) return std::string(commandTypeName(parseSessionCommand(j, limits).body));  // unknown type: rejected
  validateReply(j, limits);
  return "reply";
}

std::string checkRestExample(const std::string& text) {
  const ProtocolLimits limits;
  const json j = parseJsonLimited(text, limits);
  if (j.is_object() && j.contains("error") && j.size() == 1) {
    const json& e = j["error"];
    EXPECT_TRUE(e.contains("code") && e.contains("message") && e.contains("field")) << text;
    return "error";
  }
  if (j.is_object() && j.contains("px")) {
    parsePickRequest(j, limits);
    return "pick";
  }
  if (j.is_object() && j.contains("camera")) {
    parseRenderRequest(j, limits);
    return "render";
  }
  if (j.is_object() && j.contains("path") && !j.contains("dims")) {
    parseVolumeLoadRequest(j, limits);
    return "load";
  }
  return "response";
}

TEST(ProtocolDocumentServer, SessionExamplesParse) {
  int commands = 0;
  int replies = 0;
  for (const Example& e : examples()) {
    if (!inSection(e, "WebSocket session messages") || e.invalid) continue;
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(e.line));
    try {
      const std::string kind = checkSessionExample(e.text);
      (kind == "command" ? commands : replies)++;
    } catch (const ProtocolError& error) {
      ADD_FAILURE() << error.code() << " at " << error.field() << ": " << error.what() << "\n" << e.text;
    }
  }
  // Every command type and every reply type has at least one example.
  EXPECT_GE(commands, static_cast<int>(commandTypeNames().size()));
  EXPECT_GE(replies, static_cast<int>(replyTypeNames().size()));
}

TEST(ProtocolDocumentServer, EveryCommandTypeHasAnExample) {
  std::set<std::string> seen;
  for (const Example& e : examples()) {
    if (!inSection(e, "WebSocket session messages") || e.invalid) continue;
    const json j = json::parse(e.text);
    if (j.is_object() && j.contains("type")) seen.insert(j["type"].get<std::string>());
  }
  for (const auto name : commandTypeNames()) EXPECT_TRUE(seen.count(std::string(name))) << name;
  for (const auto name : replyTypeNames()) EXPECT_TRUE(seen.count(std::string(name))) << name;
}

TEST(ProtocolDocumentServer, InvalidSessionExamplesFail) {
  int invalid = 0;
  for (const Example& e : examples()) {
    if (!inSection(e, "WebSocket session messages") || !e.invalid) continue;
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(e.line));
    ++invalid;
    try {
      checkSessionExample(e.text);
      ADD_FAILURE() << "accepted:\n" << e.text;
    } catch (const ProtocolError& error) {
      if (!e.field.empty()) {
        EXPECT_EQ(error.field(), e.field) << error.what();
      }
    }
  }
  EXPECT_GE(invalid, 3);
}

TEST(ProtocolDocumentServer, RestExamplesParse) {
  int bodies = 0;
  for (const Example& e : examples()) {
    if (!inSection(e, "REST API")) continue;
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(e.line));
    if (e.invalid) {
      try {
        checkRestExample(e.text);
        ADD_FAILURE() << "accepted:\n" << e.text;
      } catch (const ProtocolError& error) {
        if (!e.field.empty()) {
          EXPECT_EQ(error.field(), e.field) << error.what();
        }
      }
      continue;
    }
    try {
      const std::string kind = checkRestExample(e.text);
      if (kind == "render" || kind == "pick" || kind == "load") ++bodies;
    } catch (const ProtocolError& error) {
      ADD_FAILURE() << error.code() << " at " << error.field() << ": " << error.what() << "\n" << e.text;
    }
  }
  EXPECT_GE(bodies, 3);
}

// The header table's example bytes are the encoder's output for the values next to them.
TEST(ProtocolDocumentServer, FrameHeaderExampleMatchesTheEncoder) {
  std::ifstream in(std::string(UNVEIL_SOURCE_DIR) + "/protocol/PROTOCOL.md");
  std::ostringstream text;
  text << in.rdbuf();
  const std::string doc = text.str();
  const std::string marker = "```text frame-header-example";
  const auto at = doc.find(marker);
  ASSERT_NE(at, std::string::npos) << "PROTOCOL.md lost its frame header example";
  const auto end = doc.find("```", at + marker.size());
  std::istringstream hex(doc.substr(at + marker.size(), end - at - marker.size()));
  std::vector<std::uint8_t> bytes;
  for (std::string word; hex >> word;) bytes.push_back(static_cast<std::uint8_t>(std::stoul(word, nullptr, 16)));
  FrameHeader h;
  h.flags = FrameHeader::kInteractive | FrameHeader::kLensOpen | FrameHeader::kLensAnimating;
  h.frameId = 17;
  h.lastCommandId = 42;
  h.imageWidth = 320;
  h.imageHeight = 240;
  h.viewWidth = 640;
  h.viewHeight = 480;
  h.renderMs = 12.5f;
  h.encodeMs = 1.5f;
  h.jpegQuality = 60;
  h.payloadBytes = 0;
  const auto expected = encodeFrameHeader(h);
  EXPECT_EQ(bytes, std::vector<std::uint8_t>(expected.begin(), expected.end()));
  EXPECT_EQ(decodeFrameHeader(bytes), h);
}

// Section 6: the bag commands (bag.next, bag.decide, bag.alarm, bag.candidate) and the decision body parse with the
// server's parsers and write back the same; the candidate outcome's reply reads back.
TEST(ProtocolDocumentServer, ScreeningExamplesParse) {
  int bagCommands = 0;
  int decisions = 0;
  int outcomes = 0;
  for (const Example& e : examples()) {
    if (!inSection(e, "Screening") || e.invalid) continue;
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(e.line));
    const ProtocolLimits limits;
    const json j = parseJsonLimited(e.text, limits);
    try {
      if (j.contains("type") && j["type"] == kCandidateOutcomeReplyType) {
        EXPECT_EQ(toSessionJson(parseCandidateOutcomeReply(j), j["id"].get<std::uint64_t>()), j);
        ++outcomes;
      } else if (j.contains("type") && (j["type"] == "bag.next" || j["type"] == "bag.decide" ||
                                        j["type"] == "bag.alarm" || j["type"] == "bag.candidate")) {
        const auto command = parseBagCommand(j);
        ASSERT_TRUE(command.has_value());
        EXPECT_EQ(parseBagCommand(toJson(*command)), command);
        ++bagCommands;
      } else if (j.contains("leaseToken")) {
        const DecisionRequest request = parseDecisionRequest(j, true);
        EXPECT_EQ(request.verdict, ScreeningVerdict::kSuspect);
        ++decisions;
      }
    } catch (const ProtocolError& error) {
      ADD_FAILURE() << error.code() << " at " << error.field() << ": " << error.what() << "\n" << e.text;
    }
  }
  EXPECT_EQ(bagCommands, 4);
  EXPECT_GE(decisions, 1);
  EXPECT_EQ(outcomes, 1);
}

}  // namespace
}  // namespace unveil::protocol

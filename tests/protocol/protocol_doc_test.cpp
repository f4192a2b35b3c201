// Keeps PROTOCOL.md honest: every JSON example in it is checked against the parsers it documents.
#include <gtest/gtest.h>

#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"

namespace unveil::protocol {
namespace {

struct JsonExample {
  std::string section;  // the enclosing "## " heading
  int line = 0;         // of the opening fence
  bool invalid = false;
  std::string expectedField;  // from "field=..." in the info string of an invalid example
  std::string text;
};

std::string readProtocolDocument() {
  std::ifstream in(std::string(UNVEIL_SOURCE_DIR) + "/protocol/PROTOCOL.md");
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::vector<std::string> words(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::string> result;
  for (std::string word; in >> word;) {
    result.push_back(word);
  }
  return result;
}

std::vector<JsonExample> jsonExamples(const std::string& document) {
  std::vector<JsonExample> examples;
  std::istringstream in(document);
  std::string section;
  std::string line;
  int lineNumber = 0;
  std::optional<JsonExample> open;
  bool inOtherFence = false;
  while (std::getline(in, line)) {
    ++lineNumber;
    const bool fence = line.starts_with("```");
    if (open) {
      if (fence) {
        examples.push_back(*open);
        open.reset();
      } else {
        open->text += line + "\n";
      }
      continue;
    }
    if (inOtherFence) {
      inOtherFence = !fence;
      continue;
    }
    if (fence) {
      const std::vector<std::string> info = words(line.substr(3));
      if (!info.empty() && info[0] == "json") {
        JsonExample example;
        example.section = section;
        example.line = lineNumber;
        for (std::size_t i = 1; i < info.size(); ++i) {
          if (info[i] == "invalid") {
            example.invalid = true;
          } else if (info[i].starts_with("field=")) {
            example.expectedField = info[i].substr(6);
          } else {
            ADD_FAILURE() << "line " << lineNumber << ": unknown word in fence: " << info[i];
          }
        }
        open = example;
      } else {
        inOtherFence = true;
      }
      continue;
    }
    if (line.starts_with("## ")) {
      section = line.substr(3);
    }
  }
  EXPECT_FALSE(open.has_value()) << "unterminated ```json block at line " << (open ? open->line : 0);
  EXPECT_FALSE(inOtherFence) << "unterminated fenced block";
  return examples;
}

bool isViewDescriptionSection(const std::string& section) {
  return section.find("View description") != std::string::npos;
}

TEST(ProtocolDocument, ViewDescriptionExamplesParse) {
  const std::string document = readProtocolDocument();
  ASSERT_FALSE(document.empty()) << "PROTOCOL.md not found under " << UNVEIL_SOURCE_DIR;
  int valid = 0;
  for (const JsonExample& example : jsonExamples(document)) {
    if (!isViewDescriptionSection(example.section) || example.invalid) {
      continue;
    }
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(example.line));
    try {
      const ViewDescription view = parseViewDescription(parseJsonLimited(example.text, ProtocolLimits{}), {});
      EXPECT_EQ(parseViewDescription(toJson(view), ProtocolLimits{}), view);
    } catch (const ProtocolError& e) {
      ADD_FAILURE() << e.code() << " at " << e.field() << ": " << e.what() << "\n" << example.text;
    }
    ++valid;
  }
  EXPECT_GE(valid, 5) << "the view description section lost its examples";
}

TEST(ProtocolDocument, InvalidViewDescriptionExamplesFail) {
  int invalid = 0;
  for (const JsonExample& example : jsonExamples(readProtocolDocument())) {
    if (!isViewDescriptionSection(example.section) || !example.invalid) {
      continue;
    }
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(example.line));
    try {
      parseViewDescription(parseJsonLimited(example.text, ProtocolLimits{}), ProtocolLimits{});
      ADD_FAILURE() << "accepted:\n" << example.text;
    } catch (const ProtocolError& e) {
      if (!example.expectedField.empty()) {
        EXPECT_EQ(e.field(), example.expectedField) << e.what();
      }
    }
    ++invalid;
  }
  EXPECT_GE(invalid, 3);
}

// Sections documented elsewhere check their own semantics; here their examples must at least be JSON.
TEST(ProtocolDocument, OtherExamplesAreJson) {
  for (const JsonExample& example : jsonExamples(readProtocolDocument())) {
    if (isViewDescriptionSection(example.section) || example.invalid) {
      continue;
    }
    SCOPED_TRACE("PROTOCOL.md line " + std::to_string(example.line));
    EXPECT_NO_THROW(parseJsonLimited(example.text, ProtocolLimits{})) << example.text;
  }
}

// Every key the writer produces must be documented, so new fields cannot slip in undocumented.
TEST(ProtocolDocument, EveryWrittenKeyIsDocumented) {
  const std::string document = readProtocolDocument();
  ViewDescription view;
  view.camera.eye = {0, -1, 0};
  view.shading = ShadingDescription{};
  LensDescription lens;
  lens.target = Vec3{1, 2, 3};
  lens.path = LensPathChoice{false, {Vec3{0, 0, 0}}};
  lens.focusTransferFunction = TransferFunctionDescription{"", {ControlPoint{}}};
  lens.focusShading = ShadingDescription{};
  view.lens = lens;
  std::vector<nlohmann::json> pending{toJson(view), toJson(TransferFunctionDescription{"baggage", {}})};
  while (!pending.empty()) {
    const nlohmann::json j = pending.back();
    pending.pop_back();
    if (j.is_array()) {
      for (const auto& item : j) {
        pending.push_back(item);
      }
    } else if (j.is_object()) {
      for (const auto& item : j.items()) {
        EXPECT_NE(document.find("`" + item.key() + "`"), std::string::npos)
            << "PROTOCOL.md does not document `" << item.key() << "`";
        pending.push_back(item.value());
      }
    }
  }
}

}  // namespace
}  // namespace unveil::protocol

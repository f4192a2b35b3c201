// The session's bag commands as the server answers a malformed one (the error reply must always serialise), and
// bag.candidate read strictly.
#include <gtest/gtest.h>

#include <string>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"
#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"

namespace unveil::protocol {
namespace {

TEST(BagCommands, AnUnknownBagCommandIsNamedInAReplyThatStaysUtf8) {
  // 31 ASCII bytes, then a two-byte character across the 32nd: a cut by bytes would split it (found by fuzzing).
  const std::string type = "bag." + std::string(27, 'x') + "\xc3\x9c" + std::string(40, 'y');
  try {
    parseBagCommand(nlohmann::json::parse(R"({"type": ")" + type + R"(", "id": 1})"));
    ADD_FAILURE() << "an unknown bag command was accepted";
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.code(), error_code::kUnknownType);
    EXPECT_NO_THROW((void)toJson(e).dump()) << "the reply must serialise: " << e.what();
    EXPECT_NE(std::string(e.what()).find("bag.xxx"), std::string::npos) << e.what();
  }
}

// bag.candidate: an index and an outcome, read strictly; its reply carries the mark only when marked.
TEST(BagCommands, ACandidateOutcomeIsReadStrictly) {
  const auto command = parseBagCommand(nlohmann::json::parse(R"({"type":"bag.candidate","id":4,"index":2,"outcome":"marked"})"));
  ASSERT_TRUE(command.has_value());
  const auto& outcome = std::get<CandidateOutcomeRequest>(command->body);
  EXPECT_EQ(outcome.index, 2);
  EXPECT_EQ(outcome.outcome, CandidateOutcome::kMarked);
  EXPECT_EQ(parseBagCommand(toJson(*command)), command);
  auto refused = [](const char* text) -> std::string {
    try {
      parseBagCommand(nlohmann::json::parse(text));
    } catch (const ProtocolError& e) {
      return e.field() + ":" + e.code();
    }
    return "accepted";
  };
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"outcome":"marked"})"), "index:missing_field");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":0,"outcome":"marked"})"), "index:out_of_range");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":1000,"outcome":"marked"})"), "index:out_of_range");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":1.5,"outcome":"marked"})"), "index:wrong_type");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":1,"outcome":"maybe"})"), "outcome:invalid_field");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":1,"outcome":7})"), "outcome:wrong_type");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":1})"), "outcome:missing_field");
  EXPECT_EQ(refused(R"({"type":"bag.candidate","id":1,"index":1,"outcome":"skipped","pointMm":[0,0,0]})"),
            "pointMm:unknown_field");

  CandidateOutcomeReply reply;
  reply.bag = 9;
  reply.index = 2;
  reply.mark = ScreeningMark{{1, 2, 3}, MarkLabel::kOther, "candidate 2 (metal)"};
  const nlohmann::json written = toSessionJson(reply, 4);
  EXPECT_EQ(written["type"], kCandidateOutcomeReplyType);
  EXPECT_EQ(parseCandidateOutcomeReply(written), reply);
  reply.outcome = CandidateOutcome::kSkipped;
  EXPECT_THROW(parseCandidateOutcomeReply(toSessionJson(reply, 4)), ProtocolError) << "a skip carries no mark";
  reply.mark.reset();
  EXPECT_EQ(parseCandidateOutcomeReply(toSessionJson(reply, 4)), reply);
}

}  // namespace
}  // namespace unveil::protocol

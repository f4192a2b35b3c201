// The session's bag commands as the server answers a malformed one: the error reply must always serialise.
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

}  // namespace
}  // namespace unveil::protocol

// The terms the screening service's parts share: the text of untrusted bytes as audit records keep it.
#include "session/screening_terms.h"

#include <gtest/gtest.h>

#include <string>

namespace unveil::session {
namespace {

TEST(RecordedText, KeepsPrintableAsciiAndWritesEveryOtherByteAsHex) {
  EXPECT_EQ(recordedText("sam 10.0.0.7:5000", 64), "sam 10.0.0.7:5000");
  // A line break that would forge a record's line, the backslash that would forge an escape, and bytes that are
  // no ASCII (UTF-8 too) all become \xHH: the text is ASCII, and two texts never write the same.
  EXPECT_EQ(recordedText(std::string("a\nb\\c\0d", 7), 64), "a\\x0ab\\x5cc\\x00d");
  EXPECT_EQ(recordedText("\xc3\xa9t\xff\x7f", 64), "\\xc3\\xa9t\\xff\\x7f");
  EXPECT_EQ(recordedText("", 64), "");
}

TEST(RecordedText, StaysWithinItsBoundAndNeverCutsAnEscape) {
  EXPECT_EQ(recordedText("abcdef", 4), "abcd");
  // "ab" and an escape of four would make six: the escape is left out whole.
  EXPECT_EQ(recordedText("ab\ncd", 5), "ab");
  EXPECT_EQ(recordedText("ab\ncd", 6), "ab\\x0a");
  EXPECT_EQ(recordedText("ab\ncd", 7), "ab\\x0ac");
  const std::string hostile(10'000, '\xff');
  const std::string kept = recordedText(hostile, 256);
  EXPECT_EQ(kept.size(), 256u);
  EXPECT_EQ(kept.substr(0, 8), "\\xff\\xff");
  EXPECT_EQ(recordedText("\n", 3), "");
}

}  // namespace
}  // namespace unveil::session

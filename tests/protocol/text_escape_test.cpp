// Escaping untrusted bytes: printable UTF-8 kept, everything else escaped, one-to-one, and never a line break.
#include <gtest/gtest.h>

#include <random>
#include <set>
#include <string>

#include "protocol/text_escape.h"

namespace unveil::protocol {
namespace {

bool printableAscii(const std::string& text) {
  for (const char c : text) {
    const auto b = static_cast<unsigned char>(c);
    if (b < 0x20 || b >= 0x7F) return false;
  }
  return true;
}

TEST(TextEscape, KeepsPrintableUtf8AndEscapesTheRest) {
  EXPECT_EQ(escapeBytes("scan-01.nrrd"), "scan-01.nrrd");
  EXPECT_EQ(escapeBytes("Gep\xC3\xA4" "ck \xE6\x9D\xB1\xE4\xBA\xAC"), "Gep\xC3\xA4" "ck \xE6\x9D\xB1\xE4\xBA\xAC");
  EXPECT_EQ(escapeBytes("a\nb\rc\td"), "a\\nb\\rc\\td");
  EXPECT_EQ(escapeBytes(std::string("nul\0bel\x07" "del\x7F", 12)), "nul\\x00bel\\x07del\\x7f");
  EXPECT_EQ(escapeBytes("bad\xFF\xFE"), "bad\\xff\\xfe");
  // A lead byte without its continuation, an overlong '/', a surrogate, past U+10FFFF: each byte on its own.
  EXPECT_EQ(escapeBytes("\xC3"), "\\xc3");
  EXPECT_EQ(escapeBytes("\xC0\xAF"), "\\xc0\\xaf");
  EXPECT_EQ(escapeBytes("\xED\xA0\x80"), "\\xed\\xa0\\x80");
  EXPECT_EQ(escapeBytes("\xF4\x90\x80\x80"), "\\xf4\\x90\\x80\\x80");
  // C1 controls, the line separator and a right-to-left override as code points.
  EXPECT_EQ(escapeBytes("\xC2\x85"), "\\u{0085}");
  EXPECT_EQ(escapeBytes("x\xE2\x80\xA8y"), "x\\u{2028}y");
  EXPECT_EQ(escapeBytes("gpj.\xE2\x80\xAEnrrd"), "gpj.\\u{202e}nrrd");
  EXPECT_EQ(escapeBytes("a\\nb"), "a\\\\nb");
}

TEST(TextEscape, QuotesEscapeTheQuoteAndLogTextKeepsBackslashes) {
  EXPECT_EQ(quoteBytes("say \"hi\"\n"), "\"say \\\"hi\\\"\\n\"");
  EXPECT_EQ(escapeLogText("already \\n escaped\nthen a real break"), "already \\n escaped\\nthen a real break");
}

TEST(TextEscape, NamesWhatMakesBytesUnprintable) {
  EXPECT_FALSE(unprintableReason("scan \xC3\xA4.nrrd"));
  EXPECT_EQ(unprintableReason("a\nb").value_or(""), "holds a line break");
  EXPECT_EQ(unprintableReason("a\x01").value_or(""), "holds a control character");
  EXPECT_EQ(unprintableReason("a\xFF").value_or(""), "is not valid UTF-8");
  EXPECT_NE(unprintableReason("a\xE2\x80\xAE").value_or("").find("bidirectional"), std::string::npos);
}

// Random byte strings: the escaped text is printable ASCII plus the UTF-8 characters it kept, has no line break,
// and no two different inputs share one escaped form.
TEST(TextEscape, RandomBytesEscapeToDistinctSingleLines) {
  std::mt19937 random(7);
  std::set<std::string> inputs;
  std::set<std::string> escaped;
  for (int i = 0; i < 20000; ++i) {
    std::string bytes(static_cast<std::size_t>(random() % 6), '\0');
    for (char& c : bytes) c = static_cast<char>(random() % 4 == 0 ? '\\' : random() & 0xFF);
    if (!inputs.insert(bytes).second) continue;
    const std::string out = escapeBytes(bytes);
    EXPECT_FALSE(unprintableReason(out)) << out;
    EXPECT_EQ(out.find('\n'), std::string::npos);
    EXPECT_TRUE(escaped.insert(out).second) << "two inputs escape to " << out;
    if (printableAscii(bytes) && bytes.find('\\') == std::string::npos) {
      EXPECT_EQ(out, bytes);
    }
    EXPECT_FALSE(unprintableReason(escapeLogText(bytes))) << escapeLogText(bytes);
  }
}

}  // namespace
}  // namespace unveil::protocol

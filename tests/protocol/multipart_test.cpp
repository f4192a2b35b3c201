// multipart/form-data: the file parts of a body are found byte-exact (binary bytes, a delimiter-like line inside a
// file, quoted names with escapes); every malformed or oversized body is refused naming the part and the problem.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "protocol/errors.h"
#include "protocol/multipart.h"

namespace unveil::protocol {
namespace {

std::string part(const std::string& fileName, const std::string& bytes, const std::string& boundary = "XyZ") {
  return "--" + boundary + "\r\nContent-Disposition: form-data; name=\"files\"; filename=\"" + fileName +
         "\"\r\nContent-Type: application/dicom\r\n\r\n" + bytes + "\r\n";
}

void expectRefused(const std::string& body, const std::string& needle, MultipartLimits limits = {}) {
  try {
    parseMultipart(body, "XyZ", limits);
    ADD_FAILURE() << "expected a ProtocolError for " << needle;
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.code(), "invalid_field");
    EXPECT_NE(e.message().find(needle), std::string::npos) << e.message();
  }
}

TEST(Multipart, TheBoundaryIsReadFromTheContentType) {
  EXPECT_EQ(multipartBoundary("multipart/form-data; boundary=XyZ"), "XyZ");
  EXPECT_EQ(multipartBoundary("Multipart/Form-Data;boundary=\"a b:c\""), "a b:c");
  const std::vector<std::string> refused{"application/zip", "multipart/form-data", "multipart/form-data; boundary=",
                                         "multipart/form-data; boundary=a; boundary=b", "multipart/mixed; boundary=x",
                                         "multipart/form-data; boundary=" + std::string(71, 'a'),
                                         "multipart/form-data; boundary=\"trailing \""};
  for (const std::string& bad : refused) {
    SCOPED_TRACE(bad);
    try {
      multipartBoundary(bad);
      ADD_FAILURE() << "expected a refusal";
    } catch (const ProtocolError& e) {
      EXPECT_EQ(e.code(), "unsupported_media_type");
    }
  }
}

TEST(Multipart, PartsAreFoundByteExact) {
  // Bytes that look like a delimiter without being one (a sender never puts the boundary itself into a part).
  const std::string binary("\0\1\r\n--XyY\r\n\xff", 11);
  const std::string body = "preamble\r\n" + part("series/1.dcm", binary) + part("2.dcm", "") +
                           "--XyZ\r\nContent-Disposition: form-data; name=\"f\"; filename=\"q\\\"uote.dcm\"\r\n\r\nx\r\n" +
                           "--XyZ--\r\nepilogue";
  const auto parts = parseMultipart(body, "XyZ", {});
  ASSERT_EQ(parts.size(), 3u);
  EXPECT_EQ(parts[0].fileName, "series/1.dcm");
  EXPECT_EQ(parts[0].name, "files");
  EXPECT_EQ(parts[0].bytes, binary);
  EXPECT_EQ(parts[1].fileName, "2.dcm");
  EXPECT_EQ(parts[1].bytes, "");
  EXPECT_EQ(parts[2].fileName, "q\"uote.dcm");
  EXPECT_EQ(parts[2].bytes, "x");
  // Without a preamble the body opens with the delimiter itself.
  EXPECT_EQ(parseMultipart(part("a", "b") + "--XyZ--", "XyZ", {}).size(), 1u);
}

TEST(Multipart, MalformedBodiesAreRefusedNamingThePart) {
  expectRefused("no delimiter at all", "no part delimiter");
  expectRefused(part("a.dcm", "x") + "--XyZ\r\nContent-Disposition: form-data; name=\"f\"\r\n\r\nfield\r\n--XyZ--",
                "part 2: no file name");
  expectRefused("--XyZ\r\nContent-Type: text/plain\r\n\r\nx\r\n--XyZ--", "part 1: no Content-Disposition");
  expectRefused("--XyZ\r\nContent-Disposition: attachment; filename=\"a\"\r\n\r\nx\r\n--XyZ--", "part 1: not form-data");
  expectRefused("--XyZ\r\nContent-Disposition: form-data; filename=\"a\"; filename=\"b\"\r\n\r\nx\r\n--XyZ--",
                "given twice");
  expectRefused("--XyZ\r\nContent-Disposition: form-data; filename*=UTF-8''a\r\n\r\nx\r\n--XyZ--", "filename*");
  expectRefused("--XyZ\r\nContent-Disposition: form-data; filename=\"a\r\n\r\nx\r\n--XyZ--", "unterminated");
  expectRefused(part("a.dcm", "x") + "--XyZjunk\r\n", "part 2: a damaged delimiter line");
  expectRefused(part("a.dcm", "x"), "part 1: no delimiter after");
  expectRefused("--XyZ\r\nContent-Disposition: form-data; filename=\"a\"\r\n\r\ntruncated", "part 1: no delimiter after");
  expectRefused("--XyZ\r\nX-Long: " + std::string(5000, 'h') + "\r\n\r\nx\r\n--XyZ--", "no end of its headers within 4096");
  expectRefused("--XyZ\r\nContent-Disposition: form-data; filename=\"" + std::string(1025, 'n') + "\"\r\n\r\nx\r\n--XyZ--",
                "longer than 1024");
  expectRefused("--XyZ--", "no parts");
  MultipartLimits two;
  two.maxParts = 2;
  expectRefused(part("1", "a") + part("2", "b") + part("3", "c") + "--XyZ--", "more than 2 parts", two);
  EXPECT_EQ(parseMultipart(part("1", "a") + part("2", "b") + "--XyZ--", "XyZ", two).size(), 2u);
}

}  // namespace
}  // namespace unveil::protocol

// multipart/form-data bodies (RFC 7578): the file parts of an upload of several files, each a view into the body,
// parsed strictly and within bounds (PROTOCOL.md section 6.1).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace unveil::protocol {

struct MultipartLimits {
  // Parts of one body (the server passes its --upload-max-files).
  std::size_t maxParts = 4096;
  // The header block of one part, up to its blank line.
  static constexpr std::size_t kMaxPartHeaderBytes = 4096;
  // A part's file name as sent (its folders included); the name it is written under is checked again.
  static constexpr std::size_t kMaxFileNameBytes = 1024;
  // RFC 2046: a boundary is 1 to 70 characters.
  static constexpr std::size_t kMaxBoundaryBytes = 70;
};

struct MultipartPart {
  std::string name;      // the form field's name
  std::string fileName;  // as sent (filename="..."); never empty: a part without one is refused
  std::string_view bytes;
};

// The boundary of a Content-Type header value ("multipart/form-data; boundary=..."); ProtocolError
// (unsupported_media_type) when it is another type or has no usable boundary.
std::string multipartBoundary(std::string_view contentType);

// The parts of `body`, in order, each a view into it. Throws ProtocolError (invalid_field, field "body") naming
// the part and what is wrong: a missing or damaged delimiter, a header block over its bound, a part that is not
// form-data or carries no file name, more than limits.maxParts parts, no closing delimiter.
std::vector<MultipartPart> parseMultipart(std::string_view body, std::string_view boundary,
                                          const MultipartLimits& limits);

}  // namespace unveil::protocol

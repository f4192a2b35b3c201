// multipart/form-data: the boundary from the Content-Type, then each part's delimiter, header block and bytes,
// found with a searcher whose time stays linear in the body whatever its bytes.
#include "protocol/multipart.h"

#include <algorithm>
#include <cctype>
#include <functional>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_messages.h"

namespace unveil::protocol {

namespace {

namespace ec = error_code;

[[noreturn]] void malformed(const std::string& problem) { throw ProtocolError(ec::kInvalidField, problem, "body"); }

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// RFC 2046's bchars, which a boundary is made of (a space only inside, never last).
bool isBoundaryChar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || std::string_view("'()+_,-./:=? ").find(c) != std::string_view::npos;
}

// The parameters of a header value ("form-data; name="file"; filename="a.dcm""), names lower-cased; a quoted
// value may escape a quote or backslash with a backslash.
std::vector<std::pair<std::string, std::string>> parameters(std::string_view value, const std::string& where) {
  std::vector<std::pair<std::string, std::string>> out;
  std::size_t i = value.find(';');
  while (i != std::string_view::npos && i < value.size()) {
    ++i;
    while (i < value.size() && (value[i] == ' ' || value[i] == '\t')) ++i;
    if (i >= value.size()) break;
    const std::size_t eq = value.find('=', i);
    if (eq == std::string_view::npos) malformed(where + ": a parameter without a value");
    const std::string name = lower(trim(value.substr(i, eq - i)));
    std::string v;
    i = eq + 1;
    if (i < value.size() && value[i] == '"') {
      for (++i;; ++i) {
        if (i >= value.size()) malformed(where + ": an unterminated quoted value");
        if (value[i] == '\\' && i + 1 < value.size()) {
          v += value[++i];
        } else if (value[i] == '"') {
          ++i;
          break;
        } else {
          v += value[i];
        }
      }
      while (i < value.size() && (value[i] == ' ' || value[i] == '\t')) ++i;
      if (i < value.size() && value[i] != ';') malformed(where + ": text after a quoted value");
    } else {
      const std::size_t end = std::min(value.find(';', i), value.size());
      v = std::string(trim(value.substr(i, end - i)));
      i = end;
    }
    out.emplace_back(name, std::move(v));
  }
  return out;
}

}  // namespace

std::string multipartBoundary(std::string_view contentType) {
  const std::size_t semicolon = contentType.find(';');
  if (lower(trim(contentType.substr(0, semicolon))) != "multipart/form-data") {
    throw ProtocolError(ec::kUnsupportedMediaType, "not multipart/form-data");
  }
  std::string boundary;
  int found = 0;
  if (semicolon != std::string_view::npos) {
    for (auto& [name, value] : parameters(contentType, "Content-Type")) {
      if (name == "boundary") {
        boundary = value;
        ++found;
      }
    }
  }
  if (found != 1 || boundary.empty() || boundary.size() > MultipartLimits::kMaxBoundaryBytes ||
      boundary.back() == ' ' || !std::all_of(boundary.begin(), boundary.end(), isBoundaryChar)) {
    throw ProtocolError(ec::kUnsupportedMediaType,
                        "multipart/form-data needs one boundary parameter of 1 to 70 characters (RFC 2046)");
  }
  return boundary;
}

std::vector<MultipartPart> parseMultipart(std::string_view body, std::string_view boundary,
                                          const MultipartLimits& limits) {
  const std::string delimiter = "\r\n--" + std::string(boundary);
  const std::boyer_moore_horspool_searcher search(delimiter.begin(), delimiter.end());
  auto find = [&](std::size_t from) -> std::size_t {
    const auto it = std::search(body.begin() + static_cast<std::ptrdiff_t>(from), body.end(), search);
    return it == body.end() ? std::string_view::npos : static_cast<std::size_t>(it - body.begin());
  };
  // The first delimiter may open the body without the line break before it.
  std::size_t at;
  const std::string first = delimiter.substr(2);
  if (body.substr(0, first.size()) == first) {
    at = first.size();
  } else {
    const std::size_t d = find(0);
    if (d == std::string_view::npos) malformed("no part delimiter (--" + quoteForMessage(boundary) + ")");
    at = d + delimiter.size();
  }
  std::vector<MultipartPart> parts;
  for (;;) {
    // After a delimiter: "--" closes the body, else optional white space and a line break open a part.
    if (body.substr(at, 2) == "--") break;
    while (at < body.size() && (body[at] == ' ' || body[at] == '\t')) ++at;
    if (body.substr(at, 2) != "\r\n") malformed("part " + std::to_string(parts.size() + 1) + ": a damaged delimiter line");
    at += 2;
    const std::string where = "part " + std::to_string(parts.size() + 1);
    if (parts.size() == limits.maxParts) {
      malformed("more than " + std::to_string(limits.maxParts) + " parts: an upload holds at most that many files");
    }
    // Looked for within the bound only: a part without a blank line costs no search through the rest of the body.
    const std::size_t headerEnd = body.substr(at, MultipartLimits::kMaxPartHeaderBytes + 4).find("\r\n\r\n");
    const std::size_t blank = body.substr(at, 2) == "\r\n" ? at : headerEnd == std::string_view::npos ? headerEnd : at + headerEnd;
    if (blank == std::string_view::npos || blank - at > MultipartLimits::kMaxPartHeaderBytes) {
      malformed(where + ": no end of its headers within " + std::to_string(MultipartLimits::kMaxPartHeaderBytes) + " bytes");
    }
    MultipartPart part;
    bool disposition = false;
    std::string_view headers = body.substr(at, blank - at);
    while (!headers.empty()) {
      const std::size_t eol = std::min(headers.find("\r\n"), headers.size());
      const std::string_view line = headers.substr(0, eol);
      headers.remove_prefix(std::min(eol + 2, headers.size()));
      const std::size_t colon = line.find(':');
      if (colon == std::string_view::npos) malformed(where + ": a header line without ':'");
      if (lower(trim(line.substr(0, colon))) != "content-disposition") continue;
      if (disposition) malformed(where + ": Content-Disposition given twice");
      disposition = true;
      const std::string_view value = trim(line.substr(colon + 1));
      if (lower(trim(value.substr(0, value.find(';')))) != "form-data") malformed(where + ": not form-data");
      int names = 0, files = 0;
      for (auto& [name, v] : parameters(value, where)) {
        if (name == "name") part.name = v, ++names;
        if (name == "filename") part.fileName = v, ++files;
        if (name == "filename*") malformed(where + ": filename* (RFC 5987) is not taken; send filename");
      }
      if (names > 1 || files > 1) malformed(where + ": a parameter given twice");
    }
    if (!disposition) malformed(where + ": no Content-Disposition");
    if (part.fileName.empty()) malformed(where + ": no file name (every part of an upload is a file)");
    if (part.fileName.size() > MultipartLimits::kMaxFileNameBytes) {
      malformed(where + ": its file name is longer than " + std::to_string(MultipartLimits::kMaxFileNameBytes) + " bytes");
    }
    const std::size_t start = blank + (blank == at ? 2 : 4);
    const std::size_t end = find(start);
    if (end == std::string_view::npos) malformed(where + ": no delimiter after its bytes (a truncated body?)");
    part.bytes = body.substr(start, end - start);
    parts.push_back(std::move(part));
    at = end + delimiter.size();
  }
  if (parts.empty()) malformed("no parts");
  return parts;
}

}  // namespace unveil::protocol

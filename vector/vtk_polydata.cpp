// VTK legacy PolyData: the header, POINTS and LINES (the count-prefixed layout of format 4 and the OFFSETS /
// CONNECTIVITY layout of format 5), in ASCII or big-endian BINARY.
#include "vector/vtk_polydata.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string_view>

#include "vector/readers.h"

namespace unveil::vector {

namespace {

class Cursor {
 public:
  Cursor(const std::filesystem::path& path, const std::string& bytes) : path_(path), bytes_(bytes) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw TrackReadError(path_.string() + ": VTK PolyData: " + what);
  }
  bool atEnd() {
    skipSpace();
    return pos_ >= bytes_.size();
  }
  std::string line() {
    const std::size_t end = bytes_.find('\n', pos_);
    std::string out = bytes_.substr(pos_, end == std::string::npos ? std::string::npos : end - pos_);
    pos_ = end == std::string::npos ? bytes_.size() : end + 1;
    if (!out.empty() && out.back() == '\r') out.pop_back();
    return out;
  }
  std::string word() {
    skipSpace();
    const std::size_t start = pos_;
    while (pos_ < bytes_.size() && !isSpace(bytes_[pos_])) ++pos_;
    if (start == pos_) fail("unexpected end of file");
    return bytes_.substr(start, pos_ - start);
  }
  std::uint64_t count(const char* what) {
    const std::string w = word();
    std::uint64_t v = 0;
    for (const char c : w) {
      if (c < '0' || c > '9' || v > (std::numeric_limits<std::uint64_t>::max() - 9) / 10) {
        fail(std::string("bad ") + what + " '" + w + "'");
      }
      v = v * 10 + static_cast<std::uint64_t>(c - '0');
    }
    return v;
  }
  double number(const char* what) {
    const std::string w = word();
    char* end = nullptr;
    const double v = std::strtod(w.c_str(), &end);
    if (end != w.c_str() + w.size()) fail(std::string("bad ") + what + " '" + w + "'");
    return v;
  }
  // BINARY data starts after the single newline that ends the keyword line.
  void toBinaryData() {
    while (pos_ < bytes_.size() && bytes_[pos_] != '\n') ++pos_;
    if (pos_ < bytes_.size()) ++pos_;
  }
  const unsigned char* take(std::uint64_t n, const char* what) {
    if (n > bytes_.size() - pos_) fail(std::string("truncated ") + what);
    const auto* p = reinterpret_cast<const unsigned char*>(bytes_.data() + pos_);
    pos_ += static_cast<std::size_t>(n);
    return p;
  }
  std::size_t remaining() const { return bytes_.size() - pos_; }
  // Whether the next word is `keyword`, without consuming anything.
  bool nextIs(std::string_view keyword) {
    std::size_t p = pos_;
    while (p < bytes_.size() && isSpace(bytes_[p])) ++p;
    return bytes_.compare(p, keyword.size(), keyword) == 0;
  }

 private:
  static bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
  void skipSpace() {
    while (pos_ < bytes_.size() && isSpace(bytes_[pos_])) ++pos_;
  }
  const std::filesystem::path& path_;
  const std::string& bytes_;
  std::size_t pos_ = 0;
};

std::uint64_t bigEndian(const unsigned char* p, int bytes) {
  std::uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | p[i];
  return v;
}

double binaryReal(const unsigned char* p, bool isDouble) {
  if (isDouble) {
    const std::uint64_t bits = bigEndian(p, 8);
    double d;
    std::memcpy(&d, &bits, sizeof d);
    return d;
  }
  const auto bits = static_cast<std::uint32_t>(bigEndian(p, 4));
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

int integerBytes(Cursor& in, const std::string& type) {
  if (type == "int" || type == "vtktypeint32" || type == "unsigned_int") return 4;
  if (type == "long" || type == "vtktypeint64" || type == "unsigned_long" || type == "vtkIdType") return 8;
  in.fail("unsupported index type '" + type + "'");
}

}  // namespace

std::vector<Polyline> readVtkPolyDataLines(const std::filesystem::path& path, const std::string& bytes) {
  Cursor in(path, bytes);
  if (in.line().rfind("# vtk DataFile Version", 0) != 0) in.fail("missing the '# vtk DataFile Version' header");
  in.line();  // title
  const std::string encoding = in.word();
  if (encoding != "ASCII" && encoding != "BINARY") in.fail("encoding must be ASCII or BINARY, not '" + encoding + "'");
  const bool binary = encoding == "BINARY";
  if (in.word() != "DATASET" || in.word() != "POLYDATA") in.fail("not a POLYDATA data set");

  std::vector<PointMm> points;
  std::vector<Polyline> lines;
  bool sawLines = false;
  while (!in.atEnd()) {
    const std::string keyword = in.word();
    if (keyword == "POINTS") {
      const std::uint64_t n = in.count("point count");
      const std::string type = in.word();
      if (type != "float" && type != "double") in.fail("POINTS type must be float or double, not '" + type + "'");
      const int size = type == "double" ? 8 : 4;
      // Every point takes at least 3 bytes of text or 3 * size bytes of data: a count beyond that is a lie.
      if (n > in.remaining() / (binary ? 3ull * size : 3ull)) in.fail("POINTS count " + std::to_string(n) + " exceeds the file");
      points.resize(static_cast<std::size_t>(n));
      if (binary) {
        in.toBinaryData();
        const unsigned char* p = in.take(n * 3 * size, "POINTS data");
        for (auto& q : points) {
          q = {binaryReal(p, size == 8), binaryReal(p + size, size == 8), binaryReal(p + 2 * size, size == 8)};
          p += 3 * size;
        }
      } else {
        for (auto& q : points) q = {in.number("coordinate"), in.number("coordinate"), in.number("coordinate")};
      }
      for (std::size_t i = 0; i < points.size(); ++i) {
        const PointMm& q = points[i];
        if (!(std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z))) {
          in.fail("point " + std::to_string(i) + " is not finite");
        }
      }
    } else if (keyword == "LINES") {
      sawLines = true;
      const std::uint64_t cells = in.count("cell count");
      const std::uint64_t size = in.count("cell size");
      std::vector<std::uint64_t> offsets;  // cells + 1 entries into connectivity
      std::vector<std::uint64_t> connectivity;
      const auto readInts = [&](std::uint64_t n, int width, const char* what, std::vector<std::uint64_t>& out) {
        if (n > in.remaining() / (binary ? static_cast<std::uint64_t>(width) : 1ull)) in.fail(std::string(what) + " count exceeds the file");
        out.resize(static_cast<std::size_t>(n));
        if (binary) {
          in.toBinaryData();
          const unsigned char* p = in.take(n * static_cast<std::uint64_t>(width), what);
          for (auto& v : out) {
            v = bigEndian(p, width);
            p += width;
          }
        } else {
          for (auto& v : out) v = in.count(what);
        }
      };
      if (in.nextIs("OFFSETS")) {
        // Format 5: LINES <offsets count> <connectivity count>, then both arrays with their types.
        in.word();
        readInts(cells, integerBytes(in, in.word()), "OFFSETS", offsets);
        if (in.word() != "CONNECTIVITY") in.fail("OFFSETS without CONNECTIVITY");
        readInts(size, integerBytes(in, in.word()), "CONNECTIVITY", connectivity);
        if (offsets.empty() || offsets.front() != 0) in.fail("OFFSETS must start at 0");
      } else {
        // Format 4: <cells> <total ints>, then per cell its point count and indices (int32 in BINARY).
        std::vector<std::uint64_t> raw;
        readInts(size, 4, "LINES", raw);
        offsets.push_back(0);
        std::size_t at = 0;
        for (std::uint64_t c = 0; c < cells; ++c) {
          if (at >= raw.size()) in.fail("LINES cell " + std::to_string(c) + " is missing");
          const std::uint64_t k = raw[at++];
          if (k > raw.size() - at) in.fail("LINES cell " + std::to_string(c) + " runs past the section");
          for (std::uint64_t i = 0; i < k; ++i) connectivity.push_back(raw[at++]);
          offsets.push_back(connectivity.size());
        }
      }
      for (std::size_t c = 0; c + 1 < offsets.size(); ++c) {
        if (offsets[c + 1] < offsets[c] || offsets[c + 1] > connectivity.size()) {
          in.fail("OFFSETS of cell " + std::to_string(c) + " are out of order or beyond CONNECTIVITY");
        }
        Polyline line{"line" + std::to_string(lines.size()), {}};
        for (std::uint64_t i = offsets[c]; i < offsets[c + 1]; ++i) {
          if (connectivity[i] >= points.size()) {
            in.fail("cell " + std::to_string(c) + " refers to point " + std::to_string(connectivity[i]) + " of " +
                    std::to_string(points.size()));
          }
          line.points.push_back(points[static_cast<std::size_t>(connectivity[i])]);
        }
        if (line.points.size() >= 2) lines.push_back(std::move(line));
      }
    } else if (keyword == "POINT_DATA" || keyword == "CELL_DATA" || keyword == "METADATA") {
      break;  // attributes follow; the geometry is complete
    } else if (keyword == "VERTICES" || keyword == "POLYGONS" || keyword == "TRIANGLE_STRIPS") {
      in.fail(keyword + " cells are not read; give a file whose geometry is LINES");
    } else {
      in.fail("unexpected keyword '" + keyword + "'");
    }
  }
  if (!sawLines) in.fail("no LINES section");
  return lines;
}

}  // namespace unveil::vector

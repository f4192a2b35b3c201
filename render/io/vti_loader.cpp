// VTK XML ImageData (.vti) reader: appended raw or inline base64 data, uncompressed or zlib-compressed blocks.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "render/io/gzip_reader.h"
#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::SampleType;
using detail::throwVolumeError;

// A real file nests a handful of elements; more tags than this before the data is not an image file.
constexpr std::size_t kMaxTags = 4096;
// Far more zlib blocks than any writer produces for a volume within the limits (VTK uses 32 KiB blocks).
constexpr std::uint64_t kMaxBlocks = 1u << 22;

struct XmlTag {
  std::string name;
  bool closing = false;
  bool selfClosing = false;
  std::map<std::string, std::string> attributes;
  std::size_t end = 0;  // offset just past '>'
};

// A small XML tag scanner: enough for the few VTK elements needed, no entities, no DTDs, bounded by the text.
class TagScanner {
 public:
  TagScanner(const std::filesystem::path& path, std::string_view text) : path_(path), text_(text) {}

  // The next start or end tag from `pos_`, or nullopt at the end of the text. Comments, processing
  // instructions and declarations are skipped.
  std::optional<XmlTag> next() {
    while (true) {
      const std::size_t open = text_.find('<', pos_);
      if (open == std::string_view::npos) return std::nullopt;
      if (++tags_ > kMaxTags) throwVolumeError(path_, "more than " + std::to_string(kMaxTags) + " XML tags");
      if (text_.substr(open, 4) == "<!--") {
        const std::size_t close = text_.find("-->", open + 4);
        if (close == std::string_view::npos) throwVolumeError(path_, "unterminated XML comment");
        pos_ = close + 3;
        continue;
      }
      if (text_.substr(open, 2) == "<?" || text_.substr(open, 2) == "<!") {
        const std::size_t close = text_.find('>', open);
        if (close == std::string_view::npos) throwVolumeError(path_, "unterminated XML declaration");
        pos_ = close + 1;
        continue;
      }
      return parseTag(open);
    }
  }
  std::size_t position() const { return pos_; }

 private:
  static bool isNameChar(char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' ||
           c == ':' || c == '.';
  }
  static bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

  XmlTag parseTag(std::size_t open) {
    XmlTag tag;
    std::size_t i = open + 1;
    if (i < text_.size() && text_[i] == '/') {
      tag.closing = true;
      ++i;
    }
    const std::size_t nameStart = i;
    while (i < text_.size() && isNameChar(text_[i])) ++i;
    tag.name = std::string(text_.substr(nameStart, i - nameStart));
    if (tag.name.empty()) throwVolumeError(path_, "malformed XML tag at byte " + std::to_string(open));
    while (true) {
      while (i < text_.size() && isSpace(text_[i])) ++i;
      if (i >= text_.size()) throwVolumeError(path_, "unterminated XML tag <" + tag.name + ">");
      if (text_[i] == '>') {
        ++i;
        break;
      }
      if (text_[i] == '/' && i + 1 < text_.size() && text_[i + 1] == '>') {
        tag.selfClosing = true;
        i += 2;
        break;
      }
      const std::size_t keyStart = i;
      while (i < text_.size() && isNameChar(text_[i])) ++i;
      const std::string key(text_.substr(keyStart, i - keyStart));
      while (i < text_.size() && isSpace(text_[i])) ++i;
      if (key.empty() || i >= text_.size() || text_[i] != '=') {
        throwVolumeError(path_, "malformed attribute in XML tag <" + tag.name + ">");
      }
      ++i;
      while (i < text_.size() && isSpace(text_[i])) ++i;
      if (i >= text_.size() || (text_[i] != '"' && text_[i] != '\'')) {
        throwVolumeError(path_, "attribute '" + key + "' of <" + tag.name + "> is not quoted");
      }
      const char quote = text_[i];
      const std::size_t close = text_.find(quote, i + 1);
      if (close == std::string_view::npos) throwVolumeError(path_, "unterminated attribute '" + key + "'");
      tag.attributes[key] = std::string(text_.substr(i + 1, close - i - 1));
      i = close + 1;
    }
    tag.end = i;
    pos_ = i;
    return tag;
  }

  const std::filesystem::path& path_;
  std::string_view text_;
  std::size_t pos_ = 0;
  std::size_t tags_ = 0;
};

std::vector<std::string_view> splitWords(std::string_view s) {
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r' || s[i] == '\n')) ++i;
    const std::size_t start = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t' && s[i] != '\r' && s[i] != '\n') ++i;
    if (i > start) words.push_back(s.substr(start, i - start));
  }
  return words;
}

template <typename T>
std::vector<T> parseNumbers(const std::filesystem::path& path, const std::string& what, std::string_view value,
                            std::size_t count) {
  const auto words = splitWords(value);
  if (words.size() != count) {
    throwVolumeError(path, what + " must have " + std::to_string(count) + " numbers, got '" +
                               std::string(value.substr(0, 80)) + "'");
  }
  std::vector<T> numbers;
  for (const auto word : words) {
    T number{};
    const auto [end, ec] = std::from_chars(word.data(), word.data() + word.size(), number);
    if (ec != std::errc() || end != word.data() + word.size()) {
      throwVolumeError(path, what + " has a bad number '" + std::string(word.substr(0, 40)) + "'");
    }
    numbers.push_back(number);
  }
  return numbers;
}

std::optional<SampleType> parseVtkType(std::string_view name) {
  static const std::pair<const char*, SampleType> kNames[] = {
      {"Int8", SampleType::kInt8},       {"UInt8", SampleType::kUint8},     {"Int16", SampleType::kInt16},
      {"UInt16", SampleType::kUint16},   {"Int32", SampleType::kInt32},     {"UInt32", SampleType::kUint32},
      {"Int64", SampleType::kInt64},     {"UInt64", SampleType::kUint64},   {"Float32", SampleType::kFloat32},
      {"Float64", SampleType::kFloat64},
  };
  for (const auto& [n, type] : kNames) {
    if (name == n) return type;
  }
  // Older files spell the types as C names.
  if (name == "char") return SampleType::kInt8;
  if (name == "unsigned_char") return SampleType::kUint8;
  if (name == "short") return SampleType::kInt16;
  if (name == "unsigned_short") return SampleType::kUint16;
  if (name == "int") return SampleType::kInt32;
  if (name == "float") return SampleType::kFloat32;
  if (name == "double") return SampleType::kFloat64;
  return std::nullopt;
}

int base64Value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}

// Decodes base64, skipping white space. VTK encodes the block header and the data as separate base64 runs, so
// padding may appear in the middle: each padded quad simply yields fewer bytes.
std::string decodeBase64(const std::filesystem::path& path, std::string_view text) {
  std::string out;
  out.reserve(text.size() / 4 * 3);
  int quad[4];
  int filled = 0;
  int padding = 0;
  for (const char c : text) {
    if (c == ' ' || c == '\t' || c == '\r' || c == '\n') continue;
    int v = 0;
    if (c == '=') {
      if (filled < 2) throwVolumeError(path, "bad base64 padding in the inline data");
      ++padding;
    } else {
      v = base64Value(c);
      if (v < 0 || padding > 0) throwVolumeError(path, "inline data is not valid base64");
    }
    quad[filled++] = v;
    if (filled == 4) {
      const unsigned bits = (static_cast<unsigned>(quad[0]) << 18) | (static_cast<unsigned>(quad[1]) << 12) |
                            (static_cast<unsigned>(quad[2]) << 6) | static_cast<unsigned>(quad[3]);
      out += static_cast<char>((bits >> 16) & 0xff);
      if (padding < 2) out += static_cast<char>((bits >> 8) & 0xff);
      if (padding < 1) out += static_cast<char>(bits & 0xff);
      filled = 0;
      padding = 0;
    }
  }
  if (filled != 0) throwVolumeError(path, "inline base64 data is truncated");
  return out;
}

// The fields this loader uses, gathered from the tags.
struct VtiHeader {
  bool bigEndian = false;
  bool headerUInt64 = false;
  bool zlib = false;
  std::vector<std::int64_t> wholeExtent;
  std::vector<double> spacing{1.0, 1.0, 1.0};
  int pieces = 0;
  std::vector<std::int64_t> pieceExtent;
  std::string scalarsName;
  bool haveArray = false;
  std::map<std::string, std::string> array;  // attributes of the chosen DataArray
  std::size_t inlineStart = 0, inlineEnd = 0;  // text of an inline array
  bool appended = false;
  std::uint64_t appendedStart = 0;  // file offset of the byte after '_'
  std::string appendedEncoding;
};

// Reads `count` header integers of the file's header type from `in`.
std::vector<std::uint64_t> readHeaderInts(const std::filesystem::path& path, std::istream& in, std::uint64_t& available,
                                          const VtiHeader& header, std::uint64_t count) {
  const std::size_t width = header.headerUInt64 ? 8 : 4;
  if (count > available / width) throwVolumeError(path, "data is truncated inside a block header");
  std::vector<std::uint64_t> values;
  values.reserve(static_cast<std::size_t>(count));
  unsigned char bytes[8];
  for (std::uint64_t i = 0; i < count; ++i) {
    in.read(reinterpret_cast<char*>(bytes), static_cast<std::streamsize>(width));
    if (static_cast<std::size_t>(in.gcount()) != width) throwVolumeError(path, "data is truncated inside a block header");
    std::uint64_t v = 0;
    for (std::size_t b = 0; b < width; ++b) {
      const std::size_t shift = header.bigEndian ? (width - 1 - b) : b;
      v |= static_cast<std::uint64_t>(bytes[b]) << (8 * shift);
    }
    values.push_back(v);
  }
  available -= count * width;
  return values;
}

// Reads the zlib blocks of one compressed array one after another, as one stream of decoded bytes.
class ZlibBlockReader final : public detail::ByteReader {
 public:
  ZlibBlockReader(std::istream& in, std::filesystem::path path, std::uint64_t dataStart,
                  std::vector<std::uint64_t> compressedSizes, std::uint64_t blockSize, std::uint64_t lastBlockSize,
                  double maxExpansionRatio)
      : in_(in),
        path_(std::move(path)),
        next_(dataStart),
        sizes_(std::move(compressedSizes)),
        blockSize_(blockSize),
        lastBlockSize_(lastBlockSize),
        ratio_(maxExpansionRatio) {}

  void read(std::byte* dst, std::size_t count) override {
    while (count > 0) {
      if (left_ == 0) openNext();
      const std::size_t part = static_cast<std::size_t>(std::min<std::uint64_t>(count, left_));
      current_->read(dst, part);
      left_ -= part;
      dst += part;
      count -= part;
    }
  }
  void skip(std::uint64_t) override { throw VolumeError("internal error: zlib blocks are not skipped"); }
  void finish() override {
    if (current_) current_->finish();
    if (block_ != sizes_.size()) {
      throwVolumeError(path_, "the block header lists " + std::to_string(sizes_.size()) +
                                  " zlib blocks, but the array ends after " + std::to_string(block_));
    }
  }

 private:
  void openNext() {
    if (current_) current_->finish();
    if (block_ >= sizes_.size()) throwVolumeError(path_, "the zlib blocks decode to fewer bytes than the array needs");
    const std::uint64_t expected = block_ + 1 == sizes_.size() ? lastBlockSize_ : blockSize_;
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(next_));
    if (!in_) throwVolumeError(path_, "cannot seek to zlib block " + std::to_string(block_));
    current_.reset();
    current_ = std::make_unique<detail::GzipByteReader>(in_, path_, sizes_[block_], expected, ratio_);
    next_ += sizes_[block_];
    left_ = expected;
    ++block_;
  }

  std::istream& in_;
  std::filesystem::path path_;
  std::uint64_t next_;
  std::vector<std::uint64_t> sizes_;
  std::uint64_t blockSize_, lastBlockSize_;
  double ratio_;
  std::size_t block_ = 0;
  std::uint64_t left_ = 0;
  std::unique_ptr<detail::GzipByteReader> current_;
};

std::string readPrefix(detail::InputFile& file, std::uint64_t bytes) {
  std::istream& in = file.stream();
  in.clear();
  in.seekg(0);
  std::string text(static_cast<std::size_t>(bytes), '\0');
  in.read(text.data(), static_cast<std::streamsize>(bytes));
  text.resize(static_cast<std::size_t>(in.gcount()));
  return text;
}

// The most base64 text an inline array of `dataBytes` decoded bytes can take: its block header and data, each a
// padded base64 run, compressed data a little larger than raw at worst, and as much white space again.
std::uint64_t maxInlineTextBytes(std::uint64_t dataBytes, bool zlib, std::size_t headerWidth) {
  std::uint64_t decoded = dataBytes + headerWidth;
  if (zlib) {
    // zlib adds at most a few bytes per 16 KiB stored block, plus its header and trailer, per VTK block;
    // blocks are at least a byte each.
    const std::uint64_t blocks = std::min<std::uint64_t>(kMaxBlocks, std::max<std::uint64_t>(dataBytes, 1));
    decoded = dataBytes + dataBytes / 1024 + blocks * (16 + headerWidth) + 3 * headerWidth;
  }
  return 2 * (4 * (decoded / 3 + 2)) + 4096;
}

VtiHeader parseVtiHeader(const std::filesystem::path& path, std::string_view text, bool wholeFile) {
  VtiHeader header;
  TagScanner scanner(path, text);
  bool sawFile = false, sawImage = false, inPointData = false;
  bool arrayOpen = false;
  while (auto tag = scanner.next()) {
    if (tag->closing) {
      if (tag->name == "PointData") inPointData = false;
      if (tag->name == "DataArray" && arrayOpen) {
        arrayOpen = false;
      }
      continue;
    }
    const auto attr = [&](const char* key) -> const std::string* {
      const auto it = tag->attributes.find(key);
      return it == tag->attributes.end() ? nullptr : &it->second;
    };
    if (!sawFile) {
      if (tag->name != "VTKFile") throwVolumeError(path, "not a VTK XML file (the first element is not <VTKFile>)");
      sawFile = true;
      const std::string* type = attr("type");
      if (!type || *type != "ImageData") {
        throwVolumeError(path, "VTK file type '" + (type ? *type : std::string()) + "' is not ImageData");
      }
      if (const std::string* order = attr("byte_order")) {
        if (*order == "BigEndian") header.bigEndian = true;
        else if (*order != "LittleEndian") throwVolumeError(path, "unknown byte_order '" + *order + "'");
      }
      if (const std::string* headerType = attr("header_type")) {
        if (*headerType == "UInt64") header.headerUInt64 = true;
        else if (*headerType != "UInt32") throwVolumeError(path, "unsupported header_type '" + *headerType + "'");
      }
      if (const std::string* compressor = attr("compressor")) {
        if (*compressor == "vtkZLibDataCompressor") header.zlib = true;
        else if (!compressor->empty()) {
          throwVolumeError(path, "unsupported compressor '" + *compressor + "' (only vtkZLibDataCompressor)");
        }
      }
      continue;
    }
    if (tag->name == "ImageData") {
      sawImage = true;
      const std::string* extent = attr("WholeExtent");
      if (!extent) throwVolumeError(path, "<ImageData> has no WholeExtent");
      header.wholeExtent = parseNumbers<std::int64_t>(path, "WholeExtent", *extent, 6);
      if (const std::string* spacing = attr("Spacing")) {
        header.spacing = parseNumbers<double>(path, "Spacing", *spacing, 3);
      }
      if (const std::string* direction = attr("Direction")) {
        const auto d = parseNumbers<double>(path, "Direction", *direction, 9);
        const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        for (int i = 0; i < 9; ++i) {
          if (std::abs(d[static_cast<std::size_t>(i)] - identity[i]) > 1e-6) {
            throwVolumeError(path, "a Direction other than the identity is not supported");
          }
        }
      }
    } else if (tag->name == "Piece") {
      if (++header.pieces > 1) throwVolumeError(path, "files with more than one <Piece> are not supported");
      if (const std::string* extent = attr("Extent")) {
        header.pieceExtent = parseNumbers<std::int64_t>(path, "Piece Extent", *extent, 6);
      }
    } else if (tag->name == "PointData") {
      inPointData = !tag->selfClosing;
      if (const std::string* scalars = attr("Scalars")) header.scalarsName = *scalars;
    } else if (tag->name == "DataArray") {
      if (!inPointData) continue;  // cell and field data are not voxels
      const std::string* name = attr("Name");
      const bool wanted = !header.haveArray &&
                          (header.scalarsName.empty() || (name && *name == header.scalarsName));
      if (wanted) {
        header.haveArray = true;
        header.array = tag->attributes;
        header.inlineStart = tag->end;
        if (!tag->selfClosing) {
          const std::size_t close = text.find('<', tag->end);
          header.inlineEnd = close == std::string_view::npos ? text.size() : close;
          if (close == std::string_view::npos && wholeFile) throwVolumeError(path, "<DataArray> is not closed");
        } else {
          header.inlineEnd = tag->end;
        }
      }
      arrayOpen = !tag->selfClosing;
    } else if (tag->name == "AppendedData") {
      header.appended = true;
      header.appendedEncoding = attr("encoding") ? *attr("encoding") : "base64";
      const std::size_t mark = text.find('_', tag->end);
      if (mark == std::string_view::npos) throwVolumeError(path, "<AppendedData> has no '_' before its data");
      header.appendedStart = mark + 1;
      break;
    }
  }
  if (!sawFile) throwVolumeError(path, "not a VTK XML file (no <VTKFile> element)");
  if (!sawImage) throwVolumeError(path, "no <ImageData> element");
  if (header.pieces == 0) throwVolumeError(path, "no <Piece> element");
  if (!header.haveArray) {
    throwVolumeError(path, header.scalarsName.empty() ? "no point data array"
                                                      : "no point data array named '" + header.scalarsName + "'");
  }
  return header;
}

}  // namespace

Volume loadVti(const std::filesystem::path& path, const LoadOptions& options) {
  detail::InputFile file = detail::openInput(path, options);
  const std::uint64_t fileSize = file.size();
  // The XML before the data is at most maxHeaderBytes. Inline (base64) data may go on past it: it is read once
  // the header has said how large the array is, and only as far as that size allows.
  std::string text = readPrefix(file, std::min<std::uint64_t>(fileSize, options.maxHeaderBytes));
  const bool wholeFile = text.size() == fileSize;
  if (text.compare(0, 5, "<?xml") != 0 && text.find("<VTKFile") == std::string::npos) {
    throwVolumeError(path, "not a VTK XML file (no <VTKFile> element)");
  }
  const VtiHeader header = parseVtiHeader(path, text, wholeFile);

  // Geometry.
  const auto& e = header.wholeExtent;
  if (!header.pieceExtent.empty() && header.pieceExtent != e) {
    throwVolumeError(path, "the piece's Extent differs from WholeExtent (partial pieces are not supported)");
  }
  Vec3i dims{};
  int* d[3] = {&dims.x, &dims.y, &dims.z};
  for (int axis = 0; axis < 3; ++axis) {
    const std::int64_t lo = e[static_cast<std::size_t>(2 * axis)], hi = e[static_cast<std::size_t>(2 * axis + 1)];
    if (hi < lo || lo < -(std::int64_t{1} << 40) || hi > (std::int64_t{1} << 40) ||
        hi - lo + 1 > options.limits.maxDimension) {
      throwVolumeError(path, "WholeExtent axis " + std::to_string(axis) + " [" + std::to_string(lo) + ", " +
                                 std::to_string(hi) + "] is empty or has more than " +
                                 std::to_string(options.limits.maxDimension) + " voxels");
    }
    *d[axis] = static_cast<int>(hi - lo + 1);
  }
  Vec3f spacing{};
  float* s[3] = {&spacing.x, &spacing.y, &spacing.z};
  for (int axis = 0; axis < 3; ++axis) {
    const double v = header.spacing[static_cast<std::size_t>(axis)];
    if (!std::isfinite(v) || v == 0.0 || std::abs(v) > 1e6) {
      throwVolumeError(path, "Spacing must be non-zero and finite, got " + std::to_string(v));
    }
    *s[axis] = static_cast<float>(std::abs(v));
  }

  // The array.
  const auto arrayAttr = [&](const char* key) -> std::string {
    const auto it = header.array.find(key);
    return it == header.array.end() ? std::string() : it->second;
  };
  const std::string arrayName = arrayAttr("Name");
  const auto type = parseVtkType(arrayAttr("type"));
  if (!type) throwVolumeError(path, "array '" + arrayName + "' has unsupported type '" + arrayAttr("type") + "'");
  const std::string components = arrayAttr("NumberOfComponents");
  if (!components.empty() && components != "1") {
    throwVolumeError(path, "array '" + arrayName + "' has " + components +
                               " components; only scalar (1-component) arrays are supported");
  }
  const VoxelType voxelType = detail::voxelTypeFor(*type);
  const std::uint64_t voxels = detail::checkedLoadBytes(path, voxelType, dims, options) / voxelTypeBytes(voxelType);
  const std::uint64_t dataBytes = voxels * detail::sampleTypeBytes(*type);

  // Where the array's bytes are: a stream over the decoded inline text, or the file itself.
  const std::string format = arrayAttr("format");
  std::unique_ptr<std::istream> decodedStream;
  std::uint64_t workingBytes = 0;  // the decoded inline text, which lives beside the volume
  std::uint64_t start = 0, available = 0;
  if (format == "appended") {
    if (!header.appended) {
      throwVolumeError(path, "array '" + arrayName + "' is appended but there is no <AppendedData>" +
                                 (wholeFile ? "" : " within the first " + std::to_string(options.maxHeaderBytes) +
                                                       " bytes"));
    }
    if (header.appendedEncoding != "raw") {
      throwVolumeError(path, "<AppendedData> encoding '" + header.appendedEncoding + "' is not supported (only raw)");
    }
    const std::string offsetText = arrayAttr("offset");
    std::uint64_t offset = 0;
    const auto [end, ec] = std::from_chars(offsetText.data(), offsetText.data() + offsetText.size(), offset);
    if (offsetText.empty() || ec != std::errc() || end != offsetText.data() + offsetText.size()) {
      throwVolumeError(path, "array '" + arrayName + "' has a bad offset '" + offsetText + "'");
    }
    if (offset > fileSize || header.appendedStart > fileSize - offset) {
      throwVolumeError(path, "array offset " + offsetText + " lies past the end of the file");
    }
    start = header.appendedStart + offset;
    available = fileSize - start;
  } else if (format == "binary") {
    std::string encoded = text.substr(header.inlineStart, header.inlineEnd - header.inlineStart);
    if (header.inlineEnd == text.size() && !wholeFile) {
      // The text goes on past the header limit: read on up to the closing tag, as far as the array's size allows.
      const std::uint64_t cap = maxInlineTextBytes(dataBytes, header.zlib, header.headerUInt64 ? 8 : 4);
      detail::checkedLoadBytes(path, voxelType, dims, options, std::min(cap, fileSize) / 4 * 7);
      std::istream& in = file.stream();
      in.clear();
      in.seekg(static_cast<std::streamoff>(text.size()));
      std::vector<char> chunk(64 * 1024);
      bool closed = false;
      while (!closed) {
        in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
        const auto got = static_cast<std::size_t>(in.gcount());
        if (got == 0) break;
        const auto* close = static_cast<const char*>(std::memchr(chunk.data(), '<', got));
        const std::size_t take = close ? static_cast<std::size_t>(close - chunk.data()) : got;
        if (encoded.size() + take > cap) {
          throwVolumeError(path, "the inline data of array '" + arrayName + "' run on past the " +
                                     std::to_string(cap) + " bytes of text its " + std::to_string(dataBytes) +
                                     " bytes could take");
        }
        encoded.append(chunk.data(), take);
        closed = close != nullptr;
      }
      if (!closed) throwVolumeError(path, "<DataArray> is not closed");
    }
    text.clear();
    text.shrink_to_fit();
    std::string decoded = decodeBase64(path, encoded);
    encoded.clear();
    encoded.shrink_to_fit();
    workingBytes = decoded.size();
    detail::checkedLoadBytes(path, voxelType, dims, options, workingBytes);
    available = decoded.size();
    decodedStream = std::make_unique<std::istringstream>(std::move(decoded));
  } else {
    throwVolumeError(path, "array '" + arrayName + "' has format '" + format +
                               "'; only 'appended' (raw) and 'binary' are supported");
  }
  std::istream& in = decodedStream ? *decodedStream : file.stream();
  in.clear();
  in.seekg(static_cast<std::streamoff>(start));
  if (!in) throwVolumeError(path, "cannot seek to the array data");

  Volume volume;
  if (header.zlib) {
    const auto counts = readHeaderInts(path, in, available, header, 3);
    const std::uint64_t blocks = counts[0], blockSize = counts[1];
    const std::uint64_t lastBlockSize = counts[2] == 0 ? blockSize : counts[2];
    if (blocks == 0 || blocks > kMaxBlocks) {
      throwVolumeError(path, "bad zlib block count " + std::to_string(blocks));
    }
    if (blockSize == 0 || lastBlockSize > blockSize) {
      throwVolumeError(path, "bad zlib block sizes (block " + std::to_string(blockSize) + ", last " +
                                 std::to_string(lastBlockSize) + ")");
    }
    // Checked by division so a hostile header cannot overflow the product.
    if (blocks - 1 > dataBytes / blockSize || (blocks - 1) * blockSize > dataBytes ||
        dataBytes - (blocks - 1) * blockSize != lastBlockSize) {
      throwVolumeError(path, "the zlib block header describes " + std::to_string(blocks) + " blocks of " +
                                 std::to_string(blockSize) + " bytes (last " + std::to_string(lastBlockSize) +
                                 "), but the array needs " + std::to_string(dataBytes) + " bytes");
    }
    auto sizes = readHeaderInts(path, in, available, header, blocks);
    std::uint64_t compressed = 0;
    for (const std::uint64_t size : sizes) {
      if (size == 0 || size > available - compressed) {
        throwVolumeError(path, "data is truncated: the zlib blocks need more bytes than the file holds");
      }
      compressed += size;
    }
    // The whole array's expansion is checked before the volume is allocated (each block is checked again).
    if (static_cast<double>(dataBytes) > options.maxExpansionRatio * static_cast<double>(compressed)) {
      throwVolumeError(path, "zlib data would expand " + std::to_string(compressed) + " bytes to " +
                                 std::to_string(dataBytes) + ", more than the allowed expansion ratio");
    }
    const std::uint64_t dataStart = static_cast<std::uint64_t>(in.tellg());
    volume = detail::allocateVolume(path, voxelType, dims, spacing, options, workingBytes);
    ZlibBlockReader reader(in, path, dataStart, std::move(sizes), blockSize, lastBlockSize, options.maxExpansionRatio);
    detail::readSamplesInto(reader, *type, header.bigEndian, volume, 0, voxels);
    reader.finish();
  } else {
    const auto size = readHeaderInts(path, in, available, header, 1)[0];
    if (size != dataBytes) {
      throwVolumeError(path, "the array holds " + std::to_string(size) + " bytes, but " + std::to_string(dims.x) +
                                 "x" + std::to_string(dims.y) + "x" + std::to_string(dims.z) + " " +
                                 detail::sampleTypeName(*type) + " voxels need " + std::to_string(dataBytes));
    }
    if (available < dataBytes) {
      throwVolumeError(path, "data is truncated: " + std::to_string(dataBytes - available) + " bytes missing");
    }
    volume = detail::allocateVolume(path, voxelType, dims, spacing, options, workingBytes);
    detail::FileByteReader reader(in, path, available);
    detail::readSamplesInto(reader, *type, header.bigEndian, volume, 0, voxels);
  }

  volume.name = path.stem().string();
  volume.provenance.format = "vti";
  volume.provenance.source = path.string();
  volume.provenance.originalType = detail::sampleTypeName(*type);
  volume.computeValueRange();
  return volume;
}

}  // namespace unveil

// NRRD reader: attached and detached headers, raw and gzip encodings, single files and file lists.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "render/io/gzip_reader.h"
#include "render/io/header_text.h"
#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::lowercase;
using detail::SampleType;
using detail::splitWords;
using detail::throwVolumeError;
using detail::trim;

// More data files than this (one per slice of the largest volume, eight times over) is not a volume anyone
// writes; refusing it bounds the name list that a short pattern line would otherwise expand to.
constexpr std::int64_t kMaxDataFiles = 1 << 16;

struct DataFileSpec {
  enum class Form { kAttached, kSingle, kPattern, kList } form = Form::kAttached;
  std::string single;
  std::string pattern;
  std::int64_t first = 0, last = 0, step = 1;
  std::vector<std::string> list;
  std::optional<std::int64_t> subdim;
};

struct NrrdHeader {
  std::optional<std::int64_t> dimension;
  std::vector<std::int64_t> sizes;
  std::optional<SampleType> type;
  std::optional<std::string> encoding;
  std::optional<bool> bigEndian;
  std::vector<double> spacings;
  std::vector<double> directionLengths;  // NaN where an axis has "none"
  std::vector<double> unitScales;
  std::int64_t byteSkip = 0;
  std::int64_t lineSkip = 0;
  DataFileSpec data;
  std::uint64_t dataOffset = 0;  // attached data start
  std::vector<std::pair<std::string, std::string>> keyValues;  // "key:=value" lines, in order
};

// A header line quoted in an error: short and printable.
std::string quoteLine(std::string_view line) {
  std::string out;
  for (char c : line.substr(0, 60)) out += (c >= 32 && c < 127) ? c : '?';
  if (line.size() > 60) out += "...";
  return "'" + out + "'";
}

std::optional<std::int64_t> parseInt(std::string_view s) {
  std::int64_t value = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return value;
}

std::optional<double> parseDouble(std::string_view s) {
  double value = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return value;
}

std::optional<SampleType> parseNrrdType(std::string_view text) {
  const std::string t = lowercase(text);
  static const std::pair<const char*, SampleType> kNames[] = {
      {"signed char", SampleType::kInt8},         {"int8", SampleType::kInt8},
      {"int8_t", SampleType::kInt8},              {"uchar", SampleType::kUint8},
      {"unsigned char", SampleType::kUint8},      {"uint8", SampleType::kUint8},
      {"uint8_t", SampleType::kUint8},            {"short", SampleType::kInt16},
      {"short int", SampleType::kInt16},          {"signed short", SampleType::kInt16},
      {"signed short int", SampleType::kInt16},   {"int16", SampleType::kInt16},
      {"int16_t", SampleType::kInt16},            {"ushort", SampleType::kUint16},
      {"unsigned short", SampleType::kUint16},    {"unsigned short int", SampleType::kUint16},
      {"uint16", SampleType::kUint16},            {"uint16_t", SampleType::kUint16},
      {"int", SampleType::kInt32},                {"signed int", SampleType::kInt32},
      {"int32", SampleType::kInt32},              {"int32_t", SampleType::kInt32},
      {"uint", SampleType::kUint32},              {"unsigned int", SampleType::kUint32},
      {"uint32", SampleType::kUint32},            {"uint32_t", SampleType::kUint32},
      {"longlong", SampleType::kInt64},           {"long long", SampleType::kInt64},
      {"long long int", SampleType::kInt64},      {"signed long long", SampleType::kInt64},
      {"signed long long int", SampleType::kInt64}, {"int64", SampleType::kInt64},
      {"int64_t", SampleType::kInt64},            {"ulonglong", SampleType::kUint64},
      {"unsigned long long", SampleType::kUint64}, {"unsigned long long int", SampleType::kUint64},
      {"uint64", SampleType::kUint64},            {"uint64_t", SampleType::kUint64},
      {"float", SampleType::kFloat32},            {"double", SampleType::kFloat64},
  };
  for (const auto& [name, type] : kNames) {
    if (t == name) return type;
  }
  return std::nullopt;
}

// Space directions: one "(x,y,z)" vector or "none" per axis; returns each vector's length (NaN for "none").
std::vector<double> parseDirectionLengths(const std::filesystem::path& path, std::string_view value) {
  std::vector<double> lengths;
  std::size_t i = 0;
  while (i < value.size()) {
    const char c = value[i];
    if (c == ' ' || c == '\t') {
      ++i;
    } else if (value.substr(i, 4) == "none") {
      lengths.push_back(std::numeric_limits<double>::quiet_NaN());
      i += 4;
    } else if (c == '(') {
      const std::size_t close = value.find(')', i);
      if (close == std::string_view::npos) throwVolumeError(path, "'space directions' has an unclosed '('");
      std::string_view inner = value.substr(i + 1, close - i - 1);
      double sum = 0;
      int components = 0;
      while (true) {
        const std::size_t comma = inner.find(',');
        const std::string_view part = trim(inner.substr(0, comma));
        const auto number = parseDouble(part);
        if (!number || !std::isfinite(*number)) {
          throwVolumeError(path, "'space directions' has a bad component '" + std::string(part) + "'");
        }
        sum += *number * *number;
        ++components;
        if (comma == std::string_view::npos) break;
        inner.remove_prefix(comma + 1);
      }
      if (components > 3) throwVolumeError(path, "'space directions' vectors have more than 3 components");
      lengths.push_back(std::sqrt(sum));
      i = close + 1;
    } else {
      throwVolumeError(path, "'space directions' must hold '(x,y,z)' vectors or 'none'");
    }
  }
  return lengths;
}

double unitScaleToMm(std::string_view unit) {
  if (unit == "mm" || unit.empty()) return 1.0;
  if (unit == "m") return 1000.0;
  if (unit == "cm") return 10.0;
  if (unit == "um" || unit == "micron" || unit == "microns") return 1e-3;
  return 1.0;  // unknown units: taken as millimetres
}

std::vector<double> parseUnitScales(std::string_view value) {
  std::vector<double> scales;
  std::size_t i = 0;
  while ((i = value.find('"', i)) != std::string_view::npos) {
    const std::size_t close = value.find('"', i + 1);
    if (close == std::string_view::npos) break;
    scales.push_back(unitScaleToMm(value.substr(i + 1, close - i - 1)));
    i = close + 1;
  }
  return scales;
}

DataFileSpec parseDataFile(const std::filesystem::path& path, std::string_view value) {
  DataFileSpec spec;
  const auto words = splitWords(value);
  if (words.empty()) throwVolumeError(path, "'data file' is empty");
  if (words[0] == "LIST") {
    spec.form = DataFileSpec::Form::kList;
    if (words.size() > 2) throwVolumeError(path, "'data file: LIST' takes at most one sub-dimension");
    if (words.size() == 2) {
      spec.subdim = parseInt(words[1]);
      if (!spec.subdim) throwVolumeError(path, "'data file: LIST' has a bad sub-dimension");
    }
    return spec;
  }
  if ((words.size() == 4 || words.size() == 5) && words[0].find('%') != std::string_view::npos) {
    const auto first = parseInt(words[1]), last = parseInt(words[2]), step = parseInt(words[3]);
    if (!first || !last || !step) throwVolumeError(path, "'data file' pattern needs integer min, max and step");
    spec.form = DataFileSpec::Form::kPattern;
    spec.pattern = std::string(words[0]);
    spec.first = *first;
    spec.last = *last;
    spec.step = *step;
    if (words.size() == 5) {
      spec.subdim = parseInt(words[4]);
      if (!spec.subdim) throwVolumeError(path, "'data file' pattern has a bad sub-dimension");
    }
    return spec;
  }
  spec.form = DataFileSpec::Form::kSingle;
  spec.single = std::string(trim(value));
  return spec;
}

// printf-style expansion of one integer conversion (%d, %i, %u with optional 0 flag and width; %% is '%').
std::string expandPattern(const std::filesystem::path& path, const std::string& pattern, std::int64_t value) {
  std::string out;
  int conversions = 0;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') {
      out += pattern[i];
      continue;
    }
    ++i;
    if (i < pattern.size() && pattern[i] == '%') {
      out += '%';
      continue;
    }
    bool zeroPad = false;
    if (i < pattern.size() && pattern[i] == '0') {
      zeroPad = true;
      ++i;
    }
    int width = 0;
    while (i < pattern.size() && pattern[i] >= '0' && pattern[i] <= '9') {
      width = width * 10 + (pattern[i] - '0');
      if (width > 32) throwVolumeError(path, "'data file' pattern has too wide a field");
      ++i;
    }
    if (i >= pattern.size() || (pattern[i] != 'd' && pattern[i] != 'i' && pattern[i] != 'u')) {
      throwVolumeError(path, "'data file' pattern '" + pattern + "' must use one %d conversion");
    }
    ++conversions;
    const std::uint64_t magnitude =
        value < 0 ? 0 - static_cast<std::uint64_t>(value) : static_cast<std::uint64_t>(value);
    std::string digits = std::to_string(magnitude);
    const std::size_t signWidth = value < 0 ? 1 : 0;
    const std::size_t target = static_cast<std::size_t>(width);
    if (zeroPad && digits.size() + signWidth < target) digits.insert(0, target - digits.size() - signWidth, '0');
    if (value < 0) digits.insert(0, 1, '-');
    if (digits.size() < target) digits.insert(0, target - digits.size(), ' ');
    out += digits;
  }
  if (conversions != 1) throwVolumeError(path, "'data file' pattern '" + pattern + "' must use exactly one %d");
  return out;
}

NrrdHeader parseHeader(detail::InputFile& file, const LoadOptions& options) {
  const std::filesystem::path& path = file.path();
  const std::uint64_t fileSize = file.size();
  std::istream& in = file.stream();
  // Read in small steps until a blank line shows up, so a large attached file costs only its header.
  const std::size_t limit = options.maxHeaderBytes;
  std::string text;
  std::size_t scanFrom = 0;
  while (text.size() < limit) {
    const std::size_t old = text.size();
    const std::size_t want = std::min<std::size_t>(64 * 1024, limit - old);
    text.resize(old + want);
    in.read(text.data() + old, static_cast<std::streamsize>(want));
    const std::size_t got = static_cast<std::size_t>(in.gcount());
    text.resize(old + got);
    if (got == 0) break;
    if (old == 0 && (text.size() < 8 || text.compare(0, 7, "NRRD000") != 0 || text[7] < '1' || text[7] > '9')) {
      throwVolumeError(path, "not a NRRD file (it does not start with NRRD000x)");
    }
    if (text.find("\n\n", scanFrom) != std::string::npos || text.find("\n\r\n", scanFrom) != std::string::npos) break;
    scanFrom = text.size() >= 2 ? text.size() - 2 : 0;
  }
  if (text.size() < 8) throwVolumeError(path, "not a NRRD file (it does not start with NRRD000x)");
  const std::uint64_t readBytes = text.size();

  NrrdHeader header;
  std::vector<std::string_view> lines;
  bool blankLine = false;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t newline = text.find('\n', pos);
    if (newline == std::string::npos) {
      if (fileSize > readBytes) break;  // the header goes on past the limit
      lines.push_back(trim(std::string_view(text).substr(pos)));
      pos = text.size();
      break;
    }
    std::string_view line = std::string_view(text).substr(pos, newline - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos = newline + 1;
    if (line.empty()) {
      blankLine = true;
      break;
    }
    lines.push_back(line);
  }
  if (!blankLine && fileSize > readBytes) {
    throwVolumeError(path, "header is longer than the limit of " + std::to_string(options.maxHeaderBytes) +
                               " bytes (no blank line ends it)");
  }
  header.dataOffset = blankLine ? pos : fileSize;

  std::set<std::string> seen;
  bool listMode = false;
  for (std::size_t n = 1; n < lines.size(); ++n) {
    const std::string_view line = lines[n];
    if (listMode) {
      const std::string_view name = trim(line);
      if (!name.empty()) header.data.list.emplace_back(name);
      continue;
    }
    if (line.empty() || line.front() == '#') continue;
    const std::size_t colon = line.find(": ");
    const std::size_t pairMark = line.find(":=");
    if (pairMark != std::string_view::npos && (colon == std::string_view::npos || pairMark < colon)) {
      // Key/values do not change the voxels; they are kept for whoever reads the provenance (the material
      // calibration reads the packer's). The header's size limit bounds them.
      header.keyValues.emplace_back(std::string(trim(line.substr(0, pairMark))),
                                    std::string(trim(line.substr(pairMark + 2))));
      continue;
    }
    if (colon == std::string_view::npos) {
      // A field with an empty description ends in ":" alone.
      if (line.back() != ':') {
        throwVolumeError(path, "header line " + std::to_string(n + 1) + " " + quoteLine(line) +
                                   " is not a 'field: description' line");
      }
    }
    std::string key(trim(line.substr(0, colon == std::string_view::npos ? line.size() - 1 : colon)));
    const std::string_view value =
        colon == std::string_view::npos ? std::string_view() : trim(line.substr(colon + 2));
    if (key == "datafile") key = "data file";
    if (key == "byteskip") key = "byte skip";
    if (key == "lineskip") key = "line skip";
    static const std::set<std::string> kUsed = {"dimension",  "type",        "sizes",     "encoding",
                                                "endian",     "spacings",    "space directions",
                                                "space units", "byte skip", "line skip", "data file"};
    if (!kUsed.count(key)) continue;  // fields that do not change the voxels (kinds, space origin, content, ...)
    if (!seen.insert(key).second) throwVolumeError(path, "field '" + key + "' appears twice");

    if (key == "dimension") {
      header.dimension = parseInt(value);
      if (!header.dimension) throwVolumeError(path, "'dimension' is not an integer");
    } else if (key == "type") {
      header.type = parseNrrdType(value);
      if (!header.type) throwVolumeError(path, "unsupported type '" + std::string(value) + "'");
    } else if (key == "sizes") {
      for (const auto word : splitWords(value)) {
        const auto size = parseInt(word);
        if (!size) throwVolumeError(path, "'sizes' has a non-integer entry '" + std::string(word) + "'");
        header.sizes.push_back(*size);
      }
    } else if (key == "encoding") {
      header.encoding = lowercase(value);
    } else if (key == "endian") {
      if (value == "little") {
        header.bigEndian = false;
      } else if (value == "big") {
        header.bigEndian = true;
      } else {
        throwVolumeError(path, "'endian' must be little or big, not '" + std::string(value) + "'");
      }
    } else if (key == "spacings") {
      for (const auto word : splitWords(value)) {
        const auto spacing = parseDouble(word);
        if (!spacing) throwVolumeError(path, "'spacings' has a non-numeric entry '" + std::string(word) + "'");
        header.spacings.push_back(*spacing);
      }
    } else if (key == "space directions") {
      header.directionLengths = parseDirectionLengths(path, value);
    } else if (key == "space units") {
      header.unitScales = parseUnitScales(value);
    } else if (key == "byte skip") {
      const auto skip = parseInt(value);
      if (!skip || *skip < -1) throwVolumeError(path, "'byte skip' must be a non-negative integer (or -1)");
      header.byteSkip = *skip;
    } else if (key == "line skip") {
      const auto skip = parseInt(value);
      if (!skip || *skip < 0) throwVolumeError(path, "'line skip' must be a non-negative integer");
      header.lineSkip = *skip;
    } else if (key == "data file") {
      header.data = parseDataFile(path, value);
      listMode = header.data.form == DataFileSpec::Form::kList;
    }
  }
  return header;
}

// A data file as the header names it (attached: the header's own file).
struct DataSource {
  std::string name;
  bool attached = false;
};

}  // namespace

Volume loadNrrd(const std::filesystem::path& path, const LoadOptions& options) {
  detail::InputFile headerFile = detail::openInput(path, options);
  NrrdHeader header = parseHeader(headerFile, options);
  if (!header.dimension) throwVolumeError(path, "missing required field 'dimension'");
  if (header.sizes.empty()) throwVolumeError(path, "missing required field 'sizes'");
  if (!header.type) throwVolumeError(path, "missing required field 'type'");
  if (!header.encoding) throwVolumeError(path, "missing required field 'encoding'");

  const std::int64_t dimension = *header.dimension;
  if (static_cast<std::int64_t>(header.sizes.size()) != dimension) {
    throwVolumeError(path, "'sizes' has " + std::to_string(header.sizes.size()) + " entries but 'dimension' is " +
                               std::to_string(dimension));
  }
  // A leading axis of size 1 (a single channel) is dropped; anything else than 3 spatial axes is refused.
  std::size_t firstAxis = 0;
  if (dimension == 4 && header.sizes[0] == 1) {
    firstAxis = 1;
  } else if (dimension != 3) {
    throwVolumeError(path, "dimension " + std::to_string(dimension) +
                               " is not supported (only 3D scalar volumes, or 4D with a leading axis of size 1)");
  }
  for (std::size_t axis = 0; axis < header.sizes.size(); ++axis) {
    const std::int64_t size = header.sizes[axis];
    if (size < 1) throwVolumeError(path, "size " + std::to_string(size) + " on axis " + std::to_string(axis) + " must be positive");
    if (size > options.limits.maxDimension) {
      throwVolumeError(path, "size " + std::to_string(size) + " on axis " + std::to_string(axis) +
                                 " exceeds the limit of " + std::to_string(options.limits.maxDimension) +
                                 " voxels per axis");
    }
  }
  const Vec3i dims{static_cast<int>(header.sizes[firstAxis]), static_cast<int>(header.sizes[firstAxis + 1]),
                   static_cast<int>(header.sizes[firstAxis + 2])};
  const SampleType sampleType = *header.type;
  const VoxelType voxelType = detail::voxelTypeFor(sampleType);
  detail::checkedLoadBytes(path, voxelType, dims, options);

  const std::string& encoding = *header.encoding;
  const bool gzip = encoding == "gzip" || encoding == "gz";
  if (!gzip && encoding != "raw") {
    throwVolumeError(path, "unsupported encoding '" + encoding + "' (supported: raw, gzip)");
  }
  const std::size_t sampleBytes = detail::sampleTypeBytes(sampleType);
  if (sampleBytes > 1 && !header.bigEndian) {
    throwVolumeError(path, std::string("missing field 'endian' (required for ") + detail::sampleTypeName(sampleType) +
                               " data)");
  }
  const bool bigEndian = header.bigEndian.value_or(false);
  if (header.byteSkip == -1 && gzip) throwVolumeError(path, "'byte skip: -1' is only allowed with raw encoding");

  // Spacing per axis: the length of the space direction, else the spacing, else 1; scaled to millimetres.
  Vec3f spacing{1.f, 1.f, 1.f};
  float* spacingOut[3] = {&spacing.x, &spacing.y, &spacing.z};
  if (!header.spacings.empty() && header.spacings.size() != header.sizes.size()) {
    throwVolumeError(path, "'spacings' must have one entry per axis");
  }
  if (!header.directionLengths.empty() && header.directionLengths.size() != header.sizes.size()) {
    throwVolumeError(path, "'space directions' must have one entry per axis");
  }
  for (std::size_t i = 0; i < 3; ++i) {
    const std::size_t axis = firstAxis + i;
    double value = 1.0;
    if (!header.directionLengths.empty() && !std::isnan(header.directionLengths[axis])) {
      value = header.directionLengths[axis];
    } else if (!header.spacings.empty() && !std::isnan(header.spacings[axis])) {
      value = std::fabs(header.spacings[axis]);
    }
    if (i < header.unitScales.size()) value *= header.unitScales[i];
    if (!(value > 0.0) || !std::isfinite(value) || value > 1e6) {
      throwVolumeError(path, "spacing " + std::to_string(value) + " on axis " + std::to_string(axis) +
                                 " is not a positive, finite length");
    }
    *spacingOut[i] = static_cast<float>(value);
  }

  // The data sources and how many samples each holds.
  const std::uint64_t totalSamples = static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y) *
                                     static_cast<std::uint64_t>(dims.z);
  std::vector<DataSource> sources;
  const auto addDetached = [&](const std::string& name) {
    if (!detail::isContainedRelativePath(std::filesystem::path(name))) {
      throwVolumeError(path, "data file '" + name + "' escapes the header's folder (absolute path or '..')");
    }
    sources.push_back({name, false});
  };
  const DataFileSpec& data = header.data;
  switch (data.form) {
    case DataFileSpec::Form::kAttached: sources.push_back({std::string(), true}); break;
    case DataFileSpec::Form::kSingle: addDetached(data.single); break;
    case DataFileSpec::Form::kList:
      if (data.list.empty()) throwVolumeError(path, "'data file: LIST' is not followed by any file name");
      if (static_cast<std::int64_t>(data.list.size()) > kMaxDataFiles) throwVolumeError(path, "too many data files");
      for (const auto& name : data.list) addDetached(name);
      break;
    case DataFileSpec::Form::kPattern: {
      if (data.step == 0) throwVolumeError(path, "'data file' pattern has step 0");
      const bool forward = data.step > 0;
      if (forward ? data.last < data.first : data.last > data.first) {
        throwVolumeError(path, "'data file' pattern range is empty");
      }
      // Unsigned arithmetic: the span between two int64 values can exceed the int64 range.
      const std::uint64_t span = forward ? static_cast<std::uint64_t>(data.last) - static_cast<std::uint64_t>(data.first)
                                         : static_cast<std::uint64_t>(data.first) - static_cast<std::uint64_t>(data.last);
      const std::uint64_t stride = forward ? static_cast<std::uint64_t>(data.step)
                                           : 0 - static_cast<std::uint64_t>(data.step);
      if (span / stride >= static_cast<std::uint64_t>(kMaxDataFiles) || span / stride >= totalSamples) {
        throwVolumeError(path, "'data file' pattern names more files than the volume has slices");
      }
      const std::uint64_t count = span / stride + 1;
      for (std::uint64_t k = 0; k < count; ++k) {
        const auto index = static_cast<std::int64_t>(static_cast<std::uint64_t>(data.first) +
                                                     k * static_cast<std::uint64_t>(data.step));
        addDetached(expandPattern(path, data.pattern, index));
      }
      break;
    }
  }
  const std::uint64_t fileCount = sources.size();
  std::uint64_t perFile = totalSamples;
  if (data.subdim) {
    if (*data.subdim < 1 || *data.subdim > dimension) throwVolumeError(path, "'data file' sub-dimension is out of range");
    perFile = 1;
    for (std::int64_t axis = 0; axis < *data.subdim; ++axis) perFile *= static_cast<std::uint64_t>(header.sizes[static_cast<std::size_t>(axis)]);
  } else if (fileCount > 1) {
    perFile = totalSamples / fileCount;
  }
  if (perFile * fileCount != totalSamples) {
    throwVolumeError(path, std::to_string(fileCount) + " data files of " + std::to_string(perFile) +
                               " samples each do not make up the " + std::to_string(totalSamples) +
                               " samples the sizes call for");
  }
  const std::uint64_t perFileBytes = perFile * sampleBytes;
  const std::uint64_t byteSkip = header.byteSkip > 0 ? static_cast<std::uint64_t>(header.byteSkip) : 0;
  const std::uint64_t lineSkip = static_cast<std::uint64_t>(header.lineSkip);

  const auto open = [&](const DataSource& source) {
    return source.attached ? std::move(headerFile) : detail::openCompanion(path, source.name, options, "data file");
  };
  // Every data file is opened and sized before the volume is allocated: a file that cannot hold what the header
  // declares (raw data too short, gzip data that would have to expand beyond the ratio) costs nothing.
  for (const auto& source : sources) {
    if (source.attached) {
      // The header's own file stays open for the data.
      const std::uint64_t size = headerFile.size();
      const std::uint64_t start = header.dataOffset;
      const std::uint64_t available = size >= start ? size - start : 0;
      if (gzip) {
        // Each skipped line takes at least its line end.
        detail::checkExpansion(path, available > lineSkip ? available - lineSkip : 0, byteSkip + perFileBytes,
                               options.maxExpansionRatio);
      } else if (available < lineSkip || available - lineSkip < byteSkip ||
                 available - lineSkip - byteSkip < perFileBytes) {
        throwVolumeError(path, "data is truncated: " + std::to_string(perFileBytes) + " bytes needed after byte " +
                                   std::to_string(start + byteSkip) + ", the file has " + std::to_string(size));
      }
      continue;
    }
    detail::InputFile file = detail::openCompanion(path, source.name, options, "data file");
    const std::uint64_t size = file.size();
    if (gzip) {
      detail::checkExpansion(file.path(), size > lineSkip ? size - lineSkip : 0, byteSkip + perFileBytes,
                             options.maxExpansionRatio);
    } else if (size < lineSkip || size - lineSkip < byteSkip || size - lineSkip - byteSkip < perFileBytes) {
      throwVolumeError(file.path(), "data is truncated: " + std::to_string(perFileBytes) + " bytes needed after byte " +
                                        std::to_string(byteSkip) + ", the file has " + std::to_string(size));
    }
  }

  Volume volume = detail::allocateVolume(path, voxelType, dims, spacing, options);
  for (std::uint64_t k = 0; k < fileCount; ++k) {
    const DataSource& source = sources[k];
    detail::InputFile file = open(source);
    const std::uint64_t size = file.size();
    std::istream& in = file.stream();
    std::uint64_t position = source.attached ? header.dataOffset : 0;
    in.clear();  // the header's read may have stopped at the end of the file
    in.seekg(static_cast<std::streamoff>(position));
    for (std::int64_t line = 0; line < header.lineSkip; ++line) {
      in.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
      if (in.eof() || !in) throwVolumeError(file.path(), "'line skip: " + std::to_string(header.lineSkip) + "' goes past the end of the file");
    }
    position = static_cast<std::uint64_t>(in.tellg());
    const std::uint64_t available = size > position ? size - position : 0;
    if (gzip) {
      detail::GzipByteReader reader(in, file.path(), available, byteSkip + perFileBytes, options.maxExpansionRatio);
      reader.skip(byteSkip);
      detail::readSamplesInto(reader, sampleType, bigEndian, volume, k * perFile, perFile);
      reader.finish();
    } else {
      std::uint64_t skip = byteSkip;
      if (header.byteSkip == -1) {
        // -1: the data are the last bytes of the file, whatever comes before them.
        if (available < perFileBytes) throwVolumeError(file.path(), "data is truncated (byte skip -1)");
        skip = available - perFileBytes;
      }
      detail::FileByteReader reader(in, file.path(), available);
      reader.skip(skip);
      detail::readSamplesInto(reader, sampleType, bigEndian, volume, k * perFile, perFile);
    }
  }

  volume.name = path.stem().string();
  volume.provenance.format = "nrrd";
  volume.provenance.source = path.string();
  volume.provenance.originalType = detail::sampleTypeName(sampleType);
  volume.provenance.metadata = std::move(header.keyValues);
  volume.computeValueRange();
  return volume;
}

}  // namespace unveil

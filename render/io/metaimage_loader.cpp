// MetaImage reader: .mhd headers with a data file beside them and single-file .mha, raw or zlib-compressed.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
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

template <typename T>
std::vector<T> parseNumbers(const std::filesystem::path& path, const std::string& key, std::string_view value) {
  std::vector<T> numbers;
  for (const auto word : splitWords(value)) {
    T number{};
    const auto [end, ec] = std::from_chars(word.data(), word.data() + word.size(), number);
    if (ec != std::errc() || end != word.data() + word.size()) {
      throwVolumeError(path, "'" + key + "' has a bad number '" + std::string(word.substr(0, 40)) + "'");
    }
    numbers.push_back(number);
  }
  return numbers;
}

bool parseBool(const std::filesystem::path& path, const std::string& key, std::string_view value) {
  const std::string v = lowercase(value);
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throwVolumeError(path, "'" + key + "' must be True or False, got '" + std::string(value.substr(0, 40)) + "'");
}

std::optional<SampleType> parseElementType(std::string_view name) {
  static const std::pair<const char*, SampleType> kNames[] = {
      {"MET_CHAR", SampleType::kInt8},     {"MET_UCHAR", SampleType::kUint8},   {"MET_SHORT", SampleType::kInt16},
      {"MET_USHORT", SampleType::kUint16}, {"MET_INT", SampleType::kInt32},     {"MET_UINT", SampleType::kUint32},
      {"MET_LONG", SampleType::kInt32},    {"MET_ULONG", SampleType::kUint32},  {"MET_LONG_LONG", SampleType::kInt64},
      {"MET_ULONG_LONG", SampleType::kUint64}, {"MET_FLOAT", SampleType::kFloat32},
      {"MET_DOUBLE", SampleType::kFloat64},
  };
  for (const auto& [n, type] : kNames) {
    if (name == n) return type;
  }
  return std::nullopt;
}

}  // namespace

Volume loadMetaImage(const std::filesystem::path& path, const LoadOptions& options) {
  detail::InputFile headerFile = detail::openInput(path, options);
  const std::uint64_t fileSize = headerFile.size();
  // "Key = Value" lines up to and including ElementDataFile, which must be the last field. Read in steps, so that
  // the data after a LOCAL header cost no header-sized buffer.
  const std::size_t limit = static_cast<std::size_t>(std::min<std::uint64_t>(fileSize, options.maxHeaderBytes));
  std::string text;
  std::map<std::string, std::string> fields;  // lowercased key -> value
  std::optional<std::uint64_t> dataOffset;
  std::istream& headerStream = headerFile.stream();
  while (!dataOffset && text.size() < limit) {
    const std::size_t old = text.size();
    text.resize(old + std::min<std::size_t>(64 * 1024, limit - old));
    headerStream.read(text.data() + old, static_cast<std::streamsize>(text.size() - old));
    text.resize(old + static_cast<std::size_t>(headerStream.gcount()));
    if (text.size() == old) break;
    fields.clear();
    std::size_t pos = 0;
    int lineNumber = 0;
    while (pos < text.size()) {
      const std::size_t newline = text.find('\n', pos);
      if (newline == std::string::npos && text.size() < fileSize) break;  // the line goes past what was read
      const std::size_t end = newline == std::string::npos ? text.size() : newline;
      const std::string_view line = trim(std::string_view(text).substr(pos, end - pos));
      pos = newline == std::string::npos ? text.size() : newline + 1;
      ++lineNumber;
      if (line.empty() || line.front() == '#') continue;
      const std::size_t eq = line.find('=');
      if (eq == std::string_view::npos) {
        if (lineNumber == 1) throwVolumeError(path, "not a MetaImage header (the first line is not 'Key = Value')");
        throwVolumeError(path, "header line " + std::to_string(lineNumber) + " is not 'Key = Value'");
      }
      const std::string key(trim(line.substr(0, eq)));
      const std::string lower = lowercase(key);
      if (!fields.emplace(lower, std::string(trim(line.substr(eq + 1)))).second) {
        throwVolumeError(path, "field '" + key + "' appears twice");
      }
      if (lower == "elementdatafile") {
        dataOffset = pos;
        break;
      }
    }
  }
  if (!dataOffset) {
    if (text.size() < fileSize) {
      throwVolumeError(path, "no ElementDataFile within the header limit of " + std::to_string(options.maxHeaderBytes) +
                                 " bytes");
    }
    throwVolumeError(path, "the header has no ElementDataFile field");
  }
  const auto field = [&](const char* key) -> const std::string* {
    const auto it = fields.find(key);
    return it == fields.end() ? nullptr : &it->second;
  };
  const auto required = [&](const char* key, const char* name) -> const std::string& {
    const std::string* value = field(key);
    if (!value) throwVolumeError(path, std::string("the header has no ") + name + " field");
    return *value;
  };

  if (const std::string* objectType = field("objecttype"); objectType && lowercase(*objectType) != "image") {
    throwVolumeError(path, "ObjectType '" + *objectType + "' is not Image");
  }
  const auto ndims = parseNumbers<int>(path, "NDims", required("ndims", "NDims"));
  if (ndims.size() != 1 || (ndims[0] != 3 && ndims[0] != 2)) {
    throwVolumeError(path, "NDims must be 3 (or 2 for a single slice)");
  }
  const std::size_t n = static_cast<std::size_t>(ndims[0]);
  const auto sizes = parseNumbers<std::int64_t>(path, "DimSize", required("dimsize", "DimSize"));
  if (sizes.size() != n) throwVolumeError(path, "DimSize must have " + std::to_string(n) + " entries");
  Vec3i dims{1, 1, 1};
  int* d[3] = {&dims.x, &dims.y, &dims.z};
  for (std::size_t axis = 0; axis < n; ++axis) {
    if (sizes[axis] < 1 || sizes[axis] > options.limits.maxDimension) {
      throwVolumeError(path, "DimSize " + std::to_string(sizes[axis]) + " on axis " + std::to_string(axis) +
                                 " is outside [1, " + std::to_string(options.limits.maxDimension) + "]");
    }
    *d[axis] = static_cast<int>(sizes[axis]);
  }
  Vec3f spacing{1.f, 1.f, 1.f};
  const std::string* spacingText = field("elementspacing");
  if (!spacingText) spacingText = field("elementsize");
  if (spacingText) {
    const auto values = parseNumbers<double>(path, "ElementSpacing", *spacingText);
    if (values.size() != n) throwVolumeError(path, "ElementSpacing must have " + std::to_string(n) + " entries");
    float* s[3] = {&spacing.x, &spacing.y, &spacing.z};
    for (std::size_t axis = 0; axis < n; ++axis) {
      if (!(values[axis] > 0.0) || !std::isfinite(values[axis]) || values[axis] > 1e6) {
        throwVolumeError(path, "ElementSpacing must be positive and finite");
      }
      *s[axis] = static_cast<float>(values[axis]);
    }
  }
  const std::string& typeName = required("elementtype", "ElementType");
  const auto type = parseElementType(typeName);
  if (!type) throwVolumeError(path, "unsupported ElementType '" + typeName + "'");
  if (const std::string* channels = field("elementnumberofchannels"); channels && trim(*channels) != "1") {
    throwVolumeError(path, "ElementNumberOfChannels " + *channels + " is not supported (only 1)");
  }
  if (const std::string* binary = field("binarydata"); binary && !parseBool(path, "BinaryData", *binary)) {
    throwVolumeError(path, "ASCII data (BinaryData = False) is not supported");
  }
  bool bigEndian = false;
  if (const std::string* msb = field("binarydatabyteordermsb")) bigEndian = parseBool(path, "BinaryDataByteOrderMSB", *msb);
  else if (const std::string* emsb = field("elementbyteordermsb")) bigEndian = parseBool(path, "ElementByteOrderMSB", *emsb);
  const bool compressed = field("compresseddata") && parseBool(path, "CompressedData", *field("compresseddata"));
  std::int64_t headerSize = 0;
  if (const std::string* hs = field("headersize")) {
    const auto values = parseNumbers<std::int64_t>(path, "HeaderSize", *hs);
    if (values.size() != 1 || values[0] < -1) throwVolumeError(path, "HeaderSize must be -1 or a byte count");
    headerSize = values[0];
  }

  const VoxelType voxelType = detail::voxelTypeFor(*type);
  const std::uint64_t voxels = detail::checkedLoadBytes(path, voxelType, dims, options) / voxelTypeBytes(voxelType);
  const std::uint64_t dataBytes = voxels * detail::sampleTypeBytes(*type);

  // Where the data are.
  const std::string& dataFile = *field("elementdatafile");
  std::uint64_t start = *dataOffset;
  bool local = true;
  if (lowercase(dataFile) != "local") {
    const auto words = splitWords(dataFile);
    if (words.size() != 1 || lowercase(dataFile) == "list" || dataFile.find('%') != std::string::npos) {
      throwVolumeError(path, "ElementDataFile '" + dataFile + "': file lists and patterns are not supported");
    }
    if (!detail::isContainedRelativePath(std::filesystem::path(dataFile))) {
      throwVolumeError(path, "ElementDataFile '" + dataFile + "' must be a file name beside the header");
    }
    local = false;
    start = 0;
  }
  detail::InputFile dataFileInput =
      local ? std::move(headerFile) : detail::openCompanion(path, dataFile, options, "ElementDataFile");
  const std::filesystem::path& dataPath = dataFileInput.path();
  const std::uint64_t dataFileSize = dataFileInput.size();
  if (start > dataFileSize) throwVolumeError(dataPath, "data is truncated: the file ends inside the header");
  std::uint64_t available = dataFileSize - start;

  std::istream& in = dataFileInput.stream();
  in.clear();
  Volume volume;
  if (compressed) {
    std::uint64_t compressedBytes = available;
    if (const std::string* cds = field("compresseddatasize")) {
      const auto values = parseNumbers<std::uint64_t>(path, "CompressedDataSize", *cds);
      if (values.size() != 1 || values[0] == 0) throwVolumeError(path, "CompressedDataSize must be a positive byte count");
      if (values[0] > available) {
        throwVolumeError(dataPath, "data is truncated: CompressedDataSize is " + std::to_string(values[0]) +
                                       " bytes, the file has " + std::to_string(available) + " after the header");
      }
      compressedBytes = values[0];
    }
    in.seekg(static_cast<std::streamoff>(start));
    // Constructing the reader checks the claimed expansion before the volume is allocated.
    detail::GzipByteReader reader(in, dataPath, compressedBytes, dataBytes, options.maxExpansionRatio);
    volume = detail::allocateVolume(path, voxelType, dims, spacing, options);
    detail::readSamplesInto(reader, *type, bigEndian, volume, 0, voxels);
    reader.finish();
  } else {
    std::uint64_t skip = headerSize > 0 ? static_cast<std::uint64_t>(headerSize) : 0;
    if (headerSize == -1) skip = available >= dataBytes ? available - dataBytes : 0;
    if (skip > available || available - skip < dataBytes) {
      throwVolumeError(dataPath, "data is truncated: " + std::to_string(dataBytes) + " bytes needed after byte " +
                                     std::to_string(start + skip) + ", the file has " + std::to_string(dataFileSize));
    }
    if (available - skip > dataBytes && !local) {
      throwVolumeError(dataPath, "the data file has " + std::to_string(available - skip - dataBytes) +
                                     " bytes more than the header describes");
    }
    volume = detail::allocateVolume(path, voxelType, dims, spacing, options);
    in.seekg(static_cast<std::streamoff>(start + skip));
    detail::FileByteReader reader(in, dataPath, dataBytes);
    detail::readSamplesInto(reader, *type, bigEndian, volume, 0, voxels);
  }

  volume.name = path.stem().string();
  volume.provenance.format = "metaimage";
  volume.provenance.source = path.string();
  volume.provenance.originalType = detail::sampleTypeName(*type);
  volume.computeValueRange();
  return volume;
}

}  // namespace unveil

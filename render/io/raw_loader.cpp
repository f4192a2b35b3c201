// Headerless voxel files described by a JSON sidecar (format in render/io/README.md).
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>

#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::SampleType;
using detail::throwVolumeError;

constexpr int kMaxSidecarDepth = 16;

struct RawPaths {
  std::filesystem::path data;
  std::filesystem::path sidecar;
};

bool isRegularFile(const std::filesystem::path& path) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

std::filesystem::path withSuffix(const std::filesystem::path& path, const std::string& suffix) {
  std::filesystem::path out = path;
  out += suffix;
  return out;
}

std::optional<std::filesystem::path> sidecarFor(const std::filesystem::path& data) {
  const std::filesystem::path candidates[] = {withSuffix(data, ".json"),
                                              std::filesystem::path(data).replace_extension(".json")};
  for (const auto& candidate : candidates) {
    if (isRegularFile(candidate)) return candidate;
  }
  return std::nullopt;
}

RawPaths resolvePaths(const std::filesystem::path& path) {
  if (detail::lowercaseExtension(path) == ".json") {
    // name.raw.json describes name.raw; name.json describes name.raw.
    std::filesystem::path stem = path;
    stem.replace_extension();
    std::filesystem::path candidates[2];
    int count = 0;
    if (stem.has_extension()) candidates[count++] = stem;
    candidates[count++] = withSuffix(stem, ".raw");
    for (int i = 0; i < count; ++i) {
      if (isRegularFile(candidates[i])) return {candidates[i], path};
    }
    throwVolumeError(path, "no raw data file beside the sidecar (looked for " + candidates[count - 1].filename().string() +
                               ")");
  }
  if (const auto sidecar = sidecarFor(path)) return {path, *sidecar};
  throwVolumeError(path, "no JSON sidecar beside the raw file (looked for " + withSuffix(path, ".json").filename().string() +
                             " and " + std::filesystem::path(path).replace_extension(".json").filename().string() + ")");
}

// nlohmann-json parses recursively: refuse deep nesting before handing it the text.
void checkNesting(const std::filesystem::path& path, const std::string& text) {
  int depth = 0;
  bool inString = false, escaped = false;
  for (char c : text) {
    if (inString) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        inString = false;
      }
    } else if (c == '"') {
      inString = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxSidecarDepth) {
        throwVolumeError(path, "sidecar JSON is nested deeper than " + std::to_string(kMaxSidecarDepth) + " levels");
      }
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
}

std::optional<std::uint64_t> asUnsigned(const nlohmann::json& value) {
  if (value.is_number_unsigned()) return value.get<std::uint64_t>();
  if (value.is_number_integer()) {
    const auto v = value.get<std::int64_t>();
    if (v >= 0) return static_cast<std::uint64_t>(v);
  }
  return std::nullopt;
}

std::optional<double> asFinite(const nlohmann::json& value) {
  if (!value.is_number()) return std::nullopt;
  const double v = value.get<double>();
  if (!std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<SampleType> parseRawType(const std::string& name) {
  static const std::pair<const char*, SampleType> kNames[] = {
      {"uint8", SampleType::kUint8},     {"int8", SampleType::kInt8},       {"uint16", SampleType::kUint16},
      {"int16", SampleType::kInt16},     {"uint32", SampleType::kUint32},   {"int32", SampleType::kInt32},
      {"float32", SampleType::kFloat32}, {"float64", SampleType::kFloat64},
  };
  for (const auto& [text, type] : kNames) {
    if (name == text) return type;
  }
  return std::nullopt;
}

struct Sidecar {
  Vec3i dims{};
  SampleType type = SampleType::kUint8;
  Vec3f spacing{1.f, 1.f, 1.f};
  bool bigEndian = false;
  std::uint64_t byteOffset = 0;
  std::optional<std::pair<float, float>> valueRange;
};

Sidecar parseSidecar(detail::InputFile& file, const LoadOptions& options) {
  const std::filesystem::path& path = file.path();
  const std::string text = detail::readSmallTextFile(file, options.maxHeaderBytes, "sidecar");
  checkNesting(path, text);
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throwVolumeError(path, std::string("sidecar is not valid JSON: ") + e.what());
  }
  if (!root.is_object()) throwVolumeError(path, "sidecar must be a JSON object");

  Sidecar sidecar;
  bool haveDims = false, haveType = false;
  for (const auto& [key, value] : root.items()) {
    if (key == "dims") {
      if (!value.is_array() || value.size() != 3) throwVolumeError(path, "\"dims\" must be an array of 3 integers");
      int d[3];
      for (std::size_t i = 0; i < 3; ++i) {
        const auto n = asUnsigned(value[i]);
        if (!n || *n < 1) throwVolumeError(path, "\"dims\" must hold positive integers");
        if (*n > static_cast<std::uint64_t>(options.limits.maxDimension)) {
          throwVolumeError(path, "\"dims\" entry " + std::to_string(*n) + " exceeds the limit of " +
                                     std::to_string(options.limits.maxDimension) + " voxels per axis");
        }
        d[i] = static_cast<int>(*n);
      }
      sidecar.dims = {d[0], d[1], d[2]};
      haveDims = true;
    } else if (key == "type") {
      const auto type = value.is_string() ? parseRawType(value.get<std::string>()) : std::nullopt;
      if (!type) {
        throwVolumeError(path, "\"type\" must be one of uint8, int8, uint16, int16, uint32, int32, float32, float64");
      }
      sidecar.type = *type;
      haveType = true;
    } else if (key == "spacing") {
      if (!value.is_array() || value.size() != 3) throwVolumeError(path, "\"spacing\" must be an array of 3 numbers");
      float s[3];
      for (std::size_t i = 0; i < 3; ++i) {
        const auto v = asFinite(value[i]);
        if (!v || !(*v > 0.0) || *v > 1e6) throwVolumeError(path, "\"spacing\" entries must be positive millimetres");
        s[i] = static_cast<float>(*v);
      }
      sidecar.spacing = {s[0], s[1], s[2]};
    } else if (key == "endian") {
      if (value == "little") {
        sidecar.bigEndian = false;
      } else if (value == "big") {
        sidecar.bigEndian = true;
      } else {
        throwVolumeError(path, "\"endian\" must be \"little\" or \"big\"");
      }
    } else if (key == "byteOffset") {
      const auto n = asUnsigned(value);
      if (!n) throwVolumeError(path, "\"byteOffset\" must be a non-negative integer");
      sidecar.byteOffset = *n;
    } else if (key == "valueRange") {
      if (!value.is_array() || value.size() != 2) throwVolumeError(path, "\"valueRange\" must be [min, max]");
      const auto lo = asFinite(value[0]), hi = asFinite(value[1]);
      if (!lo || !hi || !(*hi > *lo) || std::fabs(*lo) > 3e38 || std::fabs(*hi) > 3e38 ||
          !(static_cast<float>(*hi) > static_cast<float>(*lo))) {
        throwVolumeError(path, "\"valueRange\" must be two finite numbers with max > min");
      }
      sidecar.valueRange = std::make_pair(static_cast<float>(*lo), static_cast<float>(*hi));
    } else {
      throwVolumeError(path, "unknown sidecar key \"" + key + "\"");
    }
  }
  if (!haveDims) throwVolumeError(path, "sidecar is missing the required key \"dims\"");
  if (!haveType) throwVolumeError(path, "sidecar is missing the required key \"type\"");
  return sidecar;
}

}  // namespace

Volume loadRawWithSidecar(const std::filesystem::path& path, const LoadOptions& options) {
  const RawPaths paths = resolvePaths(path);
  // The file named is opened as it is; the other one must sit beside it, inside the confinement.
  const bool givenSidecar = paths.sidecar == path;
  detail::InputFile given = detail::openInput(path, options);
  detail::InputFile other = detail::openCompanion(path, (givenSidecar ? paths.data : paths.sidecar).filename().string(),
                                                  options, givenSidecar ? "raw data file" : "sidecar");
  detail::InputFile& sidecarFile = givenSidecar ? given : other;
  detail::InputFile& dataFile = givenSidecar ? other : given;
  const Sidecar sidecar = parseSidecar(sidecarFile, options);
  const VoxelType voxelType = detail::voxelTypeFor(sidecar.type);
  detail::checkedLoadBytes(paths.sidecar, voxelType, sidecar.dims, options);

  const std::uint64_t count = static_cast<std::uint64_t>(sidecar.dims.x) * static_cast<std::uint64_t>(sidecar.dims.y) *
                              static_cast<std::uint64_t>(sidecar.dims.z);
  const std::uint64_t dataBytes = count * detail::sampleTypeBytes(sidecar.type);
  const std::uint64_t fileSize = dataFile.size();
  if (sidecar.byteOffset > fileSize || fileSize - sidecar.byteOffset < dataBytes) {
    throwVolumeError(paths.data, "data is truncated: the sidecar calls for " + std::to_string(dataBytes) +
                                     " bytes after offset " + std::to_string(sidecar.byteOffset) + ", the file has " +
                                     std::to_string(fileSize) + " bytes");
  }
  if (fileSize - sidecar.byteOffset > dataBytes) {
    throwVolumeError(paths.data, "data file has " + std::to_string(fileSize - sidecar.byteOffset - dataBytes) +
                                     " trailing bytes beyond the " + std::to_string(dataBytes) +
                                     " the sidecar calls for");
  }

  Volume volume = detail::allocateVolume(paths.sidecar, voxelType, sidecar.dims, sidecar.spacing, options);
  detail::FileByteReader reader(dataFile.stream(), paths.data, fileSize);
  reader.skip(sidecar.byteOffset);
  detail::readSamplesInto(reader, sidecar.type, sidecar.bigEndian, volume, 0, count);

  volume.name = paths.data.stem().string();
  volume.provenance.format = "raw";
  volume.provenance.source = paths.data.string();
  volume.provenance.originalType = detail::sampleTypeName(sidecar.type);
  if (sidecar.valueRange) {
    volume.setValueRange(sidecar.valueRange->first, sidecar.valueRange->second);
  } else {
    volume.computeValueRange();
  }
  return volume;
}

}  // namespace unveil

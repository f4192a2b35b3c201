// REST request bodies (PROTOCOL.md section 4): render, pick and volume loading, parsed strictly.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/limits.h"
#include "protocol/view_description.h"

namespace unveil::protocol {

// Volume ids appear in URLs: 1 to 64 of [A-Za-z0-9._-], not starting with '.'.
inline constexpr std::size_t kMaxVolumeIdLength = 64;
bool isValidVolumeId(std::string_view id);
// A valid id made from a file name (other characters become '-'); "volume" when nothing is left.
std::string volumeIdFromName(std::string_view name);

enum class ImageFormat { kJpeg, kPng };
std::string_view imageFormatName(ImageFormat format);
std::string_view imageFormatContentType(ImageFormat format);

// POST /api/v1/render: a view description plus "volume", "format" and "quality".
struct RenderRequest {
  static constexpr int kDefaultJpegQuality = 85;
  std::string volume;
  ViewDescription view;
  ImageFormat format = ImageFormat::kJpeg;
  int jpegQuality = kDefaultJpegQuality;
  bool operator==(const RenderRequest&) const = default;
};

// POST /api/v1/pick: a view description plus "volume" and "px".
struct PickRequest {
  std::string volume;
  ViewDescription view;
  std::array<double, 2> px{0, 0};
  bool operator==(const PickRequest&) const = default;
};

// POST /api/v1/volumes with a JSON body: a file inside the server's data directory.
struct VolumeLoadRequest {
  std::string path;              // relative to the data directory
  std::optional<std::string> id; // absent: made from the file name
  bool operator==(const VolumeLoadRequest&) const = default;
};
inline constexpr std::size_t kMaxVolumePathBytes = 4096;

// Each throws ProtocolError naming the field.
RenderRequest parseRenderRequest(const nlohmann::json& json, const ProtocolLimits& limits);
PickRequest parsePickRequest(const nlohmann::json& json, const ProtocolLimits& limits);
VolumeLoadRequest parseVolumeLoadRequest(const nlohmann::json& json, const ProtocolLimits& limits);

nlohmann::json toJson(const RenderRequest& request);
nlohmann::json toJson(const PickRequest& request);

}  // namespace unveil::protocol

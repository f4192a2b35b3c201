// Size and range limits applied to everything that arrives over the wire, with their defaults.
#pragma once

#include <cstddef>

namespace unveil::protocol {

// The lens path is a handful of waypoints chosen by hand; more would only be a way to make the renderer work harder.
inline constexpr std::size_t kMaxLensWaypoints = 8;

// One value per deployment, passed to every parser so that a server can tighten or loosen them in one place.
struct ProtocolLimits {
  static constexpr int kDefaultMaxJsonDepth = 64;
  static constexpr std::size_t kDefaultMaxCommandBytes = 64 * 1024;
  static constexpr std::size_t kDefaultMaxRestBodyBytes = 1024 * 1024;
  static constexpr int kDefaultMinImageSize = 16;
  static constexpr int kDefaultMaxImageWidth = 7680;
  static constexpr int kDefaultMaxImageHeight = 4320;
  static constexpr std::size_t kDefaultMaxTransferFunctionPoints = 256;
  // World coordinates are millimetres; a kilometre-scale bound keeps products of coordinates far from overflow and
  // keeps them meaningful once the renderer converts them to float.
  static constexpr double kDefaultMaxWorldCoordinate = 1e9;
  // Pixel coordinates may lie outside the image, but not so far that float arithmetic on them loses all precision.
  static constexpr double kDefaultMaxScreenCoordinate = 1e6;

  // Nesting depth of arrays and objects; the outermost value counts as depth 1.
  int maxJsonDepth = kDefaultMaxJsonDepth;
  // One WebSocket session message.
  std::size_t maxCommandBytes = kDefaultMaxCommandBytes;
  // One REST request body (and a view description file read by the CLI).
  std::size_t maxRestBodyBytes = kDefaultMaxRestBodyBytes;
  int minImageWidth = kDefaultMinImageSize;
  int minImageHeight = kDefaultMinImageSize;
  int maxImageWidth = kDefaultMaxImageWidth;
  int maxImageHeight = kDefaultMaxImageHeight;
  std::size_t maxTransferFunctionPoints = kDefaultMaxTransferFunctionPoints;
  double maxWorldCoordinate = kDefaultMaxWorldCoordinate;
  double maxScreenCoordinate = kDefaultMaxScreenCoordinate;
};

}  // namespace unveil::protocol

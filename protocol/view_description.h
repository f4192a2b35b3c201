// The view description: everything needed to render one frame, as the CLI, REST and sessions exchange it.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace unveil::protocol {

using Vec3 = std::array<double, 3>;

struct CameraDescription {
  Vec3 eye{0, 0, 0};
  Vec3 center{0, 0, 0};
  Vec3 up{0, 0, 1};
  double fovYDegrees = 40.0;  // (0, 170)

  bool operator==(const CameraDescription&) const = default;
};

struct ControlPoint {
  double value = 0.0;                  // normalised volume value in [0, 1]
  std::array<double, 4> rgba{0, 0, 0, 0};  // each in [0, 1]; alpha is opacity per voxel-length step

  bool operator==(const ControlPoint&) const = default;
};

// Either a named preset or explicit control points (sorted by value on parse).
struct TransferFunctionDescription {
  std::string preset;  // "baggage", "ct-bone", "grayscale"; empty when points are given
  std::vector<ControlPoint> points;

  bool operator==(const TransferFunctionDescription&) const = default;
};

struct ShadingDescription {
  bool enabled = true;
  double ambient = 0.25;
  double diffuse = 0.7;
  double specular = 0.3;
  double shininess = 32.0;

  bool operator==(const ShadingDescription&) const = default;
};

// A number, or "auto" (resolved by the renderer).
struct AutoOr {
  bool isAuto = true;
  double value = 0.0;

  // The value of an "auto" setting is not part of it (the wire form has none), so it must not break equality.
  bool operator==(const AutoOr& other) const {
    return isAuto == other.isAuto && (isAuto || value == other.value);
  }
};

// A lens's centre line as the user gives it: "auto" (a session chooses it: straight while free, else through the
// gap kept when the lens opened, else searched) or the user's own waypoints, [] being the straight axis.
struct LensPathChoice {
  bool isAuto = true;
  std::vector<Vec3> waypoints;  // empty when isAuto; at most kMaxLensWaypoints

  bool operator==(const LensPathChoice&) const = default;
};

struct LensDescription {
  std::array<double, 2> centerPx{0, 0};
  double radiusPx = 120.0;
  std::optional<Vec3> target;  // absent: picked at centerPx
  double attraction = 1.0;     // [0, 1]
  AutoOr fovDegrees{false, 120.0};
  double yawDegrees = 0.0;     // [-180, 180]
  double pitchDegrees = 0.0;   // [-89, 89]
  AutoOr standoff{true, 0.0};  // millimetres when not auto
  std::string falloff = "smooth";  // "smooth" | "quadratic"
  double innerRadius = 0.8;    // [0, 1), smooth falloff only
  double progress = 1.0;       // [0, 1]
  LensPathChoice path;         // "auto" or waypoints
  std::optional<TransferFunctionDescription> focusTransferFunction;
  std::optional<ShadingDescription> focusShading;

  bool operator==(const LensDescription&) const = default;
};

struct ViewDescription {
  int width = 800;
  int height = 600;
  CameraDescription camera;
  TransferFunctionDescription transferFunction{"baggage", {}};
  ShadingDescription shading;
  double stepVoxels = 0.5;  // sample distance in voxels of the smallest spacing
  std::array<double, 3> background{0, 0, 0};
  std::optional<LensDescription> lens;

  bool operator==(const ViewDescription&) const = default;
};

}  // namespace unveil::protocol

// The JSON form of the view description (PROTOCOL.md, "View description"): strict parsing and its inverse.
#pragma once

#include <array>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/limits.h"
#include "protocol/view_description.h"

namespace unveil::protocol {

inline constexpr std::array<std::string_view, 3> kTransferFunctionPresets{"baggage", "ct-bone", "grayscale"};
inline constexpr std::array<std::string_view, 2> kLensFalloffs{"smooth", "quadratic"};

// Each parser validates everything it reads and throws ProtocolError (unknown_field, missing_field, wrong_type,
// out_of_range, invalid_field) naming the JSON path of the offending value. path is where the value sits in the
// enclosing message, so that nested uses (lens.focusShading) report full paths.
ViewDescription parseViewDescription(const nlohmann::json& json, const ProtocolLimits& limits);
CameraDescription parseCameraDescription(const nlohmann::json& json, const ProtocolLimits& limits,
                                         const std::string& path = "camera");
TransferFunctionDescription parseTransferFunctionDescription(const nlohmann::json& json,
                                                             const ProtocolLimits& limits,
                                                             const std::string& path = "transferFunction");
ShadingDescription parseShadingDescription(const nlohmann::json& json, const ProtocolLimits& limits,
                                           const std::string& path = "shading");
// "auto" or an array of at most kMaxLensWaypoints waypoints (lens.path, and the lens.path command's waypoints).
LensPathChoice parseLensPathChoice(const nlohmann::json& json, const ProtocolLimits& limits, const std::string& path);
LensDescription parseLensDescription(const nlohmann::json& json, const ProtocolLimits& limits,
                                     const std::string& path = "lens");

// The explicit form: every field written, optional parts only when present. For any v that the parsers accept,
// parse(toJson(v)) == v.
nlohmann::json toJson(const ViewDescription& view);
nlohmann::json toJson(const CameraDescription& camera);
nlohmann::json toJson(const TransferFunctionDescription& transferFunction);
nlohmann::json toJson(const ShadingDescription& shading);
nlohmann::json toJson(const LensDescription& lens);
nlohmann::json toJson(const LensPathChoice& path);

}  // namespace unveil::protocol

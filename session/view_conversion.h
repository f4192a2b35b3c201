// The one place where the wire's descriptions (protocol/) become the renderer's settings (render/) and back.
#pragma once

#include <nlohmann/json.hpp>

#include "protocol/rest_messages.h"
#include "protocol/session_messages.h"
#include "protocol/view_description.h"
#include <optional>

#include "render/image/image.h"
#include "render/lens/lens_path.h"
#include "render/tip/luggage_look.h"
#include "render/view/render_view.h"
#include "render/volume/volume.h"
#include "session/volume_registry.h"

namespace unveil::session {

TransferFunction toRender(const protocol::TransferFunctionDescription& tf);
ShadingParams toRender(const protocol::ShadingDescription& shading);
CameraSettings toRender(const protocol::CameraDescription& camera);
LensSettings toRender(const protocol::LensDescription& lens);
RenderView toRender(const protocol::ViewDescription& view);
ImageFormat toRender(protocol::ImageFormat format);

protocol::TransferFunctionDescription toProtocol(const TransferFunction& tf);
protocol::ShadingDescription toProtocol(const ShadingParams& shading);
protocol::CameraDescription toProtocol(const CameraSettings& camera);
protocol::LensDescription toProtocol(const LensSettings& lens);
// The path a session's lens uses, as its state reports it.
protocol::LensPathState toProtocol(LensPathKind kind, const std::vector<Vec3f>& waypoints);
// The lens is converted too when the view has one.
protocol::ViewDescription toProtocol(const RenderView& view);
// A renderer's view as the wire writes it (the view of a still frame's audit record): converted by toProtocol,
// written by protocol/view_json.h.
nlohmann::json viewJson(const RenderView& view);

// The wire's doubles as the renderer's floats.
inline float toRender(double v) { return static_cast<float>(v); }
Vec3f toRender(const protocol::Vec3& v);
protocol::Vec3 toProtocol(Vec3f v);

// The view a volume opens with. The demo bag: its own camera and the baggage preset. A scan with a material
// calibration (render/tip/luggage_look.h): the luggage palette at its materials. Any other: the ct-bone preset.
// The camera of every volume but the demo frames `framedBox` from above and in front (framingCamera).
RenderView defaultView(const Volume& volume, int width, int height, const std::optional<LuggageLook>& luggage,
                       const BoxMm& framedBox);
// The same from a volume alone: its provenance's calibration, and its whole box framed.
RenderView defaultView(const Volume& volume, int width, int height);
// The same from a registered volume: the palette and the box of what it holds, derived at registration.
RenderView defaultView(const VolumeRecord& record, int width, int height);

}  // namespace unveil::session

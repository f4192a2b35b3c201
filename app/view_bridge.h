// Converts between the wire's view description (protocol/) and the renderer's RenderView (render/).
#pragma once

#include "protocol/view_description.h"
#include "render/frame.h"
#include "render/view/render_view.h"

namespace unveil {

TransferFunction toRender(const protocol::TransferFunctionDescription& tf);
ShadingParams toRender(const protocol::ShadingDescription& shading);
LensSettings toRender(const protocol::LensDescription& lens);
RenderView toRender(const protocol::ViewDescription& view);

protocol::LensDescription toProtocol(const LensSettings& lens);
protocol::CameraDescription toProtocol(const CameraSettings& camera);

// A view description that frames the whole volume (the demo bag gets its own default camera).
protocol::ViewDescription defaultViewDescription(const Volume& volume, int width, int height);

}  // namespace unveil

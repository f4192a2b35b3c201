// The frame pipeline: preparation, the backend's render and encode, and the session frame header.
#include "session/frame_pipeline.h"

#include <chrono>
#include <cstring>
#include <string>

#include "protocol/session_messages.h"
#include "render/frame.h"
#include "render/work_estimate.h"
#include "session/access.h"

namespace unveil::session {

namespace {

// Applies `budget` to a frame about to be rendered: refused (FrameWorkError) when its work bound exceeds
// maxSamples, else `control` stops it at the deadline. The quick bound settles most frames without the pass over
// the rows.
void applyBudget(const PreparedFrame& frame, const LoadedVolume& volume, const FrameBudget& budget,
                 RenderControl& control) {
  if (budget.maxSamples != 0 && quickSampleBound(frame, volume.volume) > budget.maxSamples) {
    const std::uint64_t samples = estimateRenderWork(frame, volume.volume).samples;
    if (samples > budget.maxSamples) {
      throw FrameWorkError("the frame would take up to " + std::to_string(samples) + " samples, more than the " +
                           std::to_string(budget.maxSamples) + " a frame may take: make the view smaller, or the step larger");
    }
  }
  if (budget.deadline.count() > 0) control.deadline = std::chrono::steady_clock::now() + budget.deadline;
}

}  // namespace

EncodedImage renderFrame(FrameTools& tools, const LoadedVolume& volume, const RenderView& view, ImageFormat format,
                         int jpegQuality, const FrameBudget& budget) {
  const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
  RenderControl control;
  applyBudget(frame, volume, budget, control);
  JpegSettings settings;
  settings.quality = jpegQuality;
  return renderEncoded(tools.backend, volume, frame, format, settings, tools.jpeg, tools.scratch, control);
}

std::string pixelsSha256(const ImageRgba8& image) {
  return sha256Hex(std::string_view(reinterpret_cast<const char*>(image.pixels.data()), image.pixels.size()));
}

SessionFrame renderSessionFrame(FrameTools& tools, const FramePlan& plan, const FrameBudget& budget) {
  EncodedImage image;
  std::string pixelSha256;
  if (plan.hashPixels) {
    const LoadedVolume& volume = plan.volume->loaded;
    const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, plan.view);
    RenderControl control;
    applyBudget(frame, volume, budget, control);
    const RenderStats stats = tools.backend.render(volume, frame, tools.scratch, control);
    pixelSha256 = pixelsSha256(tools.scratch);
    JpegSettings settings;
    settings.quality = plan.jpegQuality;
    image = encodeOnHost(tools.scratch, ImageFormat::kJpeg, settings, tools.jpeg, stats);
  } else {
    image = renderFrame(tools, plan.volume->loaded, plan.view, ImageFormat::kJpeg, plan.jpegQuality, budget);
  }
  protocol::FrameHeader header;
  header.flags = plan.flags;
  header.frameId = plan.frameId;
  header.lastCommandId = plan.lastCommandId;
  header.imageWidth = static_cast<std::uint16_t>(image.width);
  header.imageHeight = static_cast<std::uint16_t>(image.height);
  header.viewWidth = static_cast<std::uint16_t>(plan.viewWidth);
  header.viewHeight = static_cast<std::uint16_t>(plan.viewHeight);
  header.renderMs = static_cast<float>(image.stats.renderMs);
  header.encodeMs = static_cast<float>(image.encodeMs);
  header.jpegQuality = static_cast<std::uint16_t>(plan.jpegQuality);
  header.payloadBytes = static_cast<std::uint32_t>(image.bytes.size());
  const auto headerBytes = protocol::encodeFrameHeader(header);
  auto message = std::make_shared<std::vector<std::uint8_t>>(headerBytes.size() + image.bytes.size());
  std::memcpy(message->data(), headerBytes.data(), headerBytes.size());
  if (!image.bytes.empty()) std::memcpy(message->data() + headerBytes.size(), image.bytes.data(), image.bytes.size());
  return SessionFrame{std::move(message), image.stats.renderMs, image.encodeMs, std::move(pixelSha256)};
}

}  // namespace unveil::session

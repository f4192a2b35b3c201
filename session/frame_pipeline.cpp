// The frame pipeline: preparation, the work budget, the backend's render (whole or in bands) and encode, and the
// session frame header.
#include "session/frame_pipeline.h"

#include <chrono>
#include <cstring>
#include <optional>
#include <string>

#include "protocol/session_messages.h"
#include "render/frame.h"
#include "render/work_estimate.h"
#include "session/access.h"

namespace unveil::session {

namespace {

// Refuses (FrameWorkError) a frame whose work bound exceeds the budget's maxSamples. The quick bound settles most
// frames without the pass over the rows.
void checkWork(const PreparedFrame& frame, const LoadedVolume& volume, const FrameBudget& budget) {
  if (budget.maxSamples == 0 || quickSampleBound(frame, volume.volume) <= budget.maxSamples) return;
  const std::uint64_t samples = estimateRenderWork(frame, volume.volume).samples;
  if (samples > budget.maxSamples) throw FrameWorkError(samples, budget.maxSamples);
}

}  // namespace

FrameWorkError::FrameWorkError(std::uint64_t samples, std::uint64_t maxSamples)
    : std::runtime_error("the frame would take up to " + std::to_string(samples) + " samples, more than the " +
                         std::to_string(maxSamples) + " a frame may take: make the view smaller, or the step larger"),
      samples_(samples),
      maxSamples_(maxSamples) {}

RenderedFrame renderFrame(FrameSteps& steps, const LoadedVolume& volume, const RenderView& view,
                          const FrameOptions& options, RenderControl& control) {
  if (options.budget.deadline.count() > 0) control.deadline = std::chrono::steady_clock::now() + options.budget.deadline;
  PreparedFrame frame;
  std::vector<RowBand> bands;
  steps.checkpoint();
  steps.run([&](FrameTools&) {
    frame = prepareFrame(volume.volume, &volume.ranges, view);
    frame.waitsForTables = options.waitsForTables;
    checkWork(frame, volume, options.budget);
    if (options.bandSamples != 0) bands = splitRowsByWork(frame, volume.volume, RowBand{}, options.bandSamples);
  });
  JpegSettings settings;
  settings.quality = options.jpegQuality;
  RenderedFrame out;
  if (bands.size() <= 1) {
    steps.checkpoint();
    steps.run([&](FrameTools& tools) {
      if (!options.hashPixels) {
        out.image = renderEncoded(tools.backend, volume, frame, options.format, settings, tools.jpeg, tools.scratch,
                                  control);
        return;
      }
      const RenderStats stats = tools.backend.render(volume, frame, tools.scratch, control);
      out.pixelSha256 = pixelsSha256(tools.scratch);
      out.image = encodeOnHost(tools.scratch, options.format, settings, tools.jpeg, stats);
    });
    return out;
  }
  // The bands land in an image of the frame's own; the worker's scratch may serve other frames between them.
  ImageRgba8 pixels(frame.params.camera.width, frame.params.camera.height);
  RenderStats stats;
  for (const RowBand& band : bands) {
    steps.checkpoint();
    steps.run([&](FrameTools& tools) { stats += tools.backend.renderRows(volume, frame, band, pixels, control); });
    steps.bandRendered();
  }
  steps.checkpoint();
  if (options.hashPixels) out.pixelSha256 = pixelsSha256(pixels);
  JpegEncoder encoder;
  out.image = encodeOnHost(pixels, options.format, settings, encoder, stats);
  return out;
}

EncodedImage renderFrame(FrameTools& tools, const LoadedVolume& volume, const RenderView& view, ImageFormat format,
                         int jpegQuality, const FrameBudget& budget) {
  FrameSteps steps(&tools);
  FrameOptions options;
  options.format = format;
  options.jpegQuality = jpegQuality;
  options.budget = budget;
  RenderControl control;
  return renderFrame(steps, volume, view, options, control).image;
}

std::string pixelsSha256(const ImageRgba8& image) {
  return sha256Hex(std::string_view(reinterpret_cast<const char*>(image.pixels.data()), image.pixels.size()));
}

SessionFrame renderSessionFrame(FrameTools& tools, const FramePlan& plan, const FrameBudget& budget) {
  FrameSteps steps(&tools);
  FrameOptions options;
  options.format = ImageFormat::kJpeg;
  options.jpegQuality = plan.jpegQuality;
  options.budget = budget;
  options.hashPixels = plan.hashPixels;
  options.waitsForTables = plan.waitsForTables;
  RenderControl control;
  RenderedFrame frame = renderFrame(steps, plan.volume->loaded, plan.view, options, control);
  const EncodedImage& image = frame.image;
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
  return SessionFrame{std::move(message), image.stats.renderMs, image.encodeMs, std::move(frame.pixelSha256)};
}

}  // namespace unveil::session

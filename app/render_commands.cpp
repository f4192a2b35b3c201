// `unveil render` and `unveil pick`: one frame, or one double-click, from a view description file.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/volume_source.h"
#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"
#include "render/backend.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "session/frame_pipeline.h"
#include "session/lens_select.h"
#include "session/view_conversion.h"

namespace unveil {

namespace {

constexpr const char* kRenderHelp = R"(usage: unveil render --volume SOURCE [--view VIEW.json] --out OUT.{png,jpg} [options]

Renders one frame of a volume and writes it as PNG or JPEG.

  --volume SOURCE   "demo" (the built-in bag, 256^3), "demo:SIZE", or a volume file:
                    .nrrd/.nhdr, .raw with a .json sidecar, .vdb (first float grid)
  --view FILE       view description (JSON, see protocol/PROTOCOL.md); "-" reads stdin.
                    Without it, a default view of the volume at 800x600.
  --out FILE        output image; the extension chooses PNG or JPEG
  --quality N       JPEG quality 1..100 (default 85)
  --backend B       auto (CUDA when a device is present), cpu or cuda (default auto)
  --gpu N           the CUDA device to use (default 0)
  --threads N       CPU threads (default: all)
  --no-skip         turn empty-space skipping off (the image must not change)
  --stats           print render statistics as JSON on stdout

The view description:
  {"width": 800, "height": 600,
   "camera": {"eye": [x, y, z], "center": [x, y, z], "up": [0, 0, 1], "fovYDegrees": 40},
   "transferFunction": {"preset": "baggage" | "ct-bone" | "grayscale"}
                       or {"points": [{"value": 0.4, "rgba": [1, 1, 1, 0.8]}, ...]},
   "shading": {"enabled": true, "ambient": 0.25, "diffuse": 0.7, "specular": 0.3, "shininess": 32},
   "stepVoxels": 0.5, "background": [0, 0, 0],
   "lens": {"centerPx": [400, 300], "radiusPx": 150, "target": [x, y, z],
            "attraction": 1.0, "fovDegrees": 120 | "auto", "yawDegrees": 0, "pitchDegrees": 0,
            "standoff": "auto" | MM, "falloff": "smooth" | "quadratic", "innerRadius": 0.8,
            "progress": 1.0, "path": [[x, y, z], ...],
            "focusTransferFunction": {...}, "focusShading": {...}}}
World coordinates are millimetres; the volume's box is [0, dims * spacing]. Without "target" the lens
picks it at centerPx. Unknown keys and out-of-range values are errors that name the field.
)";

constexpr const char* kPickHelp = R"(usage: unveil pick --volume SOURCE [--view VIEW.json] --px X Y

Prints, as JSON, what a double-click at pixel (X, Y) selects, through the view's lens if it has one:
  {"hit": true, "point": [x, y, z], "lens": {...}}  the lens that would open there, every automatic
                                                     value (target, standoff, fovDegrees) resolved
  {"hit": false}
)";

std::string readText(const std::string& path, std::size_t maxBytes) {
  std::ostringstream text;
  if (path == "-") {
    text << std::cin.rdbuf();
  } else {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw UsageError("cannot open view file '" + path + "'");
    text << in.rdbuf();
  }
  std::string s = text.str();
  if (s.size() > maxBytes) throw UsageError("view file '" + path + "' exceeds " + std::to_string(maxBytes) + " bytes");
  return s;
}

RenderView loadView(const CliArgs& args, const Volume& volume) {
  const auto path = args.get("--view");
  if (!path) return session::defaultView(volume, 800, 600);
  const protocol::ProtocolLimits limits;
  try {
    return session::toRender(protocol::parseViewDescription(
        protocol::parseJsonLimited(readText(*path, limits.maxRestBodyBytes), limits), limits));
  } catch (const protocol::ProtocolError& e) {
    throw UsageError(*path + ": " + (e.field().empty() ? "" : e.field() + ": ") + e.what());
  }
}

bool wantsHelp(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") return true;
  }
  return false;
}

template <typename Fn>
int guarded(const char* help, Fn&& fn) {
  try {
    return fn();
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), help);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace

int runRenderCommand(int argc, char** argv) {
  if (wantsHelp(argc, argv)) {
    std::fputs(kRenderHelp, stdout);
    return 0;
  }
  return guarded(kRenderHelp, [&] {
    const CliArgs args(argc, argv, 2,
                       {{"--volume", 1}, {"--view", 1}, {"--out", 1}, {"--quality", 1}, {"--threads", 1},
                        {"--backend", 1}, {"--gpu", 1}},
                       {"--no-skip", "--stats"});
    const std::string out = args.require("--out");
    JpegSettings jpeg;
    jpeg.quality = args.getInt("--quality", JpegSettings::kDefaultQuality, 1, 100);
    const int threads = args.getInt("--threads", 0, 0, 1024);
    const std::string backendName = args.get("--backend").value_or("auto");
    if (backendName != "auto" && backendName != "cpu" && backendName != "cuda") {
      throw UsageError("--backend must be auto, cpu or cuda");
    }
    const int gpu = args.getInt("--gpu", 0, 0, 63);
    const LoadedVolume volume("volume", openVolumeSource(args.require("--volume")));
    RenderView view = loadView(args, volume.volume);
    view.emptySpaceSkipping = !args.has("--no-skip");
    // The lens is resolved once, here, so that --stats can report its values and the time it took.
    const auto prepStart = std::chrono::steady_clock::now();
    if (view.lens) view.lens = resolveLens(volume.volume, view).settings;
    const double prepareMs =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - prepStart).count();
    const bool useCuda = backendName == "cuda" || (backendName == "auto" && cudaBackendAvailable());
    const std::unique_ptr<RenderBackend> backend = useCuda ? makeCudaBackend(gpu) : makeCpuBackend(threads);
    JpegEncoder encoder;
    ImageRgba8 scratch;
    session::FrameTools tools{*backend, encoder, scratch};
    const EncodedImage image = session::renderFrame(tools, volume, view, imageFormatForPath(out), jpeg.quality);
    writeFileBytes(out, image.bytes);
    if (args.has("--stats")) {
      nlohmann::json j{{"width", image.width},      {"height", image.height},         {"backend", backend->name()},
                       {"prepareMs", prepareMs},     {"renderMs", image.stats.renderMs}, {"samples", image.stats.samples},
                       {"gradients", image.stats.gradients}};
      if (view.lens) j["lens"] = protocol::toJson(session::toProtocol(*view.lens));
      std::printf("%s\n", j.dump().c_str());
    }
    return 0;
  });
}

int runPickCommand(int argc, char** argv) {
  if (wantsHelp(argc, argv)) {
    std::fputs(kPickHelp, stdout);
    return 0;
  }
  return guarded(kPickHelp, [&] {
    const CliArgs args(argc, argv, 2, {{"--volume", 1}, {"--view", 1}, {"--px", 2}}, {});
    if (!args.has("--px")) throw UsageError("missing required option --px X Y");
    const Vec2f px{static_cast<float>(args.toDouble("--px", args.all("--px")[0])),
                   static_cast<float>(args.toDouble("--px", args.all("--px")[1]))};
    const Volume volume = openVolumeSource(args.require("--volume"));
    const RenderView view = loadView(args, volume);
    const session::LensSelection selection =
        session::selectLens(volume, nullptr, view, px, view.lens ? *view.lens : LensSettings{});
    nlohmann::json j{{"hit", selection.hit}};
    if (selection.hit) {
      j["point"] = session::toProtocol(selection.point);
      j["lens"] = protocol::toJson(session::toProtocol(selection.lens->settings));
    }
    std::printf("%s\n", j.dump().c_str());
    return 0;
  });
}

}  // namespace unveil

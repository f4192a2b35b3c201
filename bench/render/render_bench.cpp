// Renderer benchmark: median frame time, fps, samples/s and CPU time per variant (lens, shading, skipping) and, on
// CUDA, per launch shape of the kernel, one JSON line each, plus the card's trilinear fetch ceiling on CUDA.
// Variants are compared as ratios within one run.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/volume_source.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"
#include "render/volume/huge_pages.h"
#include "render/backend.h"
#include "render/cuda/cuda_launch_shape.h"
#include "render/demo/demo_bag.h"
#include "session/view_conversion.h"
#if defined(UNVEIL_HAVE_CUDA)
#include "render/cuda/cuda_benchmarks.h"
#endif

using namespace unveil;

namespace {

struct Options {
  std::string backend = "cpu";
  std::string volume = "demo:256";
  std::vector<std::pair<int, int>> sizes{{1280, 720}};
  int frames = 10;
  int gpu = 0;
  std::string lens = "both";      // off | on | both
  std::string shading = "both";
  std::string skipping = "both";
  std::string gradients;              // central | precomputed; empty: the backend's default
  bool jpeg = false;                  // also time render + JPEG encode + bytes on the host
  int jpegQuality = 85;
  std::string view;                   // a view description file: its camera, transfer function, shading, step
  std::vector<CudaLaunchShape> launchShapes;  // --cuda-launch: each timed in turn; empty: the backend's default
  bool blockTimes = false;                    // --cuda-block-times on: one more frame a line with its blocks' times
  bool waitForTables = true;  // --wait-for-tables off: every frame renders with none of the CPU's tables built
};

// Processor time of every thread of this process so far (user + system), in ms.
double processCpuMs() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const auto us = [](const timeval& t) { return static_cast<double>(t.tv_sec) * 1e6 + static_cast<double>(t.tv_usec); };
  return (us(usage.ru_utime) + us(usage.ru_stime)) * 1e-3;
}

RenderView readView(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open view file '" + path + "'");
  std::ostringstream text;
  text << in.rdbuf();
  const protocol::ProtocolLimits limits;
  return session::toRender(protocol::parseViewDescription(protocol::parseJsonLimited(text.str(), limits), limits));
}

std::vector<bool> choices(const std::string& v) {
  if (v == "on") return {true};
  if (v == "off") return {false};
  return {false, true};
}

// FNV-1a over the frame's bytes, in hex: two builds' images compared without keeping them.
std::string imageDigest(const ImageRgba8& image) {
  std::uint64_t h = 14695981039346656037ull;
  for (const std::uint8_t b : image.pixels) h = (h ^ b) * 1099511628211ull;
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(h));
  return text;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

constexpr const char* kUsage = R"(usage: unveil_render_bench [--backend cpu|cuda] [--gpu N] [--volume demo:256|FILE]
       [--sizes 1280x720,1920x1080] [--frames N] [--lens on|off|both] [--shading on|off|both]
       [--skipping on|off|both] [--gradients central|precomputed] [--jpeg on|off] [--jpeg-quality Q]
       [--view VIEW.json] [--cuda-launch 16x8:6,8x8:8,32x4:6:tile,16x8:6:cells,...] [--huge-pages on|off] [--wait-for-tables on|off]
Prints one JSON line per variant: median ms per frame, fps, samples and fetches per second, and the process's
CPU time (all threads) per timed frame. --view takes the camera, transfer function, shading parameters, step and
background from a view description (as `unveil render --view`); --sizes and --shading still choose size and
shading on or off.
On CUDA, "fractionOfCeiling" is the frame's texture fetches per second (a sample one, a gradient six) over the
trilinear fetch ceiling measured first at 1920x1080, "samplesFractionOfCeiling" its samples per second over it.
--cuda-launch times every variant with each listed launch shape of the render kernel in turn, BXxBY:MINBLOCKS
(block of BX x BY threads, __launch_bounds__'s minimum blocks per SM; BX x BY x MINBLOCKS one of 512, 768, 1024)
with ":tile" for warps of 8x4 pixels, ":cells" for clear cells skipped by the CPU's cell distances (768 resident
threads, no :tile; the tables built on the host and kept on the card) and ":longest" for the blocks handed out
dearest first (render/tile_order.h, ordered on the card) instead of in row order; each line names its shape ("launch"), the kernel's registers, spilled bytes
and resident blocks per SM, and whether its image equals the default 16x8:6's byte for byte ("sameImageAsDefault").
--cuda-block-times on renders one more frame a line with every block's start, end and SM recorded (a barrier and
two timer reads a block, so not in the timed frames) and adds "blocks": the span from the first start to the last
end, the longest block and where it started, when half the SMs had ended their last block and the tail after it.
--wait-for-tables off renders every frame as a session's interactive frame of a bag just opened: with none of the
CPU backend's tables (PreparedFrame::waitsForTables; the volume's are never built), bricks and central differences.
--huge-pages off loads the volume and builds the CPU's tables without asking for huge pages (default on, as in
the server; render/volume/huge_pages.h): the two in one run say what the advice gives.
Every line carries its last frame's FNV-1a digest ("imageFnv1a64"), to compare two builds' images.
)";

#if defined(UNVEIL_HAVE_CUDA)
// How the card scheduled one frame's blocks: times in ms from the first block's start.
nlohmann::json blockSummary(const std::vector<CudaBlockTime>& blocks) {
  if (blocks.empty()) return nlohmann::json::object();
  unsigned long long first = blocks.front().startNs, last = blocks.front().endNs;
  for (const CudaBlockTime& b : blocks) {
    first = std::min(first, b.startNs);
    last = std::max(last, b.endNs);
  }
  const auto ms = [&](unsigned long long ns) { return static_cast<double>(ns - first) * 1e-6; };
  std::map<int, unsigned long long> smLastEnd;
  double sumMs = 0.0, latestStartMs = 0.0;
  for (const CudaBlockTime& b : blocks) {
    smLastEnd[b.sm] = std::max(smLastEnd[b.sm], b.endNs);
    sumMs += static_cast<double>(b.endNs - b.startNs) * 1e-6;
    latestStartMs = std::max(latestStartMs, ms(b.startNs));
  }
  std::vector<unsigned long long> ends;
  for (const auto& [sm, end] : smLastEnd) ends.push_back(end);
  std::sort(ends.begin(), ends.end());
  const double halfSmsDoneMs = ms(ends[(ends.size() - 1) / 2]);
  std::vector<std::size_t> byLength(blocks.size());
  for (std::size_t i = 0; i < byLength.size(); ++i) byLength[i] = i;
  std::sort(byLength.begin(), byLength.end(), [&](std::size_t a, std::size_t b) {
    return blocks[a].endNs - blocks[a].startNs > blocks[b].endNs - blocks[b].startNs;
  });
  nlohmann::json longest = nlohmann::json::array();
  for (std::size_t k = 0; k < std::min<std::size_t>(8, byLength.size()); ++k) {
    const CudaBlockTime& b = blocks[byLength[k]];
    longest.push_back({{"ms", static_cast<double>(b.endNs - b.startNs) * 1e-6}, {"startMs", ms(b.startNs)},
                       {"launchIndex", byLength[k]}, {"slice", b.slice}, {"tileX", b.tileX}, {"tileY", b.tileY}});
  }
  return {{"count", blocks.size()}, {"sms", smLastEnd.size()}, {"spanMs", ms(last)},
          {"meanBlockMs", sumMs / static_cast<double>(blocks.size())}, {"latestStartMs", latestStartMs},
          {"halfSmsDoneMs", halfSmsDoneMs}, {"tailMs", ms(last) - halfSmsDoneMs},
          {"firstSmDoneMs", ms(ends.front())}, {"longest", longest}};
}
#endif

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::fputs(kUsage, stdout);
      return 0;
    }
  }
  if ((argc - 1) % 2 != 0) {
    std::fputs(kUsage, stderr);
    return 2;
  }
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--backend") o.backend = v;
    else if (k == "--volume") o.volume = v;
    else if (k == "--frames") o.frames = std::max(1, std::stoi(v));
    else if (k == "--gpu") o.gpu = std::stoi(v);
    else if (k == "--lens") o.lens = v;
    else if (k == "--shading") o.shading = v;
    else if (k == "--skipping") o.skipping = v;
    else if (k == "--gradients") o.gradients = v;
    else if (k == "--jpeg") o.jpeg = v == "on";
    else if (k == "--jpeg-quality") o.jpegQuality = std::stoi(v);
    else if (k == "--view") o.view = v;
    else if (k == "--wait-for-tables") {
      if (v != "on" && v != "off") {
        std::fprintf(stderr, "--wait-for-tables: on or off, not \"%s\"\n", v.c_str());
        return 2;
      }
      o.waitForTables = v == "on";
    }
    else if (k == "--huge-pages") {
      if (v != "on" && v != "off") {
        std::fprintf(stderr, "--huge-pages: on or off, not \"%s\"\n", v.c_str());
        return 2;
      }
      setHugePageAdvice(v == "on");
    }
    else if (k == "--cuda-block-times") {
      if (v != "on" && v != "off") {
        std::fprintf(stderr, "--cuda-block-times: on or off, not \"%s\"\n", v.c_str());
        return 2;
      }
      o.blockTimes = v == "on";
    }
    else if (k == "--cuda-launch") {
      try {
        o.launchShapes = parseCudaLaunchShapes(v);
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "--cuda-launch: %s\n", e.what());
        return 2;
      }
    }
    else if (k == "--sizes") {
      o.sizes.clear();
      std::size_t pos = 0;
      while (pos < v.size()) {
        const std::size_t comma = v.find(',', pos);
        const std::string item = v.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
        const std::size_t x = item.find('x');
        o.sizes.emplace_back(std::stoi(item.substr(0, x)), std::stoi(item.substr(x + 1)));
        pos = comma == std::string::npos ? v.size() : comma + 1;
      }
    } else {
      std::fprintf(stderr, "unknown option %s\n", k.c_str());
      return 2;
    }
  }
  if ((!o.launchShapes.empty() || o.blockTimes) && o.backend != "cuda") {
    std::fputs("--cuda-launch and --cuda-block-times need --backend cuda\n", stderr);
    return 2;
  }
#if !defined(UNVEIL_HAVE_CUDA)
  if (!o.launchShapes.empty() || o.blockTimes) {
    std::fputs("--cuda-launch and --cuda-block-times: this build has no CUDA backend\n", stderr);
    return 2;
  }
#endif
  const auto loadStart = std::chrono::steady_clock::now();
  LoadedVolume volume("bench", openVolumeSource(o.volume));
  const double loadMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - loadStart).count();
  // Each backend's default: central differences on the GPU, precomputed normals on the CPU (backend.h).
  if (o.gradients.empty()) o.gradients = o.backend == "cuda" ? "central" : "precomputed";
  const GradientMode gradients =
      o.gradients == "precomputed" ? GradientMode::kPrecomputed : GradientMode::kCentralDifferences;
  std::unique_ptr<RenderBackend> backend =
      o.backend == "cuda" ? makeCudaBackend(o.gpu, 0, gradients) : makeCpuBackend(0, gradients);
  backend->addVolume(volume);
  const Vec3i d = volume.volume.dims();
  std::printf("%s\n", nlohmann::json{{"kind", "setup"}, {"backend", backend->name()}, {"volume", o.volume},
                                     {"dims", {d.x, d.y, d.z}}, {"type", voxelTypeName(volume.volume.type())},
                                     {"loadMs", loadMs}, {"residentBytes", backend->residentBytes(volume)}}
                          .dump()
                          .c_str());
  double ceiling = 0.0;
#if defined(UNVEIL_HAVE_CUDA)
  if (o.backend == "cuda") {
    const TextureFetchRate rate = measureTextureFetchRate(volume, o.gpu, 1920, 1080, 512);
    ceiling = rate.fetchesPerSecond;
    std::printf("%s\n", nlohmann::json{{"kind", "textureCeiling"}, {"fetchesPerSecond", rate.fetchesPerSecond},
                                       {"msPerLaunch", rate.milliseconds}}
                            .dump()
                            .c_str());
  }
#endif
  const std::optional<RenderView> fileView = o.view.empty() ? std::nullopt : std::optional(readView(o.view));
  const CameraSettings camera = fileView ? fileView->camera
                              : volume.volume.provenance.format == "demo"
                                    ? demoBagDefaultCamera()
                                    : CameraSettings{volume.volume.extentMm() * 0.5f +
                                                         normalize(Vec3f{0.4f, -1.f, 0.5f}) * (1.9f * length(volume.volume.extentMm())),
                                                     volume.volume.extentMm() * 0.5f, Vec3f{0, 0, 1}, 40.f};
  for (const auto& [w, h] : o.sizes) {
    for (bool lens : choices(o.lens))
      for (bool shading : choices(o.shading))
        for (bool skipping : choices(o.skipping)) {
          RenderView view = fileView.value_or(RenderView{});
          view.width = w;
          view.height = h;
          view.camera = camera;
          view.shading.enabled = shading ? 1 : 0;
          view.emptySpaceSkipping = skipping;
          view.lens.reset();
          if (lens) {
            // The demo bag's lens: on the visible tip of the shuriken, radius a quarter of the height.
            LensSettings l;
            const CameraFrame cam = makeCameraFrame(camera.eye, camera.center, camera.up, camera.fovYDegrees, w, h);
            const Vec3f target = volume.volume.provenance.format == "demo" ? demoBagLayout().visibleTip
                                                                            : volume.volume.extentMm() * 0.5f;
            projectToScreen(cam, target, l.centerPx);
            l.radiusPx = 0.25f * static_cast<float>(h);
            l.target = target;
            view.lens = l;
          }
          PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
          frame.waitsForTables = o.waitForTables;
          // The default shape's image, which every listed shape must reproduce byte for byte.
          ImageRgba8 reference;
#if defined(UNVEIL_HAVE_CUDA)
          if (!o.launchShapes.empty()) {
            setCudaLaunchShape(*backend, CudaLaunchShape{});
            backend->render(volume, frame, reference);
          }
#endif
          // One pass without --cuda-launch: the backend's own shape, never set.
          const std::vector<std::optional<CudaLaunchShape>> shapes =
              o.launchShapes.empty() ? std::vector<std::optional<CudaLaunchShape>>{std::nullopt}
                                     : std::vector<std::optional<CudaLaunchShape>>(o.launchShapes.begin(), o.launchShapes.end());
          for (const std::optional<CudaLaunchShape>& shape : shapes) {
            nlohmann::json kernelInfo;
#if defined(UNVEIL_HAVE_CUDA)
            if (shape) {
              const CudaKernelInfo info = setCudaLaunchShape(*backend, *shape);
              kernelInfo = {{"launch", cudaLaunchShapeName(*shape)}, {"registers", info.registers},
                            {"localBytes", info.localBytes}, {"activeBlocksPerSm", info.activeBlocksPerSm}};
            }
#endif
            ImageRgba8 image;
            for (int i = 0; i < 2; ++i) backend->render(volume, frame, image);  // warm-up
            std::vector<double> ms;
            RenderStats last;
            const auto wallStart = std::chrono::steady_clock::now();
            const double cpuStart = processCpuMs();
            for (int i = 0; i < o.frames; ++i) {
              last = backend->render(volume, frame, image);
              ms.push_back(last.renderMs);
            }
            const double cpuMs = (processCpuMs() - cpuStart) / o.frames;
            const double wallMs =
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - wallStart).count() / o.frames;
            const double med = median(ms);
            nlohmann::json j{{"kind", "frame"}, {"backend", backend->name()}, {"gradientMode", o.gradients},
                             {"width", w}, {"height", h},
                             {"lens", lens}, {"shading", shading}, {"skipping", skipping},
                             {"waitsForTables", o.waitForTables}, {"medianMs", med},
                             {"wallMsPerFrame", wallMs}, {"cpuMsPerFrame", cpuMs}, {"fps", 1000.0 / med}, {"samples", last.samples},
                             {"gradients", last.gradients}, {"fetches", last.fetches()},
                             {"gsamplesPerSecond", static_cast<double>(last.samples) / (med * 1e6)},
                             {"gfetchesPerSecond", static_cast<double>(last.fetches()) / (med * 1e6)}};
            j["imageFnv1a64"] = imageDigest(image);
            if (ceiling > 0) {
              j["fractionOfCeiling"] = static_cast<double>(last.fetches()) / (med * 1e-3) / ceiling;
              j["samplesFractionOfCeiling"] = static_cast<double>(last.samples) / (med * 1e-3) / ceiling;
            }
            if (shape) {
              j.update(kernelInfo);
              j["sameImageAsDefault"] = image.width == reference.width && image.height == reference.height &&
                                        image.pixels == reference.pixels;
            }
#if defined(UNVEIL_HAVE_CUDA)
            if (o.blockTimes) {
              recordCudaBlockTimes(*backend, true);
              backend->render(volume, frame, image);
              recordCudaBlockTimes(*backend, false);
              j["blocks"] = blockSummary(lastCudaBlockTimes(*backend));
            }
#endif
            if (o.jpeg) {
              JpegEncoder cpuEncoder;
              JpegSettings settings;
              settings.quality = o.jpegQuality;
              ImageRgba8 scratch;
              backend->renderJpeg(volume, frame, settings, cpuEncoder, scratch);  // warm-up (encoder set-up)
              std::vector<double> endToEnd, encode;
              EncodedImage encoded;
              for (int i = 0; i < o.frames; ++i) {
                const auto t0 = std::chrono::steady_clock::now();
                encoded = backend->renderJpeg(volume, frame, settings, cpuEncoder, scratch);
                endToEnd.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
                encode.push_back(encoded.encodeMs);
              }
              j["jpeg"] = {{"encoder", encoded.encoder}, {"quality", o.jpegQuality}, {"bytes", encoded.bytes.size()},
                           {"encodeMedianMs", median(encode)}, {"endToEndMedianMs", median(endToEnd)}};
            }
            std::printf("%s\n", j.dump().c_str());
            std::fflush(stdout);
          }
        }
  }
  return 0;
}

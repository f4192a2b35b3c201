// "Next bag" from disk without the network: each of N scans not yet resident is decoded in the child decoder,
// registered as the server does (a VolumeRecord: the LoadedVolume's brick ranges and the histogram), added to the
// backend and rendered once at the session's default view, each step timed.
// Usage: unveil_next_bag_bench [--decoder PATH] [--bags N] [--edge N] [--folder DIR] [--backend cpu|cuda]
//                              [--width W] [--height H] [--threads N] [--in-process] [--huge-pages on|off]
//   --decoder PATH  the unveil executable that decodes (default: the build's, else the `unveil` beside this
//                   program, as in a GPU bundle)
//   --bags N        scans, each loaded once (default 12); p50 and p99 are over them
//   --edge N        each scan's edge in voxels (default 512: 512^3 uint8, 128 MiB, as bench/loadgen/run_screening.sh)
//   --folder DIR    where the scans are written (default /tmp/unveil-next-bag-bench; kept between runs)
//   --backend NAME  cpu (default) or cuda
//   --width W, --height H  the first frame's size (default 640x480, as the screening load script's)
//   --threads N     the CPU backend's render threads (default: the machine's cores)
//   --in-process    decode in this process (loadVolume) instead of the child
//   --huge-pages on|off  whether new tables and voxel arrays are advised to huge pages (render/volume/huge_pages.h;
//                   default on, as in the server)
// The scans are boxes of random density in air, as the screening load script's inbox; they are written once and
// read from the page cache after (the server decodes a bag at intake, so a claim finds it cached too).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/loaders/bag_voxels.h"
#include "render/backend.h"
#include "render/frame.h"
#include "render/io/decode_process.h"
#include "render/volume/huge_pages.h"
#include "render/io/volume_loader.h"
#include "session/view_conversion.h"
#include "session/volume_registry.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double ms(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

// The nearest-rank percentile.
double percentile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(values.size())));
  return values[std::clamp<std::size_t>(rank, 1, values.size()) - 1];
}

void writeBag(const fs::path& file, int n, unsigned seed) {
  const std::vector<std::uint8_t> data = unveil::bench::bagVoxels(n, seed);
  const fs::path tmp = file.string() + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  out << "NRRD0004\ntype: uint8\ndimension: 3\nsizes: " << n << ' ' << n << ' ' << n
      << "\nspacings: 3 3 3\nencoding: raw\n\n";
  out.write(reinterpret_cast<const char*>(data.data()), static_cast<std::streamsize>(data.size()));
  out.close();
  fs::rename(tmp, file);
}

}  // namespace

int main(int argc, char** argv) {
  fs::path decoder = UNVEIL_EXECUTABLE;
  int bags = 12;
  int edge = 512;
  fs::path folder = "/tmp/unveil-next-bag-bench";
  std::string backendName = "cpu";
  int width = 640, height = 480, threads = 0;
  bool inProcess = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool hasValue = i + 1 < argc;
    if (a == "--decoder" && hasValue) {
      decoder = argv[++i];
    } else if (a == "--bags" && hasValue) {
      bags = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--edge" && hasValue) {
      edge = std::max(64, std::atoi(argv[++i]));
    } else if (a == "--folder" && hasValue) {
      folder = argv[++i];
    } else if (a == "--backend" && hasValue) {
      backendName = argv[++i];
    } else if (a == "--width" && hasValue) {
      width = std::atoi(argv[++i]);
    } else if (a == "--height" && hasValue) {
      height = std::atoi(argv[++i]);
    } else if (a == "--threads" && hasValue) {
      threads = std::atoi(argv[++i]);
    } else if (a == "--in-process") {
      inProcess = true;
    } else if (a == "--huge-pages" && hasValue && (std::string(argv[i + 1]) == "on" || std::string(argv[i + 1]) == "off")) {
      unveil::setHugePageAdvice(std::string(argv[++i]) == "on");
    } else {
      std::fprintf(stderr,
                   "usage: unveil_next_bag_bench [--decoder PATH] [--bags N] [--edge N] [--folder DIR] "
                   "[--backend cpu|cuda] [--width W] [--height H] [--threads N] [--in-process] [--huge-pages on|off]\n");
      return 2;
    }
  }
  if (!fs::exists(decoder)) {
    std::error_code error;
    const fs::path beside = fs::read_symlink("/proc/self/exe", error).parent_path() / "unveil";
    if (!error && fs::exists(beside)) decoder = beside;
  }
  fs::create_directories(folder);
  std::vector<fs::path> files;
  for (int b = 0; b < bags; ++b) {
    const fs::path file = folder / ("bag-" + std::to_string(edge) + "-" + std::to_string(b) + ".nrrd");
    if (!fs::exists(file)) writeBag(file, edge, static_cast<unsigned>(b));
    files.push_back(file);
  }
  std::unique_ptr<unveil::RenderBackend> backend =
      backendName == "cuda" ? unveil::makeCudaBackend(0) : unveil::makeCpuBackend(threads);
  unveil::LoadOptions options;
  options.confineTo = folder;
  unveil::DecodeSettings settings;
  settings.executable = decoder;
  settings.inProcess = inProcess;
  unveil::JpegEncoder encoder;
  unveil::ImageRgba8 scratch;
  // One unmeasured load, so that the decoder's program and the first scan are in the page cache.
  (void)unveil::decodeVolume(files[0], options, settings);

  std::vector<double> decode, registered, added, frame, total;
  for (int b = 0; b < bags; ++b) {
    const auto t0 = Clock::now();
    unveil::Volume volume = unveil::decodeVolume(files[static_cast<std::size_t>(b)], options, settings);
    const auto t1 = Clock::now();
    auto record = std::make_unique<unveil::session::VolumeRecord>("bag-" + std::to_string(b), std::move(volume));
    const unveil::LoadedVolume& bag = record->loaded;
    const auto t2 = Clock::now();
    backend->addVolume(bag);
    const auto t3 = Clock::now();
    const unveil::RenderView view = unveil::session::defaultView(bag.volume, width, height);
    const unveil::PreparedFrame prepared = unveil::prepareFrame(bag.volume, &bag.ranges, view);
    const unveil::EncodedImage image = backend->renderJpeg(bag, prepared, {}, encoder, scratch);
    const auto t4 = Clock::now();
    decode.push_back(ms(t0, t1));
    registered.push_back(ms(t1, t2));
    added.push_back(ms(t2, t3));
    frame.push_back(ms(t3, t4));
    total.push_back(ms(t0, t4));
    std::printf("bag %d: decode %.1f ms, register %.1f ms, addVolume %.1f ms, first frame %.1f ms "
                "(%zu bytes), total %.1f ms\n",
                b, decode.back(), registered.back(), added.back(), frame.back(), image.bytes.size(), total.back());
    backend->removeVolume(bag);
  }
  nlohmann::json out{{"bags", bags}, {"edge", edge}, {"backend", backend->name()}, {"inProcess", inProcess},
                     {"hugePages", unveil::hugePageAdvice()},
                     {"width", width}, {"height", height}};
  for (const auto& [name, values] : {std::pair{"decodeMs", &decode}, {"registerMs", &registered},
                                     {"addVolumeMs", &added}, {"firstFrameMs", &frame}, {"totalMs", &total}}) {
    out[name] = {{"p50", percentile(*values, 50)}, {"p99", percentile(*values, 99)}};
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}

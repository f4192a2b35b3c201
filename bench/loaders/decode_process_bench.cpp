// Load time of one volume file in the process (loadVolume) and through the child decoder (`unveil decode`), in
// alternating repeats of the same run, with the ratio of their medians.
// Usage: unveil_decode_bench [--decoder PATH] [--edge N] [--repeats N] [--folder DIR] [--gzip]
//   --decoder PATH  the unveil executable (default: the one built beside this program)
//   --edge N        the demo bag's edge in voxels (default 512: 512^3 uint16, 256 MiB)
//   --repeats N     pairs of loads measured (default 7), after one unmeasured pair that warms the page cache
//   --folder DIR    where the NRRD is written (default /tmp/unveil-decode-bench; kept between runs)
//   --gzip          a gzip-encoded NRRD instead of raw
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "render/demo/demo_bag.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "vector/nrrd_writer.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

std::string loadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

}  // namespace

int main(int argc, char** argv) {
  fs::path decoder = UNVEIL_EXECUTABLE;
  int edge = 512;
  int repeats = 7;
  fs::path folder = "/tmp/unveil-decode-bench";
  bool gzip = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool hasValue = i + 1 < argc;
    if (a == "--decoder" && hasValue) {
      decoder = argv[++i];
    } else if (a == "--edge" && hasValue) {
      edge = std::atoi(argv[++i]);
    } else if (a == "--repeats" && hasValue) {
      repeats = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--folder" && hasValue) {
      folder = argv[++i];
    } else if (a == "--gzip") {
      gzip = true;
    } else {
      std::fprintf(stderr, "usage: unveil_decode_bench [--decoder PATH] [--edge N] [--repeats N] [--folder DIR] [--gzip]\n");
      return 2;
    }
  }
  fs::create_directories(folder);
  const fs::path file = folder / ("demo-bag-" + std::to_string(edge) + (gzip ? "-gzip" : "") + ".nrrd");
  if (!fs::exists(file)) {
    std::printf("writing %s\n", file.c_str());
    unveil::vector::NrrdWriteOptions write;
    write.gzip = gzip;
    unveil::vector::writeNrrd(file, unveil::makeDemoBag(edge), write);
  }
  unveil::LoadOptions options;
  options.confineTo = folder;
  unveil::DecodeSettings settings;
  settings.executable = decoder;

  auto timeInProcess = [&] {
    const auto start = Clock::now();
    const unveil::Volume volume = unveil::loadVolume(file, options);
    return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  };
  auto timeInChild = [&] {
    const auto start = Clock::now();
    const unveil::Volume volume = unveil::decodeInChildProcess(file, options, settings);
    return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  };
  timeInProcess();
  timeInChild();
  std::printf("file %s (%ju bytes), %d pairs, load average before: %s\n", file.c_str(),
              static_cast<std::uintmax_t>(fs::file_size(file)), repeats, loadAverage().c_str());
  std::vector<double> local, child;
  for (int i = 0; i < repeats; ++i) {
    // Alternating which goes first, so that neither always follows the other's page-cache state.
    if (i % 2 == 0) {
      local.push_back(timeInProcess());
      child.push_back(timeInChild());
    } else {
      child.push_back(timeInChild());
      local.push_back(timeInProcess());
    }
    std::printf("pair %d: in-process %.1f ms, child %.1f ms\n", i + 1, local.back(), child.back());
  }
  const double localMs = median(local);
  const double childMs = median(child);
  std::printf("median: in-process %.1f ms, child %.1f ms, child / in-process %.3f (+%.1f %%)\n", localMs, childMs,
              childMs / localMs, 100.0 * (childMs / localMs - 1.0));
  std::printf("load average after: %s\n", loadAverage().c_str());
  return 0;
}

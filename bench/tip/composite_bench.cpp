// Compositing a projected threat into a large bag: CPU time (median of runs, each a full copy plus the threat's
// box) and, where a GPU is present, the device phases and a bit-for-bit comparison with the CPU result.
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/pack/pack_spec.h"
#include "render/tip/projection.h"
#include "render/tip/tip_composite.h"
#include "render/tip/tip_composite_cuda.h"

using namespace unveil;

namespace {

double msSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

// CPU time of the whole process (every thread), ms: on a shared machine a fairer measure than the wall clock.
double processCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int size = 512, runs = 5, threads = 0;
  std::string threat = "handgun";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--size") size = std::stoi(argv[i + 1]);
    else if (a == "--runs") runs = std::stoi(argv[i + 1]);
    else if (a == "--threads") threads = std::stoi(argv[i + 1]);
    else if (a == "--threat") threat = argv[i + 1];
    else {
      std::fprintf(stderr, "usage: unveil_tip_composite_bench [--size N] [--runs N] [--threads N] [--threat NAME]\n");
      return 2;
    }
  }
  const ThreatModel* model = findThreat(threat);
  if (!model || size < 64 || runs < 1) {
    std::fprintf(stderr, "unknown threat, or size below 64, or no runs\n");
    return 2;
  }
  // A size^3 suitcase of 1.2 mm voxels in the packer's scale: shell, clothes, a ceramic screen, a metal bar.
  const float voxel = 1.2f;
  auto start = std::chrono::steady_clock::now();
  Volume bag(VoxelType::kUint16, {size, size, size}, {voxel, voxel, voxel});
  bag.name = "bench-bag";
  bag.provenance.format = "pack";
  bag.setValueRange(0.f, kBagValueScale);
  BagWriter w(bag);
  const float e = static_cast<float>(size) * voxel;
  paintShell(w, {3, 3, 3}, {e - 3, e - 3, e - 3}, 5.f, DemoMaterials::kPlastic);
  paintBox(w, {8, 8, 8}, {e - 8, e - 8, 0.3f * e}, DemoMaterials::kFabric);
  paintBox(w, {8, 0.35f * e, 0.3f * e}, {e - 8, 0.35f * e + 12, 0.8f * e}, DemoMaterials::kCeramic);
  paintCylinder(w, {0.2f * e, 0.5f * e, 0.32f * e}, {0.8f * e, 0.6f * e, 0.32f * e}, 8.f, DemoMaterials::kMetal);
  const double buildMs = msSince(start);
  const MaterialCalibration calibration = packScaleCalibration("pack", kBagValueScale, namedMaterials());
  start = std::chrono::steady_clock::now();
  const double projectCpu0 = processCpuMs();
  const Projection p = projectThreat(bag, calibration, *model, 1);
  const double projectMs = msSince(start), projectCpuMs = processCpuMs() - projectCpu0;
  std::printf("bag %d^3 uint16 (%.0f MiB, built in %.0f ms); %s projected in %.0f ms (%.0f ms CPU time), box %dx%dx%d voxels\n",
              size, static_cast<double>(bag.memoryBytes()) / (1 << 20), buildMs, threat.c_str(), projectMs, projectCpuMs,
              p.sizeVoxels.x, p.sizeVoxels.y, p.sizeVoxels.z);
  // The floor: one plain copy of the bag (allocation, page faults and memcpy on one thread).
  std::vector<double> plain;
  for (int r = 0; r < runs; ++r) {
    start = std::chrono::steady_clock::now();
    const Volume copy = bag;
    plain.push_back(msSince(start));
  }
  std::printf("plain copy of the bag (Volume copy constructor): median %.1f ms\n", median(plain));
  std::vector<double> cpu, cpuTime;
  Volume reference;
  for (int r = 0; r < runs; ++r) {
    start = std::chrono::steady_clock::now();
    const double cpu0 = processCpuMs();
    Volume out = compositeThreat(bag, p, threads);
    cpuTime.push_back(processCpuMs() - cpu0);
    cpu.push_back(msSince(start));
    if (r == 0) reference = std::move(out);
  }
  std::printf("CPU compositeThreat (%d threads): median %.1f ms wall (min %.1f, max %.1f) and %.1f ms CPU time over %d runs\n",
              threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency()), median(cpu),
              *std::min_element(cpu.begin(), cpu.end()), *std::max_element(cpu.begin(), cpu.end()), median(cpuTime), runs);
  // In place, into a volume the caller owns already (a bag just loaded for a session): the threat's box alone.
  std::vector<double> inPlace;
  Volume target = bag;
  for (int r = 0; r < runs; ++r) {
    start = std::chrono::steady_clock::now();
    compositeThreatInPlace(target, p, threads);
    inPlace.push_back(msSince(start));
  }
  std::printf("CPU compositeThreatInPlace (the box only): median %.2f ms\n", median(inPlace));
  if (!tipCudaAvailable()) {
    std::printf("GPU: none present\n");
    return 0;
  }
  std::vector<double> upload, copy, composite, download;
  bool same = true;
  for (int r = 0; r < runs + 1; ++r) {
    TipCudaTiming t;
    const Volume gpu = compositeThreatCuda(bag, p, &t);
    if (r == 0) {
      same = std::memcmp(gpu.bytes().data(), reference.bytes().data(), gpu.bytes().size()) == 0;
      continue;  // the first run pays for the context and the module
    }
    upload.push_back(t.uploadMs), copy.push_back(t.copyMs), composite.push_back(t.compositeMs), download.push_back(t.downloadMs);
  }
  std::printf("GPU compositeThreatCuda: bit-identical to the CPU: %s; medians over %d runs: upload %.1f ms, device copy "
              "%.2f ms, composite (threat box upload + kernel) %.2f ms, download %.1f ms\n",
              same ? "yes" : "NO", runs, median(upload), median(copy), median(composite), median(download));
  return same ? 0 : 1;
}

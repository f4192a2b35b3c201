// The CPU's per-volume tables of one bag (brick ranges, cell maxima, clear-cell distances, normals), each built
// with each thread count in turn, p50 and p99 per table and count: where splitting a table among threads pays.
// Usage: unveil_volume_tables_bench [--edge N] [--rounds R] [--threads LIST] [--busy N]
//   --edge N        the bag's edge in voxels (default 64; at least 64), uint8 boxes in air as next_bag_bench's
//   --rounds R      builds of each table per thread count (default 20); the counts alternate in each round
//   --threads LIST  comma-separated thread counts; 0 is the builders' own choice, as the server calls them
//                   (default 1,2,0)
//   --busy N        threads that spin beside the builders for the whole run, as other sessions' renders keep
//                   the cores busy (default 0)
// Each table's memory is given back after it is built, as a LoadedVolume that goes does, so that a 512^3 bag's
// tables are built in memory already faulted in, as on a screening server after its first bag.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/loaders/bag_voxels.h"
#include "render/volume/normal_volume.h"
#include "render/volume/skip_grid.h"
#include "render/volume/table_memory.h"
#include "render/volume/volume.h"

namespace {

using Clock = std::chrono::steady_clock;

double percentile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(values.size())));
  return values[std::clamp<std::size_t>(rank, 1, values.size()) - 1];
}

template <typename F>
double timedMs(const F& f) {
  const auto t0 = Clock::now();
  f();
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  int edge = 64, rounds = 20, busy = 0;
  std::vector<int> threadCounts{1, 2, 0};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool hasValue = i + 1 < argc;
    if (a == "--edge" && hasValue) {
      edge = std::max(64, std::atoi(argv[++i]));
    } else if (a == "--rounds" && hasValue) {
      rounds = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--busy" && hasValue) {
      busy = std::max(0, std::atoi(argv[++i]));
    } else if (a == "--threads" && hasValue) {
      threadCounts.clear();
      std::stringstream list(argv[++i]);
      for (std::string item; std::getline(list, item, ',');) threadCounts.push_back(std::max(0, std::atoi(item.c_str())));
      if (threadCounts.empty()) threadCounts.push_back(0);
    } else {
      std::fprintf(stderr, "usage: unveil_volume_tables_bench [--edge N] [--rounds R] [--threads LIST] [--busy N]\n");
      return 2;
    }
  }
  unveil::Volume volume(unveil::VoxelType::kUint8, unveil::Vec3i{edge, edge, edge}, unveil::Vec3f{3.f, 3.f, 3.f});
  const std::vector<std::uint8_t> voxels = unveil::bench::bagVoxels(edge, 1);
  std::memcpy(volume.bytes().data(), voxels.data(), voxels.size());
  volume.computeValueRange();
  const int level = unveil::clearCellLevel(0.1f);

  std::atomic<bool> stop{false};
  std::vector<std::thread> spinners;
  for (int s = 0; s < busy; ++s) {
    spinners.emplace_back([&stop] {
      volatile std::uint64_t x = 0;
      while (!stop.load(std::memory_order_relaxed)) x = x + 1;
    });
  }

  // Times per table, per thread count.
  std::map<std::string, std::map<int, std::vector<double>>> times;
  for (int round = 0; round < rounds; ++round) {
    std::vector<int> order = threadCounts;
    if (round % 2 == 1) std::reverse(order.begin(), order.end());
    for (int threads : order) {
      unveil::CellMaxima cells;
      times["brickRanges"][threads].push_back(timedMs([&] {
        (void)unveil::computeBrickRanges(volume, unveil::BrickRanges::kDefaultBrickVoxels, threads);
      }));
      times["cellMaxima"][threads].push_back(timedMs([&] { cells = unveil::computeCellMaxima(volume, threads); }));
      std::vector<std::uint8_t> distances;
      times["clearDistances"][threads].push_back(
          timedMs([&] { distances = unveil::clearCellDistances(cells, level, threads); }));
      std::vector<unveil::PackedNormal> normals;
      times["normals"][threads].push_back(timedMs([&] { normals = unveil::computeUnitNormals(volume, threads); }));
      unveil::giveBackTableMemory(std::move(cells.levels));
      unveil::giveBackTableMemory(std::move(distances));
      unveil::giveBackTableMemory(std::move(normals));
    }
  }
  stop = true;
  for (std::thread& t : spinners) t.join();

  nlohmann::json out{{"edge", edge}, {"rounds", rounds}, {"busy", busy},
                     {"hardwareThreads", std::thread::hardware_concurrency()}};
  for (const auto& [table, byThreads] : times) {
    for (const auto& [threads, values] : byThreads) {
      const double p50 = percentile(values, 50), p99 = percentile(values, 99);
      std::printf("%-15s threads %d: p50 %8.2f ms, p99 %8.2f ms\n", table.c_str(), threads, p50, p99);
      out["tables"][table][std::to_string(threads)] = {{"p50Ms", p50}, {"p99Ms", p99}};
    }
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}

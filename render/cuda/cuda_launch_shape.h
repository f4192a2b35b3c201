// The CUDA render kernel's launch shape (block size, the register budget, the warp's pixel tile, the blocks' order)
// and its text form.
#pragma once

#include <charconv>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace unveil {

// Threads one CUDA block may hold on every card the backend runs on.
inline constexpr int kCudaMaxBlockThreads = 1024;
// Blocks resident on one SM at most, on every card the backend runs on.
inline constexpr int kCudaMaxBlocksPerSm = 32;
// Shapes one --cuda-launch list may hold: each is timed in turn over every variant.
inline constexpr int kCudaMaxLaunchShapes = 32;
// The register budget is set at compile time (__launch_bounds__), so the kernel exists only for a few budgets:
// block threads x minBlocksPerSm must be one of these resident threads per SM (65,536 registers shared among
// them: 512 -> 128 registers a thread, 768 -> 80, 1024 -> 64). The default, 6 blocks of 16x8, is 768.
inline constexpr int kCudaResidentThreadChoices[] = {512, 768, 1024};

// The pixel tile one warp covers with warpTile: 8 wide, 4 tall, instead of 32 threads along a row of the block.
inline constexpr int kCudaWarpTileX = 8;
inline constexpr int kCudaWarpTileY = 4;

// How the render kernel is launched. Every shape renders each pixel with the same per-pixel code, so the images
// are the same bit for bit; only the order of the work on the card (and its register budget) changes.
struct CudaLaunchShape {
  int blockX = 16;
  int blockY = 8;
  int minBlocksPerSm = 6;  // __launch_bounds__'s minimum blocks per SM: the registers a thread may use follow
  bool warpTile = false;   // each warp renders an 8x4 pixel tile of its block (better 2-D texture locality)
  // Blocks handed out dearest first (render/tile_order.h's order, made on the card: cuda_tile_order.h) instead of in
  // row order: a run-time choice of the same kernel, so any shape may take it.
  bool longestFirst = false;
  // Samples in clear cells skipped by the CPU's clear-cell distances (CudaCellDistanceSampler; the backend uploads
  // the frame's tables) instead of by bricks alone: another kernel, built for kCudaCellDistanceResidentThreads
  // without warpTile. A benchmark's choice for now: the tables are built on the host when a frame first needs
  // them, and their card memory (a byte a voxel, two tables) is outside the volumes' budget.
  bool cellDistances = false;
  int threads() const { return blockX * blockY; }
  int residentThreads() const { return threads() * minBlocksPerSm; }
  bool operator==(const CudaLaunchShape&) const = default;
};

// The shape a frame of `pixels` pixels (the whole frame's, whatever band of it is rendered) gets where no benchmark
// chose one: from kCudaLargeFramePixels on, 8x8 blocks of the default's register budget handed out dearest first,
// 0.88x to 0.92x of the default's time at 1920x1080 and 0.73x to 0.95x at 7680x4320 on an H200, the same pixels
// (bench/RESULTS.md, the GPU calls of 2026-12-25); below it the default, since at 1280x720 with the lens the order
// costs more than it gains (1.04x).
inline constexpr long long kCudaLargeFramePixels = 1920LL * 1080;
inline CudaLaunchShape cudaLargeFrameShape() {
  CudaLaunchShape s;
  s.blockX = 8;
  s.blockY = 8;
  s.minBlocksPerSm = 12;
  s.longestFirst = true;
  return s;
}
inline CudaLaunchShape cudaShapeForFrame(long long pixels) {
  return pixels >= kCudaLargeFramePixels ? cudaLargeFrameShape() : CudaLaunchShape{};
}

// The shape of the kernel a launch runs: the block, its register budget and the warp's tile, without the order.
inline CudaLaunchShape cudaKernelShape(CudaLaunchShape s) {
  s.longestFirst = false;
  return s;
}

// The register budget the cell distances' kernel is built for (the default's: 80 registers a thread).
inline constexpr int kCudaCellDistanceResidentThreads = 768;

// "16x8:6", with ":tile" appended for warpTile, ":cells" for cellDistances and ":longest" for longestFirst: the
// form parseCudaLaunchShape reads.
inline std::string cudaLaunchShapeName(const CudaLaunchShape& s) {
  return std::to_string(s.blockX) + "x" + std::to_string(s.blockY) + ":" + std::to_string(s.minBlocksPerSm) +
         (s.warpTile ? ":tile" : "") + (s.cellDistances ? ":cells" : "") + (s.longestFirst ? ":longest" : "");
}

// Why the kernel cannot be launched with `s`, or empty when it can.
inline std::string cudaLaunchShapeProblem(const CudaLaunchShape& s) {
  const std::string name = cudaLaunchShapeName(s);
  if (s.blockX < 1 || s.blockY < 1 || s.minBlocksPerSm < 1) {
    return "launch shape " + name + ": block sides and blocks per SM must be at least 1";
  }
  if (s.blockX > kCudaMaxBlockThreads || s.blockY > kCudaMaxBlockThreads || s.threads() > kCudaMaxBlockThreads) {
    return "launch shape " + name + ": a block holds at most " + std::to_string(kCudaMaxBlockThreads) + " threads";
  }
  if (s.minBlocksPerSm > kCudaMaxBlocksPerSm) {
    return "launch shape " + name + ": an SM holds at most " + std::to_string(kCudaMaxBlocksPerSm) + " blocks";
  }
  // The kernel sums its counters over whole warps.
  if (s.threads() % 32 != 0) return "launch shape " + name + ": a block's threads must be a multiple of 32";
  if (s.warpTile && (s.blockX % kCudaWarpTileX != 0 || s.blockY % kCudaWarpTileY != 0)) {
    return "launch shape " + name + ": with :tile the block must be a multiple of " + std::to_string(kCudaWarpTileX) +
           "x" + std::to_string(kCudaWarpTileY);
  }
  if (s.cellDistances && (s.warpTile || s.residentThreads() != kCudaCellDistanceResidentThreads)) {
    return "launch shape " + name + ": with :cells the kernel is built for " +
           std::to_string(kCudaCellDistanceResidentThreads) + " resident threads (e.g. 16x8:6 or 8x8:12), without :tile";
  }
  bool built = false;
  std::string choices;
  for (const int r : kCudaResidentThreadChoices) {
    built = built || r == s.residentThreads();
    choices += (choices.empty() ? "" : ", ") + std::to_string(r);
  }
  if (!built) {
    return "launch shape " + name + ": block threads x blocks per SM is " + std::to_string(s.residentThreads()) +
           "; the kernel is built for " + choices;
  }
  return {};
}

namespace detail {
inline int parseLaunchNumber(std::string_view text, std::string_view whole) {
  int v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size()) {
    throw std::invalid_argument("launch shape '" + std::string(whole) + "': '" + std::string(text) +
                                "' is not a whole number (form: BXxBY:MINBLOCKS[:tile][:cells][:longest], e.g. 16x8:6)");
  }
  return v;
}
}  // namespace detail

// One shape, "BXxBY:MINBLOCKS" followed by any of ":tile", ":cells" and ":longest" (each once, in any order); throws
// std::invalid_argument saying what is wrong.
inline CudaLaunchShape parseCudaLaunchShape(std::string_view text) {
  const std::size_t x = text.find('x');
  const std::size_t colon = text.find(':');
  if (x == std::string_view::npos || colon == std::string_view::npos || colon < x) {
    throw std::invalid_argument("launch shape '" + std::string(text) +
                                "': the form is BXxBY:MINBLOCKS[:tile][:cells][:longest], e.g. 16x8:6 or 32x4:6:tile");
  }
  CudaLaunchShape s;
  s.blockX = detail::parseLaunchNumber(text.substr(0, x), text);
  s.blockY = detail::parseLaunchNumber(text.substr(x + 1, colon - x - 1), text);
  std::string_view rest = text.substr(colon + 1);
  const std::size_t second = rest.find(':');
  std::string_view flags = second == std::string_view::npos ? std::string_view{} : rest.substr(second + 1);
  if (second != std::string_view::npos) rest = rest.substr(0, second);
  while (second != std::string_view::npos) {
    const std::size_t next = flags.find(':');
    const std::string_view flag = flags.substr(0, next);
    bool& on = flag == "tile" ? s.warpTile : flag == "cells" ? s.cellDistances : s.longestFirst;
    if ((flag != "tile" && flag != "cells" && flag != "longest") || on) {
      throw std::invalid_argument("launch shape '" + std::string(text) +
                                  "': only ':tile', ':cells' and ':longest', each once, may follow the blocks per SM");
    }
    on = true;
    if (next == std::string_view::npos) break;
    flags = flags.substr(next + 1);
  }
  s.minBlocksPerSm = detail::parseLaunchNumber(rest, text);
  if (const std::string problem = cudaLaunchShapeProblem(s); !problem.empty()) throw std::invalid_argument(problem);
  return s;
}

// A comma-separated list of shapes, in order, none repeated.
inline std::vector<CudaLaunchShape> parseCudaLaunchShapes(std::string_view list) {
  std::vector<CudaLaunchShape> shapes;
  std::size_t pos = 0;
  while (true) {
    const std::size_t comma = list.find(',', pos);
    const std::string_view item = list.substr(pos, comma == std::string_view::npos ? std::string_view::npos : comma - pos);
    if (item.empty()) throw std::invalid_argument("launch shape list '" + std::string(list) + "' has an empty item");
    const CudaLaunchShape s = parseCudaLaunchShape(item);
    for (const CudaLaunchShape& other : shapes) {
      if (other == s) throw std::invalid_argument("launch shape " + cudaLaunchShapeName(s) + " is listed twice");
    }
    if (static_cast<int>(shapes.size()) == kCudaMaxLaunchShapes) {
      throw std::invalid_argument("a launch shape list holds at most " + std::to_string(kCudaMaxLaunchShapes) + " shapes");
    }
    shapes.push_back(s);
    if (comma == std::string_view::npos) break;
    pos = comma + 1;
  }
  return shapes;
}

}  // namespace unveil

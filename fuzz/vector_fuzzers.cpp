// Fuzz targets for the trajectory and streamline readers (vector/readers.h, vector/vtk_polydata.h): each build of
// this file (UNVEIL_FUZZ_READER_<KIND>) reads the input as one kind of track file.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

#include "fuzz/fuzz_files.h"
#include "vector/readers.h"
#include "vector/vtk_polydata.h"

namespace {

void checkLines(const std::vector<unveil::vector::Polyline>& lines) {
  for (const auto& line : lines) {
    for (const auto& p : line.points) {
      // The readers accept finite numbers only: the rasteriser's bounds and grid come from these points.
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) __builtin_trap();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil::vector;
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  ReadOptions options;
  options.maxFileBytes = 64u << 20;
  try {
#if defined(UNVEIL_FUZZ_READER_VTK_POLYDATA)
    checkLines(readVtkPolyDataLines("lines.vtk", bytes));
#else
#if defined(UNVEIL_FUZZ_READER_TRACKS_CSV)
    const char* name = "tracks.csv";
#elif defined(UNVEIL_FUZZ_READER_TRACKS_JSON)
    const char* name = "tracks.json";
#elif defined(UNVEIL_FUZZ_READER_TRACKS_GZIP)
    // gzip-compressed JSON: the bounded inflation first, then the JSON readers.
    const char* name = "tracks.json.gz";
#else
#error "build with one UNVEIL_FUZZ_READER_<KIND> defined"
#endif
    const std::filesystem::path& root = unveil::fuzz::privateFolder().fresh();
    unveil::fuzz::writeFile(root / name, bytes);
    checkLines(readTracks({root / name}, options).lines);
#endif
  } catch (const TrackReadError&) {
    // The expected refusal.
  }
  return 0;
}

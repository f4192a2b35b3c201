// Fuzz targets for the volume loaders: each build of this file (UNVEIL_FUZZ_LOADER_<FORMAT>) writes the input as
// one file, or a small tree of files, into a private folder and loads it as the server would: confined to that
// folder and with a memory budget, so that any allocation far beyond the budget is a bug the fuzzer reports.
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <filesystem>
#include <string_view>

#include "fuzz/fuzz_files.h"
#include "render/io/volume_loader.h"

namespace {

// As a server with this much volume memory left; libFuzzer's -malloc_limit_mb sits a little above it.
constexpr std::uint64_t kBudgetBytes = 256ull << 20;

// What a load that succeeds must hand back.
void checkVolume(const unveil::Volume& volume, const unveil::LoadOptions& options) {
  const unveil::Vec3i d = volume.dims();
  for (const int n : {d.x, d.y, d.z}) {
    if (n < 1 || n > options.limits.maxDimension) __builtin_trap();
  }
  if (volume.memoryBytes() != volume.voxelCount() * unveil::voxelTypeBytes(volume.type())) __builtin_trap();
  if (volume.memoryBytes() > kBudgetBytes) __builtin_trap();
  if (!std::isfinite(volume.valueMin()) || !std::isfinite(volume.valueMax()) || !(volume.valueMax() > volume.valueMin())) {
    __builtin_trap();
  }
}

std::filesystem::path writeInput(const std::filesystem::path& root, const std::uint8_t* data, std::size_t size) {
  using unveil::fuzz::writeTree;
#if defined(UNVEIL_FUZZ_LOADER_NRRD_ATTACHED)
  return writeTree(root, data, size, {"v.nrrd"});
#elif defined(UNVEIL_FUZZ_LOADER_NRRD_DETACHED)
  // A detached header and its data files (d1, d2, ...: raw or gzip, single, list or pattern).
  return writeTree(root, data, size, {"v.nhdr"});
#elif defined(UNVEIL_FUZZ_LOADER_METAIMAGE)
  // A header with LOCAL data, or one naming d1.
  return writeTree(root, data, size, {"v.mhd"});
#elif defined(UNVEIL_FUZZ_LOADER_VTI)
  unveil::fuzz::writeFile(root / "v.vti", std::string_view(reinterpret_cast<const char*>(data), size));
  return root / "v.vti";
#elif defined(UNVEIL_FUZZ_LOADER_NIFTI)
  const bool gzip = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  const std::filesystem::path path = root / (gzip ? "v.nii.gz" : "v.nii");
  unveil::fuzz::writeFile(path, std::string_view(reinterpret_cast<const char*>(data), size));
  return path;
#elif defined(UNVEIL_FUZZ_LOADER_RAW_SIDECAR)
  // The sidecar, then the raw data; loaded through the raw file's name.
  writeTree(root, data, size, {"v.raw.json", "v.raw"});
  return root / "v.raw";
#elif defined(UNVEIL_FUZZ_LOADER_OPENVDB)
  unveil::fuzz::writeFile(root / "v.vdb", std::string_view(reinterpret_cast<const char*>(data), size));
  return root / "v.vdb";
#elif defined(UNVEIL_FUZZ_LOADER_DICOM)
  // Each part one slice file of a series folder.
  std::filesystem::create_directories(root / "series");
  writeTree(root / "series", data, size, {"s0.dcm", "s1.dcm", "s2.dcm", "s3.dcm", "s4.dcm", "s5.dcm", "s6.dcm", "s7.dcm"});
  return root / "series";
#else
#error "build with one UNVEIL_FUZZ_LOADER_<FORMAT> defined"
#endif
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::filesystem::path& root = unveil::fuzz::privateFolder().fresh();
  const std::filesystem::path path = writeInput(root, data, size);
  unveil::LoadOptions options;
  options.confineTo = root;
  options.memoryBudgetBytes = kBudgetBytes;
  // UNVEIL_FUZZ_VERBOSE=1 prints each outcome (to see what the seeds reach).
  static const bool verbose = std::getenv("UNVEIL_FUZZ_VERBOSE") != nullptr;
  try {
    const unveil::Volume volume = unveil::loadVolume(path, options);
    checkVolume(volume, options);
    if (verbose) std::fprintf(stderr, "loaded %dx%dx%d\n", volume.dims().x, volume.dims().y, volume.dims().z);
  } catch (const unveil::VolumeError& e) {
    // Refusing a hostile file with a message is the expected outcome.
    if (verbose) std::fprintf(stderr, "refused: %s\n", e.what());
  }
  return 0;
}

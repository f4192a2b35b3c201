// Loading volumes from files: one entry point that picks the format, and one function per format.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "render/volume/volume.h"

namespace unveil {

// A load refused because the memory it needs is not left (LoadOptions::memoryBudgetBytes, reserveMemory): the
// file may be fine, the server is full.
class VolumeMemoryError : public VolumeError {
 public:
  using VolumeError::VolumeError;
};

struct LoadOptions {
  VolumeLimits limits;
  // Largest ratio of decoded to compressed bytes accepted from a gzip/zlib stream (guards against bombs, together
  // with limits.maxBytes, which bounds the decoded size absolutely).
  static constexpr double kDefaultMaxExpansionRatio = 1100.0;
  double maxExpansionRatio = kDefaultMaxExpansionRatio;
  // Largest header (NRRD, sidecar JSON, MetaImage) read before the data; longer headers are rejected.
  static constexpr std::size_t kDefaultMaxHeaderBytes = 1 << 20;
  std::size_t maxHeaderBytes = kDefaultMaxHeaderBytes;
  // OpenVDB: the grid to read (empty: the first float grid).
  std::string gridName;
  // Where the load may read (README, "Confinement"). Empty: wherever the process may (command-line tools). A
  // folder (the server's data directory): the named file and every file it points to (detached data, a sidecar,
  // a series' slices) must lie inside it, and no symbolic link may lead out of it. A regular file (an upload):
  // that file alone, so a header that names a data file is refused.
  std::filesystem::path confineTo;
  // Memory this load may take (the server: what is left of its volume memory): the volume, plus the loader's
  // buffers that live beside it, must fit, or the load is refused before anything is allocated. Unset: only
  // limits.maxBytes bounds it.
  std::optional<std::uint64_t> memoryBudgetBytes;
  // Asked once, after every check of the file and just before the volume is allocated, with the bytes about to
  // be taken (the same sum memoryBudgetBytes is compared with); false refuses the load. Lets a caller reserve
  // them against concurrent loads (it releases them itself when the load ends).
  std::function<bool(std::uint64_t bytes)> reserveMemory;
  // Where the volume's voxels are put, asked once the load is checked and its memory reserved, with the volume's
  // byte count; it must give that many zeroed bytes (VoxelStorage) or throw. Unset: zeroed memory of the volume's
  // own. The decoder child hands out its memory file, mapped, so that the voxels are decoded where the server
  // takes them (README, "Decoding in a child process").
  std::function<VoxelStorage(std::uint64_t bytes)> allocateVoxels;
};

// A format the loader knows: its name, whether a path looks like it, and how to read it.
struct VolumeFormat {
  std::string name;
  std::function<bool(const std::filesystem::path&)> matches;
  std::function<Volume(const std::filesystem::path&, const LoadOptions&)> load;
};

// Every registered format, in the order they are tried. Further formats are added here.
const std::vector<VolumeFormat>& volumeFormats();

// The format that would load `path`, or nullptr.
const VolumeFormat* findVolumeFormat(const std::filesystem::path& path);

// Whether `path`, every symbolic link resolved, lies inside the folder `root` or is the file `root` (the test
// LoadOptions::confineTo applies; for listings such as the server's scan of its data directory).
bool isWithinConfinement(const std::filesystem::path& path, const std::filesystem::path& root);

// Loads any supported file; throws VolumeError with the file name and the reason.
Volume loadVolume(const std::filesystem::path& path, const LoadOptions& options = {});

Volume loadNrrd(const std::filesystem::path& path, const LoadOptions& options = {});
// `path` is the raw data file or its `.json` sidecar (see README: dims, type, spacing, endian, byteOffset).
Volume loadRawWithSidecar(const std::filesystem::path& path, const LoadOptions& options = {});
// Resamples the active bounding box of a float grid into a dense float32 volume.
Volume loadOpenVdb(const std::filesystem::path& path, const LoadOptions& options = {});
// VTK XML ImageData: one scalar point-data array, appended raw or inline base64, optionally zlib-compressed.
Volume loadVti(const std::filesystem::path& path, const LoadOptions& options = {});
// MetaImage: a `.mhd` header with its data file beside it, or a single `.mha`; raw or zlib data.
Volume loadMetaImage(const std::filesystem::path& path, const LoadOptions& options = {});
// DICOM series: `path` is a folder of single-frame slices (or one slice in it); sorted by position along the
// slice normal, rescaled to float32 (Hounsfield units for CT).
Volume loadDicomSeries(const std::filesystem::path& path, const LoadOptions& options = {});
// DICOS CT images (NEMA IIC 1): one multi-frame file, or a folder of single- or multi-frame files; frames placed
// by the functional groups' or per-file positions, rescaled to float32 (Hounsfield units). See render/io/dicos.h.
Volume loadDicos(const std::filesystem::path& path, const LoadOptions& options = {});
// NIfTI-1 single files (.nii, .nii.gz), either byte order; scl_slope/scl_inter scaling gives float32.
Volume loadNifti(const std::filesystem::path& path, const LoadOptions& options = {});

}  // namespace unveil

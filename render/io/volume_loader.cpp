// The format registry: picks a loader by file name (and, for sidecars, by a peek at the content).
#include "render/io/volume_loader.h"

#include <exception>
#include <new>
#include <system_error>

#include "render/io/dicos.h"
#include "render/io/io_common.h"

namespace unveil {

namespace {

bool isRegularFile(const std::filesystem::path& path) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

bool looksLikeNrrd(const std::filesystem::path& path) {
  const std::string ext = detail::lowercaseExtension(path);
  return ext == ".nrrd" || ext == ".nhdr";
}

bool looksLikeRaw(const std::filesystem::path& path) {
  const std::string ext = detail::lowercaseExtension(path);
  if (ext == ".raw") {
    std::filesystem::path sidecar = path;
    sidecar += ".json";
    return isRegularFile(sidecar) || isRegularFile(std::filesystem::path(path).replace_extension(".json"));
  }
  if (ext == ".json") {
    // Other JSON files (transfer functions, scenes) may sit beside volumes: only a sidecar names "dims".
    try {
      detail::InputFile file = detail::openInput(path, LoadOptions{});
      const std::string text = detail::readSmallTextFile(file, LoadOptions::kDefaultMaxHeaderBytes, "sidecar");
      return text.find("\"dims\"") != std::string::npos;
    } catch (const VolumeError&) {
      return false;
    }
  }
  return false;
}

bool looksLikeVdb(const std::filesystem::path& path) { return detail::lowercaseExtension(path) == ".vdb"; }

bool looksLikeVti(const std::filesystem::path& path) { return detail::lowercaseExtension(path) == ".vti"; }

bool looksLikeMetaImage(const std::filesystem::path& path) {
  const std::string ext = detail::lowercaseExtension(path);
  return ext == ".mhd" || ext == ".mha";
}

bool looksLikeDicomSeries(const std::filesystem::path& path) {
  std::error_code ec;
  if (detail::lowercaseExtension(path) == ".dcm") return isRegularFile(path);
  if (!std::filesystem::is_directory(path, ec)) return false;
  // A folder is a series when it holds .dcm files; only the first entries are looked at, to keep probes cheap.
  constexpr int kProbeEntries = 256;
  int seen = 0;
  for (std::filesystem::directory_iterator it(path, ec), end; !ec && it != end && seen < kProbeEntries;
       it.increment(ec), ++seen) {
    if (detail::lowercaseExtension(it->path()) == ".dcm") return true;
  }
  return false;
}

bool looksLikeNifti(const std::filesystem::path& path) {
  const std::string ext = detail::lowercaseExtension(path);
  if (ext == ".nii") return true;
  return ext == ".gz" && detail::lowercaseExtension(path.stem()) == ".nii";
}

std::string supportedList() {
  std::string list;
  for (const auto& format : volumeFormats()) list += (list.empty() ? "" : ", ") + format.name;
  return list;
}

}  // namespace

const std::vector<VolumeFormat>& volumeFormats() {
  static const std::vector<VolumeFormat> kFormats = {
      {"nrrd", looksLikeNrrd, loadNrrd},
      {"raw", looksLikeRaw, loadRawWithSidecar},
      {"openvdb", looksLikeVdb, loadOpenVdb},
      {"vti", looksLikeVti, loadVti},
      {"metaimage", looksLikeMetaImage, loadMetaImage},
      // Before DICOM: DICOS files may carry the .dcm extension too; the probe reads their SOP Class UID.
      {"dicos", looksLikeDicos, loadDicos},
      {"dicom", looksLikeDicomSeries, loadDicomSeries},
      {"nifti", looksLikeNifti, loadNifti},
  };
  return kFormats;
}

const VolumeFormat* findVolumeFormat(const std::filesystem::path& path) {
  for (const auto& format : volumeFormats()) {
    try {
      if (format.matches(path)) return &format;
    } catch (const std::exception&) {
      // A probe that cannot even look at the file simply does not match.
    }
  }
  return nullptr;
}

bool isWithinConfinement(const std::filesystem::path& path, const std::filesystem::path& root) {
  LoadOptions options;
  options.confineTo = root;
  try {
    detail::checkConfined(path, options);
    return true;
  } catch (const VolumeError&) {
    return false;
  }
}

Volume loadVolume(const std::filesystem::path& path, const LoadOptions& options) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) detail::throwVolumeError(path, "file not found");
  // Before any probe reads the file: nothing outside the confinement is looked into.
  detail::checkConfined(path, options);
  const VolumeFormat* format = findVolumeFormat(path);
  if (!format) {
    detail::throwVolumeError(path, "unsupported format (known formats: " + supportedList() +
                                       "; a .raw file needs a .json sidecar beside it)");
  }
  if (!(options.maxExpansionRatio > 0.0)) detail::throwVolumeError(path, "maxExpansionRatio must be positive");
  try {
    return format->load(path, options);
  } catch (const VolumeError&) {
    throw;
  } catch (const std::bad_alloc&) {
    detail::throwVolumeError(path, "out of memory while loading");
  } catch (const std::exception& e) {
    detail::throwVolumeError(path, std::string("cannot load: ") + e.what());
  }
}

}  // namespace unveil

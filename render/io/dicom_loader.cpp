// DICOM series reader (through GDCM): one folder of single-frame slices, sorted by position, in Hounsfield units.
#include <gdcmByteValue.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmPixelFormat.h>
#include <gdcmExplicitDataElement.h>
#include <gdcmFile.h>
#include <gdcmImplicitDataElement.h>
#include <gdcmTrace.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "render/io/dicom_length_check.h"
#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::SampleType;
using detail::throwVolumeError;

// Direction cosines and spacings of different slices must agree to this much.
constexpr double kGeometryTolerance = 1e-4;
// A gap may differ from the median gap by this fraction before the series counts as uneven (a missing slice
// doubles a gap, so this catches it while allowing rounding in the written positions).
constexpr double kGapTolerance = 0.1;

using Vec3d = std::array<double, 3>;

struct SliceInfo {
  std::filesystem::path path;
  unsigned columns = 0, rows = 0;
  SampleType type = SampleType::kUint16;
  Vec3d position{};
  std::array<double, 6> orientation{};
  double spacingX = 1, spacingY = 1;
  double slope = 1, intercept = 0;
  double distance = 0;  // position along the slice normal
  std::uint64_t fileBytes = 0;
  // The attributes that say what the values mean, for the provenance (the material calibration reads them).
  std::vector<std::pair<std::string, std::string>> metadata;
};

std::string fileName(const std::filesystem::path& path) { return path.filename().string(); }

// A short string attribute of the data set, trimmed of DICOM's padding; empty when absent or not short text.
std::string stringAttribute(const gdcm::DataSet& dataSet, std::uint16_t group, std::uint16_t element) {
  constexpr std::size_t kMaxAttributeBytes = 256;
  const gdcm::Tag tag(group, element);
  if (!dataSet.FindDataElement(tag)) return {};
  const gdcm::ByteValue* value = dataSet.GetDataElement(tag).GetByteValue();
  if (!value || value->GetLength() > kMaxAttributeBytes) return {};
  std::string text(value->GetPointer(), value->GetLength());
  while (!text.empty() && (text.back() == ' ' || text.back() == '\0')) text.pop_back();
  const std::size_t start = text.find_first_not_of(' ');
  return start == std::string::npos ? std::string() : text.substr(start);
}

std::string formatMm(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3f", v);
  return text;
}

bool hasDicomExtension(const std::filesystem::path& path) { return detail::lowercaseExtension(path) == ".dcm"; }

// The slice files of a folder: every `.dcm` file, or, when there is none, every regular file that is not hidden.
std::vector<std::filesystem::path> sliceFiles(const std::filesystem::path& folder, int maxSlices) {
  std::vector<std::filesystem::path> dcm, other;
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec)) throwVolumeError(folder, "not a folder of DICOM slices");
  std::filesystem::directory_iterator it(folder, ec);
  if (ec) throwVolumeError(folder, "cannot list the folder: " + ec.message());
  for (const auto& entry : it) {
    if (!entry.is_regular_file(ec)) continue;
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] == '.') continue;
    (hasDicomExtension(entry.path()) ? dcm : other).push_back(entry.path());
    if (dcm.size() + other.size() > static_cast<std::size_t>(maxSlices)) {
      throwVolumeError(folder, "more than " + std::to_string(maxSlices) + " files: not one series");
    }
  }
  auto files = dcm.empty() ? other : dcm;
  if (files.empty()) throwVolumeError(folder, "the folder holds no DICOM files");
  std::sort(files.begin(), files.end());
  return files;
}

std::optional<SampleType> sampleTypeOf(const gdcm::PixelFormat& format) {
  switch (format.GetScalarType()) {
    case gdcm::PixelFormat::UINT8: return SampleType::kUint8;
    case gdcm::PixelFormat::INT8: return SampleType::kInt8;
    case gdcm::PixelFormat::UINT16: return SampleType::kUint16;
    case gdcm::PixelFormat::INT16: return SampleType::kInt16;
    case gdcm::PixelFormat::UINT32: return SampleType::kUint32;
    case gdcm::PixelFormat::INT32: return SampleType::kInt32;
    default: return std::nullopt;
  }
}


// Reads one file; `pixels` receives the stored values when it is non-null (checked against the expected size).
SliceInfo readSlice(const std::filesystem::path& path, const LoadOptions& options, std::vector<char>* pixels) {
  detail::InputFile input = detail::openInput(path, options);
  const std::uint64_t fileSize = input.size();
  // GDCM reads the whole file, pixels included, into memory: the file must be no larger than the largest slice
  // the limits allow (32-bit samples) plus a header, and fit the memory budget.
  const auto maxSide = static_cast<std::uint64_t>(std::max(options.limits.maxDimension, 1));
  const std::uint64_t maxFileBytes = maxSide * maxSide * 4 + options.maxHeaderBytes;
  if (fileSize > maxFileBytes) {
    throwVolumeError(path, "is " + std::to_string(fileSize) + " bytes, more than one slice within the limits can take (" +
                               std::to_string(maxFileBytes) + ")");
  }
  if (options.memoryBudgetBytes && fileSize > *options.memoryBudgetBytes) {
    detail::throwVolumeMemoryError(path, "is " + std::to_string(fileSize) + " bytes, more than the " +
                               std::to_string(*options.memoryBudgetBytes) + " bytes of memory left for volumes");
  }
  detail::checkDicomElementLengths(input.stream(), fileSize, path, "DICOM image", true);
  input.stream().clear();
  input.stream().seekg(0);
  gdcm::ImageReader reader;
  reader.SetStream(input.stream());
  if (!reader.Read()) throwVolumeError(path, "not a readable DICOM image (missing, damaged or truncated)");
  const gdcm::Image& image = reader.GetImage();
  SliceInfo slice;
  slice.path = path;
  slice.fileBytes = fileSize;
  if (image.GetNumberOfDimensions() == 3 && image.GetDimension(2) != 1) {
    throwVolumeError(path, "multi-frame images are not supported (one slice per file)");
  }
  slice.columns = image.GetDimension(0);
  slice.rows = image.GetDimension(1);
  if (slice.columns < 1 || slice.rows < 1 || slice.columns > static_cast<unsigned>(options.limits.maxDimension) ||
      slice.rows > static_cast<unsigned>(options.limits.maxDimension)) {
    throwVolumeError(path, "slice size " + std::to_string(slice.columns) + "x" + std::to_string(slice.rows) +
                               " is outside the limits");
  }
  const gdcm::PixelFormat& format = image.GetPixelFormat();
  if (format.GetSamplesPerPixel() != 1) throwVolumeError(path, "colour images are not supported (one sample per pixel)");
  const auto type = sampleTypeOf(format);
  if (!type) throwVolumeError(path, std::string("unsupported pixel type ") + format.GetScalarTypeAsString());
  slice.type = *type;
  const double* origin = image.GetOrigin();
  const double* cosines = image.GetDirectionCosines();
  const double* spacing = image.GetSpacing();
  for (int i = 0; i < 3; ++i) slice.position[static_cast<std::size_t>(i)] = origin[i];
  for (int i = 0; i < 6; ++i) slice.orientation[static_cast<std::size_t>(i)] = cosines[i];
  slice.spacingX = spacing[0];
  slice.spacingY = spacing[1];
  slice.slope = image.GetSlope();
  slice.intercept = image.GetIntercept();
  {
    const gdcm::DataSet& dataSet = reader.GetFile().GetDataSet();
    const struct {
      const char* key;
      std::uint16_t group, element;
    } kAttributes[] = {{"SOPClassUID", 0x0008, 0x0016}, {"SOPInstanceUID", 0x0008, 0x0018},
                       {"Modality", 0x0008, 0x0060}, {"RescaleType", 0x0028, 0x1054}};
    for (const auto& a : kAttributes) {
      const std::string value = stringAttribute(dataSet, a.group, a.element);
      if (!value.empty()) slice.metadata.emplace_back(a.key, value);
    }
    slice.metadata.emplace_back("RescaleSlope", std::to_string(slice.slope));
    slice.metadata.emplace_back("RescaleIntercept", std::to_string(slice.intercept));
    slice.metadata.emplace_back("BitsStored", std::to_string(format.GetBitsStored()));
    slice.metadata.emplace_back("PixelRepresentation", std::to_string(format.GetPixelRepresentation()));
  }
  for (const double v : {slice.spacingX, slice.spacingY, slice.slope, slice.intercept}) {
    if (!std::isfinite(v)) throwVolumeError(path, "non-finite pixel spacing or rescale values");
  }
  if (!(slice.spacingX > 0) || !(slice.spacingY > 0)) throwVolumeError(path, "PixelSpacing must be positive");
  const std::uint64_t expected =
      static_cast<std::uint64_t>(slice.columns) * slice.rows * detail::sampleTypeBytes(slice.type);
  // GDCM accepts a file cut inside its pixel data (it keeps what is there), so the stored length is checked
  // here, in the first pass already: native pixel data must hold the whole slice.
  if (const gdcm::ByteValue* stored = image.GetDataElement().GetByteValue()) {
    // The lengths the file's elements claim must fit in the file (GDCM itself reads a cut file without complaint).
    std::uint64_t claimed = 0;
    if (!image.GetTransferSyntax().IsEncapsulated()) {
      const gdcm::File& file = reader.GetFile();
      const gdcm::VL dataLength = image.GetTransferSyntax().IsImplicit()
                                      ? file.GetDataSet().GetLength<gdcm::ImplicitDataElement>()
                                      : file.GetDataSet().GetLength<gdcm::ExplicitDataElement>();
      claimed = static_cast<std::uint64_t>(file.GetHeader().GetFullLength()) + static_cast<std::uint64_t>(dataLength);
    }
    if (stored->GetLength() < expected || fileSize < expected || claimed > fileSize) {
      throwVolumeError(path, "pixel data is truncated: the elements need " + std::to_string(claimed) +
                                 " bytes, the file has " + std::to_string(fileSize));
    }
  } else if (static_cast<double>(expected) > options.maxExpansionRatio * static_cast<double>(fileSize)) {
    // Compressed pixel data are decoded in the second pass, after the volume is allocated: a slice that would
    // have to expand beyond the ratio is refused now.
    throwVolumeError(path, "compressed pixel data of " + std::to_string(fileSize) + " bytes cannot hold a " +
                               std::to_string(slice.columns) + "x" + std::to_string(slice.rows) +
                               " slice within the allowed expansion ratio");
  }
  if (pixels) {
    if (image.GetBufferLength() != expected) {
      throwVolumeError(path, "pixel data size " + std::to_string(image.GetBufferLength()) + " differs from the " +
                                 std::to_string(expected) + " bytes its size and type call for");
    }
    pixels->resize(static_cast<std::size_t>(expected));
    if (!image.GetBuffer(pixels->data())) throwVolumeError(path, "cannot decode the pixel data (damaged or truncated)");
  }
  return slice;
}

Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

}  // namespace

Volume loadDicomSeries(const std::filesystem::path& path, const LoadOptions& options) {
  std::error_code ec;
  const std::filesystem::path folder = std::filesystem::is_directory(path, ec) ? path : path.parent_path();
  gdcm::Trace::WarningOff();
  // The folder itself must lie inside the confinement; each slice is checked again as it is opened.
  detail::checkConfined(folder, options);
  const auto files = sliceFiles(folder, options.limits.maxDimension);

  // Pass 1: geometry of every slice, so the whole series is checked before the volume is allocated.
  std::vector<SliceInfo> slices;
  slices.reserve(files.size());
  for (const auto& file : files) {
    try {
      slices.push_back(readSlice(file, options, nullptr));
    } catch (const VolumeError&) {
      throw;
    } catch (const std::exception& e) {
      throwVolumeError(file, std::string("cannot read the DICOM file: ") + e.what());
    }
  }
  const SliceInfo& first = slices.front();
  for (const auto& s : slices) {
    if (s.columns != first.columns || s.rows != first.rows) {
      throwVolumeError(folder, "slices differ in size: " + fileName(first.path) + " is " +
                                   std::to_string(first.columns) + "x" + std::to_string(first.rows) + ", " +
                                   fileName(s.path) + " is " + std::to_string(s.columns) + "x" +
                                   std::to_string(s.rows));
    }
    if (s.type != first.type) {
      throwVolumeError(folder, "slices differ in pixel type: " + fileName(first.path) + " and " + fileName(s.path));
    }
    for (std::size_t i = 0; i < 6; ++i) {
      if (std::abs(s.orientation[i] - first.orientation[i]) > kGeometryTolerance) {
        throwVolumeError(folder, "slices differ in ImageOrientationPatient: " + fileName(first.path) + " and " +
                                     fileName(s.path));
      }
    }
    if (std::abs(s.spacingX - first.spacingX) > kGeometryTolerance ||
        std::abs(s.spacingY - first.spacingY) > kGeometryTolerance) {
      throwVolumeError(folder, "slices differ in PixelSpacing: " + fileName(first.path) + " and " + fileName(s.path));
    }
  }
  const Vec3d rowDir{first.orientation[0], first.orientation[1], first.orientation[2]};
  const Vec3d colDir{first.orientation[3], first.orientation[4], first.orientation[5]};
  const Vec3d normal = cross(rowDir, colDir);
  const double normalLength = std::sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2]);
  if (!(normalLength > 0.5)) throwVolumeError(first.path, "ImageOrientationPatient is degenerate");
  for (auto& s : slices) {
    s.distance = (s.position[0] * normal[0] + s.position[1] * normal[1] + s.position[2] * normal[2]) / normalLength;
  }
  std::stable_sort(slices.begin(), slices.end(),
                   [](const SliceInfo& a, const SliceInfo& b) { return a.distance < b.distance; });

  // Gaps between neighbours: none may be zero, and all must match the median one.
  double sliceSpacing = 1.0;
  if (slices.size() > 1) {
    std::vector<double> gaps;
    for (std::size_t i = 1; i < slices.size(); ++i) gaps.push_back(slices[i].distance - slices[i - 1].distance);
    for (std::size_t i = 0; i < gaps.size(); ++i) {
      if (gaps[i] < 1e-3) {
        throwVolumeError(folder, "duplicated slice position " + formatMm(slices[i].distance) + " mm: " +
                                     fileName(slices[i].path) + " and " + fileName(slices[i + 1].path));
      }
    }
    std::vector<double> sorted = gaps;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    for (std::size_t i = 0; i < gaps.size(); ++i) {
      if (std::abs(gaps[i] - median) > kGapTolerance * median) {
        throwVolumeError(folder, "uneven slice gap of " + formatMm(gaps[i]) + " mm between " +
                                     fileName(slices[i].path) + " (" + formatMm(slices[i].distance) + " mm) and " +
                                     fileName(slices[i + 1].path) + " (" + formatMm(slices[i + 1].distance) +
                                     " mm); the other slices are " + formatMm(median) +
                                     " mm apart (a missing slice?)");
      }
    }
    sliceSpacing = (slices.back().distance - slices.front().distance) / static_cast<double>(gaps.size());
  }

  const Vec3i dims{static_cast<int>(first.columns), static_cast<int>(first.rows), static_cast<int>(slices.size())};
  // Beside the volume: GDCM's copy of one slice file and the slice's decoded pixels.
  std::uint64_t largestFile = 0;
  for (const auto& s : slices) largestFile = std::max(largestFile, s.fileBytes);
  const std::uint64_t sliceBytes =
      static_cast<std::uint64_t>(first.columns) * first.rows * detail::sampleTypeBytes(first.type);
  Volume volume = detail::allocateVolume(folder, VoxelType::kFloat32, dims,
                                         Vec3f{static_cast<float>(first.spacingX), static_cast<float>(first.spacingY),
                                               static_cast<float>(sliceSpacing)},
                                         options, largestFile + sliceBytes);

  // Pass 2: pixels, slice by slice, rescaled to float32 (Hounsfield units for CT).
  const std::size_t perSlice = static_cast<std::size_t>(first.columns) * first.rows;
  std::vector<char> pixels;
  float* out = volume.voxels<float>();
  for (std::size_t k = 0; k < slices.size(); ++k) {
    SliceInfo again;
    try {
      again = readSlice(slices[k].path, options, &pixels);
    } catch (const VolumeError&) {
      throw;
    } catch (const std::exception& e) {
      throwVolumeError(slices[k].path, std::string("cannot read the DICOM file: ") + e.what());
    }
    if (again.columns != first.columns || again.rows != first.rows || again.type != first.type) {
      throwVolumeError(slices[k].path, "the file changed while the series was loading");
    }
    float* dst = out + k * perSlice;
    const double slope = again.slope, intercept = again.intercept;
    if (!detail::rescaleSamples(again.type, pixels.data(), dst, perSlice, slope, intercept)) {
      throwVolumeError(slices[k].path, "unsupported pixel type");
    }
  }

  volume.name = folder.filename().string();
  volume.provenance.format = "dicom";
  volume.provenance.source = folder.string();
  volume.provenance.originalType = detail::sampleTypeName(first.type);
  volume.provenance.metadata = first.metadata;
  volume.computeValueRange();
  return volume;
}

}  // namespace unveil

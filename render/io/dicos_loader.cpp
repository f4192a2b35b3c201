// DICOS CT reader (through GDCM): multi-frame objects placed by their functional groups, and series of files,
// sorted along the slice normal and rescaled to float32 in the stored units (Hounsfield units for CT).
#include <gdcmByteValue.h>
#include <gdcmExplicitDataElement.h>
#include <gdcmImage.h>
#include <gdcmImplicitDataElement.h>
#include <gdcmFile.h>
#include <gdcmPixelFormat.h>
#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <optional>
#include <set>
#include <string>
#include <system_error>
#include <vector>

#include "render/io/dicom_elements.h"
#include "render/io/dicos.h"
#include "render/io/dicom_length_check.h"
#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::DicomSequence;
using detail::SampleType;
using detail::throwVolumeError;
using Vec3d = std::array<double, 3>;

// Direction cosines and pixel spacings of different frames must agree to this much; a gap may differ from the
// median gap by this share (a missing frame doubles one).
constexpr double kGeometryTolerance = 1e-4;
constexpr double kGapTolerance = 0.1;
constexpr std::size_t kMaxTextBytes = DicosLimits::kMaxTextBytes;
// Folder entries looked at when probing whether a folder holds DICOS files.
constexpr int kProbeEntries = 256;

const gdcm::Tag kSopClassUid(0x0008, 0x0016), kSopInstanceUid(0x0008, 0x0018), kModality(0x0008, 0x0060);
const gdcm::Tag kStudyInstanceUid(0x0020, 0x000d), kSeriesInstanceUid(0x0020, 0x000e), kFrameOfReferenceUid(0x0020, 0x0052);
const gdcm::Tag kRows(0x0028, 0x0010), kColumns(0x0028, 0x0011), kNumberOfFrames(0x0028, 0x0008);
const gdcm::Tag kSamplesPerPixel(0x0028, 0x0002), kBitsAllocated(0x0028, 0x0100), kBitsStored(0x0028, 0x0101);
const gdcm::Tag kPixelRepresentation(0x0028, 0x0103);
const gdcm::Tag kPixelSpacing(0x0028, 0x0030), kSliceThickness(0x0018, 0x0050), kSpacingBetweenSlices(0x0018, 0x0088);
const gdcm::Tag kImagePosition(0x0020, 0x0032), kImageOrientation(0x0020, 0x0037);
const gdcm::Tag kRescaleIntercept(0x0028, 0x1052), kRescaleSlope(0x0028, 0x1053), kRescaleType(0x0028, 0x1054);
const gdcm::Tag kSharedGroups(0x5200, 0x9229), kPerFrameGroups(0x5200, 0x9230);
const gdcm::Tag kPixelMeasures(0x0028, 0x9110), kPlanePosition(0x0020, 0x9113), kPlaneOrientation(0x0020, 0x9116);
const gdcm::Tag kPixelValueTransformation(0x0028, 0x9145);
const gdcm::Tag kPixelData(0x7fe0, 0x0010);

std::string fileName(const std::filesystem::path& path) { return path.filename().string(); }

std::string formatMm(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3f", v);
  return text;
}

bool isDicosSop(const std::string& uid) { return uid.rfind(kDicosSopClassPrefix, 0) == 0; }

// One frame of the series: where it lies and how its values scale.
struct Frame {
  std::size_t file = 0;
  std::uint32_t index = 0;  // within its file
  std::optional<Vec3d> position;
  std::array<double, 6> orientation{1, 0, 0, 0, 1, 0};
  double spacingX = 1, spacingY = 1;
  std::optional<double> sliceSpacing;  // SpacingBetweenSlices, else SliceThickness
  double slope = 1, intercept = 0;
  std::string rescaleType;
  double distance = 0;
  std::size_t stored = 0;  // order in which the files and frames hold it
};

struct FileInfo {
  std::filesystem::path path;
  unsigned rows = 0, columns = 0;
  std::uint32_t frames = 1;
  SampleType type = SampleType::kUint16;
  unsigned bitsAllocated = 16;
  unsigned bitsStored = 16;
  bool isSigned = false;
  std::vector<std::pair<std::string, std::string>> metadata;
};

// The first item of `macro` in the frame's own group, else in the shared group.
struct Groups {
  const gdcm::DataSet& top;
  const gdcm::DataSet* shared;
  const gdcm::DataSet* perFrame;
};

template <typename Read>
auto fromGroups(const Groups& g, const gdcm::Tag& macro, Read read) -> decltype(read(g.top)) {
  for (const gdcm::DataSet* group : {g.perFrame, g.shared}) {
    if (!group) continue;
    const DicomSequence sq(*group, macro);
    if (sq.size() > 0) {
      if (auto v = read(sq.item(0))) return v;
    }
  }
  return read(g.top);
}

std::optional<double> firstNumber(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  const auto v = detail::dicomNumbers(ds, tag, 1);
  if (!v) return std::nullopt;
  return v->front();
}

std::uint32_t requireUnsignedShort(const gdcm::DataSet& ds, const gdcm::Tag& tag, const std::filesystem::path& path,
                                   const char* name) {
  const auto v = detail::dicomUnsignedShorts(ds, tag, 1);
  if (!v) throwVolumeError(path, std::string("missing or malformed ") + name);
  return v->front();
}

// Reads everything but the pixel data: the geometry of the file's frames, checked against the limits and the file's
// own size before anything is allocated.
FileInfo readFrames(const std::filesystem::path& path, std::size_t fileIndex, const LoadOptions& options,
                    std::vector<Frame>& frames, bool allowOtherSop) {
  detail::InputFile input = detail::openInput(path, options);
  const std::uint64_t fileSize = input.size();
  if (fileSize > options.limits.maxBytes + DicosLimits::kMetadataAllowanceBytes) {
    throwVolumeError(path, "file of " + std::to_string(fileSize) + " bytes exceeds the size limit");
  }
  detail::checkDicomElementLengths(input.stream(), fileSize, path, "DICOS file");
  input.stream().clear();
  input.stream().seekg(0);
  gdcm::Reader reader;
  reader.SetStream(input.stream());
  if (!reader.ReadUpToTag(kPixelData, std::set<gdcm::Tag>{})) {
    throwVolumeError(path, "not a readable DICOS file (missing, damaged or truncated)");
  }
  const gdcm::File& file = reader.GetFile();
  if (file.GetHeader().GetDataSetTransferSyntax().GetSwapCode() == gdcm::SwapCode::BigEndian) {
    throwVolumeError(path, "big-endian transfer syntax is not supported");
  }
  const gdcm::DataSet& ds = file.GetDataSet();
  FileInfo info;
  info.path = path;
  const std::string sop = detail::dicomText(ds, kSopClassUid, kMaxTextBytes).value_or("");
  if (sop != kDicosCtImageStorage && sop != kEnhancedCtImageStorage) {
    if (allowOtherSop) return info;
    if (sop == kDicosThreatDetectionReportStorage) {
      throwVolumeError(path, "a DICOS Threat Detection Report, not an image (read it with readThreatDetectionReport)");
    }
    throwVolumeError(path, "SOP Class UID '" + sop + "' is not DICOS CT Image Storage (" + std::string(kDicosCtImageStorage) +
                               ") nor DICOM Enhanced CT Image Storage (" + std::string(kEnhancedCtImageStorage) + ")");
  }
  info.rows = requireUnsignedShort(ds, kRows, path, "Rows");
  info.columns = requireUnsignedShort(ds, kColumns, path, "Columns");
  const unsigned samples = ds.FindDataElement(kSamplesPerPixel) ? requireUnsignedShort(ds, kSamplesPerPixel, path, "SamplesPerPixel") : 1;
  const unsigned bits = requireUnsignedShort(ds, kBitsAllocated, path, "BitsAllocated");
  info.bitsAllocated = bits;
  info.bitsStored = ds.FindDataElement(kBitsStored) ? requireUnsignedShort(ds, kBitsStored, path, "BitsStored") : bits;
  info.isSigned = ds.FindDataElement(kPixelRepresentation) &&
                  requireUnsignedShort(ds, kPixelRepresentation, path, "PixelRepresentation") == 1;
  if (samples != 1) throwVolumeError(path, "SamplesPerPixel " + std::to_string(samples) + ": only one sample per pixel is supported");
  switch (bits) {
    case 8: info.type = info.isSigned ? SampleType::kInt8 : SampleType::kUint8; break;
    case 16: info.type = info.isSigned ? SampleType::kInt16 : SampleType::kUint16; break;
    case 32: info.type = info.isSigned ? SampleType::kInt32 : SampleType::kUint32; break;
    default: throwVolumeError(path, "BitsAllocated " + std::to_string(bits) + " is not 8, 16 or 32");
  }
  if (info.bitsStored < 1 || info.bitsStored > bits) throwVolumeError(path, "BitsStored " + std::to_string(info.bitsStored) + " is out of range");
  if (ds.FindDataElement(kNumberOfFrames)) {
    const auto n = firstNumber(ds, kNumberOfFrames);
    if (!n || *n < 1 || *n != std::floor(*n)) throwVolumeError(path, "NumberOfFrames is not a positive integer");
    if (*n > options.limits.maxDimension) {
      char text[48];
      std::snprintf(text, sizeof text, "%.0f", *n);
      throwVolumeError(path, std::string("NumberOfFrames ") + text + " exceeds the limit of " +
                                 std::to_string(options.limits.maxDimension));
    }
    info.frames = static_cast<std::uint32_t>(*n);
  }
  const int maxDim = options.limits.maxDimension;
  if (info.rows < 1 || info.columns < 1 || info.rows > static_cast<unsigned>(maxDim) || info.columns > static_cast<unsigned>(maxDim)) {
    throwVolumeError(path, "frame size " + std::to_string(info.columns) + "x" + std::to_string(info.rows) + " is outside the limits");
  }
  // Before any pixel is decoded: the frames' bytes must fit the volume limit, and uncompressed ones the file.
  const std::uint64_t frameBytes = static_cast<std::uint64_t>(info.rows) * info.columns * detail::sampleTypeBytes(info.type);
  const std::uint64_t pixelBytes = frameBytes * info.frames;
  if (pixelBytes > options.limits.maxBytes) {
    throwVolumeError(path, std::to_string(info.frames) + " frames of " + std::to_string(info.columns) + "x" +
                               std::to_string(info.rows) + " exceed the volume size limit");
  }
  if (!file.GetHeader().GetDataSetTransferSyntax().IsEncapsulated() && pixelBytes > fileSize) {
    throwVolumeError(path, "pixel data is truncated: " + std::to_string(info.frames) + " frames need " +
                               std::to_string(pixelBytes) + " bytes, the file has " + std::to_string(fileSize));
  }

  const DicomSequence shared(ds, kSharedGroups), perFrame(ds, kPerFrameGroups);
  if (perFrame.size() != 0 && perFrame.size() != info.frames) {
    throwVolumeError(path, "Per-frame Functional Groups Sequence has " + std::to_string(perFrame.size()) + " items for " +
                               std::to_string(info.frames) + " frames");
  }
  for (std::uint32_t k = 0; k < info.frames; ++k) {
    const Groups g{ds, shared.size() > 0 ? &shared.item(0) : nullptr, perFrame.size() > 0 ? &perFrame.item(k) : nullptr};
    Frame f;
    f.file = fileIndex;
    f.index = k;
    const auto position = fromGroups(g, kPlanePosition, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kImagePosition, 3); });
    if (position) {
      if (position->size() != 3) throwVolumeError(path, "frame " + std::to_string(k) + ": ImagePositionPatient needs 3 values");
      f.position = Vec3d{(*position)[0], (*position)[1], (*position)[2]};
    }
    const auto orientation = fromGroups(g, kPlaneOrientation, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kImageOrientation, 6); });
    if (orientation) {
      if (orientation->size() != 6) throwVolumeError(path, "frame " + std::to_string(k) + ": ImageOrientationPatient needs 6 values");
      for (std::size_t i = 0; i < 6; ++i) f.orientation[i] = (*orientation)[i];
    }
    const auto spacing = fromGroups(g, kPixelMeasures, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kPixelSpacing, 2); });
    if (!spacing || spacing->size() != 2) throwVolumeError(path, "frame " + std::to_string(k) + ": missing or malformed PixelSpacing");
    // PixelSpacing is (between rows, between columns): y first.
    f.spacingY = (*spacing)[0];
    f.spacingX = (*spacing)[1];
    if (!(f.spacingX > 0) || !(f.spacingY > 0) || f.spacingX > 1e6 || f.spacingY > 1e6) {
      throwVolumeError(path, "frame " + std::to_string(k) + ": PixelSpacing must be positive");
    }
    auto between = fromGroups(g, kPixelMeasures, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kSpacingBetweenSlices, 1); });
    if (!between) between = fromGroups(g, kPixelMeasures, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kSliceThickness, 1); });
    if (between && between->front() > 0 && between->front() < 1e6) f.sliceSpacing = between->front();
    const auto slope = fromGroups(g, kPixelValueTransformation, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kRescaleSlope, 1); });
    const auto intercept = fromGroups(g, kPixelValueTransformation, [&](const gdcm::DataSet& s) { return detail::dicomNumbers(s, kRescaleIntercept, 1); });
    const auto type = fromGroups(g, kPixelValueTransformation, [&](const gdcm::DataSet& s) { return detail::dicomText(s, kRescaleType, kMaxTextBytes); });
    f.slope = slope ? slope->front() : 1.0;
    f.intercept = intercept ? intercept->front() : 0.0;
    if (f.slope == 0.0) throwVolumeError(path, "frame " + std::to_string(k) + ": RescaleSlope is zero");
    f.rescaleType = type.value_or("");
    frames.push_back(f);
  }
  info.metadata.emplace_back("SOPClassUID", sop);
  for (const auto& [key, tag] : {std::pair{"SOPInstanceUID", kSopInstanceUid}, std::pair{"Modality", kModality},
                                 std::pair{"StudyInstanceUID", kStudyInstanceUid}, std::pair{"SeriesInstanceUID", kSeriesInstanceUid},
                                 std::pair{"FrameOfReferenceUID", kFrameOfReferenceUid}}) {
    const auto v = detail::dicomText(ds, tag, kMaxTextBytes);
    if (v && !v->empty()) info.metadata.emplace_back(key, *v);
  }
  return info;
}

std::vector<std::filesystem::path> dicosFiles(const std::filesystem::path& folder, int maxFiles) {
  std::vector<std::filesystem::path> dcs, other;
  std::error_code ec;
  std::filesystem::directory_iterator it(folder, ec);
  if (ec) throwVolumeError(folder, "cannot list the folder: " + ec.message());
  for (const auto& entry : it) {
    if (!entry.is_regular_file(ec)) continue;
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] == '.') continue;
    const std::string ext = detail::lowercaseExtension(entry.path());
    (ext == ".dcs" ? dcs : other).push_back(entry.path());
    if (dcs.size() + other.size() > static_cast<std::size_t>(maxFiles)) {
      throwVolumeError(folder, "more than " + std::to_string(maxFiles) + " files: not one scan");
    }
  }
  auto files = dcs.empty() ? other : dcs;
  if (files.empty()) throwVolumeError(folder, "the folder holds no DICOS files");
  std::sort(files.begin(), files.end());
  return files;
}

Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

}  // namespace

std::string peekSopClassUid(const std::filesystem::path& file) {
  gdcm::Trace::WarningOff();
  // GDCM allocates what an element claims even while it reads only up to a tag: the lengths are walked first, and a
  // file that fails the walk is no DICOS file (its own loader says why).
  std::optional<detail::InputFile> input;
  try {
    input.emplace(detail::openInput(file, LoadOptions{}));
    detail::checkDicomElementLengths(input->stream(), input->size(), file, "DICOS file");
  } catch (const VolumeError&) {
    return {};
  }
  input->stream().clear();
  input->stream().seekg(0);
  gdcm::Reader reader;
  reader.SetStream(input->stream());
  // Everything up to and including the SOP Class UID; nothing large comes before it.
  if (!reader.ReadUpToTag(gdcm::Tag(0x0008, 0x0017), std::set<gdcm::Tag>{})) return {};
  return detail::dicomText(reader.GetFile().GetDataSet(), kSopClassUid, kMaxTextBytes).value_or("");
}

bool looksLikeDicos(const std::filesystem::path& path) {
  std::error_code ec;
  const std::string ext = detail::lowercaseExtension(path);
  if (std::filesystem::is_regular_file(path, ec)) {
    if (ext == ".dcs") return true;
    if (ext != ".dcm") return false;
    const std::string sop = peekSopClassUid(path);
    return isDicosSop(sop) || sop == kEnhancedCtImageStorage;
  }
  if (!std::filesystem::is_directory(path, ec)) return false;
  std::filesystem::path firstDcm;
  int seen = 0;
  for (std::filesystem::directory_iterator it(path, ec), end; !ec && it != end && seen < kProbeEntries; it.increment(ec), ++seen) {
    const std::string e = detail::lowercaseExtension(it->path());
    if (e == ".dcs") return true;
    if (e == ".dcm" && (firstDcm.empty() || it->path() < firstDcm)) firstDcm = it->path();
  }
  if (firstDcm.empty()) return false;
  const std::string sop = peekSopClassUid(firstDcm);
  // A folder of one Enhanced CT file (an upload of one DICOM file is kept so): its frames, as DICOS's.
  return isDicosSop(sop) || (sop == kEnhancedCtImageStorage && seen == 1);
}

Volume loadDicos(const std::filesystem::path& path, const LoadOptions& options) {
  gdcm::Trace::WarningOff();
  std::error_code ec;
  const bool folder = std::filesystem::is_directory(path, ec);
  const std::vector<std::filesystem::path> candidates = folder ? dicosFiles(path, options.limits.maxDimension)
                                                                : std::vector<std::filesystem::path>{path};

  // Pass 1: every frame's geometry, before the volume is allocated. In a folder, files of other DICOS classes
  // (the reports beside a scan) are passed over.
  std::vector<Frame> frames;
  std::vector<FileInfo> files;
  for (const auto& file : candidates) {
    try {
      FileInfo info = readFrames(file, files.size(), options, frames, folder);
      if (info.rows == 0) continue;  // another SOP class, in a folder
      files.push_back(std::move(info));
    } catch (const VolumeError&) {
      throw;
    } catch (const std::exception& e) {
      throwVolumeError(file, std::string("cannot read the DICOS file: ") + e.what());
    }
    if (frames.size() > static_cast<std::size_t>(options.limits.maxDimension)) {
      throwVolumeError(path, "more than " + std::to_string(options.limits.maxDimension) + " frames");
    }
  }
  if (files.empty()) throwVolumeError(path, "holds no DICOS CT image");
  const FileInfo& firstFile = files.front();
  for (const FileInfo& f : files) {
    if (f.rows != firstFile.rows || f.columns != firstFile.columns || f.type != firstFile.type) {
      throwVolumeError(path, "files differ in frame size or pixel type: " + fileName(firstFile.path) + " and " + fileName(f.path));
    }
  }
  for (std::size_t i = 0; i < frames.size(); ++i) frames[i].stored = i;
  const Frame& first = frames.front();
  for (const Frame& f : frames) {
    for (std::size_t i = 0; i < 6; ++i) {
      if (std::abs(f.orientation[i] - first.orientation[i]) > kGeometryTolerance) {
        throwVolumeError(path, "frames differ in ImageOrientationPatient (" + fileName(files[f.file].path) + " frame " +
                                   std::to_string(f.index) + ")");
      }
    }
    if (std::abs(f.spacingX - first.spacingX) > kGeometryTolerance || std::abs(f.spacingY - first.spacingY) > kGeometryTolerance) {
      throwVolumeError(path, "frames differ in PixelSpacing (" + fileName(files[f.file].path) + " frame " + std::to_string(f.index) + ")");
    }
    if (f.position.has_value() != first.position.has_value()) {
      throwVolumeError(path, "some frames have an ImagePositionPatient and others none");
    }
  }
  const Vec3d rowDir{first.orientation[0], first.orientation[1], first.orientation[2]};
  const Vec3d colDir{first.orientation[3], first.orientation[4], first.orientation[5]};
  const Vec3d normal = cross(rowDir, colDir);
  const double normalLength = std::sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2]);
  if (!(normalLength > 0.5)) throwVolumeError(path, "ImageOrientationPatient is degenerate");

  double sliceSpacing = 1.0;
  if (first.position) {
    for (Frame& f : frames) {
      f.distance = ((*f.position)[0] * normal[0] + (*f.position)[1] * normal[1] + (*f.position)[2] * normal[2]) / normalLength;
    }
    std::stable_sort(frames.begin(), frames.end(), [](const Frame& a, const Frame& b) { return a.distance < b.distance; });
    if (frames.size() > 1) {
      std::vector<double> gaps;
      for (std::size_t i = 1; i < frames.size(); ++i) gaps.push_back(frames[i].distance - frames[i - 1].distance);
      for (std::size_t i = 0; i < gaps.size(); ++i) {
        if (gaps[i] < 1e-3) {
          throwVolumeError(path, "two frames at position " + formatMm(frames[i].distance) + " mm (" +
                                     fileName(files[frames[i].file].path) + " frame " + std::to_string(frames[i].index) +
                                     ", " + fileName(files[frames[i + 1].file].path) + " frame " +
                                     std::to_string(frames[i + 1].index) + ")");
        }
      }
      std::vector<double> sorted = gaps;
      std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
      const double median = sorted[sorted.size() / 2];
      for (std::size_t i = 0; i < gaps.size(); ++i) {
        if (std::abs(gaps[i] - median) > kGapTolerance * median) {
          throwVolumeError(path, "uneven frame gap of " + formatMm(gaps[i]) + " mm at " + formatMm(frames[i].distance) +
                                     " mm; the other frames are " + formatMm(median) + " mm apart (a missing frame?)");
        }
      }
      sliceSpacing = (frames.back().distance - frames.front().distance) / static_cast<double>(gaps.size());
    }
  } else {
    if (files.size() > 1) throwVolumeError(path, "frames of several files without ImagePositionPatient cannot be ordered");
    if (frames.size() > 1) {
      if (!first.sliceSpacing) {
        throwVolumeError(path, "frames have neither positions (Plane Position Sequence) nor SpacingBetweenSlices or SliceThickness");
      }
      sliceSpacing = *first.sliceSpacing;
    } else if (first.sliceSpacing) {
      sliceSpacing = *first.sliceSpacing;
    }
  }
  // How the sorted order relates to the stored one, for reports that count frames as stored.
  bool storedOrder = true, reversed = true;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    storedOrder = storedOrder && frames[i].stored == i;
    reversed = reversed && frames[i].stored == frames.size() - 1 - i;
  }
  const char* frameOrder = storedOrder ? "stored" : reversed ? "reversed" : "sorted";

  const Vec3i dims{static_cast<int>(firstFile.columns), static_cast<int>(firstFile.rows), static_cast<int>(frames.size())};
  checkedVolumeBytes(VoxelType::kFloat32, dims, options.limits, path.string());
  Volume volume(VoxelType::kFloat32, dims,
                Vec3f{static_cast<float>(first.spacingX), static_cast<float>(first.spacingY), static_cast<float>(sliceSpacing)},
                options.limits);

  // Pass 2: the pixels, file by file, each frame rescaled into its slice.
  std::vector<std::size_t> sliceOf(frames.size());
  for (std::size_t z = 0; z < frames.size(); ++z) sliceOf[frames[z].stored] = z;
  const std::size_t perFrame = static_cast<std::size_t>(firstFile.columns) * firstFile.rows;
  const std::size_t sampleBytes = detail::sampleTypeBytes(firstFile.type);
  float* out = volume.voxels<float>();
  std::size_t storedIndex = 0;
  for (const FileInfo& info : files) {
    // GDCM's image reader does not know the DICOS classes, so the pixel data go through an image built here from
    // the attributes already checked; it decodes any transfer syntax GDCM has a codec for.
    detail::InputFile input = detail::openInput(info.path, options);
    detail::checkDicomElementLengths(input.stream(), input.size(), info.path, "DICOS file");
    input.stream().clear();
    input.stream().seekg(0);
    gdcm::Reader reader;
    reader.SetStream(input.stream());
    if (!reader.Read()) throwVolumeError(info.path, "cannot read the pixel data (damaged or truncated)");
    const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
    if (!ds.FindDataElement(kPixelData)) throwVolumeError(info.path, "no Pixel Data");
    const gdcm::DataElement& pixelData = ds.GetDataElement(kPixelData);
    const gdcm::TransferSyntax syntax = reader.GetFile().GetHeader().GetDataSetTransferSyntax();
    const std::uint64_t expected = static_cast<std::uint64_t>(perFrame) * sampleBytes * info.frames;
    if (!syntax.IsEncapsulated()) {
      // GDCM reads a file cut inside its last element without complaint: the lengths its elements claim must fit
      // in the file.
      const gdcm::File& file = reader.GetFile();
      const gdcm::VL length = syntax.IsImplicit() ? ds.GetLength<gdcm::ImplicitDataElement>()
                                                  : ds.GetLength<gdcm::ExplicitDataElement>();
      const std::uint64_t claimed = static_cast<std::uint64_t>(file.GetHeader().GetFullLength()) + static_cast<std::uint64_t>(length);
      const gdcm::ByteValue* stored = pixelData.GetByteValue();
      if (!stored || stored->GetLength() < expected || claimed > input.size()) {
        throwVolumeError(info.path, "pixel data is truncated: " + std::to_string(info.frames) + " frames need " +
                                        std::to_string(expected) + " bytes");
      }
    }
    gdcm::Image image;
    image.SetNumberOfDimensions(3);
    image.SetDimension(0, info.columns);
    image.SetDimension(1, info.rows);
    image.SetDimension(2, info.frames);
    image.SetPixelFormat(gdcm::PixelFormat(1, static_cast<unsigned short>(info.bitsAllocated),
                                           static_cast<unsigned short>(info.bitsStored),
                                           static_cast<unsigned short>(info.bitsStored - 1), info.isSigned ? 1 : 0));
    image.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
    image.SetTransferSyntax(syntax);
    image.SetDataElement(pixelData);
    if (image.GetBufferLength() != expected) {
      throwVolumeError(info.path, "pixel data size " + std::to_string(image.GetBufferLength()) + " differs from the " +
                                      std::to_string(expected) + " bytes its frames call for");
    }
    std::vector<char> pixels(static_cast<std::size_t>(expected));
    if (!image.GetBuffer(pixels.data())) throwVolumeError(info.path, "cannot decode the pixel data (damaged or truncated)");
    for (std::uint32_t k = 0; k < info.frames; ++k, ++storedIndex) {
      const std::size_t z = sliceOf[storedIndex];
      const Frame& f = frames[z];
      const char* src = pixels.data() + static_cast<std::size_t>(k) * perFrame * sampleBytes;
      float* dst = out + z * perFrame;
      if (!detail::rescaleSamples(info.type, src, dst, perFrame, f.slope, f.intercept)) {
        throwVolumeError(info.path, "unsupported pixel type");
      }
    }
  }

  volume.name = folder ? path.filename().string() : path.stem().string();
  volume.provenance.format = "dicos";
  volume.provenance.source = path.string();
  volume.provenance.originalType = detail::sampleTypeName(firstFile.type);
  auto& m = volume.provenance.metadata;
  m = firstFile.metadata;
  if (!first.rescaleType.empty()) m.emplace_back("RescaleType", first.rescaleType);
  m.emplace_back("RescaleSlope", std::to_string(frames.front().slope));
  m.emplace_back("RescaleIntercept", std::to_string(frames.front().intercept));
  m.emplace_back("BitsStored", std::to_string(firstFile.bitsStored));
  m.emplace_back("PixelRepresentation", firstFile.isSigned ? "1" : "0");
  m.emplace_back("DicosFrameOrder", frameOrder);
  m.emplace_back("DicosFiles", std::to_string(files.size()));
  volume.computeValueRange();
  return volume;
}

}  // namespace unveil

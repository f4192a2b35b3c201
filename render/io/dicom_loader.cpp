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

// GDCM allocates every element's declared length before it reads the value, so a few bytes that claim a gigabyte
// cost a gigabyte. This walks the file's elements first (DICOM Part 10: the preamble, the meta group, then the
// data set in its transfer syntax, into sequences, items and encapsulated fragments) and refuses any length that
// reaches past its container or the end of the file, and nesting deeper than kMaxNesting, before GDCM sees it.
class ElementLengthCheck {
 public:
  ElementLengthCheck(std::istream& in, std::uint64_t size, const std::filesystem::path& path)
      : in_(in), size_(size), path_(path) {}

  void run() {
    if (size_ < 132) damaged("shorter than the DICOM preamble");
    seek(128);
    char magic[4];
    readBytes(magic, 4);
    if (std::memcmp(magic, "DICM", 4) != 0) {
      damaged("no DICM marker after the 128-byte preamble (only DICOM Part 10 files are read)");
    }
    const Syntax meta{true, false};
    std::string transferSyntax;
    while (position_ + 4 <= size_ && peekGroup(meta) == 0x0002) {
      const Header h = readHeader(meta, size_);
      if (h.length == kUndefined) damaged("an undefined length in the file meta information");
      if (h.group == 0x0002 && h.element == 0x0010) {
        if (h.length > 256) damaged("an overlong transfer syntax UID");
        transferSyntax.resize(h.length);
        readBytes(transferSyntax.data(), h.length);
        while (!transferSyntax.empty() && (transferSyntax.back() == '\0' || transferSyntax.back() == ' ')) {
          transferSyntax.pop_back();
        }
      } else {
        skipValue(h, meta, size_, 0);
      }
    }
    if (transferSyntax.empty()) damaged("no transfer syntax in the file meta information");
    if (transferSyntax == "1.2.840.10008.1.2.1.99") {
      throwVolumeError(path_, "the deflated transfer syntax is not supported");
    }
    Syntax data{true, false};
    if (transferSyntax == "1.2.840.10008.1.2") data.explicitVr = false;
    if (transferSyntax == "1.2.840.10008.1.2.2") data.bigEndian = true;
    walkElements(data, size_, 0, false);
  }

 private:
  static constexpr std::uint32_t kUndefined = 0xFFFFFFFFu;
  static constexpr int kMaxNesting = 16;
  struct Syntax {
    bool explicitVr;
    bool bigEndian;
  };
  struct Header {
    std::uint16_t group = 0, element = 0;
    char vr[2] = {0, 0};
    std::uint32_t length = 0;
    bool isItemTag() const { return group == 0xFFFE; }
  };

  [[noreturn]] void damaged(const std::string& what) {
    throwVolumeError(path_, "not a readable DICOM image (damaged or truncated): " + what);
  }

  void seek(std::uint64_t offset) {
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(offset));
    if (!in_) damaged("cannot seek");
    position_ = offset;
  }
  void readBytes(char* dst, std::uint64_t count) {
    if (count > size_ - position_) damaged("an element runs past the end of the file");
    in_.read(dst, static_cast<std::streamsize>(count));
    if (static_cast<std::uint64_t>(in_.gcount()) != count) damaged("a read failed");
    position_ += count;
  }
  std::uint32_t number(const unsigned char* b, int bytes, bool bigEndian) const {
    std::uint32_t v = 0;
    for (int i = 0; i < bytes; ++i) {
      const int shift = bigEndian ? 8 * (bytes - 1 - i) : 8 * i;
      v |= static_cast<std::uint32_t>(b[i]) << shift;
    }
    return v;
  }
  std::uint16_t peekGroup(Syntax syntax) {
    unsigned char b[2];
    readBytes(reinterpret_cast<char*>(b), 2);
    seek(position_ - 2);
    return static_cast<std::uint16_t>(number(b, 2, syntax.bigEndian));
  }
  static bool hasLongLength(const char* vr) {
    static const char* kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
    for (const char* v : kLong) {
      if (vr[0] == v[0] && vr[1] == v[1]) return true;
    }
    return false;
  }
  static bool isKnownVr(const char* vr) {
    static const char* kAll[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT", "OB", "OD",
                                 "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "SV", "TM", "UC", "UI",
                                 "UL", "UN", "UR", "US", "UT", "UV"};
    for (const char* v : kAll) {
      if (vr[0] == v[0] && vr[1] == v[1]) return true;
    }
    return false;
  }
  bool is(const Header& h, const char* vr) const { return h.vr[0] == vr[0] && h.vr[1] == vr[1]; }

  // The tag, VR and length at the current position; the whole header must lie before `end`.
  Header readHeader(Syntax syntax, std::uint64_t end) {
    if (end - position_ < 8) damaged("an element header runs past its container");
    unsigned char b[8];
    readBytes(reinterpret_cast<char*>(b), 8);
    Header h;
    h.group = static_cast<std::uint16_t>(number(b, 2, syntax.bigEndian));
    h.element = static_cast<std::uint16_t>(number(b + 2, 2, syntax.bigEndian));
    if (h.isItemTag() || !syntax.explicitVr) {
      h.length = number(b + 4, 4, syntax.bigEndian);
      return h;
    }
    h.vr[0] = static_cast<char>(b[4]);
    h.vr[1] = static_cast<char>(b[5]);
    if (!isKnownVr(h.vr)) damaged("an unknown value representation");
    if (!hasLongLength(h.vr)) {
      h.length = number(b + 6, 2, syntax.bigEndian);
      return h;
    }
    if (end - position_ < 4) damaged("an element header runs past its container");
    unsigned char l[4];
    readBytes(reinterpret_cast<char*>(l), 4);
    h.length = number(l, 4, syntax.bigEndian);
    return h;
  }

  void checkLength(std::uint32_t length, std::uint64_t end) {
    if (length > end - position_) {
      damaged("an element claims " + std::to_string(length) + " bytes, its container has " +
              std::to_string(end - position_) + " left");
    }
  }

  // Elements up to `end`, or up to an item delimiter when `inItem` (an item of undefined length).
  void walkElements(Syntax syntax, std::uint64_t end, int depth, bool inItem) {
    while (position_ < end) {
      const Header h = readHeader(syntax, end);
      if (h.isItemTag()) {
        if (inItem && h.element == 0xE00D) return;
        damaged("an item tag among the elements of a data set");
      }
      skipValue(h, syntax, end, depth);
    }
    if (inItem) damaged("an item of undefined length has no delimiter");
  }

  void skipValue(const Header& h, Syntax syntax, std::uint64_t end, int depth) {
    if (h.length == kUndefined) {
      if (depth >= kMaxNesting) damaged("sequences nested deeper than " + std::to_string(kMaxNesting));
      if (!syntax.explicitVr || is(h, "SQ")) return walkItems(syntax, end, depth + 1, true);
      // An unknown VR of undefined length holds an implicit little-endian sequence.
      if (is(h, "UN")) return walkItems(Syntax{false, false}, end, depth + 1, true);
      if (is(h, "OB") || is(h, "OW")) return walkFragments(syntax, end);
      damaged("an undefined length on a value that cannot have one");
    }
    checkLength(h.length, end);
    const std::uint64_t valueEnd = position_ + h.length;
    bool sequence = syntax.explicitVr && is(h, "SQ");
    if (!syntax.explicitVr && h.length >= 8) {
      // Implicit VR does not say which values are sequences; GDCM takes one that starts with an item for one.
      unsigned char b[4];
      readBytes(reinterpret_cast<char*>(b), 4);
      seek(position_ - 4);
      sequence = number(b, 2, syntax.bigEndian) == 0xFFFE && number(b + 2, 2, syntax.bigEndian) == 0xE000;
    }
    if (sequence) {
      if (depth >= kMaxNesting) damaged("sequences nested deeper than " + std::to_string(kMaxNesting));
      walkItems(syntax, valueEnd, depth + 1, false);
    }
    seek(valueEnd);
  }

  // The items of a sequence up to `end`, or up to the sequence delimiter when `undefinedLength`.
  void walkItems(Syntax syntax, std::uint64_t end, int depth, bool undefinedLength) {
    while (position_ < end) {
      const Header h = readHeader(Syntax{false, syntax.bigEndian}, end);
      if (h.group == 0xFFFE && h.element == 0xE0DD) {
        if (undefinedLength) return;
        continue;
      }
      if (h.group != 0xFFFE || h.element != 0xE000) damaged("a sequence holds something other than items");
      if (h.length == kUndefined) {
        walkElements(syntax, end, depth, true);
      } else {
        checkLength(h.length, end);
        const std::uint64_t itemEnd = position_ + h.length;
        walkElements(syntax, itemEnd, depth, false);
        seek(itemEnd);
      }
    }
    if (undefinedLength) damaged("a sequence of undefined length has no delimiter");
  }

  // Encapsulated pixel data: items of defined length (the offset table, then the fragments) and a delimiter.
  void walkFragments(Syntax syntax, std::uint64_t end) {
    while (position_ < end) {
      const Header h = readHeader(Syntax{false, syntax.bigEndian}, end);
      if (h.group == 0xFFFE && h.element == 0xE0DD) return;
      if (h.group != 0xFFFE || h.element != 0xE000 || h.length == kUndefined) {
        damaged("encapsulated pixel data hold something other than fragments");
      }
      checkLength(h.length, end);
      seek(position_ + h.length);
    }
    damaged("encapsulated pixel data have no delimiter");
  }

  std::istream& in_;
  std::uint64_t size_;
  const std::filesystem::path& path_;
  std::uint64_t position_ = 0;
};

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
    throwVolumeError(path, "is " + std::to_string(fileSize) + " bytes, more than the " +
                               std::to_string(*options.memoryBudgetBytes) + " bytes of memory left for volumes");
  }
  ElementLengthCheck(input.stream(), fileSize, path).run();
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

template <typename T>
void rescaleInto(const char* src, float* dst, std::size_t count, double slope, double intercept) {
  for (std::size_t i = 0; i < count; ++i) {
    T value;
    std::memcpy(&value, src + i * sizeof(T), sizeof(T));
    dst[i] = static_cast<float>(static_cast<double>(value) * slope + intercept);
  }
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
    switch (again.type) {
      case SampleType::kUint8: rescaleInto<std::uint8_t>(pixels.data(), dst, perSlice, slope, intercept); break;
      case SampleType::kInt8: rescaleInto<std::int8_t>(pixels.data(), dst, perSlice, slope, intercept); break;
      case SampleType::kUint16: rescaleInto<std::uint16_t>(pixels.data(), dst, perSlice, slope, intercept); break;
      case SampleType::kInt16: rescaleInto<std::int16_t>(pixels.data(), dst, perSlice, slope, intercept); break;
      case SampleType::kUint32: rescaleInto<std::uint32_t>(pixels.data(), dst, perSlice, slope, intercept); break;
      case SampleType::kInt32: rescaleInto<std::int32_t>(pixels.data(), dst, perSlice, slope, intercept); break;
      default: throwVolumeError(slices[k].path, "unsupported pixel type");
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

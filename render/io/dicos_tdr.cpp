// DICOS Threat Detection Reports: their potential threat objects read into the scan's world millimetres, and a
// screener's decision written as an OPERATOR report. The attributes used are listed in render/io/README.md.
#include <gdcmFile.h>
#include <gdcmFileMetaInformation.h>
#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>

#include <algorithm>
#include <memory>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <set>
#include <system_error>

#include "render/io/dicom_elements.h"
#include "render/io/dicos.h"
#include "render/io/dicom_length_check.h"
#include "render/io/io_common.h"

namespace unveil {

namespace {

using detail::DicomSequence;
using detail::throwVolumeError;

constexpr std::size_t kMaxText = DicosLimits::kMaxTextBytes;
// Voxels a region may reach beyond the scan's grid (rounding in a writer's extents) before it counts as outside.
constexpr float kRegionToleranceVoxels = 1.f;
// Points of a Bounding Polygon read at most (x, y, z each).
constexpr std::size_t kMaxPolygonPoints = 4096;
// Folder entries looked at when gathering the reports beside a scan.
constexpr int kMaxFolderEntries = 4096;

const gdcm::Tag kSopClassUid(0x0008, 0x0016), kSopInstanceUid(0x0008, 0x0018), kModality(0x0008, 0x0060);
const gdcm::Tag kContentDate(0x0008, 0x0023), kContentTime(0x0008, 0x0033), kInstanceNumber(0x0020, 0x0013);
const gdcm::Tag kStudyInstanceUid(0x0020, 0x000d), kSeriesInstanceUid(0x0020, 0x000e), kFrameOfReferenceUid(0x0020, 0x0052);
const gdcm::Tag kReferencedInstanceSequence(0x0008, 0x114a), kReferencedSopClassUid(0x0008, 0x1150),
    kReferencedSopInstanceUid(0x0008, 0x1155);
const gdcm::Tag kThreatRoiVoxelSequence(0x4010, 0x1001), kThreatRoiBase(0x4010, 0x1004), kThreatRoiExtents(0x4010, 0x1005),
    kThreatRoiBitmap(0x4010, 0x1006);
const gdcm::Tag kPotentialThreatObjectId(0x4010, 0x1010), kThreatSequence(0x4010, 0x1011), kThreatCategory(0x4010, 0x1012),
    kThreatCategoryDescription(0x4010, 0x1013), kAtdAbilityAssessment(0x4010, 0x1014), kAtdAssessmentFlag(0x4010, 0x1015),
    kAtdAssessmentProbability(0x4010, 0x1016), kBoundingPolygon(0x4010, 0x101d), kTdrType(0x4010, 0x1027),
    kThreatDetectionAlgorithm(0x4010, 0x1029), kAlarmDecisionTime(0x4010, 0x102b), kAlarmDecision(0x4010, 0x1031),
    kNumberOfTotalObjects(0x4010, 0x1033), kNumberOfAlarmObjects(0x4010, 0x1034), kPtoRepresentationSequence(0x4010, 0x1037),
    kAtdAssessmentSequence(0x4010, 0x1038), kReferencedTdrInstanceSequence(0x4010, 0x1077);

std::string text(const gdcm::DataSet& ds, const gdcm::Tag& tag) { return detail::dicomText(ds, tag, kMaxText).value_or(""); }

// Voxel coordinates of the stored frame order (what a report counts in) to the loaded volume's world mm.
void voxelBoxToWorld(const DicosScanGeometry& scan, Vec3f base, Vec3f extents, Vec3f& lo, Vec3f& hi) {
  float z0 = base.z, z1 = base.z + extents.z;
  if (scan.framesReversed) {
    const float n = static_cast<float>(scan.dims.z);
    z0 = n - (base.z + extents.z), z1 = n - base.z;
  }
  lo = {base.x * scan.spacingMm.x, base.y * scan.spacingMm.y, z0 * scan.spacingMm.z};
  hi = {(base.x + extents.x) * scan.spacingMm.x, (base.y + extents.y) * scan.spacingMm.y, z1 * scan.spacingMm.z};
}

bool insideScan(const DicosScanGeometry& scan, Vec3f base, Vec3f extents) {
  const float t = kRegionToleranceVoxels;
  const float d[3] = {static_cast<float>(scan.dims.x), static_cast<float>(scan.dims.y), static_cast<float>(scan.dims.z)};
  const float b[3] = {base.x, base.y, base.z}, e[3] = {extents.x, extents.y, extents.z};
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(b[a]) || !std::isfinite(e[a]) || e[a] < 0.f || b[a] < -t || b[a] + e[a] > d[a] + t) return false;
  }
  return true;
}

std::uint64_t popcount(const std::string& bytes) {
  std::uint64_t n = 0;
  for (const char c : bytes) n += static_cast<std::uint64_t>(__builtin_popcount(static_cast<unsigned char>(c)));
  return n;
}

std::string dicomDateTimeNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y%m%d%H%M%S", &utc);
  return buffer;
}

}  // namespace

DicosScanGeometry dicosScanGeometry(const Volume& scan) {
  if (scan.provenance.format != "dicos") {
    throw VolumeError("'" + scan.name + "' was not loaded from DICOS (format " + scan.provenance.format + ")");
  }
  DicosScanGeometry g;
  g.dims = scan.dims();
  g.spacingMm = scan.spacingMm();
  const std::string* order = scan.provenance.metadataValue("DicosFrameOrder");
  g.framesReversed = order && *order == "reversed";
  g.framesPermuted = order && *order == "sorted";
  auto value = [&](const char* key) {
    const std::string* v = scan.provenance.metadataValue(key);
    return v ? *v : std::string();
  };
  g.sopInstanceUid = value("SOPInstanceUID");
  g.studyInstanceUid = value("StudyInstanceUID");
  g.seriesInstanceUid = value("SeriesInstanceUID");
  g.frameOfReferenceUid = value("FrameOfReferenceUID");
  return g;
}

namespace {

// The report's data set, read whole once its size, element lengths, byte order and SOP class are checked.
std::unique_ptr<gdcm::Reader> readReportDataSet(const std::filesystem::path& path, detail::InputFile& input) {
  const std::uint64_t size = input.size();
  if (size > DicosLimits::kMaxReportBytes) {
    throwVolumeError(path, "report of " + std::to_string(size) + " bytes exceeds the limit of " +
                               std::to_string(DicosLimits::kMaxReportBytes));
  }
  detail::checkDicomElementLengths(input.stream(), size, path, "DICOS file");
  input.stream().clear();
  input.stream().seekg(0);
  auto reader = std::make_unique<gdcm::Reader>();
  reader->SetStream(input.stream());
  if (!reader->Read()) throwVolumeError(path, "not a readable DICOS file (missing, damaged or truncated)");
  const gdcm::DataSet& ds = reader->GetFile().GetDataSet();
  if (reader->GetFile().GetHeader().GetDataSetTransferSyntax().GetSwapCode() == gdcm::SwapCode::BigEndian) {
    throwVolumeError(path, "big-endian transfer syntax is not supported");
  }
  if (text(ds, kSopClassUid) != kDicosThreatDetectionReportStorage) {
    throwVolumeError(path, "SOP Class UID '" + text(ds, kSopClassUid) + "' is not DICOS Threat Detection Report Storage (" +
                               std::string(kDicosThreatDetectionReportStorage) + ")");
  }
  return reader;
}

// The scans a report's threats reference (Referenced SOP Instance UIDs of their PTO representations).
std::vector<std::string> referencedScans(const gdcm::DataSet& ds) {
  std::set<std::string> referenced;
  const DicomSequence threats(ds, kThreatSequence);
  for (std::size_t i = 0; i < threats.size() && i < DicosLimits::kMaxThreats; ++i) {
    const DicomSequence representations(threats.item(i), kPtoRepresentationSequence);
    if (representations.size() == 0) continue;
    const DicomSequence refs(representations.item(0), kReferencedInstanceSequence);
    for (std::size_t r = 0; r < refs.size() && r < DicosLimits::kMaxThreats; ++r) {
      const std::string uid = text(refs.item(r), kReferencedSopInstanceUid);
      if (!uid.empty()) referenced.insert(uid);
    }
  }
  return {referenced.begin(), referenced.end()};
}

}  // namespace

ReportIdentity peekThreatDetectionReport(const std::filesystem::path& path, const LoadOptions& options) {
  gdcm::Trace::WarningOff();
  detail::InputFile input = detail::openInput(path, options);
  const std::unique_ptr<gdcm::Reader> reader = readReportDataSet(path, input);
  const gdcm::DataSet& ds = reader->GetFile().GetDataSet();
  ReportIdentity id;
  id.sopInstanceUid = text(ds, kSopInstanceUid);
  id.studyInstanceUid = text(ds, kStudyInstanceUid);
  id.tdrType = text(ds, kTdrType);
  id.algorithm = text(ds, kThreatDetectionAlgorithm);
  id.referencedScanUids = referencedScans(ds);
  return id;
}

ThreatDetectionReport readThreatDetectionReport(const std::filesystem::path& path, const DicosScanGeometry& scan,
                                                const LoadOptions& options) {
  gdcm::Trace::WarningOff();
  detail::InputFile input = detail::openInput(path, options);
  if (scan.framesPermuted) throwVolumeError(path, "the scan's frames were reordered: the report's frame indices cannot be mapped");
  const std::unique_ptr<gdcm::Reader> reader = readReportDataSet(path, input);
  const gdcm::DataSet& ds = reader->GetFile().GetDataSet();
  ThreatDetectionReport report;
  report.sopInstanceUid = text(ds, kSopInstanceUid);
  report.studyInstanceUid = text(ds, kStudyInstanceUid);
  report.tdrType = text(ds, kTdrType);
  report.alarmDecision = text(ds, kAlarmDecision);
  report.algorithm = text(ds, kThreatDetectionAlgorithm);
  const DicomSequence threats(ds, kThreatSequence);
  if (threats.size() > DicosLimits::kMaxThreats) {
    throwVolumeError(path, std::to_string(threats.size()) + " threats exceed the limit of " + std::to_string(DicosLimits::kMaxThreats));
  }
  std::set<std::string> referenced;
  for (std::size_t i = 0; i < threats.size(); ++i) {
    const gdcm::DataSet& item = threats.item(i);
    const std::string where = "threat " + std::to_string(i + 1);
    ScannerThreat t;
    const auto id = detail::dicomUnsignedShorts(item, kPotentialThreatObjectId, 1);
    t.id = id ? id->front() : static_cast<int>(i);
    const DicomSequence representations(item, kPtoRepresentationSequence);
    if (representations.size() == 0) throwVolumeError(path, where + ": no PTO Representation Sequence");
    const gdcm::DataSet& rep = representations.item(0);
    const DicomSequence refs(rep, kReferencedInstanceSequence);
    for (std::size_t r = 0; r < refs.size() && r < DicosLimits::kMaxThreats; ++r) {
      const std::string uid = text(refs.item(r), kReferencedSopInstanceUid);
      if (!uid.empty()) referenced.insert(uid);
    }
    Vec3f base, extents;
    const DicomSequence voxels(rep, kThreatRoiVoxelSequence);
    if (voxels.size() > 0) {
      const gdcm::DataSet& roi = voxels.item(0);
      const auto b = detail::dicomFloats(roi, kThreatRoiBase, 3), e = detail::dicomFloats(roi, kThreatRoiExtents, 3);
      if (!b || !e || b->size() != 3 || e->size() != 3) throwVolumeError(path, where + ": Threat ROI Base and Extents need 3 floats each");
      base = {(*b)[0], (*b)[1], (*b)[2]};
      extents = {(*e)[0], (*e)[1], (*e)[2]};
      if (roi.FindDataElement(kThreatRoiBitmap)) {
        // One bit per voxel of the extents (whole voxels), padded to an even length.
        const double cells = std::ceil(static_cast<double>(std::max(extents.x, 0.f))) *
                             std::ceil(static_cast<double>(std::max(extents.y, 0.f))) *
                             std::ceil(static_cast<double>(std::max(extents.z, 0.f)));
        const gdcm::ByteValue* raw = roi.GetDataElement(kThreatRoiBitmap).GetByteValue();
        if (!(cells < 8.0 * static_cast<double>(DicosLimits::kMaxReportBytes))) {
          throwVolumeError(path, where + ": Threat ROI Extents are too large for a bitmap");
        }
        const std::size_t expected = static_cast<std::size_t>(std::ceil(cells / 8.0));
        if (!raw || !raw->GetPointer() || raw->GetLength() < expected || raw->GetLength() > expected + 1) {
          throwVolumeError(path, where + ": Threat ROI Bitmap holds " + std::to_string(raw ? static_cast<std::uint32_t>(raw->GetLength()) : 0u) +
                                     " bytes, its extents call for " + std::to_string(expected));
        }
        t.bitmapVoxels = popcount(std::string(raw->GetPointer(), expected));
      }
    } else {
      // No voxel region: the box of the Bounding Polygon's points, taken in the same voxel coordinates.
      const auto points = detail::dicomFloats(rep, kBoundingPolygon, 3 * kMaxPolygonPoints);
      if (!points || points->size() % 3 != 0) throwVolumeError(path, where + ": neither a Threat ROI Voxel Sequence nor a Bounding Polygon");
      Vec3f lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
      for (std::size_t k = 0; k < points->size(); k += 3) {
        const Vec3f p{(*points)[k], (*points)[k + 1], (*points)[k + 2]};
        lo = minVec(lo, p);
        hi = maxVec(hi, p);
      }
      base = lo;
      extents = hi - lo;
    }
    if (!insideScan(scan, base, extents)) {
      throwVolumeError(path, where + ": its region (base " + std::to_string(base.x) + ", " + std::to_string(base.y) + ", " +
                                 std::to_string(base.z) + ", extents " + std::to_string(extents.x) + ", " +
                                 std::to_string(extents.y) + ", " + std::to_string(extents.z) + ") lies outside the scan's " +
                                 std::to_string(scan.dims.x) + "x" + std::to_string(scan.dims.y) + "x" + std::to_string(scan.dims.z) + " voxels");
    }
    voxelBoxToWorld(scan, base, extents, t.boxMinMm, t.boxMaxMm);
    // A region within the tolerance but past the grid is taken as far as the scan goes: the box is the Volume's.
    const Vec3f scanMaxMm{static_cast<float>(scan.dims.x) * scan.spacingMm.x, static_cast<float>(scan.dims.y) * scan.spacingMm.y,
                          static_cast<float>(scan.dims.z) * scan.spacingMm.z};
    t.boxMinMm = minVec(maxVec(t.boxMinMm, Vec3f{0.f, 0.f, 0.f}), scanMaxMm);
    t.boxMaxMm = minVec(maxVec(t.boxMaxMm, Vec3f{0.f, 0.f, 0.f}), scanMaxMm);
    t.centerMm = (t.boxMinMm + t.boxMaxMm) * 0.5f;
    t.radiusMm = 0.5f * length(t.boxMaxMm - t.boxMinMm);
    const DicomSequence assessments(item, kAtdAssessmentSequence);
    if (assessments.size() > 0) {
      const gdcm::DataSet& a = assessments.item(0);
      t.category = text(a, kThreatCategory);
      t.description = text(a, kThreatCategoryDescription);
      t.assessment = text(a, kAtdAssessmentFlag);
      t.ability = text(a, kAtdAbilityAssessment);
      if (const auto p = detail::dicomFloats(a, kAtdAssessmentProbability, 1)) {
        if (!std::isfinite(p->front()) || p->front() < 0.f || p->front() > 1.f) {
          throwVolumeError(path, where + ": ATD Assessment Probability is not in [0, 1]");
        }
        t.probability = p->front();
      }
    }
    report.threats.push_back(std::move(t));
  }
  report.referencedScanUids.assign(referenced.begin(), referenced.end());
  return report;
}

std::vector<std::filesystem::path> findThreatDetectionReports(const std::filesystem::path& folder, const DicosScanGeometry& scan) {
  std::vector<std::filesystem::path> reports;
  std::error_code ec;
  int seen = 0;
  for (std::filesystem::directory_iterator it(folder, ec), end; !ec && it != end && seen < kMaxFolderEntries; it.increment(ec), ++seen) {
    if (!it->is_regular_file(ec)) continue;
    const std::string ext = detail::lowercaseExtension(it->path());
    if (ext != ".dcs" && ext != ".dcm") continue;
    if (peekSopClassUid(it->path()) != kDicosThreatDetectionReportStorage) continue;
    try {
      const ThreatDetectionReport r = readThreatDetectionReport(it->path(), scan);
      const auto& uids = r.referencedScanUids;
      if (uids.empty() || scan.sopInstanceUid.empty() ||
          std::find(uids.begin(), uids.end(), scan.sopInstanceUid) != uids.end()) {
        reports.push_back(it->path());
      }
    } catch (const VolumeError&) {
      // A report that cannot be read for this scan does not accompany it.
    }
  }
  std::sort(reports.begin(), reports.end());
  return reports;
}

std::string writeThreatDetectionReport(const std::filesystem::path& path, const ScreenerDecision& decision,
                                       const DicosScanGeometry& scan) {
  if (decision.marks.size() > DicosLimits::kMaxThreats) {
    throw VolumeError("a decision of " + std::to_string(decision.marks.size()) + " marks exceeds the limit of " +
                      std::to_string(DicosLimits::kMaxThreats));
  }
  gdcm::UIDGenerator uids;
  const std::string instance = uids.Generate();
  gdcm::Writer writer;
  writer.SetFileName(path.string().c_str());
  gdcm::File& file = writer.GetFile();
  gdcm::DataSet& ds = file.GetDataSet();
  const std::string when = decision.decisionDateTime.empty() ? dicomDateTimeNow() : decision.decisionDateTime;
  detail::putText(ds, kSopClassUid, gdcm::VR::UI, kDicosThreatDetectionReportStorage);
  detail::putText(ds, kSopInstanceUid, gdcm::VR::UI, instance);
  detail::putText(ds, kModality, gdcm::VR::CS, "TDR");
  detail::putText(ds, kContentDate, gdcm::VR::DA, when.substr(0, 8));
  detail::putText(ds, kContentTime, gdcm::VR::TM, when.size() > 8 ? when.substr(8) : "000000");
  detail::putText(ds, kInstanceNumber, gdcm::VR::IS, "1");
  if (!scan.studyInstanceUid.empty()) detail::putText(ds, kStudyInstanceUid, gdcm::VR::UI, scan.studyInstanceUid);
  detail::putText(ds, kSeriesInstanceUid, gdcm::VR::UI, uids.Generate());
  if (!scan.frameOfReferenceUid.empty()) detail::putText(ds, kFrameOfReferenceUid, gdcm::VR::UI, scan.frameOfReferenceUid);
  const bool machine = decision.tdrType == "MACHINE";
  detail::putText(ds, kTdrType, gdcm::VR::CS, machine ? "MACHINE" : "OPERATOR");
  detail::putText(ds, kAlarmDecision, gdcm::VR::CS, decision.alarm ? "ALARM" : "CLEAR");
  detail::putText(ds, kAlarmDecisionTime, gdcm::VR::DT, when);
  detail::putText(ds, kThreatDetectionAlgorithm, gdcm::VR::LO, machine ? decision.algorithm : "screener:" + decision.screener);
  std::uint16_t alarms = 0;
  std::vector<gdcm::DataSet> threatItems;
  for (std::size_t i = 0; i < decision.marks.size(); ++i) {
    const ScreenerMark& m = decision.marks[i];
    if (!std::isfinite(m.centerMm.x) || !std::isfinite(m.centerMm.y) || !std::isfinite(m.centerMm.z) ||
        !std::isfinite(m.radiusMm) || m.radiusMm < 0.f) {
      throw VolumeError("mark " + std::to_string(i) + " has a non-finite centre or a negative radius");
    }
    if (m.threat) ++alarms;
    gdcm::DataSet item;
    detail::putUnsignedShort(item, kPotentialThreatObjectId,
                             static_cast<std::uint16_t>(m.scannerThreatId ? *m.scannerThreatId : static_cast<int>(i)));
    // The mark's cube (or its box) in the scan's voxels, counted in stored frame order as the machine's report
    // counts them.
    const Vec3f lo = m.boxMm ? m.boxMm->first : m.centerMm - Vec3f{m.radiusMm, m.radiusMm, m.radiusMm};
    const Vec3f size = m.boxMm ? m.boxMm->second - m.boxMm->first : Vec3f{2.f * m.radiusMm, 2.f * m.radiusMm, 2.f * m.radiusMm};
    if (m.boxMm && !(size.x >= 0.f && size.y >= 0.f && size.z >= 0.f)) {
      throw VolumeError("mark " + std::to_string(i) + " has a box whose corners are swapped");
    }
    Vec3f base = lo / scan.spacingMm, extents = size / scan.spacingMm;
    if (scan.framesReversed) base.z = static_cast<float>(scan.dims.z) - (base.z + extents.z);
    gdcm::DataSet roi;
    detail::putFloats(roi, kThreatRoiBase, {base.x, base.y, base.z});
    detail::putFloats(roi, kThreatRoiExtents, {extents.x, extents.y, extents.z});
    gdcm::DataSet representation;
    if (!scan.sopInstanceUid.empty()) {
      gdcm::DataSet ref;
      detail::putText(ref, kReferencedSopClassUid, gdcm::VR::UI, kDicosCtImageStorage);
      detail::putText(ref, kReferencedSopInstanceUid, gdcm::VR::UI, scan.sopInstanceUid);
      detail::putSequence(representation, kReferencedInstanceSequence, {ref});
    }
    detail::putSequence(representation, kThreatRoiVoxelSequence, {roi});
    detail::putSequence(item, kPtoRepresentationSequence, {representation});
    gdcm::DataSet assessment;
    detail::putText(assessment, kThreatCategory, gdcm::VR::CS, m.category);
    if (!m.description.empty()) detail::putText(assessment, kThreatCategoryDescription, gdcm::VR::LT, m.description);
    detail::putText(assessment, kAtdAssessmentFlag, gdcm::VR::CS, m.threat ? "THREAT" : "NO_THREAT");
    if (m.probability && !(*m.probability >= 0.f && *m.probability <= 1.f)) {
      throw VolumeError("mark " + std::to_string(i) + " has a probability outside [0, 1]");
    }
    detail::putFloats(assessment, kAtdAssessmentProbability, {m.probability.value_or(m.threat ? 1.f : 0.f)});
    detail::putSequence(item, kAtdAssessmentSequence, {assessment});
    threatItems.push_back(item);
  }
  detail::putUnsignedShort(ds, kNumberOfTotalObjects, static_cast<std::uint16_t>(decision.marks.size()));
  detail::putUnsignedShort(ds, kNumberOfAlarmObjects, alarms);
  if (!threatItems.empty()) detail::putSequence(ds, kThreatSequence, threatItems);
  if (!decision.machineReportUid.empty()) {
    gdcm::DataSet ref;
    detail::putText(ref, kReferencedSopClassUid, gdcm::VR::UI, kDicosThreatDetectionReportStorage);
    detail::putText(ref, kReferencedSopInstanceUid, gdcm::VR::UI, decision.machineReportUid);
    detail::putSequence(ds, kReferencedTdrInstanceSequence, {ref});
  }
  file.GetHeader().SetDataSetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
  if (!writer.Write()) throw VolumeError(path.string() + ": cannot write the threat detection report");
  return instance;
}

}  // namespace unveil

// DICOS (NEMA IIC 1): CT images of scanned luggage, and Threat Detection Reports (TDR) that accompany them.
// Images load through the format registry (loadDicos); reports are read into plain marks in the scan's world
// millimetres, and a screener's decision is written back as a TDR. render/io/README.md lists the attributes used.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "render/core/vec_math.h"
#include "render/io/volume_loader.h"
#include "render/volume/volume.h"

namespace unveil {

// SOP Class UIDs of the DICOS objects handled here (DICOM PS3.6 registry, the DICOS entries).
inline constexpr std::string_view kDicosCtImageStorage = "1.2.840.10008.5.1.4.1.1.501.1";
inline constexpr std::string_view kDicosThreatDetectionReportStorage = "1.2.840.10008.5.1.4.1.1.501.3";
// DICOM's multi-frame CT (PS3.3 A.38), the functional groups of which DICOS CT's are: read by the same loader.
inline constexpr std::string_view kEnhancedCtImageStorage = "1.2.840.10008.5.1.4.1.1.2.1";
// Every DICOS SOP class starts with this.
inline constexpr std::string_view kDicosSopClassPrefix = "1.2.840.10008.5.1.4.1.1.501.";

struct DicosLimits {
  // Metadata beyond the pixel data that a DICOS file may hold (functional groups of every frame, a TDR's
  // sequences); a file larger than the volume limit plus this is refused before it is parsed.
  static constexpr std::uint64_t kMetadataAllowanceBytes = 64ull << 20;
  // A report is metadata only.
  static constexpr std::uint64_t kMaxReportBytes = 16ull << 20;
  static constexpr std::size_t kMaxThreats = 1024;
  // Bytes of one text attribute read (longer ones are truncated to this).
  static constexpr std::size_t kMaxTextBytes = 1024;
};

// The SOP Class UID of a DICOM/DICOS file, read up to that attribute only; empty when the file is not DICOM.
std::string peekSopClassUid(const std::filesystem::path& file);
// True for a `.dcs` file or a folder holding one, or a `.dcm` file or folder whose first file has a DICOS SOP class
// (or, for a file, is a DICOM Enhanced CT Image).
bool looksLikeDicos(const std::filesystem::path& path);

// How a scan's voxel indices (what a TDR's Threat ROI Base and Extents count in) map to the loaded Volume.
struct DicosScanGeometry {
  Vec3i dims;
  Vec3f spacingMm;
  bool framesReversed = false;  // the loader turned the stored frame order around (z ascends along the normal)
  bool framesPermuted = false;  // neither stored nor reversed order: frame indices of a report cannot be mapped
  std::string sopInstanceUid;   // of the CT image (the first file of a series)
  std::string studyInstanceUid;
  std::string seriesInstanceUid;
  std::string frameOfReferenceUid;
};
// From a volume loadDicos returned; throws VolumeError for other volumes.
DicosScanGeometry dicosScanGeometry(const Volume& scan);

// One potential threat object of a report, in the scan's world millimetres (the Volume's box [0, dims * spacing]).
struct ScannerThreat {
  int id = 0;                  // Potential Threat Object ID
  Vec3f boxMinMm, boxMaxMm;    // from Threat ROI Base and Extents (or the Bounding Polygon's box)
  Vec3f centerMm;              // the box's centre
  float radiusMm = 0.f;        // half its diagonal
  std::string category;        // Threat Category, e.g. EXPLOSIVE
  std::string description;     // Threat Category Description
  std::string assessment;      // ATD Assessment Flag: THREAT, NO_THREAT, UNKNOWN ...
  std::string ability;         // ATD Ability Assessment, e.g. NO_INTERFERENCE, SHIELD
  std::optional<float> probability;  // ATD Assessment Probability, 0 to 1
  std::uint64_t bitmapVoxels = 0;    // set voxels of the Threat ROI Bitmap, when there is one
};

struct ThreatDetectionReport {
  std::string sopInstanceUid;
  std::string studyInstanceUid;
  std::string tdrType;        // MACHINE, OPERATOR, GROUND_TRUTH
  std::string alarmDecision;  // ALARM, CLEAR, UNKNOWN
  std::string algorithm;      // Threat Detection Algorithm and Version
  std::vector<std::string> referencedScanUids;  // Referenced SOP Instance UIDs of the PTOs
  std::vector<ScannerThreat> threats;
};

// Whom a report is about, read without a scan's geometry: what matches it to its scan (the same study, or a
// referenced SOP instance), and what kind of report it is.
struct ReportIdentity {
  std::string sopInstanceUid;
  std::string studyInstanceUid;
  std::string tdrType;
  std::string algorithm;
  std::vector<std::string> referencedScanUids;
};
// Throws VolumeError for files that are not readable TDRs (the same checks as readThreatDetectionReport's before
// its threats are read).
ReportIdentity peekThreatDetectionReport(const std::filesystem::path& path, const LoadOptions& options = {});

// Reads a TDR's threats into the scan's world millimetres. Throws VolumeError for files that are not TDRs, are
// malformed or oversized, or whose regions lie outside the scan.
// `options` confines the read as for volumes (LoadOptions::confineTo).
ThreatDetectionReport readThreatDetectionReport(const std::filesystem::path& path, const DicosScanGeometry& scan,
                                                const LoadOptions& options = {});
// The reports beside a scan: every TDR in the scan's folder (or the folder given) that references its SOP
// Instance UID, or references none.
std::vector<std::filesystem::path> findThreatDetectionReports(const std::filesystem::path& folder,
                                                              const DicosScanGeometry& scan);

// A screener's verdict on one region: a scanner threat confirmed or rejected, or a mark of their own.
struct ScreenerMark {
  Vec3f centerMm;
  float radiusMm = 0.f;
  bool threat = true;          // confirmed (THREAT) or rejected (NO_THREAT)
  std::string category = "ANOMALY";
  std::string description;
  std::optional<int> scannerThreatId;  // the machine's PTO this answers
  // The region written instead of the cube centre +- radius (a machine threat's own box, answered).
  std::optional<std::pair<Vec3f, Vec3f>> boxMm;
  // ATD Assessment Probability written (a machine's score); without it 1 for a threat, 0 for none.
  std::optional<float> probability;
};

struct ScreenerDecision {
  bool alarm = false;          // ALARM or CLEAR
  std::string screener;        // written as the operator's name in the algorithm field ("screener:<id>")
  std::string decisionDateTime;  // DICOM DT (YYYYMMDDHHMMSS); empty: now (UTC)
  std::vector<ScreenerMark> marks;
  std::string machineReportUid;  // the TDR the decision answers, if any
  // MACHINE: the report is a machine's own findings (TDR Type MACHINE, `algorithm` written as the Threat Detection
  // Algorithm and Version); anything else writes an OPERATOR report of the screener's.
  std::string tdrType = "OPERATOR";
  std::string algorithm;
};

// Writes the decision as a TDR (OPERATOR, or MACHINE) referencing the scan (and the machine's TDR); returns its SOP
// Instance UID.
std::string writeThreatDetectionReport(const std::filesystem::path& path, const ScreenerDecision& decision,
                                       const DicosScanGeometry& scan);

}  // namespace unveil

// Fuzz target: a scanner's Threat Detection Report (render/io/dicos_tdr.cpp) read against a fixed scan geometry, as
// the inbox reads one that comes with a DICOS CT: the input is one file, confined to a private folder. A report
// that reads must keep the bounds (at most DicosLimits::kMaxThreats threats, every region inside the scan, finite
// coordinates, probabilities in [0, 1]); anything else must be a VolumeError.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "fuzz/fuzz_files.h"
#include "fuzz/tdr_scan.h"
#include "render/io/dicos.h"

namespace {

using namespace unveil;

bool finite(const Vec3f& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const DicosScanGeometry scan = fuzz::tdrScanGeometry();
  const auto& root = fuzz::privateFolder().fresh();
  const std::filesystem::path file = root / "report.dcs";
  fuzz::writeFile(file, std::string_view(reinterpret_cast<const char*>(data), size));
  LoadOptions options;
  options.confineTo = root;
  (void)peekSopClassUid(file);
  try {
    const ThreatDetectionReport report = readThreatDetectionReport(file, scan, options);
    if (report.threats.size() > DicosLimits::kMaxThreats) __builtin_trap();
    const Vec3f extent{scan.dims.x * scan.spacingMm.x, scan.dims.y * scan.spacingMm.y, scan.dims.z * scan.spacingMm.z};
    constexpr float kSlackMm = 1e-3f;
    for (const ScannerThreat& t : report.threats) {
      if (!finite(t.boxMinMm) || !finite(t.boxMaxMm) || !finite(t.centerMm) || !std::isfinite(t.radiusMm)) {
        __builtin_trap();
      }
      if (t.boxMinMm.x < -kSlackMm || t.boxMinMm.y < -kSlackMm || t.boxMinMm.z < -kSlackMm ||
          t.boxMaxMm.x > extent.x + kSlackMm || t.boxMaxMm.y > extent.y + kSlackMm || t.boxMaxMm.z > extent.z + kSlackMm) {
        __builtin_trap();
      }
      if (t.probability && !(*t.probability >= 0.f && *t.probability <= 1.f)) __builtin_trap();
      if (t.category.size() > DicosLimits::kMaxTextBytes || t.description.size() > DicosLimits::kMaxTextBytes) {
        __builtin_trap();
      }
    }
  } catch (const VolumeError&) {
  }
  return 0;
}

// Writes the seeds of the dicos_tdr fuzz target: operator reports (render/io/dicos_tdr.cpp's own writer) against
// the fuzz target's scan geometry, with confirmed and rejected marks, one answering a machine report.
// usage: unveil_fuzz_tdr_seeds OUT_DIR
#include <cstdio>
#include <filesystem>

#include "fuzz/tdr_scan.h"
#include "render/io/dicos.h"

int main(int argc, char** argv) {
  using namespace unveil;
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  const std::filesystem::path out = argv[1];
  std::filesystem::create_directories(out);
  const DicosScanGeometry g = fuzz::tdrScanGeometry();
  ScreenerDecision alarm;
  alarm.alarm = true;
  alarm.screener = "s042";
  alarm.decisionDateTime = "20261215103000";
  alarm.machineReportUid = "1.2.826.0.1.3680043.10.1001.9";
  alarm.marks.push_back({{2.4f, 1.5f, 5.0f}, 0.6f, true, "EXPLOSIVE", "confirmed sheet", 7});
  alarm.marks.push_back({{1.2f, 1.2f, 2.5f}, 0.5f, false, "ANOMALY", "a battery", std::nullopt});
  writeThreatDetectionReport(out / "operator_alarm", alarm, g);
  ScreenerDecision clear;
  clear.screener = "s007";
  clear.decisionDateTime = "20261215110000";
  writeThreatDetectionReport(out / "operator_clear", clear, g);
  return 0;
}

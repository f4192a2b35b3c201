// The scan the dicos_tdr fuzz target reads reports against, and its seeds are written for: one geometry for both.
#pragma once

#include "render/io/dicos.h"

namespace unveil::fuzz {

inline DicosScanGeometry tdrScanGeometry() {
  DicosScanGeometry g;
  g.dims = {6, 5, 4};
  g.spacingMm = {0.8f, 0.6f, 2.5f};
  g.framesReversed = true;
  g.sopInstanceUid = "1.2.826.0.1.3680043.10.1001.1";
  g.studyInstanceUid = "1.2.826.0.1.3680043.10.1001.2";
  g.seriesInstanceUid = "1.2.826.0.1.3680043.10.1001.3";
  g.frameOfReferenceUid = "1.2.826.0.1.3680043.10.1001.4";
  return g;
}

}  // namespace unveil::fuzz

// Scoring a decision on a bag with a projected threat (PROTOCOL.md 6.6): hit or miss, and what the screener is told.
#pragma once

#include <vector>

#include "protocol/screening_messages.h"
#include "render/tip/projection.h"
#include "screening/types.h"

namespace unveil::session {

// A hit is a suspect verdict with a mark within Projection::kHitMarginMm of the threat's own voxels
// (distanceToThreat). The answer carries the threat, its sphere, a point on it and its outline (where the client
// opens the lens and what it draws), the nearest mark and its distance, and a message saying what was projected,
// where, and whether the mark hit it.
protocol::ThreatResultMessage scoreTip(const Projection& tip, screening::Verdict verdict,
                                       const std::vector<protocol::ScreeningMark>& marks);

}  // namespace unveil::session

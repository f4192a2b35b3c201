// A decision on a bag with a projected threat, scored against the threat's own voxels, and the answer that tells
// the screener what it was, where, and how near their nearest mark came.
#include "session/tip_score.h"

#include <cmath>
#include <cstdio>

#include "render/tip/threat_model.h"

namespace unveil::session {

namespace {

std::string roundedMm(double mm) {
  char text[32];
  std::snprintf(text, sizeof text, mm < 10 ? "%.1f" : "%.0f", mm);
  return text;
}

}  // namespace

protocol::ThreatResultMessage scoreTip(const Projection& tip, screening::Verdict verdict,
                                       const std::vector<protocol::ScreeningMark>& marks) {
  protocol::ThreatResultMessage r;
  r.threat = tip.threatName;
  const ThreatModel* threat = findThreat(tip.threatName);
  r.title = threat != nullptr ? threat->title : tip.threatName;
  const auto point = [](Vec3f v) { return std::array<double, 3>{v.x, v.y, v.z}; };
  r.centerMm = point(tip.sphereCenterMm);
  r.radiusMm = tip.sphereRadiusMm;
  r.pointMm = point(tip.anchorMm);
  for (std::size_t i = 0; i < r.outlineMm.size(); ++i) r.outlineMm[i] = point(tip.outlineMm[i]);
  r.hitMarginMm = Projection::kHitMarginMm;
  for (std::size_t i = 0; i < marks.size(); ++i) {
    const auto& m = marks[i].pointMm;
    const double d = distanceToThreat(tip, Vec3f{static_cast<float>(m[0]), static_cast<float>(m[1]), static_cast<float>(m[2])});
    if (!r.nearestMarkMm || d < *r.nearestMarkMm) {
      r.nearestMark = static_cast<std::int64_t>(i);
      r.nearestMarkMm = d;
    }
  }
  r.hit = verdict == screening::Verdict::kSuspect && r.nearestMarkMm && *r.nearestMarkMm <= Projection::kHitMarginMm;
  const Vec3f& c = tip.sphereCenterMm;
  std::string text = "TIP: " + r.title + " (" + r.threat + ") was projected at (" + roundedMm(c.x) + ", " +
                     roundedMm(c.y) + ", " + roundedMm(c.z) + ") mm, " +
                     std::to_string(static_cast<int>(std::lround(tip.hiddenShare * 100.f))) +
                     " % of it hidden behind items of its own density from the opening view. ";
  if (!r.nearestMarkMm) {
    text += "The bag was cleared: a miss.";
  } else {
    text += (marks.size() == 1 ? std::string("The mark") : "Mark " + std::to_string(*r.nearestMark + 1) + ", the nearest,") +
            " lay " + roundedMm(*r.nearestMarkMm) + " mm from it: " +
            (r.hit ? "a hit." : "a miss (a hit is within " + roundedMm(Projection::kHitMarginMm) + " mm).");
  }
  r.message = text + " The same bag comes back without it, to be decided for real.";
  return r;
}

}  // namespace unveil::session

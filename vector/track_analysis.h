// Finding unusual tracks: the total turning of a polyline in the horizontal plane (loops, holding patterns).
#pragma once

#include <cstddef>
#include <vector>

#include "vector/polyline.h"

namespace unveil::vector {

struct TrackTurning {
  std::size_t index = 0;       // into the polylines given
  double netTurnDegrees = 0;   // signed sum of heading changes: +-360 per full loop in one direction
  double totalTurnDegrees = 0; // sum of absolute heading changes
  double extentMm = 0;         // larger side of the horizontal bounding box
  PointMm centreMm;            // centre of the bounding box
};

// Heading changes are taken between moves of at least minStepMm (position noise of a slow or parked aircraft
// would otherwise add turns); a change over 150 degrees in one step is a data jump, not a turn, and is skipped.
TrackTurning measureTurning(const Polyline& line, double minStepMm);

// Where a track dwells longest: its points binned into square cells of cellMm (x, y); the fullest cell's mean
// position, and the RMS distance of its points from there. For a looping track, the loops.
struct TrackSpot {
  PointMm centreMm;
  double radiusMm = 0;
  std::size_t points = 0;
};
TrackSpot densestSpot(const Polyline& line, double cellMm);

// Tracks whose |net turning| reaches minNetTurnDegrees and whose extent reaches minExtentMm, most turning first.
std::vector<TrackTurning> findLoopingTracks(const std::vector<Polyline>& lines, double minStepMm,
                                            double minNetTurnDegrees, double minExtentMm);

}  // namespace unveil::vector

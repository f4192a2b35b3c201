// Turning a RenderView into what the per-pixel code consumes: baked tables, skip flags, the lens frame.
#pragma once

#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <vector>

#include "render/core/ray_march.h"
#include "render/view/render_view.h"
#include "render/volume/skip_grid.h"
#include "render/volume/volume.h"

namespace unveil {

// The smallest step prepareFrame accepts, in voxels of the smallest spacing (the protocol's floor is higher): at
// it, every segment through a volume of equal spacings within VolumeLimits fits kMaxSegmentSlots.
constexpr float kMinStepVoxels = 1.f / 64.f;
// A lens whose centre line, counted from the volume's centre, is longer than this many bounding radii of the
// volume is marched with localSegments (LensFrame): below it, positions measured from the start of a ray keep a
// precision far under a voxel; above it (waypoints or a stop point kilometres away) they would not.
constexpr float kLocalLensSegmentsRadii = 1024.f;

// A bad view (nothing to pick under the lens centre, a degenerate camera, a value that is not a finite number);
// the message says which.
class FrameError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A lens with every automatic value resolved to a number, so it can be replayed explicitly.
struct ResolvedLens {
  LensSettings settings;       // target, standoffMm and fovDegrees are all set
  float alpha0Degrees = 0.f;   // the angle the lens disk subtends in the original view
  float radiusPx = 0.f;        // after clampLensRadiusPx
};

// RenderParams plus the host memory its views point into. Movable (vectors keep their buffers), not copyable.
struct PreparedFrame {
  RenderParams params;
  std::vector<Vec4f> lut;
  std::vector<Vec4f> focusLut;
  std::shared_ptr<const std::vector<std::uint8_t>> occupied;       // skipTable: brick flags, then empty radii
  std::shared_ptr<const std::vector<std::uint8_t>> focusOccupied;  // null: the lens uses the frame's
  std::optional<ResolvedLens> lens;
  // False: the backend renders with those of its per-volume tables that are built already and builds none (the
  // CPU: bricks for the cell distances, which changes no pixel, and central differences for the normals), so that
  // an interactive frame of a bag just opened does not wait for them; a frame that waits builds them.
  bool waitsForTables = true;

  PreparedFrame() = default;
  PreparedFrame(PreparedFrame&&) = default;
  PreparedFrame& operator=(PreparedFrame&&) = default;
  PreparedFrame(const PreparedFrame&) = delete;
  PreparedFrame& operator=(const PreparedFrame&) = delete;
};

// Bakes the frame. A lens whose target, standoff and field of view are all given is taken as it is; one with an
// automatic value is resolved first (resolveLens). `ranges` may be null: then empty-space skipping is off.
// Throws FrameError.
PreparedFrame prepareFrame(const Volume& volume, const BrickRanges* ranges, const RenderView& view);

class TargetRegionCache;  // render/lens/lens_auto.h

// Resolves the lens of `view` (which must have one): picks its target when it has none and searches the
// automatic standoff and field of view. The search reads the volume (milliseconds on the CPU); callers that
// render many frames of one lens resolve it once and render with the result, and pass the volume's cache of
// grown regions (TargetRegionCache), which holds the target's region from one resolve to the next.
ResolvedLens resolveLens(const Volume& volume, const RenderView& view, TargetRegionCache* regions = nullptr);
// How many times resolveLens has run in this process (for tests that check a lens is resolved once).
std::uint64_t lensResolveCount();

// True when every automatic value of the lens (target, standoff, field of view) is given.
bool lensIsExplicit(const LensSettings& lens);

// The one clamp of a lens radius: [kMinRadiusPx, min(width, height) / 2].
float clampLensRadiusPx(float radiusPx, int widthPx, int heightPx);

// Rows [y0, y1) of a frame: what a band render covers (RenderBackend::renderRows). The default is every row,
// whatever the frame's height.
struct RowBand {
  static constexpr int kToLastRow = std::numeric_limits<int>::max();
  int y0 = 0;
  int y1 = kToLastRow;

  int rows() const { return y1 - y0; }
  // The band in a frame of `height` rows (kToLastRow becomes height); throws std::invalid_argument unless
  // 0 <= y0 <= y1 <= height.
  RowBand within(int height) const;
  friend bool operator==(const RowBand&, const RowBand&) = default;
};

struct PickResult {
  bool hit = false;
  Vec3f point;
};
// The first point where opacity reaches the pick threshold on the ray through (px, py) as displayed by `frame`.
PickResult pickAt(const Volume& volume, const PreparedFrame& frame, Vec2f px);

// Lens frame for a resolved lens under a camera (with the animation's easing applied to progress).
LensFrame makeLensFrame(const ResolvedLens& lens, const CameraFrame& camera);

// Whether the lens's centre line reaches farther than kLocalLensSegmentsRadii from the volume's bounding sphere
// (centre, radius): then prepareFrame sets LensFrame::localSegments.
bool lensNeedsLocalSegments(const LensFrame& lens, Vec3f boundsCenter, float boundsRadius);

// The angle in degrees that a disk of radiusPx subtends for this camera.
float lensDiskAngleDegrees(const CameraFrame& camera, float radiusPx);

}  // namespace unveil

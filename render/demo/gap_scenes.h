// Scenes for the lens's automatic path: a target of its occluders' density seen through one narrow gap, and
// the share of the target a lens shows while the camera orbits (docs/lens.md, "Measured").
#pragma once

#include <vector>

#include "render/lens/lens_path.h"
#include "render/view/render_view.h"
#include "render/volume/volume.h"

namespace unveil {

enum class GapSceneKind {
  kCylindersAroundStar,  // a flat star inside nested hollow cylinders, capped towards the eye
  kSphereLayers,         // a small box behind layers of overlapping solid spheres
  kBottlesAroundBlade,   // a thin blade among rings of solid bottles in front of and beside it
};
const char* gapSceneKindName(GapSceneKind kind);

struct GapSceneSpec {
  GapSceneKind kind = GapSceneKind::kCylindersAroundStar;
  int layers = 1;                      // 1 to 3 layers of occluders
  Vec3f viewDirection{0.f, -1.f, 0.f};  // from the target towards the eye, through the gap
  int sizeVoxels = 64;                 // a cube of 1 mm voxels; the geometry scales with it
  float gapRadiusVoxels = 2.5f;        // the tunnel cut through every occluder along the view
};

// The same scene three times: everything, the occluders alone, the target alone.
struct GapScene {
  GapSceneSpec spec;
  Volume withTarget;
  Volume withoutTarget;
  Volume targetOnly;
  Vec3f targetCenterMm;
  Vec3f sceneUp;          // the yaw axis of an orbit
  CameraSettings camera;  // looks at the target centre through the gap
  TransferFunction transferFunction;  // one opacity for target and occluders alike
};

// Throws std::invalid_argument for layer counts outside 1..3, sizes below 32 or a zero view direction.
GapScene makeGapScene(const GapSceneSpec& spec);

// The camera turned about the point it looks at: yaw about its up, then pitch about its right (positive: the
// eye rises).
CameraSettings orbitAboutCenter(const CameraSettings& camera, float yawDegrees, float pitchDegrees);

// Pixels inside the lens where the images with and without the target differ, over the pixels inside the lens
// where the target alone shows; the three volumes are rendered with the same, fully resolved lens.
struct LensShare {
  float share = 0.f;
  int targetPixels = 0;
  int visiblePixels = 0;
};
LensShare lensVisibleShare(const GapScene& scene, const RenderView& resolvedView);

struct GapOrbitSettings {
  int width = 128;
  int height = 128;
  float lensRadiusPx = 36.f;
  std::vector<float> yawDegrees{0.f, 5.f, 10.f, 15.f, 20.f};
  std::vector<float> pitchDegrees{5.f, 10.f, 15.f, 20.f};
  bool straightToo = true;  // also measure the straight axis at each step
};

struct GapOrbitStep {
  float yawDegrees = 0.f;
  float pitchDegrees = 0.f;
  LensPathKind kind = LensPathKind::kStraight;
  int waypoints = 0;
  float autoShare = 0.f;
  float straightShare = -1.f;  // -1: not measured
  double chooseMs = 0.0;       // chooseLensPath
};

struct GapOrbitResult {
  LensGap gap;
  Vec3f targetMm;  // picked at the start
  std::vector<GapOrbitStep> steps;
};

// Opens the lens by a pick on the target's visible part, keeps its gap, then orbits: at each step the lens
// follows the target on screen, the automatic path is chosen (the session's order of calls) and the shares
// measured. Yaw steps first, then pitch steps.
GapOrbitResult measureGapOrbit(const GapScene& scene, const GapOrbitSettings& settings,
                               const LensPathGridSolver& solver = {});

// The view of one orbit step with its lens resolved: the path given (empty: straight), target and geometry fixed.
RenderView gapOrbitView(const GapScene& scene, const GapOrbitSettings& settings, Vec3f targetMm, float yawDegrees,
                        float pitchDegrees, const std::vector<Vec3f>& path);

}  // namespace unveil

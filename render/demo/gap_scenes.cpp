// Gap scenes for the lens's automatic path, and the orbit that measures how much of the target a lens shows.
#include "render/demo/gap_scenes.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

#include "render/cpu/cpu_renderer.h"
#include "render/frame.h"
#include "render/volume/skip_grid.h"

namespace unveil {

namespace {

// Target and occluders share one material value (normalised), so no transfer function can tell them apart.
constexpr float kMaterialValue = 0.8f;
constexpr float kRawMax = 255.f;
// A pixel shows the target alone when it is this far from the background; it shows the target in the scene
// when the images with and without the target differ by more than this.
constexpr int kShowLevel = 8;
constexpr int kDifferLevel = 8;
// Geometry at 64 voxels, scaled with the volume's size.
constexpr float kBaseSize = 64.f;
constexpr float kCameraDistanceSizes = 3.f;  // eye distance in volume edges
constexpr float kCameraFovYDegrees = 30.f;
constexpr float kLensFovDegrees = 120.f;

struct Frame {
  Vec3f f, u, r;  // towards the eye, up, right
};

// A star in the (u, r) plane with five points.
bool inStar(float qf, float qu, float qr, float s) {
  if (std::fabs(qf) > 1.f) return false;
  const float rho = std::sqrt(qu * qu + qr * qr);
  const float phi = std::atan2(qu, qr);
  float t = std::fmod(phi * 5.f / (2.f * kPi) + 10.f, 1.f);
  const float point = std::fabs(1.f - 2.f * t);  // 1 at a tip, 0 between tips
  const float outer = 9.f * s, inner = 4.f * s;
  return rho <= inner + (outer - inner) * point;
}

bool inBox(float qf, float qu, float qr, float s) {
  return std::fabs(qf) <= 2.f * s && std::fabs(qu) <= 5.f * s && std::fabs(qr) <= 3.5f * s;
}

// A blade along u, tapering towards +u, 1.5 voxels thick.
bool inBlade(float qf, float qu, float qr, float s) {
  if (std::fabs(qf) > 0.75f || std::fabs(qu) > 11.f * s) return false;
  const float halfWidth = 2.5f * s * (1.f - 0.7f * std::max(qu, 0.f) / (11.f * s));
  return std::fabs(qr) <= halfWidth;
}

// Nested hollow cylinders about the view axis f around the target, each closed in front by a cap and open at the
// back, walls two voxels thick: the fish-eye sees their walls askew, never a wall that faces it like the target.
bool inCylinders(float qf, float qu, float qr, float s, int layers) {
  const float rho = std::sqrt(qu * qu + qr * qr);
  const float wall = std::max(1.f, s);
  for (int k = 0; k < layers; ++k) {
    const float radius = (13.f + 5.f * static_cast<float>(k)) * s;
    const float front = (15.f + 4.f * static_cast<float>(k)) * s;
    if (std::fabs(rho - radius) <= wall && qf >= -radius && qf <= front + wall) return true;
    if (std::fabs(qf - front) <= wall && rho <= radius + wall) return true;
  }
  return false;
}

// Layers of overlapping solid spheres on a square lattice, in planes in front of the target.
bool inSphereLayers(float qf, float qu, float qr, float s, int layers) {
  const float radius = 3.f * s, spacing = 5.f * s, reach = 20.f * s;
  for (int k = 0; k < layers; ++k) {
    const float depth = (16.f + 5.f * static_cast<float>(k)) * s;
    if (std::fabs(qf - depth) > radius) continue;
    const float shift = 0.5f * spacing * static_cast<float>(k % 2);  // alternate layers stagger
    const float cu = std::round((qu - shift) / spacing) * spacing + shift;
    const float cr = std::round((qr - shift) / spacing) * spacing + shift;
    if (std::fabs(cu) > reach || std::fabs(cr) > reach) continue;
    const float du = qu - cu, dr = qr - cr, df = qf - depth;
    if (du * du + dr * dr + df * df <= radius * radius) return true;
  }
  return false;
}

// Rings of solid bottles standing along u in front of and beside the target, neighbours overlapping a little.
bool inBottles(float qf, float qu, float qr, float s, int layers) {
  const float radius = 3.5f * s, halfHeight = 14.f * s;
  if (std::fabs(qu) > halfHeight) return false;
  const float rho = std::sqrt(qf * qf + qr * qr);
  const float phi = std::atan2(qr, qf);
  constexpr float kReachDegrees = 110.f;  // from the view direction, either way: none behind the target
  for (int k = 0; k < layers; ++k) {
    const float ring = (14.f + 5.f * static_cast<float>(k)) * s;
    if (std::fabs(rho - ring) > radius) continue;
    const int count = static_cast<int>(std::ceil(2.f * kPi * ring / (1.8f * radius)));
    const float step = 2.f * kPi / static_cast<float>(count);
    const float offset = 0.5f * step * static_cast<float>(k % 2);
    const float nearest = std::round((phi - offset) / step) * step + offset;
    if (std::fabs(nearest) > radiansFromDegrees(kReachDegrees)) continue;
    const float bf = ring * std::cos(nearest), br = ring * std::sin(nearest);
    const float df = qf - bf, dr = qr - br;
    if (df * df + dr * dr <= radius * radius) return true;
  }
  return false;
}

Frame frameFor(Vec3f view) {
  Frame fr;
  fr.f = normalize(view);
  const Vec3f hint = std::fabs(fr.f.z) < 0.9f ? Vec3f{0, 0, 1} : Vec3f{0, 1, 0};
  fr.u = normalize(hint - fr.f * dot(hint, fr.f));
  fr.r = cross(fr.u, fr.f);
  return fr;
}

Volume makeVolume(int n) {
  Volume v(VoxelType::kUint8, Vec3i{n, n, n}, Vec3f{1.f, 1.f, 1.f});
  v.setValueRange(0.f, kRawMax);
  return v;
}

int maxChannel(const std::uint8_t* p, Vec3f background) {
  int d = 0;
  const float bg[3] = {background.x, background.y, background.z};
  for (int c = 0; c < 3; ++c) d = std::max(d, std::abs(int(p[c]) - int(std::lround(bg[c] * 255.f))));
  return d;
}

int maxDifference(const std::uint8_t* a, const std::uint8_t* b) {
  int d = 0;
  for (int c = 0; c < 3; ++c) d = std::max(d, std::abs(int(a[c]) - int(b[c])));
  return d;
}

ImageRgba8 renderOn(CpuRenderer& renderer, const Volume& volume, const RenderView& view) {
  const BrickRanges ranges = computeBrickRanges(volume);
  const PreparedFrame frame = prepareFrame(volume, &ranges, view);
  ImageRgba8 image;
  renderer.render(volume, frame, image);
  return image;
}

CameraFrame cameraFrameOf(const RenderView& view) {
  const CameraSettings& c = view.camera;
  return makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, view.width, view.height);
}

}  // namespace

const char* gapSceneKindName(GapSceneKind kind) {
  switch (kind) {
    case GapSceneKind::kCylindersAroundStar: return "cylinders-star";
    case GapSceneKind::kSphereLayers: return "sphere-layers";
    case GapSceneKind::kBottlesAroundBlade: return "bottles-blade";
  }
  return "unknown";
}

GapScene makeGapScene(const GapSceneSpec& spec) {
  if (spec.layers < 1 || spec.layers > 3) throw std::invalid_argument("gap scene: 1 to 3 layers of occluders");
  if (spec.sizeVoxels < 32) throw std::invalid_argument("gap scene: at least 32 voxels a side");
  if (!(length(spec.viewDirection) > 0.f)) throw std::invalid_argument("gap scene: the view direction is zero");
  GapScene scene;
  scene.spec = spec;
  const int n = spec.sizeVoxels;
  const float s = static_cast<float>(n) / kBaseSize;
  const Frame fr = frameFor(spec.viewDirection);
  const Vec3f center{0.5f * static_cast<float>(n), 0.5f * static_cast<float>(n), 0.5f * static_cast<float>(n)};
  scene.targetCenterMm = center;
  scene.sceneUp = fr.u;
  scene.withTarget = makeVolume(n);
  scene.withoutTarget = makeVolume(n);
  scene.targetOnly = makeVolume(n);
  const float raw = kMaterialValue * kRawMax;
  const float gap = spec.gapRadiusVoxels;
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f q = Vec3f{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f} - center;
        const float qf = dot(q, fr.f), qu = dot(q, fr.u), qr = dot(q, fr.r);
        bool target = false, occluder = false;
        switch (spec.kind) {
          case GapSceneKind::kCylindersAroundStar:
            target = inStar(qf, qu, qr, s);
            occluder = inCylinders(qf, qu, qr, s, spec.layers);
            break;
          case GapSceneKind::kSphereLayers:
            target = inBox(qf, qu, qr, s);
            occluder = inSphereLayers(qf, qu, qr, s, spec.layers);
            break;
          case GapSceneKind::kBottlesAroundBlade:
            target = inBlade(qf, qu, qr, s);
            occluder = inBottles(qf, qu, qr, s, spec.layers);
            break;
        }
        // The one gap: a tunnel along the view, from the target towards the eye.
        if (occluder && qf > 0.f && qu * qu + qr * qr < gap * gap) occluder = false;
        if (target || occluder) scene.withTarget.setRaw(x, y, z, raw);
        if (occluder) scene.withoutTarget.setRaw(x, y, z, raw);
        if (target) scene.targetOnly.setRaw(x, y, z, raw);
      }
  scene.camera = CameraSettings{center + fr.f * (kCameraDistanceSizes * static_cast<float>(n)), center, fr.u,
                                kCameraFovYDegrees};
  const Vec4f color{0.95f, 0.8f, 0.5f, 0.9f};
  scene.transferFunction = {{{0.f, Vec4f{0, 0, 0, 0}}, {0.39f, Vec4f{0, 0, 0, 0}}, {0.4f, color}, {1.f, color}}};
  return scene;
}

CameraSettings orbitAboutCenter(const CameraSettings& camera, float yawDegrees, float pitchDegrees) {
  CameraSettings out = camera;
  const Vec3f up = normalize(camera.up);
  Vec3f offset = rotateAbout(camera.eye - camera.center, up, radiansFromDegrees(yawDegrees));
  const Vec3f right = normalize(cross(normalize(-offset), up));
  offset = rotateAbout(offset, right, -radiansFromDegrees(pitchDegrees));
  out.eye = camera.center + offset;
  return out;
}

LensShare lensVisibleShare(const GapScene& scene, const RenderView& view) {
  if (!view.lens) throw std::invalid_argument("lensVisibleShare: the view has no lens");
  CpuRenderer renderer;
  const ImageRgba8 with = renderOn(renderer, scene.withTarget, view);
  const ImageRgba8 without = renderOn(renderer, scene.withoutTarget, view);
  const ImageRgba8 alone = renderOn(renderer, scene.targetOnly, view);
  const LensSettings& lens = *view.lens;
  LensShare share;
  for (int y = 0; y < view.height; ++y)
    for (int x = 0; x < view.width; ++x) {
      const float dx = static_cast<float>(x) + 0.5f - lens.centerPx.x, dy = static_cast<float>(y) + 0.5f - lens.centerPx.y;
      if (dx * dx + dy * dy >= lens.radiusPx * lens.radiusPx) continue;
      if (maxChannel(alone.at(x, y), view.background) <= kShowLevel) continue;
      ++share.targetPixels;
      if (maxDifference(with.at(x, y), without.at(x, y)) > kDifferLevel) ++share.visiblePixels;
    }
  share.share = share.targetPixels > 0 ? static_cast<float>(share.visiblePixels) / static_cast<float>(share.targetPixels) : 0.f;
  return share;
}

RenderView gapOrbitView(const GapScene& scene, const GapOrbitSettings& settings, Vec3f targetMm, float yawDegrees,
                        float pitchDegrees, const std::vector<Vec3f>& path) {
  RenderView view;
  view.width = settings.width;
  view.height = settings.height;
  view.camera = orbitAboutCenter(scene.camera, yawDegrees, pitchDegrees);
  view.transferFunction = scene.transferFunction;
  view.shading.enabled = 1;
  view.background = {0.f, 0.f, 0.f};
  LensSettings lens;
  Vec2f px{0.5f * static_cast<float>(view.width), 0.5f * static_cast<float>(view.height)};
  projectToScreen(cameraFrameOf(view), targetMm, px);  // the lens follows its target on screen
  lens.centerPx = px;
  lens.radiusPx = settings.lensRadiusPx;
  lens.target = targetMm;
  lens.fovDegrees = kLensFovDegrees;
  lens.path = path;
  view.lens = lens;
  view.lens = resolveLens(scene.withTarget, view).settings;  // the automatic standoff, then fixed for all three
  return view;
}

GapOrbitResult measureGapOrbit(const GapScene& scene, const GapOrbitSettings& settings, const LensPathGridSolver& solver) {
  GapOrbitResult result;
  // Open the lens: a pick at the centre of the target's visible part, seen through the gap.
  RenderView open;
  open.width = settings.width;
  open.height = settings.height;
  open.camera = scene.camera;
  open.transferFunction = scene.transferFunction;
  LensSettings lens;
  Vec2f px{0.5f * static_cast<float>(open.width), 0.5f * static_cast<float>(open.height)};
  projectToScreen(cameraFrameOf(open), scene.targetCenterMm, px);
  lens.centerPx = px;
  lens.radiusPx = settings.lensRadiusPx;
  lens.fovDegrees = kLensFovDegrees;
  open.lens = lens;
  result.targetMm = *resolveLens(scene.withTarget, open).settings.target;
  result.gap = findLensGap(scene.withTarget, scene.transferFunction, scene.camera.eye, result.targetMm);

  std::vector<std::pair<float, float>> angles;
  for (float yaw : settings.yawDegrees) angles.push_back({yaw, 0.f});
  for (float pitch : settings.pitchDegrees) angles.push_back({0.f, pitch});
  std::vector<Vec3f> lastFree;
  const BrickRanges ranges = computeBrickRanges(scene.withTarget);
  for (const auto& [yaw, pitch] : angles) {
    GapOrbitStep step;
    step.yawDegrees = yaw;
    step.pitchDegrees = pitch;
    const CameraSettings camera = orbitAboutCenter(scene.camera, yaw, pitch);
    LensPathRequest request;
    request.eyeMm = camera.eye;
    request.targetMm = result.targetMm;
    request.gap = result.gap;
    request.lastFreePath = lastFree;
    const auto start = std::chrono::steady_clock::now();
    const LensPath path = chooseLensPath(scene.withTarget, &ranges, scene.transferFunction, request, solver);
    step.chooseMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (path.kind != LensPathKind::kNoFreePath) lastFree = path.waypoints;
    step.kind = path.kind;
    step.waypoints = static_cast<int>(path.waypoints.size());
    step.autoShare = lensVisibleShare(scene, gapOrbitView(scene, settings, result.targetMm, yaw, pitch, path.waypoints)).share;
    if (settings.straightToo) {
      step.straightShare = lensVisibleShare(scene, gapOrbitView(scene, settings, result.targetMm, yaw, pitch, {})).share;
    }
    result.steps.push_back(step);
  }
  return result;
}

}  // namespace unveil

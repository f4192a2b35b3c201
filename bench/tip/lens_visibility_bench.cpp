// Threat image projection against the lens: bags packed from real scans (variants of the shipped packing), a
// threat projected into each behind items of its own density, and the share of the threat visible without the
// lens and inside the lens after a pick on its visible part (default lens settings). Prints a Markdown table.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "session/view_conversion.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"
#include "render/backend.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/pack/bag_packer.h"
#include "render/tip/projection.h"
#include "render/tip/tip_composite.h"

using namespace unveil;

namespace {

// A pixel whose largest channel difference exceeds this shows something else (JPEG-free PNG renders, so noise is
// nil; this only ignores the faintest blending).
constexpr int kDifferentLevels = 8;
// Candidate pixels tried for the pick, nearest the visible part's centre first.
constexpr int kMaxPickTries = 4096;
// Items move by at most this much (mm) between variants, within what keeps them inside the suitcase.
constexpr float kMaxItemShiftMm = 25.f;
constexpr float kMaxThreatGroupShiftMm = 12.f;
// A projection counts as hidden behind its own density from this share of its voxels on.
constexpr float kMinHiddenShare = 0.3f;

struct Options {
  std::filesystem::path spec = UNVEIL_SOURCE_DIR "/examples/packs/real-items-bag.json";
  std::filesystem::path view = UNVEIL_SOURCE_DIR "/examples/packs/real-items-default.json";
  int bags = 20;
  int firstBag = 0;
  std::vector<std::string> threats{"ceramic-knife", "shuriken", "handgun", "kitchen-knife", "pipe-bomb", "bottle"};
  std::filesystem::path images;  // where to write the first bag's pictures (empty: none)
  int threads = 0;
  // Lens settings other than the defaults, and the placement's minimum gap to its occluders (mm).
  std::optional<std::optional<float>> lensFov, lensStandoff;  // outer empty: default; inner empty: auto
  float minGapMm = 0.f;
  // When set, the lens's focus transfer function is the view's with every opacity times this (see-through focus).
  std::optional<float> focusOpacityScale;
};

std::optional<float> numberOrAuto(const std::string& text) {
  if (text == "auto") return std::nullopt;
  return std::stof(text);
}

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class Random {
 public:
  explicit Random(std::uint64_t seed) : state_(seed * 0x9e3779b97f4a7c15ull + 1) {}
  float uniform(float lo, float hi) {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    z ^= z >> 31;
    return lo + (hi - lo) * static_cast<float>(z >> 40) / 16777216.f;
  }

 private:
  std::uint64_t state_;
};

// Variant k of the packing: another seed (folds, scattered items), every item moved within the room its box has
// in the suitcase, the mugs and their shuriken moved together.
nlohmann::json variant(const nlohmann::json& base, const std::vector<PlacedItem>& boxes, Vec3f lo, Vec3f hi, int k) {
  nlohmann::json j = base;
  Random random(static_cast<std::uint64_t>(k) + 1);
  j["seed"] = base.value("seed", 1) + k;
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    auto& c = j["items"][i]["centerMm"];
    const float room[3][2] = {{lo.x - boxes[i].boxMinMm.x, hi.x - boxes[i].boxMaxMm.x},
                              {lo.y - boxes[i].boxMinMm.y, hi.y - boxes[i].boxMaxMm.y},
                              {lo.z - boxes[i].boxMinMm.z, hi.z - boxes[i].boxMaxMm.z}};
    for (int a = 0; a < 2; ++a) {  // x and y; items keep their height
      const float minShift = std::max(-kMaxItemShiftMm, room[a][0] + 0.5f), maxShift = std::min(kMaxItemShiftMm, room[a][1] - 0.5f);
      if (maxShift > minShift) c[a] = c[a].get<float>() + random.uniform(minShift, maxShift);
    }
  }
  if (j.contains("threat")) {
    const float dx = random.uniform(-kMaxThreatGroupShiftMm, kMaxThreatGroupShiftMm);
    const float dy = random.uniform(-kMaxThreatGroupShiftMm, kMaxThreatGroupShiftMm);
    auto& t = j["threat"];
    t["centerMm"][0] = t["centerMm"][0].get<float>() + dx;
    t["centerMm"][1] = t["centerMm"][1].get<float>() + dy;
    for (auto& mug : t["mugs"]) {
      mug["centerMm"][0] = mug["centerMm"][0].get<float>() + dx;
      mug["centerMm"][1] = mug["centerMm"][1].get<float>() + dy;
    }
  }
  return j;
}

int channelDifference(const ImageRgba8& a, const ImageRgba8& b, std::size_t pixel) {
  int d = 0;
  for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(a.pixels[4 * pixel + k]) - int(b.pixels[4 * pixel + k])));
  return d;
}

bool showsSomething(const ImageRgba8& alone, std::size_t pixel, Vec3f background) {
  int d = 0;
  const float bg[3] = {background.x, background.y, background.z};
  for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(alone.pixels[4 * pixel + k]) - int(std::lround(bg[k] * 255.f))));
  return d > kDifferentLevels;
}

struct Share {
  std::size_t counted = 0, shows = 0;  // of the threat's pixels, those counted, and all it shows in
  double share() const { return shows ? static_cast<double>(counted) / static_cast<double>(shows) : 0.0; }
};

// Of the pixels where the threat alone shows (inside `disk` when given), those where the bag with and without it
// differ (the threat changes the picture), or, given `marked`, those where either the real composite or the
// marker composite differs from the bag without it (`seen`: nothing occludes the threat there, though it may have
// the colour of what lies behind it).
Share threatShare(const ImageRgba8& with, const ImageRgba8& without, const ImageRgba8& alone, Vec3f background,
                  std::optional<std::pair<Vec2f, float>> disk, const ImageRgba8* marked = nullptr) {
  Share s;
  for (int y = 0; y < with.height; ++y)
    for (int x = 0; x < with.width; ++x) {
      if (disk) {
        const float dx = static_cast<float>(x) + 0.5f - disk->first.x, dy = static_cast<float>(y) + 0.5f - disk->first.y;
        if (dx * dx + dy * dy >= disk->second * disk->second) continue;
      }
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(with.width) + static_cast<std::size_t>(x);
      if (!showsSomething(alone, i, background)) continue;
      ++s.shows;
      if (channelDifference(with, without, i) > kDifferentLevels ||
          (marked && channelDifference(*marked, without, i) > kDifferentLevels)) {
        ++s.counted;
      }
    }
  return s;
}

// From `from` towards `to`, the distance (mm) to the first item of the given value (two samples in a row inside the
// band, half a voxel apart): the room between a picked threat and the item of its density in front of it.
std::optional<float> gapToSameDensity(const Volume& bag, Vec3f from, Vec3f to, float value, float tolerance) {
  const Vec3f s = bag.spacingMm();
  const float step = 0.5f * std::min(s.x, std::min(s.y, s.z));
  const Vec3f d = normalize(to - from);
  const Vec3i n = bag.dims();
  int run = 0;
  float start = 0.f;
  for (float t = step; t < length(to - from); t += step) {
    const Vec3f p = from + d * t;
    const int x = static_cast<int>(p.x / s.x), y = static_cast<int>(p.y / s.y), z = static_cast<int>(p.z / s.z);
    if (p.x < 0 || p.y < 0 || p.z < 0 || x >= n.x || y >= n.y || z >= n.z) break;
    if (std::fabs(bag.rawAt(x, y, z) - value) <= tolerance) {
      if (run++ == 0) start = t;
      if (run >= 2) return start;
    } else {
      run = 0;
    }
  }
  return std::nullopt;
}

// Over the threat's voxels that an item of its own density hides from the viewer (a sample of them): the median
// distance from the voxel to that item, mm. The room the lens has between occluder and threat.
std::optional<float> medianOccluderGapMm(const Volume& bag, const Projection& p, float tolerance) {
  constexpr std::size_t kMaxSamples = 1500;
  std::vector<float> gaps;
  const Vec3f s = bag.spacingMm();
  const std::size_t total = p.coverage.size();
  const std::size_t stride = std::max<std::size_t>(1, total / (kMaxSamples * 8));
  for (std::size_t i = 0; i < total && gaps.size() < kMaxSamples; i += stride) {
    if (p.coverage[i] < 128) continue;
    const int x = static_cast<int>(i % static_cast<std::size_t>(p.sizeVoxels.x));
    const int y = static_cast<int>((i / static_cast<std::size_t>(p.sizeVoxels.x)) % static_cast<std::size_t>(p.sizeVoxels.y));
    const int z = static_cast<int>(i / (static_cast<std::size_t>(p.sizeVoxels.x) * static_cast<std::size_t>(p.sizeVoxels.y)));
    const Vec3f from{(static_cast<float>(p.originVoxel.x + x) + 0.5f) * s.x, (static_cast<float>(p.originVoxel.y + y) + 0.5f) * s.y,
                     (static_cast<float>(p.originVoxel.z + z) + 0.5f) * s.z};
    if (const auto g = gapToSameDensity(bag, from, from + p.towardsViewer * 2000.f, p.primaryValue, tolerance)) gaps.push_back(*g);
  }
  if (gaps.empty()) return std::nullopt;
  std::nth_element(gaps.begin(), gaps.begin() + static_cast<std::ptrdiff_t>(gaps.size() / 2), gaps.end());
  return gaps[gaps.size() / 2];
}

// True when the threat covers a voxel within one voxel of the point: a pick that landed on the threat itself, not on
// an item beside it.
bool onThreat(const Projection& p, Vec3f pointMm) {
  const Vec3f s = p.bagSpacingMm;
  const int cx = static_cast<int>(std::floor(pointMm.x / s.x)) - p.originVoxel.x,
            cy = static_cast<int>(std::floor(pointMm.y / s.y)) - p.originVoxel.y,
            cz = static_cast<int>(std::floor(pointMm.z / s.z)) - p.originVoxel.z;
  for (int z = cz - 1; z <= cz + 1; ++z)
    for (int y = cy - 1; y <= cy + 1; ++y)
      for (int x = cx - 1; x <= cx + 1; ++x) {
        if (x < 0 || y < 0 || z < 0 || x >= p.sizeVoxels.x || y >= p.sizeVoxels.y || z >= p.sizeVoxels.z) continue;
        const std::size_t i = (static_cast<std::size_t>(z) * static_cast<std::size_t>(p.sizeVoxels.y) + static_cast<std::size_t>(y)) *
                                  static_cast<std::size_t>(p.sizeVoxels.x) + static_cast<std::size_t>(x);
        if (p.coverage[i] > 0) return true;
      }
  return false;
}

ImageRgba8 render(RenderBackend& backend, const LoadedVolume& volume, const RenderView& view) {
  const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
  ImageRgba8 image;
  backend.render(volume, frame, image);
  return image;
}

double msSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
      return argv[++i];
    };
    if (a == "--spec") o.spec = next();
    else if (a == "--view") o.view = next();
    else if (a == "--bags") o.bags = std::stoi(next());
    else if (a == "--first") o.firstBag = std::stoi(next());
    else if (a == "--images") o.images = next();
    else if (a == "--threads") o.threads = std::stoi(next());
    else if (a == "--lens-fov") o.lensFov = numberOrAuto(next());
    else if (a == "--lens-standoff") o.lensStandoff = numberOrAuto(next());
    else if (a == "--min-gap") o.minGapMm = std::stof(next());
    else if (a == "--focus-opacity") {
      o.focusOpacityScale = std::stof(next());
      if (!(*o.focusOpacityScale > 0.f && *o.focusOpacityScale <= 1.f)) {
        throw std::runtime_error("--focus-opacity must be in (0, 1]");
      }
    }
    else if (a == "--threats") {
      o.threats.clear();
      std::stringstream list(next());
      for (std::string t; std::getline(list, t, ',');) o.threats.push_back(t);
    } else {
      std::fprintf(stderr, "usage: unveil_tip_lens_bench [--spec PACKING.json] [--view VIEW.json] [--bags N] [--first K]\n"
                           "       [--threats a,b,...] [--images DIR] [--threads N] [--lens-fov DEG|auto]\n"
                           "       [--lens-standoff MM|auto] [--min-gap MM] [--focus-opacity SCALE]\n");
      return 2;
    }
  }
  const protocol::ProtocolLimits limits;
  const RenderView view = session::toRender(protocol::parseViewDescription(protocol::parseJsonLimited(readFile(o.view), limits), limits));
  const nlohmann::json base = nlohmann::json::parse(readFile(o.spec));
  const std::filesystem::path baseDir = o.spec.parent_path();
  const auto backend = makeCpuBackend(o.threads);

  // The items' boxes in the shipped packing, to know how far each may move.
  const PackSpec baseSpec = parsePackSpec(base.dump(), baseDir);
  const PackedBag basePacked = packBag(baseSpec);
  const Vec3f wall{baseSpec.suitcase.wallMm, baseSpec.suitcase.wallMm, baseSpec.suitcase.wallMm};
  const Vec3f inLo = baseSpec.suitcase.minMm + wall, inHi = baseSpec.suitcase.maxMm - wall;
  ProjectionOptions projectionOptions;
  projectionOptions.towardsViewer = normalize(view.camera.eye - view.camera.center);
  projectionOptions.minOccluderGapMm = o.minGapMm;

  std::printf("| bag | seed | threat | hidden behind own density (placement) | seen, no lens | seen in lens | "
              "differs, no lens | differs in lens | pick px | standoff mm | fov deg | median gap, hidden part to its occluder, mm | "
              "fan radius at target / threat radius, mm | ms project / composite |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::vector<std::string> notes;
  int seenReached = 0, differsReached = 0, measured = 0;
  for (int k = o.firstBag; k < o.firstBag + o.bags; ++k) {
    const nlohmann::json j = variant(base, basePacked.items, inLo, inHi, k);
    const PackedBag bag = packBag(parsePackSpec(j.dump(), baseDir));
    const MaterialCalibration calibration = calibrationFor(bag.volume);
    // The threat: the first of the list (starting at the bag's turn) whose projection hides behind items of its
    // own density; a bag holds few items of some densities (thin metal parts, no liquids), so not every threat can.
    std::optional<Projection> chosen;
    std::string tried;
    double projectMs = 0.0;
    for (std::size_t t = 0; t < o.threats.size(); ++t) {
      const std::string& name = o.threats[(static_cast<std::size_t>(k) + t) % o.threats.size()];
      const ThreatModel* threat = findThreat(name);
      if (!threat) throw std::runtime_error("unknown threat " + name);
      auto t0 = std::chrono::steady_clock::now();
      try {
        Projection candidate = projectThreat(bag.volume, calibration, *threat, static_cast<std::uint32_t>(k + 1), projectionOptions);
        projectMs += msSince(t0);
        char note[96];
        std::snprintf(note, sizeof note, "%s%s %.2f", tried.empty() ? "" : ", ", name.c_str(), candidate.hiddenShare);
        tried += note;
        if (!chosen || candidate.hiddenShare > chosen->hiddenShare) chosen = std::move(candidate);
        if (chosen->hiddenShare >= kMinHiddenShare) break;
      } catch (const TipError&) {
        projectMs += msSince(t0);
        tried += (tried.empty() ? "" : ", ") + name + " no place";
      }
    }
    if (!chosen) {
      std::printf("| %d | %u | none (%s) | | | | | | | | | | | |\n", k, base.value("seed", 1u) + static_cast<unsigned>(k), tried.c_str());
      continue;
    }
    const Projection& p = *chosen;
    const std::string threatName = p.threatName;
    notes.push_back("bag " + std::to_string(k) + ": " + tried);
    auto t0 = std::chrono::steady_clock::now();
    Volume composite = compositeThreat(bag.volume, p, o.threads);
    const double compositeMs = msSince(t0);
    Volume empty(bag.volume.type(), bag.volume.dims(), bag.volume.spacingMm());
    empty.setValueRange(bag.volume.valueMin(), bag.volume.valueMax());
    Volume alone = compositeThreat(empty, p, o.threads);
    const LoadedVolume withoutV("bag", Volume(bag.volume)), withV("composite", std::move(composite)), aloneV("alone", std::move(alone));

    const ImageRgba8 without = render(*backend, withoutV, view), with = render(*backend, withV, view),
                     aloneImage = render(*backend, aloneV, view);
    const Share plain = threatShare(with, without, aloneImage, view.background, std::nullopt);
    // The same threat in the bag's densest value, to tell camouflage from occlusion among its unseen pixels.
    Projection marker = p;
    std::fill(marker.values.begin(), marker.values.end(), calibration.ceilingValue());
    const LoadedVolume markedV("marked", compositeThreat(bag.volume, marker, o.threads));
    const ImageRgba8 marked = render(*backend, markedV, view);
    const Share plainSeen = threatShare(with, without, aloneImage, view.background, std::nullopt, &marked);
    // A bag measured without the lens only: both shares without it, and why the lens was not opened.
    auto noLensRow = [&](const char* why) {
      std::printf("| %d | %u | %s | %.2f | %.2f (%zu of %zu px) | %s | %.2f (%zu of %zu px) | | | | | | | %.0f / %.0f |\n", k,
                  base.value("seed", 1u) + static_cast<unsigned>(k), threatName.c_str(), p.hiddenShare, plainSeen.share(),
                  plainSeen.counted, plainSeen.shows, why, plain.share(), plain.counted, plain.shows, projectMs, compositeMs);
      ++measured;
    };

    // The pick: a pixel of the threat's visible part, nearest the centre of that part, whose pick lands on the threat
    // itself (within a voxel of it), not on an item in front that it only tints.
    std::vector<std::pair<float, Vec2f>> candidates;
    double cx = 0, cy = 0;
    std::size_t n = 0;
    for (int y = 0; y < with.height; ++y)
      for (int x = 0; x < with.width; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(with.width) + static_cast<std::size_t>(x);
        if (showsSomething(aloneImage, i, view.background) && channelDifference(with, without, i) > kDifferentLevels) {
          candidates.push_back({0.f, Vec2f{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f}});
          cx += x + 0.5, cy += y + 0.5, ++n;
        }
      }
    char line[768];
    if (n == 0) {
      noLensRow("no visible part to pick");
      continue;
    }
    cx /= static_cast<double>(n), cy /= static_cast<double>(n);
    for (auto& c : candidates) {
      const float dx = c.second.x - static_cast<float>(cx), dy = c.second.y - static_cast<float>(cy);
      c.first = dx * dx + dy * dy;
    }
    std::sort(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    const PreparedFrame plainFrame = prepareFrame(withV.volume, nullptr, view);
    std::optional<PickResult> pick;
    Vec2f px;
    for (int t = 0; t < kMaxPickTries && t < static_cast<int>(candidates.size()); ++t) {
      const PickResult r = pickAt(withV.volume, plainFrame, candidates[static_cast<std::size_t>(t)].second);
      if (r.hit && onThreat(p, r.point)) {
        pick = r;
        px = candidates[static_cast<std::size_t>(t)].second;
        break;
      }
    }
    if (!pick) {
      noLensRow("no pick landed on the threat");
      continue;
    }
    // Default lens settings at the pick, resolved on what the screener sees, then replayed on all three volumes.
    RenderView lensView = view;
    LensSettings lens;
    lens.centerPx = px;
    lens.target = pick->point;
    if (o.lensFov) lens.fovDegrees = *o.lensFov;
    if (o.lensStandoff) lens.standoffMm = *o.lensStandoff;
    if (o.focusOpacityScale) {
      TransferFunction focus = view.transferFunction;
      focus.preset.clear();
      for (auto& point : focus.points) point.rgba.w *= *o.focusOpacityScale;
      lens.focusTransferFunction = focus;
    }
    lensView.lens = lens;
    const ResolvedLens resolved = resolveLens(withV.volume, lensView);
    lensView.lens = resolved.settings;
    const ImageRgba8 lensWithout = render(*backend, withoutV, lensView), lensWith = render(*backend, withV, lensView),
                     lensAlone = render(*backend, aloneV, lensView);
    const std::pair<Vec2f, float> disk{px, resolved.radiusPx};
    const Share inLens = threatShare(lensWith, lensWithout, lensAlone, view.background, disk);
    const ImageRgba8 lensMarked = render(*backend, markedV, lensView);
    const Share inLensSeen = threatShare(lensWith, lensWithout, lensAlone, view.background, disk, &lensMarked);
    ++measured;
    if (inLensSeen.share() >= 0.85) ++seenReached;
    if (inLens.share() >= 0.85) ++differsReached;
    const auto gap = medianOccluderGapMm(withoutV.volume, p, calibration.sameDensityTolerance());
    const float fan = *resolved.settings.standoffMm * std::tan(radiansFromDegrees(0.5f * std::min(*resolved.settings.fovDegrees, 179.f)));
    char gapText[32] = "none";
    if (gap) std::snprintf(gapText, sizeof gapText, "%.0f", *gap);
    std::snprintf(line, sizeof line, "| %d | %u | %s | %.2f | %.2f (%zu of %zu px) | %.2f (%zu of %zu px) | %.2f (%zu of %zu px) | %.2f (%zu of %zu px) | (%.0f, %.0f) | %.0f | %.0f | %s | %.0f / %.0f | %.0f / %.0f |\n",
                  k, base.value("seed", 1u) + static_cast<unsigned>(k), threatName.c_str(), p.hiddenShare, plainSeen.share(),
                  plainSeen.counted, plainSeen.shows, inLensSeen.share(), inLensSeen.counted, inLensSeen.shows, plain.share(),
                  plain.counted, plain.shows, inLens.share(), inLens.counted, inLens.shows, px.x, px.y,
                  *resolved.settings.standoffMm, *resolved.settings.fovDegrees, gapText, fan, p.sphereRadiusMm, projectMs, compositeMs);
    std::fputs(line, stdout);
    std::fflush(stdout);
    if (!o.images.empty() && k == o.firstBag) {
      std::filesystem::create_directories(o.images);
      writeImageFile(o.images / "bag.png", without);
      writeImageFile(o.images / "bag-threat.png", with);
      writeImageFile(o.images / "threat-alone.png", aloneImage);
      writeImageFile(o.images / "bag-threat-lens.png", lensWith);
      writeImageFile(o.images / "bag-lens.png", lensWithout);
      writeImageFile(o.images / "threat-alone-lens.png", lensAlone);
      writeImageFile(o.images / "bag-marked-lens.png", lensMarked);
    }
  }
  std::printf("\nIn %d of %d bags at least 0.85 of the threat's lens pixels are seen (nothing occludes them); in %d the "
              "picture differs from the bag without the threat in at least 0.85 of them.\n\nThreats tried per bag "
              "(share hidden behind their own density; the first above %.2f is used, else the best):\n\n",
              seenReached, measured, differsReached, kMinHiddenShare);
  for (const std::string& note : notes) std::printf("- %s\n", note.c_str());
  return 0;
}

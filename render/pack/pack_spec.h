// The packing description of `unveil pack`: a suitcase, scanned items placed in it, clutter and the hidden threat.
// Parsed from JSON with every field checked; the error names the field (see docs/packing.md for the format).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "render/core/vec_math.h"

namespace unveil {

class PackError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct PackLimits {
  // Output grid: voxels per axis and in all (uint16, two bytes each).
  static constexpr int kMaxAxisVoxels = 2048;
  static constexpr std::uint64_t kDefaultMaxVoxels = std::uint64_t{1} << 27;
  // What `unveil pack --max-voxels` may raise the limit to (2 GiB of output; the packer holds about three times it).
  static constexpr std::uint64_t kMaxVoxelsCeiling = std::uint64_t{1} << 30;
  std::uint64_t maxVoxels = kDefaultMaxVoxels;
  static constexpr float kMinSpacingMm = 0.05f;
  static constexpr float kMaxSpacingMm = 50.f;
  static constexpr int kMaxItems = 64;
  static constexpr int kMaxClutterShapes = 512;
  static constexpr int kMaxScatterCount = 2000;
  static constexpr int kMaxMugs = 32;
  static constexpr float kMinScale = 0.05f;
  static constexpr float kMaxScale = 20.f;
  // Positions and sizes beyond this many millimetres are typing mistakes, not luggage.
  static constexpr float kMaxCoordinateMm = 100000.f;
  static constexpr std::size_t kMaxSpecBytes = 1 << 20;
};

struct PackSuitcase {
  Vec3f minMm;
  Vec3f maxMm;
  float wallMm = 5.f;
  float material = 0.33f;
  bool handle = true;
  bool wheels = true;
};

// A voxel box [min, max) of the source volume (a slab of a CT series, say).
struct PackCrop {
  Vec3i min;
  Vec3i max;
};

struct PackItem {
  std::string name;
  std::string file;                 // as written in the description
  std::filesystem::path path;       // resolved against the data root
  Vec3f centerMm;                   // where the centre of the item's box goes in the bag
  Vec3i quarterTurns{0, 0, 0};      // 90-degree turns about x, then y, then z
  float yawDegrees = 0.f;           // then a turn about z
  float scale = 1.f;                // uniform, on the item's own millimetres
  float windowLo = 0.f;             // source values below windowLo are air
  float windowHi = 1.f;             // [windowLo, windowHi] maps linearly to [densityLo, densityHi]
  float densityLo = 0.f;
  float densityHi = 1.f;
  std::optional<PackCrop> crop;
};

struct PackFabric {
  Vec3f minMm;
  Vec3f maxMm;
};

struct PackBox {
  Vec3f minMm;
  Vec3f maxMm;
  float material = 0.38f;
};

struct PackRod {
  Vec3f fromMm;
  Vec3f toMm;
  float radiusMm = 5.f;
  float material = 0.92f;
};

// Small items (coins, batteries, keys, buttons) strewn at seeded positions in a region.
struct PackScatter {
  int count = 0;
  Vec3f minMm;
  Vec3f maxMm;
};

struct PackClutter {
  std::vector<PackFabric> fabric;
  std::vector<PackBox> boxes;
  std::vector<PackRod> rods;
  std::optional<PackScatter> scatter;
};

// The demo bag's threat: a ceramic shuriken with mugs of the same density around it.
struct PackThreat {
  Vec3f centerMm;
  Vec3f facing{0, -1, 0};  // towards the viewer the plate faces
  float radiusMm = 50.f;
  float thicknessMm = 8.f;
  float density = 0.55f;   // the mugs' density too
  std::vector<Vec3f> mugCentersMm;
  float mugRadiusMm = 40.f;
  float mugHeightMm = 95.f;
  float mugWallMm = 6.f;
};

struct PackSpec {
  std::filesystem::path specFile;
  std::filesystem::path dataRoot;
  Vec3i dims;
  Vec3f spacingMm;
  std::uint32_t seed = 1;
  PackSuitcase suitcase;
  std::vector<PackItem> items;
  PackClutter clutter;
  std::optional<PackThreat> threat;
};

// Parses and checks a packing description. Relative item files resolve against dataRootOverride when given,
// else the description's "dataRoot" (relative to baseDir), else baseDir. Checks that every item file exists.
PackSpec parsePackSpec(const std::string& jsonText, const std::filesystem::path& baseDir,
                       const std::optional<std::filesystem::path>& dataRootOverride = std::nullopt,
                       const PackLimits& limits = {});
PackSpec loadPackSpec(const std::filesystem::path& file,
                      const std::optional<std::filesystem::path>& dataRootOverride = std::nullopt,
                      const PackLimits& limits = {});

// The same world box divided into `dims` voxels (a finer or coarser scan of the same bag): the spacing becomes the
// box over dims per axis. Throws PackError when an axis leaves [8, kMaxAxisVoxels], the voxels exceed
// limits.maxVoxels or a spacing leaves [kMinSpacingMm, kMaxSpacingMm].
void regridPackSpec(PackSpec& spec, Vec3i dims, const PackLimits& limits = {});

// The material names a description may use instead of numbers, and their normalised densities, densest last.
const std::vector<std::pair<std::string, float>>& namedMaterials();
std::optional<float> namedMaterial(const std::string& name);

}  // namespace unveil

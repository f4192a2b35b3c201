// `unveil tip`: the threat library (list, render pictures) and threat image projection into a bag (project).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "session/view_conversion.h"
#include "app/volume_source.h"
#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/view_json.h"
#include "render/backend.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/tip/projection.h"
#include "render/tip/threat_picture.h"
#include "render/tip/tip_composite.h"
#include "vector/nrrd_writer.h"

namespace unveil {

namespace {

constexpr const char* kTipHelp = R"(usage: unveil tip list [--json]
       unveil tip render NAME --out OUT.png|OUT.jpg [--size PX] [--voxels N]
       unveil tip project --volume BAG --threat NAME [--seed N] [--material-scale PROFILE]
                          [--out COMPOSITE.nrrd] [--view VIEW.json --render OUT.png]

Threat image projection (docs/tip.md).

  list      the threat library: names, sizes (mm), materials
  render    a picture of one threat on its own (CPU renderer, the baggage palette); --size is the square
            picture's edge in pixels (default 512), --voxels the voxels along its longest side (default 256)
  project   places the threat in the bag and prints the projection as JSON (where it went, its bounding
            sphere for scoring marks and for opening the lens, how much of it hides behind its own density).
            The bag file is never changed; --out writes the composite as NRRD, --render a picture of it.
            --seed picks the placement (default 1). The bag's values must map to materials: packed bags and
            DICOM/DICOS CT say so themselves; for other volumes give
            --material-scale air=V,organic=V,water=V,aluminium=V,steel=V (values in the volume's own units).
)";

std::string readText(const std::string& path, std::size_t maxBytes) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UsageError("cannot open view file '" + path + "'");
  std::ostringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  if (s.size() > maxBytes) throw UsageError("view file '" + path + "' exceeds " + std::to_string(maxBytes) + " bytes");
  return s;
}

const ThreatModel& requireThreat(const std::string& name) {
  const ThreatModel* threat = findThreat(name);
  if (!threat) throw UsageError("unknown threat '" + name + "' (known: " + threatNames() + ")");
  return *threat;
}

std::string materialList(const ThreatModel& m) {
  std::string list;
  for (const Material material : m.materials()) list += (list.empty() ? "" : ", ") + std::string(materialName(material));
  return list;
}

nlohmann::json vec(Vec3f v) { return {v.x, v.y, v.z}; }
nlohmann::json vec(Vec3i v) { return {v.x, v.y, v.z}; }

int listThreats(int argc, char** argv) {
  const CliArgs args(argc, argv, 3, {}, {"--json"});
  if (args.has("--json")) {
    nlohmann::json all = nlohmann::json::array();
    for (const ThreatModel& m : threatLibrary()) {
      nlohmann::json materials = nlohmann::json::array();
      for (const Material material : m.materials()) materials.push_back(materialName(material));
      all.push_back({{"name", m.name}, {"title", m.title}, {"sizeMm", vec(m.sizeMm())}, {"materials", materials},
                     {"primary", materialName(m.primary)}, {"description", m.description}, {"sizes", m.sizeSource}});
    }
    std::printf("%s\n", all.dump(2).c_str());
    return 0;
  }
  std::printf("%-14s %-22s %-9s %s\n", "name", "size mm (x y z)", "hides in", "materials");
  for (const ThreatModel& m : threatLibrary()) {
    const Vec3f s = m.sizeMm();
    char size[64];
    std::snprintf(size, sizeof size, "%.0f x %.0f x %.0f", s.x, s.y, s.z);
    std::printf("%-14s %-22s %-9s %s\n", m.name.c_str(), size, materialName(m.primary), materialList(m).c_str());
  }
  return 0;
}

int renderThreat(int argc, char** argv) {
  if (argc < 4 || std::string(argv[3]).rfind("--", 0) == 0) throw UsageError("tip render needs a threat NAME");
  const ThreatModel& threat = requireThreat(argv[3]);
  const CliArgs args(argc, argv, 4, {{"--out", 1}, {"--size", 1}, {"--voxels", 1}, {"--threads", 1}}, {});
  const std::string out = args.require("--out");
  const int size = args.getInt("--size", 512, ThreatPictureLimits::kMinSizePx, ThreatPictureLimits::kMaxSizePx);
  const int voxels = args.getInt("--voxels", ThreatPictureLimits::kDefaultVoxelsAlongLongest,
                                 ThreatPictureLimits::kMinVoxelsAlongLongest, ThreatPictureLimits::kMaxVoxelsAlongLongest);
  const LoadedVolume volume("threat", threatPictureVolume(threat, voxels));
  const RenderView view = threatPictureView(volume.volume, threat, size);
  const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
  const auto backend = makeCpuBackend(args.getInt("--threads", 0, 0, 1024));
  ImageRgba8 image;
  backend->render(volume, frame, image);
  writeImageFile(out, image);
  return 0;
}

int projectIntoBag(int argc, char** argv) {
  const CliArgs args(argc, argv, 3,
                     {{"--volume", 1}, {"--threat", 1}, {"--seed", 1}, {"--material-scale", 1}, {"--out", 1},
                      {"--view", 1}, {"--render", 1}, {"--threads", 1}},
                     {});
  const ThreatModel& threat = requireThreat(args.require("--threat"));
  const std::uint32_t seed = static_cast<std::uint32_t>(args.getInt("--seed", 1, 0, 2147483647));
  if (args.has("--render") && !args.has("--view")) throw UsageError("--render needs --view VIEW.json");
  std::optional<MaterialScale> profile;
  if (const auto text = args.get("--material-scale")) profile = parseMaterialScale(*text);
  const Volume bag = openVolumeSource(args.require("--volume"));
  const MaterialCalibration calibration = calibrationFor(bag, profile);
  const auto start = std::chrono::steady_clock::now();
  const Projection p = projectThreat(bag, calibration, threat, seed);
  const double projectMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  nlohmann::json j{{"threat", p.threatName},
                   {"seed", p.seed},
                   {"calibration", p.calibrationSource},
                   {"primaryMaterial", materialName(p.primary)},
                   {"primaryValue", p.primaryValue},
                   {"sphere", {{"centerMm", vec(p.sphereCenterMm)}, {"radiusMm", p.sphereRadiusMm}}},
                   {"anchorMm", vec(p.anchorMm)},
                   {"solid", {{"voxels", p.solidVoxels}, {"blocks", p.solidBlocks.size()}, {"blockVoxels", p.solidBlockVoxels},
                              {"hitMarginMm", Projection::kHitMarginMm}}},
                   {"digest", projectionDigest(p)},
                   {"pose", {{"centerMm", vec(p.pose.centerMm)}, {"axisX", vec(p.pose.axisX)}, {"axisY", vec(p.pose.axisY)},
                             {"axisZ", vec(p.pose.axisZ)}}},
                   {"box", {{"originVoxel", vec(p.originVoxel)}, {"sizeVoxels", vec(p.sizeVoxels)}}},
                   {"towardsViewer", vec(p.towardsViewer)},
                   {"hiddenShare", p.hiddenShare},
                   {"occludedShare", p.occludedShare},
                   {"contactShare", p.contactShare},
                   {"candidates", {{"tried", p.candidatesTried}, {"valid", p.candidatesValid}}},
                   {"projectMs", projectMs}};
  const int threads = args.getInt("--threads", 0, 0, 1024);
  if (args.has("--out") || args.has("--render")) {
    const Volume composite = compositeThreat(bag, p, threads);
    if (const auto out = args.get("--out")) {
      vector::NrrdWriteOptions options;
      options.gzip = true;
      options.keyValues = bag.provenance.metadata;
      options.keyValues.emplace_back("unveil_tip_threat", p.threatName + "; seed " + std::to_string(p.seed));
      options.keyValues.emplace_back("unveil_tip_sphere", "[" + std::to_string(p.sphereCenterMm.x) + ", " +
                                                              std::to_string(p.sphereCenterMm.y) + ", " +
                                                              std::to_string(p.sphereCenterMm.z) + "] mm, radius " +
                                                              std::to_string(p.sphereRadiusMm) + " mm");
      vector::writeNrrd(*out, composite, options);
      j["out"] = *out;
    }
    if (const auto render = args.get("--render")) {
      const protocol::ProtocolLimits limits;
      protocol::ViewDescription description;
      try {
        description = protocol::parseViewDescription(
            protocol::parseJsonLimited(readText(*args.get("--view"), limits.maxRestBodyBytes), limits), limits);
      } catch (const protocol::ProtocolError& e) {
        throw UsageError(*args.get("--view") + ": " + (e.field().empty() ? "" : e.field() + ": ") + e.what());
      }
      const LoadedVolume loaded("composite", Volume(composite));
      const RenderView view = session::toRender(description);
      const PreparedFrame frame = prepareFrame(loaded.volume, &loaded.ranges, view);
      ImageRgba8 image;
      makeCpuBackend(threads)->render(loaded, frame, image);
      writeImageFile(*render, image);
      j["render"] = *render;
    }
  }
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace

int runTipCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kTipHelp, stdout);
      return 0;
    }
  }
  try {
    if (argc < 3) throw UsageError("tip needs a subcommand: list, render or project");
    const std::string sub = argv[2];
    if (sub == "list") return listThreats(argc, argv);
    if (sub == "render") return renderThreat(argc, argv);
    if (sub == "project") return projectIntoBag(argc, argv);
    throw UsageError("unknown tip subcommand '" + sub + "' (list, render or project)");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kTipHelp);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

// `unveil pack`: a packing description (JSON) -> a luggage volume of real scanned items, written as NRRD.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "app/cli_args.h"
#include "app/commands.h"
#include "render/pack/bag_packer.h"
#include "vector/nrrd_writer.h"

namespace unveil {

namespace {

constexpr const char* kPackHelp = R"(usage: unveil pack PACKING.json --out BAG.nrrd [--data-root DIR] [--encoding raw|gzip]
                   [--dims X,Y,Z] [--max-voxels N] [--quiet]

Builds a luggage volume: scanned items (any format `unveil render` reads) placed into a suitcase with clutter,
plus the demo bag's threat, a ceramic shuriken hidden among mugs of the same density. The output is uint16 in the
demo bag's density scale (the baggage transfer-function preset fits it), and its header records which item came
from which file. docs/packing.md documents the description.

  PACKING.json     the packing description
  --out FILE       output NRRD
  --data-root DIR  resolves relative item files (default: the description's "dataRoot", relative to its folder,
                   else its folder)
  --encoding E     raw or gzip (default gzip)
  --dims X,Y,Z     the description's world box in these many voxels instead of its grid's (a finer or coarser
                   scan of the same bag: the spacing is the box over the voxels per axis)
  --max-voxels N   the output's voxel limit (default 134217728 = 2^27, at most 1073741824 = 2^30: 2 GiB of
                   output, about three times that held while packing)
  --quiet          no summary on stderr
)";

}  // namespace

int runPackCommand(int argc, char** argv) {
  std::optional<std::filesystem::path> specPath;
  std::vector<char*> optionArgv{argv[0], argv[1]};
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kPackHelp, stdout);
      return 0;
    }
  }
  try {
    for (int i = 2; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--out" || a == "--data-root" || a == "--encoding" || a == "--dims" || a == "--max-voxels") {
        optionArgv.push_back(argv[i]);
        if (i + 1 < argc) optionArgv.push_back(argv[++i]);
      } else if (a.rfind("--", 0) == 0) {
        optionArgv.push_back(argv[i]);
      } else if (specPath) {
        throw UsageError("one packing description only (got '" + specPath->string() + "' and '" + a + "')");
      } else {
        specPath = a;
      }
    }
    const CliArgs args(static_cast<int>(optionArgv.size()), optionArgv.data(), 2,
                       {{"--out", 1}, {"--data-root", 1}, {"--encoding", 1}, {"--dims", 1}, {"--max-voxels", 1}},
                       {"--quiet"});
    if (!specPath) throw UsageError("no PACKING.json given");
    const std::filesystem::path out = args.require("--out");
    const std::string encoding = args.get("--encoding").value_or("gzip");
    if (encoding != "raw" && encoding != "gzip") throw UsageError("--encoding must be raw or gzip");
    std::optional<std::filesystem::path> dataRoot;
    if (const auto root = args.get("--data-root")) dataRoot = *root;

    const auto start = std::chrono::steady_clock::now();
    PackLimits limits;
    if (const auto max = args.get("--max-voxels")) {
      const double v = args.toDouble("--max-voxels", *max);
      if (!(v >= 8.0 * 8.0 * 8.0 && v <= static_cast<double>(PackLimits::kMaxVoxelsCeiling)) || v != std::floor(v)) {
        throw UsageError("--max-voxels must be a whole number in [512, " +
                         std::to_string(PackLimits::kMaxVoxelsCeiling) + "]");
      }
      limits.maxVoxels = static_cast<std::uint64_t>(v);
    }
    std::optional<Vec3i> dims;
    if (const auto text = args.get("--dims")) {
      // Three whole numbers; their range is regridPackSpec's to check (a count beyond int is beyond the axis limit).
      std::array<int, 3> n{};
      std::size_t from = 0;
      for (std::size_t a = 0; a < 3; ++a) {
        const std::size_t comma = a < 2 ? text->find(',', from) : text->size();
        if (comma == std::string::npos || (a == 2 && text->find(',', from) != std::string::npos)) {
          throw UsageError("--dims must be three whole numbers X,Y,Z, not '" + *text + "'");
        }
        const double v = args.toDouble("--dims", text->substr(from, comma - from));
        if (v != std::floor(v)) throw UsageError("--dims must be three whole numbers X,Y,Z, not '" + *text + "'");
        n[a] = static_cast<int>(std::clamp(v, -1.0, static_cast<double>(PackLimits::kMaxAxisVoxels) + 1.0));
        from = comma + 1;
      }
      dims = Vec3i{n[0], n[1], n[2]};
    }
    // The description's own grid is checked against the raised limit too, then replaced.
    PackSpec spec = loadPackSpec(*specPath, dataRoot, limits);
    if (dims) regridPackSpec(spec, *dims, limits);
    const PackedBag bag = packBag(spec);
    vector::NrrdWriteOptions options;
    options.gzip = encoding == "gzip";
    options.keyValues = bag.keyValues;
    vector::writeNrrd(out, bag.volume, options);
    if (!args.has("--quiet")) {
      const Vec3i d = bag.volume.dims();
      std::fprintf(stderr, "pack: %zu items, %d x %d x %d voxels, wrote %s in %.2f s\n", bag.items.size(), d.x, d.y,
                   d.z, out.string().c_str(),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      for (const PlacedItem& item : bag.items) {
        std::fprintf(stderr, "  %s: %s (%s), box [%.0f, %.0f, %.0f] - [%.0f, %.0f, %.0f] mm\n", item.name.c_str(),
                     item.file.c_str(), item.format.c_str(), item.boxMinMm.x, item.boxMinMm.y, item.boxMinMm.z,
                     item.boxMaxMm.x, item.boxMaxMm.y, item.boxMaxMm.z);
      }
    }
    return 0;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kPackHelp);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

// `unveil streamlines`: RK4 streamlines through a legacy VTK vector field, written as CSV polylines for rasterize.
#include <cstdio>
#include <fstream>
#include <string>

#include "app/cli_args.h"
#include "app/commands.h"
#include "vector/streamlines.h"

namespace unveil {

namespace {

constexpr const char* kStreamlinesHelp = R"(usage: unveil streamlines FIELD.vtk --out OUT.csv [options]

Traces streamlines (RK4, forward and backward from a lattice of seeds) through a legacy VTK
STRUCTURED_POINTS file with a float VECTORS array, and writes them as CSV (id,t,x,y,z; grid units
taken as millimetres) that `unveil rasterize` reads.

  --out FILE          output CSV
  --seed-stride N     a seed every N grid points per axis (default 4)
  --step S            RK4 step in voxels (default 0.5)
  --max-steps N       steps per direction (default 2000)
  --min-speed F       stop below this fraction of the field's largest speed (default 0.05)
)";

}  // namespace

int runStreamlinesCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kStreamlinesHelp, stdout);
      return 0;
    }
  }
  try {
    if (argc < 3 || std::string(argv[2]).rfind("--", 0) == 0) throw UsageError("the first argument must be FIELD.vtk");
    const std::string input = argv[2];
    const CliArgs args(argc, argv, 3,
                       {{"--out", 1}, {"--seed-stride", 1}, {"--step", 1}, {"--max-steps", 1}, {"--min-speed", 1}}, {});
    const std::string out = args.require("--out");
    vector::StreamlineOptions options;
    options.seedStride = args.getInt("--seed-stride", options.seedStride, 1, 1024);
    options.maxSteps = args.getInt("--max-steps", options.maxSteps, 1, 1000000);
    if (const auto s = args.get("--step")) options.stepVoxels = args.toDouble("--step", *s);
    if (!(options.stepVoxels > 0.01 && options.stepVoxels <= 10)) throw UsageError("--step must lie in (0.01, 10]");
    if (const auto s = args.get("--min-speed")) options.minSpeedFraction = args.toDouble("--min-speed", *s);
    if (!(options.minSpeedFraction >= 0 && options.minSpeedFraction < 1)) throw UsageError("--min-speed must lie in [0, 1)");
    const vector::VectorField field = vector::loadVtkVectorField(input);
    const auto lines = vector::traceStreamlines(field, options);
    std::ofstream csv(out);
    if (!csv) throw std::runtime_error("cannot create '" + out + "'");
    csv.precision(9);
    csv << "id,t,x,y,z\n";
    std::size_t points = 0;
    for (const auto& line : lines) {
      for (std::size_t k = 0; k < line.points.size(); ++k) {
        const auto& p = line.points[k];
        csv << line.id << ',' << k << ',' << p.x << ',' << p.y << ',' << p.z << '\n';
      }
      points += line.points.size();
    }
    csv.close();
    if (!csv) throw std::runtime_error("write error on '" + out + "'");
    std::fprintf(stderr, "streamlines: %zu lines, %zu points -> %s\n", lines.size(), points, out.c_str());
    return 0;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kStreamlinesHelp);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

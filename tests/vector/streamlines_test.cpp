// Streamline tests: a uniform field gives straight lines; the carotid field loads and its lines rasterise.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "app/commands.h"
#include "render/io/volume_loader.h"
#include "vector/rasterizer.h"
#include "vector/readers.h"
#include "vector/streamlines.h"

namespace unveil::vector {
namespace {

TEST(Streamlines, UniformFieldGivesStraightLinesAcrossTheGrid) {
  VectorField field;
  field.dims[0] = 10;
  field.dims[1] = 6;
  field.dims[2] = 5;
  field.values.assign(10 * 6 * 5 * 3, 0.f);
  for (std::size_t i = 0; i < field.values.size(); i += 3) field.values[i] = 2.f;  // +x everywhere
  StreamlineOptions options;
  options.seedStride = 3;
  const auto lines = traceStreamlines(field, options);
  ASSERT_FALSE(lines.empty());
  for (const auto& line : lines) {
    EXPECT_NEAR(line.points.front().x, 0.0, 1e-9);
    EXPECT_GT(line.points.back().x, 8.4);
    for (const auto& p : line.points) {
      EXPECT_NEAR(p.y, line.points.front().y, 1e-9);
      EXPECT_NEAR(p.z, line.points.front().z, 1e-9);
    }
  }
}

TEST(Streamlines, CarotidFieldTracesAndRasterises) {
  const auto path = std::filesystem::path(UNVEIL_SHARED_DATA_DIR) / "flow/vtk-data/carotid.vtk";
  const VectorField field = loadVtkVectorField(path);
  EXPECT_EQ(field.dims[0], 76);
  EXPECT_EQ(field.dims[1], 49);
  EXPECT_EQ(field.dims[2], 45);
  EXPECT_DOUBLE_EQ(field.originMm[0], 100);
  const auto out = std::filesystem::path(UNVEIL_TEST_OUTPUT_DIR) / "vector" / "carotid_lines.csv";
  std::filesystem::create_directories(out.parent_path());
  std::vector<std::string> words{"unveil", "streamlines", path.string(), "--out", out.string(), "--seed-stride", "6"};
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  ASSERT_EQ(runStreamlinesCommand(static_cast<int>(argv.size()), argv.data()), 0);
  const PolylineSet set = readTracks({out});
  ASSERT_GT(set.lines.size(), 10u);
  for (const auto& line : set.lines) {
    for (const auto& p : line.points) {
      EXPECT_GE(p.x, 100 - 1e-6);
      EXPECT_LE(p.x, 175 + 1e-6);
    }
  }
  RasterOptions options;
  options.grid = {48, 32, 32};
  const RasterResult r = rasterize(set.lines, options);
  EXPECT_GT(r.rawMax, 0);
}

TEST(Streamlines, RejectsNonVtkInput) {
  const auto path = std::filesystem::path(UNVEIL_TEST_OUTPUT_DIR) / "vector" / "not.vtk";
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path) << "hello\n";
  try {
    loadVtkVectorField(path);
    ADD_FAILURE();
  } catch (const TrackReadError& e) {
    EXPECT_NE(std::string(e.what()).find("not.vtk: not a legacy VTK file"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace unveil::vector

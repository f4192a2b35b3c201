// VTK legacy PolyData lines: both cell layouts in ASCII and BINARY, against coordinates written here, and every
// malformed file refused with a message that names the problem.
#include "vector/vtk_polydata.h"

#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "vector/readers.h"

namespace unveil::vector {
namespace {

const std::filesystem::path kName = "lines.vtk";

// Five points; cells: 0-1-2, 3-4, and a single point (dropped: no segment).
constexpr float kPoints[5][3] = {{0, 0, 0}, {1.5f, 0, 0}, {1.5f, 2, 0}, {-1, -1, 3}, {4, 5, 6.25f}};

void appendBigEndian(std::string& out, std::uint64_t v, int bytes) {
  for (int i = bytes - 1; i >= 0; --i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void appendFloat(std::string& out, float f) { appendBigEndian(out, std::bit_cast<std::uint32_t>(f), 4); }

std::string header(const char* encoding) {
  return std::string("# vtk DataFile Version 4.2\nsome lines\n") + encoding + "\nDATASET POLYDATA\n";
}

std::string asciiPoints() {
  std::string s = "POINTS 5 float\n";
  for (const auto& p : kPoints) s += std::to_string(p[0]) + " " + std::to_string(p[1]) + " " + std::to_string(p[2]) + "\n";
  return s;
}

std::string binaryPoints() {
  std::string s = "POINTS 5 float\n";
  for (const auto& p : kPoints) {
    for (const float c : p) appendFloat(s, c);
  }
  return s + "\n";
}

void expectTheTwoLines(const std::vector<Polyline>& lines) {
  ASSERT_EQ(lines.size(), 2u);
  ASSERT_EQ(lines[0].points.size(), 3u);
  ASSERT_EQ(lines[1].points.size(), 2u);
  EXPECT_DOUBLE_EQ(lines[0].points[1].x, 1.5);
  EXPECT_DOUBLE_EQ(lines[0].points[2].y, 2.0);
  EXPECT_DOUBLE_EQ(lines[1].points[0].z, 3.0);
  EXPECT_DOUBLE_EQ(lines[1].points[1].z, 6.25);
}

TEST(VtkPolyData, AsciiCountPrefixedCells) {
  const std::string file = header("ASCII") + asciiPoints() + "LINES 3 9\n3 0 1 2\n2 3 4\n1 4\n";
  expectTheTwoLines(readVtkPolyDataLines(kName, file));
}

TEST(VtkPolyData, BinaryCountPrefixedCells) {
  std::string file = header("BINARY") + binaryPoints() + "LINES 3 9\n";
  for (const std::uint32_t v : {3u, 0u, 1u, 2u, 2u, 3u, 4u, 1u, 4u}) appendBigEndian(file, v, 4);
  file += "\nPOINT_DATA 5\nSCALARS s float 1\n";
  expectTheTwoLines(readVtkPolyDataLines(kName, file));
}

TEST(VtkPolyData, OffsetsAndConnectivityAsciiAndBinary) {
  const std::string ascii = header("ASCII") + asciiPoints() +
                            "LINES 4 6\nOFFSETS vtktypeint64\n0 3 5 6\nCONNECTIVITY vtktypeint64\n0 1 2 3 4 4\n";
  expectTheTwoLines(readVtkPolyDataLines(kName, ascii));
  std::string binary = header("BINARY") + binaryPoints() + "LINES 4 6\nOFFSETS vtktypeint64\n";
  for (const std::uint64_t v : {0u, 3u, 5u, 6u}) appendBigEndian(binary, v, 8);
  binary += "\nCONNECTIVITY vtktypeint64\n";
  for (const std::uint64_t v : {0u, 1u, 2u, 3u, 4u, 4u}) appendBigEndian(binary, v, 8);
  expectTheTwoLines(readVtkPolyDataLines(kName, binary));
}

TEST(VtkPolyData, ReadTracksTakesVtkFiles) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() / "unveil-vtk-polydata-test.vtk";
  std::ofstream(path, std::ios::binary) << header("ASCII") + asciiPoints() + "LINES 2 7\n3 0 1 2\n2 3 4\n";
  const PolylineSet set = readTracks({path});
  std::filesystem::remove(path);
  expectTheTwoLines(set.lines);
  EXPECT_FALSE(set.projection.geographic);
}

void expectRefused(const std::string& file, const std::string& fragment) {
  try {
    readVtkPolyDataLines(kName, file);
    ADD_FAILURE() << "accepted a file that should mention: " << fragment;
  } catch (const TrackReadError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("lines.vtk"), std::string::npos) << e.what();
  }
}

TEST(VtkPolyData, MalformedFilesAreRefusedWithAReason) {
  expectRefused("hello\n", "header");
  expectRefused("# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\n", "not a POLYDATA");
  expectRefused("# vtk DataFile Version 3.0\nt\nXML\nDATASET POLYDATA\n", "encoding");
  expectRefused(header("ASCII") + asciiPoints(), "no LINES");
  expectRefused(header("ASCII") + "POINTS 99999999999 float\n0 0 0\nLINES 1 3\n2 0 0\n", "exceeds the file");
  expectRefused(header("ASCII") + "POINTS 2 int\n0 0 0 1 1 1\n", "float or double");
  expectRefused(header("ASCII") + "POINTS 2 float\n0 0 0 1 1 nan\nLINES 1 3\n2 0 1\n", "not finite");
  expectRefused(header("ASCII") + asciiPoints() + "LINES 1 3\n2 0 7\n", "refers to point 7 of 5");
  expectRefused(header("ASCII") + asciiPoints() + "LINES 1 3\n5 0 1\n", "runs past");
  expectRefused(header("ASCII") + asciiPoints() + "LINES 2 3\n2 0 1\n", "cell 1 is missing");
  expectRefused(header("ASCII") + asciiPoints() + "LINES 1 3\n2 0 x\n", "bad LINES");
  expectRefused(header("ASCII") + asciiPoints() + "POLYGONS 1 4\n3 0 1 2\n", "POLYGONS");
  expectRefused(header("ASCII") + asciiPoints() +
                    "LINES 3 3\nOFFSETS vtktypeint64\n0 3 2\nCONNECTIVITY vtktypeint64\n0 1 2\n",
                "out of order");
  std::string truncated = header("BINARY") + "POINTS 5 float\n";
  appendFloat(truncated, 1.f);
  expectRefused(truncated, "exceeds the file");
  std::string shortLines = header("BINARY") + binaryPoints() + "LINES 1 3\n";
  appendBigEndian(shortLines, 2, 4);
  expectRefused(shortLines, "LINES");
}

}  // namespace
}  // namespace unveil::vector
